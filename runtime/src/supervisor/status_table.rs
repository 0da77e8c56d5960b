//! The human table of `robrl status`: one header line (supervisor, run, phase), one line per
//! actor in start order, then the position, the recent returns and the belief digest. A pure
//! function of a [`ServiceStatus`]; absent values are `-`.

use super::status::ServiceStatus;

/// The human table of `robrl status`.
pub fn render(status: &ServiceStatus) -> String {
    let episodes = status
        .run
        .episodes
        .map_or_else(|| "unbounded".to_owned(), |n| n.to_string());
    let word = |value: serde_json::Result<serde_json::Value>| {
        value
            .ok()
            .and_then(|v| v.as_str().map(str::to_owned))
            .unwrap_or_default()
    };
    let mut text = format!(
        "robrl up (pid {}, up {:.0} s) on {}: {} seed {}, {}{}\n",
        status.supervisor.pid,
        status.supervisor.uptime_s,
        status.run.out.display(),
        status.run.domain,
        status.run.seed,
        word(serde_json::to_value(status.phase)),
        if status.ready { ", ready" } else { "" }
    );
    if let Some(what) = &status.preparing {
        text.push_str(&format!("preparing: {what}\n"));
    }
    text.push_str(&format!(
        "{:<12} {:>8} {:<11} {:>10} {:>8}\n",
        "actor", "pid", "state", "uptime_s", "restarts"
    ));
    for actor in &status.actors {
        let pid = actor.pid.map_or_else(|| "-".to_owned(), |p| p.to_string());
        let uptime = actor
            .uptime_s
            .map_or_else(|| "-".to_owned(), |u| format!("{u:.1}"));
        let state = word(serde_json::to_value(actor.state));
        text.push_str(&format!(
            "{:<12} {:>8} {:<11} {:>10} {:>8}\n",
            actor.name, pid, state, uptime, actor.restarts
        ));
    }
    let position = match (status.episode, status.step) {
        (Some(e), Some(s)) => format!("episode {} step {s}", e + 1),
        _ => "no step yet".to_owned(),
    };
    let returns: Vec<String> = status
        .recent_returns
        .iter()
        .map(|r| format!("{r:.2}"))
        .collect();
    text.push_str(&format!(
        "{position} (episodes done {}/{episodes}), {} restart(s), {} deadline miss(es)\n",
        status.episodes_done, status.restarts, status.deadline_misses
    ));
    text.push_str(&format!("recent returns: [{}]\n", returns.join(", ")));
    let snapshot = status.snapshot_records.map_or_else(
        || "no belief snapshot yet".to_owned(),
        |n| format!("the newest belief snapshot covers {n} journal record(s)"),
    );
    text.push_str(&format!(
        "belief digest: {}; {snapshot}\n",
        status.belief_digest.as_deref().unwrap_or("-")
    ));
    if let Some(escalation) = &status.last_escalation {
        text.push_str(&format!("last escalation: {escalation}\n"));
    }
    text
}
