//! The candle graph the hand-written training passes replaced, kept as their reference
//! implementation (tests only): the MLP, the program derivation graph with linear and GRU
//! cells, and the PPO loss, built with candle's autograd from the same flat parameters.
#![allow(dead_code)] // each test binary uses part of it

use candle_core::{CpuStorage, CustomOp1, DType, Device, Layout, Result, Shape, Tensor, Var};
use candle_nn::ops::{log_softmax, sigmoid};
use metaprl::algo::PpoConfig;
use metaprl::nn::{ParamSet, fast_tanh};
use metaprl::policy::Sequences;
use metaprl::policy::program::{BETA, CellKind, LeafKind, ProgramShape};

/// `fast_tanh` as a candle op with the gradient 1 − tanh², as the training graph had it.
struct FastTanh;

impl CustomOp1 for FastTanh {
    fn name(&self) -> &'static str {
        "fast-tanh"
    }
    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let CpuStorage::F32(data) = storage else {
            candle_core::bail!("fast-tanh is for f32 tensors");
        };
        let Some((a, b)) = layout.contiguous_offsets() else {
            candle_core::bail!("fast-tanh needs a contiguous tensor");
        };
        let out = data[a..b].iter().map(|&x| fast_tanh(x)).collect();
        Ok((CpuStorage::F32(out), layout.shape().clone()))
    }
    fn bwd(&self, _arg: &Tensor, res: &Tensor, grad_res: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some((grad_res * res.sqr()?.affine(-1.0, 1.0)?)?))
    }
}

/// tanh as the hand-written passes compute it: the fast one in f32, the exact one in f64.
pub fn tanh(x: &Tensor) -> Result<Tensor> {
    if x.dtype() == DType::F32 {
        x.contiguous()?.apply_op1(FastTanh)
    } else {
        x.tanh()
    }
}

/// A parameter set as candle variables in `dtype`, by name.
pub struct Vars {
    pub names: Vec<String>,
    pub vars: Vec<Var>,
}

impl Vars {
    pub fn new(params: &ParamSet, values: &[f64], dtype: DType) -> Vars {
        let (mut names, mut vars) = (Vec::new(), Vec::new());
        for view in params.views() {
            let t = Tensor::from_slice(&values[view.range()], view.shape.as_slice(), &Device::Cpu)
                .unwrap()
                .to_dtype(dtype)
                .unwrap();
            names.push(view.name.clone());
            vars.push(Var::from_tensor(&t).unwrap());
        }
        Vars { names, vars }
    }
    pub fn get(&self, name: &str) -> &Tensor {
        let i = self
            .names
            .iter()
            .position(|n| n == name)
            .unwrap_or_else(|| panic!("no {name}"));
        self.vars[i].as_tensor()
    }
    /// The gradient of every variable, flat, in parameter order (zeros where none).
    pub fn grads(&self, grads: &candle_core::backprop::GradStore) -> Vec<f64> {
        let mut out = Vec::new();
        for v in &self.vars {
            match grads.get(v.as_tensor()) {
                Some(g) => out.extend(flat(g)),
                None => out.extend(std::iter::repeat_n(0.0, v.elem_count())),
            }
        }
        out
    }
}

pub fn flat(t: &Tensor) -> Vec<f64> {
    t.flatten_all()
        .unwrap()
        .to_dtype(DType::F64)
        .unwrap()
        .to_vec1()
        .unwrap()
}

/// `x Wᵀ + b` with `b` `[1, out]`.
fn affine(x: &Tensor, w: &Tensor, b: &Tensor) -> Result<Tensor> {
    x.matmul(&w.t()?)?.broadcast_add(b)
}

/// The MLP `[batch, in] → [batch, out]` of parameters `l{i}.weight`, `l{i}.bias`.
pub fn mlp(v: &Vars, x: &Tensor) -> Result<Tensor> {
    let layers = v.names.len() / 2;
    let mut h = x.clone();
    for i in 0..layers {
        h = affine(&h, v.get(&format!("l{i}.weight")), v.get(&format!("l{i}.bias")))?;
        if i + 1 < layers {
            h = tanh(&h)?;
        }
    }
    Ok(h)
}

/// Condition values `[N, K]`.
fn conditions(v: &Vars, cells: CellKind, k: usize, obs: &Tensor, seq: Option<&Sequences>) -> Result<Tensor> {
    let n = obs.dim(0)?;
    match cells {
        CellKind::Linear => sigmoid(&affine(obs, v.get("cond.theta"), v.get("cond.bias"))?),
        CellKind::Gru => {
            let whole = Sequences {
                lengths: vec![n],
                h0: vec![0.0; k],
            };
            let seq = seq.unwrap_or(&whole);
            let x = affine(obs, v.get("cond.gru.w_ih"), v.get("cond.gru.b_ih"))?;
            let gate = |t: &Tensor, g: usize| t.narrow(1, g * k, k);
            let (w_hh, b_hh) = (v.get("cond.gru.w_hh"), v.get("cond.gru.b_hh"));
            let (whr, whz, whn) = (gate(w_hh, 0)?, gate(w_hh, 1)?, gate(w_hh, 2)?);
            let (bhr, bhz, bhn) = (gate(b_hh, 0)?, gate(b_hh, 1)?, gate(b_hh, 2)?);
            let mut hs = Vec::with_capacity(n);
            let mut start = 0;
            for (c, &len) in seq.lengths.iter().enumerate() {
                let mut h =
                    Tensor::from_slice(&seq.h0[c * k..(c + 1) * k], (1, k), obs.device())?.to_dtype(obs.dtype())?;
                for t in start..start + len {
                    let xt = x.narrow(0, t, 1)?;
                    let r = sigmoid(&(gate(&xt, 0)? + h.mul(&whr)?.add(&bhr)?)?)?;
                    let z = sigmoid(&(gate(&xt, 1)? + h.mul(&whz)?.add(&bhz)?)?)?;
                    let nn = tanh(&(gate(&xt, 2)? + r.mul(&h.mul(&whn)?.add(&bhn)?)?)?)?;
                    h = (&nn + z.mul(&(&h - &nn)?)?)?;
                    hs.push(h.clone());
                }
                start += len;
            }
            let h = Tensor::cat(&hs, 0)?;
            sigmoid(
                &h.broadcast_mul(v.get("cond.read.a"))?
                    .broadcast_add(v.get("cond.read.b"))?,
            )
        }
    }
}

/// Move-shared leaves on Hanoi, from SPEC §2.2 directly: leaf l scores move X→Y (Z the third
/// peg) by w_l · [top_X, top_Y, top_Z, count_X, count_Y, count_Z, bottom_X, bottom_Y, bottom_Z,
/// cyclic(X→Y)] over the observation `count/n, top/n, bottom/n` per peg (SPEC §1.1): `[N, L·6]`,
/// leaf-major, from `w` `[L, 10]`.
pub fn hanoi_shared(obs: &Tensor, w: &Tensor) -> Result<Tensor> {
    let n = obs.dim(0)?;
    let column = |peg: usize, kind: usize| obs.narrow(1, 3 * peg + kind, 1);
    let mut scores = Vec::new();
    for (x, y) in [(0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)] {
        let z = 3 - x - y;
        let mut parts = Vec::new();
        for kind in [1, 0, 2] {
            for peg in [x, y, z] {
                parts.push(column(peg, kind)?);
            }
        }
        let cyclic = if y == (x + 1) % 3 { 1.0 } else { 0.0 };
        parts.push((Tensor::ones((n, 1), obs.dtype(), obs.device())? * cyclic)?);
        let phi = Tensor::cat(&parts, 1)?; // [N, 10]
        scores.push(phi.matmul(&w.t()?)?); // [N, L]
    }
    let l = w.dim(0)?;
    Tensor::stack(&scores, 2)?.reshape((n, l * 6))
}

/// log π(·|s) `[N, A]` of the derivation graph (or extracted program) of `shape`.
pub fn program(v: &Vars, shape: &ProgramShape, a: usize, obs: &Tensor, seq: Option<&Sequences>) -> Result<Tensor> {
    let (n, k) = (obs.dim(0)?, shape.conditions());
    let cond = conditions(v, shape.cells, k, obs, seq)?;
    let (then, els) = match shape.leaf {
        LeafKind::Standard => (
            affine(obs, v.get("then.weight"), v.get("then.bias"))?,
            affine(obs, v.get("else.weight"), v.get("else.bias"))?,
        ),
        LeafKind::Shared => (
            hanoi_shared(obs, v.get("then.shared"))?,
            hanoi_shared(obs, v.get("else.shared"))?,
        ),
    };
    let mut reach = Tensor::ones((n, 1), obs.dtype(), obs.device())?;
    let mut mixed = Tensor::zeros((n, a), obs.dtype(), obs.device())?;
    let mut per_depth = Vec::new();
    let mut next = 0;
    for (pos, &depth) in shape.depths.iter().enumerate() {
        while next < depth - 1 {
            let b = cond.narrow(1, next, 1)?;
            let w = (&reach * &b)?;
            mixed = (mixed + then.narrow(1, next * a, a)?.broadcast_mul(&w)?)?;
            reach = (&reach * b.affine(-1.0, 1.0)?)?;
            next += 1;
        }
        let logits = (&mixed + els.narrow(1, pos * a, a)?.broadcast_mul(&reach)?)?;
        per_depth.push(log_softmax(&(logits / f64::from(BETA))?, 1)?);
    }
    if shape.depths.len() == 1 {
        return Ok(per_depth.remove(0));
    }
    let lp = log_softmax(v.get("arch.logits"), 1)?;
    let (stop, cont) = (lp.narrow(1, 0, 1)?.squeeze(1)?, lp.narrow(1, 1, 1)?.squeeze(1)?);
    let e = shape.depths.len();
    let mut acc = Tensor::zeros(1, obs.dtype(), obs.device())?;
    let mut parts = Vec::with_capacity(e);
    for d in 0..e - 1 {
        parts.push((&acc + stop.narrow(0, d, 1)?)?);
        acc = (&acc + cont.narrow(0, d, 1)?)?;
    }
    parts.push(acc);
    let log_v = Tensor::cat(&parts, 0)?;
    let joint = Tensor::stack(&per_depth, 1)?.broadcast_add(&log_v.reshape((1, e, 1))?)?;
    let max = joint.max_keepdim(1)?.detach();
    (joint.broadcast_sub(&max)?.exp()?.sum_keepdim(1)?.log()? + max)?.squeeze(1)
}

/// The PPO total loss, policy − ent_coef·entropy + vf_coef·value (the old `ppo_loss`).
#[allow(clippy::too_many_arguments)]
pub fn ppo_total(
    log_probs_all: &Tensor,
    values: &Tensor,
    actions: &[u32],
    old_log_probs: &[f64],
    advantages: &[f64],
    returns: &[f64],
    cfg: &PpoConfig,
) -> Result<Tensor> {
    let (dt, dev) = (log_probs_all.dtype(), log_probs_all.device());
    let vec = |x: &[f64]| Tensor::from_slice(x, x.len(), dev)?.to_dtype(dt);
    let (old, adv, ret) = (vec(old_log_probs)?, vec(advantages)?, vec(returns)?);
    let actions = Tensor::from_slice(actions, (actions.len(), 1), dev)?;
    let new = log_probs_all.gather(&actions, 1)?.squeeze(1)?;
    let ratio = (&new - &old)?.exp()?;
    let pg1 = (adv.neg()? * &ratio)?;
    let pg2 = (adv.neg()? * ratio.clamp(1.0 - cfg.clip, 1.0 + cfg.clip)?)?;
    let policy = pg1.maximum(&pg2)?.mean_all()?;
    let entropy = (log_probs_all.exp()? * log_probs_all)?.sum(1)?.neg()?.mean_all()?;
    let value = (values - &ret)?.sqr()?.mean_all()?;
    (&policy - (&entropy * cfg.ent_coef)?)? + (&value * cfg.vf_coef)?
}

/// The GRU network of `recurrent-ppo` (`gru.w_ih` `[3H, D]`, `gru.b_ih`, `gru.w_hh` `[3H, H]`,
/// `gru.b_hh`, then the MLP `l{i}`) over the pieces of `seq`, each from its start state:
/// PyTorch's GRU equations, `[N, out]`.
pub fn recurrent(v: &Vars, units: usize, obs: &Tensor, seq: &Sequences) -> Result<Tensor> {
    let h = units;
    let x = affine(obs, v.get("gru.w_ih"), v.get("gru.b_ih"))?;
    let (w_hh, b_hh) = (v.get("gru.w_hh"), v.get("gru.b_hh"));
    let gate = |t: &Tensor, g: usize| t.narrow(1, g * h, h);
    let mut outs = Vec::new();
    let mut start = 0;
    for (c, &len) in seq.lengths.iter().enumerate() {
        let h0: Vec<f64> = seq.h0[c * h..(c + 1) * h].iter().map(|&s| f64::from(s)).collect();
        let mut state = Tensor::from_slice(&h0, (1, h), obs.device())?.to_dtype(obs.dtype())?;
        for t in start..start + len {
            let xt = x.narrow(0, t, 1)?;
            let hg = affine(&state, w_hh, b_hh)?;
            let r = sigmoid(&(gate(&xt, 0)? + gate(&hg, 0)?)?)?;
            let z = sigmoid(&(gate(&xt, 1)? + gate(&hg, 1)?)?)?;
            let n = tanh(&(gate(&xt, 2)? + r.mul(&gate(&hg, 2)?)?)?)?;
            state = (&n + z.mul(&(&state - &n)?)?)?;
            outs.push(state.clone());
        }
        start += len;
    }
    let mut a = Tensor::cat(&outs, 0)?;
    let layers = v
        .names
        .iter()
        .filter(|n| n.starts_with('l') && n.ends_with(".weight"))
        .count();
    for i in 0..layers {
        a = affine(&a, v.get(&format!("l{i}.weight")), v.get(&format!("l{i}.bias")))?;
        if i + 1 < layers {
            a = tanh(&a)?;
        }
    }
    Ok(a)
}
