//! The reproduction's written outputs: `eval.csv`, the figures, `programs/` and `report.md`.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

use anyhow::{Context, Result};

use super::plot::{Series, steps_figure};
use crate::env::Family;
use crate::experiment::eval::VariantResult;
use crate::experiment::reproduce::{Profile, RunPlan, RunResult, eval_csv};

/// Per variant size: (mean steps, success rate, runs averaged).
type BySize = BTreeMap<usize, (f64, f64, usize)>;

/// Mean over seeds of (mean steps, success rate) per label and variant size, in plan order.
fn aggregate(results: &[&RunResult], zero_shot: bool) -> Vec<(String, BySize)> {
    let mut out: Vec<(String, BySize)> = Vec::new();
    for r in results {
        let rows: &[VariantResult] = if zero_shot { &r.zero_shot } else { &r.few_shot };
        let pos = out.iter().position(|(l, _)| *l == r.label).unwrap_or_else(|| {
            out.push((r.label.clone(), BTreeMap::new()));
            out.len() - 1
        });
        for v in rows {
            let size: usize = v.variant.rsplit(':').next().and_then(|s| s.parse().ok()).unwrap_or(0);
            let e = out[pos].1.entry(size).or_insert((0.0, 0.0, 0));
            e.0 += v.mean_steps;
            e.1 += v.success_rate;
            e.2 += 1;
        }
    }
    for (_, m) in &mut out {
        for e in m.values_mut() {
            e.0 /= e.2 as f64;
            e.1 /= e.2 as f64;
        }
    }
    out
}

fn optimum(results: &[&RunResult]) -> BTreeMap<usize, f64> {
    let mut m = BTreeMap::new();
    if let Some(r) = results.first() {
        for v in &r.zero_shot {
            let size: usize = v.variant.rsplit(':').next().and_then(|s| s.parse().ok()).unwrap_or(0);
            if let Some(o) = v.optimal_steps {
                m.insert(size, o);
            }
        }
    }
    m
}

fn table(agg: &[(String, BySize)], opt: &BTreeMap<usize, f64>, unit: &str) -> String {
    let mut s = format!("| {unit} | optimum |");
    for (label, _) in agg {
        let _ = write!(s, " {label} |");
    }
    s += "\n|---|---|";
    s += &"---|".repeat(agg.len());
    s += "\n";
    for (size, o) in opt {
        let _ = write!(s, "| {size} | {o:.0} |");
        for (_, m) in agg {
            match m.get(size) {
                Some((steps, success, _)) => {
                    let _ = write!(s, " {steps:.1} ({:.0} %) |", 100.0 * success);
                }
                None => s += " - |",
            }
        }
        s += "\n";
    }
    s
}

/// Write everything a reproduction produces into `out`.
pub fn write_report(
    out: &Path,
    plan: &[RunPlan],
    results: &[RunResult],
    profile: Profile,
    wall_seconds: f64,
) -> Result<()> {
    std::fs::write(out.join("eval.csv"), eval_csv(results))
        .with_context(|| format!("writing {}/eval.csv", out.display()))?;
    let programs = out.join("programs");
    std::fs::create_dir_all(&programs)?;
    let mut md = String::from("# metaprl reproduction\n\n");
    let total_steps: u64 = results.iter().map(|r| r.train_steps).sum();
    let _ = writeln!(
        md,
        "Profile `{profile:?}`; {} runs; {total_steps} training steps; wall time {wall_seconds:.0} s (this invocation).\n",
        results.len()
    );
    md += "Cells give mean steps per episode over seeds and 10 greedy episodes (success rate in brackets); an \
           episode that never finishes counts its step limit. Zero-shot: the trained policy as it is. Few-shot: \
           first adapted with PPO on the evaluated variant.\n\n";
    let families: Vec<Family> = Family::ALL
        .into_iter()
        .filter(|f| results.iter().any(|r| r.family == f.name()))
        .collect();
    for family in families {
        let rs: Vec<&RunResult> = results.iter().filter(|r| r.family == family.name()).collect();
        let unit = format!("number of {}", family.unit().unwrap_or("variants"));
        let opt = optimum(&rs);
        let _ = writeln!(md, "## {}\n", family.name());
        for (zero, suffix, title) in [(true, "", "zero-shot"), (false, "-few-shot", "few-shot")] {
            let agg = aggregate(&rs, zero);
            let series: Vec<Series> = agg
                .iter()
                .map(|(l, m)| Series {
                    name: l.clone(),
                    points: m.iter().map(|(s, v)| (*s, v.0)).collect(),
                })
                .collect();
            let stem = format!("{}{suffix}", family.name());
            let limit = rs
                .iter()
                .flat_map(|r| r.zero_shot.iter())
                .map(|v| v.mean_steps)
                .fold(500.0f64, f64::max);
            steps_figure(
                &out.join(&stem),
                &format!("{} ({title})", family.name()),
                &unit,
                &series,
                &opt.iter().map(|(s, o)| (*s, *o)).collect::<Vec<_>>(),
                limit,
            )?;
            let _ = writeln!(
                md,
                "### {title}\n\n![{stem}]({stem}.svg)\n\n{}",
                table(&agg, &opt, &unit)
            );
        }
    }
    md += "## Programs\n\n";
    for r in results {
        if let Some(p) = &r.program {
            std::fs::write(programs.join(format!("{}.txt", r.id)), p)?;
            let _ = writeln!(md, "### {} (`programs/{}.txt`)\n\n```\n{p}```\n", r.id, r.id);
        }
    }
    md +=
        "## Runs\n\n| run | policy | training steps | training s | steps/s | few-shot s |\n|---|---|---|---|---|---|\n";
    for r in results {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.1} | {:.0} | {:.1} |",
            r.id,
            r.label,
            r.train_steps,
            r.train_seconds,
            r.train_steps as f64 / r.train_seconds.max(1e-9),
            r.adapt_seconds
        );
    }
    md += "\n## Configurations\n\nThe resolved configuration of each method (first seed), as `metaprl train --config` reads it.\n\n";
    let mut seen = Vec::new();
    for p in plan {
        let key = (p.cfg.method, p.family);
        if p.cfg.seed == 0 && !seen.contains(&key) {
            seen.push(key);
            let _ = writeln!(
                md,
                "### {} on {}\n\n```toml\n{}```\n",
                p.label,
                p.cfg.env,
                toml::to_string(&p.cfg)?
            );
        }
    }
    std::fs::write(out.join("report.md"), md).with_context(|| format!("writing {}/report.md", out.display()))?;
    Ok(())
}
