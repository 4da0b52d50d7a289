//! A named list of candle variables seen as one flat vector: what Adam, gradient clipping,
//! Reptile's θ − θ_fast and checkpoints all work on.

use candle_core::backprop::GradStore;
use candle_core::{DType, Device, Result, Tensor, Var};

#[derive(Clone, Debug, Default)]
pub struct ParamSet {
    names: Vec<String>,
    vars: Vec<Var>,
}

impl ParamSet {
    pub fn new() -> Self {
        Self::default()
    }

    /// Add a variable holding `data` with `shape`, in `dtype`.
    pub fn add(&mut self, name: impl Into<String>, data: &[f32], shape: &[usize], dtype: DType) -> Result<Var> {
        let t = Tensor::from_slice(data, shape, &Device::Cpu)?.to_dtype(dtype)?;
        let var = Var::from_tensor(&t)?;
        self.names.push(name.into());
        self.vars.push(var.clone());
        Ok(var)
    }

    /// Append every variable of `other` (shared, not copied), names prefixed.
    pub fn extend(&mut self, prefix: &str, other: &ParamSet) {
        for (n, v) in other.names.iter().zip(&other.vars) {
            self.names.push(format!("{prefix}{n}"));
            self.vars.push(v.clone());
        }
    }

    pub fn vars(&self) -> &[Var] {
        &self.vars
    }
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Total number of scalars.
    pub fn len(&self) -> usize {
        self.vars.iter().map(|v| v.elem_count()).sum()
    }
    pub fn is_empty(&self) -> bool {
        self.vars.is_empty()
    }

    /// All values, variable after variable, as f32.
    pub fn to_flat(&self) -> Result<Vec<f32>> {
        let mut out = Vec::with_capacity(self.len());
        for v in &self.vars {
            out.extend(v.flatten_all()?.to_dtype(DType::F32)?.to_vec1::<f32>()?);
        }
        Ok(out)
    }

    /// Overwrite every variable from a flat vector laid out as [`to_flat`](Self::to_flat).
    pub fn set_flat(&self, flat: &[f32]) -> Result<()> {
        assert_eq!(flat.len(), self.len(), "flat parameter vector of the wrong length");
        let mut at = 0;
        for v in &self.vars {
            let n = v.elem_count();
            let t = Tensor::from_slice(&flat[at..at + n], v.shape(), &Device::Cpu)?.to_dtype(v.dtype())?;
            v.set(&t)?;
            at += n;
        }
        Ok(())
    }

    /// The gradient of every variable as one flat f32 vector (zeros where a variable got none).
    pub fn grads_flat(&self, grads: &GradStore, out: &mut Vec<f32>) -> Result<()> {
        out.clear();
        for v in &self.vars {
            match grads.get(v.as_tensor()) {
                Some(g) => out.extend(g.flatten_all()?.to_dtype(DType::F32)?.to_vec1::<f32>()?),
                None => out.extend(std::iter::repeat_n(0.0, v.elem_count())),
            }
        }
        Ok(())
    }

    /// Each variable's values (for checkpoints), keyed by name.
    pub fn named_tensors(&self) -> impl Iterator<Item = (&str, &Var)> {
        self.names.iter().map(String::as_str).zip(&self.vars)
    }
}
