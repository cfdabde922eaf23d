//! A session's messages on their way to its client, bounded in bytes: a
//! client that reads slowly holds at most [`Outbox::cap`] bytes of the
//! server's memory, not everything the session made for it meanwhile.
//!
//! What the queue gives up, it gives up in this order: an impostor update
//! is dropped when a newer image of the same object is queued behind it
//! (the client would draw it for one frame at most), only the newest Stats
//! is kept, and while still over the cap the lowest-priority impostors go,
//! returned to the caller so that the session asks for them again. Swaps,
//! updates held for a swap and ground patches (the no-holes guarantee rests
//! on them) are never dropped, and what is kept keeps its order.

use axum::extract::ws::Message;
use std::collections::VecDeque;

/// The pending bytes of one session by default: 8 MiB, a few seconds of
/// impostors at a browser's usual rate.
pub const DEFAULT_CAP: usize = 8 << 20;

/// What a queued message counts for besides its payload.
const OVERHEAD: usize = 64;

/// What a queued message is, for what may be dropped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kind {
    /// An impostor update; `held` waits for a swap, `ground` is a ground
    /// patch: neither is dropped over the cap.
    Impostor { object: u32, generation: u64, priority: f64, held: bool, ground: bool },
    /// Only the newest queued one is kept.
    Stats,
    /// Everything else: the scene info, swaps, pings, a close.
    Other,
}

impl Kind {
    fn droppable(&self) -> Option<f64> {
        match *self {
            Kind::Impostor { priority, held: false, ground: false, .. } => Some(priority),
            _ => None,
        }
    }
}

/// An update dropped before it was sent: its object and generation.
pub type Lost = (u32, u64);

#[derive(Debug)]
pub struct Outbox {
    queue: VecDeque<(Kind, Message, usize)>,
    bytes: usize,
    cap: usize,
    lost: u64,
    superseded: u64,
}

fn size(m: &Message) -> usize {
    OVERHEAD
        + match m {
            Message::Binary(b) => b.len(),
            Message::Text(t) => t.len(),
            Message::Ping(b) | Message::Pong(b) => b.len(),
            Message::Close(c) => c.as_ref().map_or(0, |c| c.reason.len()),
        }
}

impl Outbox {
    pub fn new(cap: usize) -> Self {
        Outbox { queue: VecDeque::new(), bytes: 0, cap, lost: 0, superseded: 0 }
    }

    pub fn cap(&self) -> usize {
        self.cap
    }

    /// The bytes queued (payloads and a small overhead per message).
    pub fn bytes(&self) -> usize {
        self.bytes
    }

    pub fn len(&self) -> usize {
        self.queue.len()
    }

    pub fn is_empty(&self) -> bool {
        self.queue.is_empty()
    }

    /// Updates dropped over the cap, and dropped for a newer image of their object.
    pub fn dropped(&self) -> (u64, u64) {
        (self.lost, self.superseded)
    }

    fn remove(&mut self, at: usize) -> (Kind, Message, usize) {
        let item = self.queue.remove(at).expect("an index in the queue");
        self.bytes -= item.2;
        item
    }

    /// Queues `message`; returns the updates dropped to stay within the
    /// cap, which the session is to ask for again.
    pub fn push(&mut self, kind: Kind, message: Message) -> Vec<Lost> {
        match kind {
            Kind::Stats => self.retain(|k| *k != Kind::Stats),
            Kind::Impostor { object, held: false, .. } => {
                let before = self.queue.len();
                self.retain(|k| !matches!(*k, Kind::Impostor { object: o, held: false, .. } if o == object));
                self.superseded += (before - self.queue.len()) as u64;
            }
            _ => {}
        }
        let n = size(&message);
        self.bytes += n;
        self.queue.push_back((kind, message, n));
        let mut lost = Vec::new();
        while self.bytes > self.cap {
            let lowest =
                self.queue.iter().enumerate().filter_map(|(i, (k, _, _))| k.droppable().map(|p| (i, p))).min_by(|a, b| a.1.total_cmp(&b.1));
            let Some((at, _)) = lowest else { break };
            if let (Kind::Impostor { object, generation, .. }, _, _) = self.remove(at) {
                lost.push((object, generation));
            }
        }
        self.lost += lost.len() as u64;
        lost
    }

    fn retain(&mut self, keep: impl Fn(&Kind) -> bool) {
        let mut freed = 0;
        self.queue.retain(|(k, _, n)| {
            let kept = keep(k);
            if !kept {
                freed += n;
            }
            kept
        });
        self.bytes -= freed;
    }

    /// The next message to send.
    pub fn pop(&mut self) -> Option<Message> {
        (!self.queue.is_empty()).then(|| self.remove(0).1)
    }

    /// Drops everything queued (a session that is closing sends only its close).
    pub fn clear(&mut self) {
        self.queue.clear();
        self.bytes = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn update(object: u32, generation: u64, priority: f64, bytes: usize) -> (Kind, Message) {
        let kind = Kind::Impostor { object, generation, priority, held: false, ground: false };
        (kind, Message::Binary(vec![0; bytes].into()))
    }

    fn push(o: &mut Outbox, (k, m): (Kind, Message)) -> Vec<Lost> {
        o.push(k, m)
    }

    #[test]
    fn a_newer_image_of_an_object_replaces_the_queued_one_and_stats_keep_the_newest() {
        let mut o = Outbox::new(1 << 20);
        assert!(push(&mut o, update(1, 1, 5.0, 100)).is_empty());
        push(&mut o, (Kind::Stats, Message::Binary(vec![1].into())));
        push(&mut o, update(2, 1, 5.0, 100));
        push(&mut o, update(1, 2, 5.0, 100));
        push(&mut o, (Kind::Stats, Message::Binary(vec![2].into())));
        assert_eq!(o.len(), 3);
        assert_eq!(o.bytes(), 200 + 1 + 3 * OVERHEAD);
        assert_eq!(o.dropped(), (0, 1));
        let sizes: Vec<usize> = std::iter::from_fn(|| o.pop()).map(|m| size(&m) - OVERHEAD).collect();
        assert_eq!(sizes, [100, 100, 1], "object 2, object 1's newer image, the newest stats");
        assert_eq!(o.bytes(), 0);
    }

    #[test]
    fn over_the_cap_the_lowest_priority_impostors_go_and_swaps_held_updates_and_patches_stay() {
        let mut o = Outbox::new(10_000);
        let swap = Message::Binary(vec![0; 3000].into());
        push(&mut o, (Kind::Other, swap));
        let held = Kind::Impostor { object: 9, generation: 1, priority: 0.0, held: true, ground: false };
        push(&mut o, (held, Message::Binary(vec![0; 3000].into())));
        let patch = Kind::Impostor { object: 8, generation: 1, priority: 0.0, held: false, ground: true };
        push(&mut o, (patch, Message::Binary(vec![0; 3000].into())));
        assert!(push(&mut o, update(1, 1, 2.0, 500)).is_empty());
        assert_eq!(push(&mut o, update(2, 4, 1.0, 500)), [(2, 4)], "the lowest priority goes first");
        assert_eq!(push(&mut o, update(3, 7, 0.5, 500)), [(3, 7)], "the newest, when it is the lowest");
        assert!(o.bytes() <= o.cap());
        // Nothing left to drop: what must arrive stays, over the cap.
        let lost = push(&mut o, (Kind::Other, Message::Binary(vec![0; 5000].into())));
        assert_eq!(lost, [(1, 1)]);
        assert!(o.bytes() > o.cap());
        assert_eq!(o.len(), 4);
        assert_eq!(o.dropped(), (3, 0));
    }
}
