//! `robrl optimum`: the exact optimal discounted return of truths of a domain, the bound every
//! learner's return is measured against (gap = optimum - return).
//!
//! Guarantees: each value is [`robrl_domains::optimum_by`] on the true domain from its initial
//! state, with states merged by [`WorldState::value_key`] (exact: merged states have the same
//! future); truths are checked like `robrl experiment`'s (`--truth`, `--tools`); `--all` takes
//! every truth the domain allows (every order of the tools, every pair of speeds a world may
//! have: the 6 of different speeds and the 3 held-out equal ones).

use std::time::{Duration, Instant};

use robrl_domains::speedy::world_speed_pairs;
use robrl_domains::workspace::WorldState;
use robrl_domains::{Optimum, OptimumError, Pomdp, optimum_by, permutations};

use crate::domain::{DomainKind, World, WorldParams};
use crate::params::{Field, ParamError, check_world, resolve_truth};

/// At most this many merged `(state, depth)` pairs per truth (STD's largest needs ~144,000).
pub const MAX_STATES: usize = 20_000_000;

/// Arguments of `robrl optimum`.
#[derive(Debug, clap::Args, Clone)]
pub struct OptimumArgs {
    /// The domain.
    #[arg(long, default_value = "otd")]
    pub domain: DomainKind,
    /// The truth: a tool order (otd, e.g. 0,2,1; as many as --tools) or two speeds (std, e.g.
    /// 10,20). Default: the domain's default truth.
    #[arg(long, value_delimiter = ',', num_args = 1, value_parser = crate::cli::trimmed_u32, conflicts_with = "all")]
    pub truth: Option<Vec<u32>>,
    /// The number of tools (otd only; default 3).
    #[arg(long)]
    pub tools: Option<u64>,
    /// Every truth of the domain (with --tools for otd).
    #[arg(long)]
    pub all: bool,
}

/// Why `robrl optimum` cannot answer.
#[derive(Debug, thiserror::Error)]
pub enum OptimumCommandError {
    /// A bad argument.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The truth cannot be solved exactly.
    #[error("truth {truth:?}")]
    Solve {
        /// The truth.
        truth: Vec<u32>,
        /// Why.
        #[source]
        source: OptimumError,
    },
}

/// One solved truth.
#[derive(Clone, Debug, PartialEq)]
pub struct Solved {
    /// The truth.
    pub truth: Vec<u32>,
    /// Its optimum.
    pub optimum: Optimum,
    /// The optimal action sequence, by name.
    pub action_names: Vec<String>,
    /// How long the search took.
    pub elapsed: Duration,
}

/// The truths `args` name.
pub fn truths(args: &OptimumArgs) -> Result<Vec<Vec<u32>>, ParamError> {
    if !args.all {
        let truth = resolve_truth(args.domain, args.truth.as_deref(), args.tools)?;
        return Ok(vec![truth.unwrap_or_else(|| args.domain.default_truth())]);
    }
    Ok(match args.domain {
        DomainKind::Otd => {
            let n = resolve_truth(args.domain, None, args.tools)?.map_or(3, |t| t.len());
            permutations(n)
        }
        DomainKind::Std => {
            resolve_truth(args.domain, None, args.tools)?;
            world_speed_pairs().into_iter().map(Vec::from).collect()
        }
    })
}

/// Solves one truth of `domain`.
pub fn solve(domain: DomainKind, truth: &[u32]) -> Result<Solved, OptimumCommandError> {
    let params = WorldParams {
        truth: Some(truth.to_vec()),
        ..WorldParams::new(domain)
    };
    let (world, truth) = check_world(&params, Field::Truth)?;
    let started = Instant::now();
    let (optimum, names) = match &world {
        World::Otd(d) => run(d),
        World::Std(d) => run(d),
    }
    .map_err(|source| OptimumCommandError::Solve {
        truth: truth.clone(),
        source,
    })?;
    Ok(Solved {
        truth,
        optimum,
        action_names: names,
        elapsed: started.elapsed(),
    })
}

fn run<D: Pomdp<State = WorldState>>(domain: &D) -> Result<(Optimum, Vec<String>), OptimumError> {
    // The initial state of a simulated domain is fixed; no generator is read.
    let s0 = domain.sample_initial_state(&mut rand_pcg::Pcg64Mcg::new(0));
    let best = optimum_by(
        domain,
        &s0,
        domain.horizon(),
        MAX_STATES,
        WorldState::value_key,
    )?;
    let names = best
        .actions
        .iter()
        .map(|&a| domain.action_name(a))
        .collect();
    Ok((best, names))
}

/// The solved truths as a table: truth, optimum, states, time, actions.
pub fn render(domain: DomainKind, rows: &[Solved]) -> String {
    let mut out = format!(
        "{:<12}  {:>10}  {:>8}  {:>8}  optimal actions\n",
        format!("{} truth", domain.name()),
        "optimum",
        "states",
        "time"
    );
    for r in rows {
        let truth = r
            .truth
            .iter()
            .map(u32::to_string)
            .collect::<Vec<_>>()
            .join(",");
        out.push_str(&format!(
            "{:<12}  {:>10.3}  {:>8}  {:>6.0}ms  {}\n",
            truth,
            r.optimum.value,
            r.optimum.states,
            r.elapsed.as_secs_f64() * 1e3,
            r.action_names.join(" ")
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(
        domain: DomainKind,
        truth: Option<Vec<u32>>,
        tools: Option<u64>,
        all: bool,
    ) -> OptimumArgs {
        OptimumArgs {
            domain,
            truth,
            tools,
            all,
        }
    }

    #[test]
    fn the_truths_of_every_form() {
        let otd = DomainKind::Otd;
        assert_eq!(
            truths(&args(otd, None, None, false)).unwrap(),
            vec![vec![0, 1, 2]]
        );
        assert_eq!(
            truths(&args(otd, None, Some(4), false)).unwrap(),
            vec![vec![0, 1, 2, 3]]
        );
        assert_eq!(truths(&args(otd, None, Some(4), true)).unwrap().len(), 24);
        let std = truths(&args(DomainKind::Std, None, None, true)).unwrap();
        assert_eq!(std.len(), 9);
        assert!(std.contains(&vec![30, 10]) && std.contains(&vec![20, 20]));
        let e = truths(&args(otd, Some(vec![0, 1]), None, false)).unwrap_err();
        assert!(e.to_string().contains("truth"), "{e}");
        let e = truths(&args(DomainKind::Std, None, Some(3), true)).unwrap_err();
        assert_eq!(e.to_string(), "run.tools: does not apply to domain std");
    }

    #[test]
    fn a_solved_truth_and_a_bad_one() {
        let solved = solve(DomainKind::Std, &[10, 30]).expect("solvable");
        assert!(
            (solved.optimum.value - 75.895).abs() < 5e-4,
            "{}",
            solved.optimum.value
        );
        assert_eq!(solved.action_names.len(), solved.optimum.actions.len());
        let table = render(DomainKind::Std, &[solved]);
        assert!(
            table.contains("10,30") && table.contains("75.895"),
            "{table}"
        );
        let equal = solve(DomainKind::Std, &[20, 20]).expect("equal speeds are a world truth");
        assert!(
            (equal.optimum.value - 228.360).abs() < 5e-4,
            "{}",
            equal.optimum.value
        );
        let e = solve(DomainKind::Std, &[10, 15]).unwrap_err();
        assert!(e.to_string().contains("truth"), "{e}");
    }
}
