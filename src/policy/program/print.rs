//! Printing an extracted program as readable code, and exporting it as a standalone Rust or
//! Python function whose greedy action equals the policy's.
//!
//! The text is rendered from the program's [IR](super::ir) with every weight exact (the shortest
//! decimal that reads back as the same f32), in the reading the program plays: crisp (an if /
//! else-if chain, the first condition that holds picks its leaf) or soft (every leaf weighted by
//! the chain, the action the argmax of the mixture). [`parse`](super::parse) reads it back into
//! the same program, so the text is the program that plays (`metaprl eval --as-printed`). The
//! exports compute the same reading on the same weights.

use std::fmt::Write;

use anyhow::Result;

use super::ir::{Affine, Conditions, Gate, Program, Reading};
use super::{CellKind, InputClip, ProgramActor};
use crate::policy::Actor;

/// Output formats of `metaprl program`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    Text,
    Rust,
    Python,
}

/// A magnitude as the shortest decimal that reads back as the same f32 (Rust's float
/// formatting), in exponent notation outside 10⁻⁴ … 10⁷: 3.1, 0.083333336, 1.5e-7.
pub fn num(x: f32) -> String {
    let a = x.abs();
    if a == 0.0 || !a.is_finite() || (1e-4..1e7).contains(&a) {
        format!("{a}")
    } else {
        format!("{a:e}")
    }
}

/// A signed value as [`num`] writes it, with a leading minus sign (−) when negative.
pub fn signed(x: f32) -> String {
    if x < 0.0 { format!("−{}", num(x)) } else { num(x) }
}

/// A sum of terms as the text writes it: `3.1·top_A − 2.9·top_C + 0.2`, `0` when empty.
#[derive(Default)]
struct Sum(String);

impl Sum {
    fn sign(&mut self, negative: bool) {
        match (self.0.is_empty(), negative) {
            (true, true) => self.0.push('−'),
            (true, false) => {}
            (false, true) => self.0.push_str(" − "),
            (false, false) => self.0.push_str(" + "),
        }
    }
    /// `w·name` (a constant without a name); nothing when w is 0.
    fn term(&mut self, w: f32, name: Option<&str>) -> &mut Self {
        if w != 0.0 {
            self.sign(w < 0.0);
            self.0 += &num(w);
            if let Some(name) = name {
                let _ = write!(self.0, "·{name}");
            }
        }
        self
    }
    fn affine(&mut self, a: &Affine, names: &[String]) -> &mut Self {
        for (&w, name) in a.w.iter().zip(names) {
            self.term(w, Some(name));
        }
        self.term(a.b, None)
    }
    /// `+ text` for a parenthesised or product part.
    fn part(&mut self, text: &str) -> &mut Self {
        self.sign(false);
        self.0 += text;
        self
    }
    fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
    fn text(&self) -> String {
        if self.0.is_empty() { "0".into() } else { self.0.clone() }
    }
}

/// The name of GRU unit i's state.
pub fn state_name(i: usize) -> String {
    format!("h{i}")
}

/// The r or z gate's argument: `input + w_h·hᵢ`, or `input + (w_h·hᵢ + b_h)` when the
/// recurrent part has a bias of its own.
fn gate_rz(g: &Gate, h: &str, names: &[String]) -> String {
    let mut s = Sum::default();
    s.affine(&g.input, names);
    if g.b_h == 0.0 {
        s.term(g.w_h, Some(h));
    } else {
        let rec = Sum::default().term(g.w_h, Some(h)).term(g.b_h, None).text();
        s.part(&format!("({rec})"));
    }
    s.text()
}

/// The n gate's argument: `input + r·(w_h·hᵢ + b_h)` (the reset gate scales the recurrent part).
fn gate_n(g: &Gate, h: &str, names: &[String]) -> String {
    let mut s = Sum::default();
    s.affine(&g.input, names);
    let mut rec = Sum::default();
    rec.term(g.w_h, Some(h)).term(g.b_h, None);
    if !rec.is_empty() {
        s.part(&format!("r·({})", rec.text()));
    }
    s.text()
}

/// Condition i's expression: `w·s + b` (linear), `a·hᵢ + b` (GRU).
fn condition(p: &Program, i: usize, names: &[String]) -> String {
    match &p.conditions {
        Conditions::Linear(c) => Sum::default().affine(&c[i], names).text(),
        Conditions::Gru(u) => Sum::default()
            .term(u[i].read_a, Some(&state_name(i)))
            .term(u[i].read_b, None)
            .text(),
    }
}

fn leaf_rows(out: &mut String, leaf: &[Affine], names: &[String], actions: &[&str], indent: &str) {
    for (row, action) in leaf.iter().zip(actions) {
        let _ = writeln!(out, "{indent}{action}: {},", Sum::default().affine(row, names).text());
    }
}

/// The header line: `program of depth 4: 3 GRU conditions, crisp reading, 28 terms`.
pub fn header(p: &Program) -> String {
    let k = p.conditions.len();
    let cells = match p.conditions.kind() {
        CellKind::Linear => "linear",
        CellKind::Gru => "GRU",
    };
    let size = p.size();
    format!(
        "program of depth {}: {k} {cells} condition{}, {} reading, {size} term{}",
        p.depth(),
        if k == 1 { "" } else { "s" },
        p.reading.name(),
        if size == 1 { "" } else { "s" }
    )
}

/// The soft chain's weight of leaf i of a chain of k conditions: `(1 − B0)·(1 − B1)·B2`.
pub fn branch_weight(i: usize, k: usize) -> String {
    let mut factors: Vec<String> = (0..i.min(k)).map(|j| format!("(1 − B{j})")).collect();
    if i < k {
        factors.push(format!("B{i}"));
    }
    if factors.is_empty() {
        "1".into()
    } else {
        factors.join("·")
    }
}

/// The soft reading's action rule: `action = argmax over actions of w0·C0 + w1·C1 + w2·C2`.
pub fn soft_action_line(k: usize) -> String {
    let mix: Vec<String> = (0..=k)
        .map(|i| if k == 0 { format!("C{i}") } else { format!("w{i}·C{i}") })
        .collect();
    format!("action = argmax over actions of {}", mix.join(" + "))
}

/// The program as readable code over the feature and action names, every weight exact: what
/// [`parse::program`](super::parse::program) reads back into `p` (with
/// [`Program::with_printed_clip`]).
pub fn render(p: &Program, names: &[String], actions: &[&str]) -> String {
    let k = p.conditions.len();
    let mut out = header(p) + "\n";
    out += match p.reading {
        Reading::Crisp => {
            "// a condition holds when its expression is positive (B = σ(expression) > 0.5, in f32);\n\
             // the first that holds picks its leaf, the leaf acts by argmax (ties: the first action).\n"
        }
        Reading::Soft => {
            "// soft reading: every leaf Cᵢ acts, weighted by wᵢ = Bᵢ·Π_{j<i}(1 − Bⱼ) (the last leaf\n\
             // by Π_j(1 − Bⱼ)); the action is the argmax of the weighted sum of the leaves' scores\n\
             // (ties: the first action).\n"
        }
    };
    if let Some(InputClip { lo, hi }) = &p.clip {
        let reads = p.reads();
        if reads.contains(&true) {
            out += "// the program reads each feature clipped to the range seen in training:\nclip {\n";
            for i in (0..names.len()).filter(|&i| reads[i]) {
                let _ = writeln!(out, "    {} ∈ [{}, {}]", names[i], signed(lo[i]), signed(hi[i]));
            }
            out += "}\n";
        }
    }
    if let Conditions::Gru(units) = &p.conditions {
        out += "// one GRU unit per condition: its state hᵢ starts at 0, is carried across steps and\n\
                // episodes, and is updated from the observation before the tests:\n";
        for (i, u) in units.iter().enumerate() {
            let h = state_name(i);
            let _ = writeln!(out, "update {h} {{");
            let _ = writeln!(out, "    r = σ({})", gate_rz(&u.gates[0], &h, names));
            let _ = writeln!(out, "    z = σ({})", gate_rz(&u.gates[1], &h, names));
            let _ = writeln!(out, "    n = tanh({})", gate_n(&u.gates[2], &h, names));
            let _ = writeln!(out, "    {h} ← (1 − z)·n + z·{h}\n}}");
        }
    }
    match p.reading {
        Reading::Crisp if k == 0 => {
            out += "argmax {\n";
            leaf_rows(&mut out, &p.leaves[0], names, actions, "    ");
            out += "}\n";
        }
        Reading::Crisp => {
            for i in 0..k {
                let kw = if i == 0 { "if" } else { "} else if" };
                let _ = writeln!(out, "{kw} {} > 0 {{\n    argmax {{", condition(p, i, names));
                leaf_rows(&mut out, &p.leaves[i], names, actions, "        ");
                out += "    }\n";
            }
            out += "} else {\n    argmax {\n";
            leaf_rows(&mut out, &p.leaves[k], names, actions, "        ");
            out += "    }\n}\n";
        }
        Reading::Soft => {
            for i in 0..k {
                let _ = writeln!(out, "B{i} = σ({})", condition(p, i, names));
            }
            for (i, leaf) in p.leaves.iter().enumerate() {
                let _ = writeln!(out, "C{i} {{");
                leaf_rows(&mut out, leaf, names, actions, "    ");
                out += "}\n";
            }
            if k > 0 {
                for i in 0..=k {
                    let _ = writeln!(out, "w{i} = {}", branch_weight(i, k));
                }
            }
            out += &soft_action_line(k);
            out += "\n";
        }
    }
    out
}

/// The program as readable code (see [`render`]). A search graph prints its architecture
/// distribution and its most likely program.
pub fn text(p: &ProgramActor, names: &[String], actions: &[&str]) -> Result<String> {
    if p.shape.depths.len() > 1 {
        let v: Vec<String> = p
            .shape
            .depths
            .iter()
            .zip(p.depth_distribution())
            .map(|(d, v)| format!("depth {d}: {v:.3}"))
            .collect();
        let mut out = format!("// search graph, architecture distribution v = [{}]\n", v.join(", "));
        let _ = writeln!(out, "// its most likely program (depth {}):", p.best_depth());
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
        return Ok(out + &text(&p.extract(None, &mut rng)?, names, actions)?);
    }
    Ok(render(&Program::from_actor(p)?, names, actions))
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
    }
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

fn list(xs: &[f32]) -> String {
    xs.iter().map(|x| format!("{x:e}")).collect::<Vec<_>>().join(", ")
}

fn reading_of(p: &ProgramActor) -> Reading {
    if p.is_crisp() { Reading::Crisp } else { Reading::Soft }
}

/// A standalone Rust function `act(obs, h) -> usize` (no metaprl dependency).
pub fn rust(p: &ProgramActor, env_name: &str) -> Result<String> {
    let v = values_of(p);
    let gru = p.shape.cells == CellKind::Gru;
    let mut s = format!(
        "/// Greedy action of a metaprl program for {env_name} ({reading} reading): `obs` has {d}\n\
         /// features, `h` is the GRU state ({state} values; start at 0, keep across steps and episodes of one task).\n\
         pub fn act(obs: &[f32], h: &mut [f32]) -> usize {{\n\
         \x20   const D: usize = {d};\n    const A: usize = {a};\n    const K: usize = {k};\n",
        d = v.d,
        a = v.a,
        k = v.k,
        reading = reading_of(p).name(),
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
    if p.is_crisp() {
        s += "        // The crisp reading: a condition holds or not, the first that holds acts alone.\n";
        s += "        cond[i] = if cond[i] > 0.5 { 1.0 } else { 0.0 };\n";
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
        "import math\n\n\ndef act(obs, h):\n    \"\"\"Greedy action of a metaprl program for {env_name} ({} reading): obs has {} features, h\n    is the GRU state (a list of {} floats, start at 0, keep across steps and episodes of one task).\"\"\"\n",
        reading_of(p).name(),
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
    if p.is_crisp() {
        s += "        # The crisp reading: a condition holds or not, the first that holds acts alone.\n";
        s += "        cond[i] = 1.0 if cond[i] > 0.5 else 0.0\n";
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
    use rand::{Rng, SeedableRng};

    #[test]
    fn sums_print_every_nonzero_weight_with_its_sign() {
        let names: Vec<String> = ["top_A", "top_B", "top_C"].map(String::from).to_vec();
        let a = |w: [f32; 3], b: f32| Sum::default().affine(&Affine { w: w.to_vec(), b }, &names).text();
        assert_eq!(a([3.1, 0.001, -2.9], 0.2), "3.1·top_A + 0.001·top_B − 2.9·top_C + 0.2");
        assert_eq!(a([-1.0, 0.0, 0.0], 0.0), "−1·top_A");
        assert_eq!(a([0.0, 0.0, 0.0], -0.5), "−0.5");
        assert_eq!(a([0.0; 3], 0.0), "0");
    }

    /// Every printed number reads back as the same f32 (the shortest such decimal).
    #[test]
    fn numbers_print_as_the_shortest_decimal_that_reads_back() {
        assert_eq!(num(0.1), "0.1");
        assert_eq!(num(-384.0), "384");
        assert_eq!(num(1.5e-7), "1.5e-7");
        assert_eq!(num(2.5e9), "2.5e9");
        assert_eq!(num(1.0 / 12.0), "0.083333336");
        assert_eq!(signed(-0.25), "−0.25");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for _ in 0..100_000 {
            let x = f32::from_bits(rng.random::<u32>() & 0x7fff_ffff);
            if x.is_finite() {
                let back: f32 = num(x).parse().unwrap();
                assert_eq!(back.to_bits(), x.to_bits(), "{x:e} printed {}", num(x));
            }
        }
    }

    /// One GRU condition over two features: a recurrent bias of the r or z gate prints in the
    /// parenthesised recurrent part, n's recurrent part is scaled by r.
    #[test]
    fn gru_gates_print_their_input_and_recurrent_parts() {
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
            ("cond.gru.b_hh", vec![0.0, -0.25, -0.2]),
            ("cond.read.a", vec![2.0]),
            ("cond.read.b", vec![-1.0]),
            ("then.weight", vec![0.0; 4]),
            ("then.bias", vec![1.0, 0.0]),
            ("else.weight", vec![0.0; 4]),
            ("else.bias", vec![0.0, 1.0]),
        ];
        let mut p = program_from_values(shape, 2, 2, &values).unwrap();
        let names = ["x".to_string(), "y".to_string()];
        p.set_crisp(true);
        let crisp = text(&p, &names, &["left", "right"]).unwrap();
        for line in [
            "program of depth 2: 1 GRU condition, crisp reading, 7 terms",
            "    r = σ(1·x + 0.25 − 0.5·h0)",
            "    z = σ(2·y − 1 + (−0.25))",
            "    n = tanh(0.5·x − 0.5·y + 0.75 + r·(1.5·h0 − 0.2))",
            "    h0 ← (1 − z)·n + z·h0",
            "if 2·h0 − 1 > 0 {",
            "        left: 1,",
            "        right: 0,",
        ] {
            assert!(crisp.lines().any(|l| l == line), "no line {line:?} in\n{crisp}");
        }
        p.set_crisp(false);
        let soft = text(&p, &names, &["left", "right"]).unwrap();
        for line in [
            "program of depth 2: 1 GRU condition, soft reading, 7 terms",
            "B0 = σ(2·h0 − 1)",
            "C1 {",
            "w0 = B0",
            "w1 = (1 − B0)",
            "action = argmax over actions of w0·C0 + w1·C1",
        ] {
            assert!(soft.lines().any(|l| l == line), "no line {line:?} in\n{soft}");
        }
    }

    #[test]
    fn branch_weights_follow_the_chain() {
        assert_eq!(branch_weight(0, 3), "B0");
        assert_eq!(branch_weight(2, 3), "(1 − B0)·(1 − B1)·B2");
        assert_eq!(branch_weight(3, 3), "(1 − B0)·(1 − B1)·(1 − B2)");
        assert_eq!(branch_weight(0, 0), "1");
    }
}
