//! At most one warning line per key per second, however fast bad payloads arrive.

use std::collections::HashMap;
use std::time::{Duration, Instant};

/// Rate limit of the invalid-payload warnings, per key.
pub(crate) const WARN_PERIOD: Duration = Duration::from_secs(1);

/// Keys remembered at most (a fleet subscription sees one key per robot); beyond this the
/// stale entries are forgotten.
const MAX_KEYS: usize = 1024;

#[derive(Debug, Default)]
pub(crate) struct WarnLimiter {
    gates: HashMap<String, Gate>,
}

#[derive(Debug)]
struct Gate {
    last_line: Instant,
    suppressed: u64,
}

impl WarnLimiter {
    /// `Some(n)` when a line may be written for `key` at `now`, `n` being the number of lines
    /// suppressed for that key since the previous one; `None` when this one is suppressed.
    pub(crate) fn admit(&mut self, key: &str, now: Instant) -> Option<u64> {
        if let Some(gate) = self.gates.get_mut(key) {
            if now.saturating_duration_since(gate.last_line) < WARN_PERIOD {
                gate.suppressed += 1;
                return None;
            }
            let suppressed = gate.suppressed;
            *gate = Gate {
                last_line: now,
                suppressed: 0,
            };
            return Some(suppressed);
        }
        if self.gates.len() >= MAX_KEYS {
            self.gates
                .retain(|_, gate| now.saturating_duration_since(gate.last_line) < WARN_PERIOD);
        }
        self.gates.insert(
            key.to_owned(),
            Gate {
                last_line: now,
                suppressed: 0,
            },
        );
        Some(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_line_per_key_per_second() {
        let mut limiter = WarnLimiter::default();
        let t0 = Instant::now();
        assert_eq!(limiter.admit("a", t0), Some(0));
        assert_eq!(limiter.admit("a", t0 + Duration::from_millis(10)), None);
        assert_eq!(limiter.admit("a", t0 + Duration::from_millis(999)), None);
        // Another key has its own budget.
        assert_eq!(limiter.admit("b", t0 + Duration::from_millis(500)), Some(0));
        // A second later, the line reports how many were swallowed.
        assert_eq!(limiter.admit("a", t0 + Duration::from_secs(1)), Some(2));
        assert_eq!(limiter.admit("a", t0 + Duration::from_millis(1500)), None);
        assert_eq!(
            limiter.admit("a", t0 + Duration::from_millis(2100)),
            Some(1)
        );
    }

    #[test]
    fn forgets_stale_keys_beyond_the_bound() {
        let mut limiter = WarnLimiter::default();
        let t0 = Instant::now();
        for i in 0..MAX_KEYS {
            limiter.admit(&format!("k{i}"), t0);
        }
        assert_eq!(limiter.gates.len(), MAX_KEYS);
        assert_eq!(limiter.admit("new", t0 + Duration::from_secs(2)), Some(0));
        assert_eq!(limiter.gates.len(), 1);
    }
}
