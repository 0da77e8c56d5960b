//! Where the recorder's messages go: the MCAP file of `--record`, the live view of `--live`, or
//! both, behind one [`Output`] so that the recorder converts and serializes each message once
//! for all of them.
//!
//! Guarantees: every output of a pair gets the same bytes with the same log and publish times;
//! an output that does not [`Output::wants`] a topic is never handed its messages, and the
//! recorder skips converting and serializing a message no output wants.

use super::sink::SinkError;
use super::topics::Topic;

/// A destination of the recorder's messages.
pub trait Output {
    /// Whether a message of `topic` would go anywhere now (the file: always; the live view: while
    /// a client subscribes to it).
    fn wants(&self, topic: Topic) -> bool;

    /// Takes the JSON `message` of `topic`, received at `log_ns`, published at `publish_ns`.
    fn write(
        &mut self,
        topic: Topic,
        log_ns: u64,
        publish_ns: u64,
        message: &[u8],
    ) -> Result<(), SinkError>;

    /// The step's messages are all written (the file closes and flushes its chunk).
    fn end_of_step(&mut self) -> Result<(), SinkError>;
}

/// No output at all when `None`.
impl<O: Output> Output for Option<O> {
    fn wants(&self, topic: Topic) -> bool {
        self.as_ref().is_some_and(|o| o.wants(topic))
    }

    fn write(
        &mut self,
        topic: Topic,
        log_ns: u64,
        publish_ns: u64,
        message: &[u8],
    ) -> Result<(), SinkError> {
        match self {
            Some(o) => o.write(topic, log_ns, publish_ns, message),
            None => Ok(()),
        }
    }

    fn end_of_step(&mut self) -> Result<(), SinkError> {
        self.as_mut().map_or(Ok(()), Output::end_of_step)
    }
}

/// Both outputs, each with what it wants; the first's failure is reported, after the second
/// had its message.
impl<A: Output, B: Output> Output for (A, B) {
    fn wants(&self, topic: Topic) -> bool {
        self.0.wants(topic) || self.1.wants(topic)
    }

    fn write(
        &mut self,
        topic: Topic,
        log_ns: u64,
        publish_ns: u64,
        message: &[u8],
    ) -> Result<(), SinkError> {
        let first = if self.0.wants(topic) {
            self.0.write(topic, log_ns, publish_ns, message)
        } else {
            Ok(())
        };
        if self.1.wants(topic) {
            self.1.write(topic, log_ns, publish_ns, message)?;
        }
        first
    }

    fn end_of_step(&mut self) -> Result<(), SinkError> {
        let first = self.0.end_of_step();
        self.1.end_of_step()?;
        first
    }
}
