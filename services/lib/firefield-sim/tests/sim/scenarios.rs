//! Scenario files: the built-ins and every file in deploy/scenarios parse and validate; bad
//! files are refused with errors that say what is wrong.

use firefield_sim::{Scenario, ScenarioError};

const MINIMAL: &str = r#"
name = "minimal"
start = [0, 1]
"#;

fn scenarios_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../deploy/scenarios")
}

#[test]
fn every_builtin_parses_and_validates() {
    let names = Scenario::builtin_names();
    assert_eq!(
        names,
        [
            "fire-off",
            "wide-margin",
            "narrow-margin",
            "wall",
            "wall-approach",
            "two-fires",
            "burning-box",
            "fleet"
        ]
    );
    for name in names {
        let s = Scenario::builtin(name).unwrap_or_else(|| panic!("{name}"));
        assert_eq!(s.name, *name);
        s.validate().unwrap();
        let first = &s.per_robot()[0];
        assert_eq!(first.robot_id, "spot1");
        assert!(first.goal.is_some_and(|g| g[0] > 4.0), "{name}");
        assert!(
            s.devices.iter().any(|d| d.x_m == 0.0 && d.y_m == 0.0),
            "{name}"
        );
        assert!(!s.description.is_empty());
        assert_eq!(s.devices[0].flux_w_m2_at_0_45_m, 6400.0);
    }
    assert!(Scenario::builtin("nope").is_none());
}

#[test]
fn a_fleet_gives_each_robot_its_own_mission_in_one_world() {
    let fleet = Scenario::builtin("fleet").unwrap();
    assert!(fleet.is_fleet());
    let robots = fleet.per_robot();
    let ids: Vec<&str> = robots.iter().map(|r| r.robot_id.as_str()).collect();
    assert_eq!(ids, ["spot1", "spot2", "spot3", "spot4"]);
    for r in &robots {
        assert!(!r.is_fleet());
        assert_eq!(
            (&r.devices, &r.walls, &r.map),
            (&fleet.devices, &fleet.walls, &fleet.map)
        );
        assert_eq!(r.walk_from_s, fleet.walk_from_s);
    }
    assert!(!robots[0].thermal_camera && robots[1].thermal_camera);
    assert_eq!((robots[1].goal, robots[1].start), (None, [-4.0, -4.0]));
    assert_eq!(fleet.for_robot("spot3").unwrap(), robots[2]);
    let err = fleet.for_robot("spot9").unwrap_err().to_string();
    assert!(
        err.contains("spot9") && err.contains("spot1, spot2"),
        "{err}"
    );
    // One robot takes the id asked for.
    let wall = Scenario::builtin("wall").unwrap();
    assert_eq!(wall.for_robot("spot7").unwrap().robot_id, "spot7");
    assert!(wall.for_robot("spot/7").is_err());

    let text = Scenario::builtin_toml("fleet").unwrap();
    let twice = format!("{text}\n[[robots]]\nrobot_id = \"spot2\"\nstart = [0.0, 5.0]\n");
    let err = Scenario::from_toml(&twice).unwrap_err().to_string();
    assert!(err.contains("listed twice"), "{err}");
    let outside = format!("{text}\n[[robots]]\nrobot_id = \"spot5\"\nstart = [50.0, 0.0]\n");
    let err = Scenario::from_toml(&outside).unwrap_err().to_string();
    assert!(err.contains("robots[4]") && err.contains("start"), "{err}");
}

#[test]
fn the_builtins_are_the_papers_experiments() {
    let off = Scenario::builtin("fire-off").unwrap();
    assert!(off.devices.iter().all(|d| d.lit_from_s.is_none()));
    assert_eq!((off.start, off.goal), ([-5.0, 0.0], Some([5.0, 0.0])));
    let wide = Scenario::builtin("wide-margin").unwrap();
    let narrow = Scenario::builtin("narrow-margin").unwrap();
    assert_eq!((wide.field.caution, narrow.field.caution), (3.0, 0.5));
    assert!(wide.devices[0].is_lit(0.0) && narrow.devices[0].is_lit(0.0));
    let wall = Scenario::builtin("wall").unwrap();
    assert_eq!(wall.field.caution, 3.0);
    assert!(!wall.devices[0].is_lit(4.99) && wall.devices[0].is_lit(5.0));
    assert_eq!(
        (wall.walls[0].from, wall.walls[0].to),
        ([-2.0, 1.0], [2.0, 1.0])
    );
    assert_eq!(wall.walls[0].height_m, 1.5);
    // The pipeline issue's geometry; the robot waits at its start until after ignition.
    assert_eq!((wall.start, wall.goal), ([-5.0, 1.6], Some([5.0, 1.6])));
    assert!(wall.walk_from_s > 5.0);
    let approach = Scenario::builtin("wall-approach").unwrap();
    assert_eq!(
        (approach.start, approach.goal),
        ([-8.0, 0.0], Some([8.0, 0.0]))
    );
    let two = Scenario::builtin("two-fires").unwrap();
    assert_eq!(two.devices.len(), 2);
}

#[test]
fn every_file_in_deploy_scenarios_parses_and_the_builtins_are_those_files() {
    let mut n = 0;
    for entry in std::fs::read_dir(scenarios_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let s = Scenario::from_toml(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let stem = path.file_stem().unwrap().to_str().unwrap();
        assert_eq!(s.name, stem, "{}", path.display());
        if let Some(builtin) = Scenario::builtin_toml(stem) {
            assert_eq!(builtin, text, "{stem} built-in differs from its file");
        }
        n += 1;
    }
    assert!(n >= Scenario::builtin_names().len());
}

#[test]
fn defaults_fill_what_a_file_leaves_out() {
    let s = Scenario::from_toml(MINIMAL).unwrap();
    assert_eq!(s.start, [0.0, 1.0]);
    assert_eq!(s.robot_id, "spot1");
    assert_eq!((s.speed_m_s, s.max_time_s, s.seed), (1.0, 90.0, 0));
    assert_eq!(
        (
            s.field.caution,
            s.field.beta,
            s.field.h_robot_m,
            s.field.robot_radius_m
        ),
        (1.0, 10.0, 0.5, 0.0)
    );
    assert_eq!(
        (s.map.size_m, s.map.resolution_m, s.map.origin),
        (20.0, 0.1, None)
    );
    assert!(s.goal.is_none() && s.devices.is_empty() && s.walls.is_empty());
    let d = Scenario::from_toml(&format!("{MINIMAL}\n[[devices]]\nx_m = 1\ny_m = 2\n")).unwrap();
    assert_eq!(d.devices[0].flux_w_m2_at_0_45_m, 6400.0);
    assert!(!d.devices[0].is_lit(1e9));
    let w = Scenario::from_toml(&format!(
        "{MINIMAL}\n[[walls]]\nfrom = [0, 0]\nto = [1, 0]\nheight_m = 1\n"
    ))
    .unwrap();
    assert_eq!(w.walls[0].thickness_m, 0.1);
}

#[test]
fn malformed_toml_is_refused_with_its_place() {
    let err = Scenario::from_toml("name = \"x\"\nstart = [0, 0\n").unwrap_err();
    let ScenarioError::Parse(msg) = &err else {
        panic!("{err:?}");
    };
    assert!(msg.contains("line 2") || msg.contains("2 |"), "{msg}");
    // A missing required key, a wrong type, an unknown (misspelt) key.
    for (text, needle) in [
        ("name = \"x\"\n", "start"),
        ("name = \"x\"\nstart = \"here\"\n", "start"),
        ("name = \"x\"\nstart = [0, 0]\nsped_m_s = 2\n", "sped_m_s"),
        (
            "name = \"x\"\nstart = [0, 0]\n[field]\ncautoin = 2\n",
            "cautoin",
        ),
    ] {
        let err = Scenario::from_toml(text).unwrap_err();
        assert!(matches!(err, ScenarioError::Parse(_)), "{err:?}");
        assert!(err.to_string().contains(needle), "{err}");
    }
}

#[test]
fn positions_outside_the_map_are_refused() {
    let err = Scenario::from_toml("name = \"x\"\nstart = [10.5, 0]\n").unwrap_err();
    assert!(
        matches!(err, ScenarioError::OutsideMap { what: "start", .. }),
        "{err:?}"
    );
    let text = err.to_string();
    assert!(
        text.contains("start") && text.contains("10.5") && text.contains("-10"),
        "{text}"
    );
    let err = Scenario::from_toml("name = \"x\"\nstart = [0, 0]\ngoal = [0, -11]\n").unwrap_err();
    assert!(matches!(
        err,
        ScenarioError::OutsideMap { what: "goal", .. }
    ));
    // A map moved by its origin moves what is inside it.
    let s = "name = \"x\"\nstart = [15, 15]\n[map]\norigin = [5, 5]\n";
    Scenario::from_toml(s).unwrap();
}

#[test]
fn out_of_range_values_are_refused() {
    for (extra, field) in [
        ("speed_m_s = 0", "speed_m_s"),
        ("speed_m_s = -1", "speed_m_s"),
        ("max_time_s = 0", "max_time_s"),
        ("robot_id = \"spot/1\"", "robot_id"),
        ("name = \"\"", "name"),
        ("start_yaw_rad = nan", "start_yaw_rad"),
        ("[field]\ncaution = -1", "field.caution"),
        ("[field]\nh_robot_m = inf", "field.h_robot_m"),
        ("[map]\nresolution_m = 0", "map.resolution_m"),
        ("[map]\nsize_m = 1e9", "map"),
        (
            "[[devices]]\nx_m = 0\ny_m = 0\nflux_w_m2_at_0_45_m = 0",
            "devices[0].flux",
        ),
        (
            "[[devices]]\nx_m = 0\ny_m = 0\nlit_from_s = 5\nlit_until_s = 2",
            "devices[0].lit_until_s",
        ),
        (
            "[[devices]]\nx_m = 0\ny_m = 0\nlit_from_s = -1",
            "devices[0].lit_from_s",
        ),
        (
            "[[devices]]\nx_m = 0\ny_m = 0\nobject_m = [1, 0, 1]",
            "devices[0].object_m[1]",
        ),
        (
            "[[walls]]\nfrom = [1, 1]\nto = [1, 1]\nheight_m = 1",
            "walls[0].to",
        ),
        (
            "[[walls]]\nfrom = [0, 1]\nto = [1, 1]\nheight_m = 0",
            "walls[0].height_m",
        ),
    ] {
        let text = if extra.starts_with('[') {
            format!("name = \"x\"\nstart = [0, 0]\n{extra}\n")
        } else {
            format!("start = [0, 0]\n{extra}\n")
        };
        let text = if text.contains("name =") {
            text
        } else {
            format!("name = \"x\"\n{text}")
        };
        let err = Scenario::from_toml(&text).unwrap_err();
        assert!(
            matches!(err, ScenarioError::Invalid { .. }),
            "{extra}: {err:?}"
        );
        assert!(err.to_string().contains(field), "{extra}: {err}");
    }
}

#[test]
fn scenarios_give_their_config_and_goal_messages() {
    use firefield_proto::Validate;
    let s = Scenario::builtin("wide-margin").unwrap();
    let c = s.field_config(7).unwrap();
    c.validate().unwrap();
    assert_eq!((c.caution, c.beta, c.stamp_ns), (3.0, 10.0, 7));
    let g = s.goal_message(7).unwrap().unwrap();
    g.validate().unwrap();
    assert_eq!(
        (g.goal_id.as_str(), g.x_m, g.y_m),
        ("wide-margin", 5.0, 0.0)
    );
    let none = Scenario::from_toml(MINIMAL).unwrap();
    assert!(none.goal_message(7).unwrap().is_none());
}
