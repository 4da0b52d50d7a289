//! An extracted program as data: its conditions, its leaves, the chain and the reading it plays
//! in. The printed text ([`print::render`](super::print::render)) is written from it and read
//! back into it ([`parse`](super::parse)), the simplification ([`simplify`](super::simplify))
//! edits it, and [`Program::to_actor`] turns it back into the [`ProgramActor`] that plays
//! exactly those weights, so what prints is what plays.

use anyhow::{Result, ensure};
use serde::{Deserialize, Serialize};

use super::reference::program_from_values;
use super::{CellKind, InputClip, ProgramActor, ProgramShape};
use crate::policy::Actor;

/// How a program's chain turns its conditions into an action (SPEC §2.2).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Reading {
    /// The paper's chain: leaf i weighs Bᵢ·Π_{j<i}(1 − Bⱼ) (the last leaf Π_j(1 − Bⱼ)), and the
    /// action is the argmax of the weighted sum of the leaves' scores: the trained policy's
    /// greedy action.
    #[default]
    Soft,
    /// Every condition true or false (B > 0.5): the first true condition's leaf acts alone.
    Crisp,
}

impl Reading {
    pub fn name(self) -> &'static str {
        match self {
            Reading::Soft => "soft",
            Reading::Crisp => "crisp",
        }
    }
    pub fn is_soft(&self) -> bool {
        *self == Reading::Soft
    }
}

/// `w·s + b` over the observation's features.
#[derive(Clone, Debug, PartialEq)]
pub struct Affine {
    pub w: Vec<f32>,
    pub b: f32,
}

impl Affine {
    pub fn zero(d: usize) -> Self {
        Self {
            w: vec![0.0; d],
            b: 0.0,
        }
    }
    /// The weighted terms (nonzero weights).
    pub fn terms(&self) -> usize {
        self.w.iter().filter(|&&w| w != 0.0).count()
    }
}

/// One gate of a GRU unit: its input part `w·s + b` and its recurrent part `w_h·h + b_h`.
#[derive(Clone, Debug, PartialEq)]
pub struct Gate {
    pub input: Affine,
    pub w_h: f32,
    pub b_h: f32,
}

impl Gate {
    fn terms(&self) -> usize {
        self.input.terms() + usize::from(self.w_h != 0.0)
    }
}

/// One GRU condition (PyTorch's gates, one hidden unit h):
/// r = σ(r.input + r.w_h·h + r.b_h), z likewise,
/// n = tanh(n.input + r·(n.w_h·h + n.b_h)), h ← (1 − z)·n + z·h, and B = σ(read_a·h + read_b).
#[derive(Clone, Debug, PartialEq)]
pub struct GruUnit {
    /// r, z, n.
    pub gates: [Gate; 3],
    pub read_a: f32,
    pub read_b: f32,
}

/// The conditions B₀ … B_{K−1} of the chain.
#[derive(Clone, Debug, PartialEq)]
pub enum Conditions {
    /// Bᵢ = σ(wᵢ·s + bᵢ).
    Linear(Vec<Affine>),
    Gru(Vec<GruUnit>),
}

impl Conditions {
    pub fn len(&self) -> usize {
        match self {
            Conditions::Linear(c) => c.len(),
            Conditions::Gru(c) => c.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn kind(&self) -> CellKind {
        match self {
            Conditions::Linear(_) => CellKind::Linear,
            Conditions::Gru(_) => CellKind::Gru,
        }
    }
}

/// An extracted program: `if B₀ then C₀ else if B₁ then C₁ … else C_K`.
#[derive(Clone, Debug, PartialEq)]
pub struct Program {
    pub conditions: Conditions,
    /// K + 1 leaves (the then-leaves in chain order, the else leaf last), each one score
    /// `w·s + b` per action.
    pub leaves: Vec<Vec<Affine>>,
    pub reading: Reading,
    /// The range each feature is clipped to before the program reads it (`program.clip_to_seen`).
    pub clip: Option<InputClip>,
}

impl Program {
    /// The program `p` plays (its weights, reading and input clip). A search graph is not one
    /// program: extract it first.
    pub fn from_actor(p: &ProgramActor) -> Result<Program> {
        ensure!(
            p.shape().depths.len() == 1,
            "a search graph is not one program (depths {:?}): extract it first",
            p.shape().depths
        );
        let (k, a, d) = (p.shape().conditions(), p.n_actions(), p.obs_dim());
        // −0 and +0 weigh alike everywhere; the text, which drops zero terms, reads back +0.
        let get = |name: &str| -> Vec<f32> { p.params().get(name).iter().map(|&x| x + 0.0).collect() };
        let affine = |w: &[f32], b: f32| Affine { w: w.to_vec(), b };
        let rows = |w: &[f32], b: &[f32]| -> Vec<Affine> {
            (0..b.len()).map(|r| affine(&w[r * d..(r + 1) * d], b[r])).collect()
        };
        let conditions = match p.shape().cells {
            CellKind::Linear => Conditions::Linear(rows(&get("cond.theta"), &get("cond.bias"))),
            CellKind::Gru => {
                let (w_ih, b_ih) = (get("cond.gru.w_ih"), get("cond.gru.b_ih"));
                let (w_hh, b_hh) = (get("cond.gru.w_hh"), get("cond.gru.b_hh"));
                let (ra, rb) = (get("cond.read.a"), get("cond.read.b"));
                let unit = |i: usize| GruUnit {
                    gates: std::array::from_fn(|g| {
                        let row = g * k + i;
                        Gate {
                            input: affine(&w_ih[row * d..(row + 1) * d], b_ih[row]),
                            w_h: w_hh[row],
                            b_h: b_hh[row],
                        }
                    }),
                    read_a: ra[i],
                    read_b: rb[i],
                };
                Conditions::Gru((0..k).map(unit).collect())
            }
        };
        // Move-shared leaves as the standard leaves they expand to: the same actions.
        let [then_w, then_b, else_w, else_b] = p.standard_leaves();
        let zero = |v: Vec<f32>| -> Vec<f32> { v.into_iter().map(|x| x + 0.0).collect() };
        let then = rows(&zero(then_w), &zero(then_b));
        let mut leaves: Vec<Vec<Affine>> = then.chunks(a).map(<[Affine]>::to_vec).collect();
        leaves.push(rows(&zero(else_w), &zero(else_b)));
        Ok(Program {
            conditions,
            leaves,
            reading: if p.is_crisp() { Reading::Crisp } else { Reading::Soft },
            clip: p.input_clip().cloned(),
        })
    }

    /// The actor that plays this program: exactly these weights, this reading and input clip.
    pub fn to_actor(&self) -> Result<ProgramActor> {
        self.check()?;
        let shape = ProgramShape {
            cells: self.conditions.kind(),
            depths: vec![self.depth()],
            leaf: super::LeafKind::Standard,
        };
        let mut p = program_from_values(shape, self.obs_dim(), self.n_actions(), &self.values())?;
        p.set_crisp(self.reading == Reading::Crisp);
        p.set_input_clip(self.clip.clone());
        Ok(p)
    }

    /// Write the weights into `actor`, a program of this one's shape (made by
    /// [`to_actor`](Self::to_actor)); its reading and clip are left as they are.
    pub fn write_into(&self, actor: &mut ProgramActor) {
        let params = actor.params_mut();
        for (name, v) in self.values() {
            params.get_mut(name).copy_from_slice(&v);
        }
    }

    /// Every tensor of the actor, by name, in the layout of [`ProgramActor`].
    fn values(&self) -> Vec<(&'static str, Vec<f32>)> {
        let flat_w = |rows: &[&Affine]| -> Vec<f32> { rows.iter().flat_map(|r| r.w.iter().copied()).collect() };
        let flat_b = |rows: &[&Affine]| -> Vec<f32> { rows.iter().map(|r| r.b).collect() };
        let k = self.conditions.len();
        let then: Vec<&Affine> = self.leaves[..k].iter().flatten().collect();
        let els: Vec<&Affine> = self.leaves[k].iter().collect();
        let mut out = match &self.conditions {
            Conditions::Linear(c) => {
                let rows: Vec<&Affine> = c.iter().collect();
                vec![("cond.theta", flat_w(&rows)), ("cond.bias", flat_b(&rows))]
            }
            Conditions::Gru(units) => {
                // Gate-major rows: r₀…r_K, z₀…z_K, n₀…n_K.
                let gates: Vec<&Gate> = (0..3).flat_map(|g| units.iter().map(move |u| &u.gates[g])).collect();
                let inputs: Vec<&Affine> = gates.iter().map(|g| &g.input).collect();
                vec![
                    ("cond.gru.w_ih", flat_w(&inputs)),
                    ("cond.gru.b_ih", flat_b(&inputs)),
                    ("cond.gru.w_hh", gates.iter().map(|g| g.w_h).collect()),
                    ("cond.gru.b_hh", gates.iter().map(|g| g.b_h).collect()),
                    ("cond.read.a", units.iter().map(|u| u.read_a).collect()),
                    ("cond.read.b", units.iter().map(|u| u.read_b).collect()),
                ]
            }
        };
        out.extend([
            ("then.weight", flat_w(&then)),
            ("then.bias", flat_b(&then)),
            ("else.weight", flat_w(&els)),
            ("else.bias", flat_b(&els)),
        ]);
        out
    }

    /// The sizes agree: K + 1 leaves of A rows, every row over D features, a clip of D ranges.
    pub fn check(&self) -> Result<()> {
        let (k, d, a) = (self.conditions.len(), self.obs_dim(), self.n_actions());
        ensure!(
            self.leaves.len() == k + 1,
            "{k} conditions need {} leaves, not {}",
            k + 1,
            self.leaves.len()
        );
        ensure!(a >= 1, "a leaf scores at least one action");
        ensure!(
            k < super::MAX_PROGRAM_DEPTH,
            "at most {} conditions",
            super::MAX_PROGRAM_DEPTH - 1
        );
        ensure!(
            self.leaves.iter().all(|l| l.len() == a),
            "every leaf scores the same {a} actions"
        );
        let mut rows: Vec<&Affine> = self.leaves.iter().flatten().collect();
        match &self.conditions {
            Conditions::Linear(c) => rows.extend(c),
            Conditions::Gru(u) => rows.extend(u.iter().flat_map(|u| u.gates.iter().map(|g| &g.input))),
        }
        ensure!(
            rows.iter().all(|r| r.w.len() == d),
            "every expression reads the same {d} features"
        );
        if let Some(InputClip { lo, hi }) = &self.clip {
            ensure!(lo.len() == d && hi.len() == d, "one clip range per feature");
        }
        Ok(())
    }

    pub fn obs_dim(&self) -> usize {
        self.leaves.first().and_then(|l| l.first()).map_or(0, |r| r.w.len())
    }
    pub fn n_actions(&self) -> usize {
        self.leaves.first().map_or(0, Vec::len)
    }
    /// The chain's depth: its conditions plus one.
    pub fn depth(&self) -> usize {
        self.conditions.len() + 1
    }

    /// The number of weighted terms the text prints (a feature or a state times a nonzero
    /// weight; biases are not counted): the program's size.
    pub fn size(&self) -> usize {
        let cond: usize = match &self.conditions {
            Conditions::Linear(c) => c.iter().map(Affine::terms).sum(),
            Conditions::Gru(units) => units
                .iter()
                .map(|u| u.gates.iter().map(Gate::terms).sum::<usize>() + usize::from(u.read_a != 0.0))
                .sum(),
        };
        cond + self.leaves.iter().flatten().map(Affine::terms).sum::<usize>()
    }

    /// Per feature, whether any expression reads it (a nonzero weight on it).
    pub fn reads(&self) -> Vec<bool> {
        let mut out = vec![false; self.obs_dim()];
        let mut mark = |a: &Affine| {
            for (o, &w) in out.iter_mut().zip(&a.w) {
                *o |= w != 0.0;
            }
        };
        self.leaves.iter().flatten().for_each(&mut mark);
        match &self.conditions {
            Conditions::Linear(c) => c.iter().for_each(&mut mark),
            Conditions::Gru(u) => u.iter().flat_map(|u| &u.gates).for_each(|g| mark(&g.input)),
        }
        out
    }

    /// This program with the clip the text shows: the ranges of the features it reads, every
    /// other feature unclipped (a range of ±∞), and no clip when it reads none. It plays
    /// exactly as this program: the features it does not read weigh 0.
    pub fn with_printed_clip(&self) -> Program {
        let reads = self.reads();
        let clip = self.clip.as_ref().filter(|_| reads.contains(&true)).map(|c| InputClip {
            lo: c
                .lo
                .iter()
                .zip(&reads)
                .map(|(&l, &r)| if r { l } else { f32::NEG_INFINITY })
                .collect(),
            hi: c
                .hi
                .iter()
                .zip(&reads)
                .map(|(&h, &r)| if r { h } else { f32::INFINITY })
                .collect(),
        });
        Program { clip, ..self.clone() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn random(cells: CellKind, seed: u64) -> ProgramActor {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut p = ProgramActor::new(
            ProgramShape {
                cells,
                depths: vec![4],
                leaf: crate::policy::program::LeafKind::Standard,
            },
            7,
            5,
            &mut rng,
        );
        p.params_mut()
            .values_mut()
            .iter_mut()
            .for_each(|w| *w = rng.random_range(-2.0..2.0));
        p
    }

    /// actor → IR → actor keeps every tensor bit for bit, the reading and the clip.
    #[test]
    fn the_ir_holds_exactly_the_actors_weights() {
        for cells in [CellKind::Linear, CellKind::Gru] {
            let mut p = random(cells, 3);
            p.set_crisp(true);
            let clip = InputClip {
                lo: vec![-0.5; 7],
                hi: vec![0.5; 7],
            };
            p.set_input_clip(Some(clip.clone()));
            let ir = Program::from_actor(&p).unwrap();
            assert_eq!((ir.depth(), ir.obs_dim(), ir.n_actions()), (4, 7, 5));
            let back = ir.to_actor().unwrap();
            assert_eq!(back.params(), p.params(), "{cells:?}");
            assert!(back.is_crisp());
            assert_eq!(back.input_clip(), Some(&clip));
            assert_eq!(Program::from_actor(&back).unwrap(), ir);
            // Every weight random: all 3·7 + 5·7·4 (linear) terms count.
            let want = match cells {
                CellKind::Linear => 3 * 7 + 4 * 5 * 7,
                CellKind::Gru => 3 * (3 * 7 + 3 + 1) + 4 * 5 * 7,
            };
            assert_eq!(ir.size(), want, "{cells:?}");
        }
    }

    #[test]
    fn a_gru_unit_reads_its_gates_in_pytorch_order() {
        let p = random(CellKind::Gru, 4);
        let ir = Program::from_actor(&p).unwrap();
        let Conditions::Gru(units) = &ir.conditions else {
            panic!("GRU")
        };
        let (k, d) = (3, 7);
        // Unit 1's n gate is row 2K + 1 of the gate-major tensors.
        let row = 2 * k + 1;
        assert_eq!(
            units[1].gates[2].input.w,
            p.params().get("cond.gru.w_ih")[row * d..(row + 1) * d]
        );
        assert_eq!(units[1].gates[2].b_h, p.params().get("cond.gru.b_hh")[row]);
        assert_eq!(units[2].read_a, p.params().get("cond.read.a")[2]);
    }

    #[test]
    fn a_search_graph_is_not_a_program() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let g = ProgramActor::new(ProgramShape::search(CellKind::Linear, 6), 7, 5, &mut rng);
        assert!(Program::from_actor(&g).is_err());
    }

    #[test]
    fn the_printed_clip_drops_the_ranges_of_unread_features() {
        let mut p = random(CellKind::Linear, 5);
        p.set_input_clip(Some(InputClip {
            lo: vec![0.0; 7],
            hi: vec![1.0; 7],
        }));
        let mut ir = Program::from_actor(&p).unwrap();
        for row in ir.leaves.iter_mut().flatten() {
            row.w[2] = 0.0;
        }
        let Conditions::Linear(c) = &mut ir.conditions else {
            panic!()
        };
        c.iter_mut().for_each(|c| c.w[2] = 0.0);
        let printed = ir.with_printed_clip();
        let clip = printed.clip.unwrap();
        assert_eq!((clip.lo[2], clip.hi[2]), (f32::NEG_INFINITY, f32::INFINITY));
        assert_eq!((clip.lo[3], clip.hi[3]), (0.0, 1.0));
    }
}
