//! Issue 3, "Must show: learning", in release mode
//! (`cargo test --release --test ppo_learning -- --test-threads=1`: each test already runs its
//! seeds on two threads). PPO learns CartPole-v1 and solves Stacking-2 and Hiking-2 with the
//! paper's defaults (SPEC §3.1), and Hanoi-3 with a higher actor learning rate (see its test),
//! greedily in exactly the optimal number of steps. Training is single-threaded
//! (RAYON_NUM_THREADS=1 from .cargo/config.toml); independent runs go on separate threads.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use metaprl::algo::{Ppo, PpoConfig};
use metaprl::env::{EnvSpec, make_training_env, parse_variants};
use metaprl::experiment::eval::{VariantResult, evaluate};
use metaprl::policy::spec::{AnyActor, PolicySpec, build};

/// Train PPO with `cfg` on `env` (one variant, or the mixture of several) for `steps` steps from
/// `seed`, through the library API.
fn train(env: &str, steps: u64, seed: u64, cfg: &PpoConfig) -> AnyActor {
    let env = make_training_env(&parse_variants(env).unwrap()).unwrap();
    let (actor, critic) = build(&PolicySpec::mlp(&cfg.hidden), &env, &cfg.hidden, seed).unwrap();
    let mut ppo = Ppo::new(actor, critic, env, cfg.clone(), seed, steps).unwrap();
    while ppo.steps_done() < steps {
        ppo.iterate().unwrap();
    }
    assert_eq!(
        ppo.steps_done(),
        steps.div_ceil(cfg.buffer_size as u64) * cfg.buffer_size as u64
    );
    ppo.actor
}

/// Train and evaluate greedily; returns the result and the seconds taken.
fn train_and_eval(env: &str, steps: u64, seed: u64, cfg: &PpoConfig, episodes: usize) -> (VariantResult, f64) {
    let t = Instant::now();
    let mut actor = train(env, steps, seed, cfg);
    let r = evaluate(&mut actor, &EnvSpec::parse(env).unwrap(), episodes, 0);
    (r, t.elapsed().as_secs_f64())
}

/// `f` of every seed, on two threads (the machine has two cores; each training run is
/// single-threaded), in seed order.
fn per_seed<T: Send>(seeds: &[u64], f: impl Fn(u64) -> T + Sync) -> Vec<T> {
    let next = AtomicUsize::new(0);
    let out = Mutex::new((0..seeds.len()).map(|_| None).collect::<Vec<Option<T>>>());
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&seed) = seeds.get(i) else { break };
                    let r = f(seed);
                    out.lock().unwrap()[i] = Some(r);
                }
            });
        }
    });
    out.into_inner()
        .unwrap()
        .into_iter()
        .map(|r| r.expect("every seed ran"))
        .collect()
}

/// CartPole-v1: greedy mean return ≥ 475 over 100 episodes after 200k steps, for at least 4 of
/// 5 seeds (issue 3; SB3 reaches 500 at 100k steps).
#[test]
fn cartpole_reaches_475_within_200k_steps() {
    let t = Instant::now();
    let cfg = PpoConfig::default();
    let results = per_seed(&[0, 1, 2, 3, 4], |seed| {
        train_and_eval("cartpole", 200_000, seed, &cfg, 100)
    });
    for (seed, (r, secs)) in results.iter().enumerate() {
        eprintln!(
            "cartpole seed {seed}: greedy mean return {:.1}, success {:.2} ({secs:.1} s)",
            r.mean_return, r.success_rate
        );
        assert_eq!(r.episodes, 100);
        // CartPole pays +1 per step: the return is the episode length.
        assert!((r.mean_return - r.mean_steps).abs() < 1e-9);
    }
    let good = results.iter().filter(|(r, _)| r.mean_return >= 475.0).count();
    eprintln!(
        "cartpole: {good} of 5 seeds ≥ 475 in {:.1} s",
        t.elapsed().as_secs_f64()
    );
    assert!(good >= 4, "only {good} of 5 seeds reached a greedy mean return of 475");
}

/// Train `env` with `cfg` for `steps` from each seed (in parallel) and assert each is solved
/// greedily in exactly the optimum over 10 episodes.
fn assert_solved(env: &str, steps: u64, seeds: &[u64], cfg: &PpoConfig) {
    let t = Instant::now();
    let results = per_seed(seeds, |seed| train_and_eval(env, steps, seed, cfg, 10));
    for (&seed, (r, secs)) in seeds.iter().zip(&results) {
        eprintln!(
            "{env} seed {seed}, {steps} steps: mean steps {:.1} (optimal {:?}), success {:.2}, return {:.1} ({secs:.1} s)",
            r.mean_steps, r.optimal_steps, r.success_rate, r.mean_return
        );
    }
    eprintln!("{env}: {:.1} s in all", t.elapsed().as_secs_f64());
    for (&seed, (r, _)) in seeds.iter().zip(&results) {
        assert_eq!(r.episodes, 10);
        assert_eq!(r.success_rate, 1.0, "{env} seed {seed}: not solved greedily: {r:?}");
        assert_eq!(
            Some(r.mean_steps),
            r.optimal_steps,
            "{env} seed {seed}: solved, but not optimally: {r:?}"
        );
    }
}

/// Hanoi-3 (optimum 7 moves). With the default learning rates (3e-4) PPO reliably *solves*
/// Hanoi-3 but mostly settles on an 8-10-move solution once the entropy has collapsed (a local
/// optimum: 7 moves earn strictly more). Measured greedy steps at 100k steps, seeds 0-7:
/// 9, 10, 7, 10, 10, 7, 9, 8 (2 of 8 optimal). A higher actor learning rate finds the optimum
/// before the policy becomes deterministic: actor_lr 1e-3 gives exactly 7 moves for all of seeds
/// 0-9 at 100k steps (actor and critic lr 1e-3: 9 of 10 at 100k, 8 of 10 at 150k; actor and
/// critic 1e-3 with ent_coef 0.05: 10 of 10 at 100k).
#[test]
fn hanoi_3_solved_optimally() {
    let cfg = PpoConfig {
        actor_lr: 1e-3,
        ..PpoConfig::default()
    };
    assert_solved("hanoi:3", 100_000, &[0, 1, 2], &cfg);
}

/// Stacking-2 in the `fixed` layout (one start state; optimum 9 steps) with the defaults. Measured, seeds 0-5: greedy-optimal for 0 of 6
/// at 40k and 1 of 6 at 50k steps (the others still loop until the 500-step limit), 6 of 6 at
/// 60k and at 80k; the test uses 80k for a margin.
#[test]
fn stacking_2_solved_optimally() {
    assert_solved("stacking:2:fixed", 80_000, &[0, 1, 2], &PpoConfig::default());
}

/// Hiking-2 in the `fixed` layout (one start state; optimum 5 steps) with the defaults. Measured, seeds 0-5: greedy-optimal for 1 of 6 at
/// 40k, 4 of 6 at 50k, 6 of 6 at 60k and at 80k; the test uses 80k for a margin.
#[test]
fn hiking_2_solved_optimally() {
    assert_solved("hiking:2:fixed", 80_000, &[0, 1, 2], &PpoConfig::default());
}

/// One policy on the mixture of Stacking 1–3 (`route-nested`, one start state each; optima 2, 4
/// and 6 steps), each episode playing the variant its seed draws: it must tell the variants
/// apart and solve each. Measured, seeds 0-5: 0 of 6 solve all three at 30k steps, 6 of 6 at 50k
/// and at 80k; the test uses 80k for a margin.
#[test]
fn one_policy_solves_each_variant_of_a_mixture_optimally() {
    let cfg = PpoConfig::default();
    let results = per_seed(&[0, 1, 2], |seed| {
        let mut actor = train("stacking:1-3:route-nested", 80_000, seed, &cfg);
        let specs = parse_variants("stacking:1-3:route-nested").unwrap();
        specs.iter().map(|s| evaluate(&mut actor, s, 10, 0)).collect::<Vec<_>>()
    });
    for (seed, per_variant) in results.iter().enumerate() {
        let steps: Vec<f64> = per_variant.iter().map(|r| r.mean_steps).collect();
        assert_eq!(steps, [2.0, 4.0, 6.0], "seed {seed}: {per_variant:?}");
    }
}
