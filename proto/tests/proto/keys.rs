//! The key layout of docs/protocol.md ("Key expressions"), and `parse` as its inverse.

use firefield_proto::RobotId;
use firefield_proto::keys::{self, ParsedKey, Service, Topic};
use proptest::prelude::*;

use crate::samples::spot;

#[test]
fn every_key_has_the_spec_layout() {
    let r = spot();
    let expected = [
        (keys::pose(&r), "firefield/spot1/state/pose"),
        (keys::robot_status(&r), "firefield/spot1/state/status"),
        (keys::thermal(&r), "firefield/spot1/sensors/thermal"),
        (keys::depth(&r), "firefield/spot1/sensors/depth"),
        (keys::lidar(&r), "firefield/spot1/sensors/lidar"),
        (
            keys::hot_clusters(&r),
            "firefield/spot1/perception/hot_clusters",
        ),
        (
            keys::thermal_cloud(&r),
            "firefield/spot1/perception/thermal_cloud",
        ),
        (keys::occupancy(&r), "firefield/spot1/field/occupancy"),
        (keys::heat_flux(&r), "firefield/spot1/field/heat_flux"),
        (
            keys::occupancy_update(&r),
            "firefield/spot1/field/occupancy_update",
        ),
        (
            keys::heat_flux_update(&r),
            "firefield/spot1/field/heat_flux_update",
        ),
        (keys::fires(&r), "firefield/spot1/field/fires"),
        (
            keys::operator_fires(&r),
            "firefield/spot1/field/operator_fires",
        ),
        (keys::goal(&r), "firefield/spot1/plan/goal"),
        (keys::path(&r), "firefield/spot1/plan/path"),
        (keys::status(&r), "firefield/spot1/plan/status"),
        (keys::stop(&r), "firefield/spot1/plan/stop"),
        (keys::field_config(&r), "firefield/spot1/config/field"),
        (
            keys::alive(&r, Service::Perception),
            "firefield/spot1/alive/perception",
        ),
        (
            keys::alive(&r, Service::Field),
            "firefield/spot1/alive/field",
        ),
        (
            keys::alive(&r, Service::Planner),
            "firefield/spot1/alive/planner",
        ),
        (
            keys::alive(&r, Service::Gateway),
            "firefield/spot1/alive/gateway",
        ),
        (keys::alive(&r, Service::Sim), "firefield/spot1/alive/sim"),
        (
            keys::alive(&r, Service::Recorder),
            "firefield/spot1/alive/recorder",
        ),
        (keys::all(&r), "firefield/spot1/**"),
        (keys::robot_alive(&r), "firefield/spot1/alive/*"),
        (keys::fleet_field(), "firefield/*/field/**"),
        (keys::fleet_alive(), "firefield/*/alive/*"),
        (keys::fleet_all(), "firefield/**"),
    ];
    for (built, spec) in expected {
        assert_eq!(built, spec);
    }
    assert_eq!(keys::ROOT, "firefield");
}

#[test]
fn topics_are_distinct_and_match_the_functions() {
    let r = spot();
    let mut all: Vec<String> = Topic::ALL.iter().map(|t| t.key(&r)).collect();
    all.sort();
    all.dedup();
    assert_eq!(all.len(), Topic::ALL.len());
    assert_eq!(Topic::Occupancy.key(&r), keys::occupancy(&r));
    assert_eq!(Topic::FieldConfig.to_string(), "config/field");
    assert_eq!(Topic::HeatFlux.suffix(), "field/heat_flux");
    assert_eq!(Topic::HeatFlux.payload(), "Grid");
    assert_eq!(Topic::RobotStatus.payload(), "Status");
    assert_eq!(Topic::RobotStatus.suffix(), "state/status");
    assert_eq!(Topic::HeatFluxUpdate.payload(), "GridUpdate");
    assert_eq!(Topic::OccupancyUpdate.payload(), "GridUpdate");
    assert_eq!(Topic::Obstacles.key(&r), keys::obstacles(&r));
    assert_eq!(Topic::ObstaclesUpdate.key(&r), keys::obstacles_update(&r));
    assert_eq!(Topic::Obstacles.payload(), "Grid");
    for topic in Topic::ALL {
        let update = topic.update_topic();
        assert_eq!(
            update.is_some(),
            matches!(topic, Topic::Occupancy | Topic::HeatFlux | Topic::Obstacles),
            "{topic}"
        );
        if let Some(update) = update {
            assert_eq!(update.updated_grid(), Some(topic));
            assert_eq!(update.suffix(), format!("{topic}_update"));
        }
    }
    assert_eq!(Topic::from_parts("plan", "stop"), Some(Topic::Stop));
    assert_eq!(Topic::from_parts("plan", "nope"), None);
}

#[test]
fn parse_inverts_every_key() {
    let r = spot();
    for topic in Topic::ALL {
        let parsed = keys::parse(&topic.key(&r)).unwrap();
        assert_eq!(parsed.robot_id, r);
        assert_eq!(parsed.topic(), Some(topic));
        assert_eq!(parsed.service(), None);
        assert_eq!(parsed.key(), topic.key(&r));
    }
    for service in Service::ALL {
        let parsed = keys::parse(&keys::alive(&r, service)).unwrap();
        assert_eq!(parsed.group, "alive");
        assert_eq!(parsed.service(), Some(service));
        assert_eq!(parsed.topic(), None);
        assert_eq!(service.as_str().parse::<Service>().unwrap(), service);
    }
    assert!("pilot".parse::<Service>().is_err());
    // Unknown but well-formed keys parse, without a topic.
    assert_eq!(
        keys::parse("firefield/spot2/field/new_thing"),
        Some(ParsedKey {
            robot_id: RobotId::new("spot2").unwrap(),
            group: "field".into(),
            name: "new_thing".into(),
        })
    );
}

#[test]
fn parse_refuses_everything_else() {
    for key in [
        "",
        "firefield",
        "firefield/spot1",
        "firefield/spot1/field",
        "firefield/spot1/field/occupancy/extra",
        "firefield/spot1/field/",
        "firefield//field/occupancy",
        "other/spot1/field/occupancy",
        "Firefield/spot1/field/occupancy",
        "/firefield/spot1/field/occupancy",
        "firefield/*/field/occupancy",
        "firefield/spot1/field/**",
        "firefield/spot1/*/occupancy",
        "firefield/spot$1/field/occupancy",
        "firefield/spot1/fi eld/occupancy",
        "firefield/spot1/field/occupancy?x=1",
    ] {
        assert_eq!(keys::parse(key), None, "{key:?}");
    }
    let long = format!("firefield/{}/field/occupancy", "a".repeat(65));
    assert_eq!(keys::parse(&long), None);
}

proptest! {
    #[test]
    fn any_valid_robot_id_gives_parseable_keys(
        id in "[A-Za-z0-9_-]{1,64}",
        topic in proptest::sample::select(Topic::ALL.to_vec()),
    ) {
        let robot = RobotId::new(&id).unwrap();
        let key = topic.key(&robot);
        prop_assert!(!key.contains('*') && !key.contains('$') && !key.contains('?'));
        prop_assert_eq!(key.split('/').count(), 4);
        let parsed = keys::parse(&key).unwrap();
        prop_assert_eq!(parsed.robot_id.as_str(), id.as_str());
        prop_assert_eq!(parsed.topic(), Some(topic));
    }

    #[test]
    fn robot_ids_with_other_characters_are_refused(
        prefix in "[a-z0-9]{0,5}",
        bad in "[/*$?#@ .\u{e9}\n]",
        suffix in "[a-z0-9]{0,5}",
    ) {
        let id = format!("{prefix}{bad}{suffix}");
        prop_assert!(RobotId::new(&id).is_err());
    }

    #[test]
    fn parse_never_panics(key in ".{0,80}") {
        if let Some(parsed) = keys::parse(&key) {
            prop_assert_eq!(parsed.key(), key);
        }
    }
}
