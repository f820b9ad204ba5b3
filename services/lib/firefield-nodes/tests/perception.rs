//! The perception node over the simulated Spot's frames: a node that keeps its vectors from
//! frame to frame (and gets them back with `recycle`), and its camera models, sends what a fresh
//! node sends.

#![allow(clippy::unwrap_used)]

use firefield_nodes::perception::{Perception, PerceptionParams};
use firefield_proto::msg::{DepthImage, ThermalImage};
use firefield_sim::{Scenario, Sim};

const START_NS: u64 = 1_700_000_000_000_000_000;

/// Pairs of frames from every built-in scenario, half a second apart, each scenario's fire
/// lit or not yet lit as its schedule says.
fn frames() -> Vec<(ThermalImage, DepthImage)> {
    let mut out = Vec::new();
    for name in Scenario::builtin_names() {
        let sim = Sim::new(&Scenario::builtin(name).unwrap(), START_NS).unwrap();
        for k in 0..4 {
            let stamp = START_NS + k * 500_000_000;
            out.push((sim.thermal(stamp), sim.depth(stamp)));
        }
    }
    out
}

#[test]
fn a_node_that_recycles_its_vectors_sends_what_a_fresh_node_sends() {
    let robot = Scenario::builtin(Scenario::builtin_names()[0])
        .unwrap()
        .robot()
        .unwrap();
    let params = PerceptionParams::default();
    let mut kept = Perception::new(robot.clone(), params);
    let mut with_clusters = 0;
    for (i, (thermal, depth)) in frames().iter_mut().enumerate() {
        // Now and then other intrinsics (a recalibration): the node's camera models follow.
        if i % 3 == 1 {
            thermal.intrinsics.fx *= 1.1;
            depth.intrinsics.cx += 3.0;
        }
        let (thermal, depth) = (&*thermal, &*depth);
        let want = Perception::new(robot.clone(), params)
            .process(thermal, depth)
            .unwrap();
        // Every other frame by detect, cloud and recycle (the service's way), the others by
        // `process`, which recycles itself.
        let got = if i % 2 == 0 {
            let detected = kept.detect(thermal, depth).unwrap();
            let cloud = kept.thermal_cloud(&detected).unwrap();
            let clusters = detected.hot_clusters.clone();
            kept.recycle(detected);
            (clusters, cloud)
        } else {
            let out = kept.process(thermal, depth).unwrap();
            (out.hot_clusters, out.thermal_cloud)
        };
        assert_eq!(got.0, want.hot_clusters, "frame {i}: hot clusters");
        assert_eq!(got.1, want.thermal_cloud, "frame {i}: thermal cloud");
        with_clusters += usize::from(!want.hot_clusters.clusters.is_empty());

        // A frame refused in between (a depth image one row short) loses nothing: the next
        // frame is still right.
        if i % 5 == 0 {
            let mut short = depth.clone();
            short.height -= 1;
            assert!(
                kept.process(thermal, &short).is_err(),
                "frame {i}: short depth"
            );
        }
    }
    assert!(with_clusters > 4, "only {with_clusters} frames saw a fire");
}
