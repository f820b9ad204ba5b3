//! A 2000 × 2000 map: changed windows, late joiners, heartbeats between full republishes, and
//! what the field still holds when it stops.

use super::*;

/// The first grid stamped `stamp_ns` that `grids` returns (those before it skipped).
async fn grid_stamped(
    what: &str,
    grids: &mut firefield_bus::GridSubscriber,
    stamp_ns: u64,
) -> Grid {
    within(what, async {
        loop {
            let g = grids.recv().await.unwrap();
            if g.stamp_ns == stamp_ns {
                break g;
            }
        }
    })
    .await
}

/// Issue 6, windowed grids: on a 2000 × 2000 map (200 m at 0.1 m) a LiDAR scan that changes one
/// small region goes out as an update of its window, far smaller than the grid; a subscriber
/// assembling full grids and updates holds exactly the field's grid, and a late joiner's `get`
/// answers the current full grid.
#[test]
#[allow(clippy::too_many_lines)] // One mission, step by step: its inputs, then what each gives.
fn a_large_map_sends_the_changed_window_and_a_late_joiner_gets_the_full_grid() {
    use firefield_nodes::field::{FieldInput, FieldNode};
    use firefield_proto::msg::{OperatorFire, OperatorFireAction};
    runtime().block_on(async {
        let (hub, client) = network().await;
        let robot = hub.robot_id().clone();
        let spec = GridSpec::square(200.0, 0.1, None).unwrap();
        let (handle, task) = start_field_on(&hub, &client, spec, running_clock()).await;
        let mut occupancy = hub.subscribe_grid(topic::OCCUPANCY, 4).await.unwrap();
        let mut heat_flux = hub.subscribe_grid(topic::HEAT_FLUX, 4).await.unwrap();
        let mut occupancy_updates = hub
            .subscribe(topic::OCCUPANCY_UPDATE, 4)
            .await
            .unwrap();
        let mut flux_updates = hub
            .subscribe(topic::HEAT_FLUX_UPDATE, 4)
            .await
            .unwrap();
        let (poses, lidar) = scan_publishers(&hub).await;
        let operator = hub
            .publisher(topic::OPERATOR_FIRES, false)
            .await
            .unwrap();
        within("field's subscriptions", operator.wait_for_subscribers())
            .await
            .unwrap();
        // The same inputs into the node, for the grids the field must give.
        let mut node = FieldNode::new(robot.clone(), spec, FieldParams::default());

        // Flat ground within 10 m of the robot (the local ground), and a fire.
        let ground = flat_ground(10.0);
        let (pose, scan) = scan_at(&robot, T0 + 1_000_000_000, &ground);
        poses.put(&pose).await.unwrap();
        lidar.put(&scan).await.unwrap();
        let h = Header::map(T0 + 2_000_000_000, &robot);
        let fire = OperatorFire {
            stamp_ns: h.stamp_ns,
            frame_id: h.frame_id,
            robot_id: h.robot_id,
            action: OperatorFireAction::Add {
                fire_id: None,
                x_m: 5.0,
                y_m: 0.0,
                power_w: 78_500.0,
            },
        };
        operator.put(&fire).await.unwrap();
        for input in [
            FieldInput::Pose(pose),
            FieldInput::Lidar(scan),
            FieldInput::OperatorFire(fire),
        ] {
            node.step(&input).unwrap();
        }
        let full = grid_stamped("the grid with the fire", &mut occupancy, T0 + 2_000_000_000).await;
        let full_bytes = firefield_proto::encode(&full).unwrap().len();

        // A 3 m wall 30 m away, on the floor seen around it (the services' local ground is
        // each region's own): a few cells flip, in one small region.
        let mut wall: Vec<[f32; 3]> = (0..300)
            .map(|k| [30.0 + k as f32 * 0.01, -20.05, 1.5])
            .collect();
        wall.extend((0..30).flat_map(|i| {
            (0..20).map(move |j| [30.05 + i as f32 * 0.1, -20.95 + j as f32 * 0.1, 0.0])
        }));
        let stamp = T0 + 3_000_000_000;
        let (pose, scan) = scan_at(&robot, stamp, &wall);
        poses.put(&pose).await.unwrap();
        lidar.put(&scan).await.unwrap();
        let want_occupancy = node.step(&FieldInput::Pose(pose)).unwrap();
        assert!(want_occupancy.occupancy.is_none());
        let want = node.step(&FieldInput::Lidar(scan)).unwrap();
        let want_occupancy = want
            .occupancy
            .expect("the wall changes the occupancy")
            .snapshot();

        // The fire's own change (its heat near it) came as an update too: the wall's follows.
        let update = within("the wall's occupancy update", async {
            loop {
                let u = occupancy_updates.recv().await.unwrap();
                if u.stamp_ns == stamp {
                    break u;
                }
                println!(
                    "2000 × 2000 occupancy, a fire added: update of a {} × {} window, {} bytes",
                    u.window_width,
                    u.window_height,
                    firefield_proto::encode(&u).unwrap().len()
                );
            }
        })
        .await;
        let update_bytes = firefield_proto::encode(&update).unwrap().len();
        println!(
            "2000 × 2000 occupancy: full grid {full_bytes} bytes, update of a {} × {} window {update_bytes} bytes",
            update.window_width, update.window_height
        );
        assert_eq!((update.base_stamp_ns, update.stamp_ns), (full.stamp_ns, stamp));
        assert!(
            update_bytes * 100 < full_bytes,
            "{update_bytes} bytes for a {full_bytes}-byte grid"
        );
        // The subscriber assembling full grids and updates holds the field's grid, bit for bit.
        let assembled = grid_stamped("the assembled grid", &mut occupancy, stamp).await;
        assert_eq!(assembled, want_occupancy);
        // A late joiner's `get` answers the current full grid.
        let mut late = hub.subscribe(topic::OCCUPANCY, 1).await.unwrap();
        let current = within("the late joiner's grid", late.recv()).await.unwrap();
        assert_eq!(current, want_occupancy);

        // The heat flux: its change is the wall's shadow, out to the map's edge.
        if let Some(want_flux) = want.heat_flux.map(|h| h.snapshot()) {
            let flux = grid_stamped("the assembled heat flux", &mut heat_flux, stamp).await;
            assert_eq!(flux, want_flux);
            let full_flux = firefield_proto::encode(&want_flux).unwrap().len();
            // Already here if it came as an update: the grid it gives was assembled.
            match std::iter::from_fn(|| flux_updates.try_recv()).find(|u| u.stamp_ns == stamp) {
                Some(u) => println!(
                    "2000 × 2000 heat flux: full grid {full_flux} bytes, update of a {} × {} window {} bytes",
                    u.window_width,
                    u.window_height,
                    firefield_proto::encode(&u).unwrap().len()
                ),
                None => println!("2000 × 2000 heat flux: sent in full, {full_flux} bytes"),
            }
        }
        // Refused updates are counted, not failures, and both causes are the design's, not
        // the code's: an update overtakes its base (full grids are bulk, sent at a lower Zenoh
        // priority; the update is held for it, `RESYNC_GRACE`), or Zenoh dropped the base (a
        // put of bulk is dropped, not blocked, when the link's queue is full, as it is when a
        // loaded machine drains 16 MB grids slowly), and the subscriber resynchronises. What
        // matters is asserted above, bit for bit: the grids it holds after either.
        let refused = occupancy.refused() + heat_flux.refused();
        let stale = occupancy.stale() + heat_flux.stale();
        if refused + stale > 0 {
            println!("{refused} update(s) refused for a lost base, {stale} overtaken by a full grid");
        }
        stop_service(&handle, task, "field to stop").await;
    });
}

/// Issue 6, the republish of a large map: an unchanged 2000 × 2000 occupancy grid (4 MB) goes
/// in full again only every 4 s (1 MB/s), and at the republish ticks in between as its
/// heartbeat, one cell on the grid itself; a subscriber holding the grid hears the heartbeat
/// (`GridSubscriber::heard_at`) and knows its grid current.
#[test]
fn a_large_unchanged_map_goes_as_heartbeats_between_its_full_republishes() {
    runtime().block_on(async {
        let (hub, client) = network().await;
        let robot = hub.robot_id().clone();
        let spec = GridSpec::square(200.0, 0.1, None).unwrap();
        let (handle, task) = start_field_on(&hub, &client, spec, running_clock()).await;
        let mut assembled = hub.subscribe_grid(topic::OCCUPANCY, 4).await.unwrap();
        let mut full = hub.subscribe(topic::OCCUPANCY, 8).await.unwrap();
        let mut updates = hub.subscribe(topic::OCCUPANCY_UPDATE, 8).await.unwrap();
        let (poses, lidar) = scan_publishers(&hub).await;
        let ground = flat_ground(5.0);
        let stamp = T0 + 1_000_000_000;
        let (pose, scan) = scan_at(&robot, stamp, &ground);
        // Before the scan goes: no grid of it can have been put before this instant.
        let scanned_at = tokio::time::Instant::now();
        poses.put(&pose).await.unwrap();
        lidar.put(&scan).await.unwrap();
        let grid = within("the scanned grid", async {
            loop {
                let g = full.recv().await.unwrap();
                if g.stamp_ns == stamp {
                    break g;
                }
            }
        })
        .await;
        assert_eq!(grid.data.len(), 4_000_000);

        // Two heartbeats of the grid, and the full grids that came meanwhile.
        let mut beats = Vec::new();
        let mut fulls = 0;
        within("two heartbeats", async {
            while beats.len() < 2 {
                tokio::select! {
                    Some(u) = updates.recv() => beats.push(u),
                    Some(g) = full.recv() => {
                        assert_eq!(g, grid, "the grid, unchanged");
                        fulls += 1;
                    }
                }
            }
        })
        .await;
        let beats_at = tokio::time::Instant::now();
        for beat in &beats {
            assert_eq!((beat.stamp_ns, beat.base_stamp_ns), (stamp, stamp));
            assert_eq!(
                (beat.col, beat.row, beat.window_width, beat.window_height),
                (0, 0, 1, 1)
            );
            assert_eq!(beat.data, grid.data[..1]);
        }
        // The byte budget, on the field's own timeline: an unchanged 4 MB grid goes in full
        // again only once its last full put is 4 s old (`republish_interval_ns`, less the 100 ms
        // a tick may come early). Every full grid counted here is a republish of the grid
        // first received, which was put after `scanned_at` (it holds the scan); the k-th
        // republish was therefore put at least k × 3.9 s after `scanned_at`, and, received
        // before the second heartbeat, before `beats_at`. So however slow the machine (a late
        // tick may rightly send two in a row), no more than (beats_at − scanned_at) / 3.9 s of
        // them. On time, two ticks 2 s apart, that is one at most: at every tick, as before the
        // heartbeat, it would be two or more. (The field runs on a simulated clock that keeps
        // tokio's pace; the exact schedule of full grids and heartbeats is the field machine's
        // on virtual time, firefield-nodes'
        // `an_unchanged_large_grid_goes_in_full_within_its_byte_budget_and_as_heartbeats_between`.)
        let min_gap = Duration::from_millis(3900);
        let span = beats_at - scanned_at;
        assert!(
            f64::from(fulls) <= span.as_secs_f64() / min_gap.as_secs_f64(),
            "{fulls} full grids within two heartbeats, {span:?} after the scan"
        );
        // The assembling subscriber holds the grid, and hears the heartbeats (they return no
        // grid: nothing changed), as the planner does to know its grid current.
        let held = within("the assembled grid", assembled.recv())
            .await
            .unwrap();
        assert_eq!(held, grid);
        let first_heard = assembled.heard_at(robot.as_str()).unwrap();
        within("a heartbeat heard", async {
            while assembled.heard_at(robot.as_str()) == Some(first_heard) {
                // Whatever comes meanwhile (a republish in full) is the same grid.
                let next = tokio::time::timeout(Duration::from_millis(100), assembled.recv()).await;
                if let Ok(g) = next {
                    assert_eq!(g.as_ref(), Some(&grid));
                }
            }
        })
        .await;
        assert_eq!(assembled.grid(robot.as_str()), Some(&grid));
        assert_eq!(assembled.refused(), 0);
        stop_service(&handle, task, "field to stop").await;
    });
}

#[test]
fn field_publishes_what_it_still_holds_when_it_stops() {
    runtime().block_on(async {
        let (hub, client) = network().await;
        let (handle, task) =
            start_field(&hub, &client, GridSpec::square(20.0, 0.1, None).unwrap()).await;
        let mut fires = hub.subscribe(topic::FIRES, 8).await.unwrap();
        let hot = hub.publisher(topic::HOT_CLUSTERS, false).await.unwrap();
        within("field's subscriptions", hot.wait_for_subscribers())
            .await
            .unwrap();
        // Before the put: the clusters' hold in the field starts after this instant.
        let put_at = tokio::time::Instant::now();
        hot.put(&flame(hub.robot_id(), [1.0, 2.0])).await.unwrap();
        // A query to the field's fires queryable (up since `start_field` returned) travels
        // behind the put on the same link: once it is answered, the clusters are in the field's
        // queue, where they wait for a pose (none comes) for up to 2 s. (Before the queryable
        // is declared the router answers the query itself, at once, and it is no barrier.)
        let replies = hub
            .session()
            .get(firefield_proto::keys::fires(hub.robot_id()))
            .await
            .unwrap();
        within("the barrier query", async {
            while replies.recv_async().await.is_ok() {}
        })
        .await;
        let stopped = tokio::time::Instant::now();
        stop_service(&handle, task, "field to stop").await;
        let ended = tokio::time::Instant::now();
        // Stopping does not lose them: the fire is computed and published on the way out. The
        // service has ended: whatever it published is on its way, nothing more can come.
        let fire = within("the fire, published as the field stops", async {
            loop {
                let f = fires.recv().await.unwrap();
                if !f.fires.is_empty() {
                    break f;
                }
            }
        })
        .await;
        assert_eq!(fire.fires.len(), 1);
        assert!((fire.fires[0].x_m - 1.0).abs() < 0.3, "{fire:?}");
        // Without the flush on the way out the fire would come only from the hold's own
        // release, `MAX_HOLD` (2 s, the field's shell) after the clusters arrived, so never
        // from a service that ended before `put_at` + 2 s: on such a run (nearly every one; a
        // slower one cannot tell the two apart, and says so) the fire is the flush's.
        let max_hold = Duration::from_secs(2);
        if ended >= put_at + max_hold {
            eprintln!(
                "the field ended {:?} after the clusters went: too late to tell its flush on \
                 stopping from the hold's release",
                ended - put_at
            );
        }
        // And stopping waits on nothing slow: the bound is for a loaded 2-core machine, the
        // product's is "at once" (the stop is taken at the loop's next turn, see `run_field`).
        assert!(
            stopped.elapsed() < Duration::from_secs(15),
            "the field stopped and published after {:?}, not at once",
            stopped.elapsed()
        );
    });
}
