//! The queue of one live-view client: bounded in bytes, it drops its oldest messages (and counts
//! them) when the client reads slower than the run publishes.
//!
//! Guarantees: [`DropQueue::push`] never blocks and never fails; after it the queue holds at
//! most its budget of bytes, or only the message just pushed when that alone is larger; what
//! it keeps is the newest messages, in push order; every message it drops is counted once in
//! [`DropQueue::dropped`].

use std::collections::VecDeque;

/// A byte-bounded FIFO that drops from the front.
#[derive(Debug)]
pub struct DropQueue<T> {
    items: VecDeque<(T, usize)>,
    bytes: usize,
    budget: usize,
    dropped: u64,
}

impl<T> DropQueue<T> {
    /// An empty queue holding at most `budget` bytes.
    pub fn new(budget: usize) -> Self {
        Self {
            items: VecDeque::new(),
            bytes: 0,
            budget,
            dropped: 0,
        }
    }

    /// Appends `item` of `bytes` bytes, dropping the oldest messages while the queue is over
    /// its budget.
    pub fn push(&mut self, item: T, bytes: usize) {
        self.items.push_back((item, bytes));
        self.bytes += bytes;
        while self.bytes > self.budget && self.items.len() > 1 {
            if let Some((_, size)) = self.items.pop_front() {
                self.bytes -= size;
                self.dropped += 1;
            }
        }
    }

    /// Takes every queued message, oldest first.
    pub fn take_all(&mut self) -> Vec<T> {
        self.bytes = 0;
        self.items.drain(..).map(|(item, _)| item).collect()
    }

    /// Messages queued.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Nothing is queued.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Bytes queued.
    pub fn bytes(&self) -> usize {
        self.bytes
    }

    /// Messages dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_queue_drops_its_oldest_and_counts_them() {
        let mut q = DropQueue::new(10);
        for i in 0..4 {
            q.push(i, 3);
        }
        // 12 bytes > 10: the oldest went.
        assert_eq!((q.len(), q.bytes(), q.dropped()), (3, 9, 1));
        q.push(4, 4);
        // 13 > 10: 1 dropped, then 10 <= 10.
        assert_eq!((q.len(), q.bytes(), q.dropped()), (3, 10, 2));
        assert_eq!(q.take_all(), vec![2, 3, 4]);
        assert!(q.is_empty());
        assert_eq!((q.bytes(), q.dropped()), (0, 2));
    }

    #[test]
    fn a_message_larger_than_the_budget_is_kept_alone() {
        let mut q = DropQueue::new(10);
        q.push("small", 2);
        q.push("huge", 50);
        assert_eq!((q.len(), q.dropped()), (1, 1));
        q.push("next", 1);
        assert_eq!(q.take_all(), vec!["next"]);
        assert_eq!(q.dropped(), 2);
    }

    #[test]
    fn within_the_budget_nothing_is_dropped() {
        let mut q = DropQueue::new(100);
        for i in 0..10 {
            q.push(i, 10);
        }
        assert_eq!((q.len(), q.dropped()), (10, 0));
        assert_eq!(q.take_all(), (0..10).collect::<Vec<_>>());
    }
}
