//! Multi-layer perceptrons: the paper's actor and critic (SPEC §2.1: obs → 64 → 64 → out, tanh,
//! orthogonal init with gain √2 on hidden layers, 0.01 on the actor head, 1 on the critic head).

use candle_core::{DType, Result, Tensor, Var};
use rand::Rng;

use crate::nn::{Dense, ParamSet, fast_tanh, orthogonal, tanh};

/// A tanh MLP with a training graph in candle and a plain-Rust copy for rollouts.
#[derive(Clone, Debug)]
pub struct Mlp {
    params: ParamSet,
    layers: Vec<(Var, Var)>,
    fast: Vec<Dense>,
    scratch: [Vec<f32>; 2],
}

impl Mlp {
    /// Layer sizes `sizes = [in, hidden…, out]`; hidden layers orthogonal with gain √2, the last
    /// with `head_gain`; biases zero (Huang et al. 2022, "orthogonal initialisation").
    pub fn new(sizes: &[usize], head_gain: f64, dtype: DType, rng: &mut impl Rng) -> Result<Self> {
        assert!(sizes.len() >= 2, "an MLP needs input and output sizes");
        let mut params = ParamSet::new();
        let mut layers = Vec::new();
        for (i, pair) in sizes.windows(2).enumerate() {
            let (inp, out) = (pair[0], pair[1]);
            let gain = if i + 2 == sizes.len() { head_gain } else { 2f64.sqrt() };
            let w = params.add(
                format!("l{i}.weight"),
                &orthogonal(out, inp, gain, rng),
                &[out, inp],
                dtype,
            )?;
            // Biases are [1, out] rows, added as ones[batch, 1] · b (see `forward`).
            let b = params.add(format!("l{i}.bias"), &vec![0.0; out], &[1, out], dtype)?;
            layers.push((w, b));
        }
        let widest = sizes.iter().copied().max().unwrap_or(0);
        let mut mlp = Self {
            params,
            layers,
            fast: Vec::new(),
            scratch: [vec![0.0; widest], vec![0.0; widest]],
        };
        mlp.sync()?;
        Ok(mlp)
    }

    pub fn params(&self) -> &ParamSet {
        &self.params
    }

    pub fn inputs(&self) -> usize {
        self.fast[0].inputs
    }

    /// Widths of the hidden layers.
    pub fn hidden(&self) -> Vec<usize> {
        self.fast[..self.fast.len() - 1].iter().map(Dense::outputs).collect()
    }

    pub fn outputs(&self) -> usize {
        self.fast.last().map_or(0, Dense::outputs)
    }

    /// The training graph: `[batch, in] → [batch, out]`.
    ///
    /// The bias enters as `ones[batch, 1] · b[1, out]` rather than a broadcast add: the
    /// broadcast's backward is a strided sum over the batch that took a third of a PPO update
    /// (profiled), where this one's backward is a small matrix product.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        let ones = Tensor::ones((x.dim(0)?, 1), x.dtype(), x.device())?;
        for (i, (w, b)) in self.layers.iter().enumerate() {
            h = (h.matmul(&w.as_tensor().t()?)? + ones.matmul(b.as_tensor())?)?;
            if i + 1 < self.layers.len() {
                h = tanh(&h)?;
            }
        }
        Ok(h)
    }

    /// Copy the variables into the rollout layers; call after every parameter change.
    pub fn sync(&mut self) -> Result<()> {
        self.fast = self
            .layers
            .iter()
            .map(|(w, b)| -> Result<Dense> {
                let inputs = w.dims()[1];
                let w = w.flatten_all()?.to_dtype(DType::F32)?.to_vec1()?;
                let b = b.flatten_all()?.to_dtype(DType::F32)?.to_vec1()?;
                Ok(Dense { w, b, inputs })
            })
            .collect::<Result<_>>()?;
        Ok(())
    }

    /// The rollout forward pass for one input, without allocating; same tanh as the graph.
    pub fn forward_fast(&mut self, x: &[f32], out: &mut [f32]) {
        let [a, b] = &mut self.scratch;
        let (mut cur, mut next) = (a, b);
        cur[..x.len()].copy_from_slice(x);
        let mut width = x.len();
        let last = self.fast.len() - 1;
        for (i, layer) in self.fast.iter().enumerate() {
            let w = layer.outputs();
            if i == last {
                layer.forward(&cur[..width], &mut out[..w]);
            } else {
                layer.forward(&cur[..width], &mut next[..w]);
                next[..w].iter_mut().for_each(|v| *v = fast_tanh(*v));
                std::mem::swap(&mut cur, &mut next);
                width = w;
            }
        }
    }
}
