//! POMCP (Silver & Veness 2010) over any generative [`Pomdp`].
//!
//! Guarantees:
//! - Each simulation draws one state from the root belief and follows it through the tree and a
//!   rollout to the remaining horizon; tree actions are chosen by UCB1 with a configurable
//!   exploration constant, untried actions first (in index order). The rollout is uniformly
//!   random ([`Rollout::Uniform`], the paper's) or the domain's policy ([`Rollout::Domain`],
//!   [`Pomdp::rollout_action`]).
//! - The tree is rebuilt for every search, unless the caller keeps the subtree of the executed
//!   action and the real observation ([`Pomcp::advance`]): the next search then starts from
//!   that node's statistics and adds its own simulations to them.
//! - The executed action is the root action with the highest mean value.
//! - Anytime: the search stops at the simulation budget or at the deadline read from the
//!   injected [`Clock`], whichever comes first; the clock is read between simulations, so the
//!   overshoot is at most one simulation. At least one simulation always runs, so a valid
//!   action is always returned.
//! - Deterministic: the same model, belief, generator state, simulation budget and kept
//!   subtree give the same action and the same statistics (elapsed time aside). With
//!   [`Rollout::Uniform`] and no kept subtree a search is the paper's planner, draw for draw.
//!
//! The tree lives in two flat arenas (observation nodes and action nodes); children of an
//! action are a linked list of observation nodes, searched linearly: branching on observations
//! is small in the tool-delivery domains, and no node allocates on its own.

use std::time::Duration;

use rand::Rng;
use robrl_domains::{Action, Pomdp};
use serde::{Deserialize, Serialize};

use crate::clock::Clock;

/// How a simulation continues below the tree.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Rollout {
    /// Uniformly random actions (docs/spec.md section 4, the paper's).
    #[default]
    Uniform,
    /// The domain's rollout policy ([`Pomdp::rollout_action`]).
    Domain,
}

/// Budget, exploration and rollout of one search, and whether an agent keeps the subtree.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PomcpConfig {
    /// UCB1 exploration constant `c` in `Q + c * sqrt(ln N / n)`.
    pub exploration: f64,
    /// Stop after this many simulations (`None`: only the deadline stops the search).
    pub max_simulations: Option<u64>,
    /// Stop once this much time has passed on the clock (`None`: only the budget stops it).
    pub deadline: Option<Duration>,
    /// The rollout below the tree.
    #[serde(default)]
    pub rollout: Rollout,
    /// Whether an agent keeps the subtree of its executed action and real observation for its
    /// next search ([`Pomcp::advance`]); the search itself only reads the tree it is given.
    #[serde(default)]
    pub keep_subtree: bool,
}

impl PomcpConfig {
    /// A deterministic budget of `simulations` simulations and no deadline, the paper's
    /// planner (uniform rollouts, a new tree per search).
    pub fn with_simulations(simulations: u64, exploration: f64) -> Self {
        Self {
            exploration,
            max_simulations: Some(simulations),
            deadline: None,
            rollout: Rollout::Uniform,
            keep_subtree: false,
        }
    }

    /// What the tree's simulations read.
    pub(crate) fn settings(&self) -> Settings {
        Settings {
            exploration: self.exploration,
            rollout: self.rollout,
        }
    }
}

/// What a simulation reads of the config.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Settings {
    pub(crate) exploration: f64,
    pub(crate) rollout: Rollout,
}

/// What a search did.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SearchStats {
    /// Simulations run.
    pub simulations: u64,
    /// Observation (history) nodes in the tree, the root included.
    pub tree_nodes: u64,
    /// Deepest tree level reached (the root is depth 0).
    pub max_depth: u32,
    /// Time on the injected clock from the start to the end of the search.
    pub elapsed: Duration,
    /// Whether the deadline, not the budget, ended the search.
    pub hit_deadline: bool,
}

/// The outcome of a search: the action, the root statistics, and what the search did.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// The root action with the highest mean value.
    pub action: Action,
    /// Per root action: (visits, mean value).
    pub root: Vec<(u32, f64)>,
    /// Search statistics.
    pub stats: SearchStats,
}

/// Why a search stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Stop {
    /// The simulation budget is spent.
    Budget,
    /// The deadline passed.
    Deadline,
}

const NONE: u32 = u32::MAX;

#[derive(Clone, Debug)]
struct ObsNode<O> {
    /// The observation that led here (`None` at the root).
    obs: Option<O>,
    visits: u32,
    /// Index of this node's first action node (its actions are contiguous).
    first_action: u32,
    next_sibling: u32,
}

#[derive(Clone, Copy, Debug)]
struct ActionNode {
    visits: u32,
    value: f64,
    first_child: u32,
}

/// A reusable POMCP search tree (reuse it across searches to keep its arenas allocated).
#[derive(Debug)]
pub struct Pomcp<O> {
    nodes: Vec<ObsNode<O>>,
    actions: Vec<ActionNode>,
    num_actions: usize,
    max_depth: u32,
    /// The root of the last search.
    root: u32,
    /// The node the next search starts from ([`Self::advance`]); `None`: a new tree.
    kept: Option<u32>,
}

impl<O: Copy + Eq + std::fmt::Debug> Default for Pomcp<O> {
    fn default() -> Self {
        Self::new()
    }
}

impl<O: Copy + Eq + std::fmt::Debug> Pomcp<O> {
    /// An empty search tree.
    pub fn new() -> Self {
        Self {
            nodes: Vec::new(),
            actions: Vec::new(),
            num_actions: 0,
            max_depth: 0,
            root: NONE,
            kept: None,
        }
    }

    /// Keeps, for the next search, the subtree below the last search's root reached by
    /// `action` and `obs` (the executed action and the real observation). Returns whether it
    /// existed; if not, the next search starts a new tree. The discarded nodes stay in the
    /// arenas until a search starts a new tree.
    pub fn advance(&mut self, action: Action, obs: O) -> bool {
        self.kept = None;
        if self.root == NONE || action >= self.num_actions {
            return false;
        }
        let action_id = self.nodes[self.root as usize].first_action as usize + action;
        let mut cursor = self.actions[action_id].first_child;
        while cursor != NONE {
            let node = &self.nodes[cursor as usize];
            if node.obs == Some(obs) {
                self.kept = Some(cursor);
                return true;
            }
            cursor = node.next_sibling;
        }
        false
    }

    /// The next search starts a new tree (an episode start).
    pub fn forget(&mut self) {
        self.kept = None;
        self.root = NONE;
    }

    /// Visits already at the root the next search starts from (0 for a new tree).
    pub fn kept_visits(&self) -> u32 {
        self.kept.map_or(0, |node| self.nodes[node as usize].visits)
    }

    /// Runs one search from the belief `sample_root` draws from, with `horizon` steps left.
    pub fn search<P, R, F>(
        &mut self,
        model: &P,
        sample_root: F,
        horizon: usize,
        config: &PomcpConfig,
        clock: &dyn Clock,
        rng: &mut R,
    ) -> Plan
    where
        P: Pomdp<Obs = O>,
        R: Rng + ?Sized,
        F: FnMut(&mut R) -> P::State,
    {
        let start = clock.now();
        let mut plan = self.search_until(
            model,
            sample_root,
            horizon,
            config.settings(),
            rng,
            |done| {
                if config.max_simulations.is_some_and(|max| done >= max) {
                    return Some(Stop::Budget);
                }
                match config.deadline {
                    Some(deadline) if clock.now().saturating_sub(start) >= deadline => {
                        Some(Stop::Deadline)
                    }
                    _ => None,
                }
            },
        );
        plan.stats.elapsed = clock.now().saturating_sub(start);
        plan
    }

    /// Runs simulations until `stop`, asked after each with the number run so far, says why to
    /// stop (at least one simulation always runs). The plan's `elapsed` is left at zero: the
    /// caller owns the clock.
    pub(crate) fn search_until<P, R, F>(
        &mut self,
        model: &P,
        mut sample_root: F,
        horizon: usize,
        settings: Settings,
        rng: &mut R,
        mut stop: impl FnMut(u64) -> Option<Stop>,
    ) -> Plan
    where
        P: Pomdp<Obs = O>,
        R: Rng + ?Sized,
        F: FnMut(&mut R) -> P::State,
    {
        let root = match self.kept.take() {
            Some(node) if self.num_actions == model.num_actions() => node,
            _ => {
                self.num_actions = model.num_actions();
                self.nodes.clear();
                self.actions.clear();
                self.new_node(None)
            }
        };
        self.root = root;
        self.max_depth = 0;
        let mut stats = SearchStats::default();
        loop {
            let state = sample_root(rng);
            self.simulate(model, state, root, 0, horizon, settings, rng);
            stats.simulations += 1;
            if let Some(why) = stop(stats.simulations) {
                stats.hit_deadline = why == Stop::Deadline;
                break;
            }
        }
        stats.tree_nodes = self.nodes.len() as u64;
        stats.max_depth = self.max_depth;
        let first = self.nodes[root as usize].first_action as usize;
        let root_actions = &self.actions[first..first + self.num_actions];
        let action = root_actions
            .iter()
            .enumerate()
            .filter(|(_, a)| a.visits > 0)
            .max_by(|(_, x), (_, y)| x.value.total_cmp(&y.value))
            .map_or(0, |(i, _)| i);
        Plan {
            action,
            root: root_actions.iter().map(|a| (a.visits, a.value)).collect(),
            stats,
        }
    }

    fn new_node(&mut self, obs: Option<O>) -> u32 {
        let id = self.nodes.len() as u32;
        self.nodes.push(ObsNode {
            obs,
            visits: 0,
            first_action: self.actions.len() as u32,
            next_sibling: NONE,
        });
        self.actions.extend(std::iter::repeat_n(
            ActionNode {
                visits: 0,
                value: 0.0,
                first_child: NONE,
            },
            self.num_actions,
        ));
        id
    }

    /// The child of action node `action_id` reached by `obs`, created if new.
    /// Returns the child and whether it was created.
    fn child(&mut self, action_id: usize, obs: O) -> (u32, bool) {
        let mut cursor = self.actions[action_id].first_child;
        while cursor != NONE {
            let node = &self.nodes[cursor as usize];
            if node.obs == Some(obs) {
                return (cursor, false);
            }
            cursor = node.next_sibling;
        }
        let id = self.new_node(Some(obs));
        self.nodes[id as usize].next_sibling = self.actions[action_id].first_child;
        self.actions[action_id].first_child = id;
        (id, true)
    }

    fn select(&self, node: u32, exploration: f64) -> usize {
        let node = &self.nodes[node as usize];
        let first = node.first_action as usize;
        let stats = &self.actions[first..first + self.num_actions];
        if let Some(untried) = stats.iter().position(|a| a.visits == 0) {
            return untried;
        }
        let log_n = f64::from(node.visits.max(1)).ln();
        let mut best = 0;
        let mut best_score = f64::NEG_INFINITY;
        for (i, a) in stats.iter().enumerate() {
            let score = a.value + exploration * (log_n / f64::from(a.visits)).sqrt();
            if score > best_score {
                best_score = score;
                best = i;
            }
        }
        best
    }

    #[allow(clippy::too_many_arguments)]
    fn simulate<P, R>(
        &mut self,
        model: &P,
        state: P::State,
        node: u32,
        depth: usize,
        horizon: usize,
        settings: Settings,
        rng: &mut R,
    ) -> f64
    where
        P: Pomdp<Obs = O>,
        R: Rng + ?Sized,
    {
        if depth >= horizon {
            return 0.0;
        }
        self.max_depth = self.max_depth.max(depth as u32);
        let action = self.select(node, settings.exploration);
        let step = model.step(&state, action, rng);
        let action_id = self.nodes[node as usize].first_action as usize + action;
        let future = if step.terminal || depth + 1 >= horizon {
            0.0
        } else {
            let (child, created) = self.child(action_id, step.obs);
            if created {
                self.nodes[child as usize].visits += 1;
                match settings.rollout {
                    Rollout::Uniform => rollout(model, step.state, depth + 1, horizon, rng),
                    Rollout::Domain => domain_rollout(model, step.state, depth + 1, horizon, rng),
                }
            } else {
                self.simulate(model, step.state, child, depth + 1, horizon, settings, rng)
            }
        };
        let ret = step.reward + model.discount() * future;
        let node = &mut self.nodes[node as usize];
        node.visits += 1;
        let stats = &mut self.actions[action_id];
        stats.visits += 1;
        stats.value += (ret - stats.value) / f64::from(stats.visits);
        ret
    }
}

/// Discounted return of a uniformly random policy from `state` until terminal or the horizon.
pub fn rollout<P, R>(model: &P, state: P::State, depth: usize, horizon: usize, rng: &mut R) -> f64
where
    P: Pomdp,
    R: Rng + ?Sized,
{
    rollout_by(model, state, depth, horizon, rng, |_, rng| {
        rng.random_range(0..model.num_actions())
    })
}

/// Discounted return of the domain's rollout policy ([`Pomdp::rollout_action`]) from `state`
/// until terminal or the horizon.
pub fn domain_rollout<P, R>(
    model: &P,
    state: P::State,
    depth: usize,
    horizon: usize,
    rng: &mut R,
) -> f64
where
    P: Pomdp,
    R: Rng + ?Sized,
{
    rollout_by(model, state, depth, horizon, rng, |state, rng| {
        model.rollout_action(state, rng)
    })
}

/// Discounted return of the policy `choose` from `state` until terminal or the horizon: each
/// step draws its action (from `rng`) before the step itself.
fn rollout_by<P, R>(
    model: &P,
    mut state: P::State,
    depth: usize,
    horizon: usize,
    rng: &mut R,
    mut choose: impl FnMut(&P::State, &mut R) -> Action,
) -> f64
where
    P: Pomdp,
    R: Rng + ?Sized,
{
    let mut ret = 0.0;
    let mut discount = 1.0;
    for _ in depth..horizon {
        let action = choose(&state, rng);
        let step = model.step(&state, action, rng);
        ret += discount * step.reward;
        if step.terminal {
            break;
        }
        discount *= model.discount();
        state = step.state;
    }
    ret
}
