//! The fingerprint of a run's belief: what a journal is checked against before it is replayed.
//!
//! A belief is a pure function of the prior and the journal, and the journal of the config
//! keys that decide what the robot does and sees. [`BeliefKeys`] are those keys of a resolved
//! config, flattened to dotted names (`planner.sims`, `learner.prior.seed`, ...) with their TOML
//! values; everything else is left out:
//!
//! | left out | why |
//! |---|---|
//! | `run.out` | where the run is, not what it learns |
//! | `run.episodes` | a finished run may be continued for more episodes |
//! | `run.tools` | the length of `run.truth`, which is in |
//! | `learner.prior_cache` | where priors are cached (the prior itself is `learner.prior.*`) |
//! | `learner.snapshot_every` | how often the belief is saved, not what it is |
//! | `world.mode`, `world.time_scale` | pacing only (lockstep and realtime see the same steps) |
//! | `supervisor.*`, `actors.*` | how the processes are run |
//! | `record.*` | what is recorded and watched, not what is learned |
//!
//! Guarantees: the fingerprint depends on nothing else (not the run prefix, not the order of
//! keys in a file, not comments); two configs with the same [`BeliefKeys`] have the same
//! fingerprint, and [`BeliefKeys::differing`] names every key whose value differs (a key set
//! in one and unset in the other included).

use std::collections::BTreeMap;

use super::{Config, ConfigError};

/// Keys (dotted names, or whole tables) that do not decide the belief.
const NOT_BELIEF: &[&str] = &[
    "run.out",
    "run.episodes",
    "run.tools",
    "learner.prior_cache",
    "learner.snapshot_every",
    "world.mode",
    "world.time_scale",
    "supervisor",
    "actors",
    "record",
];

/// Why a config's belief keys cannot be had.
#[derive(Debug, thiserror::Error)]
pub enum FingerprintError {
    /// The config could not be written as TOML.
    #[error("the config's TOML")]
    Serialize(#[from] ConfigError),
    /// A resolved config file is not TOML.
    #[error("a resolved config that is not TOML")]
    Parse(#[from] toml::de::Error),
}

/// The belief-deciding keys of a resolved config, each with its value as TOML.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BeliefKeys(BTreeMap<String, String>);

impl BeliefKeys {
    /// The belief keys of `config`.
    pub fn of(config: &Config) -> Result<Self, FingerprintError> {
        Self::from_toml(&config.to_toml()?)
    }

    /// The belief keys of a resolved config's TOML (as `robrl up` writes it to
    /// `out/config.toml`).
    pub fn from_toml(text: &str) -> Result<Self, FingerprintError> {
        let table: toml::Table = toml::from_str(text)?;
        let mut keys = BTreeMap::new();
        flatten("", &table, &mut keys);
        Ok(Self(keys))
    }

    /// A 64-bit FNV-1a hash over `key=value` lines in key order.
    pub fn fingerprint(&self) -> u64 {
        let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
        for (key, value) in &self.0 {
            for &byte in key
                .as_bytes()
                .iter()
                .chain(b"=")
                .chain(value.as_bytes())
                .chain(b"\n")
            {
                hash ^= u64::from(byte);
                hash = hash.wrapping_mul(0x0100_0000_01b3);
            }
        }
        hash
    }

    /// The keys whose values differ between `self` and `other`, in key order.
    pub fn differing(&self, other: &Self) -> Vec<String> {
        let mut keys: Vec<String> = self
            .0
            .iter()
            .filter(|(k, v)| other.0.get(*k) != Some(*v))
            .map(|(k, _)| k.clone())
            .collect();
        keys.extend(other.0.keys().filter(|k| !self.0.contains_key(*k)).cloned());
        keys.sort();
        keys
    }
}

/// The fingerprint of `config`'s belief (what its journal is stamped with).
pub fn belief_fingerprint(config: &Config) -> Result<u64, FingerprintError> {
    Ok(BeliefKeys::of(config)?.fingerprint())
}

fn flatten(prefix: &str, table: &toml::Table, keys: &mut BTreeMap<String, String>) {
    for (name, value) in table {
        let key = if prefix.is_empty() {
            name.clone()
        } else {
            format!("{prefix}.{name}")
        };
        if NOT_BELIEF.contains(&key.as_str()) {
            continue;
        }
        match value {
            toml::Value::Table(inner) => flatten(&key, inner, keys),
            other => {
                keys.insert(key, other.to_string());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Overrides;

    fn config(overrides: Overrides) -> Config {
        Config::load(None, &overrides).expect("the default config loads")
    }

    #[test]
    fn the_out_dir_episodes_and_supervisor_keys_do_not_count() {
        let base = config(Overrides::default());
        let other = config(Overrides {
            out: Some("elsewhere/run".into()),
            episodes: Some(crate::params::Episodes::Count(50)),
            mode: Some("realtime".into()),
            prior_cache: Some("elsewhere/priors".into()),
            ..Default::default()
        });
        let (a, b) = (
            BeliefKeys::of(&base).expect("keys"),
            BeliefKeys::of(&other).expect("keys"),
        );
        assert_eq!(a.differing(&b), Vec::<String>::new());
        assert_eq!(a.fingerprint(), b.fingerprint());
        let toml = base.to_toml().expect("toml");
        let with_supervisor = toml.replace("max_restarts = 5", "max_restarts = 100");
        assert_ne!(toml, with_supervisor, "the default has max_restarts = 5");
        assert_eq!(
            BeliefKeys::from_toml(&with_supervisor)
                .expect("keys")
                .fingerprint(),
            a.fingerprint()
        );
        let with_snapshots = toml.replace("snapshot_every = 50", "snapshot_every = 7");
        assert_ne!(toml, with_snapshots, "the default has snapshot_every = 50");
        assert_eq!(
            BeliefKeys::from_toml(&with_snapshots)
                .expect("keys")
                .fingerprint(),
            a.fingerprint(),
            "how often the belief is saved does not change it"
        );
        let recorded = Config::parse(
            "[record]\nfile = \"run.mcap\"\nlive = \"127.0.0.1:9\"\n",
            &super::super::Origin::Embedded,
            &Overrides::default(),
        )
        .expect("a [record] table parses");
        assert_eq!(recorded.record.file, Some("run.mcap".into()));
        assert_eq!(
            BeliefKeys::of(&recorded).expect("keys").fingerprint(),
            a.fingerprint(),
            "what is recorded does not change the belief"
        );
    }

    #[test]
    fn every_belief_key_changes_the_fingerprint_and_is_named() {
        let base = BeliefKeys::of(&config(Overrides::default())).expect("keys");
        let cases: [(Overrides, &[&str]); 6] = [
            (
                Overrides {
                    trees: Some(2),
                    ..Default::default()
                },
                &["planner.trees"],
            ),
            (
                Overrides {
                    seed: Some(1),
                    ..Default::default()
                },
                &["run.seed"],
            ),
            (
                Overrides {
                    sims: Some(64),
                    ..Default::default()
                },
                &["planner.sims"],
            ),
            (
                Overrides {
                    particles: Some(7),
                    ..Default::default()
                },
                &["learner.particles"],
            ),
            (
                Overrides {
                    truth: Some(vec![2, 0, 1]),
                    ..Default::default()
                },
                &["run.truth"],
            ),
            (
                Overrides {
                    domain: Some("std".into()),
                    ..Default::default()
                },
                &["run.domain", "run.truth"],
            ),
        ];
        for (overrides, named) in cases {
            let keys = BeliefKeys::of(&config(overrides)).expect("keys");
            assert_ne!(keys.fingerprint(), base.fingerprint(), "{named:?}");
            let differing = base.differing(&keys);
            for key in named {
                assert!(differing.iter().any(|d| d == key), "{key} in {differing:?}");
            }
        }
    }

    #[test]
    fn one_tree_keeps_the_fingerprint_of_a_config_without_the_key() {
        let base = config(Overrides::default());
        let one = config(Overrides {
            trees: Some(1),
            ..Default::default()
        });
        assert_eq!(one.planner.trees, 1);
        let toml = one.to_toml().expect("toml");
        assert!(!toml.contains("trees"), "{toml}");
        assert_eq!(
            BeliefKeys::of(&one).expect("keys").fingerprint(),
            BeliefKeys::of(&base).expect("keys").fingerprint()
        );
    }

    #[test]
    fn key_order_and_comments_do_not_count() {
        let a = "[run]\nseed = 3\ndomain = \"otd\"\n[planner]\nsims = 8\n";
        let b = "# a comment\n[planner]\nsims = 8\n\n[run]\ndomain = \"otd\"\nseed = 3\n";
        let (a, b) = (
            BeliefKeys::from_toml(a).expect("keys"),
            BeliefKeys::from_toml(b).expect("keys"),
        );
        assert_eq!(a, b);
        assert_eq!(a.fingerprint(), b.fingerprint());
        let unset = BeliefKeys::from_toml("[run]\nseed = 3\ndomain = \"otd\"\n").expect("keys");
        assert_eq!(a.differing(&unset), ["planner.sims"]);
        assert_eq!(unset.differing(&a), ["planner.sims"]);
    }
}
