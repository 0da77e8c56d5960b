//! The live view's clients and what each has subscribed to: the recorder hands every message to
//! [`Hub::publish`], which queues it for each client subscribed to its channel.
//!
//! Guarantees:
//! - [`Hub::publish`] does no I/O and never waits on a client: it takes two short locks, shares
//!   the message's bytes once among the clients and pushes them into each subscribed client's
//!   [`DropQueue`], which drops that client's oldest messages (counted) when it falls behind;
//! - [`Hub::wants`] is one atomic load, true exactly while some client subscribes to the topic;
//! - every message queued for a client is counted in [`Hub::stats`] once: sent, dropped or still
//!   queued, whether the client is still connected or has left.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use tokio::sync::Notify;

use super::queue::DropQueue;
use crate::record::topics::Topic;

/// Largest backlog of one client, bytes (about 7 steps of every channel).
pub const CLIENT_BUDGET: usize = 8 << 20;

/// A message queued for a client.
#[derive(Clone, Debug)]
pub struct Outgoing {
    /// The client's subscription.
    pub subscription: u32,
    /// Receive time, ns since the Unix epoch.
    pub log_ns: u64,
    /// The JSON message, shared among the clients.
    pub payload: Arc<[u8]>,
}

/// What the live view did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LiveStats {
    /// Clients that connected.
    pub clients: u64,
    /// Messages sent to clients.
    pub sent: u64,
    /// Messages dropped for clients that read too slowly.
    pub dropped: u64,
    /// Messages still queued for the clients connected when the statistics were taken (at
    /// [`LiveServer::stop`](super::LiveServer::stop): never sent).
    pub queued: u64,
}

#[derive(Debug)]
struct Subscribed {
    subscriptions: BTreeMap<u32, Topic>,
    queue: DropQueue<Outgoing>,
}

/// One connected client.
#[derive(Debug)]
pub struct Client {
    state: Mutex<Subscribed>,
    sent: AtomicU64,
    /// Woken when a message is queued.
    pub wake: Notify,
}

impl Client {
    fn state(&self) -> MutexGuard<'_, Subscribed> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Takes every queued message, oldest first, counting them as sent.
    pub fn take(&self) -> Vec<Outgoing> {
        let taken = self.state().queue.take_all();
        self.sent.fetch_add(taken.len() as u64, Ordering::Relaxed);
        taken
    }

    /// Messages dropped for this client.
    pub fn dropped(&self) -> u64 {
        self.state().queue.dropped()
    }

    /// Messages taken to be sent to this client.
    pub fn sent(&self) -> u64 {
        self.sent.load(Ordering::Relaxed)
    }

    fn topics(&self) -> u64 {
        self.state()
            .subscriptions
            .values()
            .fold(0, |mask, topic| mask | bit(*topic))
    }
}

fn bit(topic: Topic) -> u64 {
    1 << (topic.channel_id() - 1)
}

/// Every connected client.
#[derive(Debug)]
pub struct Hub {
    clients: Mutex<Vec<Arc<Client>>>,
    wanted: AtomicU64,
    budget: usize,
    left: Mutex<LiveStats>,
}

impl Hub {
    /// No clients; each will queue at most `budget` bytes.
    pub fn new(budget: usize) -> Self {
        Self {
            clients: Mutex::new(Vec::new()),
            wanted: AtomicU64::new(0),
            budget,
            left: Mutex::new(LiveStats::default()),
        }
    }

    fn clients(&self) -> MutexGuard<'_, Vec<Arc<Client>>> {
        self.clients.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn left(&self) -> MutexGuard<'_, LiveStats> {
        self.left.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A new client, subscribed to nothing.
    pub fn join(&self) -> Arc<Client> {
        let client = Arc::new(Client {
            state: Mutex::new(Subscribed {
                subscriptions: BTreeMap::new(),
                queue: DropQueue::new(self.budget),
            }),
            sent: AtomicU64::new(0),
            wake: Notify::new(),
        });
        self.clients().push(Arc::clone(&client));
        self.left().clients += 1;
        client
    }

    /// `client` is gone: its counts go to the totals.
    pub fn leave(&self, client: &Arc<Client>) {
        self.clients().retain(|c| !Arc::ptr_eq(c, client));
        let mut left = self.left();
        left.sent += client.sent();
        left.dropped += client.dropped();
        drop(left);
        self.rewant();
    }

    /// `client` subscribes to `topic` as `subscription` (replacing a subscription of that id).
    pub fn subscribe(&self, client: &Client, subscription: u32, topic: Topic) {
        client.state().subscriptions.insert(subscription, topic);
        self.rewant();
    }

    /// `client` ends `subscription` (one it does not have is ignored).
    pub fn unsubscribe(&self, client: &Client, subscription: u32) {
        client.state().subscriptions.remove(&subscription);
        self.rewant();
    }

    fn rewant(&self) {
        let mask = self.clients().iter().fold(0, |m, c| m | c.topics());
        self.wanted.store(mask, Ordering::Relaxed);
    }

    /// Some client subscribes to `topic`.
    pub fn wants(&self, topic: Topic) -> bool {
        self.wanted.load(Ordering::Relaxed) & bit(topic) != 0
    }

    /// Queues `message` of `topic`, received at `log_ns`, for every client subscribed to it.
    pub fn publish(&self, topic: Topic, log_ns: u64, message: &[u8]) {
        if !self.wants(topic) {
            return;
        }
        let payload: Arc<[u8]> = message.into();
        for client in self.clients().iter() {
            let mut state = client.state();
            let Subscribed {
                subscriptions,
                queue,
            } = &mut *state;
            let mut queued = false;
            for (&subscription, _) in subscriptions.iter().filter(|(_, t)| **t == topic) {
                let outgoing = Outgoing {
                    subscription,
                    log_ns,
                    payload: Arc::clone(&payload),
                };
                queue.push(outgoing, payload.len());
                queued = true;
            }
            drop(state);
            if queued {
                client.wake.notify_one();
            }
        }
    }

    /// What the live view did so far, the connected clients included.
    pub fn stats(&self) -> LiveStats {
        let mut stats = *self.left();
        for client in self.clients().iter() {
            stats.sent += client.sent();
            stats.dropped += client.dropped();
            stats.queued += client.state().queue.len() as u64;
        }
        stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::Stream;

    const DEPTH: Topic = Topic::Stream(Stream::DepthFrame);
    const ACTION: Topic = Topic::Stream(Stream::Action);

    #[test]
    fn a_message_goes_to_the_subscribers_of_its_channel_only() {
        let hub = Hub::new(1 << 20);
        assert!(!hub.wants(DEPTH));
        let a = hub.join();
        let b = hub.join();
        hub.subscribe(&a, 1, DEPTH);
        hub.subscribe(&b, 9, ACTION);
        assert!(hub.wants(DEPTH) && hub.wants(ACTION));
        assert!(!hub.wants(Topic::Timing));
        hub.publish(DEPTH, 5, b"d");
        hub.publish(ACTION, 6, b"a");
        hub.publish(Topic::Timing, 7, b"t");
        let got: Vec<_> = a
            .take()
            .into_iter()
            .map(|m| (m.subscription, m.log_ns))
            .collect();
        assert_eq!(got, vec![(1, 5)]);
        let got = b.take();
        assert_eq!(
            (got.len(), got[0].subscription, &*got[0].payload),
            (1, 9, &b"a"[..])
        );
        hub.unsubscribe(&a, 1);
        assert!(!hub.wants(DEPTH));
        hub.leave(&b);
        assert!(!hub.wants(ACTION));
        assert_eq!(
            hub.stats(),
            LiveStats {
                clients: 2,
                sent: 2,
                dropped: 0,
                queued: 0
            }
        );
    }

    #[test]
    fn a_client_that_does_not_read_loses_its_oldest_messages_and_not_the_others() {
        let hub = Hub::new(10);
        let slow = hub.join();
        let fast = hub.join();
        hub.subscribe(&slow, 1, DEPTH);
        hub.subscribe(&fast, 1, DEPTH);
        let mut fast_got = Vec::new();
        for t in 0..6u64 {
            hub.publish(DEPTH, t, b"12345");
            fast_got.extend(fast.take().into_iter().map(|m| m.log_ns));
        }
        assert_eq!(fast_got, (0..6).collect::<Vec<_>>());
        let slow_got: Vec<u64> = slow.take().into_iter().map(|m| m.log_ns).collect();
        assert_eq!(slow_got, vec![4, 5]);
        assert_eq!((slow.dropped(), fast.dropped()), (4, 0));
        assert_eq!((hub.stats().dropped, hub.stats().queued), (4, 0));
        hub.publish(DEPTH, 6, b"12345");
        assert_eq!(hub.stats().queued, 2, "one each");
        hub.leave(&slow);
        assert_eq!(hub.stats().dropped, 4, "counted once after it left");
    }
}
