//! Variant spec strings (`hanoi:7`, `stacking:1-4`, `hiking:3:random`, `cartpole`), parsed in one
//! place so every command reports a bad one the same way.

use std::fmt;

use super::{AnyEnv, CartPole, Hanoi, Hiking, Mixture, Stacking};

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

    /// Evaluation variants (SPEC §4): Hanoi 1–7 in the paper, here 1–10 (the goal `any` makes
    /// 8–10 a fair test too), Stacking 1–8, Hiking 1–8.
    pub fn eval_sizes(self) -> (usize, usize) {
        match self {
            Family::Hanoi => (1, 10),
            Family::Stacking | Family::Hiking => (1, 8),
            Family::CartPole => (0, 0),
        }
    }

    /// The layouts (Stacking, Hiking) or goals (Hanoi) a variant of this family can name in the
    /// third part of its spec, the default first.
    pub fn options(self) -> &'static [&'static str] {
        match self {
            Family::Hanoi => &["any", "b"],
            Family::Stacking => &["route", "route-nested", "fixed", "random"],
            Family::Hiking => &["trail", "trail-nested", "fixed", "random"],
            Family::CartPole => &[],
        }
    }

    fn from_name(name: &str) -> Option<Family> {
        Family::ALL.into_iter().find(|f| f.name() == name)
    }

    /// "hanoi:N[:any|b] (1 to 12 discs)" — used in error messages and `metaprl envs`.
    pub fn usage(self) -> String {
        match self.unit() {
            Some(unit) => {
                let (lo, hi) = self.sizes();
                format!("{}:N[:{}] ({lo} to {hi} {unit})", self.name(), self.options().join("|"))
            }
            None => self.name().to_string(),
        }
    }
}

/// Where plates (Stacking) or stars (Hiking) are placed (SPEC §1.2, §1.3). Hanoi and CartPole
/// have one start state and always read [`Layout::Fixed`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Layout {
    /// Stacking's default: the k plates on a k-subset of the eight route cells, drawn from the
    /// episode seed, largest first along the route.
    Route,
    /// The plates on the first k route cells: variant k+1 extends variant k (the figure).
    RouteNested,
    /// Hiking's default: the m stars on an m-subset of the eight trail slots, from the seed.
    Trail,
    /// The stars on the first m trail slots (the figure).
    TrailNested,
    /// The first N cells of one fixed ordering, nested: the cells of plates / stars 5–8 never
    /// hold one in training, so generalisation from 1–4 is ill-posed (SPEC §1.2, §1.3); kept as
    /// the harder option.
    Fixed,
    /// Any cells, drawn from the episode seed.
    Random,
}

impl Layout {
    /// The family's default layout.
    pub fn default_for(family: Family) -> Layout {
        match family {
            Family::Stacking => Layout::Route,
            Family::Hiking => Layout::Trail,
            Family::Hanoi | Family::CartPole => Layout::Fixed,
        }
    }

    /// The name in spec strings.
    pub fn name(self) -> &'static str {
        match self {
            Layout::Route => "route",
            Layout::RouteNested => "route-nested",
            Layout::Trail => "trail",
            Layout::TrailNested => "trail-nested",
            Layout::Fixed => "fixed",
            Layout::Random => "random",
        }
    }

    /// Whether the layout is drawn from the episode seed.
    pub fn from_seed(self) -> bool {
        matches!(self, Layout::Route | Layout::Trail | Layout::Random)
    }

    /// The layout evaluation plays for the paper's figure (SPEC §4): the nested version of a
    /// subset layout; nested layouts are their own.
    pub fn nested(self) -> Layout {
        match self {
            Layout::Route => Layout::RouteNested,
            Layout::Trail => Layout::TrailNested,
            other => other,
        }
    }

    /// The seeded version of a nested layout (random subsets for evaluation, SPEC §4).
    pub fn subsets(self) -> Layout {
        match self {
            Layout::RouteNested => Layout::Route,
            Layout::TrailNested => Layout::Trail,
            other => other,
        }
    }
}

/// Hanoi's goal (SPEC §1.1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Goal {
    /// The whole tower on B or on C ("another pillar", the paper): the default.
    #[default]
    Any,
    /// The whole tower on B only.
    B,
}

/// One environment variant.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct EnvSpec {
    pub family: Family,
    /// Number of discs / plates / stars (0 for CartPole).
    pub size: usize,
    pub layout: Layout,
    /// Hanoi's goal ([`Goal::Any`] for every other family).
    pub goal: Goal,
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
    #[error("unknown {what} '{layout}' for {family}: valid are {valid}")]
    BadLayout {
        family: &'static str,
        what: &'static str,
        layout: String,
        valid: String,
    },
    #[error("hiking's {layout} layout has 1 to 8 stars (got {got}); 9 or 10 stars need ':fixed' or ':random'")]
    TrailTooSmall { layout: &'static str, got: usize },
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
            Family::Hanoi => AnyEnv::Hanoi(Hanoi::with_goal(self.size, self.goal)),
            Family::Stacking => AnyEnv::Stacking(Stacking::new(self.size, self.layout)),
            Family::Hiking => AnyEnv::Hiking(Hiking::new(self.size, self.layout)),
            Family::CartPole => AnyEnv::CartPole(CartPole::new()),
        }
    }
}

impl EnvSpec {
    /// The same variant with another layout.
    pub fn with_layout(self, layout: Layout) -> EnvSpec {
        EnvSpec { layout, ..self }
    }

    /// The name of the third part of the spec ("route", "b", …), `None` where it is the default.
    pub fn option(&self) -> Option<&'static str> {
        match self.family {
            Family::CartPole => None,
            Family::Hanoi => (self.goal == Goal::B).then_some("b"),
            family => (self.layout != Layout::default_for(family)).then(|| self.layout.name()),
        }
    }
}

/// The canonical spec string: the default layout or goal is left out (`stacking:5` is the route
/// layout), every other one named (`stacking:5:fixed`, `hanoi:7:b`).
impl fmt::Display for EnvSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.family, self.option()) {
            (Family::CartPole, _) => write!(f, "cartpole"),
            (family, None) => write!(f, "{}:{}", family.name(), self.size),
            (family, Some(opt)) => write!(f, "{}:{}:{opt}", family.name(), self.size),
        }
    }
}

/// The environment that trains on `specs`: the one variant's, or the [`Mixture`] of several (one
/// family's, as [`parse_variants`] returns them), each episode playing one.
pub fn make_training_env(specs: &[EnvSpec]) -> Result<AnyEnv, String> {
    match specs {
        [one] => Ok(one.make()),
        _ => Mixture::new(specs.iter().map(EnvSpec::make).collect()).map(AnyEnv::Mixture),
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
                goal: Goal::Any,
            }]),
            Some(_) => Err(SpecError::CartPoleVariant),
        };
    };
    let (lo, hi) = family.sizes();
    let fam = family.name();
    let (layout, goal) = parse_option(family, layout)?;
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
        if matches!(layout, Layout::Trail | Layout::TrailNested) && b > Hiking::TRAIL_SLOTS {
            return Err(SpecError::TrailTooSmall {
                layout: layout.name(),
                got: b,
            });
        }
        out.extend((a..=b).map(|size| EnvSpec {
            family,
            size,
            layout,
            goal,
        }));
    }
    Ok(out)
}

/// The third part of a spec: a layout (Stacking, Hiking) or a goal (Hanoi).
fn parse_option(family: Family, text: Option<&str>) -> Result<(Layout, Goal), SpecError> {
    let default = (Layout::default_for(family), Goal::Any);
    let Some(text) = text else { return Ok(default) };
    let text = text.trim().to_ascii_lowercase();
    let parsed = match (family, text.as_str()) {
        (Family::Hanoi, "any") => Some(default),
        (Family::Hanoi, "b") => Some((Layout::Fixed, Goal::B)),
        (Family::Stacking, "route") => Some((Layout::Route, Goal::Any)),
        (Family::Stacking, "route-nested") => Some((Layout::RouteNested, Goal::Any)),
        (Family::Hiking, "trail") => Some((Layout::Trail, Goal::Any)),
        (Family::Hiking, "trail-nested") => Some((Layout::TrailNested, Goal::Any)),
        (Family::Stacking | Family::Hiking, "fixed") => Some((Layout::Fixed, Goal::Any)),
        (Family::Stacking | Family::Hiking, "random") => Some((Layout::Random, Goal::Any)),
        _ => None,
    };
    parsed.ok_or_else(|| SpecError::BadLayout {
        family: family.name(),
        what: if family == Family::Hanoi { "goal" } else { "layout" },
        layout: text.clone(),
        valid: family
            .options()
            .iter()
            .map(|o| format!("'{o}'"))
            .collect::<Vec<_>>()
            .join(", "),
    })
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
    fn defaults_and_options_round_trip() {
        let s = EnvSpec::parse("stacking:5").unwrap();
        assert_eq!((s.layout, s.goal), (Layout::Route, Goal::Any));
        let h = EnvSpec::parse("hiking:4").unwrap();
        assert_eq!(h.layout, Layout::Trail);
        let g = EnvSpec::parse("hanoi:7:b").unwrap();
        assert_eq!((g.goal, g.to_string().as_str()), (Goal::B, "hanoi:7:b"));
        assert_eq!(EnvSpec::parse("hanoi:7:any").unwrap().to_string(), "hanoi:7");
        for text in [
            "stacking:3:route-nested",
            "stacking:3:fixed",
            "stacking:3:random",
            "hiking:3:trail-nested",
            "hiking:10:fixed",
            "hiking:10:random",
            "stacking:3",
            "hiking:8",
            "cartpole",
        ] {
            assert_eq!(EnvSpec::parse(text).unwrap().to_string(), text);
        }
        assert_eq!(EnvSpec::parse("stacking:2:route").unwrap().to_string(), "stacking:2");
        let n = EnvSpec::parse("stacking:5")
            .unwrap()
            .with_layout(Layout::Route.nested());
        assert_eq!(n.to_string(), "stacking:5:route-nested");
        assert_eq!(Layout::TrailNested.subsets(), Layout::Trail);
    }

    #[test]
    fn invalid_specs_name_the_valid_range() {
        assert_eq!(err("stacking:9"), "stacking has 1 to 8 plates (got 9)");
        assert_eq!(err("hanoi:0"), "hanoi has 1 to 12 discs (got 0)");
        assert!(err("maze:2").starts_with("unknown environment 'maze'; valid: hanoi:N[:any|b] (1 to 12 discs)"));
        assert!(err("hanoi").contains("hanoi needs a number of discs"));
        assert!(err("hanoi:x").contains("'x' is not a number of discs"));
        assert!(err("hanoi:5-3").contains("empty range"));
        assert!(err("cartpole:2").contains("no variants"));
        assert_eq!(
            err("hanoi:3:random"),
            "unknown goal 'random' for hanoi: valid are 'any', 'b'"
        );
        assert_eq!(
            err("hiking:3:spiral"),
            "unknown layout 'spiral' for hiking: valid are 'trail', 'trail-nested', 'fixed', 'random'"
        );
        assert!(err("stacking:3:trail").contains("unknown layout 'trail' for stacking"));
        assert!(err("hiking:9").contains("trail layout has 1 to 8 stars (got 9)"));
        assert!(err("hiking:7-10:trail-nested").contains("got 10"));
        assert!(
            EnvSpec::parse("hanoi:1-3")
                .unwrap_err()
                .to_string()
                .contains("names 3 variants")
        );
        assert!(err("").contains("empty"));
    }
}
