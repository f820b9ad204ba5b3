//! Perception and the field: a sensor frame in, hot clusters, grids and fires out.

use super::*;

#[test]
fn perception_turns_a_thermal_and_depth_frame_into_hot_clusters() {
    runtime().block_on(async {
        let (hub, client) = network().await;
        let handle = ShutdownHandle::new();
        let bus = within("the service session", Bus::open(&client))
            .await
            .unwrap();
        let task = tokio::spawn(run_perception(
            bus,
            PerceptionParams::default(),
            handle.subscribe(),
        ));
        wait_alive(&hub, Service::Perception).await;
        let mut clusters = hub.subscribe(topic::HOT_CLUSTERS, 4).await.unwrap();
        let mut cloud = hub.subscribe(topic::THERMAL_CLOUD, 4).await.unwrap();
        let thermal = hub.publisher(topic::THERMAL, false).await.unwrap();
        let depth = hub.publisher(topic::DEPTH, false).await.unwrap();
        within("perception's subscriptions", thermal.wait_for_subscribers())
            .await
            .unwrap();
        within("perception's subscriptions", depth.wait_for_subscribers())
            .await
            .unwrap();
        // The simulated Spot 3 m from the lit device, looking at it.
        let mut scenario = Scenario::builtin("wide-margin").unwrap();
        scenario.start = [-3.0, 0.0];
        let sim = Sim::new(&scenario, T0).unwrap();
        let now = T0 + 1_000_000_000;
        thermal.put(&sim.thermal(now)).await.unwrap();
        depth.put(&sim.depth(now)).await.unwrap();
        let hot = within("hot clusters", clusters.recv()).await.unwrap();
        let fire = hot.fire.expect("the device is in view and lit");
        let c = hot.clusters.iter().find(|c| c.id == fire).unwrap();
        let (cx, cy) = (0.5 * (c.min[0] + c.max[0]), 0.5 * (c.min[1] + c.max[1]));
        assert!(
            cx.hypot(cy) < 0.3,
            "the fire is found at the device: ({cx}, {cy})"
        );
        assert!(
            hot.view.is_some(),
            "the camera's view travels with the clusters"
        );
        let cloud = within("the thermal cloud", cloud.recv()).await.unwrap();
        assert!(cloud.has_temperature && cloud.n_points > 0);
        stop_service(&handle, task, "perception to stop").await;
    });
}

#[test]
fn field_turns_lidar_and_hot_clusters_into_grids_and_fires() {
    runtime().block_on(async {
        let (hub, client) = network().await;
        let spec = GridSpec::square(20.0, 0.1, None).unwrap();
        let (handle, task) = start_field_on(&hub, &client, spec, running_clock()).await;
        let mut occupancy = hub.subscribe(topic::OCCUPANCY, 4).await.unwrap();
        let mut fires = hub.subscribe(topic::FIRES, 4).await.unwrap();
        let lidar = hub.publisher(topic::LIDAR, false).await.unwrap();
        within("field's subscriptions", lidar.wait_for_subscribers())
            .await
            .unwrap();
        let sim = Sim::new(&Scenario::builtin("wall").unwrap(), T0).unwrap();
        lidar.put(&sim.lidar(T0)).await.unwrap();
        let grid = within("the occupancy grid", occupancy.recv())
            .await
            .unwrap();
        let first_grid = grid.clone();
        assert_eq!((grid.width, grid.height), (200, 200));
        let lethal = grid
            .occupancy_u8()
            .unwrap()
            .iter()
            .filter(|&&v| v == 254)
            .count();
        // One scan from the start sees most of the 4 m wall (40 cells long).
        assert!(
            lethal >= 20,
            "the wall is an obstacle: {lethal} lethal cells"
        );
        let none = within("the fires", fires.recv()).await.unwrap();
        assert!(none.fires.is_empty());
        // A hot cluster of a flame: a fire appears, and so does its heat.
        let hot = hub.publisher(topic::HOT_CLUSTERS, false).await.unwrap();
        within("field's subscriptions", hot.wait_for_subscribers())
            .await
            .unwrap();
        hot.put(&flame(hub.robot_id(), [0.0, 0.0])).await.unwrap();
        // The clusters wait in the field's sequencer for the pose, which never comes, until
        // they have been held 2 s; meanwhile the field republishes its last outputs.
        let one = within("the fire", async {
            loop {
                let f = fires.recv().await.unwrap();
                if !f.fires.is_empty() {
                    break f;
                }
            }
        })
        .await;
        assert_eq!(one.fires.len(), 1);
        let grid = within("the new grid", async {
            loop {
                let g = occupancy.recv().await.unwrap();
                if g.stamp_ns != first_grid.stamp_ns || g.data != first_grid.data {
                    break g;
                }
            }
        })
        .await;
        assert!(
            grid.occupancy_u8()
                .unwrap()
                .iter()
                .filter(|&&v| v == 254)
                .count()
                > lethal
        );
        stop_service(&handle, task, "field to stop").await;
    });
}
