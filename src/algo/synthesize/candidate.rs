//! The programs the search considers, in a form it can reason about exactly: conditions as
//! linear threshold functions (linear cells) or one-bit automata over one (GRU cells), leaves
//! as weights; and their realisation as an ordinary [`ProgramActor`] whose gates saturate, so
//! that the soft chain it plays, the crisp reading it prints and the automaton all agree.

use serde::{Deserialize, Serialize};

use crate::policy::Actor;
use crate::policy::program::{CellKind, LeafKind, MoveFeatures, ProgramActor, ProgramShape};

/// A linear threshold function of the observation: true iff Σ w·s + bias > 0.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ltf {
    pub terms: Vec<(usize, f32)>,
    pub bias: f32,
}

impl Ltf {
    /// The function that never holds (a pure toggle's input).
    pub fn never() -> Self {
        Ltf {
            terms: Vec::new(),
            bias: -1.0,
        }
    }
    pub fn value(&self, obs: &[f32]) -> f32 {
        self.terms.iter().map(|&(i, w)| w * obs[i]).sum::<f32>() + self.bias
    }
    pub fn holds(&self, obs: &[f32]) -> bool {
        self.value(obs) > 0.0
    }
}

/// How a condition's state follows its input φ (GRU cells; a linear cell is `Feed`). The state
/// is a bit h ∈ {−1, +1}, 0 before a chunk's first step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Memory {
    /// h ← +1 if φ else −1: no memory.
    Feed,
    /// h ← +1 if φ (or at a chunk's first step) else −h: a toggle that φ sets.
    SetAt,
    /// h ← −1 if φ (or at a chunk's first step) else −h: a toggle that φ resets.
    ResetAt,
}

/// A condition: the state of `memory` over `input`, read as h > 0 (h < 0 when `negate`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Condition {
    pub memory: Memory,
    pub input: Ltf,
    pub negate: bool,
}

impl Condition {
    /// The state after reading `obs` from state `h`.
    pub fn next(&self, h: i8, obs: &[f32]) -> i8 {
        let phi = self.input.holds(obs);
        match self.memory {
            Memory::Feed => {
                if phi {
                    1
                } else {
                    -1
                }
            }
            Memory::SetAt if phi || h == 0 => 1,
            Memory::ResetAt if phi || h == 0 => -1,
            Memory::SetAt | Memory::ResetAt => -h,
        }
    }
    pub fn reads(&self, h: i8) -> bool {
        (h > 0) != self.negate
    }
}

/// A leaf: a move-shared weight vector, or one affine map per action.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Leaf {
    Shared(Vec<f32>),
    Standard { w: Vec<f32>, b: Vec<f32> },
}

impl Leaf {
    /// The leaf's scores of every action in `obs` into `out`.
    pub fn scores(&self, obs: &[f32], moves: Option<&MoveFeatures>, out: &mut [f32]) {
        match self {
            Leaf::Shared(w) => {
                let mf = moves.expect("move features for a shared leaf");
                let mut phi = vec![0.0f32; mf.n_features()];
                for (a, o) in out.iter_mut().enumerate() {
                    mf.features(obs, a, &mut phi);
                    *o = phi.iter().zip(w).map(|(x, w)| x * w).sum();
                }
            }
            Leaf::Standard { w, b } => {
                let d = obs.len();
                for (a, o) in out.iter_mut().enumerate() {
                    *o = b[a] + w[a * d..(a + 1) * d].iter().zip(obs).map(|(w, x)| w * x).sum::<f32>();
                }
            }
        }
    }
}

/// A program: if c₀ then l₀ else if c₁ then l₁ … else `els`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    pub conditions: Vec<Condition>,
    pub then: Vec<Leaf>,
    pub els: Leaf,
}

/// The scale that saturates a gate: |gain · value| ≥ this on every training state.
const SATURATE: f32 = 20.0;
/// The GRU candidate state's bias and recurrent weight of a toggle (|h| ≈ 1: tanh(±10 ∓ 40)).
const TOGGLE_BIAS: f32 = 10.0;
const TOGGLE_WEIGHT: f32 = -40.0;

/// The smallest of 1, 2, 5, 10, 20, … times which `margin` reaches [`SATURATE`] (a readable
/// gain: the printed weights are the search's small integers times it).
pub fn gain(margin: f32) -> f32 {
    let mut g = 1.0f32;
    for step in [2.0, 2.5, 2.0].iter().cycle() {
        if g * margin >= SATURATE || g >= 1e6 {
            return g;
        }
        g *= step;
    }
    unreachable!()
}

impl Candidate {
    /// The program as an actor of `cells` conditions and `leaf` leaves over `d` features and
    /// `a` actions; `margins[i]` is the smallest |φ| of condition i's input over the training
    /// states (its gain saturates the gate there).
    pub fn build(&self, cells: CellKind, leaf: LeafKind, (d, a): (usize, usize), margins: &[f32]) -> ProgramActor {
        let k = self.conditions.len();
        let shape = ProgramShape {
            cells,
            depths: vec![k + 1],
            leaf,
        };
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
        let mut p = ProgramActor::new(shape, d, a, &mut rng);
        p.params_mut().values_mut().fill(0.0);
        let set = |p: &mut ProgramActor, name: &str, at: usize, v: f32| p.params_mut().get_mut(name)[at] = v;
        for (i, c) in self.conditions.iter().enumerate() {
            let g = gain(margins[i]);
            match cells {
                CellKind::Linear => {
                    let sign = if c.negate { -1.0 } else { 1.0 };
                    for &(j, w) in &c.input.terms {
                        set(&mut p, "cond.theta", i * d + j, sign * g * w);
                    }
                    set(&mut p, "cond.bias", i, sign * g * c.input.bias);
                }
                CellKind::Gru => {
                    let (r, z, n) = (i, k + i, 2 * k + i);
                    set(&mut p, "cond.gru.b_ih", z, -SATURATE);
                    // The gate that reads φ: n's input (feed), or r's, negated, so that φ
                    // closes the reset gate and the state takes n's bias alone.
                    let (row, sign) = match c.memory {
                        Memory::Feed => (n, 1.0),
                        Memory::SetAt | Memory::ResetAt => (r, -1.0),
                    };
                    for &(j, w) in &c.input.terms {
                        set(&mut p, "cond.gru.w_ih", row * d + j, sign * g * w);
                    }
                    set(&mut p, "cond.gru.b_ih", row, sign * g * c.input.bias);
                    if c.memory != Memory::Feed {
                        let bias = if c.memory == Memory::SetAt {
                            TOGGLE_BIAS
                        } else {
                            -TOGGLE_BIAS
                        };
                        set(&mut p, "cond.gru.b_ih", n, bias);
                        set(&mut p, "cond.gru.w_hh", n, TOGGLE_WEIGHT);
                    }
                    set(&mut p, "cond.read.a", i, if c.negate { -SATURATE } else { SATURATE });
                }
            }
        }
        let leaves: Vec<&Leaf> = self.then.iter().chain([&self.els]).collect();
        for (i, l) in leaves.iter().enumerate() {
            let is_else = i == k;
            let at = if is_else { 0 } else { i };
            match l {
                Leaf::Shared(w) => {
                    let name = if is_else { "else.shared" } else { "then.shared" };
                    p.params_mut().get_mut(name)[at * w.len()..(at + 1) * w.len()].copy_from_slice(w);
                }
                Leaf::Standard { w, b } => {
                    let (wn, bn) = if is_else {
                        ("else.weight", "else.bias")
                    } else {
                        ("then.weight", "then.bias")
                    };
                    p.params_mut().get_mut(wn)[at * a * d..(at + 1) * a * d].copy_from_slice(w);
                    p.params_mut().get_mut(bn)[at * a..(at + 1) * a].copy_from_slice(b);
                }
            }
        }
        p
    }
}

/// A program's size: its nonzero parameters (each a term it prints, the GRU's gates included).
pub fn terms(p: &ProgramActor) -> usize {
    p.params().values().iter().filter(|v| **v != 0.0).count()
}
