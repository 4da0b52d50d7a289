//! The verified simplification of a trained program (SPEC §2.2): choose the reading it plays,
//! then drop terms and round weights wherever its greedy actions stay the same on every
//! recorded state.
//!
//! The states are recorded sequences of observations (one per training variant, the GRU state
//! carried along, as evaluation carries it) with the trained policy's greedy action at each.
//! Every candidate change is checked by replaying every sequence with the program's own
//! recurrent state, exactly as it plays ([`ProgramActor::probs`]), and kept only if every action
//! is the recorded one: the closed-loop episodes the states came from are then the same.
//!
//! The reading is crisp if the crisp reading already acts as the trained (soft) policy on every
//! recorded state, else soft. Candidates are tried smallest effect first (|weight| times the
//! range of what it multiplies over the recorded states), in runs that double while they are
//! accepted and halve when one is not, so a program whose terms mostly go takes few checks.
//! A feature that never varied over the recorded states has its term folded into the bias
//! (w·x → the bias plus w·value), the others dropped (w → 0). Then conditions left without a
//! term are removed (one that never holds with its leaf; one that always holds ends the chain:
//! exact in the crisp reading, checked in the soft one, where B = σ(b) weighs its leaf by a
//! constant), and the weights rounded to 2 significant digits, then 1.
//!
//! With a refit ([`Options::refit_l1`], not in the paper; the prune-and-retrain of network
//! pruning, Han et al., 2015), each round of dropping is followed by refitting the terms left:
//! full-batch Adam on a hinge loss that asks each recorded action for its margin (the floor
//! plus a slack) plus an L1 penalty on the weights, the dropped ones held at 0; the refitted
//! program is kept only if it passes the same check (every action, the margin kept), and a
//! round that then drops no term more is undone.

use anyhow::Result;

use super::ir::{Affine, Conditions, Gate, Program, Reading};
use super::{MAX_ACTIONS, ProgramActor};
use crate::nn::{Adam, AdamConfig, clip_grad_norm};
use crate::policy::{Actor, Sequences, argmax};

/// How the pass simplifies (`program.simplify_margin`, `program.simplify_refit_l1`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Options {
    /// The share in [0, 1) of each recorded state's margin a change must keep
    /// ([`simplify_keeping`]).
    pub keep: f32,
    /// The L1 penalty of the refit between rounds of dropping (0: no refit).
    pub refit_l1: f32,
    /// With a refit: when the soft reading was chosen, try refitting the program in the crisp
    /// reading (straight-through), kept if it passes the check.
    pub crisp: bool,
    /// With the crisp try: the least |logit B| every condition the crisp program reads (up to
    /// the first that holds) keeps on every recorded state, asked by the try's fit (a hinge)
    /// and checked from then on, so that no condition of the printed program sits at its
    /// threshold on the training states (0: none).
    pub crisp_margin: f32,
    /// The most (nats) of its margin any recorded state must keep: the floor is
    /// min(`keep` · margin, this), so a state decided by a wide margin need not keep half of
    /// it (0: no cap).
    pub margin_cap: f32,
    /// With the crisp try: try it first, from the weights as trained (every term still there)
    /// before any is dropped, and again after the soft rounds if that fails; its fits, and the
    /// refits of a program it made crisp, take [`CRISP_REFIT_STEPS`] with a crisp margin.
    pub crisp_first: bool,
    /// With a refit: after the rounds, backward elimination (not in the paper; Hastie et al.,
    /// 2009, §3.3): each term left, smallest effect first, is held at 0 and the rest refitted
    /// from where they are; the term stays out if the refit passes the check. It removes terms
    /// no plain drop does because the states they decide sit at their floor, where the others
    /// can take their part.
    pub eliminate: bool,
}

/// Full-batch Adam steps of one refit, at [`REFIT_LR`]: enough to move a weight by a few
/// units, as far as the trained programs' weights go.
pub const REFIT_STEPS: usize = 300;
/// Full-batch Adam steps of a fit in the crisp reading with `crisp_first` and a crisp margin:
/// from the weights as trained, routing every state to one leaf takes 10× a refit's steps (on
/// the Stacking screening programs, 300 leave 15 % of the recorded actions unfitted, 3,000
/// none).
pub const CRISP_REFIT_STEPS: usize = 3_000;
/// The refit's Adam learning rate (imitation's default, `imitate.lr`), decayed linearly to 0
/// so that the fitted weights settle.
pub const REFIT_LR: f64 = 1e-2;
/// The margin (nats) the refit asks of every state beyond its floor.
pub const REFIT_SLACK: f32 = 0.5;
/// The refit's gradient-norm clip, imitation's.
const REFIT_MAX_GRAD_NORM: f64 = 1.0;
/// At most this many rounds of refit and dropping.
pub const REFIT_ROUNDS: usize = 40;

/// The states a program is checked on: observation sequences, each replayed from a zero
/// recurrent state, and the action the trained policy took at each state.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Recorded {
    pub sequences: Vec<Sequence>,
}

/// One training variant's greedy episodes in a row: observations `[n, D]`, actions `[n]`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Sequence {
    pub obs: Vec<f32>,
    pub actions: Vec<usize>,
}

impl Recorded {
    pub fn states(&self) -> usize {
        self.sequences.iter().map(|s| s.actions.len()).sum()
    }
}

/// What the pass did.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// The simplified program, in its reading.
    pub program: Program,
    /// Sizes ([`Program::size`]) before and after.
    pub size_before: usize,
    pub size_after: usize,
    /// The recorded states, and those on which the trained program's crisp reading acts
    /// otherwise than its soft one.
    pub states: usize,
    pub crisp_disagreements: usize,
    /// Replays made (each of every recorded state).
    pub checks: usize,
}

/// `f` of `actor`'s action probabilities on every recorded state, in order (each sequence
/// replayed from a zero recurrent state).
fn replay<T>(actor: &mut ProgramActor, rec: &Recorded, f: impl Fn(&[f32]) -> T) -> Vec<T> {
    let (d, a) = (actor.obs_dim(), actor.n_actions());
    let mut probs = [0.0f32; MAX_ACTIONS];
    let mut out = Vec::with_capacity(rec.states());
    for seq in &rec.sequences {
        actor.reset_state();
        for obs in seq.obs.chunks_exact(d) {
            actor.probs(obs, &mut probs[..a]);
            out.push(f(&probs[..a]));
        }
    }
    out
}

/// The actions of `actor` on every recorded state, in order.
pub fn actions(actor: &mut ProgramActor, rec: &Recorded) -> Vec<usize> {
    replay(actor, rec, argmax)
}

/// Whether `actor` takes the recorded action on every recorded state (stops at the first that
/// differs).
pub fn agrees(actor: &mut ProgramActor, rec: &Recorded) -> bool {
    let (d, a) = (actor.obs_dim(), actor.n_actions());
    let mut probs = [0.0f32; MAX_ACTIONS];
    for seq in &rec.sequences {
        actor.reset_state();
        for (obs, &want) in seq.obs.chunks_exact(d).zip(&seq.actions) {
            actor.probs(obs, &mut probs[..a]);
            if argmax(&probs[..a]) != want {
                return false;
            }
        }
    }
    true
}

/// The states on which the crisp reading of `trained` acts otherwise than the recorded actions.
pub fn crisp_disagreements(trained: &Program, rec: &Recorded) -> Result<usize> {
    let mut crisp = Program {
        reading: Reading::Crisp,
        ..trained.clone()
    }
    .to_actor()?;
    let want = rec.sequences.iter().flat_map(|s| s.actions.iter().copied());
    Ok(actions(&mut crisp, rec)
        .into_iter()
        .zip(want)
        .filter(|(a, b)| a != b)
        .count())
}

/// The least |logit B| over the recorded states of the conditions `program` reads there (each
/// up to the first that holds; ∞ without conditions): how far its crisp reading is from
/// flipping a branch on them ([`Options::crisp_margin`]).
pub fn least_condition_margin(program: &Program, rec: &Recorded) -> Result<f32> {
    Ok(Batch::of(program, rec).least_condition_margin(&mut program.to_actor()?))
}

/// Simplify `trained` (its soft reading acts as `rec` recorded) on the recorded states.
pub fn simplify(trained: &Program, rec: &Recorded) -> Result<Outcome> {
    simplify_keeping(trained, rec, 0.0)
}

/// The greedy action's margin on every recorded state: its log-probability over the next
/// best action's (∞ with one action).
pub fn margins(actor: &mut ProgramActor, rec: &Recorded) -> Vec<f32> {
    replay(actor, rec, margin)
}

fn margin(probs: &[f32]) -> f32 {
    let best = argmax(probs);
    let next = (0..probs.len())
        .filter(|&i| i != best)
        .map(|i| probs[i])
        .fold(0.0f32, f32::max);
    probs[best].max(f32::MIN_POSITIVE).ln() - next.max(f32::MIN_POSITIVE).ln()
}

/// [`simplify`], a change kept only if on every recorded state the program also keeps at least
/// `keep` (in [0, 1]) of its margin before the pass (in its reading) for its action (log-probability over the
/// next best): a change that brings a decision to the edge on the training states is refused,
/// though it does not flip it there (`program.simplify_margin`).
pub fn simplify_keeping(trained: &Program, rec: &Recorded, keep: f32) -> Result<Outcome> {
    simplify_with(
        trained,
        rec,
        Options {
            keep,
            ..Options::default()
        },
    )
}

/// The pass with every option: [`simplify_keeping`] at `opts.keep`, with rounds of refitting
/// between rounds of dropping when `opts.refit_l1 > 0`.
pub fn simplify_with(trained: &Program, rec: &Recorded, opts: Options) -> Result<Outcome> {
    let keep = opts.keep;
    let disagreements = crisp_disagreements(trained, rec)?;
    let reading = if disagreements == 0 {
        Reading::Crisp
    } else {
        Reading::Soft
    };
    let mut pass = Pass {
        program: Program {
            reading,
            ..trained.clone()
        },
        actor: Program {
            reading,
            ..trained.clone()
        }
        .to_actor()?,
        rec,
        ranges: Ranges::of(trained, rec)?,
        checks: 0,
        floor: Vec::new(),
        cond_floor: 0.0,
        crisp_steps: REFIT_STEPS,
        batch: Batch::of(trained, rec),
    };
    if keep > 0.0 {
        // The margins of the program as it will play before any change: in its reading.
        let cap = if opts.margin_cap > 0.0 {
            opts.margin_cap
        } else {
            f32::INFINITY
        };
        pass.floor = margins(&mut pass.actor, rec)
            .into_iter()
            .map(|m| (keep * m).min(cap))
            .collect();
    }
    if opts.crisp_first {
        pass.crisp_steps = CRISP_REFIT_STEPS;
        if opts.refit_l1 > 0.0 && opts.crisp && reading == Reading::Soft {
            pass.try_crisp(opts.refit_l1, opts.crisp_margin)?;
        }
    }
    pass.drop_terms()?;
    if opts.refit_l1 > 0.0 {
        pass.refit_rounds(opts.refit_l1)?;
        if opts.crisp && pass.program.reading == Reading::Soft && pass.try_crisp(opts.refit_l1, opts.crisp_margin)? {
            pass.refit_rounds(opts.refit_l1)?;
        }
    }
    if opts.refit_l1 > 0.0 && opts.eliminate {
        pass.eliminate(opts.refit_l1)?;
    }
    pass.remove_constant_conditions()?;
    for digits in [2, 1] {
        pass.round(digits)?;
    }
    Ok(Outcome {
        size_before: trained.size(),
        size_after: pass.program.size(),
        program: pass.program,
        states: rec.states(),
        crisp_disagreements: disagreements,
        checks: pass.checks,
    })
}

/// Over the recorded states: each feature's range (as the program reads it, clipped) and its
/// value where it never varied, and each GRU unit's state range.
struct Ranges {
    feature: Vec<f32>,
    constant: Vec<Option<f32>>,
    state: Vec<f32>,
}

/// Every recorded observation in order, as `p` reads it (clipped to its input clip).
fn as_read(p: &Program, rec: &Recorded) -> Vec<f32> {
    let mut obs: Vec<f32> = rec.sequences.iter().flat_map(|s| s.obs.iter().copied()).collect();
    if let Some(clip) = &p.clip {
        let d = p.obs_dim();
        let mut row = vec![0.0; d];
        for x in obs.chunks_exact_mut(d) {
            clip.clip_into(x, &mut row);
            x.copy_from_slice(&row);
        }
    }
    obs
}

impl Ranges {
    fn of(p: &Program, rec: &Recorded) -> Result<Ranges> {
        let d = p.obs_dim();
        let (mut lo, mut hi) = (vec![f32::INFINITY; d], vec![f32::NEG_INFINITY; d]);
        for obs in as_read(p, rec).chunks_exact(d) {
            for i in 0..d {
                (lo[i], hi[i]) = (lo[i].min(obs[i]), hi[i].max(obs[i]));
            }
        }
        let k = p.conditions.len();
        let (mut hlo, mut hhi) = (vec![0.0f32; k], vec![0.0f32; k]);
        if matches!(p.conditions, Conditions::Gru(_)) {
            let mut actor = p.to_actor()?;
            let mut probs = [0.0f32; MAX_ACTIONS];
            let a = p.n_actions();
            for seq in &rec.sequences {
                actor.reset_state();
                for obs in seq.obs.chunks_exact(d) {
                    actor.probs(obs, &mut probs[..a]);
                    for (i, &h) in actor.state().iter().enumerate() {
                        (hlo[i], hhi[i]) = (hlo[i].min(h), hhi[i].max(h));
                    }
                }
            }
        }
        Ok(Ranges {
            feature: lo.iter().zip(&hi).map(|(l, h)| (h - l).max(0.0)).collect(),
            constant: lo.iter().zip(&hi).map(|(&l, &h)| (l == h).then_some(l)).collect(),
            state: hlo.iter().zip(&hhi).map(|(l, h)| h - l).collect(),
        })
    }
}

/// One value of a program: `w·x` or a bias.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Slot {
    /// Row `row` of condition `i` (linear), of gate `row` of unit `i` (GRU), of leaf `i`'s
    /// action `row`: its weight on feature `f`, or (`None`) its bias.
    Input(Where, usize, usize, Option<usize>),
    /// Gate `g` of GRU unit `i`: its recurrent weight (`true`) or bias.
    Recurrent(usize, usize, bool),
    /// GRU unit `i`'s read-out weight (`true`) or bias.
    Read(usize, bool),
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Where {
    Condition,
    Leaf,
}

/// What a slot's value multiplies.
enum Times {
    Feature(usize),
    State(usize),
    One,
}

impl Slot {
    fn times(self) -> Times {
        match self {
            Slot::Input(.., Some(f)) => Times::Feature(f),
            Slot::Recurrent(i, _, true) | Slot::Read(i, true) => Times::State(i),
            _ => Times::One,
        }
    }
    fn is_weight(self) -> bool {
        !matches!(self.times(), Times::One)
    }
    /// The bias of the expression this weight is a term of (where a constant term folds).
    fn bias(self) -> Slot {
        match self {
            Slot::Input(w, i, row, _) => Slot::Input(w, i, row, None),
            Slot::Recurrent(i, g, _) => Slot::Recurrent(i, g, false),
            Slot::Read(i, _) => Slot::Read(i, false),
        }
    }
}

fn affine_mut(p: &mut Program, w: Where, i: usize, row: usize) -> &mut Affine {
    match (w, &mut p.conditions) {
        (Where::Leaf, _) => &mut p.leaves[i][row],
        (Where::Condition, Conditions::Linear(c)) => &mut c[i],
        (Where::Condition, Conditions::Gru(u)) => &mut u[i].gates[row].input,
    }
}

fn gru_mut(p: &mut Program, i: usize, g: usize) -> &mut Gate {
    match &mut p.conditions {
        Conditions::Gru(u) => &mut u[i].gates[g],
        Conditions::Linear(_) => unreachable!("a recurrent slot of a linear program"),
    }
}

fn value_mut(p: &mut Program, s: Slot) -> &mut f32 {
    match s {
        Slot::Input(w, i, row, Some(f)) => &mut affine_mut(p, w, i, row).w[f],
        Slot::Input(w, i, row, None) => &mut affine_mut(p, w, i, row).b,
        Slot::Recurrent(i, g, true) => &mut gru_mut(p, i, g).w_h,
        Slot::Recurrent(i, g, false) => &mut gru_mut(p, i, g).b_h,
        Slot::Read(i, a) => {
            let Conditions::Gru(u) = &mut p.conditions else {
                unreachable!("a read-out of a linear program")
            };
            if a { &mut u[i].read_a } else { &mut u[i].read_b }
        }
    }
}

fn value(p: &Program, s: Slot) -> f32 {
    let affine = |w: Where, i: usize, row: usize| -> &Affine {
        match (w, &p.conditions) {
            (Where::Leaf, _) => &p.leaves[i][row],
            (Where::Condition, Conditions::Linear(c)) => &c[i],
            (Where::Condition, Conditions::Gru(u)) => &u[i].gates[row].input,
        }
    };
    let units = || match &p.conditions {
        Conditions::Gru(u) => u,
        Conditions::Linear(_) => unreachable!("a GRU slot of a linear program"),
    };
    match s {
        Slot::Input(w, i, row, Some(f)) => affine(w, i, row).w[f],
        Slot::Input(w, i, row, None) => affine(w, i, row).b,
        Slot::Recurrent(i, g, true) => units()[i].gates[g].w_h,
        Slot::Recurrent(i, g, false) => units()[i].gates[g].b_h,
        Slot::Read(i, true) => units()[i].read_a,
        Slot::Read(i, false) => units()[i].read_b,
    }
}

/// Every value of `p`, in a fixed order.
fn slots(p: &Program) -> Vec<Slot> {
    let (d, a) = (p.obs_dim(), p.n_actions());
    let row = |w: Where, i: usize, r: usize| (0..d).map(Some).chain([None]).map(move |f| Slot::Input(w, i, r, f));
    let mut out = Vec::new();
    match &p.conditions {
        Conditions::Linear(c) => (0..c.len()).for_each(|i| out.extend(row(Where::Condition, i, 0))),
        Conditions::Gru(u) => {
            for i in 0..u.len() {
                for g in 0..3 {
                    out.extend(row(Where::Condition, i, g));
                    out.extend([Slot::Recurrent(i, g, true), Slot::Recurrent(i, g, false)]);
                }
                out.extend([Slot::Read(i, true), Slot::Read(i, false)]);
            }
        }
    }
    for l in 0..p.leaves.len() {
        (0..a).for_each(|j| out.extend(row(Where::Leaf, l, j)));
    }
    out
}

/// `x` rounded to `digits` significant decimal digits (computed in f64, rounded once to f32).
pub fn round_to(x: f32, digits: i32) -> f32 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let x = f64::from(x);
    let scale = 10f64.powi(digits - 1 - x.abs().log10().floor() as i32);
    let r = ((x * scale).round() / scale) as f32;
    if r.is_finite() { r } else { x as f32 }
}

/// One change to a program.
#[derive(Clone, Copy, Debug)]
enum Change {
    /// A value set.
    Set(Slot, f32),
    /// A weight on a feature that keeps the value `c` folded into its expression's bias:
    /// w·x → 0, bias → bias + w·c (in f64, rounded once).
    Fold(Slot, f32),
}

impl Change {
    fn apply(self, p: &mut Program) {
        match self {
            Change::Set(slot, v) => *value_mut(p, slot) = v,
            Change::Fold(slot, c) => {
                let w = std::mem::replace(value_mut(p, slot), 0.0);
                let b = value_mut(p, slot.bias());
                *b = (f64::from(*b) + f64::from(w) * f64::from(c)) as f32;
            }
        }
    }
}

struct Pass<'a> {
    program: Program,
    /// An actor of the program's shape and reading, for the replays.
    actor: ProgramActor,
    rec: &'a Recorded,
    ranges: Ranges,
    checks: usize,
    /// The least margin each recorded state must keep (empty: none).
    floor: Vec<f32>,
    /// After the crisp try: the least |logit B| of every condition read ([`Options::crisp_margin`];
    /// 0: none), and the recorded states as the training pass reads them.
    cond_floor: f32,
    /// The steps of a fit with the conditions' floor set ([`Options::crisp_first`]).
    crisp_steps: usize,
    batch: Batch,
}

impl Pass<'_> {
    fn range(&self, s: Slot) -> f64 {
        f64::from(match s.times() {
            Times::Feature(f) => self.ranges.feature[f],
            Times::State(i) => self.ranges.state[i],
            Times::One => 1.0,
        })
    }

    /// Whether the program with `changes` applied acts as recorded; if so it is kept.
    fn try_apply(&mut self, changes: &[Change]) -> bool {
        let mut trial = self.program.clone();
        for &change in changes {
            change.apply(&mut trial);
        }
        trial.write_into(&mut self.actor);
        let ok = self.passes();
        if ok {
            self.program = trial;
        } else {
            self.program.write_into(&mut self.actor);
        }
        ok
    }

    /// Try `changes` in order, in runs that double while accepted and halve when not; a
    /// change refused alone is left out.
    fn greedy(&mut self, mut changes: Vec<(f64, Change)>) {
        // Smallest effect first; the slot order breaks ties (a stable sort).
        changes.sort_by(|a, b| a.0.total_cmp(&b.0));
        let changes: Vec<Change> = changes.into_iter().map(|(_, c)| c).collect();
        let (mut at, mut run) = (0, 1);
        while at < changes.len() {
            let end = (at + run).min(changes.len());
            if self.try_apply(&changes[at..end]) {
                at = end;
                run *= 2;
            } else if run == 1 {
                at += 1;
            } else {
                run /= 2;
            }
        }
    }

    /// Rounds of refit and dropping until a round drops nothing more (that round undone).
    fn refit_rounds(&mut self, l1: f32) -> Result<()> {
        for _ in 0..REFIT_ROUNDS {
            let (before, size) = (self.program.clone(), self.program.size());
            if !self.refit(l1)? {
                break;
            }
            self.drop_terms()?;
            if self.program.size() >= size {
                // Nothing more went: keep the program the last round left, weights and all.
                self.program = before;
                self.program.write_into(&mut self.actor);
                break;
            }
        }
        self.ranges = Ranges::of(&self.program, self.rec)?;
        Ok(())
    }

    /// Refit the (soft) program in the crisp reading, straight through its conditions
    /// ([`fit_passing`](Self::fit_passing)); if a crisp program passes the check it replaces
    /// it, and its terms that can go are dropped.
    fn try_crisp(&mut self, l1: f32, margin: f32) -> Result<bool> {
        let crisp = Program {
            reading: Reading::Crisp,
            ..self.program.clone()
        };
        self.cond_floor = margin;
        if !self.fit_passing(&crisp, l1)? {
            self.cond_floor = 0.0;
            return Ok(false);
        }
        self.drop_terms()?;
        Ok(true)
    }

    /// Fit `start` (the program, or it in another reading) to the recorded actions ([`Fit`]) at
    /// the penalty `l1`, then, if that fails the check, again from `start` at `l1`/4, then
    /// `l1`/16; the first fit that passes becomes the program (its ranges updated).
    fn fit_passing(&mut self, start: &Program, l1: f32) -> Result<bool> {
        let steps = if self.cond_floor > 0.0 {
            self.crisp_steps
        } else {
            REFIT_STEPS
        };
        self.fit_passing_at(start, &[l1, l1 / 4.0, l1 / 16.0], steps)
    }

    /// [`fit_passing`](Self::fit_passing) at these penalties, in order, each fit `steps` long.
    fn fit_passing_at(&mut self, start: &Program, penalties: &[f32], steps: usize) -> Result<bool> {
        for &penalty in penalties {
            let mut fit = Fit::new(start, self.rec, &self.batch, &self.floor, self.cond_floor)?;
            fit.run(penalty, steps);
            let fitted = Program {
                reading: start.reading,
                clip: start.clip.clone(),
                ..Program::from_actor(&fit.actor)?
            };
            let before = std::mem::replace(&mut self.actor, fitted.to_actor()?);
            if self.passes() {
                self.program = fitted;
                self.ranges = Ranges::of(&self.program, self.rec)?;
                return Ok(true);
            }
            self.actor = before;
        }
        Ok(false)
    }

    /// Whether the program passes the check: every recorded action, the margin floor, and
    /// after the crisp try the conditions' floor.
    fn passes(&mut self) -> bool {
        self.checks += 1;
        agrees(&mut self.actor, self.rec)
            && (self.floor.is_empty()
                || margins(&mut self.actor, self.rec)
                    .iter()
                    .zip(&self.floor)
                    .all(|(m, f)| m >= f))
            && (self.cond_floor == 0.0 || self.batch.least_condition_margin(&mut self.actor) >= self.cond_floor)
    }

    /// Refit the program's nonzero values (its zeros held at 0) to the recorded actions
    /// ([`fit_passing`](Self::fit_passing)).
    fn refit(&mut self, l1: f32) -> Result<bool> {
        let start = self.program.clone();
        self.fit_passing(&start, l1)
    }

    /// Backward elimination ([`Options::eliminate`]): every term left, smallest effect first,
    /// held at 0 (a constant feature's folded into its bias) and the others refitted from
    /// their values ([`REFIT_STEPS`] at `l1`, one fit a term), the term left out if the refit
    /// passes the check, each success followed by the plain drops it allows; until a sweep
    /// removes none.
    fn eliminate(&mut self, l1: f32) -> Result<()> {
        loop {
            let size = self.program.size();
            let mut order = self.drops();
            order.sort_by(|a, b| a.0.total_cmp(&b.0));
            for (_, change) in order {
                let slot = match change {
                    Change::Set(s, _) | Change::Fold(s, _) => s,
                };
                if value(&self.program, slot) == 0.0 {
                    continue;
                }
                let mut start = self.program.clone();
                change.apply(&mut start);
                if self.fit_passing_at(&start, &[l1], REFIT_STEPS)? {
                    self.drop_terms()?;
                }
            }
            if self.program.size() >= size {
                return Ok(());
            }
        }
    }

    /// Every term's drop ([`drop_terms`](Self::drop_terms)) with its effect: |weight| times
    /// the range of what it multiplies over the recorded states.
    fn drops(&self) -> Vec<(f64, Change)> {
        let p = &self.program;
        slots(p)
            .into_iter()
            .filter(|&s| s.is_weight() && value(p, s) != 0.0)
            .map(|s| {
                let change = match s.times() {
                    Times::Feature(f) => self.ranges.constant[f].map_or(Change::Set(s, 0.0), |c| Change::Fold(s, c)),
                    _ => Change::Set(s, 0.0),
                };
                (f64::from(value(p, s)).abs() * self.range(s), change)
            })
            .collect()
    }

    /// Drop every term that can go: a constant feature's term folded into its bias, any other
    /// set to 0.
    fn drop_terms(&mut self) -> Result<()> {
        let changes = self.drops();
        self.greedy(changes);
        Ok(())
    }

    /// A condition without a term always holds or never does (crisp reading), or weighs its
    /// leaf by a constant (soft): one that never holds (B < 0.5) goes with its leaf, one that
    /// always holds ends the chain (its leaf the last). In the crisp reading this plays the
    /// same; in the soft one it is kept only if it passes the check, as every change is.
    fn remove_constant_conditions(&mut self) -> Result<()> {
        let p = &self.program;
        let k = p.conditions.len();
        let (mut conds, mut leaves) = (Vec::new(), Vec::new());
        for i in 0..=k {
            let constant = match &p.conditions {
                _ if i == k => None,
                Conditions::Linear(c) => (c[i].terms() == 0).then_some(c[i].b),
                Conditions::Gru(u) => (u[i].read_a == 0.0).then_some(u[i].read_b),
            };
            match constant {
                // B = σ(b) > 0.5, as the crisp reading computes it: the chain ends at leaf i.
                Some(b) if crate::nn::Float::sigmoid(b) > 0.5 => {
                    leaves.push(i);
                    break;
                }
                Some(_) => {}
                None => {
                    conds.extend((i < k).then_some(i));
                    leaves.push(i);
                }
            }
        }
        if conds.len() == k {
            return Ok(());
        }
        let pick = |all: &[f32]| -> Vec<f32> { conds.iter().map(|&i| all[i]).collect() };
        let trial = Program {
            conditions: match &p.conditions {
                Conditions::Linear(c) => Conditions::Linear(conds.iter().map(|&i| c[i].clone()).collect()),
                Conditions::Gru(u) => Conditions::Gru(conds.iter().map(|&i| u[i].clone()).collect()),
            },
            leaves: leaves.iter().map(|&i| p.leaves[i].clone()).collect(),
            ..p.clone()
        };
        if p.reading == Reading::Soft {
            let before = std::mem::replace(&mut self.actor, trial.to_actor()?);
            if self.passes() {
                self.ranges.state = pick(&self.ranges.state);
                self.program = trial;
            } else {
                self.actor = before;
            }
            return Ok(());
        }
        let mut actor = trial.to_actor()?;
        self.checks += 1;
        if agrees(&mut actor, self.rec) {
            self.ranges.state = pick(&self.ranges.state);
            (self.program, self.actor) = (trial, actor);
        }
        Ok(())
    }

    /// Round every value to `digits` significant digits where it can be.
    fn round(&mut self, digits: i32) -> Result<()> {
        let p = &self.program;
        let changes = slots(p)
            .into_iter()
            .filter_map(|s| {
                let v = value(p, s);
                let r = round_to(v, digits);
                (r != v).then(|| (f64::from(r - v).abs() * self.range(s), Change::Set(s, r)))
            })
            .collect();
        self.greedy(changes);
        Ok(())
    }
}

/// The refit's problem: the recorded states as the program reads them (clipped), the recorded
/// actions, and the margin each must reach. Its loss is the sum over the states of the squared
/// hinge ½·max(0, want − margin)² (the margin the log-probability of the recorded action over
/// the next best, as the check measures it; want the state's floor, or 0, plus [`REFIT_SLACK`]) plus
/// `l1`·Σ|w| over the terms' weights ([`Actor::add_l1_grad`]), as the program plays (in its
/// reading; crisp conditions pass the straight-through gradient); its values that are 0 stay 0.
struct Fit<'a> {
    actor: ProgramActor,
    batch: &'a Batch,
    targets: Vec<usize>,
    want: Vec<f32>,
    /// The conditions' hinge target (0: none): the conditions' floor plus [`REFIT_SLACK`].
    cond_want: f32,
    held: Vec<bool>,
}

/// The recorded states as the training pass reads them: the observations clipped as the
/// program reads them, one chunk per sequence from a zero state (GRU).
struct Batch {
    obs: Vec<f32>,
    seq: Option<Sequences>,
}

impl Batch {
    fn of(program: &Program, rec: &Recorded) -> Batch {
        let state = match &program.conditions {
            Conditions::Gru(u) => u.len(),
            Conditions::Linear(_) => 0,
        };
        Batch {
            obs: as_read(program, rec),
            seq: (state > 0).then(|| Sequences {
                lengths: rec.sequences.iter().map(|s| s.actions.len()).collect(),
                h0: vec![0.0; rec.sequences.len() * state],
            }),
        }
    }

    /// The least |logit B| over the recorded states of the conditions `actor` reads there
    /// (each up to the first that holds), by its training pass (∞ without conditions).
    fn least_condition_margin(&self, actor: &mut ProgramActor) -> f32 {
        actor.forward(&self.obs, self.seq.as_ref());
        let k = actor.shape().conditions();
        let mut least = f32::INFINITY;
        if k == 0 {
            return least;
        }
        for row in actor.forward_conditions().chunks_exact(k) {
            for &b in row {
                least = least.min(super::graph::logit(b).abs());
                if b > 0.5 {
                    break;
                }
            }
        }
        least
    }
}

impl<'a> Fit<'a> {
    /// `batch`: the recorded states as `program` reads them (its clip is the pass's).
    fn new(program: &Program, rec: &Recorded, batch: &'a Batch, floor: &[f32], cond_floor: f32) -> Result<Fit<'a>> {
        // The training pass reads its inputs unclipped: give it them as the program reads them.
        let mut actor = program.to_actor()?;
        actor.set_input_clip(None);
        let targets: Vec<usize> = rec.sequences.iter().flat_map(|s| s.actions.iter().copied()).collect();
        // Slack beyond the floor, so that the terms the penalty shrinks can then be dropped
        // without crossing it.
        let want = (0..targets.len())
            .map(|i| floor.get(i).copied().unwrap_or(0.0) + REFIT_SLACK)
            .collect();
        let held = actor.params().values().iter().map(|&w| w == 0.0).collect();
        Ok(Fit {
            actor,
            batch,
            targets,
            want,
            cond_want: if cond_floor > 0.0 {
                cond_floor + REFIT_SLACK
            } else {
                0.0
            },
            held,
        })
    }

    /// `steps` full-batch Adam steps (a fresh Adam), the rate decayed linearly to 0.
    fn run(&mut self, l1: f32, steps: usize) {
        let n = self.targets.len();
        let mut adam = Adam::new(self.held.len(), AdamConfig::default());
        let (mut grad, mut d_log_probs) = (vec![0.0f32; self.held.len()], Vec::new());
        for step in 0..steps {
            let lp = self.actor.forward(&self.batch.obs, self.batch.seq.as_ref());
            let a = lp.len() / n.max(1);
            d_log_probs.clear();
            d_log_probs.resize(lp.len(), 0.0);
            for (i, &t) in self.targets.iter().enumerate() {
                let row = &lp[i * a..(i + 1) * a];
                let next = (0..a).filter(|&j| j != t).max_by(|&x, &y| row[x].total_cmp(&row[y]));
                if let Some(next) = next {
                    // Squared hinge: a state further below its margin pulls harder.
                    let short = self.want[i] - (row[t] - row[next]);
                    if short > 0.0 {
                        d_log_probs[i * a + t] = -short;
                        d_log_probs[i * a + next] = short;
                    }
                }
            }
            self.actor.backward(&d_log_probs, &mut grad);
            if self.cond_want > 0.0 {
                self.actor.add_condition_hinge_grad(self.cond_want, &mut grad);
            }
            self.actor.add_l1_grad(l1, l1, &mut grad);
            for (g, &h) in grad.iter_mut().zip(&self.held) {
                if h {
                    *g = 0.0;
                }
            }
            clip_grad_norm(&mut grad, REFIT_MAX_GRAD_NORM);
            let lr = REFIT_LR * (1.0 - step as f64 / steps as f64);
            adam.step(self.actor.params_mut().values_mut(), &grad, lr);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_keeps_significant_digits() {
        assert_eq!(round_to(384.0, 2), 380.0);
        assert_eq!(round_to(384.0, 1), 400.0);
        assert_eq!(round_to(-0.0123456, 2), -0.012);
        assert_eq!(round_to(0.96, 1), 1.0);
        assert_eq!(round_to(1.0 / 12.0, 2), 0.083);
        assert_eq!(round_to(0.0, 2), 0.0);
        assert_eq!(round_to(9.96, 2), 10.0);
    }
}
