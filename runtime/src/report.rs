//! Text tables of learning curves: one row per episode, one column per
//! results set (agent), each cell `mean ± stderr` with two decimals, and a
//! final `mean` row over all episodes.
//!
//! The final row shows the mean of the per-episode means and, after `±`,
//! the standard error over runs of each run's average return (see
//! [`ExperimentResults::overall`]).
//!
//! [`episodes_to_reach`] and [`optimum_table`] measure sample efficiency: the first episode at
//! which an agent's mean curve, averaged over a trailing window ([`smoothing_window`]), comes
//! within a fraction of the optimum (90 %: within 10 % of it).

use crate::results::ExperimentResults;

/// Episodes of the trailing window a curve of `episodes` episodes is averaged over before it is
/// compared with the optimum: `episodes / 20`, from 1 to 50 (1 for the paper's 10- and
/// 20-episode curves, 50 for thousands of episodes).
pub fn smoothing_window(episodes: usize) -> usize {
    (episodes / 20).clamp(1, 50)
}

/// The 1-based first episode `e` (at least the window's length) at which the mean of the
/// per-episode means over episodes `e - w + 1 ..= e` reaches `fraction` of `optimum`
/// (`optimum - (1 - fraction) * |optimum|`), with `w` the [`smoothing_window`]; `None` if it
/// never does.
pub fn episodes_to_reach(
    results: &ExperimentResults,
    optimum: f64,
    fraction: f64,
) -> Option<usize> {
    let mean = &results.mean;
    let window = smoothing_window(mean.len());
    let target = optimum - (1.0 - fraction) * optimum.abs();
    let mut sum: f64 = mean.iter().take(window).sum();
    if mean.len() < window {
        return None;
    }
    for end in window..=mean.len() {
        if end > window {
            sum += mean[end - 1] - mean[end - 1 - window];
        }
        if sum / window as f64 >= target {
            return Some(end);
        }
    }
    None
}

/// A markdown table, one row per results set with its optimum: the episodes each needs to reach
/// 90 % and 95 % of the optimum ([`episodes_to_reach`], `never` past its last episode), and the
/// mean of its last window of episodes.
pub fn optimum_table(rows: &[(&ExperimentResults, f64)]) -> String {
    let mut grid = vec![vec![
        "agent".to_string(),
        "truth".to_string(),
        "episodes".to_string(),
        "optimum".to_string(),
        "episodes to 90 %".to_string(),
        "episodes to 95 %".to_string(),
        "last window mean".to_string(),
    ]];
    for (results, optimum) in rows {
        let reach = |fraction| {
            episodes_to_reach(results, *optimum, fraction)
                .map_or_else(|| "never".to_string(), |e| e.to_string())
        };
        let n = results.episodes();
        let window = smoothing_window(n);
        let last = if n == 0 {
            "-".to_string()
        } else {
            let tail = &results.mean[n.saturating_sub(window)..];
            format!(
                "{} (last {window})",
                two_decimals(tail.iter().sum::<f64>() / tail.len() as f64)
            )
        };
        let truth: Vec<String> = results.truth.iter().map(u32::to_string).collect();
        grid.push(vec![
            results.agent.clone(),
            truth.join(","),
            n.to_string(),
            format!("{optimum:.3}"),
            reach(0.90),
            reach(0.95),
            last,
        ]);
    }
    let mut out = render_markdown_plain(&grid);
    out.push('\n');
    out
}

/// The episodes a long curve's table shows: 1, 2, 5, 10, 20, 50, ... and the last.
pub fn log_spaced_episodes(episodes: usize) -> Vec<usize> {
    let mut list = Vec::new();
    let mut decade = 1usize;
    while decade <= episodes {
        for k in [1, 2, 5] {
            if k * decade <= episodes {
                list.push(k * decade);
            }
        }
        decade = decade.saturating_mul(10);
    }
    if list.last() != Some(&episodes) && episodes > 0 {
        list.push(episodes);
    }
    list
}

/// Plain-text, space-aligned table (for terminals and logs).
pub fn episode_table(results: &[&ExperimentResults]) -> String {
    let grid = build_grid(results, None);
    let widths = column_widths(&grid);
    let mut out = String::new();
    for (i, row) in grid.iter().enumerate() {
        let line: Vec<String> = row
            .iter()
            .enumerate()
            .map(|(c, cell)| {
                if c == 0 {
                    format!("{cell:<w$}", w = widths[c])
                } else {
                    format!("{cell:>w$}", w = widths[c])
                }
            })
            .collect();
        out.push_str(line.join("  ").trim_end());
        out.push('\n');
        // Rule under the header and above the final "mean" row.
        if i == 0 || i + 2 == grid.len() {
            let total = widths.iter().sum::<usize>() + 2 * widths.len().saturating_sub(1);
            out.push_str(&"-".repeat(total));
            out.push('\n');
        }
    }
    out
}

/// GitHub-flavoured markdown table over all episodes (for the README).
pub fn markdown_table(results: &[&ExperimentResults]) -> String {
    render_markdown(&build_grid(results, None))
}

/// Markdown table restricted to the given 1-based `episodes` (e.g.
/// `[1, 10, 20, 50, 100]` to keep a long curve readable). The final `mean`
/// row still covers all episodes. Episodes past a column's length show `-`.
pub fn markdown_table_episodes(results: &[&ExperimentResults], episodes: &[usize]) -> String {
    render_markdown(&build_grid(results, Some(episodes)))
}

/// A markdown table of `grid` (its first row the header) with no bold last row.
fn render_markdown_plain(grid: &[Vec<String>]) -> String {
    let widths = column_widths(grid);
    let mut out = String::new();
    for (i, row) in grid.iter().enumerate() {
        let cells: Vec<String> = row
            .iter()
            .enumerate()
            .map(|(c, cell)| format!("{cell:>w$}", w = widths[c]))
            .collect();
        out.push_str(&format!("| {} |\n", cells.join(" | ")));
        if i == 0 {
            let seps: Vec<String> = widths
                .iter()
                .map(|&w| format!("{}:", "-".repeat(w.max(3) - 1)))
                .collect();
            out.push_str(&format!("| {} |\n", seps.join(" | ")));
        }
    }
    out
}

fn render_markdown(grid: &[Vec<String>]) -> String {
    let widths = column_widths(grid);
    let mut out = String::new();
    let fmt_row = |row: &[String]| {
        let cells: Vec<String> = row
            .iter()
            .enumerate()
            .map(|(c, cell)| {
                let cell = cell.replace('|', "\\|");
                if c == 0 {
                    format!("{cell:<w$}", w = widths[c])
                } else {
                    format!("{cell:>w$}", w = widths[c])
                }
            })
            .collect();
        format!("| {} |\n", cells.join(" | "))
    };
    for (i, row) in grid.iter().enumerate() {
        let mut row = row.clone();
        if i + 1 == grid.len() && i > 0 {
            row[0] = format!("**{}**", row[0]);
        }
        out.push_str(&fmt_row(&row));
        if i == 0 {
            let seps: Vec<String> = widths
                .iter()
                .enumerate()
                .map(|(c, &w)| {
                    let w = w.max(3);
                    if c == 0 {
                        format!(":{}", "-".repeat(w - 1))
                    } else {
                        format!("{}:", "-".repeat(w - 1))
                    }
                })
                .collect();
            out.push_str(&format!("| {} |\n", seps.join(" | ")));
        }
    }
    out
}

/// Header row, episode rows, then the "mean" row. Column 0 is the episode.
fn build_grid(results: &[&ExperimentResults], episodes: Option<&[usize]>) -> Vec<Vec<String>> {
    let same_domain = results.windows(2).all(|w| w[0].domain == w[1].domain);
    let mut header = vec!["episode".to_string()];
    header.extend(results.iter().map(|r| {
        if same_domain {
            r.agent.clone()
        } else {
            format!("{}/{}", r.domain, r.agent)
        }
    }));
    let mut grid = vec![header];
    let max_episodes = results.iter().map(|r| r.episodes()).max().unwrap_or(0);
    let rows: Vec<usize> = match episodes {
        Some(list) => list.to_vec(),
        None => (1..=max_episodes).collect(),
    };
    for e in rows {
        let mut row = vec![e.to_string()];
        row.extend(results.iter().map(|r| match e.checked_sub(1) {
            Some(i) if i < r.episodes() => cell(r.mean[i], r.stderr[i]),
            _ => "-".to_string(),
        }));
        grid.push(row);
    }
    let mut last = vec!["mean".to_string()];
    last.extend(results.iter().map(|r| {
        if r.episodes() == 0 {
            "-".to_string()
        } else {
            let (m, s) = r.overall();
            cell(m, s)
        }
    }));
    grid.push(last);
    grid
}

fn cell(mean: f64, stderr: f64) -> String {
    format!("{} ± {}", two_decimals(mean), two_decimals(stderr))
}

/// `{:.2}` without a negative zero.
fn two_decimals(v: f64) -> String {
    let s = format!("{v:.2}");
    if s == "-0.00" { "0.00".to_string() } else { s }
}

fn column_widths(grid: &[Vec<String>]) -> Vec<usize> {
    let cols = grid.first().map_or(0, Vec::len);
    (0..cols)
        .map(|c| {
            grid.iter()
                .map(|row| row[c].chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::results::RunResult;

    fn results(agent: &str, runs: &[&[f64]]) -> ExperimentResults {
        ExperimentResults::from_runs(
            "tiger",
            agent,
            vec![0],
            serde_json::json!({}),
            runs.iter()
                .enumerate()
                .map(|(i, r)| RunResult {
                    seed: i as u64,
                    returns: r.to_vec(),
                    belief_digest: None,
                })
                .collect(),
        )
        .unwrap()
    }

    #[test]
    fn plain_table_has_numbers_and_alignment() {
        // a: episode 1 -> 1,3 mean 2 se 1; episode 2 -> 10,10 mean 10 se 0
        let a = results("bapomcp", &[&[1.0, 10.0], &[3.0, 10.0]]);
        // b: single run -> se 0; -0.001 must print as 0.00
        let b = results("pomcp-prior", &[&[-5.25, -0.001]]);
        let t = episode_table(&[&a, &b]);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines.len(), 6, "{t}");
        assert!(lines[0].starts_with("episode"));
        assert!(lines[0].contains("bapomcp") && lines[0].contains("pomcp-prior"));
        assert!(lines[1].chars().all(|c| c == '-'));
        assert!(lines[2].starts_with('1'));
        assert!(lines[2].contains("2.00 ± 1.00"), "{t}");
        assert!(lines[2].contains("-5.25 ± 0.00"), "{t}");
        assert!(lines[3].contains("10.00 ± 0.00"), "{t}");
        assert!(lines[3].contains(" 0.00 ± 0.00"), "{t}");
        assert!(!t.contains("-0.00"), "{t}");
        assert!(lines[5].starts_with("mean"));
        // a per-run averages 5.5, 6.5 -> mean 6, se 0.5
        assert!(lines[5].contains("6.00 ± 0.50"), "{t}");
        // b mean of -5.25, -0.001 = -2.6255
        assert!(lines[5].contains("-2.63 ± 0.00"), "{t}");
        // Right-aligned columns: every data line has the same char width.
        let w = lines[0].chars().count();
        for l in [lines[2], lines[3], lines[5]] {
            assert_eq!(l.chars().count(), w, "{t}");
        }
    }

    #[test]
    fn markdown_table_shape() {
        let a = results("bapomcp", &[&[1.0, 10.0], &[3.0, 10.0]]);
        let b = results("pomcp", &[&[4.0, 4.0, 4.0]]);
        let md = markdown_table(&[&a, &b]);
        let lines: Vec<&str> = md.lines().collect();
        assert_eq!(lines.len(), 2 + 3 + 1, "{md}");
        for l in &lines {
            assert!(l.starts_with("| ") && l.ends_with(" |"), "{md}");
            assert_eq!(l.matches(" | ").count(), 2, "{md}");
        }
        assert!(lines[1].starts_with("| :--"), "{md}");
        assert!(lines[2].contains("2.00 ± 1.00") && lines[2].contains("4.00 ± 0.00"));
        // a has only two episodes.
        assert!(lines[4].contains(" - |"), "{md}");
        assert!(lines[5].starts_with("| **mean**"), "{md}");

        let sel = markdown_table_episodes(&[&a, &b], &[2]);
        let lines: Vec<&str> = sel.lines().collect();
        assert_eq!(lines.len(), 4, "{sel}");
        assert!(lines[2].contains("10.00 ± 0.00"), "{sel}");
    }

    #[test]
    fn episodes_to_reach_uses_the_trailing_window() {
        // Ten episodes: a window of one, the raw mean curve.
        let short = results(
            "factored",
            &[&[
                0.0, 50.0, 95.0, 100.0, 100.0, 100.0, 100.0, 100.0, 100.0, 100.0,
            ]],
        );
        assert_eq!(smoothing_window(10), 1);
        assert_eq!(episodes_to_reach(&short, 100.0, 0.9), Some(3));
        assert_eq!(episodes_to_reach(&short, 100.0, 0.95), Some(3));
        assert_eq!(episodes_to_reach(&short, 100.0, 0.999), Some(4));
        assert_eq!(episodes_to_reach(&short, 200.0, 0.9), None);
        // Two hundred episodes: a window of ten; one lucky episode is not enough.
        let mut curve = vec![0.0; 200];
        curve[20] = 100.0;
        for v in curve.iter_mut().skip(100) {
            *v = 100.0;
        }
        let long = results("drqn", &[&curve]);
        assert_eq!(smoothing_window(200), 10);
        assert_eq!(episodes_to_reach(&long, 100.0, 0.9), Some(109));
        let table = optimum_table(&[(&long, 100.0), (&short, 100.0)]);
        let lines: Vec<&str> = table.trim_end().lines().collect();
        assert_eq!(lines.len(), 4, "{table}");
        assert!(
            lines[2].contains("drqn") && lines[2].contains(" 109 ") && lines[2].contains("110 "),
            "{table}"
        );
        assert!(lines[2].contains("100.00 (last 10)"), "{table}");
        assert!(
            lines[3].contains("factored") && lines[3].contains(" 3 "),
            "{table}"
        );
        // A negative optimum: within 10 % of it.
        let negative = results("x", &[&[-120.0, -105.0]]);
        assert_eq!(episodes_to_reach(&negative, -100.0, 0.9), Some(2));
    }

    #[test]
    fn log_spaced_episodes_end_at_the_last() {
        assert_eq!(
            log_spaced_episodes(3000),
            vec![1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 3000]
        );
        assert_eq!(log_spaced_episodes(10), vec![1, 2, 5, 10]);
        assert_eq!(log_spaced_episodes(0), Vec::<usize>::new());
    }

    #[test]
    fn different_domains_are_qualified() {
        let a = results("x", &[&[1.0]]);
        let mut b = results("x", &[&[1.0]]);
        b.domain = "doors".into();
        let t = episode_table(&[&a, &b]);
        assert!(t.contains("tiger/x") && t.contains("doors/x"), "{t}");
    }
}
