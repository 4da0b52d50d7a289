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
pub mod print;
pub mod reference;

pub use cells::{CellKind, Conditions};

use candle_core::{DType, Result, Tensor, Var};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use self::cells::values;
use crate::nn::{ParamSet, dot};
use crate::policy::{Actor, Sequences};

/// How a programmatic policy is searched (SPEC §2.2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct ProgramConfig {
    /// Condition cells: linear (ReptilePRL) or gru (the paper's method).
    #[arg(long, value_enum, default_value = "linear")]
    pub cells: CellKind,
    /// Depth of the derivation graph: programs of depth 1 … graph_depth − 1 (paper: 6).
    #[arg(long, default_value_t = 6)]
    pub graph_depth: usize,
    /// Fraction of the steps spent on the bilevel search before the program is extracted.
    #[arg(long, default_value_t = 0.5)]
    pub search_fraction: f64,
    /// Start the search from a uniform v over depths instead of SPEC's all-zero stop/continue
    /// logits (v = ½, ¼, ⅛, …), which favour the shallowest program.
    #[arg(long, default_value_t = false, action = clap::ArgAction::Set)]
    pub uniform_depth_prior: bool,
}

crate::clap_defaults!(ProgramConfig);

impl ProgramConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !(2..=10).contains(&self.graph_depth) {
            return Err("graph_depth must be between 2 and 10".into());
        }
        if !(self.search_fraction.is_finite() && (0.0..=1.0).contains(&self.search_fraction)) {
            return Err("search_fraction must be in [0, 1]".into());
        }
        Ok(())
    }
}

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
}

impl ProgramShape {
    /// The search graph of graph depth `graph_depth` (paper: 6, programs of depth 1…5).
    pub fn search(cells: CellKind, graph_depth: usize) -> Self {
        Self {
            cells,
            depths: (1..graph_depth).collect(),
        }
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
    obs_dim: usize,
    n_actions: usize,
    conditions: Conditions,
    /// Then-leaves: logits rows `[K·A, D]` and biases `[1, K·A]`.
    then_w: Var,
    then_b: Var,
    /// Else leaves, one per depth: `[E·A, D]`, `[1, E·A]`.
    else_w: Var,
    else_b: Var,
    /// Stop/continue logits for depths 1…E−1: `[E−1, 2]` (absent once extracted).
    arch: Option<Var>,
    all: ParamSet,
    cells_params: ParamSet,
    arch_params: ParamSet,
    phase: Phase,
    fast: Fast,
}

/// The rollout copy of the parameters and scratch space.
#[derive(Clone, Debug, Default)]
struct Fast {
    then_w: Vec<f32>,
    then_b: Vec<f32>,
    else_w: Vec<f32>,
    else_b: Vec<f32>,
    log_v: Vec<f32>,
    cond: Vec<f32>,
    then_logits: Vec<f32>,
    logits: Vec<f32>,
}

impl ProgramActor {
    /// A fresh program policy. Leaf weights start small (N(0, 0.01²)) so the first policy is
    /// near uniform, like the MLP actor's 0.01 head; architecture logits start at 0.
    pub fn new(shape: ProgramShape, obs_dim: usize, n_actions: usize, rng: &mut impl Rng) -> Result<Self> {
        assert!(!shape.depths.is_empty(), "a program needs at least one depth");
        let (k, e, a, d) = (shape.conditions(), shape.depths.len(), n_actions, obs_dim);
        let mut cells_params = ParamSet::new();
        let conditions = Conditions::new(shape.cells, k, d, &mut cells_params, rng)?;
        let small = Normal::new(0.0f32, 0.01).expect("valid normal");
        let mut leaf = |n: usize| -> Vec<f32> { (0..n).map(|_| small.sample(rng)).collect() };
        let dt = DType::F32;
        let then_w = cells_params.add("then.weight", &leaf(k * a * d), &[k * a, d], dt)?;
        let then_b = cells_params.add("then.bias", &vec![0.0; k * a], &[1, k * a], dt)?;
        let else_w = cells_params.add("else.weight", &leaf(e * a * d), &[e * a, d], dt)?;
        let else_b = cells_params.add("else.bias", &vec![0.0; e * a], &[1, e * a], dt)?;
        let mut arch_params = ParamSet::new();
        let arch = if e > 1 {
            Some(arch_params.add("arch.logits", &vec![0.0; (e - 1) * 2], &[e - 1, 2], dt)?)
        } else {
            None
        };
        let mut all = ParamSet::new();
        all.extend("", &cells_params);
        all.extend("", &arch_params);
        let mut actor = Self {
            shape,
            obs_dim,
            n_actions,
            conditions,
            then_w,
            then_b,
            else_w,
            else_b,
            arch,
            all,
            cells_params,
            arch_params,
            phase: Phase::Cells,
            fast: Fast::default(),
        };
        actor.sync()?;
        Ok(actor)
    }

    pub fn shape(&self) -> &ProgramShape {
        &self.shape
    }
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }
    pub fn conditions(&self) -> &Conditions {
        &self.conditions
    }
    pub fn phase(&self) -> Phase {
        self.phase
    }
    pub fn set_phase(&mut self, phase: Phase) {
        self.phase = if self.arch.is_some() { phase } else { Phase::Cells };
    }
    /// The variables of the cells φ.
    pub fn cell_params(&self) -> &ParamSet {
        &self.cells_params
    }
    /// The architecture weights W (empty once extracted).
    pub fn arch_params(&self) -> &ParamSet {
        &self.arch_params
    }

    /// The architecture distribution v over [`ProgramShape::depths`].
    pub fn depth_distribution(&self) -> Vec<f32> {
        self.fast.log_v.iter().map(|l| l.exp()).collect()
    }

    /// Set the stop/continue logits so that v is uniform over the depths: stop at the d-th of
    /// the E depths with probability 1/(E − d + 1).
    pub fn set_uniform_depth_prior(&mut self) -> Result<()> {
        let Some(arch) = &self.arch else { return Ok(()) };
        let e = self.shape.depths.len();
        let logits: Vec<f32> = (0..e - 1)
            .flat_map(|d| {
                let stop = 1.0 / (e - d) as f32;
                [stop.ln(), (1.0 - stop).ln()]
            })
            .collect();
        arch.set(&Tensor::from_slice(&logits, (e - 1, 2), arch.device())?)?;
        self.sync()
    }

    /// The most likely depth d* = argmax v.
    pub fn best_depth(&self) -> usize {
        let v = self.depth_distribution();
        self.shape.depths[crate::policy::argmax(&v)]
    }

    /// The discrete program of depth `depth` (default d*), with copies of its cells.
    pub fn extract(&self, depth: Option<usize>, rng: &mut impl Rng) -> Result<ProgramActor> {
        let depth = depth.unwrap_or_else(|| self.best_depth());
        let pos = self
            .shape
            .depths
            .iter()
            .position(|&d| d == depth)
            .expect("depth present in the graph");
        let shape = ProgramShape {
            cells: self.shape.cells,
            depths: vec![depth],
        };
        let mut out = ProgramActor::new(shape, self.obs_dim, self.n_actions, rng)?;
        let keep = depth - 1;
        out.conditions.copy_from(&self.conditions, keep)?;
        let a = self.n_actions;
        out.then_w.set(&self.then_w.as_tensor().narrow(0, 0, keep * a)?)?;
        out.then_b.set(&self.then_b.as_tensor().narrow(1, 0, keep * a)?)?;
        out.else_w.set(&self.else_w.as_tensor().narrow(0, pos * a, a)?)?;
        out.else_b.set(&self.else_b.as_tensor().narrow(1, pos * a, a)?)?;
        out.sync()?;
        Ok(out)
    }

    /// log vᵈ for each depth present: stop/continue softmax per depth, the last depth taking
    /// the remaining mass (as a graph tensor, `[E]`).
    fn log_v_graph(&self) -> Result<Option<Tensor>> {
        let Some(arch) = &self.arch else { return Ok(None) };
        let lp = candle_nn::ops::log_softmax(arch.as_tensor(), 1)?; // [E−1, 2]: (stop, continue)
        let (stop, cont) = (lp.narrow(1, 0, 1)?.squeeze(1)?, lp.narrow(1, 1, 1)?.squeeze(1)?);
        let e = self.shape.depths.len();
        let mut acc = Tensor::zeros(1, arch.dtype(), arch.device())?; // log Π continue so far
        let mut parts = Vec::with_capacity(e);
        for d in 0..e - 1 {
            parts.push((&acc + stop.narrow(0, d, 1)?)?);
            acc = (&acc + cont.narrow(0, d, 1)?)?;
        }
        parts.push(acc);
        Ok(Some(Tensor::cat(&parts, 0)?))
    }
}

impl Actor for ProgramActor {
    fn params(&self) -> &ParamSet {
        &self.all
    }
    fn groups(&self) -> Vec<ParamSet> {
        vec![self.cells_params.clone(), self.arch_params.clone()]
    }
    fn active_group(&self) -> usize {
        match self.phase {
            Phase::Cells => 0,
            Phase::Arch => 1,
        }
    }

    fn log_probs(&self, obs: &Tensor, seq: Option<&Sequences>) -> Result<Tensor> {
        let (n, a, k) = (obs.dim(0)?, self.n_actions, self.shape.conditions());
        let ones = Tensor::ones((n, 1), obs.dtype(), obs.device())?;
        let cond = self.conditions.graph(obs, seq)?; // [N, K]
        let then = (obs.matmul(&self.then_w.t()?)? + ones.matmul(&self.then_b)?)?; // [N, K·A]
        let els = (obs.matmul(&self.else_w.t()?)? + ones.matmul(&self.else_b)?)?; // [N, E·A]
        // Walk the chain: `reach` = Π_{j<i}(1 − B_j), `mixed` = Σ_{j<i} B_j·reach_j·C_j.
        let mut reach = Tensor::ones((n, 1), obs.dtype(), obs.device())?;
        let mut mixed = Tensor::zeros((n, a), obs.dtype(), obs.device())?;
        let mut per_depth = Vec::with_capacity(self.shape.depths.len());
        let mut next = 0; // conditions folded in so far
        for (pos, &depth) in self.shape.depths.iter().enumerate() {
            while next < depth - 1 {
                let b = cond.narrow(1, next, 1)?;
                let w = (&reach * &b)?;
                mixed = (mixed + then.narrow(1, next * a, a)?.broadcast_mul(&w)?)?;
                reach = (&reach * b.affine(-1.0, 1.0)?)?;
                next += 1;
            }
            let logits = (&mixed + els.narrow(1, pos * a, a)?.broadcast_mul(&reach)?)?;
            per_depth.push(candle_nn::ops::log_softmax(&(logits / f64::from(BETA))?, 1)?);
        }
        debug_assert_eq!(next, k);
        match self.log_v_graph()? {
            None => Ok(per_depth.remove(0)),
            // log Σ_d vᵈ πᵈ = logsumexp_d (log vᵈ + log πᵈ)
            Some(log_v) => {
                let stacked = Tensor::stack(&per_depth, 1)?; // [N, E, A]
                let e = per_depth.len();
                let joint = stacked.broadcast_add(&log_v.reshape((1, e, 1))?)?;
                let max = joint.max_keepdim(1)?.detach();
                Ok((joint.broadcast_sub(&max)?.exp()?.sum_keepdim(1)?.log()? + max)?.squeeze(1)?)
            }
        }
    }

    fn sync(&mut self) -> Result<()> {
        self.conditions.sync()?;
        let log_v = match self.log_v_graph()? {
            Some(t) => t.to_dtype(DType::F32)?.to_vec1()?,
            None => vec![0.0],
        };
        let f = &mut self.fast;
        f.log_v = log_v;
        f.then_w = values(&self.then_w)?;
        f.then_b = values(&self.then_b)?;
        f.else_w = values(&self.else_w)?;
        f.else_b = values(&self.else_b)?;
        f.cond = vec![0.0; self.shape.conditions()];
        f.then_logits = vec![0.0; self.n_actions];
        f.logits = vec![0.0; self.n_actions];
        Ok(())
    }

    /// The same computation as [`log_probs`](Actor::log_probs), in plain Rust for one state.
    fn probs(&mut self, obs: &[f32], out: &mut [f32]) {
        let (a, d) = (self.n_actions, self.obs_dim);
        self.conditions.fast(obs, &mut self.fast.cond);
        let f = &mut self.fast;
        let leaf = |w: &[f32], b: &[f32], cell: usize, out: &mut [f32]| {
            for (j, o) in out.iter_mut().enumerate() {
                let row = cell * a + j;
                *o = dot(&w[row * d..(row + 1) * d], obs) + b[row];
            }
        };
        out.fill(0.0);
        // `then_logits` accumulates Σ_{j<i} B_j·reach_j·C_j along the chain.
        f.then_logits.fill(0.0);
        let mut reach = 1.0f32;
        let mut next = 0;
        for (pos, &depth) in self.shape.depths.iter().enumerate() {
            while next < depth - 1 {
                let b = f.cond[next];
                leaf(&f.then_w, &f.then_b, next, &mut f.logits);
                for (m, l) in f.then_logits.iter_mut().zip(&f.logits) {
                    *m += reach * b * l;
                }
                reach *= 1.0 - b;
                next += 1;
            }
            leaf(&f.else_w, &f.else_b, pos, &mut f.logits);
            let mut max = f32::NEG_INFINITY;
            for (l, m) in f.logits.iter_mut().zip(&f.then_logits) {
                *l = (m + reach * *l) / BETA;
                max = max.max(*l);
            }
            let mut sum = 0.0;
            for l in f.logits.iter_mut() {
                *l = (*l - max).exp();
                sum += *l;
            }
            let weight = f.log_v[pos].exp() / sum;
            for (o, l) in out.iter_mut().zip(&f.logits) {
                *o += weight * l;
            }
        }
    }

    fn state(&self) -> &[f32] {
        self.conditions.state()
    }
    fn set_state(&mut self, state: &[f32]) {
        self.conditions.set_state(state);
    }
    fn reset_state(&mut self) {
        self.conditions.reset_state();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;
    use rand::SeedableRng;

    fn random_actor(cells: CellKind, seed: u64) -> ProgramActor {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let actor = ProgramActor::new(ProgramShape::search(cells, 6), 9, 6, &mut rng).unwrap();
        // Spread every parameter so conditions and leaves are far from their start values.
        let flat: Vec<f32> = actor
            .params()
            .to_flat()
            .unwrap()
            .iter()
            .map(|_| rng.random_range(-1.5..1.5))
            .collect();
        actor.params().set_flat(&flat).unwrap();
        let mut actor = actor;
        actor.sync().unwrap();
        actor
    }

    fn check_fast_equals_graph(cells: CellKind) {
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
        let t = Tensor::from_slice(&obs, (n, 9), &Device::Cpu).unwrap();
        let lp = actor.log_probs(&t, Some(&seq)).unwrap().to_vec2::<f32>().unwrap();
        let mut probs = [0.0f32; 6];
        let (mut row, mut worst) = (0, 0.0f32);
        for (c, &len) in lengths.iter().enumerate() {
            actor.set_state(&h0[c * k..(c + 1) * k]);
            for _ in 0..len {
                actor.probs(&obs[row * 9..(row + 1) * 9], &mut probs);
                assert!((probs.iter().sum::<f32>() - 1.0).abs() < 1e-5);
                for a in 0..6 {
                    worst = worst.max((probs[a].ln() - lp[row][a]).abs());
                }
                row += 1;
            }
        }
        assert!(worst < 1e-5, "{cells:?}: max log-prob difference {worst}");
    }

    #[test]
    fn rollout_forward_equals_graph_linear() {
        check_fast_equals_graph(CellKind::Linear);
    }

    #[test]
    fn rollout_forward_equals_graph_gru_across_chunks() {
        check_fast_equals_graph(CellKind::Gru);
    }

    #[test]
    fn depth_distribution_follows_stop_continue_logits() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut actor = ProgramActor::new(ProgramShape::search(CellKind::Linear, 6), 9, 6, &mut rng).unwrap();
        let v = actor.depth_distribution();
        // All logits 0: stop with probability 1/2 at each of depths 1…4, depth 5 takes the rest.
        let want = [0.5, 0.25, 0.125, 0.0625, 0.0625];
        assert!(v.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-6), "{v:?}");
        actor.set_uniform_depth_prior().unwrap();
        assert!(
            actor.depth_distribution().iter().all(|v| (v - 0.2).abs() < 1e-6),
            "{:?}",
            actor.depth_distribution()
        );
        // Make depth 3 certain: continue at 1, 2; stop at 3.
        actor
            .arch_params()
            .set_flat(&[-20.0, 20.0, -20.0, 20.0, 20.0, -20.0, 0.0, 0.0])
            .unwrap();
        actor.sync().unwrap();
        assert_eq!(actor.best_depth(), 3);
        // The extracted depth-3 program acts as the (now pure depth-3) graph does.
        let mut program = actor.extract(None, &mut rng).unwrap();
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
}
