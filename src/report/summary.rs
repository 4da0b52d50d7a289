//! The rows of `eval.csv` and their aggregation over seeds (mean, min, max), which every table
//! and figure of the report is made from.

use std::collections::BTreeMap;

use crate::env::{EnvSpec, Family};
use crate::experiment::eval::VariantResult;
use crate::experiment::reproduce::{PlanSpec, RunPlan, RunResult};

/// Zero-shot (the trained policy as it is) or few-shot (first adapted on the variant).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Mode {
    ZeroShot,
    FewShot,
    /// Zero-shot on the held-out layouts (`reproduce::held_out_specs`).
    HeldOut,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::ZeroShot => "zero-shot",
            Mode::FewShot => "few-shot",
            Mode::HeldOut => "held-out",
        }
    }
}

/// One evaluated variant of one run, under one setting of the plan: a line of `eval.csv`.
#[derive(Clone, Debug)]
pub struct EvalRow {
    /// Index into the plan's settings.
    pub setting: usize,
    /// The method's name (`reptile-prl`).
    pub method: String,
    pub label: String,
    pub family: Family,
    pub size: usize,
    /// `nested` (the figure's layout) or `random` (subsets from evaluation seeds), SPEC §4.
    pub layout: &'static str,
    pub seed: u64,
    pub mode: Mode,
    pub mean_steps: f64,
    pub success: f64,
    pub mean_return: f64,
    pub optimal: Option<f64>,
    /// The run's program size and crisp agreement ([`RunResult`]'s), if it has them.
    pub program_size: Option<usize>,
    pub crisp_agreement: Option<f64>,
}

/// "nested" or "random" for an evaluated variant string.
fn layout_kind(variant: &str) -> &'static str {
    match EnvSpec::parse(variant) {
        Ok(s) if s.layout.from_seed() => "random",
        _ => "nested",
    }
}

/// Every row of every run, once per setting the run belongs to, in plan order.
pub fn rows(plan: &[RunPlan], results: &[RunResult]) -> Vec<EvalRow> {
    let mut out = Vec::new();
    for (p, r) in plan.iter().zip(results) {
        for &setting in &p.settings {
            for (mode, variants) in [
                (Mode::ZeroShot, &r.zero_shot),
                (Mode::FewShot, &r.few_shot),
                (Mode::HeldOut, &r.held_out),
            ] {
                out.extend(variants.iter().map(|v: &VariantResult| EvalRow {
                    setting,
                    method: r.method.clone(),
                    label: r.label.clone(),
                    family: p.family,
                    size: EnvSpec::parse(&v.variant).map_or(0, |s| s.size),
                    layout: layout_kind(&v.variant),
                    seed: r.seed,
                    mode,
                    mean_steps: v.mean_steps,
                    success: v.success_rate,
                    mean_return: v.mean_return,
                    optimal: v.optimal_steps,
                    program_size: r.program_size,
                    crisp_agreement: r.crisp_agreement,
                }));
            }
        }
    }
    out.sort_by_key(|r| r.setting);
    out
}

/// A setting's name in tables and `eval.csv`: its overrides, or `defaults`.
pub fn setting_name(spec: &PlanSpec, setting: usize) -> String {
    match spec.settings.get(setting) {
        Some(s) if !s.is_empty() => s.join(" "),
        _ => "defaults".into(),
    }
}

/// `eval.csv`: one row per run, setting, variant, layout and mode.
pub fn eval_csv(spec: &PlanSpec, rows: &[EvalRow]) -> String {
    let mut s = String::from(
        "setting,method,env,variant,layout,seed,mode,mean_steps,success,return,optimal,program_size,crisp_agreement\n",
    );
    for r in rows {
        let opt = r.optimal.map_or(String::new(), |o| o.to_string());
        let size = r.program_size.map_or(String::new(), |n| n.to_string());
        let agree = r.crisp_agreement.map_or(String::new(), |a| a.to_string());
        s += &format!(
            "{},{},{},{},{},{},{},{},{},{},{opt},{size},{agree}\n",
            csv_field(&setting_name(spec, r.setting)),
            csv_field(&r.label),
            r.family.name(),
            r.size,
            r.layout,
            r.seed,
            r.mode.name(),
            r.mean_steps,
            r.success,
            r.mean_return
        );
    }
    s
}

/// A CSV field as RFC 4180 writes it: quoted, with its quotes doubled, when it holds a comma, a
/// quote or a line break (a setting such as `program.cond_features=["a","b"]`), else as it is.
pub fn csv_field(text: &str) -> std::borrow::Cow<'_, str> {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\"")).into()
    } else {
        text.into()
    }
}

/// Mean, min and max over seeds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spread {
    pub mean: f64,
    pub min: f64,
    pub max: f64,
    pub n: usize,
}

impl Spread {
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<Spread> {
        let v: Vec<f64> = values.into_iter().collect();
        (!v.is_empty()).then(|| Spread {
            mean: v.iter().sum::<f64>() / v.len() as f64,
            min: v.iter().copied().fold(f64::INFINITY, f64::min),
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            n: v.len(),
        })
    }

    /// "12.3 (10.0–15.0)", or just the mean for a single seed.
    pub fn show(&self, digits: usize) -> String {
        if self.n > 1 && self.max > self.min {
            format!("{:.d$} ({:.d$}–{:.d$})", self.mean, self.min, self.max, d = digits)
        } else {
            format!("{:.d$}", self.mean, d = digits)
        }
    }
}

/// Per label (in first-seen order) and variant size: steps and success over seeds.
pub type BySize = Vec<(String, BTreeMap<usize, (Spread, Spread)>)>;

/// Rows of one setting, family, layout and mode, aggregated per label and size.
pub fn by_size(rows: &[EvalRow], setting: usize, family: Family, layout: &str, mode: Mode) -> BySize {
    let mut groups: Vec<(String, BTreeMap<usize, Vec<&EvalRow>>)> = Vec::new();
    for r in rows
        .iter()
        .filter(|r| r.setting == setting && r.family == family && r.layout == layout && r.mode == mode)
    {
        let at = match groups.iter().position(|(l, _)| *l == r.label) {
            Some(i) => i,
            None => {
                groups.push((r.label.clone(), BTreeMap::new()));
                groups.len() - 1
            }
        };
        groups[at].1.entry(r.size).or_default().push(r);
    }
    groups
        .into_iter()
        .map(|(label, sizes)| {
            let agg = sizes
                .into_iter()
                .map(|(size, rs)| {
                    let steps = Spread::of(rs.iter().map(|r| r.mean_steps)).expect("a row");
                    let success = Spread::of(rs.iter().map(|r| r.success)).expect("a row");
                    (size, (steps, success))
                })
                .collect();
            (label, agg)
        })
        .collect()
}

/// The optimum per size (mean over the rows: random subsets differ per episode).
pub fn optimum(rows: &[EvalRow], family: Family, layout: &str) -> BTreeMap<usize, f64> {
    let mut sums: BTreeMap<usize, (f64, usize)> = BTreeMap::new();
    for r in rows
        .iter()
        .filter(|r| r.family == family && r.layout == layout && r.mode == Mode::ZeroShot)
    {
        if let Some(o) = r.optimal {
            let e = sums.entry(r.size).or_default();
            e.0 += o;
            e.1 += 1;
        }
    }
    sums.into_iter().map(|(s, (t, n))| (s, t / n as f64)).collect()
}

/// Zero-shot generalisation of one label on sizes `sizes`: per seed, the mean over those sizes
/// of steps / optimal and of success; then the spread of both over seeds.
pub fn generalisation(
    rows: &[EvalRow],
    setting: usize,
    family: Family,
    label: &str,
    layout: &str,
    sizes: (usize, usize),
) -> Option<(Spread, Spread)> {
    let mut per_seed: BTreeMap<u64, (f64, f64, usize)> = BTreeMap::new();
    for r in rows.iter().filter(|r| {
        r.setting == setting
            && r.family == family
            && r.label == label
            && r.layout == layout
            && r.mode == Mode::ZeroShot
            && (sizes.0..=sizes.1).contains(&r.size)
    }) {
        let e = per_seed.entry(r.seed).or_default();
        e.0 += r.optimal.map_or(f64::NAN, |o| r.mean_steps / o);
        e.1 += r.success;
        e.2 += 1;
    }
    let ratio = Spread::of(per_seed.values().map(|(q, _, n)| q / *n as f64))?;
    let success = Spread::of(per_seed.values().map(|(_, s, n)| s / *n as f64))?;
    Some((ratio, success))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_and_its_text() {
        let s = Spread::of([1.0, 2.0, 6.0]).unwrap();
        assert_eq!((s.mean, s.min, s.max, s.n), (3.0, 1.0, 6.0, 3));
        assert_eq!(s.show(1), "3.0 (1.0–6.0)");
        assert_eq!(Spread::of([2.0]).unwrap().show(0), "2");
        assert!(Spread::of(std::iter::empty()).is_none());
        assert_eq!(layout_kind("stacking:5"), "random");
        assert_eq!(layout_kind("stacking:5:route-nested"), "nested");
        assert_eq!(layout_kind("hanoi:5"), "nested");
    }

    #[test]
    fn a_csv_field_with_a_comma_or_a_quote_is_quoted() {
        assert_eq!(csv_field("ReptilePRL"), "ReptilePRL");
        assert_eq!(
            csv_field("reptile-prl.ppo.l1=1e-4 program.clip_to_seen=true"),
            "reptile-prl.ppo.l1=1e-4 program.clip_to_seen=true"
        );
        assert_eq!(
            csv_field(r#"program.cond_features=["gripper_row","gripper_col"]"#),
            r#""program.cond_features=[""gripper_row"",""gripper_col""]""#
        );
    }
}
