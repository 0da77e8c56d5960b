//! Root-parallel POMCP: several independent trees searched from the same root belief, on up to
//! as many OS threads, merged into one decision.
//!
//! Guarantees:
//! - One tree is exactly [`Pomcp::search`]: the same model, generator and budget give the same
//!   action and statistics, bit for bit.
//! - With `n` trees each tree `t` gets its own model (built by the caller, so each has its own
//!   buffers), its own generator (`seed(t)`) and a fixed share of the simulation budget: the
//!   first `budget % n` trees one simulation more than `budget / n`. A budget smaller than the
//!   number of trees runs only as many trees as simulations (one each).
//! - The merge is in tree order (0, 1, ...): per root action the summed visits and the
//!   visit-weighted mean value; the action is the visited one with the best merged mean, ties to
//!   the lowest index. So under a simulation budget the plan is a pure function of the models,
//!   the seeds, the budget and the tree count, whatever the number of threads.
//! - Deadline: every tree stops at the same deadline, read on the caller's injected clock (only
//!   the caller's thread reads it; the others see a stop flag it raises). Trees that share a
//!   thread run one after the other, so the deadline wants as many threads as trees.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::thread;
use std::time::Duration;

use rand::Rng;
use robrl_domains::Pomdp;
use serde::{Deserialize, Serialize};

use super::pomcp::{Plan, Pomcp, PomcpConfig, SearchStats, Settings, Stop};
use crate::clock::Clock;

/// How often the caller's thread reads the clock while only other threads still search.
const WATCH_INTERVAL: Duration = Duration::from_micros(200);

/// How many trees a search grows and how many threads grow them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TreeSplit {
    /// Independent trees (at least one; zero counts as one).
    pub trees: usize,
    /// OS threads (at most one per tree); `None`: as many as the machine has cores.
    pub threads: Option<usize>,
}

impl Default for TreeSplit {
    /// One tree on the caller's thread: today's search.
    fn default() -> Self {
        Self::trees(1)
    }
}

impl TreeSplit {
    /// `trees` trees on as many threads as the machine has cores (at most one per tree).
    pub fn trees(trees: usize) -> Self {
        Self {
            trees,
            threads: None,
        }
    }

    /// The same trees on at most `threads` threads.
    pub fn on_threads(self, threads: usize) -> Self {
        Self {
            threads: Some(threads),
            ..self
        }
    }

    /// The simulation budget of each tree that runs: `None` (no budget) for every tree, or
    /// `budget` split in fixed shares over at most `budget` trees.
    pub fn budgets(&self, budget: Option<u64>) -> Vec<Option<u64>> {
        let trees = self.trees.max(1) as u64;
        match budget {
            None => vec![None; trees as usize],
            Some(budget) => {
                let budget = budget.max(1);
                let trees = trees.min(budget);
                (0..trees)
                    .map(|t| Some(budget / trees + u64::from(t < budget % trees)))
                    .collect()
            }
        }
    }

    /// Threads used for `trees` running trees.
    fn threads_for(&self, trees: usize) -> usize {
        let cores = || thread::available_parallelism().map_or(1, usize::from);
        self.threads.unwrap_or_else(cores).clamp(1, trees.max(1))
    }
}

/// Merges the plans of several trees, in their order: per root action the summed visits and the
/// visit-weighted mean value, the visited action with the best mean (ties to the lowest index),
/// the summed simulations and nodes, the deepest depth, a deadline hit by any tree.
/// `elapsed` is the time the whole search took.
pub fn merge(plans: &[Plan], elapsed: Duration) -> Plan {
    let actions = plans.iter().map(|p| p.root.len()).max().unwrap_or(0);
    let root: Vec<(u32, f64)> = (0..actions)
        .map(|a| {
            let (visits, weighted) = plans
                .iter()
                .filter_map(|p| p.root.get(a))
                .fold((0u32, 0.0f64), |(n, sum), &(visits, value)| {
                    (n + visits, sum + f64::from(visits) * value)
                });
            let mean = if visits > 0 {
                weighted / f64::from(visits)
            } else {
                0.0
            };
            (visits, mean)
        })
        .collect();
    let mut action = 0;
    let mut best = None;
    for (a, &(visits, mean)) in root.iter().enumerate() {
        if visits > 0 && best.is_none_or(|b| mean > b) {
            best = Some(mean);
            action = a;
        }
    }
    let stats = SearchStats {
        simulations: plans.iter().map(|p| p.stats.simulations).sum(),
        tree_nodes: plans.iter().map(|p| p.stats.tree_nodes).sum(),
        max_depth: plans.iter().map(|p| p.stats.max_depth).max().unwrap_or(0),
        elapsed,
        hit_deadline: plans.iter().any(|p| p.stats.hit_deadline),
    };
    Plan {
        action,
        root,
        stats,
    }
}

/// Reusable trees of a root-parallel search (reuse it across searches to keep their arenas).
#[derive(Debug)]
pub struct Forest<O> {
    split: TreeSplit,
    trees: Vec<Pomcp<O>>,
}

impl<O: Copy + Eq + std::fmt::Debug + Send> Forest<O> {
    /// Empty trees for `split`.
    pub fn new(split: TreeSplit) -> Self {
        Self {
            split,
            trees: Vec::new(),
        }
    }

    /// Keeps in every tree the subtree of `action` and `obs` for the next search
    /// ([`Pomcp::advance`]); returns how many trees had it.
    pub fn advance(&mut self, action: robrl_domains::Action, obs: O) -> usize {
        self.trees
            .iter_mut()
            .map(|tree| usize::from(tree.advance(action, obs)))
            .sum()
    }

    /// Every tree's next search starts a new tree.
    pub fn forget(&mut self) {
        self.trees.iter_mut().for_each(Pomcp::forget);
    }

    /// The trees and threads of this forest.
    pub fn split(&self) -> TreeSplit {
        self.split
    }

    /// Runs one root-parallel search with `horizon` steps left: tree `t` simulates on
    /// `make_model(t)` (built on the thread that grows the tree), draws its roots with
    /// `sample_root` and its randomness from `seed(t)`.
    #[allow(clippy::too_many_arguments)]
    pub fn search<M, R, Make, Sample, Seed>(
        &mut self,
        make_model: &Make,
        sample_root: &Sample,
        seed: &Seed,
        horizon: usize,
        config: &PomcpConfig,
        clock: &dyn Clock,
    ) -> Plan
    where
        M: Pomdp<Obs = O>,
        R: Rng,
        Make: Fn(usize) -> M + Sync,
        Sample: Fn(&M, &mut R) -> M::State + Sync,
        Seed: Fn(usize) -> R + Sync,
    {
        let budgets = self.split.budgets(config.max_simulations);
        if self.trees.len() < budgets.len() {
            self.trees.resize_with(budgets.len(), Pomcp::new);
        }
        if budgets.len() == 1 {
            let model = make_model(0);
            return self.trees[0].search(
                &model,
                |rng: &mut R| sample_root(&model, rng),
                horizon,
                config,
                clock,
                &mut seed(0),
            );
        }
        let threads = self.split.threads_for(budgets.len());
        let mut groups: Vec<Vec<TreeJob<'_, O>>> = (0..threads).map(|_| Vec::new()).collect();
        for (index, (tree, &budget)) in self.trees.iter_mut().zip(&budgets).enumerate() {
            groups[index % threads].push(TreeJob {
                index,
                tree,
                budget,
            });
        }
        let start = clock.now();
        let deadline_passed = || {
            config
                .deadline
                .is_some_and(|deadline| clock.now().saturating_sub(start) >= deadline)
        };
        let stop = AtomicBool::new(false);
        let grow = Grow {
            make_model,
            sample_root,
            seed,
            horizon,
            settings: config.settings(),
            stop: &stop,
        };
        let mut plans: Vec<(usize, Plan)> = Vec::with_capacity(budgets.len());
        let running = AtomicUsize::new(threads - 1);
        let caller = thread::current();
        thread::scope(|scope| {
            let mut groups = groups.into_iter();
            let own = groups.next().unwrap_or_default();
            let workers: Vec<_> = groups
                .map(|group| {
                    let (grow, running, caller) = (&grow, &running, &caller);
                    scope.spawn(move || {
                        let plans = grow.group(group, || false);
                        running.fetch_sub(1, Ordering::Release);
                        caller.unpark();
                        plans
                    })
                })
                .collect();
            plans.extend(grow.group(own, deadline_passed));
            if config.deadline.is_some() {
                while running.load(Ordering::Acquire) > 0 && !stop.load(Ordering::Relaxed) {
                    if deadline_passed() {
                        stop.store(true, Ordering::Relaxed);
                    } else {
                        thread::park_timeout(WATCH_INTERVAL);
                    }
                }
            }
            for worker in workers {
                match worker.join() {
                    Ok(done) => plans.extend(done),
                    Err(panic) => std::panic::resume_unwind(panic),
                }
            }
        });
        plans.sort_by_key(|&(index, _)| index);
        let plans: Vec<Plan> = plans.into_iter().map(|(_, plan)| plan).collect();
        merge(&plans, clock.now().saturating_sub(start))
    }
}

/// One tree to grow and its budget.
struct TreeJob<'a, O> {
    index: usize,
    tree: &'a mut Pomcp<O>,
    budget: Option<u64>,
}

/// What every tree of one search shares.
struct Grow<'a, Make, Sample, Seed> {
    make_model: &'a Make,
    sample_root: &'a Sample,
    seed: &'a Seed,
    horizon: usize,
    settings: Settings,
    stop: &'a AtomicBool,
}

impl<Make, Sample, Seed> Grow<'_, Make, Sample, Seed> {
    /// Grows the trees of `group` one after the other; `deadline_passed` is asked between
    /// simulations (it raises the shared stop flag once true).
    fn group<O, M, R>(
        &self,
        group: Vec<TreeJob<'_, O>>,
        deadline_passed: impl Fn() -> bool,
    ) -> Vec<(usize, Plan)>
    where
        O: Copy + Eq + std::fmt::Debug,
        M: Pomdp<Obs = O>,
        R: Rng,
        Make: Fn(usize) -> M,
        Sample: Fn(&M, &mut R) -> M::State,
        Seed: Fn(usize) -> R,
    {
        group
            .into_iter()
            .map(|job| {
                let model = (self.make_model)(job.index);
                let mut rng = (self.seed)(job.index);
                let plan = job.tree.search_until(
                    &model,
                    |rng: &mut R| (self.sample_root)(&model, rng),
                    self.horizon,
                    self.settings,
                    &mut rng,
                    |done| {
                        if job.budget.is_some_and(|budget| done >= budget) {
                            Some(Stop::Budget)
                        } else if self.stop.load(Ordering::Relaxed) {
                            Some(Stop::Deadline)
                        } else if deadline_passed() {
                            self.stop.store(true, Ordering::Relaxed);
                            Some(Stop::Deadline)
                        } else {
                            None
                        }
                    },
                );
                (job.index, plan)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn budgets_split_in_fixed_shares() {
        assert_eq!(TreeSplit::trees(1).budgets(Some(1024)), [Some(1024)]);
        assert_eq!(
            TreeSplit::trees(3).budgets(Some(10)),
            [Some(4), Some(3), Some(3)]
        );
        assert_eq!(TreeSplit::trees(4).budgets(Some(2)), [Some(1), Some(1)]);
        assert_eq!(TreeSplit::trees(2).budgets(None), [None, None]);
        assert_eq!(TreeSplit::trees(0).budgets(Some(5)), [Some(5)]);
    }

    fn plan(root: Vec<(u32, f64)>, simulations: u64) -> Plan {
        Plan {
            action: 0,
            root,
            stats: SearchStats {
                simulations,
                tree_nodes: simulations,
                max_depth: simulations as u32,
                ..SearchStats::default()
            },
        }
    }

    #[test]
    fn merge_weights_means_by_visits_and_breaks_ties_low() {
        let a = plan(vec![(3, 1.0), (1, 5.0), (0, 0.0)], 4);
        let b = plan(vec![(1, 5.0), (3, 1.0), (0, 0.0)], 4);
        let merged = merge(&[a, b], Duration::from_millis(7));
        assert_eq!(merged.root, [(4, 2.0), (4, 2.0), (0, 0.0)]);
        assert_eq!(merged.action, 0, "a tie goes to the lowest index");
        assert_eq!(merged.stats.simulations, 8);
        assert_eq!(merged.stats.tree_nodes, 8);
        assert_eq!(merged.stats.max_depth, 4);
        assert_eq!(merged.stats.elapsed, Duration::from_millis(7));
    }

    #[test]
    fn merge_never_picks_an_unvisited_action() {
        let a = plan(vec![(0, 0.0), (2, -3.0)], 2);
        let b = plan(vec![(0, 0.0), (1, -6.0)], 1);
        let merged = merge(&[a, b], Duration::ZERO);
        assert_eq!(merged.action, 1);
        assert_eq!(merged.root[1], (3, -4.0));
    }
}
