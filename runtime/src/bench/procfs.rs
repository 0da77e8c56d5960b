//! The actors' memory as Linux reports it: `/proc/PID/smaps_rollup` (RSS and PSS), the
//! supervisor's children by `/proc/PID/stat`, an actor's role by its command line, and the
//! peaks over a run's samples.
//!
//! Guarantees: the parsers are pure functions of the files' text (a file that does not parse
//! gives `None`, never a panic); [`Peaks`] is a pure fold over samples: each process's peak
//! RSS and PSS, and the peak of learner + planner PSS taken at the same instant (never the sum
//! of two peaks of different instants). The readers skip processes that end while read.

/// Resident (RSS) and proportional (PSS) set size of one process, KiB.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Memory {
    /// Resident set size, KiB.
    pub rss_kib: u64,
    /// Proportional set size (shared pages divided among their users), KiB.
    pub pss_kib: u64,
}

impl Memory {
    fn max(self, other: Memory) -> Memory {
        Memory {
            rss_kib: self.rss_kib.max(other.rss_kib),
            pss_kib: self.pss_kib.max(other.pss_kib),
        }
    }
}

/// The `Rss:` and `Pss:` lines of a `smaps_rollup` text.
pub fn parse_smaps_rollup(text: &str) -> Option<Memory> {
    let kib = |name: &str| {
        text.lines().find_map(|line| {
            let value = line.strip_prefix(name)?.trim().strip_suffix("kB")?;
            value.trim().parse::<u64>().ok()
        })
    };
    Some(Memory {
        rss_kib: kib("Rss:")?,
        pss_kib: kib("Pss:")?,
    })
}

/// The parent pid in a `/proc/PID/stat` text (`pid (comm) state ppid ...`; the command name
/// may hold spaces and parentheses, the last `)` ends it).
pub fn parse_parent(stat: &str) -> Option<i32> {
    let rest = &stat[stat.rfind(')')? + 1..];
    rest.split_whitespace().nth(1)?.parse().ok()
}

/// The actor a command line (`/proc/PID/cmdline`, NUL-separated) runs: `robrl actor NAME ...`.
pub fn actor_name(cmdline: &[u8]) -> Option<&str> {
    let mut args = cmdline.split(|&b| b == 0).filter(|a| !a.is_empty());
    let _program = args.next()?;
    if args.next()? != b"actor" {
        return None;
    }
    std::str::from_utf8(args.next()?).ok()
}

/// Peaks over a run's memory samples.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Peaks {
    /// The learner's peak RSS and PSS.
    pub learner: Memory,
    /// The planner's peak RSS and PSS.
    pub planner: Memory,
    /// The peak of learner PSS + planner PSS in one sample.
    pub learner_planner_pss_kib: u64,
    /// Samples that found the learner or the planner.
    pub samples: u64,
}

impl Peaks {
    /// Takes in one sample: the learner, the planner, then the learner again (an actor not
    /// running at that instant is `None`). A sample in which the learner ended between its two
    /// reads is torn and left out: the pages the two share are counted half in the learner's
    /// first read and whole in the planner's (its PSS grows as the learner unmaps them), a sum
    /// that never existed.
    pub fn record(
        &mut self,
        learner: Option<Memory>,
        planner: Option<Memory>,
        learner_after: Option<Memory>,
    ) {
        if (learner.is_none() && planner.is_none()) || learner.is_some() != learner_after.is_some()
        {
            return;
        }
        let learner = learner.unwrap_or_default();
        let planner = planner.unwrap_or_default();
        self.learner = self.learner.max(learner);
        self.planner = self.planner.max(planner);
        self.learner_planner_pss_kib = self
            .learner_planner_pss_kib
            .max(learner.pss_kib + planner.pss_kib);
        self.samples += 1;
    }
}

/// The children of `parent` running the actor `name`, by their `/proc` entries.
pub fn actor_children(parent: u32, name: &str) -> Vec<u32> {
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .filter_map(|entry| entry.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| {
            let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok();
            stat.as_deref().and_then(parse_parent) == Some(parent as i32)
        })
        .filter(|pid| {
            let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            actor_name(&cmdline) == Some(name)
        })
        .collect()
}

/// The memory of `pid` now (`None` once it is gone).
pub fn memory_of(pid: u32) -> Option<Memory> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup")).ok()?;
    parse_smaps_rollup(&text)
}

/// The summed memory of the children of `parent` running actor `name` (`None` when none runs).
pub fn actor_memory(parent: u32, name: &str) -> Option<Memory> {
    let found: Vec<Memory> = actor_children(parent, name)
        .into_iter()
        .filter_map(memory_of)
        .collect();
    (!found.is_empty()).then(|| Memory {
        rss_kib: found.iter().map(|m| m.rss_kib).sum(),
        pss_kib: found.iter().map(|m| m.pss_kib).sum(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROLLUP: &str = "55b84b0ab000-7ffcc27a9000 ---p 00000000 00:00 0  [rollup]\n\
        Rss:                1724 kB\n\
        Pss:                 267 kB\n\
        Pss_Dirty:           112 kB\n";

    #[test]
    fn smaps_rollup_gives_rss_and_pss_and_nothing_from_a_torn_file() {
        assert_eq!(
            parse_smaps_rollup(ROLLUP),
            Some(Memory {
                rss_kib: 1724,
                pss_kib: 267
            })
        );
        assert_eq!(parse_smaps_rollup("Rss: 12 kB\n"), None);
        assert_eq!(parse_smaps_rollup(""), None);
    }

    #[test]
    fn the_parent_is_read_after_the_last_parenthesis() {
        assert_eq!(parse_parent("4242 (robrl) S 17 4242 ..."), Some(17));
        assert_eq!(parse_parent("9 (a) b) (c) R 3 9"), Some(3));
        assert_eq!(parse_parent("9 no-parenthesis R 3"), None);
    }

    #[test]
    fn the_actor_is_the_word_after_actor() {
        assert_eq!(
            actor_name(b"/x/robrl\0actor\0learner\0--config\0c.toml\0"),
            Some("learner")
        );
        assert_eq!(actor_name(b"/x/robrl\0up\0--config\0c.toml\0"), None);
        assert_eq!(actor_name(b"/x/robrl\0actor\0"), None);
        assert_eq!(actor_name(b""), None);
    }

    #[test]
    fn peaks_keep_each_maximum_and_the_largest_sum_of_one_instant() {
        let m = |rss_kib, pss_kib| Some(Memory { rss_kib, pss_kib });
        let mut peaks = Peaks::default();
        peaks.record(m(100, 90), m(10, 5), m(100, 90));
        peaks.record(m(50, 40), m(80, 70), m(50, 40));
        peaks.record(None, None, None);
        peaks.record(None, m(20, 10), None);
        // The learner ended between its reads: the planner's 300 holds pages it no longer
        // shares, the sample is left out.
        peaks.record(m(60, 50), m(300, 300), None);
        assert_eq!(
            peaks.learner,
            Memory {
                rss_kib: 100,
                pss_kib: 90
            }
        );
        assert_eq!(
            peaks.planner,
            Memory {
                rss_kib: 80,
                pss_kib: 70
            }
        );
        // 90 + 5 and 40 + 70: the sum of the two peaks (160) never happened.
        assert_eq!(peaks.learner_planner_pss_kib, 110);
        assert_eq!(peaks.samples, 3);
    }
}
