//! Method presets as data: for each method (and, where a setting was chosen per family or per
//! cell kind, for those), the settings it trains with unless a profile, a file, `--set` or a
//! flag says otherwise. Each entry carries what SPEC.md says for it, a one-line reason and the
//! study that chose it; `metaprl presets` prints the table, and docs/defaults.md's table is
//! that output (checked by a test), so the two cannot drift.

use crate::env::Family;
use crate::policy::program::CellKind;

use super::config::Method;

/// A preset's value (a TOML scalar).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    F(f64),
    I(i64),
    B(bool),
    S(&'static str),
    /// A list of strings (`program.cond_features`).
    L(&'static [&'static str]),
}

impl Value {
    pub fn toml(self) -> toml::Value {
        match self {
            Value::F(x) => toml::Value::Float(x),
            Value::I(x) => toml::Value::Integer(x),
            Value::B(x) => toml::Value::Boolean(x),
            Value::S(x) => toml::Value::String(x.into()),
            Value::L(xs) => toml::Value::Array(xs.iter().map(|x| toml::Value::String((*x).into())).collect()),
        }
    }
}

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            // Plain where that is short (0.005, 1), else scientific (2e-3, 3e-4).
            Value::F(x) if (1e-2..1e4).contains(&x.abs()) => write!(f, "{x}"),
            Value::F(x) => write!(f, "{x:e}"),
            Value::I(x) => write!(f, "{x}"),
            Value::B(x) => write!(f, "{x}"),
            Value::S(x) => write!(f, "{x}"),
            Value::L(xs) => write!(f, "{}", xs.join(",")),
        }
    }
}

/// One preset setting.
#[derive(Clone, Copy, Debug)]
pub struct Preset {
    /// The methods it applies to.
    pub methods: &'static [Method],
    /// The families it applies to (empty: every family).
    pub families: &'static [Family],
    /// The families it does not apply to.
    pub except: &'static [Family],
    /// Only for programs with these condition cells (`None`: any policy).
    pub cells: Option<CellKind>,
    /// `section.key` as in config.toml (`steps` at the top level).
    pub key: &'static str,
    pub value: Value,
    /// What SPEC.md gives for this method and key, with its section.
    pub spec: &'static str,
    /// Why, in one line.
    pub reason: &'static str,
    /// Where the evidence is (a directory under results/), or `SPEC` when it is SPEC's value.
    pub study: &'static str,
}

use Method::{Imitate, PpoMix, PpoScratch, Prl, ProgramSearch, RecurrentPpo, ReptilePpo, ReptilePrl, ReptilePrlGru};
use Value::{B, F, I, L, S};

const REPTILE: &[Method] = &[ReptilePpo, ReptilePrl, ReptilePrlGru];
const REPTILE_PROGRAMS: &[Method] = &[ReptilePrl, ReptilePrlGru];
const PROGRAMS: &[Method] = &[Prl, ReptilePrl, ReptilePrlGru];
/// The neural baselines on the mixture of the training variants.
const MIXTURE_BASELINES: &[Method] = &[PpoMix, RecurrentPpo];

const fn p(
    methods: &'static [Method],
    key: &'static str,
    value: Value,
    spec: &'static str,
    reason: &'static str,
    study: &'static str,
) -> Preset {
    Preset {
        methods,
        families: &[],
        except: &[],
        cells: None,
        key,
        value,
        spec,
        reason,
        study,
    }
}

const fn on(mut preset: Preset, families: &'static [Family]) -> Preset {
    preset.families = families;
    preset
}

const fn with(mut preset: Preset, cells: CellKind) -> Preset {
    preset.cells = Some(cells);
    preset
}

const fn except(mut preset: Preset, families: &'static [Family]) -> Preset {
    preset.except = families;
    preset
}

/// Every preset. Within one (method, family, cells) no key is set twice (a test checks). Each
/// row: methods, key, value, SPEC's value, why, evidence.
#[rustfmt::skip]
pub const PRESETS: &[Preset] = &[
    p(REPTILE, "steps", I(5_000_000), "5e6 (§3.3)", "the paper's budget", "SPEC"),
    p(&[Imitate], "steps", I(8192), "-", "demonstration steps: 1–4 several times over", "results/imitation/"),
    p(MIXTURE_BASELINES, "steps", I(5_000_000), "5e6 (§3.3)", "Reptile's budget, on the mixture of 1–4", "SPEC"),
    p(&[PpoScratch], "steps", I(40_000), "40k (§4)", "the few-shot budget, on each evaluated variant", "SPEC"),
    p(&[ProgramSearch], "steps", I(2048), "-",
        "plan steps: every Hanoi state of 1–4, hundreds of Stacking and Hiking layouts; the LPs grow with them",
        "results/study/program-search/"),
    p(&[ProgramSearch], "program.simplify", B(false), "on",
        "the search's fits are its smallest already; rounding them, checked on 1–4 alone, loses Hanoi 5–10",
        "tests/program_search.rs"),
    on(p(&[ProgramSearch], "program.cells", S("gru"), "linear or gru (§2.2)",
        "the iterative rule's phase needs memory: a toggle, which the search finds", "results/study/program-search/"),
        &[Family::Hanoi]),
    on(p(&[ProgramSearch], "program.leaf", S("shared"), "standard (§2.2)",
        "the smallest move-shared fit on 1–4 is the general rule; standard leaves' fits fail at 5",
        "results/study/program-search/"), &[Family::Hanoi]),
    on(p(&[ProgramSearch], "program.cond_features", L(&["top_A", "top_B", "top_C"]), "every feature",
        "with every feature the smallest toggle resets at count_A > 0.875: optimal on 1–8 only; the tops mark the start for every n",
        "results/study/program-search/"), &[Family::Hanoi]),
    with(p(&[Prl], "steps", I(1_000_000), "2e6 (§3.3, PPO's)",
        "500k steps make 5 of 5 seeds optimal on stacking:2 at actor_lr 2e-3; 1e6 for margin",
        "results/study/prl-stacking2/"), CellKind::Linear),
    with(p(&[Prl], "ppo.actor_lr", F(2e-3), "3e-4 (§3.1)",
        "at 3e-4 no seed of 5 solves stacking:2 in 1e6 steps; at 2e-3, 5 of 5 in 500k",
        "results/study/prl-stacking2/"), CellKind::Linear),
    except(p(&[ReptilePpo], "ppo.actor_lr", F(3e-4), "1e-5 (§3.3)",
        "with the programs' Reptile (mixture, SGD, ε = 1): few-shot 1–4 solved in Stacking 5, Hiking 5 of 5 seeds; per-task inner runs at 3e-4: Stacking 0 of 5",
        "results/study/reptile-ppo/"), &[Family::Hanoi]),
    except(p(&[ReptilePpo], "ppo.critic_lr", F(3e-4), "1e-5 (§3.3)", "the inner actor's rate",
        "results/study/reptile-ppo/"), &[Family::Hanoi]),
    on(p(&[ReptilePpo], "ppo.actor_lr", F(1e-3), "1e-5 (§3.3)",
        "with the rate annealed in each PPO run: few-shot 1–4 solved in 5 of 5 seeds; 3e-4 or 1e-3 kept: 3 of 5",
        "results/study/reptile-ppo/"), &[Family::Hanoi]),
    on(p(&[ReptilePpo], "ppo.critic_lr", F(1e-3), "1e-5 (§3.3)", "the inner actor's rate",
        "results/study/reptile-ppo/"), &[Family::Hanoi]),
    on(p(&[ReptilePpo], "ppo.lr_decay", B(true), "on (§3.1)",
        "each inner run and each few-shot adaptation anneals its rate to 0: at a kept 1e-3 adaptation unlearns Hanoi-3 in 2 of 5 seeds",
        "results/study/reptile-ppo/"), &[Family::Hanoi]),
    p(&[ReptilePrl], "ppo.actor_lr", F(2e-3), "1e-4 (§3.3)",
        "with the uniform prior: Stacking 1–2 and Hanoi 1–3 against Stacking 1 (seeds 100–101)",
        "results/study/stacking-prl/"),
    p(&[ReptilePrl], "ppo.critic_lr", F(1e-4), "1e-4 (§3.3)", "the paper's inner rate", "SPEC"),
    p(&[ReptilePrlGru], "ppo.actor_lr", F(2e-3), "4e-4 (§3.3)",
        "with the uniform prior: Hanoi 1–3 against 1–2 (seeds 100–101)", "results/study/hanoi-gru/"),
    p(&[ReptilePrlGru], "ppo.critic_lr", F(4e-4), "4e-4 (§3.3)", "the paper's inner rate", "SPEC"),
    p(REPTILE_PROGRAMS, "ppo.lr_decay", B(false), "on (§3.1)",
        "inner runs keep their rate; the meta learning rate decays (authors' code)", "SPEC"),
    except(p(&[ReptilePpo], "ppo.lr_decay", B(false), "on (§3.1)",
        "inner runs keep their rate; the meta learning rate decays (authors' code)", "SPEC"), &[Family::Hanoi]),
    p(REPTILE_PROGRAMS, "program.uniform_depth_prior", B(true), "off (§2.2)",
        "SPEC's zero logits favour depth 1; uniform v lets deeper programs be chosen",
        "results/study/stacking-prl/"),
    p(&[ReptilePrl], "program.cond_init", S("zero"), "normal",
        "Hiking: 1–8 in 2 of 5 seeds and random-subset success .38 against .12", "results/study/cond-init/"),
    p(REPTILE_PROGRAMS, "program.clip_to_seen", B(true), "off",
        "unseen piles read as the nearest value seen: GRU Stacking 1–8 in 10 of 15 seeds against 9, no seed worse",
        "results/study/clip/"),
    p(&[ReptilePrlGru], "program.cells", S("gru"), "gru (§3.3)", "the paper's method", "SPEC"),
    on(p(REPTILE_PROGRAMS, "program.simplify_refit_l1", F(0.03), "- (not in the paper)",
        "screening programs within twice the reference's terms: Hanoi 10 of 10, Hiking 18 of 40 against 5 and 1 without; Hanoi none loses a variant, Hiking 1 of 40 (1 without); on Stacking 4 of 10 lose (1 without)",
        "results/study/simplify-refit/"), &[Family::Hanoi, Family::Hiking]),
    on(p(REPTILE_PROGRAMS, "program.simplify_crisp", B(true), "- (not in the paper)",
        "with the refit: crisp decision lists in Hanoi 3 of 10 and Hiking 16 of 40 screening programs against 1 and 9, none loses a variant to it",
        "results/study/simplify-refit/"), &[Family::Hanoi, Family::Hiking]),
    on(p(REPTILE_PROGRAMS, "program.simplify_margin", F(0.25), "- (not in the paper)",
        "with the refit and the crisp try: Hiking screening programs within twice the reference's terms 14 of 30 against 11; a goal lost in 1 of 30 either way, held-out success 1.00 → 0.97 in 2 more; Stacking loses goals below 0.5",
        "results/study/simplify-refit/"), &[Family::Hiking]),
    p(REPTILE, "reptile.inner_task", S("mixture"), "one (§3.2)",
        "inner runs on the mixture of 1–4: Hiking 1–8 in 5 of 5 seeds against 2", "results/study/inner-mixture/"),
    p(REPTILE, "reptile.outer", S("sgd"), "adam (§3.2)",
        "with the mixture, Adam's outer step stays within its travel bound and plays less",
        "results/study/inner-mixture/"),
    p(REPTILE, "reptile.meta_lr", F(1.0), "2e-2 (§3.3)",
        "Nichol et al.'s SGD step, ε = 1 decayed to 0", "results/study/inner-mixture/"),
    on(p(REPTILE_PROGRAMS, "reptile.select_every", I(1), "0 (last θ, §3.2)",
        "keep the θ best on the training variants: Hiking random-subset success .38 → .48 (ReptilePRL), .02 → .28 (GRU)",
        "results/study/select/"), &[Family::Hanoi, Family::Hiking]),
    p(&[ReptilePrlGru], "ppo.scale_rewards", B(true), "off (§3.1)",
        "without it the inner runs never solve Stacking 1 (seeds 100–101)", "results/study/axes/"),
    on(p(&[ReptilePrl], "ppo.scale_rewards", B(true), "off (§3.1)",
        "every Stacking goal met in 2 seeds of 5 against 1, 31 nested variants against 25",
        "results/study/l1-mixture/"), &[Family::Stacking]),
    on(p(&[ReptilePrl], "ppo.l1", F(1e-4), "0",
        "one to three more Stacking variants zero-shot in every seed; costs Hiking variants",
        "results/study/l1/"), &[Family::Stacking]),
    on(p(&[ReptilePrlGru], "ppo.l1", F(3e-4), "0",
        "leaves that read every route cell stack on empty cells; 1–8 nested in 2 of 5 seeds against 0 (with the gripper conditions 1e-3 loses 1 seed of 10, 3e-3 all 5)",
        "results/study/l1-mixture/"), &[Family::Stacking]),
    on(p(REPTILE_PROGRAMS, "program.cond_features", L(&["gripper_row", "gripper_col"]), "every feature (§2.2)",
        "conditions on the gripper's position, as the reference's (GRU at SPEC's entropy 0.01): every Stacking goal in 10 of 10 screening seeds (ReptilePRL, GRU) against 2 of 10 and 5 of 15",
        "results/study/cond-features/"), &[Family::Stacking]),
    on(p(REPTILE_PROGRAMS, "program.simplify_refit_l1", F(0.1), "- (not in the paper)",
        "with the gripper conditions: screening programs within twice the reference's terms: 5 of 10 for each method against 0 without; none loses a goal (0.03: 2 of 10 GRU programs lose)",
        "results/study/readable-stacking/"), &[Family::Stacking]),
    on(p(&[ReptilePrlGru], "program.simplify_crisp", B(true), "- (not in the paper)",
        "with the crisp try first, at a crisp margin of 1: 3 of 10 Stacking screening programs decision lists against 0, none loses a variant (ReptilePRL: 2 of 10 lose one)",
        "results/study/crisp-first/"), &[Family::Stacking]),
    on(p(&[ReptilePrlGru], "program.simplify_crisp_first", B(true), "- (not in the paper)",
        "the crisp try from the weights as trained: the try after dropping makes none of the 20 Stacking screening programs crisp",
        "results/study/crisp-first/"), &[Family::Stacking]),
    on(p(&[ReptilePrlGru], "program.simplify_crisp_margin", F(1.0), "- (not in the paper)",
        "with the crisp try first: at 0.01, 1 of 10 GRU screening programs loses a variant to its decision list; at 1, none",
        "results/study/crisp-first/"), &[Family::Stacking]),
    on(p(&[ReptilePrlGru], "ppo.normalize_obs", B(true), "off (§3.1)",
        "every Stacking goal in 6 of 10 screening seeds against 3; costs Hiking its unseen variants",
        "results/study/obs-norm/"), &[Family::Stacking]),
    with(p(PROGRAMS, "ppo.buffer_size", I(500), "500 (§3.3)", "the GRU method's recurrent buffer", "SPEC"),
        CellKind::Gru),
    with(except(p(PROGRAMS, "ppo.chunks", I(500), "16 (§3.1)",
        "one-step chunks: with 16, GRU PRL unlearns stacking:2 in 3 of 5 seeds; with 500, 5 of 5 learn it",
        "results/study/one-step-replay/"), &[Family::Hanoi]), CellKind::Gru),
    with(except(p(PROGRAMS, "ppo.chunks_per_minibatch", I(63), "2 (§3.1)",
        "the 62–63 steps of SPEC's two chunks, so an epoch keeps its 8 minibatches",
        "results/study/one-step-replay/"), &[Family::Hanoi]), CellKind::Gru),
    on(p(&[PpoMix], "ppo.actor_lr", F(1e-3), "3e-4 (§3.3, PPO's)",
        "Hiking goal in 5 of 5 seeds against 4 at 3e-4; Stacking 1 of 5 either way, nested variants 33 against 30; entropy 0: worse on both",
        "results/study/neural-baselines/"), &[Family::Stacking, Family::Hiking]),
    on(p(&[PpoMix], "ppo.critic_lr", F(1e-3), "3e-4 (§3.3, PPO's)", "the actor's rate",
        "results/study/neural-baselines/"), &[Family::Stacking, Family::Hiking]),
    on(p(&[RecurrentPpo], "ppo.chunks", I(64), "16 (§3.1)",
        "32-step chunks of the 2048-step buffer, backpropagation through time over each (not screened)",
        "SPEC"), &[Family::Hanoi]),
    on(p(&[RecurrentPpo], "ppo.chunks_per_minibatch", I(2), "2 (§3.1)",
        "two chunks: the MLP's 64 steps a minibatch, 32 minibatches an epoch", "SPEC"), &[Family::Hanoi]),
    except(p(&[RecurrentPpo], "ppo.chunks", I(2048), "16 (§3.1)",
        "one-step pieces, each from its stored state: 1–4 learned in 5 of 5 seeds on Stacking and Hiking, against 0 of 2 and 2 of 5 with 32-step chunks (Hiking goal: 5 of 5 against 1)",
        "results/study/neural-baselines/"), &[Family::Hanoi]),
    except(p(&[RecurrentPpo], "ppo.chunks_per_minibatch", I(64), "2 (§3.1)",
        "the MLP's 64 steps a minibatch, 32 minibatches an epoch", "results/study/neural-baselines/"),
        &[Family::Hanoi]),
];

impl Preset {
    /// Whether it applies to `method` on `family` (`None`: an environment that does not parse,
    /// whose error comes later) with condition cells `cells`.
    pub fn applies(&self, method: Method, family: Option<Family>, cells: CellKind) -> bool {
        let family_ok = match family {
            Some(f) => (self.families.is_empty() || self.families.contains(&f)) && !self.except.contains(&f),
            None => self.families.is_empty(),
        };
        self.methods.contains(&method) && family_ok && self.cells.is_none_or(|c| c == cells)
    }

    /// (section, key): `("", "steps")` for a top-level key.
    pub fn path(&self) -> (&'static str, &'static str) {
        self.key.split_once('.').unwrap_or(("", self.key))
    }
}

/// The presets of `method` on `family` with condition cells `cells`.
pub fn presets_for(method: Method, family: Option<Family>, cells: CellKind) -> impl Iterator<Item = &'static Preset> {
    PRESETS.iter().filter(move |p| p.applies(method, family, cells))
}

/// The condition cells a method's programs have unless the user chose: its preset's, else
/// the default.
pub fn preset_cells(method: Method, family: Option<Family>) -> CellKind {
    PRESETS
        .iter()
        .filter(|p| p.key == "program.cells" && p.cells.is_none() && p.applies(method, family, CellKind::Linear))
        .find_map(|p| match p.value {
            Value::S("gru") => Some(CellKind::Gru),
            Value::S("linear") => Some(CellKind::Linear),
            _ => None,
        })
        .unwrap_or_default()
}

/// The presets as a Markdown table (what `metaprl presets` prints; docs/defaults.md's
/// table).
pub fn markdown() -> String {
    let names = |ms: &[Method]| ms.iter().map(|m| m.name()).collect::<Vec<_>>().join(", ");
    let mut out =
        String::from("| methods | where | setting | preset | SPEC | why | evidence |\n|---|---|---|---|---|---|---|\n");
    for p in PRESETS {
        let mut place: Vec<String> = Vec::new();
        if !p.families.is_empty() {
            place.push(p.families.iter().map(|f| f.name()).collect::<Vec<_>>().join(", "));
        }
        if !p.except.is_empty() {
            place.push(format!(
                "not {}",
                p.except.iter().map(|f| f.name()).collect::<Vec<_>>().join(", ")
            ));
        }
        if let Some(c) = p.cells {
            place.push(format!("{} cells", c.name()));
        }
        let place = if place.is_empty() {
            "all".to_string()
        } else {
            place.join("; ")
        };
        let study = if p.study == "SPEC" {
            "SPEC".to_string()
        } else {
            format!("`{}`", p.study)
        };
        out += &format!(
            "| {} | {place} | `{}` | {} | {} | {} | {study} |\n",
            names(p.methods),
            p.key,
            p.value,
            p.spec,
            p.reason
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_key_is_set_twice_for_one_combination() {
        for method in Method::ALL {
            for family in Family::ALL.map(Some).into_iter().chain([None]) {
                for cells in [CellKind::Linear, CellKind::Gru] {
                    let mut keys: Vec<&str> = presets_for(method, family, cells).map(|p| p.key).collect();
                    let n = keys.len();
                    keys.sort();
                    keys.dedup();
                    assert_eq!(keys.len(), n, "{method:?} {family:?} {cells:?}");
                }
            }
        }
    }

    #[test]
    fn every_key_is_a_setting_of_its_section_and_its_value_of_its_type() {
        for p in PRESETS {
            let (section, key) = p.path();
            let mut t = super::super::resolve::defaults_table();
            t.insert("env".into(), toml::Value::String("hanoi:1".into()));
            let place = if section.is_empty() {
                &mut t
            } else {
                t.get_mut(section).and_then(toml::Value::as_table_mut).unwrap()
            };
            place.insert(key.into(), p.value.toml());
            let cfg: Result<super::super::config::TrainConfig, _> = t.try_into();
            assert!(cfg.is_ok(), "{}: {:?}", p.key, cfg.err());
        }
    }

    #[test]
    fn the_gru_method_has_gru_cells_and_the_others_linear() {
        assert_eq!(preset_cells(ReptilePrlGru, Some(Family::Hanoi)), CellKind::Gru);
        for m in [Prl, ReptilePrl, Imitate, ReptilePpo, Method::Ppo] {
            assert_eq!(preset_cells(m, Some(Family::Stacking)), CellKind::Linear, "{m:?}");
        }
    }
}
