//! Printing an extracted program as readable code, and exporting it as a standalone Rust or
//! Python function whose greedy action equals the policy's.
//!
//! The text is the crisp reading of the program (a condition holds when B(s) > 0.5, i.e. when
//! its affine argument is positive); the exports compute the policy's own soft chain, so their
//! actions match the trained policy's exactly, not only where the conditions are crisp.

use std::fmt::Write;

use anyhow::Result;

use super::{CellKind, InputClip, ProgramActor};
use crate::policy::Actor;

/// Output formats of `metaprl program`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    Text,
    Rust,
    Python,
}

/// Weights below this fraction of a row's largest are dropped from printed expressions.
const DROP: f32 = 0.01;

/// `a + b` for two printed expressions, `a − …` when `b` starts with a minus sign.
fn plus(a: &str, b: &str) -> String {
    match b.strip_prefix('−').or_else(|| b.strip_prefix('-')) {
        Some(rest) => format!("{a} − {}", rest.trim_start()),
        None => format!("{a} + {b}"),
    }
}

/// `w·x + b` over named features, e.g. `3.10·top_A − 2.90·top_C + 0.20`.
pub fn affine(weights: &[f32], bias: f32, names: &[String]) -> String {
    let max = weights.iter().chain([&bias]).fold(0.0f32, |m, w| m.max(w.abs()));
    let mut s = String::new();
    let mut term = |w: f32, name: Option<&str>| {
        if w.abs() < DROP * max || w == 0.0 {
            return;
        }
        let sign = if w < 0.0 { "−" } else { "+" };
        if s.is_empty() {
            if w < 0.0 {
                s.push('−');
            }
        } else {
            let _ = write!(s, " {sign} ");
        }
        match name {
            Some(n) => {
                let _ = write!(s, "{:.2}·{n}", w.abs());
            }
            None => {
                let _ = write!(s, "{:.2}", w.abs());
            }
        }
    };
    for (w, n) in weights.iter().zip(names) {
        term(*w, Some(n));
    }
    term(bias, None);
    if s.is_empty() { "0".into() } else { s }
}

/// `affine` after folding the features that never varied in training into the bias: their
/// terms (weight × the one value they ever had) become constants, so the printed expression
/// equals the program's on every state it was trained on and shows only what it reads.
fn affine_seen(weights: &[f32], bias: f32, names: &[String], constant: &[(usize, f32)]) -> String {
    if constant.is_empty() {
        return affine(weights, bias, names);
    }
    let mut w = weights.to_vec();
    let mut b = bias;
    for &(i, value) in constant {
        b += w[i] * value;
        w[i] = 0.0;
    }
    affine(&w, b, names)
}

/// The values a program is made of, flat, as f32.
struct Values {
    k: usize,
    a: usize,
    d: usize,
    cond: Vec<Vec<f32>>,
    then_w: Vec<f32>,
    then_b: Vec<f32>,
    else_w: Vec<f32>,
    else_b: Vec<f32>,
    /// Move-shared leaves: their features and weights (then `[K, F]`, else `[1, F]`), which
    /// the text prints; the standard-layout leaves above are their expansion, which the
    /// exports embed.
    shared: Option<(super::MoveFeatures, Vec<f32>, Vec<f32>)>,
}

fn values_of(p: &ProgramActor) -> Values {
    let params = p.params();
    let get = |name: &str| params.get(name).to_vec();
    let [then_w, then_b, else_w, else_b] = p.standard_leaves();
    Values {
        k: p.shape.conditions(),
        a: p.n_actions(),
        d: p.obs_dim(),
        cond: p.shape.cells.params().iter().map(|&(name, ..)| get(name)).collect(),
        then_w,
        then_b,
        else_w,
        else_b,
        shared: p
            .graph()
            .shared
            .clone()
            .map(|mf| (mf, get("then.shared"), get("else.shared"))),
    }
}

/// What the printing knows about the features: their names, and those that never varied in
/// training with the value they had (left out of the expressions, folded into the biases).
#[derive(Clone, Copy, Debug)]
pub struct Features<'a> {
    pub names: &'a [String],
    pub constant: &'a [(usize, f32)],
}

impl<'a> Features<'a> {
    /// Every feature, none known to be constant.
    pub fn all(names: &'a [String]) -> Self {
        Features { names, constant: &[] }
    }
}

/// Then-leaf `Some(i)` or the else leaf (`None`), as an argmax over the actions.
fn leaf_text(then: Option<usize>, v: &Values, f: Features, actions: &[&str], indent: &str) -> String {
    let cell = then.unwrap_or(0);
    if let Some((mf, then_w, else_w)) = &v.shared {
        let w = if then.is_some() { then_w } else { else_w };
        let n = mf.n_features();
        return mf.leaf_text(&w[cell * n..(cell + 1) * n], indent);
    }
    let (w, b) = match then {
        Some(_) => (&v.then_w, &v.then_b),
        None => (&v.else_w, &v.else_b),
    };
    let mut s = format!("{indent}argmax {{\n");
    for (j, action) in actions.iter().enumerate() {
        let row = cell * v.a + j;
        let expr = affine_seen(&w[row * v.d..(row + 1) * v.d], b[row], f.names, f.constant);
        let _ = writeln!(s, "{indent}    {action}: {expr},");
    }
    s + indent + "}"
}

/// The program as readable if / else-if code over feature and action names. A search graph
/// prints its architecture distribution and its most likely program.
pub fn text(p: &ProgramActor, f: Features, actions: &[&str]) -> Result<String> {
    let features = f.names;
    let mut out = String::new();
    if p.shape.depths.len() > 1 {
        let v: Vec<String> = p
            .shape
            .depths
            .iter()
            .zip(p.depth_distribution())
            .map(|(d, v)| format!("depth {d}: {v:.3}"))
            .collect();
        let _ = writeln!(out, "// search graph, architecture distribution v = [{}]", v.join(", "));
        let _ = writeln!(out, "// its most likely program (depth {}):", p.best_depth());
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
        return Ok(out + &text(&p.extract(None, &mut rng)?, f, actions)?);
    }
    let v = values_of(p);
    let cells = match p.shape.cells {
        CellKind::Linear => "linear",
        CellKind::Gru => "GRU",
    };
    let _ = writeln!(
        out,
        "// program of depth {} ({} {cells} condition{}); a condition holds when its",
        v.k + 1,
        v.k,
        if v.k == 1 { "" } else { "s" }
    );
    let _ = writeln!(
        out,
        "// expression is positive (B = σ(expression) > 0.5); leaves act by argmax."
    );
    if !f.constant.is_empty() {
        let _ = writeln!(
            out,
            "// {} of {} features never varied in training and are left out (their values are",
            f.constant.len(),
            features.len()
        );
        let _ = writeln!(out, "// folded into the biases; the exports keep every feature).");
    }
    if let Some(InputClip { lo, hi }) = p.input_clip() {
        let ranges: Vec<String> = (0..v.d)
            .filter(|i| !f.constant.iter().any(|&(c, _)| c == *i))
            .map(|i| format!("{} {}…{}", features[i], trim(lo[i]), trim(hi[i])))
            .collect();
        // A short list reads; a long one (a Hiking map) is in policy.json and the exports.
        if ranges.len() <= MAX_LISTED_RANGES {
            let _ = writeln!(
                out,
                "// the program reads each feature clipped to the range seen in training:"
            );
            for chunk in ranges.chunks(6) {
                let _ = writeln!(out, "//   {}", chunk.join(", "));
            }
        } else {
            let _ = writeln!(
                out,
                "// the program reads each feature clipped to the range seen in training (input_clip in\n\
                 // policy.json; the exports clip too)."
            );
        }
    }
    let condition = |i: usize| -> String {
        match p.shape.cells {
            CellKind::Linear => affine_seen(&v.cond[0][i * v.d..(i + 1) * v.d], v.cond[1][i], features, f.constant),
            CellKind::Gru => affine(&[v.cond[4][i]], v.cond[5][i], &[format!("h{i}")]),
        }
    };
    if p.shape.cells == CellKind::Gru && v.k > 0 {
        let _ = writeln!(
            out,
            "// state {} (one GRU unit per condition, starts at 0, carried across steps",
            if v.k == 1 {
                "h0".to_string()
            } else {
                format!("h0…h{}", v.k - 1)
            }
        );
        let _ = writeln!(
            out,
            "// and episodes), updated from the observation s before the tests:"
        );
        let [w_ih, b_ih, w_hh, b_hh] = [&v.cond[0], &v.cond[1], &v.cond[2], &v.cond[3]];
        for i in 0..v.k {
            let mut names = features.to_vec();
            names.push(format!("h{i}"));
            // The reset and update gates read one affine expression of (s, h): their input and
            // recurrent biases add up, so they print as one.
            let gate = |g: usize| {
                let row = g * v.k + i;
                let mut w = w_ih[row * v.d..(row + 1) * v.d].to_vec();
                w.push(w_hh[row]);
                affine_seen(&w, b_ih[row] + b_hh[row], &names, f.constant)
            };
            let row = 2 * v.k + i;
            let xn = affine_seen(&w_ih[row * v.d..(row + 1) * v.d], b_ih[row], features, f.constant);
            let hn = affine(&[w_hh[row]], b_hh[row], &[format!("h{i}")]);
            let _ = writeln!(out, "//   r = σ({})", gate(0));
            let _ = writeln!(out, "//   z = σ({})", gate(1));
            let n = if hn == "0" {
                xn
            } else {
                plus(&xn, &format!("r·({hn})"))
            };
            let _ = writeln!(out, "//   n = tanh({n})");
            let _ = writeln!(out, "//   h{i} ← (1 − z)·n + z·h{i}");
        }
    }
    for i in 0..v.k {
        let kw = if i == 0 { "if" } else { "} else if" };
        let _ = writeln!(out, "{kw} {} > 0 {{", condition(i));
        let _ = writeln!(out, "{}", leaf_text(Some(i), &v, f, actions, "    "));
    }
    if v.k > 0 {
        let _ = writeln!(out, "}} else {{");
        let _ = writeln!(out, "{}", leaf_text(None, &v, f, actions, "    "));
        let _ = writeln!(out, "}}");
    } else {
        let _ = writeln!(out, "{}", leaf_text(None, &v, f, actions, ""));
    }
    Ok(out)
}

/// The comment line naming the architecture distribution v a program was extracted from.
pub fn distribution_line(v: &[f32]) -> String {
    let v: Vec<String> = v
        .iter()
        .enumerate()
        .map(|(d, p)| format!("depth {}: {p:.3}", d + 1))
        .collect();
    format!("// architecture distribution v at extraction: [{}]\n", v.join(", "))
}

/// The named constant arrays an export embeds, in the order its code reads them.
fn constants(v: &Values, gru: bool) -> Vec<(&'static str, &[f32])> {
    let cond_names: &[&'static str] = if gru {
        &["W_IH", "B_IH", "W_HH", "B_HH", "READ_A", "READ_B"]
    } else {
        &["COND_W", "COND_B"]
    };
    let mut out: Vec<(&'static str, &[f32])> = cond_names
        .iter()
        .copied()
        .zip(v.cond.iter().map(Vec::as_slice))
        .collect();
    out.extend([
        ("THEN_W", &v.then_w[..]),
        ("THEN_B", &v.then_b[..]),
        ("ELSE_W", &v.else_w[..]),
        ("ELSE_B", &v.else_b[..]),
    ]);
    out
}

/// The most clip ranges a printed program lists (the features it reads).
const MAX_LISTED_RANGES: usize = 16;

/// A range bound as short as it reads: 0, 1, 0.75.
fn trim(x: f32) -> String {
    let s = format!("{x:.2}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

fn list(xs: &[f32]) -> String {
    xs.iter().map(|x| format!("{x:e}")).collect::<Vec<_>>().join(", ")
}

/// A standalone Rust function `act(obs, h) -> usize` (no metaprl dependency).
pub fn rust(p: &ProgramActor, env_name: &str) -> Result<String> {
    let v = values_of(p);
    let gru = p.shape.cells == CellKind::Gru;
    let mut s = format!(
        "/// Greedy action of a metaprl program for {env_name}: `obs` has {d} features, `h` is the GRU\n\
         /// state ({state} values; start at 0, keep across steps and episodes of one task).\n\
         pub fn act(obs: &[f32], h: &mut [f32]) -> usize {{\n\
         \x20   const D: usize = {d};\n    const A: usize = {a};\n    const K: usize = {k};\n",
        d = v.d,
        a = v.a,
        k = v.k,
        state = if gru { v.k } else { 0 }
    );
    for (name, vals) in constants(&v, gru) {
        let _ = writeln!(s, "    const {name}: [f32; {}] = [{}];", vals.len(), list(vals));
    }
    if let Some(InputClip { lo, hi }) = p.input_clip() {
        // The program plays each feature clipped to the range it took in training.
        let _ = writeln!(s, "    const LO: [f32; D] = [{}];", list(lo));
        let _ = writeln!(s, "    const HI: [f32; D] = [{}];", list(hi));
        s += "    let clipped: Vec<f32> = obs.iter().zip(LO.iter().zip(&HI)).map(|(x, (l, h))| x.max(*l).min(*h)).collect();\n";
        s += "    let obs = &clipped[..];\n";
    }
    s += "    let dot = |w: &[f32], x: &[f32]| -> f32 { w.iter().zip(x).map(|(a, b)| a * b).sum() };\n";
    s += "    let sig = |x: f32| 1.0 / (1.0 + (-x).exp());\n";
    s += "    let _ = &h;\n    let mut cond = [0.0f32; K];\n    for i in 0..K {\n";
    if gru {
        s += "        let xg = |g: usize| dot(&W_IH[(g * K + i) * D..(g * K + i + 1) * D], obs) + B_IH[g * K + i];\n";
        s += "        let hg = |g: usize| W_HH[g * K + i] * h[i] + B_HH[g * K + i];\n";
        s += "        let r = sig(xg(0) + hg(0));\n        let z = sig(xg(1) + hg(1));\n";
        s += "        let n = (xg(2) + r * hg(2)).tanh();\n        h[i] = n + z * (h[i] - n);\n";
        s += "        cond[i] = sig(READ_A[i] * h[i] + READ_B[i]);\n";
    } else {
        s += "        cond[i] = sig(dot(&COND_W[i * D..(i + 1) * D], obs) + COND_B[i]);\n";
    }
    s += "    }\n    let mut logits = [0.0f32; A];\n    let mut reach = 1.0f32;\n";
    s += "    for i in 0..K {\n        for j in 0..A {\n            let r = i * A + j;\n";
    s += "            logits[j] += reach * cond[i] * (dot(&THEN_W[r * D..(r + 1) * D], obs) + THEN_B[r]);\n";
    s += "        }\n        reach *= 1.0 - cond[i];\n    }\n";
    s += "    for j in 0..A {\n        logits[j] += reach * (dot(&ELSE_W[j * D..(j + 1) * D], obs) + ELSE_B[j]);\n    }\n";
    s += "    let mut best = 0;\n    for j in 1..A {\n        if logits[j] > logits[best] {\n            best = j;\n        }\n    }\n    best\n}\n";
    Ok(s)
}

/// A standalone Python function `act(obs, h) -> int` (standard library only).
pub fn python(p: &ProgramActor, env_name: &str) -> Result<String> {
    let v = values_of(p);
    let gru = p.shape.cells == CellKind::Gru;
    let mut s = format!(
        "import math\n\n\ndef act(obs, h):\n    \"\"\"Greedy action of a metaprl program for {env_name}: obs has {} features, h is the\n    GRU state (a list of {} floats, start at 0, keep across steps and episodes of one task).\"\"\"\n",
        v.d,
        if gru { v.k } else { 0 }
    );
    let _ = writeln!(s, "    D, A, K = {}, {}, {}", v.d, v.a, v.k);
    for (name, vals) in constants(&v, gru) {
        let _ = writeln!(s, "    {name} = [{}]", list(vals));
    }
    if let Some(InputClip { lo, hi }) = p.input_clip() {
        let _ = writeln!(s, "    LO = [{}]\n    HI = [{}]", list(lo), list(hi));
        s += "    obs = [min(max(x, lo), hi) for x, lo, hi in zip(obs, LO, HI)]  # the training range\n";
    }
    s += "\n    def dot(w, start):\n        return sum(w[start + t] * obs[t] for t in range(D))\n\n";
    s += "    def sig(x):\n        return 1.0 / (1.0 + math.exp(-x)) if x > -80 else 0.0\n\n";
    s += "    cond = [0.0] * K\n    for i in range(K):\n";
    if gru {
        s += "        xg = [dot(W_IH, (g * K + i) * D) + B_IH[g * K + i] for g in range(3)]\n";
        s += "        hg = [W_HH[g * K + i] * h[i] + B_HH[g * K + i] for g in range(3)]\n";
        s += "        r = sig(xg[0] + hg[0])\n        z = sig(xg[1] + hg[1])\n        n = math.tanh(xg[2] + r * hg[2])\n";
        s += "        h[i] = n + z * (h[i] - n)\n        cond[i] = sig(READ_A[i] * h[i] + READ_B[i])\n";
    } else {
        s += "        cond[i] = sig(dot(COND_W, i * D) + COND_B[i])\n";
    }
    s += "    logits = [0.0] * A\n    reach = 1.0\n    for i in range(K):\n        for j in range(A):\n";
    s += "            r = i * A + j\n            logits[j] += reach * cond[i] * (dot(THEN_W, r * D) + THEN_B[r])\n";
    s += "        reach *= 1.0 - cond[i]\n    for j in range(A):\n        logits[j] += reach * (dot(ELSE_W, j * D) + ELSE_B[j])\n";
    s += "    return max(range(A), key=lambda j: (logits[j], -j))\n";
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn affine_drops_tiny_weights_and_signs_terms() {
        let names: Vec<String> = ["top_A", "top_B", "top_C"].map(String::from).to_vec();
        assert_eq!(
            affine(&[3.1, 0.001, -2.9], 0.2, &names),
            "3.10·top_A − 2.90·top_C + 0.20"
        );
        assert_eq!(affine(&[-1.0, 0.0, 0.0], 0.0, &names), "−1.00·top_A");
        assert_eq!(affine(&[0.0, 0.0, 0.0], 0.0, &names), "0");
    }

    /// One GRU condition over two features: the r and z gates print one bias (input plus
    /// recurrent), n keeps its recurrent part apart (the reset gate scales it).
    #[test]
    fn gru_gates_print_their_summed_biases() {
        use super::super::ProgramShape;
        use super::super::reference::program_from_values;
        let shape = ProgramShape {
            cells: CellKind::Gru,
            depths: vec![2],
            leaf: Default::default(),
        };
        let values = [
            ("cond.gru.w_ih", vec![1.0, 0.0, 0.0, 2.0, 0.5, -0.5]),
            ("cond.gru.b_ih", vec![0.25, -1.0, 0.75]),
            ("cond.gru.w_hh", vec![-0.5, 0.0, 1.5]),
            ("cond.gru.b_hh", vec![0.5, -0.25, -0.2]),
            ("cond.read.a", vec![2.0]),
            ("cond.read.b", vec![-1.0]),
            ("then.weight", vec![0.0; 4]),
            ("then.bias", vec![1.0, 0.0]),
            ("else.weight", vec![0.0; 4]),
            ("else.bias", vec![0.0, 1.0]),
        ];
        let p = program_from_values(shape, 2, 2, &values).unwrap();
        let names = ["x".to_string(), "y".to_string()];
        let text = text(&p, Features::all(&names), &["left", "right"]).unwrap();
        for line in [
            "//   r = σ(1.00·x − 0.50·h0 + 0.75)",
            "//   z = σ(2.00·y − 1.25)",
            "//   n = tanh(0.50·x − 0.50·y + 0.75 + r·(1.50·h0 − 0.20))",
            "if 2.00·h0 − 1.00 > 0 {",
        ] {
            assert!(text.lines().any(|l| l == line), "no line {line:?} in\n{text}");
        }
    }
}
