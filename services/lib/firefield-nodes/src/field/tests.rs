use firefield_core::fire::Fire;

use super::*;

/// A cluster of `n` points with a 2·`half_m` square footprint centred on `(x, 0)`, 0.2 m
/// tall.
fn cluster(id: u32, x: f64, n: u32, half_m: f64) -> msg::HotCluster {
    msg::HotCluster {
        id,
        n_points: n,
        centroid: [x, 0.0, 0.3],
        min: [x - half_m, -half_m, 0.2],
        max: [x + half_m, half_m, 0.4],
        max_temperature_k: 465.65,
    }
}

/// The fires the node models after one frame of `clusters` under `rule` (the default
/// without).
fn observed(rule: Option<FireRule>, clusters: Vec<msg::HotCluster>) -> Vec<Fire> {
    let spec = GridSpec::square(20.0, 0.1, None).unwrap();
    let mut node = FieldNode::new(RobotId::new("spot1").unwrap(), spec, FieldParams::default());
    if let Some(rule) = rule {
        node = node.with_fire_rule(rule);
    }
    let msg = HotClusters {
        stamp_ns: 1,
        frame_id: msg::MAP_FRAME.to_owned(),
        robot_id: "spot1".to_owned(),
        fire: Some(0),
        n_hot: clusters.iter().map(|c| c.n_points).sum(),
        clusters,
        view: None,
    };
    node.on_hot_clusters(1, &msg).unwrap();
    node.fire_map().active()
}

fn xs(fires: &[Fire]) -> Vec<f64> {
    fires.iter().map(|f| f.x_m).collect()
}

#[test]
fn every_cluster_that_passes_the_rule_is_observed_as_a_fire() {
    let frame = || {
        vec![
            cluster(0, -6.0, 400, 0.3),
            cluster(1, -2.0, 20, 0.1),
            cluster(2, 2.0, 19, 0.3),
            cluster(3, 6.0, 3, 0.3),
        ]
    };
    // The default rule: at least 20 points, whatever the size; not only the largest.
    assert_eq!(xs(&observed(None, frame())), [-6.0, -2.0]);
    // Another rule: fewer points, and a radius floor that leaves out the small fire
    // (R = √(0.2² + 0.2²) / 2 ≈ 0.14 m; the others ≈ 0.42 m).
    let rule = FireRule::new(3, 0.2).unwrap();
    assert_eq!(xs(&observed(Some(rule), frame())), [-6.0, 2.0, 6.0]);
}

#[test]
fn an_observed_fire_is_the_cluster_as_detection_fits_it() {
    let c = cluster(0, 1.0, 50, 0.25);
    let fit = Cluster::from_box(0, 50, c.centroid, c.min, c.max, c.max_temperature_k);
    assert_eq!(observed(None, vec![c]), [fit.fire()]);
}
