//! What `robrl up` does with the journal it finds in its output directory: resume the run it
//! belongs to, continue it for more episodes, or refuse.
//!
//! A journal is stamped with the fingerprint of the config keys that decide the belief
//! ([`crate::config::fingerprint`]), not with the run prefix, so every `robrl up` of the same
//! config on the same `run.out` takes up the journal left there:
//!
//! - **Resume**: the learner replays the journal into the same belief and goes on. The other
//!   actors' working state (the world mid-macro-step, perception's detectors, which were fed
//!   the frames of the episode so far) lived in the dead run's shared memory and cannot be
//!   rebuilt from the journal, so a run interrupted mid-episode resumes at the start of that
//!   episode: the journal is rewound to its last complete episode (the whole file is first
//!   copied aside, tag `interrupted`, so no record is lost) and the episode is run again. Every
//!   random draw of a step derives from `(seed, episode, step)` and the belief at the episode's
//!   start is the same, so with a deterministic budget (`planner.sims`, deadline never hit) the
//!   episode run again is the one that was interrupted, step for step, and the returns are
//!   those of the undisturbed run.
//! - **Continue**: `run.episodes` is not in the fingerprint; a journal of a finished run is
//!   replayed and the run goes on up to the new episode count (a journal holding the whole run
//!   just has its results written again; `run.episodes = "unbounded"` goes on without an end).
//!   A journal with more finished episodes than the run has is refused
//!   ([`ResumeError::MoreThanTheRun`]): its results would be replaced by fewer.
//! - **Refuse**: a journal of another config is refused ([`ResumeError::OtherConfig`]) with the
//!   differing keys (read from the `config.toml` the earlier run left beside it) and the flag
//!   that starts over, `--fresh`, which moves the old journal aside ([`move_aside`]).
//!
//! Guarantees: the journal is never deleted or overwritten in place; a rewind writes the kept
//! records to a new file, synced, and renames it over the old one only after the old one is
//! kept aside.

use std::path::{Path, PathBuf};

use crate::config::Config;
use crate::config::fingerprint::{BeliefKeys, FingerprintError, belief_fingerprint};
use crate::store::{Journal, JournalError, StepRecord, copy_aside, move_aside};

/// The journal's file name in `run.out`.
pub const JOURNAL: &str = "journal.bin";
/// The resolved config's file name in `run.out`.
pub const RESOLVED_CONFIG: &str = "config.toml";

/// What was done with the journal found in the output directory.
#[derive(Clone, Debug, PartialEq)]
pub enum JournalPlan {
    /// No journal: a new run.
    New,
    /// `--fresh`: the old journal was moved to `to`; a new run.
    SetAside {
        /// Where it is now.
        to: PathBuf,
    },
    /// The journal is taken up: `episodes` complete episodes in `steps` steps are replayed.
    Resumed {
        /// Complete episodes kept.
        episodes: u64,
        /// Steps kept.
        steps: usize,
        /// The journal was rewound to its last complete episode (mid-episode interruption).
        rewound: Option<Rewound>,
    },
}

/// A rewind of the journal to its last complete episode.
#[derive(Clone, Debug, PartialEq)]
pub struct Rewound {
    /// Steps of the interrupted episode dropped (they are run again).
    pub dropped: usize,
    /// The copy of the whole journal kept aside.
    pub kept: PathBuf,
}

/// Why the journal in the output directory cannot be taken up.
#[derive(Debug, thiserror::Error)]
pub enum ResumeError {
    /// The journal belongs to another config.
    #[error(
        "{journal}: the journal of a run with another config ({}); run with --fresh to start over (the old journal is kept aside)",
        describe(.keys)
    )]
    OtherConfig {
        /// The journal.
        journal: PathBuf,
        /// The belief keys that differ (empty when the earlier config is unknown).
        keys: Vec<String>,
    },
    /// The journal holds more finished episodes than the run has: taking it up would end the
    /// run at once and replace its results with fewer episodes.
    #[error(
        "{}: the journal holds {done} finished episodes, more than run.episodes = {episodes}: give --episodes {done} or more (or unbounded) to go on, or --fresh to start over (the journal is kept aside)",
        journal.display()
    )]
    MoreThanTheRun {
        /// The journal.
        journal: PathBuf,
        /// Its finished episodes.
        done: u64,
        /// The run's episodes.
        episodes: u64,
    },
    /// The journal cannot be read (damaged, another format, I/O).
    #[error(transparent)]
    Journal(#[from] JournalError),
    /// This config's belief keys cannot be had.
    #[error(transparent)]
    Fingerprint(#[from] FingerprintError),
    /// Moving, copying or replacing the journal failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

fn describe(keys: &[String]) -> String {
    if keys.is_empty() {
        "no key of its config.toml differs: written by another robrl version?".into()
    } else {
        format!("differs in {}", keys.join(", "))
    }
}

/// Prepares the journal of `out` for a run of `config` (episodes of `horizon` steps at most):
/// takes it up, rewinds it to its last complete episode, sets it aside (`fresh`) or refuses.
pub fn prepare_journal(
    out: &Path,
    config: &Config,
    horizon: usize,
    fresh: bool,
) -> Result<JournalPlan, ResumeError> {
    let path = out.join(JOURNAL);
    if !path.exists() {
        return Ok(JournalPlan::New);
    }
    let io = |path: &Path| {
        let path = path.to_owned();
        move |source| ResumeError::Io { path, source }
    };
    if fresh {
        let to = move_aside(&path, "earlier").map_err(io(&path))?;
        return Ok(JournalPlan::SetAside { to });
    }
    let fingerprint = belief_fingerprint(config)?;
    let records = match Journal::open(&path, fingerprint) {
        Ok((_, records, _)) => records,
        Err(JournalError::OtherRun { .. }) => {
            return Err(ResumeError::OtherConfig {
                keys: differing_keys(out, config)?,
                journal: path,
            });
        }
        Err(e) => return Err(e.into()),
    };
    let (episodes, kept) = complete_episodes(&records, horizon);
    if let Some(count) = config.run.episodes.count().filter(|&n| episodes > n) {
        return Err(ResumeError::MoreThanTheRun {
            journal: path,
            done: episodes,
            episodes: count,
        });
    }
    let rewound = if kept < records.len() {
        let saved = copy_aside(&path, "interrupted").map_err(io(&path))?;
        rewrite(&path, fingerprint, &records[..kept])?;
        Some(Rewound {
            dropped: records.len() - kept,
            kept: saved,
        })
    } else {
        None
    };
    Ok(JournalPlan::Resumed {
        episodes,
        steps: kept,
        rewound,
    })
}

/// The belief keys in which `config` differs from the `config.toml` beside the journal.
fn differing_keys(out: &Path, config: &Config) -> Result<Vec<String>, ResumeError> {
    let Ok(text) = std::fs::read_to_string(out.join(RESOLVED_CONFIG)) else {
        return Ok(Vec::new());
    };
    let Ok(earlier) = BeliefKeys::from_toml(&text) else {
        return Ok(Vec::new());
    };
    Ok(earlier.differing(&BeliefKeys::of(config)?))
}

/// The complete episodes of `records` and the records they span (an episode ends at a
/// terminal step or at the horizon).
pub fn complete_episodes(records: &[StepRecord], horizon: usize) -> (u64, usize) {
    let mut episodes = 0;
    let mut kept = 0;
    for (i, record) in records.iter().enumerate() {
        if record.terminal || record.step as usize + 1 >= horizon {
            episodes += 1;
            kept = i + 1;
        }
    }
    (episodes, kept)
}

/// Replaces the journal at `path` by one holding `records`: written whole to a new file,
/// synced once, then renamed over it.
fn rewrite(path: &Path, fingerprint: u64, records: &[StepRecord]) -> Result<(), ResumeError> {
    let tmp = path.with_extension("rewind.tmp");
    if tmp.exists() {
        std::fs::remove_file(&tmp).map_err(|source| ResumeError::Io {
            path: tmp.clone(),
            source,
        })?;
    }
    {
        let (mut journal, _, _) = Journal::open(&tmp, fingerprint)?;
        journal.append_all(records)?;
    }
    let io = |source| ResumeError::Io {
        path: path.to_owned(),
        source,
    };
    std::fs::rename(&tmp, path).map_err(io)?;
    if let Some(dir) = path.parent() {
        std::fs::File::open(dir)
            .and_then(|d| d.sync_all())
            .map_err(io)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Overrides;

    fn record(episode: u32, step: u32, terminal: bool) -> StepRecord {
        StepRecord {
            episode,
            step,
            action: 1,
            obs: vec![0, 1],
            reward: -1.0,
            terminal,
            simulations: 8,
            hit_deadline: false,
            missed_deadline: false,
            belief_digest: 7,
        }
    }

    fn config(dir: &Path, seed: u64) -> Config {
        Config::load(
            None,
            &Overrides {
                out: Some(dir.to_owned()),
                seed: Some(seed),
                ..Default::default()
            },
        )
        .expect("loads")
    }

    fn write(dir: &Path, config: &Config, records: &[StepRecord]) {
        let fp = belief_fingerprint(config).expect("fingerprint");
        let (mut j, _, _) = Journal::open(&dir.join(JOURNAL), fp).expect("opens");
        for r in records {
            j.append(r).expect("appends");
        }
        std::fs::write(dir.join(RESOLVED_CONFIG), config.to_toml().expect("toml")).expect("w");
    }

    #[test]
    fn episodes_end_at_a_terminal_step_or_the_horizon() {
        let records = [
            record(0, 0, false),
            record(0, 1, true),
            record(1, 0, false),
            record(1, 1, false),
            record(1, 2, false),
            record(2, 0, false),
        ];
        assert_eq!(complete_episodes(&records, 3), (2, 5));
        assert_eq!(complete_episodes(&records[..4], 3), (1, 2));
        assert_eq!(complete_episodes(&records[..1], 3), (0, 0));
    }

    #[test]
    fn an_interrupted_episode_is_rewound_and_the_whole_journal_kept_aside() {
        let dir = tempfile::tempdir().expect("tempdir");
        let cfg = config(dir.path(), 3);
        let records = [record(0, 0, true), record(1, 0, false)];
        write(dir.path(), &cfg, &records);
        let plan = prepare_journal(dir.path(), &cfg, 10, false).expect("resumes");
        let JournalPlan::Resumed {
            episodes: 1,
            steps: 1,
            rewound: Some(rewound),
        } = plan
        else {
            panic!("not rewound: {plan:?}");
        };
        assert_eq!(rewound.dropped, 1);
        let fp = belief_fingerprint(&cfg).expect("fingerprint");
        let (_, kept, _) = Journal::open(&rewound.kept, fp).expect("the copy opens");
        assert_eq!(kept, records);
        let (_, now, _) = Journal::open(&dir.path().join(JOURNAL), fp).expect("opens");
        assert_eq!(now, records[..1]);
        assert_eq!(
            prepare_journal(dir.path(), &cfg, 10, false).expect("resumes"),
            JournalPlan::Resumed {
                episodes: 1,
                steps: 1,
                rewound: None
            }
        );
    }

    #[test]
    fn another_config_is_refused_naming_the_key_and_fresh_sets_it_aside() {
        let dir = tempfile::tempdir().expect("tempdir");
        write(dir.path(), &config(dir.path(), 3), &[record(0, 0, true)]);
        let other = config(dir.path(), 4);
        let err = prepare_journal(dir.path(), &other, 10, false).expect_err("refused");
        let line = err.to_string();
        assert!(matches!(&err, ResumeError::OtherConfig { keys, .. } if keys == &["run.seed"]));
        assert!(
            line.contains("run.seed") && line.contains("--fresh") && !line.contains('\n'),
            "{line}"
        );
        let plan = prepare_journal(dir.path(), &other, 10, true).expect("set aside");
        let JournalPlan::SetAside { to } = plan else {
            panic!("{plan:?}");
        };
        assert!(to.exists() && !dir.path().join(JOURNAL).exists());
        assert_eq!(
            prepare_journal(dir.path(), &other, 10, false).expect("new"),
            JournalPlan::New
        );
    }
}
