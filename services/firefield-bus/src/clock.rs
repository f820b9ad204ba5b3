//! Where services take `now` from (docs/protocol.md, "Stamps and order"): the wall clock across
//! processes, a shared simulated clock inside the demo and in-process tests.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// A source of `stamp_ns` values: nanoseconds since the Unix epoch.
pub trait Clock: Send + Sync {
    /// The current time, ns since the Unix epoch.
    fn now_ns(&self) -> u64;
}

impl<C: Clock + ?Sized> Clock for Arc<C> {
    fn now_ns(&self) -> u64 {
        (**self).now_ns()
    }
}

impl<C: Clock + ?Sized> Clock for &C {
    fn now_ns(&self) -> u64 {
        (**self).now_ns()
    }
}

/// The system's real-time clock.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WallClock;

impl Clock for WallClock {
    /// `SystemTime::now()` since the Unix epoch; 0 if the system clock is set before 1970,
    /// `u64::MAX` after the year 2554.
    fn now_ns(&self) -> u64 {
        SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
    }
}

/// A simulated clock that moves only when told to; clones share the same time, so one driver
/// can run every in-process service faster (or slower) than real time.
#[derive(Debug, Clone, Default)]
pub struct SimClock {
    now_ns: Arc<AtomicU64>,
}

impl SimClock {
    /// A clock reading `start_ns`.
    #[must_use]
    pub fn new(start_ns: u64) -> Self {
        Self {
            now_ns: Arc::new(AtomicU64::new(start_ns)),
        }
    }

    /// Sets the time to `now_ns` (it may go backwards: replay tools rewind).
    pub fn set(&self, now_ns: u64) {
        self.now_ns.store(now_ns, Ordering::SeqCst);
    }

    /// Moves the time forward by `step_ns` (saturating at `u64::MAX`).
    pub fn advance_ns(&self, step_ns: u64) {
        // The closure never returns `None`, so the update always happens.
        let _ = self
            .now_ns
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |t| {
                Some(t.saturating_add(step_ns))
            });
    }

    /// Moves the time forward by `step` (saturating at `u64::MAX`).
    pub fn advance(&self, step: Duration) {
        self.advance_ns(u64::try_from(step.as_nanos()).unwrap_or(u64::MAX));
    }
}

impl Clock for SimClock {
    fn now_ns(&self) -> u64 {
        self.now_ns.load(Ordering::SeqCst)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wall_clock_is_after_2020() {
        // 2020-01-01T00:00:00Z.
        assert!(WallClock.now_ns() > 1_577_836_800_000_000_000);
    }

    #[test]
    fn sim_clock_saturates() {
        let clock = SimClock::new(u64::MAX - 1);
        clock.advance_ns(5);
        assert_eq!(clock.now_ns(), u64::MAX);
        clock.advance(Duration::MAX);
        assert_eq!(clock.now_ns(), u64::MAX);
    }

    #[test]
    fn clocks_work_behind_arc_dyn() {
        fn stamp(clock: &impl Clock) -> u64 {
            clock.now_ns()
        }
        let sim = SimClock::new(7);
        let shared: Arc<dyn Clock> = Arc::new(sim.clone());
        sim.advance(Duration::from_nanos(3));
        assert_eq!(shared.now_ns(), 10);
        assert_eq!(stamp(&shared), 10);
    }
}
