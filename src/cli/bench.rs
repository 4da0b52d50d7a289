//! `metaprl bench`: throughput measurements, reported as medians over repeats.

use std::hint::black_box;
use std::time::Instant;

use crate::env::{Env, EnvSpec, VecEnv};
use crate::experiment::interrupt;
use anyhow::Result;
use clap::{Args, Subcommand};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Environment steps per second per family: one environment, and vectorised.
    Envs(EnvBench),
    /// PPO end to end at the paper's settings (2048/64/5, 64-64 MLP): steps/s, rollout vs update.
    Ppo(PpoBench),
    /// The training passes' matrix products (batch 64, the critic's and MLP's shapes): this
    /// crate's kernel against matrixmultiply's, interleaved in one process, ns per product.
    Gemm(GemmBench),
}

#[derive(Args)]
pub struct GemmBench {
    /// Products timed per shape and implementation in each of the repeats.
    #[arg(long, default_value_t = 20_000, value_parser = crate::experiment::bounds::bounded(1, 100_000_000))]
    iters: usize,
    /// Repeats, alternating the two implementations (the median is reported).
    #[arg(long, default_value_t = 5, value_parser = crate::experiment::bounds::bounded(1, 1000))]
    repeats: usize,
}

#[derive(Args)]
pub struct PpoBench {
    /// Variant to train on.
    #[arg(long, default_value = "cartpole")]
    env: String,
    /// Environment steps per repeat.
    #[arg(long, default_value_t = 50_000, value_parser = clap::value_parser!(u64).range(1..=crate::experiment::config::MAX_STEPS))]
    steps: u64,
    /// Repeats (the median is reported).
    #[arg(long, default_value_t = 1, value_parser = crate::experiment::bounds::bounded(1, 1000))]
    repeats: usize,
    /// Policy: the paper's MLP, the MLP reading the previous action (`ppo-mix`), the GRU
    /// actor-critic of `recurrent-ppo` (its preset's chunks), or the program search graph (depth
    /// 6) with linear or GRU cells (GRU: the GRU programs' preset, buffer 500 in one-step
    /// chunks, 63 a minibatch, and SPEC's 16 chunks, 2 a minibatch, on Hanoi; `--chunks` and
    /// `--chunks-per-minibatch` change it).
    #[arg(long, value_enum, default_value = "mlp")]
    policy: BenchPolicy,
    /// Chunks of a recurrent policy's buffer (default: its method's preset for the family).
    #[arg(long, value_parser = crate::experiment::bounds::bounded(1, crate::algo::MAX_BUFFER))]
    chunks: Option<usize>,
    /// Chunks per minibatch of a recurrent policy (default: its method's preset for the family).
    #[arg(long, value_parser = crate::experiment::bounds::bounded(1, crate::algo::MAX_BUFFER))]
    chunks_per_minibatch: Option<usize>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchPolicy {
    Mlp,
    MlpPreviousAction,
    Recurrent,
    ProgramLinear,
    ProgramGru,
}

/// Peak resident memory of this process in MiB (Linux), for the closing figures.
pub fn peak_memory_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

fn ppo(b: &PpoBench) -> Result<()> {
    use crate::algo::bilevel_update;
    use crate::algo::{Ppo, PpoConfig};
    use crate::policy::program::{CellKind, ProgramShape};
    use crate::policy::spec::{PolicySpec, build};
    let spec = EnvSpec::parse(&b.env)?;
    anyhow::ensure!(b.steps > 0 && b.repeats > 0, "--steps and --repeats must be at least 1");
    let recurrent = matches!(b.policy, BenchPolicy::ProgramGru | BenchPolicy::Recurrent);
    anyhow::ensure!(
        recurrent || (b.chunks.is_none() && b.chunks_per_minibatch.is_none()),
        "--chunks and --chunks-per-minibatch apply to --policy program-gru and recurrent only"
    );
    let mut cfg = PpoConfig::default();
    let mut chunked = |method: &str, cells: &str| -> Result<()> {
        // The method's buffer and chunks on this family, as a run resolves them.
        let preset = recurrent_ppo(&b.env, method, cells)?;
        cfg.buffer_size = preset.buffer_size;
        cfg.chunks = b.chunks.unwrap_or(preset.chunks);
        cfg.chunks_per_minibatch = b.chunks_per_minibatch.unwrap_or(preset.chunks_per_minibatch);
        cfg.gru_hidden = preset.gru_hidden;
        Ok(())
    };
    let policy = match b.policy {
        BenchPolicy::Mlp => PolicySpec::mlp(&cfg.hidden),
        BenchPolicy::MlpPreviousAction => PolicySpec::Mlp {
            hidden: cfg.hidden.clone(),
            previous_action: true,
        },
        BenchPolicy::Recurrent => {
            chunked("recurrent-ppo", "linear")?;
            PolicySpec::Recurrent {
                gru: cfg.gru_hidden,
                hidden: cfg.hidden.clone(),
            }
        }
        BenchPolicy::ProgramLinear => PolicySpec::Program(ProgramShape::search(CellKind::Linear, 6)),
        BenchPolicy::ProgramGru => {
            chunked("prl", "gru")?;
            PolicySpec::Program(ProgramShape::search(CellKind::Gru, 6))
        }
    };
    let mut runs = Vec::new();
    for seed in 0..b.repeats as u64 {
        let env = spec.make();
        let (actor, critic) = build(&policy, &env, &cfg.hidden, seed)?;
        let mut ppo = Ppo::new(actor, critic, env, cfg.clone(), seed, b.steps)?;
        let (mut rollout, mut update, mut minibatches) = (0.0, 0.0, 0usize);
        let start = Instant::now();
        while ppo.steps_done() < b.steps {
            let t0 = Instant::now();
            ppo.collect();
            let t1 = Instant::now();
            // Programs: the bilevel pair of updates (cells, then architecture) per buffer.
            let before = ppo.updates_done();
            let u = bilevel_update(&mut ppo)?;
            minibatches += u.minibatches * (ppo.updates_done() - before);
            rollout += (t1 - t0).as_secs_f64();
            update += t1.elapsed().as_secs_f64();
        }
        let total = start.elapsed().as_secs_f64();
        println!(
            "run {seed}: {} steps in {total:.2} s: rollout {rollout:.2} s ({:.1} us/step), update {update:.2} s ({:.0} us/minibatch, {minibatches} minibatches)",
            ppo.steps_done(),
            1e6 * rollout / ppo.steps_done() as f64,
            1e6 * update / minibatches.max(1) as f64
        );
        runs.push(ppo.steps_done() as f64 / total);
    }
    if let Some(mib) = peak_memory_mib() {
        println!("peak memory: {mib:.1} MiB");
    }
    // The MLP critic's share (the recurrent policy's critic is a GRU network of its own).
    if b.policy != BenchPolicy::Recurrent {
        let env = spec.make();
        let critic = critic_minibatch_us(policy.input_width(env.obs_dim(), env.n_actions()), &cfg);
        interrupt::check("the benchmark")?;
        println!(
            "critic alone: {critic:.0} us per {}-row minibatch (forward, backward, clip, Adam), the part of every \
             minibatch that no actor changes",
            cfg.minibatch_size
        );
    }
    println!("metaprl {spec} steps/s: {:.1}", median(runs));
    Ok(())
}

/// PPO's settings for `method` with condition cells `cells` on `env` (presets included).
fn recurrent_ppo(env: &str, method: &str, cells: &str) -> Result<crate::algo::PpoConfig> {
    let flags: toml::Table = toml::from_str(&format!(
        "method = \"{method}\"\nenv = \"{env}\"\n[program]\ncells = \"{cells}\"\n"
    ))?;
    let sources = crate::experiment::resolve::Sources {
        flags,
        origin: "bench".into(),
        ..Default::default()
    };
    Ok(crate::experiment::resolve::resolve(&sources)?.ppo)
}

/// The critic's share of a PPO minibatch, timed alone (median of 5 × 2000 minibatches): its
/// forward, backward, gradient clipping and Adam step on random observations. A search graph
/// trains the critic in both halves of its bilevel pair (SPEC §2.2), so this bounds how fast
/// its update can get whatever the graph's own pass costs.
fn critic_minibatch_us(obs_dim: usize, cfg: &crate::algo::PpoConfig) -> f64 {
    use crate::nn::{Adam, AdamConfig, clip_grad_norm};
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut critic = crate::policy::critic(obs_dim, &cfg.hidden, &mut rng);
    let b = cfg.minibatch_size;
    let obs: Vec<f32> = (0..b * obs_dim).map(|_| rng.random_range(-1.0..1.0)).collect();
    let d_values: Vec<f32> = (0..b).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut grad = vec![0.0f32; critic.params().len()];
    let mut adam = Adam::new(grad.len(), AdamConfig::default());
    let mut times = Vec::new();
    for _ in 0..5 {
        if interrupt::interrupted() {
            break;
        }
        let t = Instant::now();
        for _ in 0..2000 {
            black_box(critic.forward(&obs, b));
            critic.backward(&d_values, &mut grad);
            clip_grad_norm(&mut grad, cfg.max_grad_norm);
            adam.step(critic.params_mut().values_mut(), &grad, 1e-9);
        }
        times.push(1e6 * t.elapsed().as_secs_f64() / 2000.0);
    }
    median(times)
}

#[derive(Args)]
pub struct EnvBench {
    /// Variants to measure.
    #[arg(long, value_delimiter = ',', default_value = "hanoi:7,stacking:8,hiking:8,cartpole")]
    envs: Vec<String>,
    /// Environments in the vectorised stepper.
    #[arg(long, default_value_t = 64, value_parser = crate::experiment::bounds::bounded(1, ACTION_POOL))]
    n: usize,
    /// Repeats per measurement (the median is reported).
    #[arg(long, default_value_t = 5, value_parser = crate::experiment::bounds::bounded(1, 1000))]
    repeats: usize,
    /// Steps per repeat, in millions.
    #[arg(long, default_value_t = 4.0)]
    million_steps: f64,
}

pub fn run(cmd: BenchCommand) -> Result<()> {
    let done = match cmd {
        BenchCommand::Envs(b) => envs(&b),
        BenchCommand::Ppo(b) => ppo(&b),
        BenchCommand::Gemm(b) => gemm(&b),
    };
    // Every loop below polls the signal flag: a signal stops the benchmark within a round.
    match done {
        Err(_) if interrupt::interrupted() => Err(interrupt::Stopped("the benchmark").into()),
        done => done,
    }
}

/// Rounds of a timing loop between two looks at the signal flag.
const POLL_EVERY: usize = 1 << 12;

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

/// Uniformly random actions, drawn before timing so the generator is not measured.
fn random_actions(n_actions: usize, len: usize) -> Vec<usize> {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    (0..len).map(|_| rng.random_range(0..n_actions)).collect()
}

const ACTION_POOL: usize = 1 << 16;

fn single<E: Env>(mut env: E, actions: &[usize], steps: usize) -> f64 {
    let mut obs = vec![0.0; env.obs_dim()];
    env.reset(0, &mut obs);
    let mut episodes = 0u64;
    let mut total = 0.0f32;
    let t = Instant::now();
    for i in 0..steps {
        if i % POLL_EVERY == 0 && interrupt::interrupted() {
            break;
        }
        let s = env.step(actions[i % ACTION_POOL], &mut obs);
        total += s.reward;
        if s.done() {
            episodes += 1;
            env.reset(episodes, &mut obs);
        }
    }
    black_box((total, &obs));
    steps as f64 / t.elapsed().as_secs_f64()
}

fn vectorised<E: Env>(env: E, n: usize, actions: &[usize], steps: usize) -> f64 {
    let mut v = VecEnv::new(env, n);
    v.reset(0);
    let calls = steps.div_ceil(n);
    let windows = ACTION_POOL / n;
    let t = Instant::now();
    for i in 0..calls {
        if i % POLL_EVERY == 0 && interrupt::interrupted() {
            break;
        }
        let w = i % windows;
        v.step(&actions[w * n..(w + 1) * n]);
    }
    black_box(v.obs());
    (calls * n) as f64 / t.elapsed().as_secs_f64()
}

fn envs(b: &EnvBench) -> Result<()> {
    anyhow::ensure!(b.n > 0 && b.n <= ACTION_POOL, "--n must be between 1 and {ACTION_POOL}");
    anyhow::ensure!(b.repeats > 0, "--repeats must be at least 1");
    anyhow::ensure!(
        b.million_steps.is_finite() && b.million_steps > 0.0 && b.million_steps <= 1e4,
        "--million-steps must be in (0, 10000] (got {:?})",
        b.million_steps
    );
    let steps = (b.million_steps * 1e6) as usize;
    println!(
        "environment steps per second, median of {} repeats of {} steps, uniformly random actions, one thread",
        b.repeats, steps
    );
    println!(
        "{:<12} {:>14} {:>18}",
        "variant",
        "single (M/s)",
        format!("vec N={} (M/s)", b.n)
    );
    for spec in &b.envs {
        let spec = EnvSpec::parse(spec)?;
        let env = spec.make();
        let actions = random_actions(env.n_actions(), ACTION_POOL);
        let s = median((0..b.repeats).map(|_| single(env.clone(), &actions, steps)).collect());
        let v = median(
            (0..b.repeats)
                .map(|_| vectorised(env.clone(), b.n, &actions, steps))
                .collect(),
        );
        interrupt::check("the benchmark")?;
        println!("{:<12} {:>14.1} {:>18.1}", spec.to_string(), s / 1e6, v / 1e6);
    }
    Ok(())
}

/// One product `C ← A·B + β·C` of the passes, named by what it computes.
struct GemmCase {
    name: String,
    m: usize,
    k: usize,
    n: usize,
    /// A and B transposed views of row-major data (the affine layer's forms).
    ta: bool,
    tb: bool,
    beta: f32,
}

type SgemmFn = unsafe fn(
    usize,
    usize,
    usize,
    f32,
    *const f32,
    isize,
    isize,
    *const f32,
    isize,
    isize,
    f32,
    *mut f32,
    isize,
    isize,
);

/// Nanoseconds per product of `f` on `case`.
fn time_gemm(f: SgemmFn, case: &GemmCase, a: &[f32], b: &[f32], c: &mut [f32], iters: usize) -> f64 {
    let (m, k, n) = (case.m, case.k, case.n);
    let (rsa, csa) = if case.ta { (1, m as isize) } else { (k as isize, 1) };
    let (rsb, csb) = if case.tb { (1, k as isize) } else { (n as isize, 1) };
    let t = Instant::now();
    for i in 0..iters {
        if i % POLL_EVERY == 0 && interrupt::interrupted() {
            break;
        }
        // SAFETY: the views lie inside the vectors, sized by the caller for this case.
        unsafe {
            f(
                m,
                k,
                n,
                1.0,
                a.as_ptr(),
                rsa,
                csa,
                b.as_ptr(),
                rsb,
                csb,
                case.beta,
                c.as_mut_ptr(),
                n as isize,
                1,
            );
        }
        black_box(&mut *c);
    }
    t.elapsed().as_secs_f64() * 1e9 / iters as f64
}

fn gemm(b: &GemmBench) -> Result<()> {
    let mut cases = Vec::new();
    for (inp, out) in [(9, 64), (35, 64), (100, 64), (64, 64), (64, 1)] {
        let tag = format!("{inp}→{out}");
        cases.push(GemmCase {
            name: format!("forward {tag}: Y = X·Wᵀ"),
            m: 64,
            k: inp,
            n: out,
            ta: false,
            tb: true,
            beta: 1.0,
        });
        cases.push(GemmCase {
            name: format!("backward {tag}: dW += dYᵀ·X"),
            m: out,
            k: 64,
            n: inp,
            ta: true,
            tb: false,
            beta: 1.0,
        });
        if inp == 64 {
            cases.push(GemmCase {
                name: format!("backward {tag}: dX = dY·W"),
                m: 64,
                k: out,
                n: inp,
                ta: false,
                tb: false,
                beta: 0.0,
            });
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    println!(
        "{:<34} {:>12} {:>16} {:>7}",
        "product (batch 64)", "metaprl ns", "matrixmultiply ns", "ratio"
    );
    let (mut ours_total, mut theirs_total) = (0.0, 0.0);
    for case in &cases {
        let a: Vec<f32> = (0..case.m * case.k).map(|_| rng.random_range(-1.0..1.0)).collect();
        let bm: Vec<f32> = (0..case.k * case.n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut c = vec![0.0f32; case.m * case.n];
        let (mut ours, mut theirs) = (Vec::new(), Vec::new());
        for _ in 0..b.repeats.max(1) {
            interrupt::check("the benchmark")?;
            ours.push(time_gemm(crate::nn::sgemm, case, &a, &bm, &mut c, b.iters));
            theirs.push(time_gemm(matrixmultiply::sgemm, case, &a, &bm, &mut c, b.iters));
        }
        let (o, t) = (median(ours), median(theirs));
        ours_total += o;
        theirs_total += t;
        println!("{:<34} {:>12.0} {:>16.0} {:>6.2}×", case.name, o, t, t / o);
    }
    println!(
        "{:<34} {:>12.0} {:>16.0} {:>6.2}×",
        "all of the above",
        ours_total,
        theirs_total,
        theirs_total / ours_total
    );
    Ok(())
}
