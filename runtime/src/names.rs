//! Names of enum values as written on the command line and in the config: one parse per enum,
//! one error shape.
//!
//! Guarantees: every named enum (the domain kind, the agents, the config's modes, the actors)
//! parses through [`parse_name`] from its own list of values, so the command line and the config
//! loader accept exactly the same names and reject any other with the same one-line
//! [`UnknownName`], e.g. `unknown domain 'xtd' (expected otd or std)`;
//! - the same lists are clap's possible values ([`clap::ValueEnum`], implemented here from each
//!   enum's `ALL` and `name()`), so `--help` shows exactly the names the config accepts.

use clap::ValueEnum;
use clap::builder::PossibleValue;

use robrl_actors::learner::Variant;

use crate::config::{CameraConditions, ObservationMode, WorldMode};
use crate::domain::DomainKind;
use crate::experiment::AgentKind;
use crate::wire::Actor;

/// A name that no value of an enum has.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} '{name}' (expected {expected})")]
pub struct UnknownName {
    /// What was being named (`domain`, `mode`, `actor`, ...).
    pub what: &'static str,
    /// The name as given.
    pub name: String,
    /// The accepted names, as a list for a reader (`otd or std`).
    pub expected: String,
}

/// The value of `all` whose name is `text`; the error lists every name of `all`.
pub fn parse_name<T: Copy>(
    what: &'static str,
    all: &[T],
    name_of: impl Fn(T) -> &'static str,
    text: &str,
) -> Result<T, UnknownName> {
    all.iter()
        .copied()
        .find(|&value| name_of(value) == text)
        .ok_or_else(|| UnknownName {
            what,
            name: text.to_owned(),
            expected: one_of(all.iter().map(|&value| name_of(value))),
        })
}

/// Implements [`ValueEnum`] for a type with `const ALL: [Self; N]` and `fn name(self)`.
macro_rules! named_value_enum {
    ($($ty:ty),* $(,)?) => {$(
        impl ValueEnum for $ty {
            fn value_variants<'a>() -> &'a [Self] {
                &<$ty>::ALL
            }

            fn to_possible_value(&self) -> Option<PossibleValue> {
                Some(PossibleValue::new(self.name()))
            }
        }
    )*};
}

named_value_enum!(
    DomainKind,
    AgentKind,
    WorldMode,
    ObservationMode,
    CameraConditions,
    Actor,
    VariantName,
);

/// A learner [`Variant`] as a command-line value (the variant lives in `robrl_actors`, which
/// knows nothing of clap).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VariantName(pub Variant);

impl VariantName {
    /// Every variant, in [`Variant::ALL`]'s order.
    pub const ALL: [VariantName; 4] = [
        VariantName(Variant::ALL[0]),
        VariantName(Variant::ALL[1]),
        VariantName(Variant::ALL[2]),
        VariantName(Variant::ALL[3]),
    ];

    /// The variant's name.
    pub fn name(self) -> &'static str {
        self.0.name()
    }
}

/// `a`, `a or b`, `a, b or c`.
fn one_of<'a>(names: impl Iterator<Item = &'a str>) -> String {
    let names: Vec<&str> = names.collect();
    match names.split_last() {
        None => String::new(),
        Some((last, [])) => (*last).to_owned(),
        Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_error_lists_every_name() {
        let all = ["world", "controller", "learner"];
        assert_eq!(parse_name("actor", &all, |a| a, "learner"), Ok("learner"));
        let e = parse_name("actor", &all, |a| a, "wrld").unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown actor 'wrld' (expected world, controller or learner)"
        );
        let e = parse_name("domain", &["otd", "std"], |a| a, "x").unwrap_err();
        assert_eq!(e.to_string(), "unknown domain 'x' (expected otd or std)");
        assert_eq!(one_of(["a"].into_iter()), "a");
    }

    fn possible<T: ValueEnum>() -> Vec<String> {
        T::value_variants()
            .iter()
            .filter_map(|v| v.to_possible_value())
            .map(|p| p.get_name().to_owned())
            .collect()
    }

    #[test]
    fn clap_offers_exactly_the_names_the_config_parses() {
        assert_eq!(possible::<DomainKind>(), ["otd", "std"]);
        assert_eq!(
            possible::<AgentKind>(),
            [
                "pomcp-true",
                "random",
                "factored",
                "baddr",
                "trans",
                "obs",
                "drqn",
                "rppo"
            ]
        );
        assert_eq!(
            possible::<Actor>(),
            ["world", "controller", "learner", "planner", "perception"]
        );
        assert_eq!(
            possible::<VariantName>(),
            ["factored", "baddr", "trans", "obs"]
        );
        for name in possible::<ObservationMode>() {
            let parsed: ObservationMode = name.parse().expect("a name clap offers parses");
            assert_eq!(parsed.name(), name);
        }
        for name in possible::<WorldMode>() {
            let parsed: WorldMode = name.parse().expect("a name clap offers parses");
            assert_eq!(parsed.name(), name);
        }
    }
}
