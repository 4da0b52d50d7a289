//! `metaprl envs`, `show` and `solve`.

use anyhow::{Context, Result, bail};
use metaprl::env::{Env, EnvSpec, Family};

pub fn list() -> Result<()> {
    println!(
        "{:<9} {:<36} {:>7} {:>7} {:>6} {:>6}  actions",
        "family", "variants", "obs", "actions", "train", "eval"
    );
    for family in Family::ALL {
        let (lo, _) = family.sizes();
        let env = EnvSpec {
            family,
            size: lo,
            layout: Default::default(),
        }
        .make();
        let range = |(a, b): (usize, usize)| if a == 0 { "-".to_string() } else { format!("{a}-{b}") };
        println!(
            "{:<9} {:<36} {:>7} {:>7} {:>6} {:>6}  {}",
            family.name(),
            family.usage(),
            env.obs_dim(),
            env.n_actions(),
            range(family.train_sizes()),
            range(family.eval_sizes()),
            env.action_names().join(" ")
        );
    }
    println!("\nA spec names one variant (hanoi:7) or several (stacking:1-4, hiking:1,3,5).");
    println!("Stacking and hiking take a layout: stacking:5 (fixed, nested) or stacking:5:random.");
    Ok(())
}

fn start(spec: &str, seed: u64) -> Result<(EnvSpec, metaprl::env::AnyEnv, Vec<f32>)> {
    let spec = EnvSpec::parse(spec)?;
    let mut env = spec.make();
    let mut obs = vec![0.0; env.obs_dim()];
    env.reset(seed, &mut obs);
    Ok((spec, env, obs))
}

pub fn show(spec: &str, seed: u64) -> Result<()> {
    let (spec, env, obs) = start(spec, seed)?;
    println!(
        "{spec}: observation 1x{}, {} actions, episodes truncated at {} steps",
        env.obs_dim(),
        env.n_actions(),
        env.max_episode_steps()
    );
    println!("\n{}", env.render());
    println!("observation:");
    let names = env.feature_names();
    let width = names.iter().map(|n| n.len()).max().unwrap_or(0);
    let per_line = if obs.len() > 10 { 5 } else { 3 };
    for (chunk_names, chunk_obs) in names.chunks(per_line).zip(obs.chunks(per_line)) {
        let cells: Vec<String> = chunk_names
            .iter()
            .zip(chunk_obs)
            .map(|(n, v)| format!("{n:>width$} {v:>7.4}"))
            .collect();
        println!("  {}", cells.join("   "));
    }
    let actions: Vec<String> = env
        .action_names()
        .iter()
        .enumerate()
        .map(|(i, a)| format!("{i} {a}"))
        .collect();
    println!("actions: {}", actions.join(", "));
    match env.optimal_steps() {
        Some(n) => println!("optimal steps: {n}"),
        None => println!(
            "optimal steps: none computed (the best return is the {}-step limit)",
            env.max_episode_steps()
        ),
    }
    Ok(())
}

pub fn solve(spec: &str, seed: u64, json: bool) -> Result<()> {
    let (spec, mut env, mut obs) = start(spec, seed)?;
    let plan = env
        .solve()
        .with_context(|| format!("{spec} has no exact solver (its best return is the step limit)"))?;
    let optimal = env.optimal_steps().unwrap_or(plan.len() as u32);
    let names = env.action_names();
    let (mut total, mut steps, mut terminated) = (0.0f64, 0u32, false);
    for &a in &plan {
        let s = env.step(a, &mut obs);
        total += f64::from(s.reward);
        steps += 1;
        terminated = s.terminated;
        if !json {
            println!("{steps:>5}  {:<8} reward {:+}", names[a], s.reward);
        }
        if s.done() {
            break;
        }
    }
    if !terminated {
        bail!("the solver's plan for {spec} did not complete the task after {steps} steps (a bug: please report it)");
    }
    if json {
        let out = serde_json::json!({
            "env": spec.to_string(),
            "seed": seed,
            "steps": steps,
            "return": total,
            "optimal_steps": optimal,
            "terminated": terminated,
        });
        println!("{out}");
    } else {
        println!("\n{}", env.render());
        println!("optimal steps: {optimal}  return: {total}");
    }
    Ok(())
}
