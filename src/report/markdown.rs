//! The reproduction's written outputs: `eval.csv`, the figures, `programs/` and `report.md`.

use std::fmt::Write;
use std::path::Path;

use anyhow::{Context, Result};

use super::plot::{Point, Series, steps_figure};
use super::summary::{BySize, EvalRow, Mode, eval_csv, generalisation, optimum, rows, setting_name};
use crate::env::Family;
use crate::experiment::reproduce::{PlanSpec, RunPlan, RunResult};

/// A markdown table of mean steps (min–max over seeds) and success per label and size.
fn table(agg: &BySize, opt: &std::collections::BTreeMap<usize, f64>, unit: &str) -> String {
    let mut s = format!("| {unit} | optimum |");
    for (label, _) in agg {
        let _ = write!(s, " {label} |");
    }
    s += "\n|---|---|";
    s += &"---|".repeat(agg.len());
    s += "\n";
    for (size, o) in opt {
        let _ = write!(s, "| {size} | {o:.1} |");
        for (_, m) in agg {
            match m.get(size) {
                Some((steps, success)) => {
                    let _ = write!(s, " {} ({:.0} %) |", steps.show(1), 100.0 * success.mean);
                }
                None => s += " - |",
            }
        }
        s += "\n";
    }
    s
}

/// The figure of one family, setting and mode: nested layout, mean over seeds, min–max bands
/// for the lines `band` picks, the optimum dashed (SPEC §4).
fn figure(
    out: &Path,
    (stem, title): (&str, &str),
    unit: &str,
    agg: &BySize,
    opt: &[(usize, f64)],
    limit: f64,
    band: &dyn Fn(&str) -> bool,
) -> Result<()> {
    let series: Vec<Series> = agg
        .iter()
        .map(|(l, m)| Series {
            band: band(l),
            name: l.clone(),
            points: m
                .iter()
                .map(|(&x, (steps, _))| Point {
                    x,
                    mean: steps.mean,
                    min: steps.min,
                    max: steps.max,
                })
                .collect(),
        })
        .collect();
    steps_figure(&out.join(stem), title, unit, &series, opt, limit)?;
    Ok(())
}

/// The sizes generalisation is judged on: the unseen evaluation variants (5 and up).
fn unseen(family: Family) -> (usize, usize) {
    (family.train_sizes().1 + 1, family.eval_sizes().1)
}

/// The study table: per setting, family and label, zero-shot steps/optimal and success on the
/// unseen variants, nested and random layouts, mean (min–max) over seeds.
fn study_table(spec: &PlanSpec, rows: &[EvalRow], families: &[Family]) -> String {
    let mut s = String::from(
        "| setting | env | policy | steps/optimal, nested | success, nested | steps/optimal, random | success, random |\n\
         |---|---|---|---|---|---|---|\n",
    );
    for setting in 0..spec.settings.len() {
        for &family in families {
            let mut labels: Vec<&str> = Vec::new();
            for r in rows.iter().filter(|r| r.setting == setting && r.family == family) {
                if !labels.contains(&r.label.as_str()) {
                    labels.push(&r.label);
                }
            }
            for label in labels {
                let cell = |layout: &str| match generalisation(rows, setting, family, label, layout, unseen(family)) {
                    Some((ratio, success)) => (ratio.show(3), success.show(2)),
                    None => ("-".into(), "-".into()),
                };
                let ((rn, sn), (rr, sr)) = (cell("nested"), cell("random"));
                let _ = writeln!(
                    s,
                    "| {} | {} {}–{} | {label} | {rn} | {sn} | {rr} | {sr} |",
                    setting_name(spec, setting),
                    family.name(),
                    unseen(family).0,
                    unseen(family).1
                );
            }
        }
    }
    s
}

/// Write everything a reproduction produces into `out`.
pub fn write_report(
    out: &Path,
    spec: &PlanSpec,
    plan: &[RunPlan],
    results: &[RunResult],
    wall_seconds: Option<f64>,
) -> Result<()> {
    let rows = rows(plan, results);
    let csv = eval_csv(spec, &rows);
    std::fs::write(out.join("eval.csv"), &csv).with_context(|| format!("writing {}/eval.csv", out.display()))?;
    let programs = out.join("programs");
    std::fs::create_dir_all(&programs)?;
    let mut md = String::from("# metaprl reproduction\n\n");
    let total_steps: u64 = results.iter().map(|r| r.train_steps).sum();
    let wall = wall_seconds.map_or(String::new(), |w| format!("; wall time {w:.0} s (this invocation)"));
    let _ = writeln!(
        md,
        "Plan: {}. {} runs; {total_steps} training steps{wall}.\n",
        crate::experiment::reproduce::describe(spec),
        results.len()
    );
    // The goals first: whether the policies generalise, as `metaprl goals` computes it (a row
    // per method and setting when a study sweeps settings).
    if !results.is_empty() {
        md += "## Goals (`metaprl goals`)\n\n";
        md += &super::goals::table(&csv)?;
        md += "\n";
    }
    md += "Cells give mean steps per episode over 10 greedy episodes, as the mean over seeds with the min–max \
           range over seeds in brackets, and the mean success rate; an episode that never finishes counts its \
           step limit. Zero-shot: the trained policy as it is. Few-shot: first adapted with PPO on the evaluated \
           variant. Nested: the figure's layout (variant k+1 extends variant k); random: random subsets from \
           evaluation seeds that no training episode uses (SPEC §4). Per-seed numbers are in `eval.csv`.\n\n";
    let families: Vec<Family> = Family::ALL
        .into_iter()
        .filter(|f| results.iter().any(|r| r.family == f.name()))
        .collect();
    if spec.settings.len() > 1 {
        md += "## Study: zero-shot on the unseen variants\n\n";
        md += &study_table(spec, &rows, &families);
        md += "\n";
    }
    for setting in 0..spec.settings.len() {
        let table = super::comparison::comparison(&rows, setting, &families);
        if !table.is_empty() {
            let tag = if spec.settings.len() > 1 {
                format!(" — setting {setting}: {}", setting_name(spec, setting))
            } else {
                String::new()
            };
            let _ = writeln!(
                md,
                "## Neural policies against programs: zero-shot on the unseen variants{tag}\n"
            );
            md += &table;
            md += "\n";
        }
    }
    for setting in 0..spec.settings.len() {
        let tag = if spec.settings.len() > 1 {
            format!(" — setting {setting}: {}", setting_name(spec, setting))
        } else {
            String::new()
        };
        for &family in &families {
            let unit = format!("number of {}", family.unit().unwrap_or("variants"));
            // Bands for the programs' lines only: the spread over seeds is what their claim is
            // about, and seven overlapping bands cannot be read.
            let is_program = |label: &str| {
                plan.iter().any(|p| {
                    p.label == label
                        && (p.cfg.method.is_program()
                            || (p.cfg.method == crate::experiment::config::Method::Imitate
                                && p.cfg.imitate.policy != crate::algo::ImitatePolicy::Mlp))
                })
            };
            let _ = writeln!(md, "## {}{tag}\n", family.name());
            let limit = rows
                .iter()
                .filter(|r| r.family == family)
                .map(|r| r.mean_steps)
                .fold(500.0f64, f64::max);
            for layout in ["nested", "random"] {
                let opt = optimum(&rows, family, layout);
                if opt.is_empty() {
                    continue;
                }
                let opt_points: Vec<(usize, f64)> = opt.iter().map(|(s, o)| (*s, *o)).collect();
                for mode in [Mode::ZeroShot, Mode::FewShot] {
                    let agg = super::summary::by_size(&rows, setting, family, layout, mode);
                    if agg.is_empty() {
                        continue;
                    }
                    let title = format!("{} ({}, {layout})", family.name(), mode.name());
                    let _ = writeln!(md, "### {title}\n");
                    if layout == "nested" {
                        let suffix = if mode == Mode::FewShot { "-few-shot" } else { "" };
                        let setting_suffix = if spec.settings.len() > 1 {
                            format!("-setting{setting}")
                        } else {
                            String::new()
                        };
                        let stem = format!("{}{suffix}{setting_suffix}", family.name());
                        figure(out, (&stem, &title), &unit, &agg, &opt_points, limit, &is_program)?;
                        let _ = writeln!(md, "![{stem}]({stem}.svg)\n");
                    }
                    md += &table(&agg, &opt, &unit);
                    md += "\n";
                }
            }
        }
    }
    md += "## Programs\n\n";
    for r in results {
        if let Some(p) = &r.program {
            std::fs::write(programs.join(format!("{}.txt", r.id)), p)?;
            let _ = writeln!(md, "### {} (`programs/{}.txt`)\n\n```\n{p}```\n", r.id, r.id);
        }
    }
    md += "## Runs\n\nProgram terms: the size of the program as saved (weighted terms, `metaprl program`'s header); \
           crisp agreement: the share of the training variants' states the simplification checked on which the \
           trained program's crisp and soft readings act alike.\n\n\
           | run | policy | training steps | training s | steps/s | few-shot s | program terms | crisp agreement |\n\
           |---|---|---|---|---|---|---|---|\n";
    for r in results {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.1} | {:.0} | {:.1} | {} | {} |",
            r.id,
            r.label,
            r.train_steps,
            r.train_seconds,
            r.train_steps as f64 / r.train_seconds.max(1e-9),
            r.adapt_seconds,
            r.program_size.map_or("–".into(), |n| n.to_string()),
            r.crisp_agreement.map_or("–".into(), |a| format!("{:.1}%", 100.0 * a))
        );
    }
    md += "\n## Configurations\n\nThe resolved configuration of each method (first seed, each setting), as \
           `metaprl train --config` reads it.\n\n";
    let mut seen = Vec::new();
    for p in plan {
        let key = (p.cfg.method, p.family, p.id.split("-x").nth(1).map(str::to_string));
        if p.cfg.seed == spec.seeds[0] && !seen.contains(&key) {
            seen.push(key);
            let _ = writeln!(
                md,
                "### {} on {} (`{}`)\n\n```toml\n{}```\n",
                p.label,
                p.cfg.env,
                p.id,
                toml::to_string(&p.cfg)?
            );
        }
    }
    std::fs::write(out.join("report.md"), md).with_context(|| format!("writing {}/report.md", out.display()))?;
    Ok(())
}
