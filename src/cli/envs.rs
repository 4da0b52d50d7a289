//! `metaprl envs`, `show` and `solve`.

use crate::cli::out::outln;
use crate::env::{Env, EnvSpec, Family};
use anyhow::{Context, Result, bail};

pub fn list() -> Result<()> {
    outln!(
        "{:<9} {:<60} {:>4} {:>7} {:>6} {:>6}  actions",
        "family",
        "variants",
        "obs",
        "actions",
        "train",
        "eval"
    )?;
    for family in Family::ALL {
        let (lo, _) = family.sizes();
        let env = EnvSpec::parse(&format!("{}:{lo}", family.name()))
            .or_else(|_| EnvSpec::parse(family.name()))?
            .make();
        let range = |(a, b): (usize, usize)| if a == 0 { "-".to_string() } else { format!("{a}-{b}") };
        outln!(
            "{:<9} {:<60} {:>4} {:>7} {:>6} {:>6}  {}",
            family.name(),
            family.usage(),
            env.obs_dim(),
            env.n_actions(),
            range(family.train_sizes()),
            range(family.eval_sizes()),
            env.action_names().join(" ")
        )?;
    }
    outln!("\nA spec names one variant (hanoi:7) or several (stacking:1-4, hiking:1,3,5).")?;
    outln!(
        "The third part is Hanoi's goal (any: B or C, the default; b: B only) or a layout. Stacking: route \
         (default; the plates on a random subset of eight route cells), route-nested (the first k route cells), \
         fixed, random. Hiking: trail (default; the stars on a random subset of eight trail slots, at most 8 \
         stars), trail-nested, fixed, random. The nested layouts are the figures'; fixed and random are the \
         turn-1 layouts, on which programs trained on 1-4 cannot be expected to generalise (README)."
    )?;
    Ok(())
}

fn start(spec: &str, seed: u64) -> Result<(EnvSpec, crate::env::AnyEnv, Vec<f32>)> {
    let spec = EnvSpec::parse(spec)?;
    let mut env = spec.make();
    let mut obs = vec![0.0; env.obs_dim()];
    env.reset(seed, &mut obs);
    Ok((spec, env, obs))
}

pub fn show(spec: &str, seed: u64) -> Result<()> {
    let (spec, env, obs) = start(spec, seed)?;
    outln!(
        "{spec}: observation 1x{}, {} actions, episodes truncated at {} steps",
        env.obs_dim(),
        env.n_actions(),
        env.max_episode_steps()
    )?;
    outln!("\n{}", env.render())?;
    outln!("observation:")?;
    let names = env.feature_names();
    let width = names.iter().map(|n| n.len()).max().unwrap_or(0);
    let per_line = if obs.len() > 10 { 5 } else { 3 };
    for (chunk_names, chunk_obs) in names.chunks(per_line).zip(obs.chunks(per_line)) {
        let cells: Vec<String> = chunk_names
            .iter()
            .zip(chunk_obs)
            .map(|(n, v)| format!("{n:>width$} {v:>7.4}"))
            .collect();
        outln!("  {}", cells.join("   "))?;
    }
    let actions: Vec<String> = env
        .action_names()
        .iter()
        .enumerate()
        .map(|(i, a)| format!("{i} {a}"))
        .collect();
    outln!("actions: {}", actions.join(", "))?;
    match env.optimal_steps() {
        Some(n) => outln!("optimal steps: {n}")?,
        None => outln!(
            "optimal steps: none computed (the best return is the {}-step limit)",
            env.max_episode_steps()
        )?,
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
            outln!("{steps:>5}  {:<8} reward {:+}", names[a], s.reward)?;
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
        outln!("{out}")?;
    } else {
        outln!("\n{}", env.render())?;
        outln!("optimal steps: {optimal}  return: {total}")?;
    }
    Ok(())
}
