//! Late joiners see the latest state at once, without a new put.

use firefield_bus::CBOR;
use firefield_proto::codec;
use firefield_proto::keys::{self, topic};
use firefield_proto::msg::{Goal, Grid, GridSpec, GridUpdate, Header};

use crate::common::{STAMP_NS, connect_slowly, connect_to, listener, spot, within};

fn grid(stamp_ns: u64, first_cell: u8) -> Grid {
    let spec = GridSpec {
        width: 3,
        height: 2,
        resolution_m: 0.5,
        origin_x_m: -1.0,
        origin_y_m: 2.0,
    };
    Grid::occupancy_from_u8(
        Header::map(stamp_ns, &spot()),
        spec,
        vec![first_cell, 0, 127, 254, 255, 3],
    )
    .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_late_subscriber_gets_the_last_grid_without_a_new_put() {
    let a = listener().await;
    let grids = within("publisher", a.publisher(topic::OCCUPANCY, true))
        .await
        .unwrap();
    within("put 1", grids.put(&grid(STAMP_NS, 1)))
        .await
        .unwrap();
    let latest = grid(STAMP_NS + 1, 2);
    within("put 2", grids.put(&latest)).await.unwrap();

    // Only now does the other session exist.
    let b = connect_to(&a).await;
    let mut late = within("subscribe", b.subscribe(topic::OCCUPANCY, 4))
        .await
        .unwrap();
    // At once: the history was fetched before `subscribe` returned.
    assert_eq!(late.try_recv(), Some(latest.clone()));
    assert_eq!(late.try_recv(), None, "only the latest value is kept");
    assert_eq!(late.dropped(), 0);

    // Any Zenoh client can read it with a plain get.
    let replies = within("get", b.session().get(keys::occupancy(&spot())))
        .await
        .unwrap();
    let reply = within("reply", replies.recv_async()).await.unwrap();
    let sample = reply.result().unwrap();
    assert_eq!(sample.encoding(), &CBOR);
    let back: Grid = codec::decode(&sample.payload().to_bytes()).unwrap();
    assert_eq!(back, latest);

    // Live samples follow the history.
    let newer = grid(STAMP_NS + 2, 9);
    within("put 3", grids.put(&newer)).await.unwrap();
    assert_eq!(within("live", late.recv()).await, Some(newer));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_latest_value_is_served_inside_one_session_too() {
    // The demo runs every service on one session.
    let a = listener().await;
    let grids = within("publisher", a.publisher(topic::HEAT_FLUX, true))
        .await
        .unwrap();
    let latest = grid(STAMP_NS, 4);
    within("put", grids.put(&latest)).await.unwrap();
    let mut late = within("subscribe", a.subscribe(topic::HEAT_FLUX, 1))
        .await
        .unwrap();
    assert_eq!(late.try_recv(), Some(latest));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn events_are_not_replayed_and_empty_history_returns_fast() {
    let a = listener().await;
    let goals = within("publisher", a.publisher(topic::GOAL, false))
        .await
        .unwrap();
    let goal = Goal {
        stamp_ns: STAMP_NS,
        frame_id: "map".to_owned(),
        robot_id: "spot1".to_owned(),
        goal_id: "g1".to_owned(),
        x_m: 3.0,
        y_m: 4.0,
    };
    within("put", goals.put(&goal)).await.unwrap();
    let b = connect_to(&a).await;
    let started = std::time::Instant::now();
    let mut late = within("subscribe", b.subscribe(topic::GOAL, 4))
        .await
        .unwrap();
    // No queryable answers for an event topic: the history query ends at once, not at its
    // timeout.
    assert!(
        started.elapsed() < firefield_bus::DEFAULT_HISTORY_TIMEOUT,
        "{:?}",
        started.elapsed()
    );
    assert_eq!(late.try_recv(), None, "a goal must not be replayed");
}

/// 1024 × 512 occupancy (512 KiB, over `WINDOW_MIN_BYTES`), free but for `cells`.
fn big_grid(stamp_ns: u64, cells: &[(usize, u8)]) -> Grid {
    let spec = GridSpec {
        width: 1024,
        height: 512,
        resolution_m: 0.1,
        origin_x_m: -50.0,
        origin_y_m: -25.0,
    };
    let mut data = vec![0_u8; 1024 * 512];
    for &(i, v) in cells {
        data[i] = v;
    }
    Grid::occupancy_from_u8(Header::map(stamp_ns, &spot()), spec, data).unwrap()
}

/// The publishers of a grid topic, `field/occupancy` (a `latest` one) and its update key.
async fn grid_publishers(
    a: &firefield_bus::Bus,
) -> (
    firefield_bus::Publisher<Grid>,
    firefield_bus::Publisher<GridUpdate>,
) {
    let full = within("publisher", a.publisher(topic::OCCUPANCY, true))
        .await
        .unwrap();
    let updates = within("publisher", a.publisher(topic::OCCUPANCY_UPDATE, false))
        .await
        .unwrap();
    (full, updates)
}

/// Until both publishers see a subscriber.
async fn matched(
    full: &firefield_bus::Publisher<Grid>,
    updates: &firefield_bus::Publisher<GridUpdate>,
) {
    within("matching", updates.wait_for_subscribers())
        .await
        .unwrap();
    within("matching", full.wait_for_subscribers())
        .await
        .unwrap();
}

/// A session connected to `a` with a grid subscriber of `field/occupancy` that has received
/// the first grid ([`big_grid`] with no cell set) from `full`; the encoder that took it.
async fn subscribed_to_a_first_grid(
    a: &firefield_bus::Bus,
    full: &firefield_bus::Publisher<Grid>,
    updates: &firefield_bus::Publisher<GridUpdate>,
) -> (
    firefield_bus::Bus,
    firefield_bus::GridSubscriber,
    firefield_proto::updates::GridEncoder,
) {
    let b = connect_to(a).await;
    let mut grids = within("subscribe", b.subscribe_grid(topic::OCCUPANCY, 2))
        .await
        .unwrap();
    matched(full, updates).await;
    let mut encoder = firefield_proto::updates::GridEncoder::default();
    let g1 = big_grid(STAMP_NS, &[]);
    encoder.encode(g1.clone());
    within("put", full.put(&g1)).await.unwrap();
    assert_eq!(within("g1", grids.recv()).await, Some(g1));
    (b, grids, encoder)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn set_latest_answers_late_joiners_and_grid_subscribers_assemble_updates() {
    use firefield_proto::updates::{Encoded, GridEncoder};
    let a = listener().await;
    let (full, updates) = grid_publishers(&a).await;
    let b = connect_to(&a).await;
    let mut grids = within("subscribe", b.subscribe_grid(topic::OCCUPANCY, 2))
        .await
        .unwrap();
    let mut plain = within("subscribe", b.subscribe(topic::OCCUPANCY, 4))
        .await
        .unwrap();
    matched(&full, &updates).await;

    let mut encoder = GridEncoder::default();
    let g1 = big_grid(STAMP_NS, &[]);
    assert_eq!(encoder.encode(g1.clone()), Encoded::Full);
    within("put", full.put(&g1)).await.unwrap();
    assert_eq!(within("g1", grids.recv()).await, Some(g1.clone()));
    assert_eq!(within("g1", plain.recv()).await, Some(g1.clone()));

    // A change of one cell: an update on its key, the full grid kept for late joiners only.
    let g2 = big_grid(STAMP_NS + 1, &[(7000, 254)]);
    let Encoded::Update(u2) = encoder.encode(g2.clone()) else {
        panic!("one cell changed");
    };
    full.set_latest(&g2).unwrap();
    within("put", updates.put(&u2)).await.unwrap();
    assert_eq!(within("g2", grids.recv()).await, Some(g2.clone()));
    let mut late = within("subscribe", b.subscribe(topic::OCCUPANCY, 4))
        .await
        .unwrap();
    assert_eq!(late.try_recv(), Some(g2.clone()), "the current full grid");
    // Nothing was put on the full key.
    assert_eq!(plain.try_recv(), None);

    // An update missed (never sent): the next one does not apply, the grid stays g2 until the
    // next full grid.
    let g3 = big_grid(STAMP_NS + 2, &[(7000, 254), (9000, 100)]);
    let Encoded::Update(_) = encoder.encode(g3.clone()) else {
        panic!("one cell changed");
    };
    let g4 = big_grid(STAMP_NS + 3, &[(7000, 254), (9000, 100), (1, 3)]);
    let Encoded::Update(u4) = encoder.encode(g4.clone()) else {
        panic!("one cell changed");
    };
    within("put", updates.put(&u4)).await.unwrap();
    within("u4 refused", async {
        while grids.refused() == 0 {
            assert_eq!(grids.try_recv(), None);
            tokio::task::yield_now().await;
        }
    })
    .await;
    assert_eq!(grids.grid("spot1"), Some(&g2));
    within("put", full.put(&g4)).await.unwrap();
    assert_eq!(within("g4", grids.recv()).await, Some(g4.clone()));
    // The same update again (a full grid overtook it): stale, nothing lost, not refused.
    within("put", updates.put(&u4)).await.unwrap();
    within("u4 stale", async {
        while grids.stale() == 0 {
            assert_eq!(grids.try_recv(), None);
            tokio::task::yield_now().await;
        }
    })
    .await;
    assert_eq!(grids.refused(), 1);
    assert_eq!(grids.grid("spot1"), Some(&g4));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_grid_subscriber_that_missed_an_update_asks_for_the_full_grid_at_once() {
    use firefield_proto::updates::Encoded;
    let a = listener().await;
    let (full, updates) = grid_publishers(&a).await;
    let (_b, mut grids, mut encoder) = subscribed_to_a_first_grid(&a, &full, &updates).await;

    // g2's update is lost on the way; g3's arrives on a base the subscriber never had. With no
    // full grid put, the subscriber's next grid is g3 all the same: it asks for it.
    let g2 = big_grid(STAMP_NS + 1, &[(7000, 254)]);
    let Encoded::Update(_lost) = encoder.encode(g2.clone()) else {
        panic!("one cell changed");
    };
    full.set_latest(&g2).unwrap();
    let g3 = big_grid(STAMP_NS + 2, &[(7000, 254), (9000, 100)]);
    let Encoded::Update(u3) = encoder.encode(g3.clone()) else {
        panic!("one cell changed");
    };
    full.set_latest(&g3).unwrap();
    within("put", updates.put(&u3)).await.unwrap();
    assert_eq!(within("g3 by resync", grids.recv()).await, Some(g3.clone()));
    assert_eq!((grids.refused(), grids.resyncs()), (1, 1));

    // The republish of g3 is not returned a second time; the next update applies on it.
    within("put", full.put(&g3)).await.unwrap();
    let g4 = big_grid(STAMP_NS + 3, &[(7000, 254), (9000, 100), (1, 3)]);
    let Encoded::Update(u4) = encoder.encode(g4.clone()) else {
        panic!("one cell changed");
    };
    full.set_latest(&g4).unwrap();
    within("put", updates.put(&u4)).await.unwrap();
    assert_eq!(within("g4", grids.recv()).await, Some(g4.clone()));
    assert_eq!((grids.refused(), grids.resyncs()), (1, 1));

    // A resync with nothing newer to get (the latest answer is the grid held) returns nothing,
    // and the grid waits for the next full one.
    let g5 = big_grid(STAMP_NS + 4, &[(1, 3)]);
    let Encoded::Update(_lost) = encoder.encode(g5.clone()) else {
        panic!("two cells changed");
    };
    let g6 = big_grid(STAMP_NS + 5, &[(1, 4)]);
    let Encoded::Update(u6) = encoder.encode(g6.clone()) else {
        panic!("one cell changed");
    };
    within("put", updates.put(&u6)).await.unwrap();
    let started = std::time::Instant::now();
    within("the put after a fruitless resync", async {
        // Put the full grid only once the resync has had time to be asked and answered.
        let put_later = async {
            tokio::time::sleep(firefield_bus::RESYNC_MIN_INTERVAL).await;
            full.put(&g6).await.unwrap();
        };
        let (got, ()) = tokio::join!(grids.recv(), put_later);
        assert_eq!(got, Some(g6.clone()));
    })
    .await;
    assert!(started.elapsed() >= firefield_bus::RESYNC_MIN_INTERVAL);
    assert_eq!((grids.refused(), grids.resyncs()), (2, 1));
    assert_eq!(grids.grid("spot1"), Some(&g6));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_late_put_of_a_resynced_grid_does_not_take_the_grid_back() {
    use firefield_proto::updates::Encoded;
    let a = listener().await;
    let (full, updates) = grid_publishers(&a).await;
    let (b, mut grids, mut encoder) = subscribed_to_a_first_grid(&a, &full, &updates).await;
    let mut plain = within("subscribe", b.subscribe(topic::OCCUPANCY, 8))
        .await
        .unwrap();
    while plain.try_recv().is_some() {}

    // g2's update is lost; g3's is refused, and g3 comes by resync.
    let g2 = big_grid(STAMP_NS + 1, &[(7000, 254)]);
    let Encoded::Update(_lost) = encoder.encode(g2) else {
        panic!("one cell changed");
    };
    let g3 = big_grid(STAMP_NS + 2, &[(7000, 254), (9000, 100)]);
    let Encoded::Update(u3) = encoder.encode(g3.clone()) else {
        panic!("one cell changed");
    };
    full.set_latest(&g3).unwrap();
    within("put", updates.put(&u3)).await.unwrap();
    assert_eq!(within("g3 by resync", grids.recv()).await, Some(g3.clone()));

    // The update on g3 overtakes g3's own put, which is bulk.
    let g4 = big_grid(STAMP_NS + 3, &[(7000, 254), (9000, 100), (1, 3)]);
    let Encoded::Update(u4) = encoder.encode(g4.clone()) else {
        panic!("one cell changed");
    };
    within("put", updates.put(&u4)).await.unwrap();
    assert_eq!(within("g4", grids.recv()).await, Some(g4.clone()));
    within("put", full.put(&g3)).await.unwrap();
    // Once another subscriber of the same session has g3, it waits for the grid subscriber too.
    assert_eq!(within("g3, late", plain.recv()).await, Some(g3.clone()));

    // The next grid is g5, on g4: g3 came too late to be returned.
    let g5 = big_grid(STAMP_NS + 4, &[(7000, 254), (9000, 100), (1, 3), (2, 5)]);
    let Encoded::Update(u5) = encoder.encode(g5.clone()) else {
        panic!("one cell changed");
    };
    within("put", updates.put(&u5)).await.unwrap();
    assert_eq!(within("g5", grids.recv()).await, Some(g5.clone()));
    assert_eq!(grids.grid("spot1"), Some(&g5));
    assert_eq!((grids.refused(), grids.resyncs()), (1, 1));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lazy_latest_is_encoded_when_a_late_joiner_asks_and_answers_the_current_state() {
    use std::sync::{Arc, Mutex};
    let a = listener().await;
    let full = within("publisher", a.publisher(topic::OCCUPANCY, true))
        .await
        .unwrap();
    let b = connect_to(&a).await;
    let state = Arc::new(Mutex::new(Some(big_grid(STAMP_NS, &[(5, 254)]))));
    let asked = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    {
        let (state, asked) = (Arc::clone(&state), Arc::clone(&asked));
        full.set_latest_lazy(move || {
            asked.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            state.lock().unwrap().clone()
        });
    }
    assert_eq!(
        asked.load(std::sync::atomic::Ordering::SeqCst),
        0,
        "not encoded yet"
    );
    let mut late = within("subscribe", b.subscribe(topic::OCCUPANCY, 4))
        .await
        .unwrap();
    assert_eq!(late.try_recv(), state.lock().unwrap().clone());
    assert!(asked.load(std::sync::atomic::Ordering::SeqCst) >= 1);
    // The state changes in place: the next late joiner gets the new one.
    let g2 = big_grid(STAMP_NS + 1, &[(5, 254), (9, 3)]);
    *state.lock().unwrap() = Some(g2.clone());
    let mut later = within("subscribe", b.subscribe(topic::OCCUPANCY, 4))
        .await
        .unwrap();
    assert_eq!(later.try_recv(), Some(g2));
    // No state, or one that does not validate (another robot's): no answer.
    *state.lock().unwrap() = None;
    let mut none = within("subscribe", b.subscribe(topic::OCCUPANCY, 4))
        .await
        .unwrap();
    assert_eq!(none.try_recv(), None);
    let mut other = big_grid(STAMP_NS + 2, &[]);
    other.robot_id = "spot2".to_owned();
    *state.lock().unwrap() = Some(other);
    let mut refused = within("subscribe", b.subscribe(topic::OCCUPANCY, 4))
        .await
        .unwrap();
    assert_eq!(refused.try_recv(), None);
}

/// A 2000 × 2000 occupancy grid (4 MB), every cell `value`.
fn map_grid(stamp_ns: u64, value: u8) -> Grid {
    let spec = GridSpec {
        width: 2000,
        height: 2000,
        resolution_m: 0.1,
        origin_x_m: -100.0,
        origin_y_m: -100.0,
    };
    Grid::occupancy_from_u8(
        Header::map(stamp_ns, &spot()),
        spec,
        vec![value; 2000 * 2000],
    )
    .unwrap()
}

/// On a slow link (20 MB/s), full grids at 2000 × 2000 (4 MB) come faster than it drains; each
/// is followed at once by a small update on top of it, as the field service sends a change
/// after a republish. The full grids may be dropped (the next one supersedes them); the updates
/// are not, going at a higher priority (`Topic::bulk`): a lost update costs every subscriber a
/// resync of the whole grid. (At the full grids' priority, 1 of the 12 updates arrived.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn updates_put_right_behind_large_grids_on_a_congested_link_all_arrive() {
    use firefield_proto::updates::{Encoded, GridEncoder};
    let a = listener().await;
    let (full, updates) = grid_publishers(&a).await;
    let b = connect_slowly(&a, 20e6).await;
    let mut got_updates = within("subscribe", b.subscribe(topic::OCCUPANCY_UPDATE, 64))
        .await
        .unwrap();
    let mut got_full = within("subscribe", b.subscribe(topic::OCCUPANCY, 64))
        .await
        .unwrap();
    matched(&full, &updates).await;
    let n: u8 = 12;
    let mut sent = Vec::new();
    let mut encoder = GridEncoder::default();
    for i in 0..n {
        let stamp = STAMP_NS + 2 * u64::from(i);
        let g = map_grid(stamp, i);
        assert_eq!(encoder.encode(g.clone()), Encoded::Full);
        let mut changed = g.clone();
        changed.stamp_ns = stamp + 1;
        changed.data[4321] = 254;
        let Encoded::Update(u) = encoder.encode(changed) else {
            panic!("one cell changed");
        };
        within("put", full.put(&g)).await.unwrap();
        within("put", updates.put(&u)).await.unwrap();
        sent.push(u);
    }
    for (i, want) in sent.iter().enumerate() {
        let got = tokio::time::timeout(crate::common::STEP, got_updates.recv())
            .await
            .unwrap_or_else(|_| panic!("{i} of the {n} updates arrived"));
        assert_eq!(got.as_ref(), Some(want), "update {i}");
    }
    let mut grids = 0;
    while got_full.try_recv().is_some() {
        grids += 1;
    }
    eprintln!("{grids} of {n} full grids and every update arrived");
}

/// Full grids go at a lower priority than updates, so an update sent right after the full
/// grid it is on may overtake it: it waits for its base, and applies as soon as that comes.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_update_that_overtook_its_base_applies_when_the_base_comes() {
    use firefield_proto::updates::Encoded;
    let a = listener().await;
    // No late-joiner answer: a resync gets nothing, only the base itself can bring the grid up
    // to date.
    let full = within("publisher", a.publisher(topic::OCCUPANCY, false))
        .await
        .unwrap();
    let updates = within("publisher", a.publisher(topic::OCCUPANCY_UPDATE, false))
        .await
        .unwrap();
    let (_b, mut grids, mut encoder) = subscribed_to_a_first_grid(&a, &full, &updates).await;

    // g2 goes in full (say, most of it changed), g3 as an update on g2; the update comes first.
    let g2 = big_grid(STAMP_NS + 1, &[(5, 9)]);
    encoder.encode(g2.clone());
    let g3 = big_grid(STAMP_NS + 2, &[(5, 9), (9000, 100)]);
    let Encoded::Update(u3) = encoder.encode(g3.clone()) else {
        panic!("one cell changed");
    };
    within("put", updates.put(&u3)).await.unwrap();
    within("u3 held", async {
        while grids.refused() == 0 {
            assert_eq!(grids.try_recv(), None);
            tokio::task::yield_now().await;
        }
    })
    .await;
    within("put", full.put(&g2)).await.unwrap();
    assert_eq!(within("g2", grids.recv()).await, Some(g2.clone()));
    assert_eq!(
        within("g3, from the held update", grids.recv()).await,
        Some(g3.clone())
    );
    assert_eq!(grids.grid("spot1"), Some(&g3));
    assert_eq!((grids.refused(), grids.stale(), grids.resyncs()), (1, 0, 0));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_heartbeat_confirms_the_grid_held_and_resyncs_a_subscriber_behind() {
    use firefield_proto::updates::{Encoded, heartbeat_of};
    let a = listener().await;
    let (full, updates) = grid_publishers(&a).await;
    let (_b, mut grids, mut encoder) = subscribed_to_a_first_grid(&a, &full, &updates).await;
    let g1 = grids.grid("spot1").cloned().unwrap();
    let first_heard = grids.heard_at("spot1").unwrap();

    // The heartbeat of the grid held: heard, and no grid returned (nothing changed).
    within("put", updates.put(&heartbeat_of(&g1).unwrap()))
        .await
        .unwrap();
    within("the heartbeat heard", async {
        while grids.heard_at("spot1") == Some(first_heard) {
            assert_eq!(grids.try_recv(), None, "a heartbeat is no new grid");
            tokio::task::yield_now().await;
        }
    })
    .await;
    assert_eq!(grids.grid("spot1"), Some(&g1));
    assert_eq!((grids.refused(), grids.stale()), (0, 0));

    // g2's update is missed (never sent); g2's heartbeat is refused, and the resync asks the
    // late-joiner answer for g2.
    let g2 = big_grid(STAMP_NS + 1, &[(7000, 254)]);
    let Encoded::Update(_) = encoder.encode(g2.clone()) else {
        panic!("one cell changed");
    };
    full.set_latest(&g2).unwrap();
    let before = grids.heard_at("spot1");
    within("put", updates.put(&heartbeat_of(&g2).unwrap()))
        .await
        .unwrap();
    assert_eq!(
        within("g2, resynchronised", grids.recv()).await,
        Some(g2.clone())
    );
    assert_eq!((grids.refused(), grids.resyncs()), (1, 1));
    assert!(grids.heard_at("spot1") > before);
}
