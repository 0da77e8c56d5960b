//! The planner actor: POMCP on the learner's belief, read in place from the shared-memory
//! weight arena (no deserialization, no copy of the weights), under the simulation budget and
//! the deadline of the config.
//!
//! Guarantees:
//! - It plans step `(episode, step)` only on the belief the learner published for exactly that
//!   step (arena header), with the generator of `(seed, episode, step, Plan)`: the action is the
//!   one `robrl experiment` chooses for the same belief and budget.
//! - A repeated plan request (a restarted learner, a history sample) is answered with the
//!   action already chosen, never planned again.
//! - A belief whose structure does not fit this run's networks is refused with a logged error;
//!   the request then waits for a belief that does.

use std::time::{Duration, Instant};

use robrl_actors::agent::StepContext;
use robrl_actors::clock::MonotonicClock;
use robrl_actors::learner::mlp::{MlpRef, MlpShape};
use robrl_actors::learner::prior::PriorEnsemble;
use robrl_actors::learner::{BaModel, BeliefView, NetSpec, NetsRef, Variant, plan_on};
use robrl_actors::planner::{Pomcp, PomcpConfig};
use robrl_domains::{FactoredPomdp, FeatureVec};

use super::setup::RunSetup;
use super::shell::{ActorCore, ActorError, Flow};
use super::timing::wall_ns;
use crate::transport::{BeliefSample, Transport, Wake};
use crate::wire::Actor;
use crate::wire::{ActionMsg, ArenaView, PlanRequest, Stream};

/// The search stops this much before the step's deadline, so that one last simulation and
/// publishing the action still land inside it.
pub const DEADLINE_MARGIN: Duration = Duration::from_millis(20);

/// The search deadline for a step deadline (a margin before it, at least half of it).
pub fn search_deadline(deadline: Duration) -> Duration {
    deadline.saturating_sub(DEADLINE_MARGIN).max(deadline / 2)
}

/// A belief arena seen as a [`BeliefView`]: particles and their sets' networks in place.
#[derive(Clone, Copy, Debug)]
pub struct ArenaBelief<'a> {
    view: ArenaView<'a>,
    shapes: [&'a MlpShape; 2],
}

impl<'a> ArenaBelief<'a> {
    /// `view` with networks of `shapes` (transition, observation) and states of `state_len`
    /// features; `None` (with the reason) if the arena was laid out for other networks.
    pub fn new(
        view: ArenaView<'a>,
        shapes: [&'a MlpShape; 2],
        state_len: usize,
    ) -> Result<Self, String> {
        let shape = view.shape();
        if shape.nets_per_set != 2 {
            return Err(format!(
                "{} networks per set, expected 2",
                shape.nets_per_set
            ));
        }
        for (net, s) in shapes.iter().enumerate() {
            if shape.net_params[net] != s.num_params() {
                return Err(format!(
                    "network {net} has {} parameters, expected {}",
                    shape.net_params[net],
                    s.num_params()
                ));
            }
        }
        if shape.state_len != state_len {
            return Err(format!(
                "states of {} features, expected {state_len}",
                shape.state_len
            ));
        }
        Ok(Self { view, shapes })
    }
}

impl BeliefView for ArenaBelief<'_> {
    fn particles(&self) -> usize {
        self.view.particles()
    }

    /// Called once per simulation (the root sample): fills the features in place, no allocation.
    fn state(&self, particle: usize) -> FeatureVec {
        let mut features = FeatureVec::zeros(self.view.shape().state_len);
        if let Some(values) = self.view.particle_state(particle) {
            for (i, v) in values.enumerate() {
                features.set(i, v);
            }
        }
        features
    }

    fn set_of(&self, particle: usize) -> u32 {
        self.view.particle_set(particle).unwrap_or(0) as u32
    }

    fn nets(&self, set: u32) -> NetsRef<'_> {
        let net = |n: usize| {
            let params = self.view.net(set as usize, n).unwrap_or(&[]);
            // Lengths were checked against the shapes in `new`.
            MlpRef::new(self.shapes[n], params).expect("arena nets match their shapes")
        };
        NetsRef {
            transition: net(0),
            observation: net(1),
        }
    }
}

/// The planner actor.
pub struct PlannerActor<D: FactoredPomdp, T: Transport> {
    model: BaModel<D>,
    shapes: [MlpShape; 2],
    state_len: usize,
    config: PomcpConfig,
    deadline: Duration,
    run: u64,
    seed: u64,
    tree: Pomcp<FeatureVec>,
    belief: Option<T::Belief>,
    pending: Option<PlanRequest>,
    answered: Option<ActionMsg>,
    /// Actions that came after their deadline, since this process started.
    misses: u64,
}

impl<D: FactoredPomdp, T: Transport> std::fmt::Debug for PlannerActor<D, T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlannerActor")
            .field("run", &self.run)
            .field("misses", &self.misses)
            .finish_non_exhaustive()
    }
}

impl<D: FactoredPomdp, T: Transport> PlannerActor<D, T> {
    /// The planner of `setup`'s run on `domain`'s structure (its truth is never read), with
    /// the run's `prior` (for the network shapes and the model).
    pub fn new(setup: &RunSetup, domain: D, prior: &PriorEnsemble) -> Self {
        let shapes = [
            prior.header.transition_shape.clone(),
            prior.header.observation_shape.clone(),
        ];
        let state_len = domain.state_schema().len();
        let spec = NetSpec::new(&domain, Variant::Factored);
        let planner = &setup.config.planner;
        Self {
            model: BaModel::new(domain, spec, prior.particles()),
            shapes,
            state_len,
            config: PomcpConfig {
                exploration: planner.exploration,
                max_simulations: planner.sims,
                deadline: Some(search_deadline(planner.deadline)),
            },
            deadline: planner.deadline,
            run: setup.run,
            seed: setup.config.run.seed,
            tree: Pomcp::new(),
            belief: None,
            pending: None,
            answered: None,
            misses: 0,
        }
    }

    fn try_plan(&mut self, t: &mut T) -> Result<(), ActorError> {
        let (Some(request), Some(belief)) = (&self.pending, &self.belief) else {
            return Ok(());
        };
        let header = belief.header();
        if (header.episode, header.step) != (request.episode, request.step)
            || header.run != self.run
        {
            return Ok(());
        }
        let view = match belief.view_structure() {
            Ok(view) => view,
            Err(e) => {
                tracing::error!(error = %e, "refused a belief arena");
                self.belief = None;
                return Ok(());
            }
        };
        let shapes = [&self.shapes[0], &self.shapes[1]];
        let arena = match ArenaBelief::new(view, shapes, self.state_len) {
            Ok(arena) => arena,
            Err(why) => {
                tracing::error!(%why, "belief arena for other networks");
                self.belief = None;
                return Ok(());
            }
        };
        let handoff_ns = wall_ns().saturating_sub(request.belief_sent_ns);
        let ctx = StepContext {
            run_seed: self.seed,
            episode: u64::from(request.episode),
            step: u64::from(request.step),
            steps_left: request.steps_left as usize,
        };
        let clock = MonotonicClock::start();
        let started = Instant::now();
        let (action, stats) = plan_on(
            &mut self.tree,
            &self.model,
            &arena,
            &ctx,
            &self.config,
            &clock,
        );
        let planning_us = started.elapsed().as_micros() as u64;
        let missed_deadline = started.elapsed() > self.deadline;
        self.misses += u64::from(missed_deadline);
        if missed_deadline {
            tracing::warn!(
                planning_us,
                misses = self.misses,
                "the action came after the deadline"
            );
        }
        let msg = ActionMsg {
            run: self.run,
            episode: request.episode,
            step: request.step,
            action: action as u32,
            simulations: stats.simulations,
            planning_us,
            hit_deadline: stats.hit_deadline,
            missed_deadline,
            belief_digest: header.digest,
            handoff_ns,
        };
        tracing::debug!(
            episode = msg.episode,
            step = msg.step,
            action = msg.action,
            sims = msg.simulations,
            planning_us,
            "planned"
        );
        t.send(&msg)?;
        self.answered = Some(msg);
        self.pending = None;
        Ok(())
    }
}

impl<D: FactoredPomdp, T: Transport> ActorCore<T> for PlannerActor<D, T> {
    fn actor(&self) -> Actor {
        Actor::Planner
    }

    fn subscriptions(&self) -> &'static [Stream] {
        &[Stream::PlanRequest, Stream::Belief]
    }

    fn start(&mut self, _: &mut T) -> Result<Flow, ActorError> {
        Ok(Flow::Continue)
    }

    fn on_wake(&mut self, t: &mut T, wake: Wake) -> Result<Flow, ActorError> {
        if wake.contains(Stream::Belief)
            && let Some(belief) = t.receive_belief()?
        {
            self.belief = Some(belief);
        }
        let mut requests = Vec::new();
        t.receive(|r: PlanRequest| requests.push(r))?;
        for request in requests.into_iter().filter(|r| r.run == self.run) {
            let key = (request.episode, request.step);
            match &self.answered {
                Some(done) if (done.episode, done.step) == key => {
                    let again = done.clone();
                    t.send(&again)?;
                }
                Some(done) if (done.episode, done.step) > key => {}
                _ => self.pending = Some(request),
            }
        }
        self.try_plan(t)?;
        Ok(Flow::Continue)
    }
}
