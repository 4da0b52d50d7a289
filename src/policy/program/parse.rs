//! Reading a printed program back: the text [`print::render`](super::print::render) writes,
//! parsed into the [IR](super::ir) it was written from, every weight the same f32 (the text
//! prints each as the shortest decimal that reads back as it). `metaprl eval --as-printed` plays
//! what this returns, so the text is the program that plays.
//!
//! Comments (`//` to the end of a line) and blank lines are ignored; everything else must be as
//! the printer writes it, and an error names the line that is not.

use anyhow::{Context, Result, anyhow, bail, ensure};

use super::InputClip;
use super::ir::{Affine, Conditions, Gate, GruUnit, Program, Reading};
use super::print::{branch_weight, soft_action_line, state_name};

/// Parse a printed program over the environment's feature and action names.
pub fn program(text: &str, names: &[String], actions: &[&str]) -> Result<Program> {
    let mut lines = Lines::new(text);
    let (k, cells, reading, size) = header(&mut lines)?;
    let d = names.len();
    let clip = clip(&mut lines, names)?;
    let mut gru = Vec::new();
    if cells == "GRU" {
        for i in 0..k {
            gru.push(unit(&mut lines, i, names)?);
        }
    }
    // A condition's expression: over the features (linear), over its unit's state (GRU).
    let cond_text = |text: &str, i: usize, line: usize| -> Result<Affine> {
        let state = [state_name(i)];
        let over: &[String] = if cells == "GRU" { &state } else { names };
        affine(&items(text).with_context(|| at(line))?, over).with_context(|| at(line))
    };
    let mut conds = Vec::new();
    let mut leaves = Vec::new();
    match reading {
        Reading::Crisp if k == 0 => {
            lines.expect("argmax {")?;
            leaves.push(rows(&mut lines, names, actions)?);
            lines.expect("}")?;
        }
        Reading::Crisp => {
            for i in 0..k {
                let (n, line) = lines.next("a condition")?;
                let kw = if i == 0 { "if " } else { "} else if " };
                let expr = line
                    .strip_prefix(kw)
                    .and_then(|l| l.strip_suffix(" > 0 {"))
                    .ok_or_else(|| anyhow!("{}: expected `{kw}… > 0 {{`, found `{line}`", at(n)))?;
                conds.push(cond_text(expr, i, n)?);
                lines.expect("argmax {")?;
                leaves.push(rows(&mut lines, names, actions)?);
                lines.expect("}")?;
            }
            lines.expect("} else {")?;
            lines.expect("argmax {")?;
            leaves.push(rows(&mut lines, names, actions)?);
            lines.expect("}")?;
            lines.expect("}")?;
        }
        Reading::Soft => {
            for i in 0..k {
                let (n, line) = lines.next("a condition")?;
                let head = format!("B{i} = σ(");
                let expr = line
                    .strip_prefix(head.as_str())
                    .and_then(|l| l.strip_suffix(')'))
                    .ok_or_else(|| anyhow!("{}: expected `{head}…)`, found `{line}`", at(n)))?;
                conds.push(cond_text(expr, i, n)?);
            }
            for i in 0..=k {
                lines.expect(&format!("C{i} {{"))?;
                leaves.push(rows(&mut lines, names, actions)?);
                lines.expect("}")?;
            }
            if k > 0 {
                for i in 0..=k {
                    lines.expect(&format!("w{i} = {}", branch_weight(i, k)))?;
                }
            }
            lines.expect(&soft_action_line(k))?;
        }
    }
    if let Some((n, line)) = lines.peek() {
        bail!("{}: unexpected `{line}` after the end of the program", at(n));
    }
    let conditions = if cells == "GRU" {
        for (u, c) in gru.iter_mut().zip(&conds) {
            (u.read_a, u.read_b) = (c.w[0], c.b);
        }
        Conditions::Gru(gru)
    } else {
        Conditions::Linear(conds)
    };
    let clip = clip.map(|(lo, hi)| InputClip { lo, hi });
    let p = Program {
        conditions,
        leaves,
        reading,
        clip,
    };
    ensure!(
        p.obs_dim() == d || p.leaves.is_empty(),
        "the program reads {} features, not {d}",
        p.obs_dim()
    );
    ensure!(
        p.size() == size,
        "the header says {size} terms, the program holds {}",
        p.size()
    );
    Ok(p)
}

fn at(line: usize) -> String {
    format!("line {line}")
}

/// The program's code lines (comments and blank lines left out), with their line numbers.
struct Lines<'a> {
    lines: Vec<(usize, &'a str)>,
    at: usize,
}

impl<'a> Lines<'a> {
    fn new(text: &'a str) -> Self {
        let lines = text
            .lines()
            .enumerate()
            .map(|(n, l)| (n + 1, l.split("//").next().unwrap_or_default().trim()))
            .filter(|(_, l)| !l.is_empty())
            .collect();
        Self { lines, at: 0 }
    }
    fn peek(&self) -> Option<(usize, &'a str)> {
        self.lines.get(self.at).copied()
    }
    fn next(&mut self, what: &str) -> Result<(usize, &'a str)> {
        let line = self
            .peek()
            .ok_or_else(|| anyhow!("the text ends where {what} was expected"))?;
        self.at += 1;
        Ok(line)
    }
    /// The next line is `want` (a minus sign may be written - or −).
    fn expect(&mut self, want: &str) -> Result<()> {
        let (n, line) = self.next(&format!("`{want}`"))?;
        ensure!(
            line.replace('-', "−") == want,
            "{}: expected `{want}`, found `{line}`",
            at(n)
        );
        Ok(())
    }
}

/// `program of depth 4: 3 GRU conditions, crisp reading, 28 terms` → (3, "GRU", crisp, 28).
fn header(lines: &mut Lines) -> Result<(usize, &'static str, Reading, usize)> {
    let (n, line) = lines.next("the header `program of depth …`")?;
    let bad = || {
        anyhow!(
            "{}: expected `program of depth D: K linear|GRU conditions, crisp|soft reading, S terms`, found `{line}`",
            at(n)
        )
    };
    let rest = line.strip_prefix("program of depth ").ok_or_else(bad)?;
    let (depth, rest) = rest.split_once(": ").ok_or_else(bad)?;
    let parts: Vec<&str> = rest.split(", ").collect();
    let [conds, reading, size] = parts[..] else {
        return Err(bad());
    };
    let words = |s: &'_ str| s.split(' ').map(str::to_string).collect::<Vec<_>>();
    let (c, r, s) = (words(conds), words(reading), words(size));
    let number = |w: &str| w.parse::<usize>().map_err(|_| bad());
    let shaped = c.len() == 3 && c[2].starts_with("condition") && r.len() == 2 && r[1] == "reading";
    if !(shaped && s.len() == 2 && s[1].starts_with("term")) {
        return Err(bad());
    }
    let k = number(&c[0])?;
    ensure!(
        k < super::MAX_PROGRAM_DEPTH,
        "{}: at most {} conditions",
        at(n),
        super::MAX_PROGRAM_DEPTH - 1
    );
    ensure!(
        number(depth)? == k + 1,
        "{}: a program of depth {depth} has {} conditions, not {k}",
        at(n),
        number(depth)?.saturating_sub(1)
    );
    let cells = match c[1].as_str() {
        "linear" => "linear",
        "GRU" => "GRU",
        other => bail!("{}: conditions are linear or GRU, not {other}", at(n)),
    };
    let reading = match r[0].as_str() {
        "crisp" => Reading::Crisp,
        "soft" => Reading::Soft,
        other => bail!("{}: the reading is crisp or soft, not {other}", at(n)),
    };
    Ok((k, cells, reading, number(&s[0])?))
}

/// An optional `clip { name ∈ [lo, hi] … }` block; the features it leaves out are not clipped.
fn clip(lines: &mut Lines, names: &[String]) -> Result<Option<(Vec<f32>, Vec<f32>)>> {
    if lines.peek().map(|(_, l)| l) != Some("clip {") {
        return Ok(None);
    }
    lines.next("clip {")?;
    let (mut lo, mut hi) = (vec![f32::NEG_INFINITY; names.len()], vec![f32::INFINITY; names.len()]);
    loop {
        let (n, line) = lines.next("`}` closing the clip block")?;
        if line == "}" {
            return Ok(Some((lo, hi)));
        }
        let bad = || anyhow!("{}: expected `feature ∈ [lo, hi]`, found `{line}`", at(n));
        let (name, range) = line.split_once(" ∈ [").ok_or_else(bad)?;
        let (l, h) = range
            .strip_suffix(']')
            .and_then(|r| r.split_once(", "))
            .ok_or_else(bad)?;
        let i = feature(name, names).with_context(|| at(n))?;
        ensure!(lo[i] == f32::NEG_INFINITY, "{}: {name} is clipped twice", at(n));
        (lo[i], hi[i]) = (signed(l).with_context(|| at(n))?, signed(h).with_context(|| at(n))?);
    }
}

fn feature(name: &str, names: &[String]) -> Result<usize> {
    names
        .iter()
        .position(|n| n == name)
        .ok_or_else(|| anyhow!("{name} is not a feature of this environment"))
}

/// A number with an optional minus sign (− or -).
fn signed(text: &str) -> Result<f32> {
    let (neg, rest) = match text.strip_prefix('−').or_else(|| text.strip_prefix('-')) {
        Some(rest) => (true, rest),
        None => (false, text),
    };
    let x: f32 = rest.parse().map_err(|_| anyhow!("`{text}` is not a number"))?;
    Ok(if neg { -x } else { x })
}

/// `update hᵢ { r = σ(…) z = σ(…) n = tanh(…) hᵢ ← (1 − z)·n + z·hᵢ }`.
fn unit(lines: &mut Lines, i: usize, names: &[String]) -> Result<GruUnit> {
    let h = state_name(i);
    lines.expect(&format!("update {h} {{"))?;
    let mut gate = |head: &str, tail: char, n_gate: bool| -> Result<Gate> {
        let (n, line) = lines.next(head)?;
        let expr = line
            .strip_prefix(head)
            .and_then(|l| l.strip_suffix(tail))
            .ok_or_else(|| anyhow!("{}: expected `{head}…{tail}`, found `{line}`", at(n)))?;
        gate_of(&items(expr).with_context(|| at(n))?, names, &h, n_gate).with_context(|| at(n))
    };
    let gates = [
        gate("r = σ(", ')', false)?,
        gate("z = σ(", ')', false)?,
        gate("n = tanh(", ')', true)?,
    ];
    lines.expect(&format!("{h} ← (1 − z)·n + z·{h}"))?;
    lines.expect("}")?;
    Ok(GruUnit {
        gates,
        read_a: 0.0,
        read_b: 0.0,
    })
}

/// A gate's items: terms over the features and a constant (its input part), and its recurrent
/// part: `w·h` or `(w·h + b)` for r and z, `r·(w·h + b)` for n.
fn gate_of(items: &[Item], names: &[String], h: &str, n_gate: bool) -> Result<Gate> {
    let mut input = Vec::new();
    let mut rec: Option<(f32, f32)> = None;
    let state = [h.to_string()];
    for item in items {
        let part = match item {
            Item::Term(w, name) if name == h && !n_gate => Some((*w, 0.0)),
            Item::Group(inner) if !n_gate => Some(over_state(inner, &state)?),
            Item::Product(r, inner) if r == "r" && n_gate => Some(over_state(inner, &state)?),
            other => {
                input.push(other.clone());
                None
            }
        };
        if let Some(part) = part {
            ensure!(rec.is_none(), "two recurrent parts");
            rec = Some(part);
        }
    }
    let (w_h, b_h) = rec.unwrap_or((0.0, 0.0));
    Ok(Gate {
        input: affine(&input, names)?,
        w_h,
        b_h,
    })
}

fn over_state(items: &[Item], state: &[String; 1]) -> Result<(f32, f32)> {
    let a = affine(items, state)?;
    Ok((a.w[0], a.b))
}

/// `A` rows `action: expression,` in the actions' order.
fn rows(lines: &mut Lines, names: &[String], actions: &[&str]) -> Result<Vec<Affine>> {
    actions
        .iter()
        .map(|action| {
            let (n, line) = lines.next(&format!("the score of {action}"))?;
            let head = format!("{action}: ");
            let expr = line
                .strip_prefix(head.as_str())
                .and_then(|l| l.strip_suffix(','))
                .ok_or_else(|| anyhow!("{}: expected `{head}…,`, found `{line}`", at(n)))?;
            affine(&items(expr).with_context(|| at(n))?, names).with_context(|| at(n))
        })
        .collect()
}

/// One item of a printed sum, its sign applied.
#[derive(Clone, Debug, PartialEq)]
enum Item {
    /// `w·name`.
    Term(f32, String),
    Const(f32),
    /// `(…)`.
    Group(Vec<Item>),
    /// `name·(…)`, the reset gate times n's recurrent part.
    Product(String, Vec<Item>),
}

/// `w·s + b` from the items: terms over `names` and at most one constant.
fn affine(items: &[Item], names: &[String]) -> Result<Affine> {
    let mut a = Affine::zero(names.len());
    let (mut seen, mut bias) = (vec![false; names.len()], false);
    for item in items {
        match item {
            Item::Term(w, name) => {
                let i = feature(name, names)?;
                ensure!(!seen[i], "{name} appears twice");
                (a.w[i], seen[i]) = (*w, true);
            }
            Item::Const(b) => {
                ensure!(!bias, "two constants");
                (a.b, bias) = (*b, true);
            }
            Item::Group(_) | Item::Product(..) => bail!("a parenthesised part where none belongs"),
        }
    }
    Ok(a)
}

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Num(f32),
    Name(String),
    Plus,
    Minus,
    Dot,
    Open,
    Close,
}

fn tokens(text: &str) -> Result<Vec<Tok>> {
    let chars: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let start = i;
        i += 1;
        match c {
            ' ' => {}
            '+' => out.push(Tok::Plus),
            '−' | '-' => out.push(Tok::Minus),
            '·' => out.push(Tok::Dot),
            '(' => out.push(Tok::Open),
            ')' => out.push(Tok::Close),
            c if c.is_ascii_digit() || c == '.' => {
                while i < chars.len() && (chars[i].is_ascii_digit() || chars[i] == '.') {
                    i += 1;
                }
                // An exponent: e7, e-7.
                if i < chars.len() && chars[i] == 'e' {
                    i += 1;
                    if i < chars.len() && (chars[i] == '-' || chars[i] == '+') {
                        i += 1;
                    }
                    while i < chars.len() && chars[i].is_ascii_digit() {
                        i += 1;
                    }
                }
                let s: String = chars[start..i].iter().collect();
                out.push(Tok::Num(s.parse().map_err(|_| anyhow!("`{s}` is not a number"))?));
            }
            c if c.is_alphabetic() || c == '_' => {
                while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                    i += 1;
                }
                let s: String = chars[start..i].iter().collect();
                out.push(match s.as_str() {
                    "inf" => Tok::Num(f32::INFINITY),
                    "NaN" => Tok::Num(f32::NAN),
                    _ => Tok::Name(s),
                });
            }
            other => bail!("unexpected `{other}` in `{text}`"),
        }
    }
    Ok(out)
}

/// The items of a printed sum (`0` is the empty sum's constant).
fn items(text: &str) -> Result<Vec<Item>> {
    let toks = tokens(text)?;
    let mut pos = 0;
    let out = sum(&toks, &mut pos)?;
    ensure!(pos == toks.len(), "`{text}`: unexpected text after the sum");
    Ok(out)
}

fn sum(toks: &[Tok], pos: &mut usize) -> Result<Vec<Item>> {
    let mut negative = false;
    if toks.get(*pos) == Some(&Tok::Minus) {
        negative = true;
        *pos += 1;
    }
    let mut out = vec![item(toks, pos, negative)?];
    loop {
        negative = match toks.get(*pos) {
            Some(Tok::Plus) => false,
            Some(Tok::Minus) => true,
            _ => return Ok(out),
        };
        *pos += 1;
        out.push(item(toks, pos, negative)?);
    }
}

fn item(toks: &[Tok], pos: &mut usize, negative: bool) -> Result<Item> {
    let tok = toks.get(*pos).ok_or_else(|| anyhow!("a sum ends in an operator"))?;
    *pos += 1;
    let group = |pos: &mut usize| -> Result<Vec<Item>> {
        let inner = sum(toks, pos)?;
        ensure!(toks.get(*pos) == Some(&Tok::Close), "an unclosed parenthesis");
        *pos += 1;
        Ok(inner)
    };
    match tok {
        Tok::Num(x) => {
            let w = if negative { -x } else { *x };
            if toks.get(*pos) != Some(&Tok::Dot) {
                return Ok(Item::Const(w));
            }
            *pos += 1;
            match toks.get(*pos) {
                Some(Tok::Name(n)) => {
                    *pos += 1;
                    Ok(Item::Term(w, n.clone()))
                }
                _ => bail!("a weight without a feature after `·`"),
            }
        }
        Tok::Open if !negative => Ok(Item::Group(group(pos)?)),
        Tok::Name(n) if !negative && toks.get(*pos) == Some(&Tok::Dot) && toks.get(*pos + 1) == Some(&Tok::Open) => {
            *pos += 2;
            Ok(Item::Product(n.clone(), group(pos)?))
        }
        other => bail!("unexpected {other:?} in a sum"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sums_read_back_with_their_signs() {
        let names: Vec<String> = ["x", "y"].map(String::from).to_vec();
        let a = |t: &str| affine(&items(t).unwrap(), &names).unwrap();
        assert_eq!(
            a("3.1·x − 2.9·y + 0.2"),
            Affine {
                w: vec![3.1, -2.9],
                b: 0.2
            }
        );
        assert_eq!(
            a("−1·y"),
            Affine {
                w: vec![0.0, -1.0],
                b: 0.0
            }
        );
        assert_eq!(
            a("1.5e-7·x − 2e9"),
            Affine {
                w: vec![1.5e-7, 0.0],
                b: -2e9
            }
        );
        assert_eq!(a("0"), Affine::zero(2));
        for bad in ["3·z", "1·x + 2·x", "1 + 2", "1·x +", "(1·x)", "1·x 2"] {
            assert!(items(bad).and_then(|i| affine(&i, &names)).is_err(), "{bad}");
        }
    }

    #[test]
    fn gate_parts_read_back() {
        let names: Vec<String> = ["x"].map(String::from).to_vec();
        let g = |t: &str, n: bool| gate_of(&items(t).unwrap(), &names, "h0", n).unwrap();
        let r = g("1·x + 0.25 − 0.5·h0", false);
        assert_eq!((r.input.w[0], r.input.b, r.w_h, r.b_h), (1.0, 0.25, -0.5, 0.0));
        let z = g("2·x + (−0.25)", false);
        assert_eq!((z.input.w[0], z.w_h, z.b_h), (2.0, 0.0, -0.25));
        let n = g("5 + r·(−15·h0 + 1)", true);
        assert_eq!((n.input.b, n.w_h, n.b_h), (5.0, -15.0, 1.0));
        assert!(
            gate_of(&items("1·h0").unwrap(), &names, "h0", true).is_err(),
            "n reads h through r only"
        );
    }
}
