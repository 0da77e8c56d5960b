//! `robrl inspect FILE.mcap`: what a recording holds, for a person to read: its channels and
//! message counts, the episodes with their returns, restarts and deadline misses; one step in
//! full (`--step E:S`); and a plot of the run (`--plot out.png`, [`crate::record::plot`]).
//!
//! Guarantees: everything here is a pure function of a [`Recording`] (no clock, no I/O but the
//! plot's file); a damaged recording is summarised up to where it breaks off, with one line
//! saying so; a message that does not decode as its channel's type is an error naming it.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::record::encode::{BeliefSummary, StepTiming, SupervisorEvent};
use crate::record::{ReadError, Recording, Topic};
use crate::wire::{ActionMsg, EpisodeDone, Observation, Stream};

/// A step of a recording: `(episode, step)`, both from 0 as on the wire.
pub type StepKey = (u32, u32);

/// Parses `E:S` (episode and step, from 0).
pub fn parse_step(text: &str) -> Result<StepKey, String> {
    let bad = || format!("invalid step {text:?}: expected EPISODE:STEP, e.g. 0:3 (both from 0)");
    let (e, s) = text.split_once(':').ok_or_else(bad)?;
    Ok((
        e.trim().parse().map_err(|_| bad())?,
        s.trim().parse().map_err(|_| bad())?,
    ))
}

/// The decoded run of a recording: what inspect, the plot and replay read.
#[derive(Clone, Debug, Default)]
pub struct RecordedRun {
    /// Finished episodes, in order.
    pub episodes: Vec<EpisodeDone>,
    /// The action of every step (the last one received, if repeated).
    pub actions: BTreeMap<StepKey, ActionMsg>,
    /// The observation of every step.
    pub observations: BTreeMap<StepKey, Observation>,
    /// The timing of every step.
    pub timings: BTreeMap<StepKey, StepTiming>,
    /// The belief summary after every update (keyed by the step it holds after).
    pub beliefs: BTreeMap<StepKey, BeliefSummary>,
    /// The supervisor's events.
    pub events: Vec<SupervisorEvent>,
    /// The prior members' hypotheses, in member order (`"0,2,1"`: a tool order, `"10,20"`: two
    /// speeds), from the recorded config; empty for a recording without one.
    pub members: Vec<String>,
}

impl RecordedRun {
    /// Decodes the robrl channels of `recording`.
    pub fn of(recording: &Recording) -> Result<Self, ReadError> {
        let keyed = |v: Vec<(u64, ActionMsg)>| {
            v.into_iter()
                .map(|(_, a)| ((a.episode, a.step), a))
                .collect()
        };
        Ok(Self {
            // A summary sent again after a restart counts once (the last one).
            episodes: recording
                .decode::<EpisodeDone>(Topic::Stream(Stream::EpisodeDone))?
                .into_iter()
                .map(|(_, d)| (d.episode, d))
                .collect::<BTreeMap<_, _>>()
                .into_values()
                .collect(),
            actions: keyed(recording.decode(Topic::Stream(Stream::Action))?),
            observations: recording
                .decode::<Observation>(Topic::Stream(Stream::Observation))?
                .into_iter()
                .map(|(_, o)| ((o.episode, o.step), o))
                .collect(),
            timings: recording
                .decode::<StepTiming>(Topic::Timing)?
                .into_iter()
                .map(|(_, t)| ((t.episode, t.step), t))
                .collect(),
            beliefs: recording
                .decode::<BeliefSummary>(Topic::Stream(Stream::Belief))?
                .into_iter()
                .map(|(_, b)| ((b.episode, b.step), b))
                .collect(),
            events: values(recording.decode(Topic::Supervisor)?),
            members: recording
                .config()
                .map(|config| member_hypotheses(&config))
                .unwrap_or_default(),
        })
    }

    /// `m0 (0,1,2)`: member `member` with its hypothesis when the recording names it.
    pub fn member_label(&self, member: u32) -> String {
        if member == u32::from(crate::store::snapshot::UNKNOWN_MEMBER) {
            return "unknown".into();
        }
        match self.members.get(member as usize) {
            Some(h) => format!("m{member} ({h})"),
            None => format!("m{member}"),
        }
    }

    /// Restarts the supervisor scheduled.
    pub fn restarts(&self) -> usize {
        self.events
            .iter()
            .filter(|e| e.kind == "RestartScheduled")
            .count()
    }

    /// Actions that came after their deadline.
    pub fn deadline_misses(&self) -> usize {
        self.actions.values().filter(|a| a.missed_deadline).count()
    }
}

/// The hypotheses of `config`'s prior, in member order (the order the prior's members are
/// trained in: the domain's `prior_hypotheses`).
pub fn member_hypotheses(config: &crate::config::Config) -> Vec<String> {
    use robrl_domains::FactoredPomdp;
    fn named<D: FactoredPomdp>(domain: &D) -> Vec<String> {
        domain
            .prior_hypotheses()
            .iter()
            .map(|h| {
                h.truth()
                    .iter()
                    .map(u32::to_string)
                    .collect::<Vec<_>>()
                    .join(",")
            })
            .collect()
    }
    match config.run.world() {
        crate::domain::World::Otd(d) => named(d),
        crate::domain::World::Std(d) => named(d),
    }
}

fn values<T>(v: Vec<(u64, T)>) -> Vec<T> {
    v.into_iter().map(|(_, t)| t).collect()
}

/// The summary of `recording` as text.
pub fn summary(recording: &Recording, run: &RecordedRun) -> String {
    let mut out = String::new();
    let meta = recording.run_metadata();
    let about = meta
        .map(|m| {
            let get = |k: &str| m.get(k).map_or("?", String::as_str);
            format!(
                " (robrl {}, wire v{}, {} seed {})",
                get("robrl"),
                get("wire_version"),
                get("domain"),
                get("seed")
            )
        })
        .unwrap_or_else(|| " (not a robrl recording)".to_owned());
    let span = match (
        recording.messages.iter().map(|m| m.log_ns).min(),
        recording.messages.iter().map(|m| m.log_ns).max(),
    ) {
        (Some(a), Some(b)) => format!(", {:.1} s", (b - a) as f64 / 1e9),
        _ => String::new(),
    };
    let _ = writeln!(
        out,
        "recording {}{about}: {} messages{span}",
        recording.path.display(),
        recording.messages.len()
    );
    if let Some(damage) = &recording.damage {
        let _ = writeln!(
            out,
            "damaged: {damage} (read up to its last complete chunk)"
        );
    }
    let counts = recording.counts();
    let width = recording
        .channels
        .values()
        .map(|c| c.topic.len())
        .max()
        .unwrap_or(0);
    let _ = writeln!(out, "\n{:<width$}  {:<24}  messages", "channel", "schema");
    for (id, channel) in &recording.channels {
        let _ = writeln!(
            out,
            "{:<width$}  {:<24}  {}",
            channel.topic,
            channel.schema_name,
            counts.get(id).copied().unwrap_or(0)
        );
    }
    let _ = writeln!(out, "\nepisodes: {}", run.episodes.len());
    for e in &run.episodes {
        let _ = writeln!(
            out,
            "  episode {}: return {:.2}, {} steps, {} simulations, {} deadline miss(es), belief digest {:016x}",
            e.episode, e.ret, e.steps, e.simulations, e.deadline_misses, e.belief_digest
        );
    }
    let steps = run.observations.len();
    let unfinished = run
        .observations
        .keys()
        .filter(|(e, _)| !run.episodes.iter().any(|d| d.episode == *e))
        .count();
    if unfinished > 0 {
        let _ = writeln!(out, "  ({unfinished} step(s) of an unfinished episode)");
    }
    let planning: Vec<f64> = run
        .actions
        .values()
        .map(|a| a.planning_us as f64 / 1e3)
        .collect();
    let _ = writeln!(
        out,
        "steps: {steps}; planning median {}; deadline misses {}; restarts {}; actor exits {}",
        median(&planning).map_or("-".to_owned(), |m| format!("{m:.1} ms")),
        run.deadline_misses(),
        run.restarts(),
        run.events.iter().filter(|e| e.kind == "Exited").count()
    );
    out
}

/// The median of `values`, if any.
pub fn median(values: &[f64]) -> Option<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
}

/// `m0 (0,1,2): 512, m3 (1,2,0): 300, unknown: 12`.
fn member_counts(run: &RecordedRun, members: &[[u32; 2]]) -> String {
    members
        .iter()
        .map(|&[m, n]| format!("{}: {n}", run.member_label(m)))
        .collect::<Vec<_>>()
        .join(", ")
}

/// One step in full, or `None` if the recording has nothing of it.
pub fn step(run: &RecordedRun, key: StepKey) -> Option<String> {
    let action = run.actions.get(&key);
    let observation = run.observations.get(&key);
    let timing = run.timings.get(&key);
    let belief = run.beliefs.get(&key);
    if action.is_none() && observation.is_none() && belief.is_none() {
        return None;
    }
    let mut out = String::new();
    let _ = writeln!(out, "episode {} step {}", key.0, key.1);
    if let Some(b) = belief {
        let _ = writeln!(
            out,
            "belief planned on: {} particles, {} network sets, digest {:08x}, concentration per state feature {:?}",
            b.particles,
            b.sets,
            b.digest,
            b.concentration
                .iter()
                .map(|c| (c * 100.0).round() / 100.0)
                .collect::<Vec<_>>()
        );
        if !b.members.is_empty() {
            let _ = writeln!(
                out,
                "particles per prior member: {}",
                member_counts(run, &b.members)
            );
        }
    }
    if let Some(a) = action {
        let _ = writeln!(
            out,
            "action {} ({} simulations, planning {:.1} ms{}{})",
            a.action,
            a.simulations,
            a.planning_us as f64 / 1e3,
            if a.hit_deadline {
                ", stopped at the deadline"
            } else {
                ""
            },
            if a.missed_deadline {
                ", MISSED the deadline"
            } else {
                ""
            },
        );
        let _ = writeln!(out, "root:   action  visits     value");
        for (i, r) in a.root.iter().enumerate() {
            let mark = if i as u32 == a.action { "*" } else { " " };
            let _ = writeln!(
                out,
                "      {mark} {i:>6}  {:>6}  {:>8.3}",
                r.visits, r.value
            );
        }
    }
    if let Some(o) = observation {
        let _ = writeln!(
            out,
            "observation {:?}, reward {}, terminal {}, from {:?}",
            o.obs, o.reward, o.terminal, o.source
        );
    }
    if let Some(t) = timing {
        let opt = |v: Option<f64>| v.map_or("-".to_owned(), |v| format!("{v:.1} ms"));
        let _ = writeln!(
            out,
            "timing: request to action {}, action to observation {}, belief hand-off {:.2} ms",
            opt(t.request_to_action_ms),
            opt(t.action_to_observation_ms),
            t.handoff_ms
        );
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_parse_or_say_what_is_expected() {
        assert_eq!(parse_step("0:3"), Ok((0, 3)));
        assert_eq!(parse_step(" 2 : 10 "), Ok((2, 10)));
        for bad in ["", "3", "a:1", "1:-1", "1:2:3"] {
            let e = parse_step(bad).unwrap_err();
            assert!(e.contains("expected EPISODE:STEP"), "{bad}: {e}");
        }
    }

    #[test]
    fn medians() {
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), Some(2.5));
    }
}
