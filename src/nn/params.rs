//! A policy's parameters as one flat f32 vector with named, shaped views into it: what the
//! training passes, Adam, gradient clipping, Reptile's θ − θ_fast and checkpoints all work on.
//! Gradients use the same layout, so a view's range indexes a gradient buffer too.

use std::ops::Range;

/// One named tensor inside the flat vector.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParamView {
    pub name: String,
    pub shape: Vec<usize>,
    pub offset: usize,
}

impl ParamView {
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn range(&self) -> Range<usize> {
        self.offset..self.offset + self.len()
    }
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParamSet {
    views: Vec<ParamView>,
    values: Vec<f32>,
}

impl ParamSet {
    pub fn new() -> Self {
        Self::default()
    }

    /// Append a tensor holding `data` with `shape`; returns its range in the flat vector.
    pub fn add(&mut self, name: impl Into<String>, data: &[f32], shape: &[usize]) -> Range<usize> {
        assert_eq!(
            data.len(),
            shape.iter().product::<usize>(),
            "data does not fit the shape"
        );
        let view = ParamView {
            name: name.into(),
            shape: shape.to_vec(),
            offset: self.values.len(),
        };
        assert!(self.view(&view.name).is_none(), "duplicate parameter {}", view.name);
        self.values.extend_from_slice(data);
        let range = view.range();
        self.views.push(view);
        range
    }

    pub fn views(&self) -> &[ParamView] {
        &self.views
    }
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.views.iter().map(|v| v.name.as_str())
    }
    pub fn view(&self, name: &str) -> Option<&ParamView> {
        self.views.iter().find(|v| v.name == name)
    }
    /// The range of tensor `name` (panics if absent: names are fixed by the policy's code).
    pub fn range(&self, name: &str) -> Range<usize> {
        self.view(name).unwrap_or_else(|| panic!("no parameter {name}")).range()
    }
    /// The values of tensor `name`.
    pub fn get(&self, name: &str) -> &[f32] {
        &self.values[self.range(name)]
    }
    pub fn get_mut(&mut self, name: &str) -> &mut [f32] {
        let r = self.range(name);
        &mut self.values[r]
    }

    /// Fold an affine map of the input into the affine map `w_name`·x + `b_name` (weight `[out,
    /// d]`, bias `[out]`): the map that read x' = scale ⊙ x + shift reads x afterwards, with
    /// weights w·scale and biases b + w·shift (summed in f64, rounded once).
    pub fn fold_input_affine(&mut self, w_name: &str, b_name: &str, scale: &[f64], shift: &[f64]) {
        let d = scale.len();
        let mut w = self.get(w_name).to_vec();
        let mut b = self.get(b_name).to_vec();
        assert_eq!(w.len(), b.len() * d, "{w_name}: not a [{}, {d}] weight", b.len());
        for (row, bias) in b.iter_mut().enumerate() {
            let mut sum = f64::from(*bias);
            for ((x, &a), &c) in w[row * d..(row + 1) * d].iter_mut().zip(scale).zip(shift) {
                sum += f64::from(*x) * c;
                *x = (f64::from(*x) * a) as f32;
            }
            *bias = sum as f32;
        }
        self.get_mut(w_name).copy_from_slice(&w);
        self.get_mut(b_name).copy_from_slice(&b);
    }

    /// Total number of scalars.
    pub fn len(&self) -> usize {
        self.values.len()
    }
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// All values, tensor after tensor.
    pub fn values(&self) -> &[f32] {
        &self.values
    }
    pub fn values_mut(&mut self) -> &mut [f32] {
        &mut self.values
    }
    /// A copy of all values.
    pub fn to_flat(&self) -> Vec<f32> {
        self.values.clone()
    }
    /// Overwrite every value from a flat vector laid out as [`values`](Self::values).
    pub fn set_flat(&mut self, flat: &[f32]) {
        assert_eq!(flat.len(), self.len(), "flat parameter vector of the wrong length");
        self.values.copy_from_slice(flat);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn views_index_the_flat_vector() {
        let mut p = ParamSet::new();
        assert_eq!(p.add("w", &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], &[2, 3]), 0..6);
        assert_eq!(p.add("b", &[7.0, 8.0], &[1, 2]), 6..8);
        assert_eq!(p.len(), 8);
        assert_eq!(p.get("b"), [7.0, 8.0]);
        p.get_mut("w")[5] = -6.0;
        assert_eq!(p.values()[5], -6.0);
        assert_eq!(p.names().collect::<Vec<_>>(), ["w", "b"]);
        assert_eq!(p.view("w").unwrap().shape, [2, 3]);
        p.set_flat(&[0.0; 8]);
        assert!(p.values().iter().all(|&v| v == 0.0));
    }
}
