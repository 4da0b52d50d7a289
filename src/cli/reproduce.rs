//! `metaprl reproduce`.

use std::path::PathBuf;
use std::time::Instant;

use crate::cli::out::outln;
use anyhow::Result;
use metaprl::env::Family;
use metaprl::experiment::reproduce::{Profile, default_out, plan, run_all, total_steps};
use metaprl::experiment::train::progress_bar;
use metaprl::experiment::user_error;
use metaprl::report::markdown::write_report;

pub fn reproduce(profile: Profile, envs: &[String], seeds: u64, out: Option<PathBuf>, jobs: usize) -> Result<()> {
    let families = envs
        .iter()
        .map(|name| {
            Family::ALL
                .into_iter()
                .find(|f| f.name() == name.trim() && *f != Family::CartPole)
                .ok_or_else(|| {
                    user_error(format!(
                        "unknown environment family '{name}': valid are hanoi, stacking, hiking"
                    ))
                })
        })
        .collect::<Result<Vec<_>>>()?;
    if seeds == 0 || jobs == 0 {
        return Err(user_error("--seeds and --jobs must be at least 1"));
    }
    let out = out.unwrap_or_else(|| default_out(profile));
    let plan = plan(profile, &families, seeds);
    let few_shot = profile.budgets().few_shot;
    eprintln!(
        "reproducing ({profile:?}): {} runs on {} job(s) into {}",
        plan.len(),
        jobs,
        out.display()
    );
    let bar = progress_bar(total_steps(&plan, few_shot), "reproduce");
    let start = Instant::now();
    let results = run_all(&plan, &out, few_shot, jobs, &bar);
    bar.finish_and_clear();
    let results = results?;
    let wall = start.elapsed().as_secs_f64();
    write_report(&out, &plan, &results, profile, wall)?;
    outln!(
        "done in {wall:.0} s: {}/eval.csv, {}/report.md, figures {}",
        out.display(),
        out.display(),
        families
            .iter()
            .map(|f| format!("{}/{}.png", out.display(), f.name()))
            .collect::<Vec<_>>()
            .join(", ")
    )?;
    Ok(())
}
