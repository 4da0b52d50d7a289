//! Programmatic policies: the program derivation graph of SPEC §2.2.
//!
//! The language is an if / else-if chain, `E ::= if B then C else E | C`. The search graph holds
//! the programs of depth 1…5 at once, sharing cells: program d tests conditions B₀…B_{d−2} in
//! order, with then-leaves C₀…C_{d−2} and its own final else leaf E_d. Program d's leaf i gets
//! the weight Bᵢ·Π_{j<i}(1−Bⱼ), its else leaf Π_{j<d−1}(1−Bⱼ), and acts by
//! softmax(Σ weight·leaf / β). Architecture weights W (a stop/continue pair per depth 1…4)
//! give vᵈ, and the policy is Σ_d vᵈ·πᵈ. After the search, [`ProgramActor::extract`] keeps the
//! most likely depth as a program of its own.

mod cells;
mod graph;
pub mod ir;
pub mod parse;
pub mod print;
pub mod reference;
pub mod shared;
pub mod simplify;

pub use cells::{CellKind, Cells, CellsTape};
pub use graph::{Graph, GraphTape, MAX_ACTIONS};
pub use shared::{LeafKind, MoveFeatures};

use std::ops::Range;

use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::nn::{ParamSet, affine_one};
use crate::policy::{Actor, ActorPass, Sequences};

/// How a programmatic policy is searched (SPEC §2.2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct ProgramConfig {
    /// Condition cells: linear (ReptilePRL) or gru (the paper's method, whose preset they are).
    #[arg(long, value_enum, default_value = "linear")]
    pub cells: CellKind,
    /// Depth of the derivation graph: programs of depth 1 … graph_depth − 1 (paper: 6).
    #[arg(long, default_value_t = 6, value_parser = crate::experiment::bounds::bounded(2, 10))]
    pub graph_depth: usize,
    /// Fraction of the training spent on the bilevel search before the program is extracted:
    /// of the steps of a single-task run, of the meta-iterations of a Reptile run (SPEC §3.2:
    /// half). Imitation has its own two phases (`imitate.iterations`).
    #[arg(long, default_value_t = 0.5)]
    pub search_fraction: f64,
    /// Start the search from a uniform v over depths instead of SPEC's all-zero stop/continue
    /// logits (v = ½, ¼, ⅛, …), which favour the shallowest program.
    #[arg(long, default_value_t = false, action = clap::ArgAction::Set)]
    pub uniform_depth_prior: bool,
    /// Initial leaf weights: normal (N(0, 0.01²)), zero, or ones *(authors' code)*. A weight on
    /// a feature that never varies in training keeps this value, so it decides what a program
    /// does on unseen cells.
    #[arg(long, value_enum, default_value = "normal")]
    pub leaf_init: LeafInit,
    /// Initial condition weights (linear θ, GRU input and recurrent weights): normal
    /// (N(0, 1/D)) or zero (every condition starts at σ(0) = ½, the chain order breaks the
    /// symmetry).
    #[arg(long, value_enum, default_value = "normal")]
    pub cond_init: CondInit,
    /// The trained program plays with each feature clipped to the range it took over the
    /// states seen in training (not in the paper): an unseen variant's larger values (a taller
    /// pile, plates of size k/8) read as the nearest values training saw, instead of being
    /// extrapolated by the linear expressions. Saved with the checkpoint; fine-tuning plays
    /// unclipped.
    #[arg(long, default_value_t = false, action = clap::ArgAction::Set)]
    pub clip_to_seen: bool,
    /// The features the conditions may read, by the names the printed programs use (a name
    /// ending in `*` stands for every feature it begins; an unknown name's error lists the
    /// environment's; empty, `--cond-features ''`: every feature, as in
    /// the paper). A restriction of the paper's program class, not in the paper: the conditions'
    /// weights on every other feature start at 0 and get no gradient, so the conditions branch
    /// on these features alone while the leaves still read every feature, as the DSL of a
    /// programmatic-policy method fixes what its conditions may test. Preset
    /// `gripper_row,gripper_col` for the Reptile program methods on Stacking, where SPEC §1.2's
    /// reference program branches on the gripper's position alone (`results/study/cond-features/`,
    /// `results/study/readable-stacking/`).
    #[arg(long, value_delimiter = ',')]
    // Left out of config.toml when empty: the runs written before it keep their names.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub cond_features: Vec<String>,
    /// The features the leaves may read, as `cond_features` names them (a name ending in `*`
    /// stands for every feature it begins: `cell_*`; empty: every feature, as in the paper).
    /// A restriction of the paper's program class, not in the paper: the leaves' weights on
    /// every other feature start at 0 and get no gradient. Not for move-shared leaves, which
    /// read their moves' features.
    #[arg(long, value_delimiter = ',')]
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub leaf_features: Vec<String>,
    /// How an extracted program's conditions act, in play and in training: soft (the paper's
    /// chain, leaf i weighted by Bᵢ·Π_{j<i}(1−Bⱼ)) or crisp (each condition true or false, the
    /// first true one's leaf acting alone, as the program prints; trained with the
    /// straight-through gradient, the soft B's). The search graph is always soft. Crisp cost
    /// generalising seeds on Stacking and Hiking (`results/study/crisp-train/`).
    #[arg(long, value_enum, default_value = "soft")]
    #[serde(default, skip_serializing_if = "Conditions::is_soft")]
    pub conditions: Conditions,
    /// With crisp conditions: the share of the training after the search over which they harden
    /// linearly from the soft chain to crisp (each condition reads B + h·(B̂ − B), h rising from
    /// 0 to 1), so the program is refitted as it becomes what it prints. 0: crisp from the
    /// extraction on; 1: over the whole of it.
    #[arg(long, default_value_t = 0.0)]
    #[serde(default, skip_serializing_if = "is_zero")]
    pub crisp_ramp: f64,
    /// Simplify the trained program before it is saved (SPEC §2.2): play greedy episodes on the
    /// training variants (training layouts from seeds of their own, never an evaluation's),
    /// choose the reading (crisp if the crisp reading acts as the trained soft chain on every
    /// state, else soft), then drop terms and round weights wherever the actions stay the same
    /// on every state. The checkpoint holds the simplified program (what `eval` plays and
    /// `program` prints), `trained.safetensors` the weights as trained (`eval --trained`).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    // Left out of config.toml when on: the runs written before it keep their names.
    #[serde(skip_serializing_if = "is_true")]
    pub simplify: bool,
    /// Greedy episodes per training variant that the simplification checks the program on (the
    /// GRU state carried across the episodes of a variant, as evaluation carries it).
    #[arg(long, default_value_t = SIMPLIFY_EPISODES)]
    #[serde(skip_serializing_if = "is_simplify_episodes")]
    pub simplify_episodes: usize,
    /// As many episodes again per training variant, checked too, in which each step plays a
    /// uniformly random action with this probability (the trained policy's greedy action is
    /// what each state must keep): states off the greedy path, as DAgger visits (Ross et al.,
    /// 2011), which the unseen variants' states are more like than the greedy path's (not in
    /// the paper). 0: greedy episodes only. In [0, 1).
    #[arg(long, default_value_t = 0.0)]
    #[serde(default, skip_serializing_if = "is_zero")]
    pub simplify_explore: f64,
    /// The share of the trained program's margin (its action's log-probability over the next
    /// best) a simplification must keep on every checked state, besides the action itself: 0
    /// accepts any change that keeps the actions; higher keeps decisions away from the edge
    /// on the training states, which the unseen variants' states are not. In [0, 1).
    #[arg(long, default_value_t = SIMPLIFY_MARGIN)]
    #[serde(skip_serializing_if = "is_simplify_margin")]
    pub simplify_margin: f64,
    /// The most (nats) of the trained margin a simplification must keep on a checked state:
    /// its floor is min(simplify_margin × the margin, this), so that a decision taken by a
    /// wide margin need not keep half of it (not in the paper). 0: no cap. In [0, 100].
    #[arg(long, default_value_t = 0.0)]
    #[serde(default, skip_serializing_if = "is_zero")]
    pub simplify_margin_cap: f64,
    /// Refit between rounds of the simplification (not in the paper; prune and retrain, as in
    /// network pruning): the terms left are refitted to the recorded actions by full-batch Adam
    /// on a squared hinge that asks each state for its margin plus this L1 penalty on the
    /// weights, the dropped ones held at 0,
    /// and kept only if the check still passes; then terms are dropped again, until a round
    /// drops none. 0: no refit. In [0, 1].
    #[arg(long, default_value_t = 0.0)]
    #[serde(default, skip_serializing_if = "is_zero")]
    pub simplify_refit_l1: f64,
    /// With the refit: where the soft reading was chosen, refit the program in the crisp reading
    /// (straight-through conditions) and keep it if it passes the same check, then refit and
    /// drop again in that reading: a decision list where one fits the training states (not in
    /// the paper).
    #[arg(long, default_value_t = false, action = clap::ArgAction::Set)]
    #[serde(default, skip_serializing_if = "is_false")]
    pub simplify_crisp: bool,
    /// With the crisp try: the least |logit B| each condition the crisp program reads (up to
    /// the first that holds) must keep on every checked state, asked of the try's refit by a
    /// hinge on the conditions and checked from then on: a printed condition that holds or
    /// fails on a training state by a hair is refused (not in the paper). 0: none. In [0, 10].
    #[arg(long, default_value_t = 0.0)]
    #[serde(default, skip_serializing_if = "is_zero")]
    pub simplify_crisp_margin: f64,
    /// With the crisp try: try the crisp reading first, from the weights as trained (every term
    /// still there, so each leaf can be refitted to the states routed to it), before any term
    /// is dropped, and again after the soft rounds if that fails; with a crisp margin its fits,
    /// and the refits of a program it made crisp, take 10× a refit's steps (not in the paper).
    #[arg(long, default_value_t = false, action = clap::ArgAction::Set)]
    #[serde(default, skip_serializing_if = "is_false")]
    pub simplify_crisp_first: bool,
    /// With the refit: after its rounds, backward elimination (not in the paper): each term
    /// left, smallest effect first, is held at 0 and the others refitted from their values; the
    /// term stays out if the refit passes the check. One refit a term, so the pass takes about
    /// as many refits as the program has terms; on the Stacking screening programs a third
    /// fewer terms, but a goal lost in 1 of 10 per method (`results/study/eliminate/`).
    #[arg(long, default_value_t = false, action = clap::ArgAction::Set)]
    #[serde(default, skip_serializing_if = "is_false")]
    pub simplify_eliminate: bool,
    /// The leaves: standard (an affine map of the observation per action, the paper's) or
    /// shared (Hanoi only, beyond the paper: one weight vector scores every move X→Y over that
    /// move's features top_X, top_Y, top_Z, count_X/Y/Z, bottom_X/Y/Z and cyclic(X→Y), SPEC §2.2).
    #[arg(long, value_enum, default_value = "standard")]
    #[serde(default, skip_serializing_if = "LeafKind::is_standard")]
    pub leaf: LeafKind,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// [`ProgramConfig::conditions`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Conditions {
    #[default]
    Soft,
    Crisp,
}

impl Conditions {
    fn is_soft(&self) -> bool {
        *self == Conditions::Soft
    }
}

impl ProgramConfig {
    /// How crisp an extracted program's conditions act `progress` ∈ [0, 1] of the way through
    /// the training after the search ([`Graph::hardness`]): 0 for soft conditions, else rising
    /// over the first `crisp_ramp` of it to 1.
    pub fn hardness(&self, progress: f64) -> f32 {
        match self.conditions {
            Conditions::Soft => 0.0,
            Conditions::Crisp if self.crisp_ramp <= 0.0 => 1.0,
            Conditions::Crisp => (progress / self.crisp_ramp).clamp(0.0, 1.0) as f32,
        }
    }
}

/// The default of [`ProgramConfig::simplify_episodes`]. Measured on the 30 meta-learned
/// programs of `results/paper/runs/` (nested 1–8, Hanoi 1–10): checked on 10 episodes per
/// variant (SPEC §4's count), the simplified programs lost 23 optimally played variants over 9
/// programs; on 100, 9 over 6, at 0.3–5 s a program.
pub const SIMPLIFY_EPISODES: usize = 100;

/// The default of [`ProgramConfig::simplify_margin`]: on the 25 screening programs of
/// `results/study/simplify-margin/`, keeping half the margin is the least share at which no
/// program loses a nested variant or held-out success (3 of 25, all Stacking, lose at 0, 0.1
/// and 0.25; 2 at 0.4), at 78 terms (median) against 48 with none kept.
pub const SIMPLIFY_MARGIN: f64 = 0.5;

fn is_simplify_margin(x: &f64) -> bool {
    *x == SIMPLIFY_MARGIN
}

fn is_false(b: &bool) -> bool {
    !*b
}

fn is_true(b: &bool) -> bool {
    *b
}
fn is_simplify_episodes(n: &usize) -> bool {
    *n == SIMPLIFY_EPISODES
}

crate::clap_defaults!(ProgramConfig);

/// Per feature, the smallest and the largest value seen in training: the range a program
/// trained with `program.clip_to_seen` clips its inputs to (the checkpoint's `input_clip`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputClip {
    pub lo: Vec<f32>,
    pub hi: Vec<f32>,
}

impl InputClip {
    /// `x` clipped feature by feature into `out`.
    pub fn clip_into(&self, x: &[f32], out: &mut [f32]) {
        for (((c, &x), &l), &h) in out.iter_mut().zip(x).zip(&self.lo).zip(&self.hi) {
            // max then min, not `clamp`: a feature never seen (lo > hi) must not panic.
            *c = x.max(l).min(h);
        }
    }
}

/// Initial values of the leaves' weights (their biases start at 0).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum LeafInit {
    Normal,
    Zero,
    Ones,
}

/// Initial values of the conditions' weights.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum CondInit {
    Normal,
    Zero,
}

impl ProgramConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !(2..=10).contains(&self.graph_depth) {
            return Err("graph_depth must be between 2 and 10".into());
        }
        if !(self.search_fraction.is_finite() && (0.0..=1.0).contains(&self.search_fraction)) {
            return Err("search_fraction must be in [0, 1]".into());
        }
        if !(self.crisp_ramp.is_finite() && (0.0..=1.0).contains(&self.crisp_ramp)) {
            return Err("crisp_ramp must be in [0, 1]".into());
        }
        self.validate_simplify()
    }

    /// The simplification's settings (`program.simplify_*`, `metaprl simplify`'s options).
    pub fn validate_simplify(&self) -> std::result::Result<(), String> {
        if !(self.simplify_margin.is_finite() && (0.0..1.0).contains(&self.simplify_margin)) {
            return Err("simplify_margin (--margin) must be in [0, 1)".into());
        }
        if !(self.simplify_refit_l1.is_finite() && (0.0..=1.0).contains(&self.simplify_refit_l1)) {
            return Err("simplify_refit_l1 (--refit-l1) must be in [0, 1]".into());
        }
        if !(self.simplify_crisp_margin.is_finite() && (0.0..=10.0).contains(&self.simplify_crisp_margin)) {
            return Err("simplify_crisp_margin (--crisp-margin) must be in [0, 10]".into());
        }
        if self.simplify_crisp_first && !(self.simplify_crisp && self.simplify_refit_l1 > 0.0) {
            return Err(
                "simplify_crisp_first (--crisp-first) tries the crisp reading of the refit: it needs \
                        simplify_crisp = true and simplify_refit_l1 > 0"
                    .into(),
            );
        }
        if self.simplify_eliminate && self.simplify_refit_l1 <= 0.0 {
            return Err(
                "simplify_eliminate (--eliminate) refits the program without each term: it needs \
                        simplify_refit_l1 > 0"
                    .into(),
            );
        }
        if !(self.simplify_margin_cap.is_finite() && (0.0..=100.0).contains(&self.simplify_margin_cap)) {
            return Err("simplify_margin_cap (--margin-cap) must be in [0, 100]".into());
        }
        if !(self.simplify_explore.is_finite() && (0.0..1.0).contains(&self.simplify_explore)) {
            return Err("simplify_explore (--explore) must be in [0, 1)".into());
        }
        if !(1..=10_000).contains(&self.simplify_episodes) {
            return Err("simplify_episodes (--episodes) must be between 1 and 10000".into());
        }
        Ok(())
    }
}

/// Which features the conditions and the leaves of a program may read, one flag per feature
/// (`program.cond_features`, `program.leaf_features`; `None`: every feature). Move-shared
/// leaves have no weight per feature, so the leaves' mask has nothing to hold there.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FeatureMasks {
    pub cond: Option<Vec<bool>>,
    pub leaf: Option<Vec<bool>>,
}

/// The deepest program a graph can hold (graph depth at most 10, see [`ProgramConfig`]).
pub const MAX_PROGRAM_DEPTH: usize = 9;

/// The softmax temperature β of the leaves *(authors' code)*.
pub const BETA: f32 = 0.5;

/// Which parameters the next PPO update trains (bilevel optimisation, SPEC §2.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Phase {
    /// The cells φ, with W frozen.
    Cells,
    /// The architecture weights W, with φ frozen.
    Arch,
}

/// The shape of a program policy, enough to rebuild it from a checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProgramShape {
    pub cells: CellKind,
    /// Program depths present: 1…(graph depth − 1) while searching, [d*] once extracted.
    pub depths: Vec<usize>,
    /// Standard or move-shared leaves (left out of a standard program's sidecar).
    #[serde(default, skip_serializing_if = "LeafKind::is_standard")]
    pub leaf: LeafKind,
}

impl ProgramShape {
    /// The search graph of graph depth `graph_depth` (paper: 6, programs of depth 1…5).
    pub fn search(cells: CellKind, graph_depth: usize) -> Self {
        Self {
            cells,
            depths: (1..graph_depth).collect(),
            leaf: LeafKind::Standard,
        }
    }
    /// This shape with `leaf` leaves.
    pub fn with_leaf(self, leaf: LeafKind) -> Self {
        Self { leaf, ..self }
    }
    /// Number of condition cells (and then-leaves).
    pub fn conditions(&self) -> usize {
        self.depths.iter().max().copied().unwrap_or(1) - 1
    }
}

/// A programmatic policy: the search graph, or one extracted program.
#[derive(Clone, Debug)]
pub struct ProgramActor {
    shape: ProgramShape,
    graph: Graph,
    params: ParamSet,
    phase: Phase,
    tape: GraphTape<f32>,
    /// The GRU cells' recurrent state (empty for linear cells).
    h: Vec<f32>,
    /// log v and v, derived from W: recomputed before the next rollout step once W may have
    /// changed.
    log_v: Vec<f32>,
    v: Vec<f32>,
    log_v_stale: bool,
    /// Move-shared leaves expanded into the standard layout ([`Graph::expand_leaves`]), with
    /// log v when the parameters may have changed.
    leaf_cache: Vec<f32>,
    /// Rollout scratch: condition values, leaf logits, the chain's scratch, log-probabilities.
    cond: Vec<f32>,
    then: Vec<f32>,
    els: Vec<f32>,
    chain: Vec<f32>,
    lsm: Vec<f32>,
    /// Rollouts play the crisp reading, each condition true or false (B > 0.5), instead of the
    /// soft chain: in rollouts and, with `program.conditions = crisp`, in the training pass
    /// ([`set_hardness`](Self::set_hardness); 0 soft, 1 crisp).
    hardness: f32,
    /// Rollouts read each feature clipped to this range
    /// ([`set_input_clip`](Self::set_input_clip)), into `clipped`.
    clip: Option<InputClip>,
    clipped: Vec<f32>,
    /// Which features the conditions and the leaves may read (`program.cond_features`,
    /// `program.leaf_features`).
    features: FeatureMasks,
    /// Per parameter, whether `features` holds it at 0 (`None` without a mask): computed once
    /// in [`set_features`](Self::set_features), read by every update's
    /// [`restrict_grad`](Actor::restrict_grad).
    held: Option<Vec<bool>>,
    /// Per parameter, whether it is a term pruned in training (`reptile.prune_terms`): held
    /// at 0 by [`restrict_grad`](Actor::restrict_grad) as the masked features' weights are;
    /// `None`: none.
    pruned: Option<Vec<bool>>,
}

impl ProgramActor {
    /// A fresh program policy. Leaf weights start small (N(0, 0.01²)) so the first policy is
    /// near uniform, like the MLP actor's 0.01 head; architecture logits start at 0.
    pub fn new(shape: ProgramShape, obs_dim: usize, n_actions: usize, rng: &mut impl Rng) -> Self {
        assert!(!shape.depths.is_empty(), "a program needs at least one depth");
        assert!(n_actions <= MAX_ACTIONS, "at most {MAX_ACTIONS} actions");
        let (k, e, a, d) = (shape.conditions(), shape.depths.len(), n_actions, obs_dim);
        let mut params = ParamSet::new();
        let cells = Cells::new(shape.cells, k, d, &mut params, rng);
        let small = Normal::new(0.0f32, 0.01).expect("valid normal");
        let mut leaf = |n: usize| -> Vec<f32> { (0..n).map(|_| small.sample(rng)).collect() };
        match shape.leaf {
            LeafKind::Standard => {
                params.add("then.weight", &leaf(k * a * d), &[k * a, d]);
                params.add("then.bias", &vec![0.0; k * a], &[1, k * a]);
                params.add("else.weight", &leaf(e * a * d), &[e * a, d]);
                params.add("else.bias", &vec![0.0; e * a], &[1, e * a]);
            }
            LeafKind::Shared => {
                let f = MoveFeatures::for_sizes(d, a)
                    .unwrap_or_else(|| panic!("move-shared leaves are for Hanoi, not {d} features and {a} actions"))
                    .n_features();
                params.add("then.shared", &leaf(k * f), &[k, f]);
                params.add("else.shared", &leaf(e * f), &[e, f]);
            }
        }
        if e > 1 {
            params.add("arch.logits", &vec![0.0; (e - 1) * 2], &[e - 1, 2]);
        }
        let graph = Graph::new(cells, &shape, d, a);
        assert_eq!(params.len(), graph.n_params());
        Self {
            h: vec![0.0; cells.state_len()],
            log_v: vec![0.0; e],
            v: vec![0.0; e],
            log_v_stale: true,
            leaf_cache: Vec::new(),
            cond: vec![0.0; k],
            then: vec![0.0; k * a],
            els: vec![0.0; e * a],
            chain: vec![0.0; graph.rollout_scratch()],
            lsm: vec![0.0; 2 * e],
            hardness: 0.0,
            clip: None,
            clipped: vec![0.0; d],
            features: FeatureMasks::default(),
            held: None,
            pruned: None,
            shape,
            graph,
            params,
            phase: Phase::Cells,
            tape: GraphTape::default(),
        }
    }

    pub fn shape(&self) -> &ProgramShape {
        &self.shape
    }

    /// The leaves' weight tensors (their biases apart): the then-leaves' and the else-leaves'.
    fn leaf_weights(&self) -> [&'static str; 2] {
        match self.shape.leaf {
            LeafKind::Standard => ["then.weight", "else.weight"],
            LeafKind::Shared => ["then.shared", "else.shared"],
        }
    }

    /// The leaves in the standard layout, `[then weights [K·A, D], then biases [K·A], else
    /// weights [E·A, D], else biases [E·A]]`: a move-shared program's expanded, so that
    /// printing and exports read every program's leaves alike.
    pub fn standard_leaves(&self) -> [Vec<f32>; 4] {
        let mut buf = Vec::new();
        self.graph.expand_leaves(self.params.values(), &mut buf);
        self.graph.leaf_slices(self.params.values(), &buf).map(<[f32]>::to_vec)
    }

    /// Re-initialise the leaves' and conditions' weights as `cfg` says (the default, normal
    /// for both, is what [`new`](Self::new) drew, and is left as it is).
    pub fn initialise(&mut self, cfg: &ProgramConfig) {
        let fill = match cfg.leaf_init {
            LeafInit::Normal => None,
            LeafInit::Zero => Some(0.0),
            LeafInit::Ones => Some(1.0),
        };
        if let Some(x) = fill {
            for name in self.leaf_weights() {
                self.params_mut().get_mut(name).fill(x);
            }
        }
        if cfg.cond_init == CondInit::Zero {
            let names: &[&str] = match self.shape.cells {
                CellKind::Linear => &["cond.theta"],
                CellKind::Gru => &["cond.gru.w_ih", "cond.gru.w_hh"],
            };
            for name in names {
                self.params_mut().get_mut(name).fill(0.0);
            }
        }
    }
    /// Play the crisp reading (`metaprl eval --crisp`, a checkpoint saved with `reading: crisp`,
    /// `program.conditions = crisp`): every condition is true or false (B > 0.5), so the first
    /// true condition's leaf acts alone, in rollouts and in the training pass, whose gradient
    /// reaches each soft B straight through ([`Graph::hardness`]). Off: the paper's soft chain
    /// (SPEC §2.2).
    pub fn set_crisp(&mut self, crisp: bool) {
        self.set_hardness(if crisp { 1.0 } else { 0.0 });
    }
    pub fn is_crisp(&self) -> bool {
        self.hardness >= 1.0
    }
    /// How crisp the conditions act, in play and in training ([`Graph::hardness`]): the
    /// schedule from the soft chain (0) to the crisp program (1) of `program.crisp_ramp`.
    pub fn set_hardness(&mut self, hardness: f32) {
        self.hardness = hardness.clamp(0.0, 1.0);
        self.graph.hardness = self.hardness;
    }
    pub fn hardness(&self) -> f32 {
        self.hardness
    }
    /// The conditions' values at the last rollout step (as the chain read them).
    pub fn last_conditions(&self) -> &[f32] {
        &self.cond
    }
    /// The condition values B `[N, K]` of the last training pass ([`Actor::forward`]): soft,
    /// whatever the reading.
    pub fn forward_conditions(&self) -> &[f32] {
        Graph::conditions_of(&self.tape)
    }
    /// [`Graph::add_condition_hinge_grad`] after the last training pass: add the hinge's
    /// gradient to `grad`, return its loss.
    pub fn add_condition_hinge_grad(&mut self, want: f32, grad: &mut [f32]) -> f32 {
        self.graph
            .add_condition_hinge_grad(self.params.values(), &mut self.tape, want, grad)
    }
    /// The branch the last rollout step took as the program prints: the first condition that
    /// held (B > 0.5), or the number of conditions for the final else leaf.
    pub fn last_branch(&self) -> usize {
        self.cond.iter().position(|&b| b > 0.5).unwrap_or(self.cond.len())
    }
    /// Play with each feature clipped to `range`, the range seen in training (`program.clip_to_seen`; `None` plays the features as they are). Rollouts only:
    /// on every state seen in training the clip changes nothing, so the training passes need
    /// none; an unseen state reads as the nearest corner of what training saw, where the linear
    /// expressions are what training made them rather than extrapolations.
    pub fn set_input_clip(&mut self, range: Option<InputClip>) {
        if let Some(InputClip { lo, hi }) = &range {
            assert!(
                lo.len() == self.obs_dim() && hi.len() == self.obs_dim(),
                "one range per feature"
            );
        }
        self.clip = range;
    }
    pub fn input_clip(&self) -> Option<&InputClip> {
        self.clip.as_ref()
    }
    /// Let the conditions and the leaves read only the features their masks allow
    /// (`program.cond_features`, `program.leaf_features`): their input weights (linear θ, GRU
    /// input weights, the leaves' weights) on the others are set to 0 here and kept there by
    /// [`restrict_grad`](Actor::restrict_grad), which zeroes their gradient (so Adam never moves
    /// them and the gradient norm clipped is the one of the weights that train).
    pub fn set_features(&mut self, features: FeatureMasks) {
        for mask in [&features.cond, &features.leaf].into_iter().flatten() {
            assert_eq!(mask.len(), self.obs_dim(), "one flag per feature");
        }
        self.features = features;
        self.held = (self.features != FeatureMasks::default()).then(|| self.held_by_features());
        if let Some(held) = &self.held {
            for (w, &h) in self.params.values_mut().iter_mut().zip(held) {
                if h {
                    *w = 0.0;
                }
            }
        }
    }
    pub fn features(&self) -> &FeatureMasks {
        &self.features
    }
    /// Per parameter, whether a feature mask holds it at 0.
    fn held_by_features(&self) -> Vec<bool> {
        let mut held = vec![false; self.params.len()];
        let d = self.obs_dim();
        let cond = self.cond_input();
        for &(w, _) in self.input_maps() {
            let mask = if w == cond {
                &self.features.cond
            } else {
                &self.features.leaf
            };
            if let Some(mask) = mask {
                for (i, j) in self.params.range(w).enumerate() {
                    held[j] = !mask[i % d];
                }
            }
        }
        held
    }
    /// The program's terms free to train, as (parameter index, the feature it reads): the input
    /// weights of its conditions and leaves (the `w·feature`s it prints), less those
    /// the feature masks hold at 0. Move-shared leaves have no such weight of their own.
    pub fn term_slots(&self) -> Vec<(usize, usize)> {
        let d = self.obs_dim();
        let mut out = Vec::new();
        for &(w, _) in self.input_maps() {
            for (i, j) in self.params.range(w).enumerate() {
                if !self.held.as_ref().is_some_and(|h| h[j]) {
                    out.push((j, i % d));
                }
            }
        }
        out
    }
    /// Prune the terms where `pruned` (one flag per parameter) is true: set to 0 here and kept
    /// there by [`restrict_grad`](Actor::restrict_grad) (`reptile.prune_terms`; `None`: none).
    pub fn set_pruned(&mut self, pruned: Option<Vec<bool>>) {
        if let Some(mask) = &pruned {
            assert_eq!(mask.len(), self.params.len(), "one flag per parameter");
            for (w, &p) in self.params.values_mut().iter_mut().zip(mask) {
                if p {
                    *w = 0.0;
                }
            }
        }
        self.pruned = pruned;
    }
    pub fn pruned(&self) -> Option<&[bool]> {
        self.pruned.as_deref()
    }
    /// The conditions' input weights: rows of `obs_dim` weights, one column per feature.
    fn cond_input(&self) -> &'static str {
        match self.shape.cells {
            CellKind::Linear => "cond.theta",
            CellKind::Gru => "cond.gru.w_ih",
        }
    }
    /// Fold the features that never varied in training into the biases (`constant`: feature,
    /// its one value), in every affine map over the observation: the conditions' weights (linear
    /// θ, GRU input weights) and the leaves'. On every state seen in training the program acts
    /// bit for bit as before up to rounding; on an unseen state it no longer reads those
    /// features, whose weights no gradient ever reached (they kept their initial values).
    pub fn fold_constant_features(&mut self, constant: &[(usize, f32)]) {
        // The feature's column reads 0 and its value goes into the bias: x' = 0·x + value.
        let (mut scale, mut shift) = (vec![1.0; self.obs_dim()], vec![0.0; self.obs_dim()]);
        for &(i, value) in constant {
            (scale[i], shift[i]) = (0.0, f64::from(value));
        }
        self.fold_input_affine(&scale, &shift);
    }
    /// Every affine map over the observation, as (weight `[out, d]`, bias) tensor names: the
    /// conditions' (linear θ, GRU input weights) and the leaves'. Move-shared leaves are no
    /// such map of their own (one weight reads a feature of every peg), so only the
    /// conditions are listed: a shared program cannot fold a per-feature transform into its
    /// leaves (`program.leaf = shared` refuses `ppo.normalize_obs`; a constant feature stays
    /// in its leaves, as they print).
    fn input_maps(&self) -> &'static [(&'static str, &'static str)] {
        if self.shape.leaf == LeafKind::Shared {
            return match self.shape.cells {
                CellKind::Linear => &[("cond.theta", "cond.bias")],
                CellKind::Gru => &[("cond.gru.w_ih", "cond.gru.b_ih")],
            };
        }
        match self.shape.cells {
            CellKind::Linear => &[
                ("cond.theta", "cond.bias"),
                ("then.weight", "then.bias"),
                ("else.weight", "else.bias"),
            ],
            CellKind::Gru => &[
                ("cond.gru.w_ih", "cond.gru.b_ih"),
                ("then.weight", "then.bias"),
                ("else.weight", "else.bias"),
            ],
        }
    }
    /// The layout and the generic training pass.
    pub fn graph(&self) -> &Graph {
        &self.graph
    }
    pub fn obs_dim(&self) -> usize {
        self.graph.d
    }
    pub fn n_actions(&self) -> usize {
        self.graph.a
    }
    pub fn phase(&self) -> Phase {
        self.phase
    }
    pub fn set_phase(&mut self, phase: Phase) {
        self.phase = if self.graph.has_arch() { phase } else { Phase::Cells };
    }
    /// The values of the cells φ (every parameter but W).
    pub fn cell_params(&self) -> &[f32] {
        &self.params.values()[self.graph.groups()[0].clone()]
    }
    /// The architecture weights W (empty once extracted).
    pub fn arch_params(&self) -> &[f32] {
        &self.params.values()[self.graph.groups()[1].clone()]
    }

    /// The architecture distribution v over [`ProgramShape::depths`].
    pub fn depth_distribution(&self) -> Vec<f32> {
        let e = self.shape.depths.len();
        let (mut log_v, mut lsm, mut sm) = (vec![0.0f32; e], vec![0.0f32; 2 * e], vec![0.0f32; 2 * e]);
        self.graph.log_v(self.params.values(), &mut log_v, &mut lsm, &mut sm);
        log_v.iter().map(|l| l.exp()).collect()
    }

    /// Set the stop/continue logits so that v is uniform over the depths: stop at the d-th of
    /// the E depths with probability 1/(E − d + 1).
    pub fn set_uniform_depth_prior(&mut self) {
        if !self.graph.has_arch() {
            return;
        }
        let e = self.shape.depths.len();
        let logits: Vec<f32> = (0..e - 1)
            .flat_map(|d| {
                let stop = 1.0 / (e - d) as f32;
                [stop.ln(), (1.0 - stop).ln()]
            })
            .collect();
        self.params_mut().get_mut("arch.logits").copy_from_slice(&logits);
    }

    /// The most likely depth d* = argmax v.
    pub fn best_depth(&self) -> usize {
        let v = self.depth_distribution();
        self.shape.depths[crate::policy::argmax(&v)]
    }

    /// The discrete program of depth `depth` (default d*), with copies of its cells.
    pub fn extract(&self, depth: Option<usize>, rng: &mut impl Rng) -> anyhow::Result<ProgramActor> {
        let depth = depth.unwrap_or_else(|| self.best_depth());
        let Some(pos) = self.shape.depths.iter().position(|&d| d == depth) else {
            anyhow::bail!(
                "no program of depth {depth} in this graph (depths {:?})",
                self.shape.depths
            );
        };
        let shape = ProgramShape {
            cells: self.shape.cells,
            depths: vec![depth],
            leaf: self.shape.leaf,
        };
        let mut out = ProgramActor::new(shape, self.obs_dim(), self.n_actions(), rng);
        let keep = depth - 1;
        out.graph
            .cells
            .copy_from(&mut out.params, &self.graph.cells, &self.params, keep);
        let src = &self.params;
        let dst = &mut out.params;
        // Per leaf, each tensor's length: (then, else) for weights and biases of standard
        // leaves, the shared weights alone.
        let (a, d) = (self.n_actions(), self.obs_dim());
        let per_leaf: Vec<(&str, &str, usize)> = match self.shape.leaf {
            LeafKind::Standard => vec![("then.weight", "else.weight", a * d), ("then.bias", "else.bias", a)],
            LeafKind::Shared => {
                let f = self.graph.shared.as_ref().map_or(0, MoveFeatures::n_features);
                vec![("then.shared", "else.shared", f)]
            }
        };
        for (then, els, n) in per_leaf {
            dst.get_mut(then).copy_from_slice(&src.get(then)[..keep * n]);
            dst.get_mut(els).copy_from_slice(&src.get(els)[pos * n..(pos + 1) * n]);
        }
        // The copied weights the masks hold are 0 already: this records the masks for the
        // extracted program's own layout.
        out.set_features(self.features.clone());
        Ok(out)
    }

    /// Recompute log v, v and the expanded shared leaves if the parameters may have changed.
    fn refresh_log_v(&mut self) {
        if self.log_v_stale {
            self.graph.expand_leaves(self.params.values(), &mut self.leaf_cache);
            let mut sm = [0.0f32; 2 * graph::MAX_DEPTHS];
            self.graph
                .log_v(self.params.values(), &mut self.log_v, &mut self.lsm, &mut sm);
            self.v.iter_mut().zip(&self.log_v).for_each(|(v, l)| *v = l.exp());
            self.log_v_stale = false;
        }
    }
}

impl Actor for ProgramActor {
    fn params(&self) -> &ParamSet {
        &self.params
    }
    fn params_mut(&mut self) -> &mut ParamSet {
        self.log_v_stale = true;
        &mut self.params
    }
    fn groups(&self) -> Vec<Range<usize>> {
        self.graph.groups().to_vec()
    }
    fn active_group(&self) -> usize {
        match self.phase {
            Phase::Cells => 0,
            Phase::Arch => 1,
        }
    }
    fn set_active_group(&mut self, group: usize) {
        self.set_phase(if group == 0 { Phase::Cells } else { Phase::Arch });
    }

    fn forward(&mut self, obs: &[f32], seq: Option<&Sequences>) -> &[f32] {
        self.graph.log_probs(self.params.values(), obs, seq, &mut self.tape)
    }

    fn backward(&mut self, d_log_probs: &[f32], grad: &mut [f32]) {
        let group = Some(self.active_group());
        ActorPass::backward(
            &self.graph,
            self.params.values(),
            &mut self.tape,
            d_log_probs,
            grad,
            group,
        );
    }

    /// The weights are the leaves' (`then.weight`, `else.weight`, or a move-shared program's
    /// `then.shared`, `else.shared`) and the conditions' input
    /// weights (linear θ, GRU `w_ih`): the terms a printed program shows. Biases, the GRU's
    /// recurrent weights and read-outs are not penalised. In a search graph, only while its
    /// cells train (W has no weights to make sparse); whether a search graph is penalised at
    /// all is the caller's choice ([`Actor::is_search`], `ppo.l1_search`).
    fn add_l1_grad(&self, leaves: f32, conditions: f32, grad: &mut [f32]) {
        if self.phase == Phase::Arch || (leaves == 0.0 && conditions == 0.0) {
            return;
        }
        let cond = self.cond_input();
        let values = self.params.values();
        let [then, els] = self.leaf_weights();
        for (name, l1) in [(then, leaves), (els, leaves), (cond, conditions)] {
            if l1 == 0.0 {
                continue;
            }
            let r = self.params.range(name);
            for (g, &w) in grad[r.clone()].iter_mut().zip(&values[r]) {
                if w != 0.0 {
                    *g += l1.copysign(w);
                }
            }
        }
    }

    fn fold_input_affine(&mut self, scale: &[f64], shift: &[f64]) {
        for &(w, b) in self.input_maps() {
            self.params_mut().fold_input_affine(w, b, scale, shift);
        }
    }

    fn restrict_grad(&self, grad: &mut [f32]) {
        if let Some(held) = &self.held {
            for (g, &h) in grad.iter_mut().zip(held) {
                if h {
                    *g = 0.0;
                }
            }
        }
        if let Some(pruned) = &self.pruned {
            grad.iter_mut()
                .zip(pruned)
                .filter(|(_, p)| **p)
                .for_each(|(g, _)| *g = 0.0);
        }
    }

    fn is_search(&self) -> bool {
        self.graph.has_arch()
    }

    fn precompute_frozen(&mut self, obs: &[f32], seq: Option<&Sequences>) -> bool {
        if self.phase != Phase::Arch || !self.graph.has_arch() {
            return false;
        }
        self.graph
            .precompute_depths(self.params.values(), obs, seq, &mut self.tape);
        true
    }

    fn forward_rows(&mut self, rows: &[usize]) -> &[f32] {
        self.graph.log_probs_frozen(self.params.values(), rows, &mut self.tape)
    }

    /// The same computation as [`forward`](Actor::forward) for one state (plain Rust, no
    /// allocation): the cells' step, the leaves, and the chain the training pass uses.
    fn probs(&mut self, obs: &[f32], out: &mut [f32]) {
        self.refresh_log_v();
        let obs = match &self.clip {
            Some(clip) => {
                clip.clip_into(obs, &mut self.clipped);
                &self.clipped[..]
            }
            None => obs,
        };
        let scratch = Scratch {
            h: &mut self.h,
            cond: &mut self.cond,
            then: &mut self.then,
            els: &mut self.els,
            chain: &mut self.chain,
            hardness: self.hardness,
        };
        rollout(
            &self.graph,
            (self.params.values(), &self.leaf_cache),
            (&self.log_v, &self.v),
            obs,
            scratch,
            out,
        );
    }

    fn state(&self) -> &[f32] {
        &self.h
    }
    fn set_state(&mut self, state: &[f32]) {
        self.h.copy_from_slice(state);
    }
    fn reset_state(&mut self) {
        self.h.fill(0.0);
    }
}

/// The rollout's state and scratch.
struct Scratch<'a> {
    h: &'a mut [f32],
    cond: &'a mut [f32],
    then: &'a mut [f32],
    els: &'a mut [f32],
    chain: &'a mut [f32],
    hardness: f32,
}

crate::nn::with_avx2! {
    /// [`ProgramActor::probs`] on parameters `p` (and a move-shared program's expanded leaves)
    /// with `v` = (log v, v).
    fn rollout(graph: &Graph, p: (&[f32], &[f32]), v: (&[f32], &[f32]), obs: &[f32], s: Scratch, out: &mut [f32]) {
        let (p, leaves) = p;
        graph.cells.step(p, obs, s.h, s.cond);
        if s.hardness > 0.0 {
            s.cond.iter_mut().for_each(|b| *b = graph::harden(*b, s.hardness));
        }
        let [tw, tb, ew, eb] = graph.leaf_slices(p, leaves);
        affine_one(tw, tb, obs, s.then);
        affine_one(ew, eb, obs, s.els);
        graph.row_log_probs(s.cond, s.then, s.els, v, s.chain, out);
        out.iter_mut().for_each(|l| *l = l.exp());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn random_actor(cells: CellKind, seed: u64) -> ProgramActor {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut actor = ProgramActor::new(ProgramShape::search(cells, 6), 9, 6, &mut rng);
        // Spread every parameter so conditions and leaves are far from their start values.
        actor
            .params_mut()
            .values_mut()
            .iter_mut()
            .for_each(|w| *w = rng.random_range(-1.5..1.5));
        actor
    }

    fn check_rollout_equals_training(cells: CellKind) {
        let mut actor = random_actor(cells, 5);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let lengths = vec![7, 5, 9];
        let n: usize = lengths.iter().sum();
        let obs: Vec<f32> = (0..n * 9).map(|_| rng.random_range(-1.0..2.0)).collect();
        let k = actor.shape().conditions();
        let h0: Vec<f32> = (0..lengths.len() * k).map(|_| rng.random_range(-0.5..0.5)).collect();
        let seq = Sequences {
            lengths: lengths.clone(),
            h0: h0.clone(),
        };
        let lp = actor.forward(&obs, Some(&seq)).to_vec();
        let mut probs = [0.0f32; 6];
        let (mut row, mut worst) = (0, 0.0f32);
        for (c, &len) in lengths.iter().enumerate() {
            if cells == CellKind::Gru {
                actor.set_state(&h0[c * k..(c + 1) * k]);
            }
            for _ in 0..len {
                actor.probs(&obs[row * 9..(row + 1) * 9], &mut probs);
                assert!((probs.iter().sum::<f32>() - 1.0).abs() < 1e-5);
                for a in 0..6 {
                    worst = worst.max((probs[a].ln() - lp[row * 6 + a]).abs());
                }
                row += 1;
            }
        }
        assert!(worst < 1e-5, "{cells:?}: max log-prob difference {worst}");
    }

    #[test]
    fn rollout_forward_equals_training_forward_linear() {
        check_rollout_equals_training(CellKind::Linear);
    }

    #[test]
    fn rollout_forward_equals_training_forward_gru_across_chunks() {
        check_rollout_equals_training(CellKind::Gru);
    }

    /// Extreme leaves (log-probabilities far below f32's smallest probability) take the
    /// logsumexp path of the mixture: finite, and equal to the f64 computation.
    #[test]
    fn mixture_of_vanishing_probabilities_stays_finite() {
        let mut actor = random_actor(CellKind::Linear, 3);
        for name in ["then.weight", "else.weight"] {
            actor.params_mut().get_mut(name).iter_mut().for_each(|w| *w *= 200.0);
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let obs: Vec<f32> = (0..16 * 9).map(|_| rng.random_range(-1.0..1.0)).collect();
        let lp = actor.forward(&obs, None).to_vec();
        let p64: Vec<f64> = actor.params().values().iter().map(|&v| f64::from(v)).collect();
        let obs64: Vec<f64> = obs.iter().map(|&v| f64::from(v)).collect();
        let mut tape = GraphTape::<f64>::default();
        let want = actor.graph().log_probs(&p64, &obs64, None, &mut tape).to_vec();
        assert!(lp.iter().any(|&l| l < -200.0), "no vanishing probability: {lp:?}");
        for (a, b) in lp.iter().zip(&want) {
            assert!(
                a.is_finite() && (f64::from(*a) - b).abs() <= 1e-4 * b.abs().max(1.0),
                "{a} vs {b}"
            );
        }
        let mut grad = vec![0.0; actor.params().len()];
        actor.backward(&vec![1.0; lp.len()], &mut grad);
        assert!(grad.iter().all(|g| g.is_finite()));
    }

    #[test]
    fn depth_distribution_follows_stop_continue_logits() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut actor = ProgramActor::new(ProgramShape::search(CellKind::Linear, 6), 9, 6, &mut rng);
        let v = actor.depth_distribution();
        // All logits 0: stop with probability 1/2 at each of depths 1…4, depth 5 takes the rest.
        let want = [0.5, 0.25, 0.125, 0.0625, 0.0625];
        assert!(v.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-6), "{v:?}");
        actor.set_uniform_depth_prior();
        assert!(
            actor.depth_distribution().iter().all(|v| (v - 0.2).abs() < 1e-6),
            "{:?}",
            actor.depth_distribution()
        );
        // Make depth 3 certain: continue at 1, 2; stop at 3.
        actor
            .params_mut()
            .get_mut("arch.logits")
            .copy_from_slice(&[-20.0, 20.0, -20.0, 20.0, 20.0, -20.0, 0.0, 0.0]);
        assert_eq!(actor.best_depth(), 3);
        // The extracted depth-3 program acts as the (now pure depth-3) graph does.
        let mut program = actor.extract(None, &mut rng).unwrap();
        assert!(
            actor.extract(Some(6), &mut rng).is_err(),
            "depth 6 is not in a depth-6 graph"
        );
        assert_eq!(program.shape().depths, [3]);
        assert_eq!(program.shape().conditions(), 2);
        let obs: Vec<f32> = (0..9).map(|i| i as f32 * 0.1).collect();
        let (mut p1, mut p2) = ([0.0f32; 6], [0.0f32; 6]);
        actor.probs(&obs, &mut p1);
        program.probs(&obs, &mut p2);
        assert!(
            p1.iter().zip(&p2).all(|(a, b)| (a - b).abs() < 1e-5),
            "{p1:?} vs {p2:?}"
        );
    }

    /// Crisp play is the crisp reading: the first condition with B > 0.5 (the soft policy's
    /// own B, GRU state included) picks its then-leaf, else the final leaf, which acts alone.
    fn check_crisp_plays_the_first_true_condition(cells: CellKind) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut soft = random_actor(cells, 7).extract(Some(5), &mut rng).unwrap();
        if cells == CellKind::Gru {
            // Read-outs that follow the state's sign, so that every condition is sometimes true.
            soft.params_mut()
                .get_mut("cond.read.a")
                .iter_mut()
                .for_each(|a| *a = 5.0);
            soft.params_mut().get_mut("cond.read.b").fill(0.0);
        }
        let mut crisp = soft.clone();
        crisp.set_crisp(true);
        let (k, a) = (soft.shape().conditions(), soft.n_actions());
        let (mut ps, mut pc) = ([0.0f32; 6], [0.0f32; 6]);
        let mut leaves_used = std::collections::BTreeSet::new();
        for _ in 0..200 {
            let obs: Vec<f32> = (0..9).map(|_| rng.random_range(-1.0..2.0)).collect();
            soft.probs(&obs, &mut ps);
            crisp.probs(&obs, &mut pc);
            assert_eq!(soft.h, crisp.h, "crisp play must not change the GRU state");
            let first = soft.cond.iter().position(|&b| b > 0.5);
            leaves_used.insert(first.unwrap_or(k));
            let leaf = match first {
                Some(i) => &soft.then[i * a..(i + 1) * a],
                None => &soft.els[..a],
            };
            let mut want: Vec<f32> = leaf.iter().map(|l| l / BETA).collect();
            crate::policy::softmax_in_place(&mut want);
            assert!(
                pc.iter().zip(&want).all(|(x, y)| (x - y).abs() < 1e-6),
                "{cells:?}: {pc:?} vs leaf {first:?} {want:?}"
            );
        }
        assert!(leaves_used.len() >= 3, "{cells:?}: only leaves {leaves_used:?} tested");
    }

    #[test]
    fn crisp_plays_the_first_true_condition_linear() {
        check_crisp_plays_the_first_true_condition(CellKind::Linear);
    }

    #[test]
    fn crisp_plays_the_first_true_condition_gru() {
        check_crisp_plays_the_first_true_condition(CellKind::Gru);
    }

    /// An input clip plays every state as its clipped copy, which on a state inside the range
    /// is the state itself (bit for bit), and changes nothing in the GRU state's evolution but
    /// through the clipped inputs; removing it plays the features as they are again.
    fn check_input_clip_plays_the_clipped_state(cells: CellKind) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        let plain = random_actor(cells, 7).extract(Some(4), &mut rng).unwrap();
        let (lo, hi): (Vec<f32>, Vec<f32>) = (0..9).map(|i| (-0.5 + 0.05 * i as f32, 0.5 + 0.1 * i as f32)).unzip();
        let mut clipped = plain.clone();
        clipped.set_input_clip(Some(InputClip {
            lo: lo.clone(),
            hi: hi.clone(),
        }));
        let (mut reference, mut changed) = (plain.clone(), 0);
        let (mut pc, mut pr) = ([0.0f32; 6], [0.0f32; 6]);
        for step in 0..300 {
            // Every third state inside the range, the others anywhere.
            let obs: Vec<f32> = (0..9)
                .map(|i| {
                    if step % 3 == 0 {
                        rng.random_range(lo[i]..hi[i])
                    } else {
                        rng.random_range(-2.0..3.0)
                    }
                })
                .collect();
            let inside: Vec<f32> = obs
                .iter()
                .zip(lo.iter().zip(&hi))
                .map(|(x, (l, h))| x.max(*l).min(*h))
                .collect();
            changed += usize::from(inside != obs);
            clipped.probs(&obs, &mut pc);
            reference.probs(&inside, &mut pr);
            assert_eq!(pc, pr, "{cells:?}: the clipped policy plays the clipped state");
            assert_eq!(clipped.h, reference.h, "{cells:?}: the same GRU state");
        }
        assert!(changed >= 150, "{cells:?}: only {changed} states were clipped");
        let mut unclipped = clipped.clone();
        unclipped.set_input_clip(None);
        let mut fresh = plain.clone();
        fresh.set_state(&unclipped.h.clone());
        let obs = [3.0f32; 9];
        unclipped.probs(&obs, &mut pc);
        fresh.probs(&obs, &mut pr);
        assert_eq!(pc, pr, "{cells:?}: without the clip the features play as they are");
    }

    #[test]
    fn input_clip_plays_the_clipped_state_linear() {
        check_input_clip_plays_the_clipped_state(CellKind::Linear);
    }

    #[test]
    fn input_clip_plays_the_clipped_state_gru() {
        check_input_clip_plays_the_clipped_state(CellKind::Gru);
    }

    /// Folding the features that never varied plays as before wherever they keep their value,
    /// and ignores them elsewhere: a state reads as if they had it.
    fn check_fold_ignores_the_constant_features(cells: CellKind) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(13);
        let plain = random_actor(cells, 7).extract(Some(4), &mut rng).unwrap();
        let constant = [(2usize, 0.0f32), (5, 0.7)];
        let mut folded = plain.clone();
        folded.fold_constant_features(&constant);
        for &(i, _) in &constant {
            assert!(folded.params().get("then.weight").chunks(9).all(|row| row[i] == 0.0));
        }
        let mut reference = plain.clone();
        let (mut pf, mut pr) = ([0.0f32; 6], [0.0f32; 6]);
        for _ in 0..200 {
            let mut obs: Vec<f32> = (0..9).map(|_| rng.random_range(-1.0..2.0)).collect();
            folded.probs(&obs, &mut pf);
            for &(i, v) in &constant {
                obs[i] = v;
            }
            reference.probs(&obs, &mut pr);
            assert!(
                pf.iter().zip(&pr).all(|(a, b)| (a - b).abs() < 1e-5),
                "{cells:?}: {pf:?} vs {pr:?}"
            );
        }
    }

    #[test]
    fn fold_ignores_the_constant_features_linear() {
        check_fold_ignores_the_constant_features(CellKind::Linear);
    }

    #[test]
    fn fold_ignores_the_constant_features_gru() {
        check_fold_ignores_the_constant_features(CellKind::Gru);
    }
}
