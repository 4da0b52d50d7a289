//! `metaprl reproduce`.

use std::path::PathBuf;
use std::time::Instant;

use crate::cli::out::outln;
use crate::experiment::config::Method;
use crate::experiment::reproduce::{
    PAPER_METHODS, PlanSpec, Profile, claim, collect, default_out, family_named, plan, run_all, run_single,
    settings_grid, total_steps,
};
use crate::experiment::train::progress_bar;
use crate::experiment::user_error;
use crate::report::markdown::write_report;
use anyhow::Result;

/// What `reproduce` was asked to do.
pub struct Request {
    pub profile: Profile,
    pub envs: Vec<String>,
    pub methods: Vec<Method>,
    pub seeds: u64,
    pub first_seed: u64,
    pub sets: Vec<String>,
    pub out: Option<PathBuf>,
    pub jobs: usize,
    pub option: Option<String>,
    pub plan_only: bool,
    pub run: Option<String>,
    pub collect: bool,
}

pub fn reproduce(req: Request) -> Result<()> {
    let mut families: Vec<String> = Vec::new();
    for name in &req.envs {
        let name = family_named(name)?.name().to_string();
        // `--envs hanoi,hanoi` means hanoi once.
        if !families.contains(&name) {
            families.push(name);
        }
    }
    let mut methods = if req.methods.is_empty() {
        PAPER_METHODS.to_vec()
    } else {
        req.methods.clone()
    };
    methods.dedup();
    if !(1..=256).contains(&req.jobs) {
        return Err(user_error("--jobs must be between 1 and 256"));
    }
    let seeds: Vec<u64> = (0..req.seeds)
        .map(|i| req.first_seed.checked_add(i))
        .collect::<Option<_>>()
        .filter(|s: &Vec<u64>| s.iter().all(|&s| s <= crate::experiment::config::MAX_U64_SETTING))
        .ok_or_else(|| user_error("--first-seed + --seeds exceeds the largest seed, 2⁶³ − 1"))?;
    let spec = PlanSpec {
        profile: req.profile,
        families,
        methods,
        seeds,
        settings: settings_grid(&req.sets)?,
        option: req.option.clone(),
    };
    let plan = plan(&spec)?;
    let out = req.out.unwrap_or_else(|| default_out(req.profile));
    if req.plan_only {
        claim(&out, &spec)?;
        for p in &plan {
            outln!("{}", p.id)?;
        }
        return Ok(());
    }
    let few_shot = req.profile.budgets().few_shot;
    if req.collect {
        let results = collect(&plan, &out)?;
        write_report(&out, &spec, &plan, &results, None)?;
        return outln!(
            "collected {} runs: {}/eval.csv, {}/report.md",
            results.len(),
            out.display(),
            out.display()
        );
    }
    claim(&out, &spec)?;
    if let Some(id) = &req.run {
        let bar = progress_bar(
            total_steps(
                plan.iter()
                    .filter(|p| &p.id == id)
                    .cloned()
                    .collect::<Vec<_>>()
                    .as_slice(),
                few_shot,
            ),
            id,
        );
        let r = run_single(&plan, id, &out, few_shot, &bar);
        bar.finish_and_clear();
        r?;
        return outln!("{id}: finished in {}", out.join("runs").join(id).display());
    }
    eprintln!(
        "reproducing ({}): {} runs on {} job(s) into {}",
        crate::experiment::reproduce::describe(&spec),
        plan.len(),
        req.jobs,
        out.display()
    );
    let bar = progress_bar(total_steps(&plan, few_shot), "reproduce");
    let start = Instant::now();
    let done = run_all(&plan, &out, few_shot, req.jobs, &bar);
    bar.finish_and_clear();
    done?;
    let results = collect(&plan, &out)?;
    let wall = start.elapsed().as_secs_f64();
    write_report(&out, &spec, &plan, &results, Some(wall))?;
    outln!(
        "done in {wall:.0} s: {}/eval.csv, {}/report.md, figures {}",
        out.display(),
        out.display(),
        spec.families
            .iter()
            .map(|f| format!("{}/{f}.png", out.display()))
            .collect::<Vec<_>>()
            .join(", ")
    )
}
