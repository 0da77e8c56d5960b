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
//! - A belief whose structure does not fit this run's networks is refused with a logged error
//!   ([`RunNets::read`], one validation); the request then waits for a belief that does. So is
//!   one whose sets lie in a shared slot the learner has written since, and a plan made while
//!   the learner wrote its slot is thrown away unsent ([`super::belief_arena::ArenaBelief::still_current`]): an
//!   action is only ever planned on the belief its request names.
//! - Its time is the shell's ([`Time`]): the search deadline and the planning time are measured
//!   on it, the hand-off on its wall clock.

use std::time::Duration;

use robrl_actors::agent::StepContext;
use robrl_actors::learner::prior::PriorEnsemble;
use robrl_actors::learner::{BaModel, NetSpec, Variant, plan_with_root};
use robrl_actors::planner::{Forest, PomcpConfig, TreeSplit};
use robrl_domains::{FactoredPomdp, FeatureVec};

use super::belief_arena::RunNets;
use super::io::{Input, Loan, MonotonicOf, Msg, NoJob, Outbox, Time};
use super::setup::RunSetup;
use super::shell::{ActorCore, ActorError, Flow};
use crate::transport::BeliefSample;
use crate::transport::shared_sets::SlotMaps;
use crate::wire::Actor;
use crate::wire::messages::planner_to_controller::RootAction;
use crate::wire::{ActionMsg, PlanRequest, Stream};

/// The search stops this much before the step's deadline, so that one last simulation and
/// publishing the action still land inside it.
pub const DEADLINE_MARGIN: Duration = Duration::from_millis(20);

/// The search deadline for a step deadline (a margin before it, at least half of it).
pub fn search_deadline(deadline: Duration) -> Duration {
    deadline.saturating_sub(DEADLINE_MARGIN).max(deadline / 2)
}

/// The planner actor; `B` is the received belief sample it plans on in place.
pub struct PlannerActor<D: FactoredPomdp, B> {
    model: BaModel<D>,
    nets: RunNets,
    config: PomcpConfig,
    deadline: Duration,
    run: u64,
    seed: u64,
    forest: Forest<FeatureVec>,
    /// The learner's shared slots, mapped when a belief first names them.
    slots: SlotMaps,
    belief: Option<B>,
    pending: Option<PlanRequest>,
    answered: Option<ActionMsg>,
    /// Actions that came after their deadline, since this process started.
    misses: u64,
    /// Plans thrown away because the learner wrote their slot meanwhile.
    stale: u64,
}

impl<D: FactoredPomdp, B> std::fmt::Debug for PlannerActor<D, B> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlannerActor")
            .field("run", &self.run)
            .field("misses", &self.misses)
            .finish_non_exhaustive()
    }
}

impl<D: FactoredPomdp + Sync, B: BeliefSample> PlannerActor<D, B> {
    /// The planner of `setup`'s run on `domain`'s structure (its truth is never read), with
    /// the run's `prior` (for the network shapes and the model).
    pub fn new(setup: &RunSetup, domain: D, prior: &PriorEnsemble) -> Self {
        let nets = RunNets::of(prior, domain.state_schema().len());
        let spec = NetSpec::new(&domain, Variant::Factored);
        let planner = &setup.config.planner;
        Self {
            model: BaModel::new(domain, spec, prior.particles()),
            nets,
            // Every plan request is answered from a new tree (a restarted planner answers as
            // the first would), so no planner keeps subtrees here.
            config: PomcpConfig {
                keep_subtree: false,
                ..planner.kind.config(
                    planner.exploration,
                    planner.sims,
                    Some(search_deadline(planner.deadline)),
                )
            },
            deadline: planner.deadline,
            run: setup.run,
            seed: setup.config.run.seed,
            forest: Forest::new(TreeSplit::trees(planner.trees)),
            slots: SlotMaps::new(setup.prefix.clone()),
            belief: None,
            pending: None,
            answered: None,
            misses: 0,
            stale: 0,
        }
    }

    /// The last action chosen.
    pub fn answered(&self) -> Option<&ActionMsg> {
        self.answered.as_ref()
    }

    fn on_request(&mut self, request: PlanRequest, out: &mut Outbox<NoJob>) {
        let key = (request.episode, request.step);
        match &self.answered {
            Some(done) if (done.episode, done.step) == key => out.send(done.clone()),
            Some(done) if (done.episode, done.step) > key => {}
            _ => self.pending = Some(request),
        }
    }

    /// Plans the pending request if its belief is here.
    fn try_plan(&mut self, time: &dyn Time, out: &mut Outbox<NoJob>) {
        let (Some(request), Some(belief)) = (&self.pending, &self.belief) else {
            return;
        };
        let header = *belief.header();
        if (header.episode, header.step) != (request.episode, request.step)
            || header.run != self.run
        {
            return;
        }
        let _step =
            tracing::info_span!("step", episode = request.episode, step = request.step).entered();
        let arena = match self.nets.read(belief, &mut self.slots) {
            Ok(arena) => arena,
            Err(error) => {
                tracing::error!(%error, "refused a belief arena");
                self.belief = None;
                return;
            }
        };
        let handoff_ns = time.wall_ns().saturating_sub(request.belief_sent_ns);
        let ctx = StepContext {
            run_seed: self.seed,
            episode: u64::from(request.episode),
            step: u64::from(request.step),
            steps_left: request.steps_left as usize,
        };
        let started = time.now();
        let plan = plan_with_root(
            &mut self.forest,
            &self.model,
            &arena,
            &ctx,
            &self.config,
            &MonotonicOf(time),
        );
        let (action, stats) = (plan.action, plan.stats);
        let elapsed = time.now().saturating_sub(started);
        if let Err(error) = arena.still_current() {
            self.stale += 1;
            tracing::error!(%error, stale = self.stale, "the belief changed while it was planned on: plan thrown away");
            self.belief = None;
            return;
        }
        let planning_us = elapsed.as_micros() as u64;
        let missed_deadline = elapsed > self.deadline;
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
            root: plan
                .root
                .iter()
                .map(|&(visits, value)| RootAction { visits, value })
                .collect(),
        };
        tracing::debug!(
            episode = msg.episode,
            step = msg.step,
            action = msg.action,
            sims = msg.simulations,
            planning_us,
            "planned"
        );
        out.send(msg.clone());
        self.answered = Some(msg);
        self.pending = None;
    }
}

impl<D: FactoredPomdp + Sync, B: BeliefSample> ActorCore<B> for PlannerActor<D, B> {
    type Job = NoJob;

    fn actor(&self) -> Actor {
        Actor::Planner
    }

    fn run(&self) -> u64 {
        self.run
    }

    /// The belief first: a request and its belief of one wake are planned at once.
    fn subscriptions(&self) -> &'static [Stream] {
        &[Stream::Belief, Stream::PlanRequest]
    }

    fn start(&mut self, _: &dyn Time, _: &mut Outbox<NoJob>) -> Result<Flow, ActorError> {
        Ok(Flow::Continue)
    }

    fn on_input(
        &mut self,
        input: Input<'_, B>,
        _: &dyn Time,
        out: &mut Outbox<NoJob>,
    ) -> Result<(), ActorError> {
        match input {
            Input::Belief(belief) => self.belief = Some(belief),
            Input::Message(Msg::PlanRequest(request)) => self.on_request(request, out),
            _ => {}
        }
        Ok(())
    }

    fn after_inputs(
        &mut self,
        time: &dyn Time,
        out: &mut Outbox<NoJob>,
    ) -> Result<Flow, ActorError> {
        self.try_plan(time, out);
        Ok(Flow::Continue)
    }

    fn perform(
        &mut self,
        job: NoJob,
        _: &mut dyn Loan,
        _: &dyn Time,
        _: &mut Outbox<NoJob>,
    ) -> Result<(), ActorError> {
        match job {}
    }
}

#[cfg(test)]
#[path = "planner_tests.rs"]
mod tests;
