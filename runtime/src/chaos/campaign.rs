//! The campaign itself: the undisturbed reference run, the plan, the disturbed run under its
//! faults, and the comparison.
//!
//! Guarantees: both runs are the same `robrl up` command (the campaign's config, only `--out`
//! differs); a fault strikes only processes of the disturbed run; every fault's moment is taken
//! from the journal of the disturbed run itself; the disturbed run is stopped, reported frozen
//! and compared no further once it goes `frozen_after` without a new journal record; the
//! campaign's own SIGINT/SIGTERM stops everything it started and returns
//! [`ChaosError::Interrupted`].

use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use nix::sys::signal::Signal;

use super::ChaosError;
use super::args::CampaignSpec;
use super::child::{UpChild, log_path, log_tail};
use super::plan::{FaultKind, Moment, Plan, PlanSpec};
use super::procs::ActorProc;
use super::progress::Watcher;
use super::summary::{
    CampaignReport, DigestCheck, FaultOutcome, Frozen, RECOVERY_MEASURE, ReferenceSummary, Stats,
    Victim, per_actor,
};

/// How often the journal is looked at.
const POLL: Duration = Duration::from_millis(1);
/// How often `/proc` is scanned while a fault waits or a recovery is measured.
const SCAN: Duration = Duration::from_millis(3);
/// The actors of a run whose resolved config names none.
const DEFAULT_ACTORS: [&str; 5] = ["world", "perception", "controller", "planner", "learner"];

/// Runs the campaign `spec` with `exe` as the `robrl` binary; `interrupt` is set by SIGINT.
pub fn run(
    spec: &CampaignSpec,
    exe: &Path,
    interrupt: &AtomicBool,
) -> Result<CampaignReport, ChaosError> {
    let io = |path: &Path| {
        let path = path.to_owned();
        move |source| ChaosError::Io { path, source }
    };
    std::fs::create_dir_all(&spec.out).map_err(io(&spec.out))?;
    for run in ["reference", "chaos"] {
        // The campaign's own run directories start empty (no earlier run to resume or set aside).
        let dir = spec.out.join(run);
        if dir.exists() {
            std::fs::remove_dir_all(&dir).map_err(io(&dir))?;
        }
    }
    let config = write_campaign_config(spec)?;
    say(&format!(
        "chaos: reference run (robrl up {}) into {}",
        spec.up_args().join(" "),
        spec.out.join("reference").display()
    ));
    let reference = reference_run(spec, exe, &config, interrupt)?;
    let actors = actors_of(&spec.out.join("reference").join("config.toml"));
    let plan = Plan::draw(&PlanSpec {
        seed: spec.seed,
        kills: spec.kills,
        hangs: spec.hangs,
        pairs: spec.pairs,
        actors: actors.clone(),
        steps: reference.summary.steps,
    });
    say(&format!(
        "chaos: reference done: {} steps in {:.1} s (median step {} ms); disturbed run with {} fault(s) into {}",
        reference.summary.steps,
        reference.summary.steps_s,
        reference.summary.median_step_ms,
        plan.faults.len(),
        spec.out.join("chaos").display()
    ));
    let mut disturbed = Disturbed::run(spec, exe, &config, &plan, &reference.summary, interrupt)?;
    let chaos_dir = spec.out.join("chaos");
    back_up(&mut disturbed.outcomes, &chaos_dir);
    let chaos_returns = returns(&chaos_dir.join("results.json"));
    let measured = |f: fn(&FaultOutcome) -> Option<u64>, hangs: bool| -> Vec<u64> {
        disturbed
            .outcomes
            .iter()
            .filter(|o| matches!(o.planned.kind, FaultKind::Hang { .. }) == hangs)
            .filter_map(f)
            .collect()
    };
    Ok(CampaignReport {
        run: format!("robrl up {}", spec.up_args().join(" ")),
        seed: spec.seed,
        reference: reference.summary,
        recovery_measure: RECOVERY_MEASURE,
        recovery: Stats::of(&measured(|o| o.flow_ms, false)),
        respawn: Stats::of(&measured(|o| o.respawn_ms, false)),
        back_up: Stats::of(&measured(|o| o.back_up_ms, false)),
        hang_detection: Stats::of(&measured(|o| o.detected_ms, true)),
        hang_recovery: Stats::of(&measured(|o| o.flow_ms, true)),
        per_actor: per_actor(&disturbed.outcomes, &actors),
        faults: disturbed.outcomes,
        completed: disturbed.status.is_some_and(|s| s.success()) && chaos_returns.is_some(),
        exit: match (disturbed.status, &disturbed.frozen) {
            (_, Some(_)) => "stopped by the campaign".to_owned(),
            (Some(status), None) => status.to_string(),
            (None, None) => "not reaped".to_owned(),
        },
        frozen: disturbed.frozen,
        orphans_killed: disturbed.orphans,
        reference_returns: reference.returns,
        chaos_returns,
        belief_digest: DigestCheck {
            reference: final_digest(&spec.out.join("reference")),
            chaos: final_digest(&chaos_dir),
        },
    })
}

/// The wall clock in nanoseconds since the Unix epoch (the event log's stamps).
fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Fills every struck fault's [`FaultOutcome::back_up_ms`] from the disturbed run's event log:
/// the first signal to the latest of its victims' replacements' first heartbeat (a `ready`
/// event of the victim's role from another pid, after the signal).
fn back_up(outcomes: &mut [FaultOutcome], run: &Path) {
    let log = run.join(crate::supervisor::events::EVENTS);
    let Ok(events) = crate::supervisor::events::read(&log) else {
        return;
    };
    for outcome in outcomes
        .iter_mut()
        .filter(|o| o.struck_at_records.is_some())
    {
        let since = outcome.struck_wall_ns;
        let ready = |victim: &Victim| {
            events
                .iter()
                .find(|e| {
                    e.kind == "ready"
                        && e.wall_ns >= since
                        && e.actor.as_deref() == Some(victim.role.as_str())
                        && e.pid
                            .is_some_and(|pid| i64::from(pid) != i64::from(victim.pid))
                })
                .map(|e| e.wall_ns)
        };
        let latest: Option<Vec<u64>> = outcome.victims.iter().map(ready).collect();
        outcome.back_up_ms = latest
            .and_then(|all| all.into_iter().max())
            .map(|at| at.saturating_sub(since) / 1_000_000);
    }
}

/// Prints a progress line (stdout; a closed pipe is not an error).
fn say(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stdout().lock(), "{line}");
}

/// The user's config (or the embedded default) with `supervisor.max_restarts` set, written to
/// `<out>/campaign.toml`.
fn write_campaign_config(spec: &CampaignSpec) -> Result<PathBuf, ChaosError> {
    let text = match &spec.config {
        Some(path) => std::fs::read_to_string(path).map_err(|source| ChaosError::Io {
            path: path.clone(),
            source,
        })?,
        None => crate::config::DEFAULT_TOML.to_owned(),
    };
    let shown = spec
        .config
        .clone()
        .unwrap_or_else(|| PathBuf::from("deploy/robrl.toml"));
    let mut table: toml::Table = text.parse().map_err(|source| ChaosError::ConfigParse {
        path: shown.clone(),
        source,
    })?;
    let supervisor = table
        .entry("supervisor")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    let Some(supervisor) = supervisor.as_table_mut() else {
        return Err(ChaosError::ConfigShape { path: shown });
    };
    supervisor.insert(
        "max_restarts".to_owned(),
        toml::Value::Integer(i64::from(spec.max_restarts)),
    );
    let path = spec.out.join("campaign.toml");
    let text = toml::to_string(&table).map_err(|source| ChaosError::ConfigWrite { source })?;
    std::fs::write(&path, text).map_err(|source| ChaosError::Io {
        path: path.clone(),
        source,
    })?;
    Ok(path)
}

/// The actor names of a resolved config's `actors.start`.
fn actors_of(resolved: &Path) -> Vec<String> {
    let names = std::fs::read_to_string(resolved)
        .ok()
        .and_then(|text| text.parse::<toml::Table>().ok())
        .and_then(|t| {
            t.get("actors")?
                .get("start")?
                .as_array()?
                .iter()
                .map(|v| v.as_str().map(str::to_owned))
                .collect::<Option<Vec<_>>>()
        });
    names.unwrap_or_else(|| DEFAULT_ACTORS.map(String::from).to_vec())
}

/// `runs[0].returns` of a results.json.
pub fn returns(path: &Path) -> Option<Vec<f64>> {
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(path).ok()?).ok()?;
    json.pointer("/runs/0/returns")?
        .as_array()?
        .iter()
        .map(serde_json::Value::as_f64)
        .collect()
}

/// The final belief digest a run wrote: `belief_digest` of its `results.json` (top level, or
/// `runs/0` as `robrl experiment` writes it), as the 16 hex digits it holds.
pub fn final_digest(dir: &Path) -> Option<String> {
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("results.json")).ok()?).ok()?;
    ["/belief_digest", "/runs/0/belief_digest"]
        .iter()
        .find_map(|p| json.pointer(p))
        .map(|v| v.as_str().map_or_else(|| v.to_string(), str::to_owned))
}

/// The undisturbed run.
struct Reference {
    summary: ReferenceSummary,
    returns: Vec<f64>,
}

fn reference_run(
    spec: &CampaignSpec,
    exe: &Path,
    config: &Path,
    interrupt: &AtomicBool,
) -> Result<Reference, ChaosError> {
    let out = spec.out.join("reference");
    let log = log_path(&spec.out, "reference");
    let mut child = UpChild::spawn(exe, config, &out, &spec.up_args(), &log).map_err(|source| {
        ChaosError::Io {
            path: exe.to_owned(),
            source,
        }
    })?;
    let mut watcher = Watcher::new(out.join("journal.bin"));
    let started = Instant::now();
    let status = loop {
        if interrupt.load(Ordering::Relaxed) {
            return Err(ChaosError::Interrupted);
        }
        let now = Instant::now();
        watcher.poll(now);
        if let Some(status) = child.exited() {
            break status;
        }
        // The prior may train before the first step: the bound counts from the first record.
        if watcher
            .last_growth()
            .is_some_and(|last| now.duration_since(last) > spec.frozen_after)
        {
            child.stop();
            return Err(ChaosError::ReferenceFrozen {
                secs: spec.frozen_after.as_secs(),
                log,
            });
        }
        std::thread::sleep(POLL);
    };
    watcher.poll(Instant::now());
    let wall_s = started.elapsed().as_secs_f64();
    drop(child);
    if status.code() == Some(2) {
        return Err(ChaosError::Refused {
            line: log_tail(&log, 1),
        });
    }
    if !status.success() {
        return Err(ChaosError::Reference {
            status: status.to_string(),
            tail: log_tail(&log, 5),
            log,
        });
    }
    let steps = watcher.records();
    if steps == 0 {
        return Err(ChaosError::NoSteps { log });
    }
    let returns = returns(&out.join("results.json")).ok_or_else(|| ChaosError::NoResults {
        path: out.join("results.json"),
    })?;
    Ok(Reference {
        summary: ReferenceSummary {
            steps,
            wall_s,
            steps_s: match (watcher.reached(1), watcher.last_growth()) {
                (Some(first), Some(last)) => last.duration_since(first).as_secs_f64(),
                _ => 0.0,
            },
            median_step_ms: Stats::of(&watcher.intervals_ms()).median_ms.unwrap_or(0),
        },
        returns,
    })
}

/// A fault whose recovery is still being measured.
struct Open {
    /// Index into the outcomes.
    index: usize,
    struck: Instant,
    /// The victims' roles and pids, and whether a new process of each role was seen.
    victims: Vec<(String, i32, bool)>,
    /// Hangs: when the stopped process is to be continued.
    hang_until: Option<Instant>,
    hang_gone: bool,
}

/// The disturbed run.
struct Disturbed {
    outcomes: Vec<FaultOutcome>,
    status: Option<ExitStatus>,
    frozen: Option<Frozen>,
    orphans: usize,
}

impl Disturbed {
    fn run(
        spec: &CampaignSpec,
        exe: &Path,
        config: &Path,
        plan: &Plan,
        reference: &ReferenceSummary,
        interrupt: &AtomicBool,
    ) -> Result<Disturbed, ChaosError> {
        let out = spec.out.join("chaos");
        let log = log_path(&spec.out, "chaos");
        let mut child =
            UpChild::spawn(exe, config, &out, &spec.up_args(), &log).map_err(|source| {
                ChaosError::Io {
                    path: exe.to_owned(),
                    source,
                }
            })?;
        let mut watcher = Watcher::new(out.join("journal.bin"));
        let mut outcomes: Vec<FaultOutcome> = plan
            .faults
            .iter()
            .map(|f| FaultOutcome {
                planned: f.clone(),
                struck_at_records: None,
                at_s: 0.0,
                victims: Vec::new(),
                flow_ms: None,
                respawn_ms: None,
                struck_wall_ns: 0,
                back_up_ms: None,
                detected_ms: None,
                continued: false,
            })
            .collect();
        let mut open: Vec<Open> = Vec::new();
        let mut next = 0;
        let mut last_scan: Option<Instant> = None;
        let mut procs: Vec<ActorProc> = Vec::new();
        let started = Instant::now();
        let mut frozen = None;
        loop {
            if interrupt.load(Ordering::Relaxed) {
                return Err(ChaosError::Interrupted);
            }
            let now = Instant::now();
            if watcher.poll(now) && !open.is_empty() {
                // Records of steps already in flight do not count: data flows again once a
                // new process of every victim's role is up (or a hung one was continued).
                procs = child.run().scan();
                last_scan = Some(now);
                track(&mut open, &mut outcomes, &procs, child.run(), now);
                for o in &open {
                    let outcome = &mut outcomes[o.index];
                    if outcome.respawn_ms.is_some() || outcome.continued {
                        outcome.flow_ms.get_or_insert(ms(now - o.struck));
                    }
                }
            }
            if child.exited().is_some() {
                break;
            }
            let silent = now - watcher.last_growth().unwrap_or(started);
            if silent > spec.frozen_after {
                let last = outcomes
                    .iter()
                    .rev()
                    .find(|o| o.struck_at_records.is_some());
                frozen = Some(Frozen {
                    records: watcher.records(),
                    silent_s: silent.as_secs(),
                    last_fault: last.map(|o| o.planned.kind.label()),
                });
                break;
            }
            let due = plan.faults.get(next).and_then(|f| {
                let reached = watcher.reached(f.step)?;
                Some(reached + delay(f.moment, reference.median_step_ms))
            });
            let due_now = due.is_some_and(|at| now >= at);
            if (due_now || !open.is_empty()) && last_scan.is_none_or(|t| now - t >= SCAN) {
                procs = child.run().scan();
                last_scan = Some(now);
                track(&mut open, &mut outcomes, &procs, child.run(), now);
            }
            if due_now {
                let fault = &plan.faults[next];
                if let Some(o) = strike(&fault.kind, &procs, child.run(), spec.hang) {
                    let outcome = &mut outcomes[next];
                    outcome.struck_at_records = Some(watcher.records());
                    outcome.at_s = started.elapsed().as_secs_f64();
                    outcome.struck_wall_ns = wall_ns();
                    outcome.victims = o
                        .victims
                        .iter()
                        .map(|(role, pid, _)| Victim {
                            role: role.clone(),
                            pid: *pid,
                        })
                        .collect();
                    say(&progress_line(next, plan.faults.len(), fault, outcome));
                    open.push(Open { index: next, ..o });
                    next += 1;
                    last_scan = None;
                }
            }
            std::thread::sleep(POLL);
        }
        // Stopped actors are continued before the run is stopped or swept.
        for o in &open {
            if o.hang_until.is_some() && !o.hang_gone {
                let (role, pid, _) = &o.victims[0];
                child.run().signal(*pid, role, Signal::SIGCONT);
            }
        }
        let (status, orphans) = if frozen.is_some() {
            say(&format!(
                "chaos: FROZEN: no journal record for {} s; stopping the run",
                spec.frozen_after.as_secs()
            ));
            (child.stop(), 0)
        } else {
            // robrl up reaps its actors before it exits: any left are orphans.
            let orphans = child.run().kill_all();
            (child.exited(), orphans)
        };
        Ok(Disturbed {
            outcomes,
            status,
            frozen,
            orphans,
        })
    }
}

fn ms(d: Duration) -> u64 {
    u64::try_from(d.as_millis()).unwrap_or(u64::MAX)
}

/// How long after its step's record a fault strikes.
fn delay(moment: Moment, median_step_ms: u64) -> Duration {
    match moment {
        Moment::AfterJournal => Duration::ZERO,
        Moment::MidStep { permille } => {
            Duration::from_millis(median_step_ms * u64::from(permille) / 1000)
        }
    }
}

/// Strikes `kind` if its victims are alive; `None` (try again later) if one is not.
fn strike(
    kind: &FaultKind,
    procs: &[ActorProc],
    run: &super::procs::Run,
    hang: Duration,
) -> Option<Open> {
    let alive = |role: &str| procs.iter().find(|p| p.role == role).map(|p| p.pid);
    let victims: Vec<(String, i32)> = kind
        .victims()
        .iter()
        .map(|role| alive(role).map(|pid| ((*role).to_owned(), pid)))
        .collect::<Option<_>>()?;
    let struck = Instant::now();
    let mut hit = Vec::new();
    for (i, (role, pid)) in victims.iter().enumerate() {
        if let (1, FaultKind::Pair { gap_ms, .. }) = (i, kind) {
            std::thread::sleep(Duration::from_millis(*gap_ms));
        }
        let signal = match kind {
            FaultKind::Hang { .. } => Signal::SIGSTOP,
            _ => Signal::SIGKILL,
        };
        if run.signal(*pid, role, signal) {
            hit.push((role.clone(), *pid, false));
        }
    }
    if hit.is_empty() {
        return None;
    }
    Some(Open {
        index: 0,
        struck,
        victims: hit,
        hang_until: matches!(kind, FaultKind::Hang { .. }).then(|| struck + hang),
        hang_gone: false,
    })
}

/// Updates the open measurements from a fresh scan; closes the finished ones.
fn track(
    open: &mut Vec<Open>,
    outcomes: &mut [FaultOutcome],
    procs: &[ActorProc],
    run: &super::procs::Run,
    now: Instant,
) {
    for o in open.iter_mut() {
        let outcome = &mut outcomes[o.index];
        for (role, pid, respawned) in o.victims.iter_mut() {
            *respawned |= procs.iter().any(|p| p.role == *role && p.pid != *pid);
        }
        if outcome.respawn_ms.is_none() && o.victims.iter().all(|v| v.2) {
            outcome.respawn_ms = Some(ms(now - o.struck));
        }
        if let Some(until) = o.hang_until {
            let (role, pid, _) = &o.victims[0];
            if !o.hang_gone && !procs.iter().any(|p| p.pid == *pid) {
                o.hang_gone = true;
                if !outcome.continued {
                    outcome.detected_ms = Some(ms(now - o.struck));
                }
            }
            if !o.hang_gone && !outcome.continued && now >= until {
                outcome.continued = run.signal(*pid, role, Signal::SIGCONT);
                o.hang_gone = true;
                say(&format!(
                    "chaos:   {role} (pid {pid}) still stopped after the hang time: SIGCONT"
                ));
            }
        }
    }
    open.retain(|o| {
        let outcome = &outcomes[o.index];
        let hang_done = o.hang_until.is_none() || o.hang_gone;
        let replaced = outcome.respawn_ms.is_some() || outcome.continued;
        !(outcome.flow_ms.is_some() && replaced && hang_done)
    });
}

fn progress_line(i: usize, n: usize, fault: &super::plan::Fault, o: &FaultOutcome) -> String {
    let when = match fault.moment {
        Moment::AfterJournal => "after its record".to_owned(),
        Moment::MidStep { permille } => format!("{permille}\u{2030} into the step"),
    };
    let pids: Vec<String> = o
        .victims
        .iter()
        .map(|v| format!("{} pid {}", v.role, v.pid))
        .collect();
    format!(
        "chaos: [{:7.2} s] fault {}/{n}: {} at step {} ({when}; struck at {} records): {}",
        o.at_s,
        i + 1,
        fault.kind.label(),
        fault.step,
        o.struck_at_records.unwrap_or(0),
        pids.join(", ")
    )
}
