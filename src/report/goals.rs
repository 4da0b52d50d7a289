//! The goals table (`metaprl goals DIR`): per method, family and seed, whether a reproduction's
//! policies generalise as the paper claims, judged from its `eval.csv` alone, so that the table
//! the README shows is computed, never typed.
//!
//! A variant is *optimal* when every greedy episode of the zero-shot evaluation (10 per
//! variant, SPEC §4) reaches the goal and the mean steps are the optimum's. A seed meets the
//! goal of Stacking and Hiking when it is optimal on every nested variant 1–8 and, on each unseen
//! variant's held-out layouts (100 fresh route / trail subsets per variant, from seeds no other
//! evaluation uses), succeeds in at least 90 % of the episodes at mean steps at most 1.05 × the
//! optimum; of Hanoi, when it is optimal on every variant 1–10.

use std::collections::BTreeMap;
use std::fmt::Write;

use anyhow::{Context, Result, bail};

/// Held-out success a seed needs on every unseen variant.
pub const MIN_SUCCESS: f64 = 0.9;
/// Mean steps over the optimum a seed may take on the held-out layouts.
pub const MAX_STEPS_RATIO: f64 = 1.05;

/// One line of `eval.csv`, the fields the goals read.
#[derive(Clone, Debug)]
struct Row {
    /// The method, and the study's setting where eval.csv holds more than one
    /// (`metaprl reproduce --set`): each setting's runs are judged apart.
    method: String,
    setting: String,
    family: String,
    variant: usize,
    layout: String,
    seed: u64,
    mode: String,
    mean_steps: f64,
    success: f64,
    optimal: Option<f64>,
}

/// The fields of one CSV line as RFC 4180 writes them (quoted fields, doubled quotes).
fn fields(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quoted, mut chars) = (Vec::new(), String::new(), false, line.chars().peekable());
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            ('"', _) => quoted = !quoted,
            (',', false) => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}

fn parse(csv: &str) -> Result<Vec<Row>> {
    let mut lines = csv.lines();
    let header = fields(lines.next().context("eval.csv is empty")?);
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("eval.csv has no column `{name}`"))
    };
    // Older files have no setting column: one setting.
    let set = header.iter().position(|h| h == "setting");
    let [m, e, v, l, s, mo, st, su, op] = [
        "method",
        "env",
        "variant",
        "layout",
        "seed",
        "mode",
        "mean_steps",
        "success",
        "optimal",
    ]
    .map(col);
    let (m, e, v, l, s, mo, st, su, op) = (m?, e?, v?, l?, s?, mo?, st?, su?, op?);
    lines
        .enumerate()
        .filter(|(_, line)| !line.is_empty())
        .map(|(i, line)| {
            let f = fields(line);
            let get = |c: usize| f.get(c).map(String::as_str).unwrap_or_default();
            let bad = || format!("eval.csv line {}: {line}", i + 2);
            Ok(Row {
                method: get(m).to_string(),
                setting: set.map(get).unwrap_or_default().to_string(),
                family: get(e).to_string(),
                variant: get(v).parse().with_context(bad)?,
                layout: get(l).to_string(),
                seed: get(s).parse().with_context(bad)?,
                mode: get(mo).to_string(),
                mean_steps: get(st).parse().with_context(bad)?,
                success: get(su).parse().with_context(bad)?,
                optimal: match get(op) {
                    "" => None,
                    x => Some(x.parse().with_context(bad)?),
                },
            })
        })
        .collect()
}

/// "1–4, 6, 8" for a sorted list of sizes; "none" for none.
fn ranges(sizes: &[usize]) -> String {
    super::comparison::sizes_text(sizes, ", ")
}

/// Where a method's row goes: the paper's method, the other program methods, the neural
/// baselines, PPO on one variant; a stable sort keeps eval.csv's order within each.
fn rank(label: &str) -> usize {
    const ORDER: [&str; 6] = [
        "ReptilePRL-GRU",
        "ReptilePRL",
        "ProgramSearch",
        "ReptilePPO",
        "PPO-Mix",
        "RecurrentPPO",
    ];
    ORDER
        .iter()
        // The first prefix that fits: "ReptilePRL-GRU (ours)" before "ReptilePRL", "PPO-Mix1to4".
        .position(|p| label.starts_with(p))
        .unwrap_or(ORDER.len())
}

fn optimal(r: &Row) -> bool {
    r.success >= 1.0 && r.optimal.is_some_and(|o| r.mean_steps <= o + 1e-9)
}

/// One seed's cell and whether it meets the family's goal.
fn judge(family: &str, rows: &[&Row]) -> (String, bool) {
    let mut nested: Vec<&&Row> = rows
        .iter()
        .filter(|r| r.mode == "zero-shot" && r.layout == "nested")
        .collect();
    nested.sort_by_key(|r| r.variant);
    let solved: Vec<usize> = nested.iter().filter(|r| optimal(r)).map(|r| r.variant).collect();
    let all_nested = !nested.is_empty() && solved.len() == nested.len();
    let held: Vec<&&Row> = rows.iter().filter(|r| r.mode == "held-out").collect();
    if family == "hanoi" {
        return (ranges(&solved), all_nested);
    }
    if held.is_empty() {
        return (format!("{} · held-out: none", ranges(&solved)), false);
    }
    let worst = held.iter().map(|r| r.success).fold(f64::INFINITY, f64::min);
    let ratio = held
        .iter()
        .filter_map(|r| r.optimal.map(|o| r.mean_steps / o))
        .fold(0.0, f64::max);
    let held_ok = worst >= MIN_SUCCESS && ratio <= MAX_STEPS_RATIO;
    let cell = format!("{} · {worst:.2} at {ratio:.2}×", ranges(&solved));
    (cell, all_nested && held_ok)
}

/// The goals table of a reproduction's `eval.csv` (markdown): a row per method and family, a
/// column per seed, and in how many seeds the goal is met.
pub fn table(csv: &str) -> Result<String> {
    let mut rows = parse(csv)?;
    if rows.is_empty() {
        bail!("eval.csv holds no evaluation");
    }
    if rows.iter().any(|r| r.setting != rows[0].setting) {
        for r in &mut rows {
            r.method = format!("{} · {}", r.method, r.setting);
        }
    }
    // The program methods first, then the neural ones; families in the paper's order.
    let mut methods: Vec<&str> = Vec::new();
    for r in rows.iter().filter(|r| r.mode == "zero-shot") {
        if !methods.contains(&r.method.as_str()) {
            methods.push(&r.method);
        }
    }
    methods.sort_by_key(|m| rank(m));
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Goal per family: Hanoi, optimal on every variant 1–10; Stacking and Hiking, optimal on every nested \
         variant 1–8 and, on each unseen variant's {} held-out layouts, success ≥ {MIN_SUCCESS:.2} at mean steps \
         ≤ {MAX_STEPS_RATIO} × optimal. \"Optimal\": all 10 zero-shot episodes at the optimum. A cell: the \
         nested variants played optimally · the worst unseen variant's held-out success at the largest \
         steps / optimum.\n",
        crate::experiment::reproduce::HELD_OUT_EPISODES
    );
    for family in ["hanoi", "stacking", "hiking"] {
        let of_family: Vec<&Row> = rows.iter().filter(|r| r.family == family).collect();
        let seeds: Vec<u64> = {
            let mut s: Vec<u64> = of_family.iter().map(|r| r.seed).collect();
            s.sort_unstable();
            s.dedup();
            s
        };
        if seeds.is_empty() {
            continue;
        }
        let heads: Vec<String> = seeds.iter().map(|s| format!("s{s}")).collect();
        let _ = writeln!(out, "| {family} | {} | met in |", heads.join(" | "));
        let _ = writeln!(out, "|---|{}---|", "---|".repeat(seeds.len()));
        for method in &methods {
            let mut by_seed: BTreeMap<u64, Vec<&Row>> = BTreeMap::new();
            for r in of_family.iter().filter(|r| r.method == *method) {
                by_seed.entry(r.seed).or_default().push(r);
            }
            if !by_seed.values().any(|rs| rs.iter().any(|r| r.mode == "zero-shot")) {
                continue;
            }
            let (mut met, mut cells) = (0, Vec::new());
            for s in &seeds {
                let Some(rs) = by_seed.get(s) else {
                    cells.push("–".to_string());
                    continue;
                };
                let (cell, ok) = judge(family, rs);
                met += ok as usize;
                cells.push(if ok { format!("**{cell}**") } else { cell });
            }
            let _ = writeln!(out, "| {method} | {} | {met} of {} |", cells.join(" | "), by_seed.len());
        }
        out.push('\n');
    }
    Ok(out.trim_end().to_string() + "\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = "setting,method,env,variant,layout,seed,mode,mean_steps,success,return,optimal\n";

    #[test]
    fn a_seed_meets_the_goal_only_with_every_nested_variant_and_the_held_out_layouts() {
        let mut csv = HEAD.to_string();
        for seed in [0, 1, 2] {
            for v in 1..=8 {
                // Seed 1 takes a step too many on nested 7.
                let steps = if seed == 1 && v == 7 { 11 } else { 10 };
                csv += &format!("defaults,\"A, b\",stacking,{v},nested,{seed},zero-shot,{steps},1,0,10\n");
            }
            for v in 5..=8 {
                // Seed 2 succeeds in 85 % of the held-out layouts of 8.
                let success = if seed == 2 && v == 8 { 0.85 } else { 1.0 };
                csv += &format!("defaults,\"A, b\",stacking,{v},random,{seed},held-out,10.2,{success},0,10\n");
            }
        }
        let t = table(&csv).unwrap();
        let row = t.lines().find(|l| l.starts_with("| A, b |")).expect(&t);
        assert_eq!(
            row,
            "| A, b | **1–8 · 1.00 at 1.02×** | 1–6, 8 · 1.00 at 1.02× | 1–8 · 0.85 at 1.02× | 1 of 3 |"
        );
    }

    /// A study's eval.csv (`reproduce --set`): each setting's runs are a row of their own, not
    /// one row whose seeds mix both settings' variants.
    #[test]
    fn a_study_judges_each_setting_apart() {
        let mut csv = HEAD.to_string();
        for (setting, success) in [("k=1", 1), ("k=2", 0)] {
            for v in 1..=10 {
                csv += &format!("{setting},M,hanoi,{v},nested,0,zero-shot,7,{success},0,7\n");
            }
        }
        let t = table(&csv).unwrap();
        assert!(t.contains("| M · k=1 | **1–10** | 1 of 1 |"), "{t}");
        assert!(t.contains("| M · k=2 | none | 0 of 1 |"), "{t}");
    }

    #[test]
    fn hanoi_is_judged_on_its_variants_and_ranges_read_as_written() {
        let mut csv = HEAD.to_string();
        for v in 1..=10 {
            let success = if v <= 4 || v == 6 { 1 } else { 0 };
            csv += &format!("defaults,M,hanoi,{v},nested,3,zero-shot,7,{success},0,7\n");
        }
        let t = table(&csv).unwrap();
        assert!(t.contains("| hanoi | s3 | met in |"), "{t}");
        assert!(t.contains("| M | 1–4, 6 | 0 of 1 |"), "{t}");
        assert_eq!(ranges(&[1, 2, 4, 5, 7]), "1, 2, 4, 5, 7");
        assert_eq!(ranges(&[]), "none");
    }

    #[test]
    fn a_bad_file_is_an_error() {
        assert!(table("").is_err());
        assert!(table("method,env\nA,hanoi\n").is_err());
        assert!(table(&(HEAD.to_string() + "defaults,M,hanoi,x,nested,0,zero-shot,1,1,0,1\n")).is_err());
    }
}
