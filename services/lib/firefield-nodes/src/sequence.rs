//! Inputs from several publishers, put in one order that does not depend on when they arrive.
//!
//! A service that takes the robot's pose and LiDAR from the robot and hot clusters from
//! perception receives them over different links: two subscribers (the service and a recorder)
//! see them interleaved differently, and the field's fire decisions depend on the interleaving
//! (a fire is cleared only where the last field's walls do not hide it). The [`Sequencer`]
//! releases inputs in the order of their stamps instead, so that a recording re-run through the
//! same sequencer (`firefield replay --run-edge`) gives the same outputs, bit for bit.
//!
//! The order is the key (`stamp_ns`, stream, arrival on that stream). An input is held until no
//! input still to come can sort before it: every *periodic* stream (one that publishes steadily,
//! such as the pose or a sensor) has delivered an input stamped at least as late, or has gone
//! quiet (its newest stamp is more than `stale_ns` behind the newest stamp seen), or the hold
//! is forced: the buffer is full, or the caller flushes (the next input has waited too long on
//! the wall clock, or a recording has ended). *Sporadic* streams (goals, operator commands,
//! config) never hold anything up, and their stamps do not count as time gone by.
//!
//! The order is exact while each periodic stream's stamps increase and no input is forced out;
//! an input that arrives after one that sorts after it was released (a late one) is released
//! next and counted. The delay added is the lag of the slowest periodic stream (perception's
//! processing time, for the field).

use std::collections::{BTreeMap, VecDeque};

/// How a stream of inputs behaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cadence {
    /// Published steadily with increasing stamps: later inputs wait for it.
    Periodic,
    /// Published now and then (commands): it never holds up other inputs.
    Sporadic,
}

/// An input type with streams to put in order: the field's and the planner's inputs.
pub trait Sequenced: Sized {
    /// The streams in rank order (at equal stamps the earlier stream's input comes first).
    const CADENCE: &'static [Cadence];
    /// A quiet periodic stream holds the others up for at most this much stamp time.
    const STALE_NS: u64 = 1_000_000_000;
    /// At most this many inputs are held.
    const CAPACITY: usize;

    /// This input's stream (its index in [`Sequenced::CADENCE`]).
    fn stream(&self) -> usize;

    fn stamp_ns(&self) -> u64;

    /// A sequencer of these inputs, holding items of type `T` (the input itself, or the input
    /// with the instant it arrived).
    #[must_use]
    fn sequencer<T>() -> Sequencer<T> {
        Sequencer::new(Self::CADENCE, Self::STALE_NS, Self::CAPACITY)
    }

    /// Pushes this input into `sequencer` on its stream at its stamp.
    fn push_into(self, sequencer: &mut Sequencer<Self>) {
        sequencer.push(self.stream(), self.stamp_ns(), self);
    }
}

/// The sort key of an input: its stamp, its stream's rank, its arrival on that stream.
type Key = (u64, usize, u64);

/// Counters of what did not go by the book.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SequencerStats {
    /// Inputs released.
    pub released: u64,
    /// Inputs that arrived after one sorting after them had been released.
    pub late: u64,
    /// Inputs released without waiting, because the buffer was full or it was flushed.
    pub forced: u64,
}

/// See the module documentation.
#[derive(Debug)]
pub struct Sequencer<T> {
    cadence: Vec<Cadence>,
    /// The newest stamp of each stream.
    last: Vec<Option<u64>>,
    /// The first stamp seen on a periodic stream: a periodic stream that never delivered is
    /// quiet once the newest periodic stamp is `stale_ns` past it.
    first: Option<u64>,
    /// The newest stamp seen on a periodic stream.
    newest: Option<u64>,
    stale_ns: u64,
    capacity: usize,
    buffer: BTreeMap<Key, T>,
    late: VecDeque<T>,
    released: Option<Key>,
    arrivals: u64,
    stats: SequencerStats,
}

impl<T> Sequencer<T> {
    /// A sequencer of streams ranked by position in `cadence` (at equal stamps the earlier
    /// stream's input comes first), waiting at most `stale_ns` of stamp time for a quiet
    /// periodic stream, holding at most `capacity` inputs.
    #[must_use]
    pub fn new(cadence: &[Cadence], stale_ns: u64, capacity: usize) -> Self {
        Self {
            cadence: cadence.to_vec(),
            last: vec![None; cadence.len()],
            first: None,
            newest: None,
            stale_ns,
            capacity: capacity.max(1),
            buffer: BTreeMap::new(),
            late: VecDeque::new(),
            released: None,
            arrivals: 0,
            stats: SequencerStats::default(),
        }
    }

    /// Takes an input of `stream` (an index into the cadences; out of range is taken as the
    /// last stream) stamped `stamp_ns`.
    pub fn push(&mut self, stream: usize, stamp_ns: u64, item: T) {
        let stream = stream.min(self.cadence.len().saturating_sub(1));
        self.arrivals += 1;
        let key = (stamp_ns, stream, self.arrivals);
        if let Some(slot) = self.last.get_mut(stream) {
            *slot = Some(slot.map_or(stamp_ns, |l| l.max(stamp_ns)));
        }
        // Only periodic stamps tell how far time has gone: a command stamped by a clock that
        // is far ahead must not make every sensor stream look quiet.
        if self.cadence.get(stream) == Some(&Cadence::Periodic) {
            self.first.get_or_insert(stamp_ns);
            self.newest = Some(self.newest.map_or(stamp_ns, |n| n.max(stamp_ns)));
        }
        if self.released.is_some_and(|r| key < r) {
            self.stats.late += 1;
            self.late.push_back(item);
        } else {
            self.buffer.insert(key, item);
        }
    }

    /// The next input whose turn it is, if any.
    pub fn pop(&mut self) -> Option<T> {
        if let Some(item) = self.late.pop_front() {
            self.stats.released += 1;
            return Some(item);
        }
        let (&key, _) = self.buffer.first_key_value()?;
        if self.buffer.len() > self.capacity {
            self.stats.forced += 1;
        } else if !self.is_due(key) {
            return None;
        }
        self.take_first()
    }

    /// The next input in order, whether or not its turn has come: when nothing has arrived for
    /// a while, or at the end of a recording.
    pub fn flush(&mut self) -> Option<T> {
        if let Some(item) = self.pop() {
            return Some(item);
        }
        let item = self.take_first()?;
        self.stats.forced += 1;
        Some(item)
    }

    /// The input that is next in order (what everything else waits behind), if any.
    #[must_use]
    pub fn peek(&self) -> Option<&T> {
        self.late
            .front()
            .or_else(|| self.buffer.first_key_value().map(|(_, item)| item))
    }

    /// Inputs held.
    #[must_use]
    pub fn len(&self) -> usize {
        self.buffer.len() + self.late.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    #[must_use]
    pub fn stats(&self) -> SequencerStats {
        self.stats
    }

    fn take_first(&mut self) -> Option<T> {
        let (key, item) = self.buffer.pop_first()?;
        self.released = Some(self.released.map_or(key, |r| r.max(key)));
        self.stats.released += 1;
        Some(item)
    }

    /// Whether no input still to come can sort before `key`.
    fn is_due(&self, key: Key) -> bool {
        let (stamp, stream, _) = key;
        let newest = self.newest.unwrap_or(stamp);
        self.cadence.iter().enumerate().all(|(k, cadence)| {
            if k == stream || *cadence == Cadence::Sporadic {
                return true;
            }
            match self.last.get(k).copied().flatten() {
                // Its next input is stamped later than its last (`Periodic`): it sorts after.
                Some(last) => last >= stamp || newest.saturating_sub(last) > self.stale_ns,
                None => newest.saturating_sub(self.first.unwrap_or(newest)) > self.stale_ns,
            }
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    const S: Cadence = Cadence::Sporadic;
    const P: Cadence = Cadence::Periodic;

    fn drain<T>(s: &mut Sequencer<T>) -> Vec<T> {
        std::iter::from_fn(|| s.pop()).collect()
    }

    #[test]
    fn an_input_waits_for_every_periodic_stream_to_pass_its_stamp() {
        // 0 pose, 1 lidar (periodic), 2 command (sporadic).
        let mut s = Sequencer::new(&[P, P, S], 1_000, 64);
        s.push(1, 10, "lidar 10");
        assert_eq!(drain(&mut s), Vec::<&str>::new(), "no pose at 10 yet");
        s.push(2, 5, "command 5");
        assert_eq!(
            drain(&mut s),
            Vec::<&str>::new(),
            "the pose may still come before 5"
        );
        s.push(0, 10, "pose 10");
        // At equal stamps the lower stream comes first.
        assert_eq!(drain(&mut s), ["command 5", "pose 10", "lidar 10"]);
        s.push(0, 20, "pose 20");
        assert_eq!(drain(&mut s), Vec::<&str>::new(), "lidar may still send 15");
        s.push(1, 15, "lidar 15");
        assert_eq!(drain(&mut s), ["lidar 15"]);
        s.push(1, 25, "lidar 25");
        assert_eq!(drain(&mut s), ["pose 20"]);
        assert_eq!(s.len(), 1);
    }

    #[test]
    fn the_order_does_not_depend_on_the_arrival_order() {
        // Three periodic streams at different rates; every arrival order that keeps each
        // stream's own order gives the same release order.
        let a: Vec<(usize, u64)> = (0..20).map(|i| (0, i * 10)).collect();
        let b: Vec<(usize, u64)> = (0..14).map(|i| (1, i * 15 + 3)).collect();
        let c: Vec<(usize, u64)> = (0..7).map(|i| (2, i * 30)).collect();
        let mut reference = None;
        let mut rng = 7_u64;
        for _ in 0..200 {
            let (mut ia, mut ib, mut ic) = (0, 0, 0);
            let mut s = Sequencer::new(&[P, P, P], 1_000, 1_000);
            let mut out = Vec::new();
            while ia < a.len() || ib < b.len() || ic < c.len() {
                rng = rng.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                let pick = (rng >> 33) % 3;
                let next = match pick {
                    0 if ia < a.len() => {
                        ia += 1;
                        a[ia - 1]
                    }
                    1 if ib < b.len() => {
                        ib += 1;
                        b[ib - 1]
                    }
                    2 if ic < c.len() => {
                        ic += 1;
                        c[ic - 1]
                    }
                    _ => continue,
                };
                s.push(next.0, next.1, next);
                out.extend(drain(&mut s));
            }
            out.extend(std::iter::from_fn(|| s.flush()));
            assert_eq!(s.stats().late, 0);
            let mut sorted = out.clone();
            sorted.sort_by_key(|&(stream, stamp)| (stamp, stream));
            assert_eq!(out, sorted, "released in stamp order");
            match &reference {
                None => reference = Some(out),
                Some(r) => assert_eq!(&out, r),
            }
        }
    }

    #[test]
    fn a_quiet_stream_stops_holding_the_others_up() {
        let mut s = Sequencer::new(&[P, P], 100, 64);
        s.push(0, 0, 0);
        assert_eq!(drain(&mut s), Vec::<u64>::new(), "stream 1 may start at 0");
        s.push(0, 50, 50);
        assert_eq!(drain(&mut s), Vec::<u64>::new());
        // 101 ns of stamps without a word from stream 1: it is not waited for.
        s.push(0, 101, 101);
        assert_eq!(drain(&mut s), [0, 50, 101]);
        // It speaks again: it is waited for again.
        s.push(1, 150, 150);
        s.push(0, 160, 160);
        assert_eq!(drain(&mut s), [150]);
    }

    #[test]
    fn a_late_input_is_released_next_and_counted() {
        let mut s = Sequencer::new(&[P, S], 1_000, 64);
        s.push(0, 10, "pose 10");
        s.push(1, 10, "goal 10");
        assert_eq!(drain(&mut s), ["pose 10", "goal 10"]);
        s.push(1, 5, "goal 5");
        assert_eq!(drain(&mut s), ["goal 5"]);
        assert_eq!(s.stats().late, 1);
    }

    #[test]
    fn a_full_buffer_and_a_flush_release_in_order_without_waiting() {
        let mut s = Sequencer::new(&[P, P], u64::MAX, 3);
        for t in [4, 1, 3, 2] {
            s.push(1, t, t);
        }
        // Stream 0 never spoke and is never taken as quiet: only the capacity releases.
        assert_eq!(drain(&mut s), [1]);
        assert_eq!(
            std::iter::from_fn(|| s.flush()).collect::<Vec<_>>(),
            [2, 3, 4]
        );
        assert_eq!(
            s.stats(),
            SequencerStats {
                released: 4,
                late: 0,
                forced: 4
            }
        );
        assert!(s.is_empty());
    }
}
