//! The learner adapter without a transport: actions and observations in, beliefs, plan
//! requests and episode summaries out, the journal and the results on disk.

use robrl_domains::Otd;

use super::*;
use crate::actors::harness::{Harness, Sent, msgs, test_run, tiny_prior};
use crate::actors::io::NoBelief;
use crate::store::Journal;

struct Run {
    setup: RunSetup,
    _files: crate::actors::harness::RunFiles,
    _out: tempfile::TempDir,
}

fn run(tag: &str, episodes: u64) -> Run {
    let (mut setup, files) = test_run(tag);
    let out = tempfile::tempdir().expect("a temp dir");
    setup.config.run.out = out.path().to_path_buf();
    setup.config.run.episodes = crate::params::Episodes::Count(episodes);
    setup.config.learner.particles = 16;
    setup.config.learner.attempts_per_particle = 4;
    Run {
        setup,
        _files: files,
        _out: out,
    }
}

fn learner(run: &Run) -> Harness<LearnerActor<Otd>> {
    Harness::new(
        LearnerActor::new(&run.setup, Otd::with_order([0, 1, 2]), tiny_prior()).expect("builds"),
    )
}

fn action(run: u64, episode: u32, step: u32) -> Msg {
    Msg::ActionMsg(ActionMsg {
        run,
        episode,
        step,
        action: 0,
        simulations: 64,
        planning_us: 1_000,
        hit_deadline: false,
        missed_deadline: false,
        belief_digest: 0,
        handoff_ns: 0,
        root: Vec::new(),
    })
}

fn observation(run: u64, episode: u32, step: u32, terminal: bool) -> Msg {
    Msg::Observation(Observation {
        run,
        episode,
        step,
        obs: vec![0, 1, 0, 0, 0],
        reward: -1.0,
        terminal,
        source: crate::wire::ObservationSource::Perception,
    })
}

/// The requests among `sent`, each with whether a belief of its step went out just before it.
fn requests(sent: &[Sent]) -> Vec<((u32, u32), bool)> {
    sent.iter()
        .enumerate()
        .filter_map(|(i, s)| match s {
            Sent::Msg(Msg::PlanRequest(r)) => {
                let belief_before = i > 0
                    && matches!(&sent[i - 1], Sent::Belief(b)
                        if crate::transport::BeliefSample::header(b).step == r.step
                            && crate::transport::BeliefSample::header(b).episode == r.episode);
                Some(((r.episode, r.step), belief_before))
            }
            _ => None,
        })
        .collect()
}

fn journal(run: &Run) -> Vec<StepRecord> {
    let fingerprint = journal_fingerprint(&run.setup).expect("fingerprints");
    let (_, records, _) =
        Journal::open(&run.setup.out().join("journal.bin"), fingerprint).expect("opens");
    records
}

fn results_json(run: &Run) -> serde_json::Value {
    let bytes = std::fs::read(run.setup.out().join("results.json")).expect("results written");
    serde_json::from_slice(&bytes).expect("JSON")
}

#[test]
fn the_learner_starts_by_publishing_the_belief_and_asking_for_step_0() {
    let r = run("learn-start", 2);
    let mut h = learner(&r);
    let (flow, sent) = h.start::<NoBelief>().expect("starts");
    assert_eq!(flow, Flow::Continue);
    assert_eq!(requests(&sent), vec![((0, 0), true)]);
}

#[test]
fn a_step_is_journaled_before_learning_and_the_next_step_is_asked_for() {
    let r = run("learn-step", 2);
    let run_id = r.setup.run;
    let mut h = learner(&r);
    h.start::<NoBelief>().expect("starts");
    // The action alone completes nothing.
    let (_, sent) = h
        .messages::<NoBelief>([action(run_id, 0, 0)])
        .expect("takes");
    assert!(sent.is_empty());
    let (flow, sent) = h
        .messages::<NoBelief>([observation(run_id, 0, 0, false)])
        .expect("learns");
    assert_eq!(flow, Flow::Continue);
    assert_eq!(requests(&sent), vec![((0, 1), true)]);
    let records = journal(&r);
    assert_eq!(records.len(), 1, "journaled");
    assert_eq!((records[0].episode, records[0].step), (0, 0));
    assert_eq!(h.core.core().cursor().step, 1);
    // A history sample of the step just learned is ignored.
    let (_, sent) = h
        .messages::<NoBelief>([action(run_id, 0, 0), observation(run_id, 0, 0, false)])
        .expect("ignores");
    assert!(sent.is_empty());
    assert_eq!(journal(&r).len(), 1);
}

#[test]
fn an_invalid_observation_is_rejected_and_never_learned_from() {
    let r = run("learn-reject", 2);
    let run_id = r.setup.run;
    let mut h = learner(&r);
    h.start::<NoBelief>().expect("starts");
    let mut bad = observation(run_id, 0, 0, false);
    if let Msg::Observation(o) = &mut bad {
        o.obs[0] = 999;
    }
    let (_, sent) = h
        .messages::<NoBelief>([action(run_id, 0, 0), bad])
        .expect("rejects");
    assert!(sent.is_empty());
    assert_eq!(h.core.rejected(), 1);
    assert!(journal(&r).is_empty());
}

#[test]
fn the_last_episode_ends_the_run_with_its_summary_and_results() {
    let r = run("learn-end", 2);
    let run_id = r.setup.run;
    let mut h = learner(&r);
    h.start::<NoBelief>().expect("starts");
    let (flow, sent) = h
        .messages::<NoBelief>([action(run_id, 0, 0), observation(run_id, 0, 0, true)])
        .expect("ends episode 0");
    assert_eq!(flow, Flow::Continue);
    let done: Vec<&EpisodeDone> = msgs(&sent)
        .into_iter()
        .filter_map(|m| match m {
            Msg::EpisodeDone(d) => Some(d),
            _ => None,
        })
        .collect();
    assert_eq!(done.len(), 1);
    assert_eq!(
        (done[0].episode, done[0].steps, done[0].ret, done[0].last),
        (0, 1, -1.0, false)
    );
    assert_eq!(requests(&sent), vec![((1, 0), true)], "episode 1 begins");
    let partial = results_json(&r);
    assert_eq!(partial["complete"], false, "episode 0 of 2 is in");
    assert_eq!(partial["runs"][0]["returns"], serde_json::json!([-1.0]));
    let digest_after_0 = h.core.core().belief().digest_hex();
    assert_eq!(partial["belief_digest"], digest_after_0.as_str());
    assert_eq!(partial["runs"][0]["belief_digest"], digest_after_0.as_str());
    let (flow, sent) = h
        .messages::<NoBelief>([action(run_id, 1, 0), observation(run_id, 1, 0, true)])
        .expect("ends the run");
    assert_eq!(flow, Flow::Done);
    assert!(matches!(
        msgs(&sent)[..],
        [Msg::EpisodeDone(EpisodeDone { last: true, .. })]
    ));
    let results = crate::results::ExperimentResults::read_json(r.setup.out().join("results.json"))
        .expect("results written");
    assert_eq!(results.runs[0].returns, vec![-1.0, -1.0]);
    assert_eq!(results.complete, Some(true));
    assert_eq!(
        results.belief_digest,
        Some(h.core.core().belief().digest_hex())
    );
    assert!(r.setup.out().join("timings.json").exists());
}

#[test]
fn a_restarted_learner_replays_its_journal_into_the_same_belief_and_asks_for_the_same_step() {
    let r = run("learn-replay", 2);
    let run_id = r.setup.run;
    let mut first = learner(&r);
    first.start::<NoBelief>().expect("starts");
    let (_, learned) = first
        .messages::<NoBelief>([action(run_id, 0, 0), observation(run_id, 0, 0, false)])
        .expect("learns");
    drop(first);
    let mut second = learner(&r);
    let (flow, sent) = second.start::<NoBelief>().expect("starts replaying");
    assert_eq!(
        flow,
        Flow::Busy,
        "the replay runs in slices, between heartbeats"
    );
    assert!(
        sent.is_empty(),
        "nothing is asked for before the replay is done"
    );
    // The planner's answer to the old learner's request arrives during the replay: kept.
    let (_, sent) = second
        .messages::<NoBelief>([action(run_id, 0, 1)])
        .expect("deferred");
    assert!(sent.is_empty());
    let (flow, replayed) = second.tick::<NoBelief>().expect("replays");
    assert_eq!(flow, Flow::Continue);
    assert_eq!(requests(&replayed), vec![((0, 1), true)]);
    let (_, after) = second
        .messages::<NoBelief>([observation(run_id, 0, 1, false)])
        .expect("completes the step with the deferred action");
    assert_eq!(requests(&after), vec![((0, 2), true)]);
    let digest = |sent: &[Sent]| {
        sent.iter().find_map(|s| match s {
            Sent::Belief(b) => Some(crate::transport::BeliefSample::header(b).digest),
            _ => None,
        })
    };
    assert!(digest(&learned).is_some());
    assert_eq!(digest(&learned), digest(&replayed), "the same belief");
}

/// The freeze of a learner restarted right after it journaled a step: the replay's only
/// record takes longer than a slice to learn, and the slice that ends with it must still
/// finish the replay (ask for the next step, hand over what came meanwhile), not yield with
/// nothing left to do.
#[test]
fn a_replay_whose_last_record_outlasts_its_slice_still_asks_for_the_next_step() {
    let r = run("learn-slow-replay", 2);
    let run_id = r.setup.run;
    let mut first = learner(&r);
    first.start::<NoBelief>().expect("starts");
    first
        .messages::<NoBelief>([action(run_id, 0, 0), observation(run_id, 0, 0, false)])
        .expect("learns");
    drop(first);
    let mut second = learner(&r);
    let (flow, _) = second.start::<NoBelief>().expect("starts replaying");
    assert_eq!(flow, Flow::Busy);
    second
        .messages::<NoBelief>([action(run_id, 0, 1)])
        .expect("deferred");
    // Every clock reading now takes longer than a slice: the update of the one record does.
    second.time.tick_per_read(REPLAY_SLICE * 2);
    let (flow, replayed) = second.tick::<NoBelief>().expect("replays");
    assert_eq!(flow, Flow::Continue, "the replay is done");
    assert_eq!(requests(&replayed), vec![((0, 1), true)]);
    let (_, after) = second
        .messages::<NoBelief>([observation(run_id, 0, 1, false)])
        .expect("completes the step with the deferred action");
    assert_eq!(requests(&after), vec![((0, 2), true)]);
}

#[test]
fn timings_json_covers_the_steps_of_every_start_of_the_run() {
    let r = run("learn-timings", 2);
    let run_id = r.setup.run;
    let mut first = learner(&r);
    first.start::<NoBelief>().expect("starts");
    first
        .messages::<NoBelief>([action(run_id, 0, 0), observation(run_id, 0, 0, true)])
        .expect("ends episode 0");
    drop(first);
    let mut second = learner(&r);
    second.start::<NoBelief>().expect("starts replaying");
    second.tick::<NoBelief>().expect("replays");
    let (flow, _) = second
        .messages::<NoBelief>([action(run_id, 1, 0), observation(run_id, 1, 0, true)])
        .expect("ends the run");
    assert_eq!(flow, Flow::Done);
    let timings: serde_json::Value = serde_json::from_slice(
        &std::fs::read(r.setup.out().join("timings.json")).expect("timings.json"),
    )
    .expect("json");
    let steps: Vec<(u64, u64)> = timings["steps"]
        .as_array()
        .expect("steps")
        .iter()
        .map(|t| {
            (
                t["episode"].as_u64().expect("episode"),
                t["step"].as_u64().expect("step"),
            )
        })
        .collect();
    assert_eq!(
        steps,
        [(0, 0), (1, 0)],
        "the first start's step and the second's"
    );
}

/// A re-request as sent: the repeated plan request's step, the step request's step, and the
/// status line.
type AskSent = ((u32, u32), (u32, u32), String);

/// The re-requests among `sent`.
fn asks(sent: &[Sent]) -> Vec<AskSent> {
    let m = msgs(sent);
    match m[..] {
        [] => vec![],
        [
            Msg::Status(status),
            Msg::PlanRequest(plan),
            Msg::StepRequest(step),
        ] => vec![(
            (plan.episode, plan.step),
            (step.episode, step.step),
            status.text.clone(),
        )],
        _ => panic!("a status, the plan request and a step request expected: {m:?}"),
    }
}

#[test]
fn a_missing_action_is_asked_for_again_after_the_bound_and_not_before() {
    use crate::actors::rerequest::action_bound;
    let r = run("learn-askact", 2);
    let bound = action_bound(r.setup.config.planner.deadline);
    let mut h = learner(&r);
    h.start::<NoBelief>().expect("starts");
    h.time.advance(bound - Duration::from_millis(1));
    let (_, sent) = h.tick::<NoBelief>().expect("ticks");
    assert!(asks(&sent).is_empty(), "not before the bound: {sent:?}");
    h.time.advance(Duration::from_millis(1));
    let (_, sent) = h.tick::<NoBelief>().expect("ticks");
    let got = asks(&sent);
    assert_eq!((got.len(), got[0].0, got[0].1), (1, (0, 0), (0, 0)));
    assert!(got[0].2.contains("step 0: no action for"), "{}", got[0].2);
    assert!(got[0].2.ends_with("asking again"), "{}", got[0].2);
    assert_eq!(h.core.re_requests(), 1);
    // Backoff: the next one only after twice the bound.
    h.time.advance(bound);
    assert!(asks(&h.tick::<NoBelief>().expect("ticks").1).is_empty());
    h.time.advance(bound);
    assert_eq!(asks(&h.tick::<NoBelief>().expect("ticks").1).len(), 1);
    assert_eq!(h.core.re_requests(), 2);
}

#[test]
fn a_missing_observation_is_asked_for_again_two_seconds_after_the_action() {
    use crate::actors::rerequest::OBSERVATION_BOUND;
    let r = run("learn-askobs", 2);
    let run_id = r.setup.run;
    let mut h = learner(&r);
    h.start::<NoBelief>().expect("starts");
    h.time.advance(Duration::from_millis(700));
    h.messages::<NoBelief>([action(run_id, 0, 0)])
        .expect("takes");
    h.time.advance(OBSERVATION_BOUND - Duration::from_millis(1));
    assert!(asks(&h.tick::<NoBelief>().expect("ticks").1).is_empty());
    h.time.advance(Duration::from_millis(1));
    let got = asks(&h.tick::<NoBelief>().expect("ticks").1);
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].1, (0, 0));
    assert!(
        got[0]
            .2
            .contains("step 0: no observation for 2.0 s, asking again"),
        "{}",
        got[0].2
    );
    // The observation comes: the step completes, the next one is watched from its request.
    let (_, sent) = h
        .messages::<NoBelief>([observation(run_id, 0, 0, false)])
        .expect("learns");
    assert_eq!(requests(&sent), vec![((0, 1), true)]);
    h.time.advance(OBSERVATION_BOUND * 2);
    assert!(
        asks(&h.tick::<NoBelief>().expect("ticks").1).is_empty(),
        "step 1 waits for its action, whose bound is longer"
    );
    assert_eq!(h.core.re_requests(), 1);
}

/// Feeds `steps` (episode, step, terminal) to a started learner.
fn feed(h: &mut Harness<LearnerActor<Otd>>, run_id: u64, steps: &[(u32, u32, bool)]) {
    for &(episode, step, terminal) in steps {
        h.messages::<NoBelief>([
            action(run_id, episode, step),
            observation(run_id, episode, step, terminal),
        ])
        .expect("learns");
    }
}

/// A learner started on `r`'s directory, its replay done: (belief digest, returns, records
/// replayed).
fn restarted(r: &Run) -> (u64, Vec<f64>, usize) {
    let mut h = learner(r);
    if h.start::<NoBelief>().expect("starts").0 == Flow::Busy {
        assert_eq!(h.tick::<NoBelief>().expect("replays").0, Flow::Continue);
    }
    let core = h.core.core();
    (
        core.belief().digest(),
        core.returns().to_vec(),
        h.core.replayed(),
    )
}

fn snapshot_files(r: &Run) -> Vec<std::path::PathBuf> {
    [
        crate::store::snapshot::CURRENT,
        crate::store::snapshot::PREVIOUS,
    ]
    .iter()
    .map(|name| r.setup.out().join(name))
    .collect()
}

/// Six steps: episode 0 of four (a snapshot after record 3, every 3, and after record 4, its
/// end), then two of episode 1 (no snapshot: the tail).
fn six_steps(r: &Run) -> (u64, Vec<f64>) {
    let mut h = learner(r);
    h.start::<NoBelief>().expect("starts");
    let steps = [
        (0, 0, false),
        (0, 1, false),
        (0, 2, false),
        (0, 3, true),
        (1, 0, false),
        (1, 1, false),
    ];
    feed(&mut h, r.setup.run, &steps);
    assert_eq!(h.core.settle_snapshots(), 2, "after records 3 and 4");
    let core = h.core.core();
    (core.belief().digest(), core.returns().to_vec())
}

fn snapshot_run(tag: &str) -> Run {
    let mut r = run(tag, 3);
    r.setup.config.learner.snapshot_every = 3;
    r
}

#[test]
fn a_learner_restored_from_a_snapshot_and_the_tail_equals_a_full_replay() {
    let r = snapshot_run("learn-snap");
    let (digest, returns) = six_steps(&r);
    assert_eq!(returns.len(), 1);
    let from_snapshot = restarted(&r);
    assert_eq!(
        from_snapshot,
        (digest, returns.clone(), 2),
        "the snapshot after record 4, then records 5 and 6"
    );
    for file in snapshot_files(&r) {
        std::fs::remove_file(file).expect("removes");
    }
    assert_eq!(restarted(&r), (digest, returns, 6), "the whole journal");
}

#[test]
fn a_snapshot_beyond_a_rewound_journal_is_passed_over_for_the_older_one() {
    let r = snapshot_run("learn-snaprew");
    six_steps(&r);
    // The journal rewound to its first three records (as a resume's rewind would).
    let path = r.setup.out().join("journal.bin");
    let kept = journal(&r)[..3].to_vec();
    std::fs::remove_file(&path).expect("removes");
    let fingerprint = journal_fingerprint(&r.setup).expect("fingerprints");
    let (mut j, _, _) = Journal::open(&path, fingerprint).expect("opens");
    for record in &kept {
        j.append(record).expect("appends");
    }
    drop(j);
    let (digest, returns, replayed) = restarted(&r);
    assert_eq!(replayed, 0, "the older snapshot, after record 3, fits");
    for file in snapshot_files(&r) {
        std::fs::remove_file(file).expect("removes");
    }
    assert_eq!(restarted(&r), (digest, returns, 3), "as a full replay");
}

#[test]
fn a_damaged_snapshot_is_kept_aside_and_the_belief_is_still_exact() {
    let r = snapshot_run("learn-snapbad");
    let (digest, returns) = six_steps(&r);
    let current = &snapshot_files(&r)[0];
    let mut bytes = std::fs::read(current).expect("reads");
    let last = bytes.len() - 1;
    bytes[last] ^= 0x40;
    std::fs::write(current, &bytes).expect("writes");
    assert_eq!(
        restarted(&r),
        (digest, returns, 3),
        "the older snapshot (after record 3) and three records"
    );
    let aside = std::fs::read_dir(r.setup.out())
        .expect("lists")
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains("damaged"))
        .count();
    assert_eq!(aside, 1, "the damaged snapshot is kept aside");
}

#[test]
fn snapshot_every_0_takes_no_snapshot_and_a_restart_replays_everything() {
    let mut r = run("learn-nosnap", 3);
    r.setup.config.learner.snapshot_every = 0;
    let mut h = learner(&r);
    h.start::<NoBelief>().expect("starts");
    feed(
        &mut h,
        r.setup.run,
        &[(0, 0, false), (0, 1, true), (1, 0, false)],
    );
    assert_eq!(h.core.settle_snapshots(), 0);
    assert!(snapshot_files(&r).iter().all(|f| !f.exists()));
    let (digest, returns) = (
        h.core.core().belief().digest(),
        h.core.core().returns().to_vec(),
    );
    assert_eq!(returns.len(), 1);
    drop(h);
    assert_eq!(restarted(&r), (digest, returns, 3));
}

#[test]
fn the_timings_of_a_long_run_keep_only_the_last_steps() {
    let out = tempfile::tempdir().expect("a temp dir");
    let total = TIMINGS_KEPT + 700;
    let steps: Vec<StepTiming> = (0..total)
        .map(|i| StepTiming {
            episode: (i / 20) as u32,
            step: (i % 20) as u32,
            ..StepTiming::default()
        })
        .collect();
    let records: Vec<StepRecord> = steps
        .iter()
        .map(|t| StepRecord {
            episode: t.episode,
            step: t.step,
            action: 0,
            obs: Vec::new(),
            reward: 0.0,
            terminal: t.step == 19,
            simulations: 0,
            hit_deadline: false,
            missed_deadline: false,
            belief_digest: 0,
        })
        .collect();
    let json = serde_json::json!({ "steps": steps });
    std::fs::write(out.path().join("timings.json"), json.to_string()).expect("written");
    let kept = earlier_timings(out.path(), &records);
    assert_eq!(kept.len(), TIMINGS_KEPT);
    assert_eq!(kept.first(), steps.get(700));
    assert_eq!(kept.last(), steps.last());
}

/// The header of the first belief in `sent`.
fn first_belief(sent: &[Sent]) -> Option<crate::wire::BeliefHeader> {
    sent.iter().find_map(|s| match s {
        Sent::Belief(b) => Some(*crate::transport::BeliefSample::header(b)),
        _ => None,
    })
}

#[test]
fn the_belief_is_published_from_its_shared_slot_and_inline_when_the_slots_cannot_be_had() {
    use crate::transport::shared_sets::slot_path;
    let learn_a_step = |r: &Run| {
        let mut l = learner(r);
        let (_, first) = l.start::<NoBelief>().expect("starts");
        let (_, sent) = l
            .messages::<NoBelief>([
                action(r.setup.run, 0, 0),
                observation(r.setup.run, 0, 0, false),
            ])
            .expect("learns");
        (
            first_belief(&first),
            first_belief(&sent),
            l.core.core().belief().digest(),
        )
    };
    let shared = run("slots-ok", 2);
    let (before, after, digest) = learn_a_step(&shared);
    let (before, after) = (before.expect("published"), after.expect("published"));
    assert_eq!(
        (before.sets_slot, after.sets_slot),
        (1, 2),
        "slot 0, then the update's slot 1"
    );
    assert!(after.sets_generation > 0 && after.sets_generation % 2 == 0);

    // A full /dev/shm, as the learner meets it: slot 0's name is taken by a directory.
    let blocked = run("slots-no", 2);
    std::fs::create_dir(slot_path(&blocked.setup.prefix, 0)).expect("blocks the slot");
    let (before, after, blocked_digest) = learn_a_step(&blocked);
    std::fs::remove_dir(slot_path(&blocked.setup.prefix, 0)).expect("unblocks");
    let (before, after) = (before.expect("published"), after.expect("published"));
    assert_eq!(
        (before.sets_slot, after.sets_slot),
        (0, 0),
        "the sets inline"
    );
    assert!(
        after.payload_bytes > before.payload_bytes / 2,
        "with their weights"
    );
    assert_eq!(blocked_digest, digest, "the same belief either way");
}
