//! `metaprl envs`, `show` and `solve`.

use crate::cli::out::outln;
use crate::env::{Env, EnvSpec, Family};
use anyhow::{Context, Result, bail};

/// How a spec names variants, and what each goal and layout its third part names is and why
/// (SPEC §1.1–§1.3, §4).
const SPECS: &str = "\
A spec names one variant (hanoi:7) or several (stacking:1-4, hiking:1,3,5); a third part names
Hanoi's goal or the layout (hanoi:7:b, stacking:5:random), the default when left out.

Hanoi goals (SPEC §1.1):
  any           the whole tower on B or on C (default): one program is optimal for every n.
  b             the tower on B only: the right first move alternates with the parity of n, which
                nothing in 1-4 reveals.
Stacking layouts (SPEC §1.2):
  route         the k plates on a k-subset of eight route cells, a staircase from the gripper's
                start, drawn from the episode seed (default): every route cell holds a plate in
                some training episode, and one program of the paper's class plays every variant.
  route-nested  the plates on the first k route cells: variant k+1 extends variant k (the figures).
  fixed         the first k cells of one fixed ordering of the 24 non-start cells, nested: the
                cells of plates 5-8 never hold a plate in training, so nothing trained on 1-4 can
                be expected to generalise there.
  random        any k of the 24 non-start cells, drawn from the episode seed: no program of the
                paper's class is known to play every such layout, so none trained on 1-4 can be
                expected to generalise there.
Hiking layouts (SPEC §1.3):
  trail         the m stars on an m-subset of eight slots along one shortest path of the map,
                drawn from the episode seed (default; at most 8 stars): the optimal tour follows
                the trail, so one program plays every variant.
  trail-nested  the stars on the first m trail slots: variant m+1 extends variant m (the figures).
  fixed         the first m cells of one fixed ordering of reachable cells, nested: optimal tours
                reorder as m grows and the cells of stars 5-8 never hold a star in training, so
                nothing trained on 1-4 can be expected to generalise there.
  random        any m reachable cells (up to 10 stars), drawn from the episode seed: optimal tours
                reorder from layout to layout, so nothing trained on 1-4 can be expected to
                generalise there.
fixed and random are kept as harder options. Evaluation plays the nested layouts, and random
route / trail subsets from seeds no training episode uses (SPEC §4).";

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
    outln!("\n{SPECS}")?;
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

#[cfg(test)]
mod tests {
    use super::SPECS;
    use crate::env::Family;

    /// Every goal and layout a spec can name has its own line in `metaprl envs`, in its family's
    /// section ("Stacking layouts (SPEC §1.2):" and the indented lines after it).
    #[test]
    fn envs_describes_every_goal_and_layout() {
        let lines: Vec<&str> = SPECS.lines().collect();
        for family in Family::ALL {
            let name = family.name();
            let title = name[..1].to_uppercase() + &name[1..];
            let Some(start) = lines.iter().position(|l| l.starts_with(&title) && l.ends_with("):")) else {
                assert!(
                    family.options().is_empty(),
                    "{name} has goals or layouts but no section"
                );
                continue;
            };
            let section: Vec<&str> = lines[start + 1..]
                .iter()
                .copied()
                .take_while(|l| l.starts_with("  "))
                .collect();
            for option in family.options() {
                let entry = format!("  {option:<14}");
                assert!(
                    section.iter().any(|l| l.starts_with(&entry)),
                    "{name}:{option} has no line of its own in `metaprl envs`"
                );
            }
        }
    }
}
