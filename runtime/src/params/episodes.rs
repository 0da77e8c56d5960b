//! How many episodes a run of `robrl up` has: a count, or none at all (a lifelong service).
//!
//! Guarantees:
//! - One spelling everywhere: a positive integer or the word `unbounded`, in the config file
//!   (`run.episodes = 5` or `run.episodes = "unbounded"`), on the command line
//!   (`--episodes unbounded`) and in results files; anything else is refused naming what was
//!   given.
//! - An unbounded run never completes: [`Episodes::limit`] is `u64::MAX` for the episode
//!   bookkeeping, which no run reaches (an episode a second for 500 billion years).

use serde::{Deserialize, Serialize};

/// The word of an unbounded run.
pub const UNBOUNDED: &str = "unbounded";

/// The episodes of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Episodes {
    /// This many, then the run completes.
    Count(u64),
    /// Episodes without an end: the run learns until it is stopped.
    Unbounded,
}

/// An episodes value that is neither a count nor `unbounded`.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("'{0}' is not a number of episodes (a positive integer or \"unbounded\")")]
pub struct BadEpisodes(pub String);

impl Episodes {
    /// The bound the episode bookkeeping counts to: the count, or `u64::MAX`.
    pub fn limit(self) -> u64 {
        match self {
            Self::Count(n) => n,
            Self::Unbounded => u64::MAX,
        }
    }

    /// The count, if the run has one.
    pub fn count(self) -> Option<u64> {
        match self {
            Self::Count(n) => Some(n),
            Self::Unbounded => None,
        }
    }
}

impl std::fmt::Display for Episodes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Count(n) => write!(f, "{n}"),
            Self::Unbounded => f.write_str(UNBOUNDED),
        }
    }
}

impl std::str::FromStr for Episodes {
    type Err = BadEpisodes;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        if s.eq_ignore_ascii_case(UNBOUNDED) {
            return Ok(Self::Unbounded);
        }
        s.parse::<u64>()
            .map(Self::Count)
            .map_err(|_| BadEpisodes(s.to_owned()))
    }
}

impl Serialize for Episodes {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self {
            Self::Count(n) => serializer.serialize_u64(*n),
            Self::Unbounded => serializer.serialize_str(UNBOUNDED),
        }
    }
}

impl<'de> Deserialize<'de> for Episodes {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl serde::de::Visitor<'_> for Visitor {
            type Value = Episodes;

            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a number of episodes (a positive integer) or \"unbounded\"")
            }

            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Episodes, E> {
                Ok(Episodes::Count(v))
            }

            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Episodes, E> {
                u64::try_from(v)
                    .map(Episodes::Count)
                    .map_err(|_| E::invalid_value(serde::de::Unexpected::Signed(v), &self))
            }

            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Episodes, E> {
                // The command line's parse: one spelling for both.
                v.parse()
                    .map_err(|_| E::invalid_value(serde::de::Unexpected::Str(v), &self))
            }
        }
        deserializer.deserialize_any(Visitor)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_and_the_word_parse_and_print_the_same_way() {
        for (text, value) in [
            ("5", Episodes::Count(5)),
            ("unbounded", Episodes::Unbounded),
            (" Unbounded ", Episodes::Unbounded),
        ] {
            assert_eq!(text.parse::<Episodes>(), Ok(value));
        }
        assert_eq!(Episodes::Unbounded.to_string(), "unbounded");
        assert_eq!(Episodes::Count(7).to_string(), "7");
        assert_eq!(
            "forever".parse::<Episodes>().unwrap_err().to_string(),
            "'forever' is not a number of episodes (a positive integer or \"unbounded\")"
        );
        assert!("-1".parse::<Episodes>().is_err());
    }

    #[test]
    fn toml_and_json_take_an_integer_or_the_word() {
        #[derive(Deserialize, Serialize)]
        struct Run {
            episodes: Episodes,
        }
        let n: Run = toml::from_str("episodes = 3").expect("integer");
        assert_eq!(n.episodes, Episodes::Count(3));
        let u: Run = toml::from_str("episodes = \"unbounded\"").expect("word");
        assert_eq!(u.episodes, Episodes::Unbounded);
        assert!(toml::from_str::<Run>("episodes = \"many\"").is_err());
        assert!(toml::from_str::<Run>("episodes = -2").is_err());
        assert_eq!(
            serde_json::to_string(&u).expect("json"),
            r#"{"episodes":"unbounded"}"#
        );
        assert_eq!(toml::to_string(&n).expect("toml").trim(), "episodes = 3");
    }

    #[test]
    fn an_unbounded_run_counts_to_the_largest_bound() {
        assert_eq!(Episodes::Unbounded.limit(), u64::MAX);
        assert_eq!(Episodes::Count(4).limit(), 4);
        assert_eq!(Episodes::Unbounded.count(), None);
    }
}
