//! Names of enum values as written on the command line and in the config: one parse per enum,
//! one error shape.
//!
//! Guarantees: every named enum (the domain kind, the agents, the config's modes, the actors)
//! parses through [`parse_name`] from its own list of values, so the command line and the config
//! loader accept exactly the same names and reject any other with the same one-line
//! [`UnknownName`], e.g. `unknown domain 'xtd' (expected otd or std)`.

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
}
