//! The planner and the robot: a goal, a grid and a pose in, a path out; the robot holds
//! without fresh plans and after a stop.

use super::*;

/// A goal at T0.
fn goal_at(robot: &RobotId, goal_id: &str, [x_m, y_m]: [f64; 2]) -> Goal {
    let h = Header::map(T0, robot);
    Goal {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        goal_id: goal_id.into(),
        x_m,
        y_m,
    }
}

/// The planner's `max_grid_age` counts the field's heartbeats of a large grid as the grid
/// confirmed: while they come, the plan stands; once they stop, `link_lost`.
///
/// The limit is the product's default (5 s) and the heartbeats come every 0.5 s, so only a
/// stall of the planner's loop of more than 4.5 s could make the grid look old while they come.
/// The planner runs on a simulated clock that keeps tokio's pace. The exact decision (a grid
/// last heard more than `max_grid_age` ago, checked at the planner's refresh) is the planner
/// machine's, on virtual time: firefield-nodes'
/// `the_planner_refreshes_its_path_and_reports_link_lost_past_max_grid_age`.
#[test]
fn the_planner_keeps_a_large_grid_its_heartbeats_confirm_and_reports_link_lost_without_them() {
    runtime().block_on(async {
        let (hub, client) = network().await;
        let options = PlannerOptions::default();
        let max_grid_age = options.max_grid_age;
        let Planner {
            handle,
            task,
            mut paths,
            mut statuses,
            grids,
            poses,
            goals,
        } = Planner::start_on(&hub, &client, options, running_clock()).await;
        let beats = hub.publisher(topic::OCCUPANCY_UPDATE, false).await.unwrap();
        within("the planner's subscriptions", beats.wait_for_subscribers())
            .await
            .unwrap();
        let robot = hub.robot_id().clone();
        // 1024 × 512 (512 KiB): large enough for windowed updates and heartbeats.
        let spec = firefield_proto::msg::GridSpec {
            width: 1024,
            height: 512,
            resolution_m: 0.1,
            origin_x_m: -51.2,
            origin_y_m: -25.6,
        };
        let grid = Grid::occupancy_from_f32(Header::map(T0, &robot), spec, &vec![0.0; 1024 * 512])
            .unwrap();
        let beat = firefield_proto::updates::heartbeat_of(&grid).unwrap();
        grids.put(&grid).await.unwrap();
        poses
            .put(&Pose::new(Header::map(T0, &robot), -3.0, 0.0, 0.0, 0.0))
            .await
            .unwrap();
        goals.put(&goal_at(&robot, "g8", [3.0, 0.0])).await.unwrap();
        assert_eq!(within("a path", paths.recv()).await.unwrap().goal_id, "g8");

        // Heartbeats every 0.5 s until the grid (put once, before the first path) is more than
        // max_grid_age old, and then until a path the planner refreshed after that: the plan
        // stands (the path keeps coming, no status but following).
        //
        // That last path is the proof, not the time waited: the planner sends no path once it
        // has reported link_lost (nothing but a new full grid plans again, and none comes), and
        // its paths and statuses go from its one session to the hub at the same priority, in
        // order, each sample handed to the hub's subscribers as it arrives; so every status the
        // planner published before that path is already in `statuses` when the path is here.
        let window = max_grid_age + Duration::from_secs(1);
        let until = tokio::time::Instant::now() + window;
        let mut every = tokio::time::interval(Duration::from_millis(500));
        let check = |s: &Status| {
            assert!(
                matches!(s.state, PlanState::Planning | PlanState::Following),
                "{:?} while the heartbeats came: {}",
                s.state,
                s.message
            );
        };
        within("a path refreshed past max_grid_age", async {
            loop {
                tokio::select! {
                    _ = every.tick() => beats.put(&beat).await.unwrap(),
                    Some(p) = paths.recv() => {
                        assert_eq!(p.goal_id, "g8");
                        if tokio::time::Instant::now() >= until {
                            break;
                        }
                    }
                    Some(s) = statuses.recv() => check(&s),
                }
            }
        })
        .await;
        while let Some(s) = statuses.try_recv() {
            check(&s);
        }
        // No more heartbeats, nor grids: link_lost once the grid is max_grid_age old.
        let lost = within("link_lost", async {
            loop {
                let s = statuses.recv().await.unwrap();
                if s.state == PlanState::LinkLost {
                    return s;
                }
            }
        })
        .await;
        assert!(
            lost.message.contains("no occupancy grid"),
            "{}",
            lost.message
        );
        stop_service(&handle, task, "planner to stop").await;
    });
}

#[test]
fn planner_turns_a_goal_a_grid_and_a_pose_into_a_path() {
    runtime().block_on(async {
        let (hub, client) = network().await;
        let Planner {
            handle,
            task,
            mut paths,
            mut statuses,
            grids,
            poses,
            goals,
        } = Planner::start(&hub, &client, PlannerOptions::default()).await;
        let robot = hub.robot_id().clone();
        grids.put(&wall_grid(&robot, false)).await.unwrap();
        poses
            .put(&Pose::new(Header::map(T0, &robot), -3.0, 0.0, 0.0, 0.0))
            .await
            .unwrap();
        goals.put(&goal_at(&robot, "g7", [3.0, 0.0])).await.unwrap();
        let path = within("a path", paths.recv()).await.unwrap();
        assert_eq!(path.goal_id, "g7");
        assert_eq!(path.poses.first(), Some(&[-3.0, 0.0]));
        assert_eq!(path.poses.last(), Some(&[3.0, 0.0]));
        assert!(
            path.length_m > 6.5,
            "around the wall, not through it: {}",
            path.length_m
        );
        let status = within("the status", async {
            loop {
                let s = statuses.recv().await.unwrap();
                if s.state != PlanState::Planning {
                    return s;
                }
            }
        })
        .await;
        assert_eq!(status.state, PlanState::Following);
        // At the goal: reached.
        poses
            .put(&Pose::new(Header::map(T0 + 1, &robot), 2.9, 0.05, 0.0, 0.0))
            .await
            .unwrap();
        let reached = within("reached", statuses.recv()).await.unwrap();
        assert_eq!(reached.state, PlanState::Reached);
        stop_service(&handle, task, "the planner to stop").await;
    });
}

fn path_msg(goal_id: &str, to: [f64; 2]) -> Path {
    path_between(goal_id, [-5.0, 0.0], to)
}

fn path_between(goal_id: &str, from: [f64; 2], to: [f64; 2]) -> Path {
    let h = Header::map(T0, &RobotId::new("spot1").unwrap());
    Path {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        goal_id: goal_id.to_owned(),
        poses: vec![from, to],
        length_m: 10.0,
        cost: 10.0,
        max_heat_flux_w_m2: 0.0,
        heat_dose_j_m2: 0.0,
    }
}

/// How far the robot moves over the next `n` poses: `n` ticks of its 20 Hz loop (6 poses are
/// 0.3 s of its time at least, more on a loaded machine, whose ticks come late).
async fn moved_over(poses: &mut firefield_bus::Subscriber<Pose>, n: usize) -> f64 {
    while poses.try_recv().is_some() {}
    moved_since(poses, 0, n).await
}

/// How far the robot moves over `n` poses from its first pose stamped at or after `since_ns`
/// (the robot's clock: the stamp of one of its own reports).
async fn moved_since(poses: &mut firefield_bus::Subscriber<Pose>, since_ns: u64, n: usize) -> f64 {
    let first = within("a pose", async {
        loop {
            let p = poses.recv().await.unwrap();
            if p.stamp_ns >= since_ns {
                return p;
            }
        }
    })
    .await;
    let mut last = first.clone();
    for _ in 0..n {
        last = within("a pose", poses.recv()).await.unwrap();
    }
    (last.x_m - first.x_m).hypot(last.y_m - first.y_m)
}

/// Puts `path` every 100 ms, as the planner refreshes its path, until aborted.
fn refreshing(paths: &firefield_bus::Publisher<Path>, path: Path) -> tokio::task::JoinHandle<()> {
    let paths = paths.clone();
    tokio::spawn(async move {
        let mut every = tokio::time::interval(Duration::from_millis(100));
        loop {
            every.tick().await;
            paths.put(&path).await.unwrap();
        }
    })
}

/// Waits until the robot is more than 5 cm from where it stood at `held`.
async fn walks_from(poses: &mut firefield_bus::Subscriber<Pose>, held: &Pose) {
    within("the robot walking again", async {
        loop {
            let p = poses.recv().await.unwrap();
            if (p.x_m - held.x_m).hypot(p.y_m - held.y_m) > 0.05 {
                return;
            }
        }
    })
    .await;
}

/// The next status in `state`.
async fn status_in(statuses: &mut firefield_bus::Subscriber<Status>, state: PlanState) -> Status {
    within(state.as_str(), async {
        loop {
            let s = statuses.recv().await.unwrap();
            if s.state == state {
                return s;
            }
        }
    })
    .await
}

#[test]
fn the_robot_holds_without_fresh_plans_and_after_a_stop() {
    use firefield_services::{Pace, SimOptions, run_sim};
    runtime().block_on(async {
        let (hub, client) = network().await;
        let handle = ShutdownHandle::new();
        let bus = within("the sim's session", Bus::open(&client))
            .await
            .unwrap();
        let clock: Arc<dyn Clock> = Arc::new(firefield_bus::WallClock);
        let scenario = Scenario::builtin("fire-off").unwrap();
        // The watchdog's limit: 2 s (the product's is 1 s, against the planner's 250 ms
        // refresh), so that a scheduling stall of the loaded machine is not a link loss.
        let mut options = SimOptions::new(Pace::RealTime);
        options.stale_plan = Duration::from_secs(2);
        let task = tokio::spawn(run_sim(bus, clock, scenario, options, handle.subscribe()));
        wait_alive(&hub, Service::Sim).await;
        // A planner that stays alive but falls silent after one path.
        let _planner = hub.alive(Service::Planner).await.unwrap();
        let mut statuses = hub.subscribe(topic::STATUS, 16).await.unwrap();
        let mut own = hub.subscribe(topic::ROBOT_STATUS, 16).await.unwrap();
        let mut poses = hub.subscribe(topic::POSE, 64).await.unwrap();
        let paths = hub.publisher(topic::PATH, false).await.unwrap();
        within("the sim's subscription", paths.wait_for_subscribers())
            .await
            .unwrap();
        paths.put(&path_msg("g1", [5.0, 0.0])).await.unwrap();
        let lost = status_in(&mut statuses, PlanState::LinkLost).await;
        assert_eq!(lost.goal_id, "g1");
        assert!(lost.message.contains("no fresh plan"), "{}", lost.message);
        // The same report on the robot's own key, which the edge's access control lets it
        // publish.
        assert_eq!(status_in(&mut own, PlanState::LinkLost).await, lost);
        // From its first pose stamped at or after the report: in one turn of its loop the robot
        // holds, reports, then steps and publishes its pose, stamping both on its clock.
        let moved = moved_since(&mut poses, lost.stamp_ns, 6).await;
        assert!(moved < 0.01, "it walks {moved} m without a plan");
        let held = within("a pose", poses.recv()).await.unwrap();

        // Fresh paths for the goal, as the planner refreshes them (every 100 ms here, far
        // inside the watchdog's limit), until the stop below has been taken: the robot follows
        // when the stop comes, whatever the machine's speed.
        let refresher = refreshing(&paths, path_msg("g1", [5.0, 0.0]));
        // It walks again and says so.
        let resumed = status_in(&mut statuses, PlanState::Following).await;
        assert_eq!(resumed.goal_id, "g1");
        assert_eq!(status_in(&mut own, PlanState::Following).await, resumed);
        assert!(
            resumed.message.contains("fresh plan"),
            "{}",
            resumed.message
        );
        walks_from(&mut poses, &held).await;

        // A stop: it holds, and a path of the stopped goal still in flight does not move it.
        let stop = hub.publisher(topic::STOP, false).await.unwrap();
        let h = Header::map(T0, hub.robot_id());
        stop.put(&firefield_proto::msg::Stop {
            stamp_ns: h.stamp_ns,
            frame_id: h.frame_id,
            robot_id: h.robot_id,
            reason: "operator".into(),
            goal_id: String::new(),
        })
        .await
        .unwrap();
        within("the robot to stand", async {
            while moved_over(&mut poses, 2).await > 1e-6 {}
        })
        .await;
        // The paths still coming are the stopped goal's: they did not move it. No more now.
        refresher.abort();
        assert!(refresher.await.unwrap_err().is_cancelled());
        // Another late path of the stopped goal leads west, a new goal's path east (the robot
        // stands on y = 0 between its start and (5, 0), far from both ends). The new one is the
        // marker: both go from one publisher on one key to the robot's one subscriber, so the
        // robot takes them in that order, and when it walks east on the new goal's path it has
        // already taken the stopped goal's. Had that one moved it, the robot would have walked
        // west (it steps straight toward its carrot) from then until it took the new one: seen
        // on every run where a tick of its loop falls between the two, as it does when the
        // stopped goal's path arrives within the six poses watched before the new one goes.
        while poses.try_recv().is_some() {}
        paths
            .put(&path_between("g1", [5.0, 0.0], [-9.0, 0.0]))
            .await
            .unwrap();
        let standing = within("a pose", poses.recv()).await.unwrap();
        let mut watched = 0;
        within("the robot walking east on a new goal's path", async {
            loop {
                let p = poses.recv().await.unwrap();
                let (dx, dy) = (p.x_m - standing.x_m, p.y_m - standing.y_m);
                if dx.hypot(dy) > 0.01 {
                    assert!(
                        dx > 0.0,
                        "a stopped goal's path moved it: ({dx:.3}, {dy:.3}) m after {watched} poses"
                    );
                    if dx > 0.05 {
                        break;
                    }
                }
                watched += 1;
                if watched == 6 {
                    paths.put(&path_msg("g2", [9.0, 0.0])).await.unwrap();
                }
            }
        })
        .await;
        assert!(watched >= 6, "it walked before the new goal's path went");
        stop_service(&handle, task, "the sim to stop").await;
    });
}
