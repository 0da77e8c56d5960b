//! The shell without a transport, for the adapters' unit tests: it hands a core inputs and a
//! [`ManualTime`] exactly as [`super::shell::run`] does (same run filter, same flush order,
//! jobs performed on loans that record what they publish) and returns what was sent.

use std::sync::OnceLock;

use robrl_actors::learner::Variant;
use robrl_actors::learner::prior::{PriorEnsemble, PriorTraining, train_ensemble};

use super::io::{Input, Loan, ManualTime, Msg, Outbox, Outlet};
use super::shell::{ActorCore, ActorError, Flow, OtherRunDrops, deliver, settle};
use crate::transport::{BeliefSample, TransportError};
use crate::wire::{ArenaInput, BeliefHeader, DepthFrame, Frame, RgbFrame, arena::write_arena};

/// Something the core published.
#[derive(Debug)]
pub enum Sent {
    /// A control message.
    Msg(Msg),
    /// A depth frame, as filled in place.
    Depth(Box<DepthFrame>),
    /// An RGB frame, as filled in place.
    Rgb(Box<RgbFrame>),
    /// A belief arena, as laid out in place.
    Belief(OwnedBelief),
}

/// A belief arena in owned memory (what a transport would deliver).
#[derive(Clone, Debug)]
pub struct OwnedBelief {
    header: BeliefHeader,
    payload: Vec<f32>,
}

impl OwnedBelief {
    /// Lays `input` out.
    pub fn lay_out(input: &ArenaInput<'_>) -> Result<Self, TransportError> {
        let mut payload = vec![0.0f32; input.shape()?.floats()?];
        let header = write_arena(input, &mut payload)?;
        Ok(Self { header, payload })
    }

    /// The header, to tamper with.
    pub fn header_mut(&mut self) -> &mut BeliefHeader {
        &mut self.header
    }
}

impl BeliefSample for OwnedBelief {
    fn header(&self) -> &BeliefHeader {
        &self.header
    }

    fn payload(&self) -> &[f32] {
        &self.payload
    }
}

/// Records what is published.
#[derive(Debug, Default)]
pub struct Recorder {
    sent: Vec<Sent>,
}

impl Recorder {
    /// What was published, in order.
    pub fn into_sent(self) -> Vec<Sent> {
        self.sent
    }
}

impl Loan for Recorder {
    fn depth_frame(&mut self, fill: &mut dyn FnMut(&mut DepthFrame)) -> Result<(), TransportError> {
        let mut frame = DepthFrame::boxed_zeroed();
        fill(&mut frame);
        self.sent.push(Sent::Depth(frame));
        Ok(())
    }

    fn rgb_frame(&mut self, fill: &mut dyn FnMut(&mut RgbFrame)) -> Result<(), TransportError> {
        let mut frame = RgbFrame::boxed_zeroed();
        fill(&mut frame);
        self.sent.push(Sent::Rgb(frame));
        Ok(())
    }

    fn belief(&mut self, input: &ArenaInput<'_>) -> Result<BeliefHeader, TransportError> {
        let belief = OwnedBelief::lay_out(input)?;
        let header = belief.header;
        self.sent.push(Sent::Belief(belief));
        Ok(header)
    }
}

impl Outlet for Recorder {
    fn send_msg(&mut self, msg: &Msg) -> Result<(), TransportError> {
        self.sent.push(Sent::Msg(msg.clone()));
        Ok(())
    }
}

/// A core driven by hand.
#[derive(Debug)]
pub struct Harness<C> {
    /// The core.
    pub core: C,
    /// Its time (advance it by hand).
    pub time: ManualTime,
    /// Messages of another run dropped so far.
    pub other_run: OtherRunDrops,
}

impl<C> Harness<C> {
    /// Drives `core` from time zero.
    pub fn new(core: C) -> Self {
        Self {
            core,
            time: ManualTime::new(),
            other_run: OtherRunDrops::default(),
        }
    }

    /// Starts the core: its flow and what it sent.
    pub fn start<B>(&mut self) -> Result<(Flow, Vec<Sent>), ActorError>
    where
        C: ActorCore<B>,
    {
        let mut out = Outbox::new();
        let mut rec = Recorder::default();
        let flow = self.core.start(&self.time, &mut out);
        let flow = settle(&mut self.core, flow, &mut out, &mut rec, &self.time)?;
        Ok((flow, rec.sent))
    }

    /// One wake with `inputs`: what the core sent.
    pub fn wake<'a, B: 'a>(
        &mut self,
        inputs: impl IntoIterator<Item = Input<'a, B>>,
    ) -> Result<(Flow, Vec<Sent>), ActorError>
    where
        C: ActorCore<B>,
    {
        let mut out = Outbox::new();
        let mut rec = Recorder::default();
        let mut taken = Ok(());
        for input in inputs {
            taken = deliver(
                &mut self.core,
                input,
                &self.time,
                &mut out,
                &mut self.other_run,
            );
            if taken.is_err() {
                break;
            }
        }
        let flow = taken.and_then(|()| self.core.after_inputs(&self.time, &mut out));
        let flow = settle(&mut self.core, flow, &mut out, &mut rec, &self.time)?;
        Ok((flow, rec.sent))
    }

    /// One wake with control messages only.
    pub fn messages<B: 'static>(
        &mut self,
        msgs: impl IntoIterator<Item = Msg>,
    ) -> Result<(Flow, Vec<Sent>), ActorError>
    where
        C: ActorCore<B>,
    {
        self.wake(msgs.into_iter().map(Input::<B>::Message))
    }

    /// One tick: what the core sent.
    pub fn tick<B>(&mut self) -> Result<(Flow, Vec<Sent>), ActorError>
    where
        C: ActorCore<B>,
    {
        let mut out = Outbox::new();
        let mut rec = Recorder::default();
        let flow = self.core.on_tick(&self.time, &mut out);
        let flow = settle(&mut self.core, flow, &mut out, &mut rec, &self.time)?;
        Ok((flow, rec.sent))
    }
}

/// The control messages among `sent`.
pub fn msgs(sent: &[Sent]) -> Vec<&Msg> {
    sent.iter()
        .filter_map(|s| match s {
            Sent::Msg(m) => Some(m),
            _ => None,
        })
        .collect()
}

/// A tiny prior of OTD with order (0, 1, 2), trained once per test process (seconds).
pub fn tiny_prior() -> &'static PriorEnsemble {
    static PRIOR: OnceLock<PriorEnsemble> = OnceLock::new();
    PRIOR.get_or_init(|| {
        let training = PriorTraining {
            samples: 200,
            epochs: 5,
            hidden: 8,
            ..PriorTraining::default()
        };
        let otd = robrl_domains::Otd::with_order([0, 1, 2]);
        train_ensemble(&otd, Variant::Factored, &training, vec![], 1, &|| {})
            .expect("a tiny prior trains")
    })
}

/// A run of the default config under a unique prefix; its files in `/dev/shm` (the state
/// files) go when the guard drops.
pub fn test_run(tag: &str) -> (super::setup::RunSetup, RunFiles) {
    let prefix = crate::wire::RunPrefix::unique(tag).expect("valid prefix");
    let setup = super::setup::RunSetup::new(crate::config::Config::default(), prefix.clone())
        .expect("the default config is valid");
    (setup, RunFiles(prefix))
}

/// Removes a test run's files when dropped.
#[derive(Debug)]
pub struct RunFiles(pub crate::wire::RunPrefix);

impl Drop for RunFiles {
    fn drop(&mut self) {
        let _ = crate::wire::services::remove_run_files(&self.0);
    }
}
