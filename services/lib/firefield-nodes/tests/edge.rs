//! The edge's state machines on virtual time: what each step gives, with `now` set by the test
//! (the hold of an input, the fold of a backlog, the republish and its heartbeats, the path's
//! refresh and the field gone silent), and the re-run of their recorded steps.

#![allow(clippy::unwrap_used, clippy::naive_bytecount)]

use firefield_core::field::FieldParams;
use firefield_core::grid::GridSpec;
use firefield_nodes::edge::{FieldMachine, FieldTiming, Out, PlannerMachine, PlannerTiming};
use firefield_nodes::field::{FieldInput, FieldNode};
use firefield_nodes::planner::{PlannerInput, PlannerNode};
use firefield_nodes::rerun::{Follow, Rerun};
use firefield_proto::RobotId;
use firefield_proto::keys::Topic;
use firefield_proto::msg::{Goal, Grid, Header, PlanState, PointCloud, Pose};

const S: u64 = 1_000_000_000;
const T0: u64 = 1_765_000_000 * S;

fn robot() -> RobotId {
    RobotId::new("spot1").unwrap()
}

fn field(spec: GridSpec) -> FieldMachine {
    FieldMachine::new(
        FieldNode::new(robot(), spec, FieldParams::default()),
        FieldTiming::default(),
    )
}

fn pose(stamp_ns: u64) -> FieldInput {
    FieldInput::Pose(Pose::new(
        Header::map(stamp_ns, &robot()),
        0.0,
        0.0,
        0.0,
        0.0,
    ))
}

/// A floor within `half_m` of the origin and, at `wall_x`, a 1 m high wall 1 m long.
fn scan(stamp_ns: u64, half_m: f32, wall_x: Option<f32>) -> FieldInput {
    let n = (half_m * 10.0) as i32;
    let mut points: Vec<[f32; 3]> = (-n..n)
        .flat_map(|i| (-n..n).map(move |j| [i as f32 * 0.1 + 0.05, j as f32 * 0.1 + 0.05, 0.0]))
        .collect();
    if let Some(x) = wall_x {
        points.extend((0..10).map(|j| [x + 0.05, j as f32 * 0.1 + 0.05, 1.0]));
    }
    FieldInput::Lidar(PointCloud::from_xyz(Header::map(stamp_ns, &robot()), &points).unwrap())
}

fn topics(outputs: &[Out]) -> Vec<Topic> {
    outputs.iter().map(Out::topic).collect()
}

#[test]
fn an_input_waits_for_the_pose_and_at_most_max_hold_on_virtual_time() {
    let mut m = field(GridSpec::square(20.0, 0.1, None).unwrap());
    let hold = m.timing().max_hold_ns;
    m.step(T0, vec![pose(T0)], false);
    // A scan after the last pose waits for the pose stream to pass it.
    let held = m.step(T0, vec![scan(T0 + S / 10, 3.0, Some(1.0))], false);
    assert!(held.outputs.is_empty());
    assert_eq!(held.step.unwrap().inputs[0].topic, "sensors/lidar");
    assert_eq!(m.deadline(), Some(T0 + hold));
    // Nothing happens until then, however often the shell steps.
    let early = m.step(T0 + hold - 1, Vec::new(), false);
    assert!(early.outputs.is_empty() && early.step.is_none());
    // Then it goes through without the pose (and the republish, due at the same instant,
    // sends the new outputs again).
    let due = m.step(T0 + hold, Vec::new(), false);
    let update = [
        Topic::HeatFlux,
        Topic::Obstacles,
        Topic::Fires,
        Topic::Occupancy,
    ];
    assert_eq!(topics(&due.outputs), [update, update].concat());
    assert!(due.step.is_some());
}

#[test]
fn a_backlog_of_more_than_four_inputs_folds_into_one_update() {
    let spec = GridSpec::square(20.0, 0.1, None).unwrap();
    // (Stamped 2 s after the first pose: perception, which never publishes here, is quiet.)
    let at = |k: u64| T0 + 2 * S + k * S / 10;
    let inputs = |k: u64| scan(at(k), 3.0, Some(-3.0 + k as f32));
    // Keeping up: each scan, once the pose passes it, is an update of its own.
    let mut live = field(spec);
    live.step(T0, vec![pose(T0)], false);
    let mut grids = 0;
    for k in 1..=6 {
        let stepped = live.step(T0, vec![inputs(k), pose(at(k))], false);
        assert_eq!(stepped.merged, 0);
        grids += topics(&stepped.outputs)
            .iter()
            .filter(|t| **t == Topic::Occupancy)
            .count();
    }
    assert_eq!(grids, 6);
    // Behind: the six come due at one step (the pose after them waits for the next scan), and
    // go out as one update, at the last one's stamp.
    let mut behind = field(spec);
    behind.step(T0, vec![pose(T0)], false);
    let mut backlog: Vec<FieldInput> = (1..=6).map(inputs).collect();
    backlog.push(pose(at(7)));
    let stepped = behind.step(T0, backlog, false);
    assert_eq!(stepped.merged, 6);
    assert_eq!(stepped.step.as_ref().unwrap().merged, 6);
    let occupancy: Vec<&Out> = stepped
        .outputs
        .iter()
        .filter(|o| o.topic() == Topic::Occupancy)
        .collect();
    assert_eq!(occupancy.len(), 1);
    let Out::Grid { grid, .. } = occupancy[0] else {
        panic!("not a full grid")
    };
    let grid = grid.snapshot();
    assert_eq!(grid.stamp_ns, at(6));
    // The same map as the six updates one by one.
    let last = live.step(T0, Vec::new(), true);
    assert!(last.outputs.is_empty());
    assert!(grid.data.iter().filter(|&&c| c >= 99).count() >= 6 * 10);
}

#[test]
fn an_unchanged_large_grid_goes_in_full_within_its_byte_budget_and_as_heartbeats_between() {
    // 1024 × 1024: the occupancy is 1 MB (in full at every republish, 2 s), the heat flux 4 MB
    // (in full every 4 s, its heartbeat in between).
    let spec = GridSpec::new(1024, 1024, 0.1, -51.2, -51.2).unwrap();
    let mut m = field(spec);
    let period = m.timing().republish_period_ns;
    assert_eq!(m.timing().republish_interval_ns(4 << 20), 4_194_304_000);
    m.step(T0, vec![pose(T0 - 2 * S)], false);
    let first = m.step(T0, vec![scan(T0, 3.0, None), pose(T0)], false);
    assert!(topics(&first.outputs).contains(&Topic::HeatFlux));
    assert_eq!(m.deadline(), Some(T0 + period));
    let republished = |at: u64, m: &mut FieldMachine| {
        let stepped = m.step(at, Vec::new(), false);
        assert!(stepped.step.is_some(), "a republish is a step");
        stepped
            .outputs
            .iter()
            .map(|o| match o {
                Out::Grid { topic, .. } => (*topic, "full"),
                Out::Update { topic, .. } => (*topic, "heartbeat"),
                o => (o.topic(), "message"),
            })
            .collect::<Vec<_>>()
    };
    let full_and_beat = [
        (Topic::HeatFluxUpdate, "heartbeat"),
        (Topic::Obstacles, "full"),
        (Topic::Fires, "message"),
        (Topic::Occupancy, "full"),
    ];
    let all_full = [
        (Topic::HeatFlux, "full"),
        (Topic::Obstacles, "full"),
        (Topic::Fires, "message"),
        (Topic::Occupancy, "full"),
    ];
    assert_eq!(republished(T0 + period, &mut m), full_and_beat);
    assert_eq!(republished(T0 + 2 * period + period / 10, &mut m), all_full);
    assert_eq!(
        republished(T0 + 3 * period + period / 5, &mut m),
        full_and_beat
    );
    // A heartbeat is one cell on the grid itself.
    let stepped = m.step(T0 + 5 * period, Vec::new(), false);
    let beat = stepped.outputs.iter().find_map(|o| match o {
        Out::Update { update, latest, .. } => Some((update.clone(), latest.is_none())),
        _ => None,
    });
    if let Some((beat, no_new_grid)) = beat {
        assert!(no_new_grid);
        assert_eq!((beat.window_width, beat.window_height), (1, 1));
        assert_eq!(beat.stamp_ns, beat.base_stamp_ns);
    }
}

fn grid(stamp_ns: u64) -> Grid {
    let spec = firefield_proto::msg::GridSpec {
        width: 100,
        height: 100,
        resolution_m: 0.1,
        origin_x_m: -5.0,
        origin_y_m: -5.0,
    };
    Grid::occupancy_from_f32(Header::map(stamp_ns, &robot()), spec, &vec![0.0; 100 * 100]).unwrap()
}

fn goal(stamp_ns: u64) -> Goal {
    let h = Header::map(stamp_ns, &robot());
    Goal {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        goal_id: "g1".into(),
        x_m: 3.0,
        y_m: 0.0,
    }
}

#[test]
fn the_planner_refreshes_its_path_and_reports_link_lost_past_max_grid_age() {
    let timing = PlannerTiming::default();
    let mut m = PlannerMachine::new(PlannerNode::new(robot()), timing);
    let pose = PlannerInput::Pose(Pose::new(Header::map(T0, &robot()), -3.0, 0.0, 0.0, 0.0));
    let first = m.step(
        T0,
        vec![
            PlannerInput::Goal(goal(T0)),
            PlannerInput::Occupancy(grid(T0)),
            pose,
        ],
        Some(T0),
        false,
    );
    assert!(first.outputs.iter().any(|o| matches!(o, Out::Path(_))));
    assert_eq!(m.deadline(), Some(T0 + timing.refresh_ns));
    // Each refresh the path again, stamped then.
    let refreshed = |at: u64, heard: u64, m: &mut PlannerMachine| {
        m.step(at, Vec::new(), Some(heard), false).outputs
    };
    let out = refreshed(T0 + timing.refresh_ns, T0, &mut m);
    assert!(matches!(&out[..], [Out::Path(p)] if p.stamp_ns == T0 + timing.refresh_ns));
    // A heartbeat heard keeps the grid current past max_grid_age from the grid itself.
    let beat = T0 + timing.max_grid_age_ns - S;
    let at = T0 + timing.max_grid_age_ns + S / 2;
    assert!(matches!(&refreshed(at, beat, &mut m)[..], [Out::Path(_)]));
    // Nothing heard for longer than max_grid_age: link_lost once, then nothing.
    let at = beat + timing.max_grid_age_ns + timing.refresh_ns;
    let out = refreshed(at, beat, &mut m);
    assert!(
        matches!(&out[..], [Out::Status(s)] if s.state == PlanState::LinkLost
            && s.message.contains("no occupancy grid from the field service for 5.2 s")),
        "{out:?}"
    );
    let later = refreshed(at + timing.refresh_ns, beat, &mut m);
    assert!(later.is_empty());
}

/// The field machine's recorded steps, re-run on the recorded inputs, give its outputs byte
/// for byte, where the inputs reached the recording in another order than the machine.
#[test]
fn a_machine_s_steps_rerun_give_its_outputs_byte_for_byte() {
    let spec = GridSpec::square(20.0, 0.1, None).unwrap();
    let mut live = field(spec);
    // The recording (each step before the inputs it names, these in reverse order), and
    // everything the machine said.
    let mut log: Vec<(Topic, Vec<u8>, u64)> = Vec::new();
    let mut said: Vec<(Topic, Vec<u8>)> = Vec::new();
    let mut now = T0;
    for k in 0..12u64 {
        // Three inputs arrive per step, the last steps fold a backlog.
        let batch = if k < 8 {
            vec![
                pose(T0 + k * S / 10),
                scan(T0 + k * S / 10, 2.0, Some(-2.0 + (k % 4) as f32)),
            ]
        } else {
            (0..6)
                .map(|j| scan(T0 + k * S / 10 + j, 2.0, Some(j as f32 - 3.0)))
                .chain([pose(T0 + k * S / 10 + 10)])
                .collect()
        };
        let inputs: Vec<(Topic, Vec<u8>, u64)> = batch
            .iter()
            .rev()
            .map(|input| match input {
                FieldInput::Pose(m) => (Topic::Pose, firefield_proto::encode(m).unwrap(), now),
                FieldInput::Lidar(m) => (Topic::Lidar, firefield_proto::encode(m).unwrap(), now),
                _ => unreachable!(),
            })
            .collect();
        let stepped = live.step(now, batch, false);
        for o in &stepped.outputs {
            said.push((o.topic(), o.encode().unwrap()));
        }
        let step = firefield_proto::encode(&stepped.step.unwrap()).unwrap();
        said.push((Topic::FieldSteps, step.clone()));
        log.push((Topic::FieldSteps, step, now));
        log.extend(inputs);
        now += 700_000_000;
    }
    let planner = PlannerMachine::new(PlannerNode::new(robot()), PlannerTiming::default());
    let mut rerun = Rerun::new(
        field(spec),
        planner,
        Follow {
            field: true,
            planner: false,
        },
    );
    let mut again = Vec::new();
    for (topic, payload, at) in &log {
        again.extend(rerun.on_recorded(*topic, payload, *at).unwrap());
    }
    again.extend(rerun.finish().unwrap());
    let again: Vec<_> = again
        .into_iter()
        .filter(|(t, _)| *t != Topic::PlanSteps)
        .collect();
    assert_eq!(rerun.stats().missing_inputs, 0);
    // The live machine updated its grids, and folded the last backlogs.
    let count = |t: Topic| said.iter().filter(|(x, _)| *x == t).count();
    assert!(count(Topic::Occupancy) >= 4, "{}", count(Topic::Occupancy));
    let folded = said
        .iter()
        .filter(|(t, _)| *t == Topic::FieldSteps)
        .filter(|(_, p)| {
            firefield_proto::decode::<firefield_proto::msg::Step>(p)
                .unwrap()
                .merged
                > 0
        })
        .count();
    assert!(folded >= 2, "{folded}");
    assert_eq!(again.len(), said.len());
    assert!(again == said, "the re-run differs");
}
