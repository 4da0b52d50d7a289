//! `metaprl reproduce`.

use std::path::PathBuf;
use std::time::Instant;

use crate::cli::out::outln;
use crate::experiment::config::Method;
use crate::experiment::lock::{Mode, lock_dir};
use crate::experiment::reproduce::{
    DEFAULT_METHODS, PlanSpec, Profile, claim, collect, default_out, family_named, plan, run_all, run_single,
    settings_grid, total_steps,
};
use crate::experiment::run::progress_bar;
use crate::experiment::user_error;
use crate::report::markdown::write_report;
use anyhow::Result;

/// `metaprl reproduce`.
#[derive(Clone, Debug, clap::Args)]
pub struct ReproduceArgs {
    /// quick: the main job, the paper's budgets on one seed of Hiking (minutes); paper: the
    /// paper's budgets, every family, five seeds (hours).
    #[arg(long, value_enum, default_value = "quick")]
    pub profile: Profile,
    /// Environment families [default: hiking for the quick profile, else hanoi,stacking,hiking].
    #[arg(long, value_delimiter = ',')]
    pub envs: Vec<String>,
    /// Methods [default: ppo (one per training variant), reptile-ppo, reptile-prl, reptile-prl-gru;
    /// the paper and smoke profiles add ppo-scratch (few-shot only), ppo-mix, recurrent-ppo,
    /// program-search].
    #[arg(long, value_enum, value_delimiter = ',')]
    pub methods: Vec<Method>,
    /// Seeds per method: first-seed, first-seed + 1, … [default: 5 for the paper profile, 1
    /// for the others].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1000))]
    pub seeds: Option<u64>,
    /// The first seed.
    #[arg(long, default_value_t = 0, value_parser = crate::experiment::config::seed_parser())]
    pub first_seed: u64,
    /// A study: `[method.]section.key=v1,v2,…` (e.g. reptile-prl.ppo.actor_lr=1e-3,3e-3 or
    /// program.uniform_depth_prior=true,false); several --set make the grid of their values.
    #[arg(long)]
    pub set: Vec<String>,
    /// Output directory [default: runs/reproduce-PROFILE]; the same one resumes.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Independent runs at once (each on one thread).
    #[arg(long, default_value_t = 2, value_parser = crate::experiment::bounds::bounded(1, 256))]
    pub jobs: usize,
    /// The training variants' layout (stacking: route, route-nested, fixed, random; hiking:
    /// trail, trail-nested, fixed, random) or goal (hanoi: any, b) [default: route, trail,
    /// any]. Evaluation takes its nested and random layouts from it.
    #[arg(long = "layout", value_name = "LAYOUT_OR_GOAL")]
    pub option: Option<String>,
    /// Write plan.json and list the run ids, one per line (to run them elsewhere with --run).
    #[arg(long, conflicts_with_all = ["run", "collect"])]
    pub plan_only: bool,
    /// Run only this run of the plan (an id from --plan-only).
    #[arg(long, conflicts_with = "collect")]
    pub run: Option<String>,
    /// Assemble eval.csv, the figures and report.md from the finished runs only.
    #[arg(long)]
    pub collect: bool,
}

pub fn reproduce(req: ReproduceArgs) -> Result<()> {
    let mut families: Vec<String> = Vec::new();
    let envs: Vec<String> = if req.envs.is_empty() {
        req.profile.default_families().iter().map(|s| s.to_string()).collect()
    } else {
        req.envs.clone()
    };
    for name in &envs {
        let name = family_named(name)?.name().to_string();
        // `--envs hanoi,hanoi` means hanoi once.
        if !families.contains(&name) {
            families.push(name);
        }
    }
    let mut methods = if req.methods.is_empty() && req.profile == Profile::Quick {
        // The main job: the paper's four methods (the others would double its time).
        DEFAULT_METHODS[..4].to_vec()
    } else if req.methods.is_empty() {
        DEFAULT_METHODS.to_vec()
    } else {
        req.methods.clone()
    };
    methods.dedup();
    if !(1..=256).contains(&req.jobs) {
        return Err(user_error("--jobs must be between 1 and 256"));
    }
    let seeds: Vec<u64> = (0..req.seeds.unwrap_or(req.profile.default_seeds()))
        .map(|i| req.first_seed.checked_add(i))
        .collect::<Option<_>>()
        .filter(|s: &Vec<u64>| s.iter().all(|&s| s <= crate::experiment::config::MAX_U64_SETTING))
        .ok_or_else(|| user_error("--first-seed + --seeds exceeds the largest seed, 2⁶³ − 1"))?;
    let spec = PlanSpec {
        profile: req.profile,
        families,
        methods,
        seeds,
        settings: settings_grid(&req.set)?,
        option: req.option.clone(),
    };
    let plan = plan(&spec)?;
    let out = req.out.unwrap_or_else(|| default_out(req.profile));
    // A whole reproduction writes the directory alone; `--run` workers of one plan (and
    // `--plan-only`, `--collect`) share it, each run's own directory locked by its worker.
    let whole = !(req.plan_only || req.collect || req.run.is_some());
    let (mode, what) = if whole {
        (Mode::Exclusive, "reproduce into")
    } else {
        (Mode::Shared, "work in")
    };
    let _lock = lock_dir(&out, mode, what)?;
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
            .map(|f| format!("{}/{f}.svg", out.display()))
            .collect::<Vec<_>>()
            .join(", ")
    )
}

/// `metaprl goals DIR`.
pub fn goals(dir: &std::path::Path) -> anyhow::Result<()> {
    let path = dir.join("eval.csv");
    let csv = std::fs::read_to_string(&path).map_err(|e| {
        crate::experiment::user_error(format!(
            "{}: cannot read it ({e}): give the output directory of `metaprl reproduce`",
            path.display()
        ))
    })?;
    let table = crate::report::goals::table(&csv)
        .map_err(|e| crate::experiment::user_error(format!("{}: {e:#}", path.display())))?;
    crate::cli::out::out!("{table}")?;
    Ok(())
}
