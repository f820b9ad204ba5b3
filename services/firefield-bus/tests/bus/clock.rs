//! A simulated clock shared between clones and threads.

use std::time::Duration;

use firefield_bus::{Clock, SimClock, WallClock};

#[test]
fn sim_clock_clones_share_one_time() {
    let clock = SimClock::new(1_000);
    let copies: Vec<SimClock> = (0..4).map(|_| clock.clone()).collect();
    assert!(copies.iter().all(|c| c.now_ns() == 1_000));

    copies[2].advance(Duration::from_millis(5));
    assert!(copies.iter().all(|c| c.now_ns() == 5_001_000));
    assert_eq!(clock.now_ns(), 5_001_000);

    // From other threads, concurrently: no step is lost.
    std::thread::scope(|scope| {
        for copy in &copies {
            scope.spawn(move || {
                for _ in 0..1000 {
                    copy.advance_ns(1);
                }
            });
        }
    });
    assert_eq!(clock.now_ns(), 5_005_000);

    clock.set(42);
    assert!(copies.iter().all(|c| c.now_ns() == 42));
}

#[test]
fn wall_clock_follows_system_time() {
    let before = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos();
    let now = u128::from(WallClock.now_ns());
    let after = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos();
    assert!(before <= now && now <= after);
}
