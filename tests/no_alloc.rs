//! `VecEnv::step` allocates nothing (SPEC §1, `vec_env.rs`: "Nothing here allocates after
//! construction"), auto-resets included: a counting global allocator wraps the system one and
//! counts every allocation made by the measuring thread inside the measured window.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use metaprl::env::{Env, EnvSpec, VecEnv};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

struct Counting;

/// Allocations (alloc, alloc_zeroed, realloc) made while a thread has counting switched on.
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);
/// One measured window at a time (the test harness runs tests on parallel threads).
static WINDOW: Mutex<()> = Mutex::new(());

thread_local! {
    /// Only the thread being measured counts, so the harness's own threads don't.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn note_allocation() {
    if COUNTING.try_with(Cell::get).unwrap_or(false) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: every call is forwarded unchanged to `System`; the counter has no effect on memory.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_allocation();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f` on this thread.
fn allocations_in<R>(f: impl FnOnce() -> R) -> (usize, R) {
    let _window = WINDOW.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    let start = ALLOCATIONS.load(Ordering::SeqCst);
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (ALLOCATIONS.load(Ordering::SeqCst) - start, r)
}

const ENVS: usize = 64;
const STEPS: usize = 10_000;

/// Build a `VecEnv` of 64 `AnyEnv` for `spec`, reset it, then count the allocations of a
/// second reset and of 10,000 steps with pre-generated random actions (out-of-range ones
/// included for the grid worlds).
fn assert_no_allocations(spec: &str) {
    let env = EnvSpec::parse(spec).unwrap().make();
    let n_actions = env.n_actions();
    let max_steps = env.max_episode_steps() as usize;
    let grid = spec != "cartpole";
    let mut venv = VecEnv::new(env, ENVS);
    venv.reset(7);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let actions: Vec<usize> = (0..STEPS * ENVS)
        .map(|_| rng.random_range(0..n_actions + usize::from(grid)))
        .collect();

    // The allocator counts: a Vec made inside a window is seen.
    let (probe, _) = allocations_in(|| std::hint::black_box(vec![1u8; 3]));
    assert!(probe >= 1, "the counting allocator saw no allocation");

    let (reset_allocs, ()) = allocations_in(|| venv.reset(8));
    let (step_allocs, resets) = allocations_in(|| {
        let mut resets = 0usize;
        for chunk in actions.chunks_exact(ENVS) {
            venv.step(chunk);
            resets += (0..ENVS).filter(|&i| venv.done(i)).count();
            std::hint::black_box(venv.obs());
        }
        resets
    });
    println!(
        "{spec}: {resets} auto-resets in {STEPS} steps of {ENVS} envs; allocations: reset {reset_allocs}, steps {step_allocs}"
    );
    // Every slot ends an episode at least every `max_steps` steps.
    assert!(
        resets >= ENVS * (STEPS / max_steps),
        "{spec}: only {resets} auto-resets"
    );
    assert!(
        reset_allocs == 0 && step_allocs == 0,
        "{spec}: allocations after construction: VecEnv::reset {reset_allocs} (64 envs), VecEnv::step \
         {step_allocs} (over {STEPS} steps with {resets} auto-resets); look at the family's reset path \
         (Env::reset → restart)"
    );
}

#[test]
fn hanoi_5() {
    assert_no_allocations("hanoi:5");
}

#[test]
fn stacking_4_fixed() {
    assert_no_allocations("stacking:4");
}

#[test]
fn stacking_4_random() {
    assert_no_allocations("stacking:4:random");
}

#[test]
fn hiking_4_fixed() {
    assert_no_allocations("hiking:4");
}

#[test]
fn hiking_4_random() {
    assert_no_allocations("hiking:4:random");
}

#[test]
fn cartpole() {
    assert_no_allocations("cartpole");
}
