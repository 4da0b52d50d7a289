//! The report's plain comparison: per family, the best neural method against the best program
//! method, zero-shot on the unseen variants, seed by seed — where the programs win, tie or lose.

use std::collections::BTreeMap;
use std::fmt::Write;

use super::summary::{EvalRow, Mode};
use crate::env::Family;
use crate::experiment::config::Method;

/// Which side of the comparison a row's method is on (`Some(true)`: a program, learned or
/// searched; `None`: neither — imitation of the solver, the upper reference, and PPO from
/// scratch, which has no zero-shot rows).
fn side(row: &EvalRow) -> Option<bool> {
    let method = Method::ALL.into_iter().find(|m| m.name() == row.method)?;
    match method {
        Method::Imitate | Method::PpoScratch => None,
        m => Some(m.plays_program()),
    }
}

/// A success rate of at least this counts a variant as solved.
const SOLVED: f64 = 0.9;
/// Mean success rates closer than this are a tie.
const TIE: f64 = 0.05;

/// Per seed: the mean zero-shot success over the unseen (variant, layout) cells, and the
/// unseen nested variants solved.
type PerSeed = BTreeMap<u64, (f64, Vec<usize>)>;

fn per_seed(rows: &[&EvalRow], label: &str) -> PerSeed {
    let mut acc: BTreeMap<u64, (f64, usize, Vec<usize>)> = BTreeMap::new();
    for r in rows.iter().filter(|r| r.label == label) {
        let e = acc.entry(r.seed).or_default();
        e.0 += r.success;
        e.1 += 1;
        if r.layout == "nested" && r.success >= SOLVED {
            e.2.push(r.size);
        }
    }
    acc.into_iter()
        .map(|(seed, (sum, n, mut solved))| {
            solved.sort_unstable();
            (seed, (sum / n as f64, solved))
        })
        .collect()
}

/// "5–8", "5,7", "none" (`sep` between the parts: "," here, ", " in the goals table).
pub(super) fn sizes_text(sizes: &[usize], sep: &str) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < sizes.len() {
        let mut j = i;
        while j + 1 < sizes.len() && sizes[j + 1] == sizes[j] + 1 {
            j += 1;
        }
        parts.push(match j - i {
            0 => sizes[i].to_string(),
            1 => format!("{}{sep}{}", sizes[i], sizes[j]),
            _ => format!("{}–{}", sizes[i], sizes[j]),
        });
        i = j + 1;
    }
    if parts.is_empty() {
        "none".into()
    } else {
        parts.join(sep)
    }
}

/// The best label of one side among `rows`: the highest mean over seeds of [`per_seed`]'s mean
/// success (the first of equals).
fn best(rows: &[&EvalRow], program: bool) -> Option<(String, PerSeed)> {
    let mut labels: Vec<&str> = Vec::new();
    for r in rows.iter().filter(|r| side(r) == Some(program)) {
        if !labels.contains(&r.label.as_str()) {
            labels.push(&r.label);
        }
    }
    let mean = |s: &PerSeed| s.values().map(|(m, _)| m).sum::<f64>() / s.len().max(1) as f64;
    let mut out: Option<(String, PerSeed)> = None;
    for label in labels {
        let s = per_seed(rows, label);
        if out.as_ref().is_none_or(|(_, b)| mean(&s) > mean(b)) {
            out = Some((label.to_string(), s));
        }
    }
    out
}

/// The comparison of one setting's rows, as Markdown (empty unless both sides are there).
pub fn comparison(rows: &[EvalRow], setting: usize, families: &[Family]) -> String {
    let mut body = String::new();
    for &family in families {
        let unseen = (family.train_sizes().1 + 1, family.eval_sizes().1);
        let rows: Vec<&EvalRow> = rows
            .iter()
            .filter(|r| {
                r.setting == setting
                    && r.family == family
                    && r.mode == Mode::ZeroShot
                    && (unseen.0..=unseen.1).contains(&r.size)
            })
            .collect();
        let (Some((neural, n)), Some((program, p))) = (best(&rows, false), best(&rows, true)) else {
            continue;
        };
        let (mut wins, mut ties, mut losses) = (0, 0, 0);
        for (seed, (ns, nv)) in &n {
            let Some((ps, pv)) = p.get(seed) else { continue };
            let verdict = if ps - ns > TIE {
                wins += 1;
                "**win**"
            } else if ns - ps > TIE {
                losses += 1;
                "lose"
            } else {
                ties += 1;
                "tie"
            };
            let _ = writeln!(
                body,
                "| {} {}–{} | s{seed} | {neural}: {} ({ns:.2}) | {program}: {} ({ps:.2}) | {verdict} |",
                family.name(),
                unseen.0,
                unseen.1,
                sizes_text(nv, ","),
                sizes_text(pv, ",")
            );
        }
        let _ = writeln!(
            body,
            "| {} | all | | | programs win in {wins}, tie in {ties}, lose in {losses} |",
            family.name()
        );
    }
    if body.is_empty() {
        return body;
    }
    format!(
        "Per family, the neural method and the program method with the highest mean zero-shot success on \
         the unseen variants (nested and random layouts together), seed by seed: the unseen nested variants \
         each solves (success ≥ {SOLVED}) and, in brackets, its mean success over every unseen variant and \
         layout. The programs win or lose where those means differ by more than {TIE}, else they tie.\n\n\
         | family (unseen) | seed | best neural | best program | programs |\n|---|---|---|---|---|\n{body}"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(method: &str, label: &str, seed: u64, size: usize, layout: &'static str, success: f64) -> EvalRow {
        EvalRow {
            setting: 0,
            method: method.into(),
            label: label.into(),
            family: Family::Hiking,
            size,
            layout,
            seed,
            mode: Mode::ZeroShot,
            mean_steps: 10.0,
            success,
            mean_return: 0.0,
            optimal: Some(10.0),
            program_size: None,
            crisp_agreement: None,
        }
    }

    #[test]
    fn the_best_of_each_side_is_compared_seed_by_seed() {
        let mut rows = Vec::new();
        for size in 5..=8 {
            for layout in ["nested", "random"] {
                // Seed 0: the program solves everything, the best neural policy half.
                rows.push(row("reptile-prl", "ReptilePRL", 0, size, layout, 1.0));
                rows.push(row(
                    "recurrent-ppo",
                    "RecurrentPPO",
                    0,
                    size,
                    layout,
                    if size < 7 { 1.0 } else { 0.0 },
                ));
                // Seed 1: both everything; a weaker neural method is not the one compared.
                rows.push(row("reptile-prl", "ReptilePRL", 1, size, layout, 1.0));
                rows.push(row("recurrent-ppo", "RecurrentPPO", 1, size, layout, 1.0));
                rows.push(row("ppo-mix", "PPO-Mix1to4", 0, size, layout, 0.0));
                rows.push(row("ppo-mix", "PPO-Mix1to4", 1, size, layout, 0.0));
                // Imitation is the upper reference, on neither side.
                rows.push(row("imitate", "Imitation-MLP", 0, size, layout, 1.0));
            }
        }
        // Rows of training variants and of few-shot play do not count.
        rows.push(row("recurrent-ppo", "RecurrentPPO", 0, 3, "nested", 0.0));
        let text = comparison(&rows, 0, &[Family::Hiking]);
        assert!(
            text.contains("| hiking 5–8 | s0 | RecurrentPPO: 5,6 (0.50) | ReptilePRL: 5–8 (1.00) | **win** |"),
            "{text}"
        );
        assert!(
            text.contains("| hiking 5–8 | s1 | RecurrentPPO: 5–8 (1.00) | ReptilePRL: 5–8 (1.00) | tie |"),
            "{text}"
        );
        assert!(text.contains("programs win in 1, tie in 1, lose in 0"), "{text}");
        assert!(!text.contains("PPO-Mix") && !text.contains("Imitation"), "{text}");
        assert_eq!(comparison(&rows, 0, &[Family::Hanoi]), "", "no rows, no table");
    }

    #[test]
    fn the_program_search_is_on_the_programs_side() {
        let mut rows = Vec::new();
        for size in 5..=8 {
            rows.push(row("program-search", "ProgramSearch", 0, size, "nested", 1.0));
            rows.push(row("reptile-prl", "ReptilePRL", 0, size, "nested", 0.0));
            rows.push(row("ppo-mix", "PPO-Mix1to4", 0, size, "nested", 0.0));
        }
        let text = comparison(&rows, 0, &[Family::Hiking]);
        assert!(
            text.contains("| hiking 5–8 | s0 | PPO-Mix1to4: none (0.00) | ProgramSearch: 5–8 (1.00) | **win** |"),
            "{text}"
        );
    }
}
