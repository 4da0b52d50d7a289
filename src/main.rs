//! The `metaprl` binary: the allocator and [`metaprl::cli::main_with`].

/// mimalloc rather than glibc's allocator. It was chosen when candle allocated a fresh buffer
/// for every tensor operation (malloc/free ~15 % of a PPO update). The hand-written passes no
/// longer allocate per minibatch, so today the two allocators train at the same speed (`bench
/// ppo`, linear and GRU graphs: CPU time 1.00–1.01× with glibc). mimalloc is still about 2 %
/// faster for the main job (`reproduce`, 3 runs side by side: CPU time 1.022× with glibc).
/// glibc would cut the job's peak resident memory from 47 to 14 MiB, but memory is not what
/// limits a run here.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    metaprl::cli::main_with(std::env::args_os())
}
