//! From a sensor frame to a new path, and a field service behind re-run from its recording.

use super::*;

#[test]
fn end_to_end_a_fire_lit_or_gone_out_gives_a_new_path_timed_from_the_sensor_frame() {
    use firefield_services::latency::{EndToEndOptions, end_to_end};
    runtime().block_on(async {
        let options = EndToEndOptions {
            cycles: 3,
            frame_period: Duration::from_millis(400),
            start_timeout: Duration::from_secs(60),
            // Each frame once the last one's outputs came: sent on a schedule, a frame had no
            // clusters or path of its own now and then while this binary's other tests loaded
            // the two cores (perception keeps the latest two frames, the field folds more than
            // four inputs due at once into one update).
            closed_loop: true,
        };
        // A frame whose outputs do not come is waited for 10 s, then the next one goes: the
        // assertions below then say which output is missing.
        let measured = tokio::time::timeout(Duration::from_secs(300), end_to_end(options))
            .await
            .expect("the end-to-end run did not end in 300 s")
            .unwrap();
        assert_eq!(measured.frames.len(), 9);
        for (i, frame) in measured.frames.iter().enumerate() {
            // Every frame: perception's clusters (with the view, lit or not) and a time for them.
            let hot = frame
                .hot_clusters_ms
                .unwrap_or_else(|| panic!("frame {i}: no clusters"));
            assert!(hot > 0.0, "frame {i}: clusters {hot} ms after the frame");
            match i % 3 {
                // Dark, once: the fire is kept (one cold frame), the plan stays.
                0 => assert_eq!(frame.path_detours, None, "frame {i}: {frame:?}"),
                // Dark, twice: the fire is cleared and the path goes straight.
                1 => assert_eq!(frame.path_detours, Some(false), "frame {i}: {frame:?}"),
                // Lit: the fire is found and the path goes around it.
                _ => assert_eq!(frame.path_detours, Some(true), "frame {i}: {frame:?}"),
            }
            if let (Some(path), Some(grid)) = (frame.path_ms, frame.occupancy_ms) {
                assert!(
                    hot <= grid && grid <= path,
                    "frame {i}: out of order: {frame:?}"
                );
            }
        }
        assert_eq!(measured.paths(), 6);
        assert_eq!(measured.missing_paths(), 0);
        let p50 = measured.path_p50_ms().unwrap();
        eprintln!("end to end (debug build): path p50 {p50:.1} ms, {measured:?}");
    });
}

/// Issue 19, one edge live and replayed: a field service that falls behind (more LiDAR scans
/// due at once than it updates one by one) folds them into one update; a recording of the
/// mission holds its steps, and the edge re-run on the recording gives the live outputs byte
/// for byte, the fold included.
#[test]
fn a_field_service_behind_is_rerun_from_its_recording_byte_for_byte() {
    use firefield_proto::msg::Step;
    use firefield_record::{RecordOptions, Recorder};
    runtime().block_on(async {
        let (hub, client) = network().await;
        let robot = hub.robot_id().clone();
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("behind.mcap");
        // The recorder shares the field service's session: it gets every output the service
        // puts, as the re-run gives them. (On the hub it would miss the bulk grids Zenoh drops
        // on a loaded link, and the comparison below would fail for it.)
        let service = within("the service session", Bus::open(&client))
            .await
            .unwrap();
        let recorder = within(
            "the recorder",
            Recorder::start(&service, &file, RecordOptions::default()),
        )
        .await
        .unwrap();
        let spec = GridSpec::square(20.0, 0.1, None).unwrap();
        let clock = SimClock::new(T0);
        let (handle, task) = start_field_with(&hub, service, spec, clock.clone()).await;
        let mut occupancy = hub.subscribe_grid(topic::OCCUPANCY, 8).await.unwrap();
        let mut live_steps = hub.subscribe(topic::FIELD_STEPS, 256).await.unwrap();
        let (poses, lidar) = scan_publishers(&hub).await;
        // The floor and six scans stamped 0.1 s apart, each with a wall of its own: all held
        // (perception has not been heard of for a second of stamps yet), until a pose a second
        // later lets them through at once, once the field has taken them all: more inputs due
        // at one step than the field updates one by one.
        let ground = flat_ground(5.0);
        let (pose, floor) = scan_at(&robot, T0, &ground);
        poses.put(&pose).await.unwrap();
        // One scan at a time, each once the field has taken the one before: a burst of puts
        // of bulk data may be dropped on a loaded link, which is not what this is about.
        let mut scans = vec![floor];
        for k in 1..=6u64 {
            let x = -3.0 + k as f32;
            let mut points = ground.clone();
            points.extend((0..10).map(|j| [x + 0.05, j as f32 * 0.1 + 0.05, 1.0]));
            scans.push(scan_at(&robot, T0 + k * 100_000_000, &points).1);
        }
        for scan in &scans {
            put_and_wait_taken(&lidar, scan, &mut live_steps).await;
        }
        // The update is stamped with the last scan (the pose waits for the next one).
        let last = T0 + 600_000_000;
        let (pose, _) = scan_at(&robot, T0 + 1_200_000_000, &[]);
        poses.put(&pose).await.unwrap();
        let grid = within("the occupancy after the six scans", async {
            loop {
                match tokio::time::timeout(Duration::from_secs(3), occupancy.recv()).await {
                    Ok(g) if g.as_ref().unwrap().stamp_ns == last => break g.unwrap(),
                    Ok(_) => {}
                    // The grid is a bulk put, which Zenoh drops when its queue is full; on the
                    // frozen clock nothing would come again. Time moves on, as it does on a
                    // robot, and the field's republish brings the grid (the re-run follows that
                    // step as it follows the others).
                    Err(_) => clock.advance_ns(2_500_000_000),
                }
            }
        })
        .await;
        // All six walls are in that one update.
        let lethal = grid.data.iter().filter(|&&c| c >= 99).count();
        assert!(lethal >= 6 * 10, "{lethal} lethal cells");
        stop_service(&handle, task, "the field service").await;
        // Every step and output is in before the recorder stops: the flush step is the last
        // thing the service publishes, and the recorder, on its session, has it before the hub.
        within("the field's last step", async {
            while !live_steps.recv().await.unwrap().flush {}
        })
        .await;
        let stats = within("the recorder", recorder.stop()).await.unwrap();
        assert_eq!(stats.dropped, 0);

        let recorded = firefield_record::messages(&file)
            .unwrap()
            .collect::<Result<Vec<_>, _>>()
            .unwrap();
        let outputs = |key: &str| -> Vec<Vec<u8>> {
            recorded
                .iter()
                .filter(|m| m.topic == format!("firefield/spot1/{key}"))
                .map(|m| m.data.clone())
                .collect()
        };
        let steps: Vec<Step> = outputs("field/steps")
            .iter()
            .map(|p| firefield_proto::decode(p).unwrap())
            .collect();
        // The seven scans (and the start-up configs, held with them) in one update.
        assert!(
            steps.iter().any(|s| s.merged >= 7),
            "the live service did not fold the scans: {steps:?}"
        );
        assert!(steps.last().unwrap().flush, "{steps:?}");

        let (again, stats) = rerun_field(&recorded, &robot, spec);
        assert_eq!(
            (stats.missing_inputs, stats.steps_lost),
            (0, 0),
            "{stats:?}"
        );
        for topic in [
            Topic::Occupancy,
            Topic::HeatFlux,
            Topic::Obstacles,
            Topic::Fires,
            Topic::FieldSteps,
        ] {
            let rerun: Vec<Vec<u8>> = again
                .iter()
                .filter(|(t, _)| *t == topic)
                .map(|(_, p)| p.clone())
                .collect();
            assert_same_outputs(topic, &outputs(&topic.suffix()), &rerun);
        }
    });
}

/// The recorded and the re-run outputs of `topic` are the same; if not, says how many each has
/// and where they first differ (rather than dump megabytes of grids).
fn assert_same_outputs(topic: Topic, live: &[Vec<u8>], rerun: &[Vec<u8>]) {
    let first = live.iter().zip(rerun).position(|(a, b)| a != b);
    assert!(
        live == rerun,
        "{topic:?}: {} recorded, {} re-run, first difference at {first:?}",
        live.len(),
        rerun.len()
    );
}

/// The field re-run on a recording, as `firefield replay --run-edge` makes it: what it
/// publishes, and how it went.
fn rerun_field(
    recorded: &[firefield_record::Recorded],
    robot: &RobotId,
    spec: GridSpec,
) -> (Vec<(Topic, Vec<u8>)>, firefield_nodes::rerun::RerunStats) {
    use firefield_nodes::edge::{FieldMachine, FieldTiming, PlannerMachine, PlannerTiming};
    use firefield_nodes::field::FieldNode;
    use firefield_nodes::planner::PlannerNode;
    use firefield_nodes::rerun::{Follow, Rerun};
    // The re-run, as `firefield replay --run-edge` makes it.
    let field = FieldMachine::new(
        FieldNode::new(robot.clone(), spec, FieldParams::default()),
        FieldTiming::default(),
    );
    let planner = PlannerMachine::new(PlannerNode::new(robot.clone()), PlannerTiming::default());
    let mut rerun = Rerun::new(
        field,
        planner,
        Follow {
            field: true,
            planner: false,
        },
    );
    let mut again: Vec<(Topic, Vec<u8>)> = Vec::new();
    for m in recorded {
        let Some(topic) = firefield_proto::keys::parse(&m.topic).and_then(|k| k.topic()) else {
            continue;
        };
        if !matches!(
            topic,
            Topic::Pose | Topic::Lidar | Topic::FieldConfig | Topic::FieldSteps
        ) {
            continue;
        }
        again.extend(rerun.on_recorded(topic, &m.data, m.log_time_ns).unwrap());
    }
    again.extend(rerun.finish().unwrap());
    (again, rerun.stats())
}

/// Puts `scan` and waits until the field service has taken it (a step names it), the field
/// releasing nothing meanwhile.
async fn put_and_wait_taken(
    lidar: &firefield_bus::Publisher<PointCloud>,
    scan: &PointCloud,
    steps: &mut firefield_bus::Subscriber<firefield_proto::msg::Step>,
) {
    lidar.put(scan).await.unwrap();
    within("the field taking the scan", async {
        loop {
            let step = steps.recv().await.unwrap();
            assert_eq!(step.merged, 0, "released before the pose: {step:?}");
            let taken = step
                .inputs
                .iter()
                .any(|i| i.topic == "sensors/lidar" && i.stamp_ns == scan.stamp_ns);
            if taken {
                return;
            }
        }
    })
    .await;
}
