//! Variant spec strings (`hanoi:7`, `stacking:1-4`, `hiking:3:random`, `cartpole`), parsed in one
//! place so every command reports a bad one the same way.

use std::fmt;

use super::{AnyEnv, CartPole, Hanoi, Hiking, Stacking};

/// The four environment families.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Family {
    Hanoi,
    Stacking,
    Hiking,
    CartPole,
}

impl Family {
    pub const ALL: [Family; 4] = [Family::Hanoi, Family::Stacking, Family::Hiking, Family::CartPole];

    /// The name used in spec strings.
    pub fn name(self) -> &'static str {
        match self {
            Family::Hanoi => "hanoi",
            Family::Stacking => "stacking",
            Family::Hiking => "hiking",
            Family::CartPole => "cartpole",
        }
    }

    /// What the variant number counts, e.g. "discs"; `None` for a family without variants.
    pub fn unit(self) -> Option<&'static str> {
        match self {
            Family::Hanoi => Some("discs"),
            Family::Stacking => Some("plates"),
            Family::Hiking => Some("stars"),
            Family::CartPole => None,
        }
    }

    /// Valid variant sizes (inclusive), SPEC §1.
    pub fn sizes(self) -> (usize, usize) {
        match self {
            Family::Hanoi => (1, Hanoi::MAX_DISCS),
            Family::Stacking => (1, Stacking::MAX_PLATES),
            Family::Hiking => (1, Hiking::MAX_STARS),
            Family::CartPole => (0, 0),
        }
    }

    /// Training variants of the paper (SPEC §1): 1–4 for the grid worlds.
    pub fn train_sizes(self) -> (usize, usize) {
        match self {
            Family::CartPole => (0, 0),
            _ => (1, 4),
        }
    }

    /// Evaluation variants (SPEC §4): Hanoi 1–7, Stacking 1–8, Hiking 1–8.
    pub fn eval_sizes(self) -> (usize, usize) {
        match self {
            Family::Hanoi => (1, 7),
            Family::Stacking | Family::Hiking => (1, 8),
            Family::CartPole => (0, 0),
        }
    }

    /// Whether plates or stars can be placed from the episode seed.
    pub fn has_layouts(self) -> bool {
        matches!(self, Family::Stacking | Family::Hiking)
    }

    fn from_name(name: &str) -> Option<Family> {
        Family::ALL.into_iter().find(|f| f.name() == name)
    }

    /// "hanoi:N (1 to 12 discs)" — used in error messages and `metaprl envs`.
    pub fn usage(self) -> String {
        match self.unit() {
            Some(unit) => {
                let (lo, hi) = self.sizes();
                let layout = if self.has_layouts() { "[:random]" } else { "" };
                format!("{}:N{layout} ({lo} to {hi} {unit})", self.name())
            }
            None => self.name().to_string(),
        }
    }
}

/// Where plates (Stacking) or stars (Hiking) are placed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Layout {
    /// The first N cells of one fixed ordering, so layouts nest (SPEC §1.2, §1.3).
    #[default]
    Fixed,
    /// Drawn from the episode seed.
    Random,
}

/// One environment variant.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct EnvSpec {
    pub family: Family,
    /// Number of discs / plates / stars (0 for CartPole).
    pub size: usize,
    pub layout: Layout,
}

/// A spec string that names no valid variant; the message lists what is valid.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SpecError {
    #[error("unknown environment '{0}'; valid: {valid}", valid = valid_list())]
    UnknownFamily(String),
    #[error("{family} needs a number of {unit}, e.g. {family}:3 ({lo} to {hi} {unit})")]
    MissingSize {
        family: &'static str,
        unit: &'static str,
        lo: usize,
        hi: usize,
    },
    #[error("'{text}' is not a number of {unit} for {family} ({lo} to {hi} {unit})")]
    BadNumber {
        family: &'static str,
        unit: &'static str,
        text: String,
        lo: usize,
        hi: usize,
    },
    #[error("{family} has {lo} to {hi} {unit} (got {got})")]
    OutOfRange {
        family: &'static str,
        unit: &'static str,
        lo: usize,
        hi: usize,
        got: usize,
    },
    #[error("empty range '{0}': the first number must not exceed the second")]
    EmptyRange(String),
    #[error("cartpole has no variants: write just 'cartpole'")]
    CartPoleVariant,
    #[error("unknown layout '{layout}' for {family}: valid are 'fixed' and 'random'")]
    BadLayout { family: &'static str, layout: String },
    #[error("{0} has no layouts: only stacking and hiking take ':random'")]
    NoLayouts(&'static str),
    #[error("empty environment spec; valid: {valid}", valid = valid_list())]
    Empty,
    #[error("'{text}' names {count} variants where one is needed, e.g. '{first}'")]
    NotSingle { text: String, count: usize, first: String },
}

fn valid_list() -> String {
    Family::ALL.iter().map(|f| f.usage()).collect::<Vec<_>>().join(", ")
}

impl EnvSpec {
    /// Parse a spec naming exactly one variant (`hanoi:7`, `stacking:3:random`, `cartpole`).
    pub fn parse(text: &str) -> Result<EnvSpec, SpecError> {
        let specs = parse_variants(text)?;
        match specs.as_slice() {
            [one] => Ok(*one),
            _ => Err(SpecError::NotSingle {
                text: text.to_string(),
                count: specs.len(),
                first: specs[0].to_string(),
            }),
        }
    }

    /// The observation length of this variant's environment.
    pub fn make_obs_dim(&self) -> usize {
        use super::Env;
        self.make().obs_dim()
    }

    /// A fresh environment for this variant (call `reset` before stepping).
    pub fn make(&self) -> AnyEnv {
        match self.family {
            Family::Hanoi => AnyEnv::Hanoi(Hanoi::new(self.size)),
            Family::Stacking => AnyEnv::Stacking(Stacking::new(self.size, self.layout)),
            Family::Hiking => AnyEnv::Hiking(Hiking::new(self.size, self.layout)),
            Family::CartPole => AnyEnv::CartPole(CartPole::new()),
        }
    }
}

impl fmt::Display for EnvSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.family, self.layout) {
            (Family::CartPole, _) => write!(f, "cartpole"),
            (family, Layout::Fixed) => write!(f, "{}:{}", family.name(), self.size),
            (family, Layout::Random) => write!(f, "{}:{}:random", family.name(), self.size),
        }
    }
}

/// Parse a spec naming one or more variants: `hanoi:1-7`, `stacking:1,3,5`, `hiking:2-4:random`.
pub fn parse_variants(text: &str) -> Result<Vec<EnvSpec>, SpecError> {
    let text = text.trim();
    if text.is_empty() {
        return Err(SpecError::Empty);
    }
    let mut parts = text.split(':');
    let name = parts.next().unwrap_or_default().to_ascii_lowercase();
    let family = Family::from_name(&name).ok_or_else(|| SpecError::UnknownFamily(name.clone()))?;
    let sizes = parts.next();
    let layout = parts.next();
    if parts.next().is_some() {
        return Err(SpecError::UnknownFamily(text.to_string()));
    }
    let Some(unit) = family.unit() else {
        return match sizes {
            None => Ok(vec![EnvSpec {
                family,
                size: 0,
                layout: Layout::Fixed,
            }]),
            Some(_) => Err(SpecError::CartPoleVariant),
        };
    };
    let (lo, hi) = family.sizes();
    let fam = family.name();
    let layout = match layout {
        None | Some("fixed") => Layout::Fixed,
        Some("random") if family.has_layouts() => Layout::Random,
        Some("random") => return Err(SpecError::NoLayouts(fam)),
        Some(other) => {
            return Err(SpecError::BadLayout {
                family: fam,
                layout: other.to_string(),
            });
        }
    };
    let sizes = sizes.filter(|s| !s.is_empty()).ok_or(SpecError::MissingSize {
        family: fam,
        unit,
        lo,
        hi,
    })?;
    let number = |t: &str| -> Result<usize, SpecError> {
        let n: usize = t.trim().parse().map_err(|_| SpecError::BadNumber {
            family: fam,
            unit,
            text: t.to_string(),
            lo,
            hi,
        })?;
        if n < lo || n > hi {
            return Err(SpecError::OutOfRange {
                family: fam,
                unit,
                lo,
                hi,
                got: n,
            });
        }
        Ok(n)
    };
    let mut out = Vec::new();
    for item in sizes.split(',') {
        let (a, b) = match item.split_once('-') {
            Some((a, b)) => (number(a)?, number(b)?),
            None => {
                let n = number(item)?;
                (n, n)
            }
        };
        if a > b {
            return Err(SpecError::EmptyRange(item.to_string()));
        }
        out.extend((a..=b).map(|size| EnvSpec { family, size, layout }));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        parse_variants(text).unwrap_err().to_string()
    }

    #[test]
    fn parses_single_ranges_lists_and_layouts() {
        let v = parse_variants("stacking:1-4").unwrap();
        assert_eq!(v.iter().map(|s| s.size).collect::<Vec<_>>(), [1, 2, 3, 4]);
        assert_eq!(parse_variants("hanoi:1,3,5-6").unwrap().len(), 4);
        let h = EnvSpec::parse("hiking:3:random").unwrap();
        assert_eq!((h.family, h.size, h.layout), (Family::Hiking, 3, Layout::Random));
        assert_eq!(h.to_string(), "hiking:3:random");
        assert_eq!(EnvSpec::parse("cartpole").unwrap().family, Family::CartPole);
        assert_eq!(EnvSpec::parse("Hanoi:7").unwrap().to_string(), "hanoi:7");
    }

    #[test]
    fn invalid_specs_name_the_valid_range() {
        assert_eq!(err("stacking:9"), "stacking has 1 to 8 plates (got 9)");
        assert_eq!(err("hanoi:0"), "hanoi has 1 to 12 discs (got 0)");
        assert!(err("maze:2").starts_with("unknown environment 'maze'; valid: hanoi:N (1 to 12 discs)"));
        assert!(err("hanoi").contains("hanoi needs a number of discs"));
        assert!(err("hanoi:x").contains("'x' is not a number of discs"));
        assert!(err("hanoi:5-3").contains("empty range"));
        assert!(err("cartpole:2").contains("no variants"));
        assert!(err("hanoi:3:random").contains("no layouts"));
        assert!(err("hiking:3:spiral").contains("unknown layout 'spiral'"));
        assert!(
            EnvSpec::parse("hanoi:1-3")
                .unwrap_err()
                .to_string()
                .contains("names 3 variants")
        );
        assert!(err("").contains("empty"));
    }
}
