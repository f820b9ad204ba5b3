//! Every route of the gateway and every refusal, through the router (`oneshot`), with a real
//! in-process Zenoh session behind it.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::float_cmp,
    clippy::too_many_lines
)]

mod common;

use std::collections::BTreeSet;
use std::sync::Arc;
use std::time::Duration;

use axum::http::{Method, StatusCode};
use common::{
    Harness, OPERATOR, STAMP_NS, VIEWER, config_message, fires_message, observed_fire, recv,
    status_message,
};
use firefield_bus::{Bus, BusConfig, SimClock, Subscriber};
use firefield_gateway::{Gateway, GatewayOptions, ROUTES};
use firefield_proto::keys::topic;
use firefield_proto::msg::{
    FieldConfig, Fire, FireSource, Goal, Header, OperatorFireAction, PlanState,
};
use http_body_util::BodyExt as _;
use serde_json::{Value, json};

fn secured() -> GatewayOptions {
    GatewayOptions {
        tokens: Some(common::tokens()),
        ..GatewayOptions::default()
    }
}

const GOAL: &str = "/api/v1/robots/spot1/goal";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_needs_no_token_and_lists_each_service() {
    let h = Harness::start(secured()).await;
    let (status, v) = h.get("/healthz", None).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(v["status"], "ok");
    let services = &v["robots"]["spot1"];
    assert_eq!(services["field"], true);
    assert_eq!(services["planner"], true);
    assert_eq!(services["perception"], false);
    assert_eq!(services["gateway"], true, "the gateway's own token: {v}");
    // A service that goes away is reported gone.
    let mut h = h;
    h.robot.alive.truncate(1); // drops the planner's token
    common::eventually("the planner's token to vanish", || async {
        let (_, v) = h.get("/healthz", None).await;
        (v["robots"]["spot1"]["planner"] == false).then_some(())
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tokens_are_required_and_checked() {
    let h = Harness::start(secured()).await;
    let (status, headers, _) = h.request(Method::GET, "/api/v1/robots", None, None).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    assert!(headers.get("www-authenticate").is_some());
    let (status, v) = h.get("/api/v1/robots", Some("guess")).await;
    assert_eq!(
        (status, v["error"].as_str()),
        (StatusCode::UNAUTHORIZED, Some("unknown token"))
    );
    let (status, v) = h.get("/api/v1/robots", Some(VIEWER)).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(v["robots"][0]["robot_id"], "spot1");
    assert_eq!(v["robots"][0]["services"]["field"], true);
    // Not `Bearer`.
    let req_status = {
        use tower::ServiceExt as _;
        let req = axum::http::Request::get("/api/v1/robots")
            .header("authorization", format!("Basic {VIEWER}"))
            .body(axum::body::Body::empty())
            .unwrap();
        h.gateway.router().oneshot(req).await.unwrap().status()
    };
    assert_eq!(req_status, StatusCode::UNAUTHORIZED);
    // A token in the query is only for the WebSocket.
    let (status, _) = h
        .get(&format!("/api/v1/robots?access_token={VIEWER}"), None)
        .await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn viewers_read_but_may_not_command() {
    let h = Harness::start(secured()).await;
    h.publish_state().await;
    let (status, _) = h.get("/api/v1/robots/spot1/state", Some(VIEWER)).await;
    assert_eq!(status, StatusCode::OK);
    let commands = [
        (Method::POST, GOAL, Some(r#"{"x_m": 0, "y_m": 0}"#)),
        (Method::DELETE, GOAL, None),
        (
            Method::PUT,
            "/api/v1/robots/spot1/config",
            Some(r#"{"caution": 2}"#),
        ),
        (
            Method::POST,
            "/api/v1/robots/spot1/fires",
            Some(r#"{"x_m": 1, "y_m": 1, "power_w": 1000}"#),
        ),
        (Method::DELETE, "/api/v1/robots/spot1/fires/3", None),
        (Method::POST, "/api/v1/robots/spot1/stop", None),
    ];
    for (method, uri, body) in commands {
        let (status, v) = h.json(method.clone(), uri, Some(VIEWER), body).await;
        assert_eq!(status, StatusCode::FORBIDDEN, "{method} {uri}: {v}");
        assert!(v["error"].as_str().unwrap().contains("viewer"), "{v}");
        let (status, _) = h.json(method.clone(), uri, None, body).await;
        assert_eq!(status, StatusCode::UNAUTHORIZED, "{method} {uri}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_state_reports_every_piece_with_its_age() {
    let h = Harness::start(GatewayOptions::default()).await;
    let (status, v) = h.get("/api/v1/robots/spot1/state", None).await;
    assert_eq!(status, StatusCode::OK);
    for piece in ["pose", "goal", "path", "status", "fires", "config", "grid"] {
        assert!(
            v[piece].is_null(),
            "{piece} before anything was published: {v}"
        );
    }
    h.publish_state().await;
    let (_, v) = h.get("/api/v1/robots/spot1/state", None).await;
    assert_eq!(v["robot_id"], "spot1");
    assert_eq!(v["pose"]["x_m"], -5.0);
    assert_eq!(v["pose"]["yaw_rad"], 0.5);
    assert!(v["pose"]["age_s"].as_f64().unwrap() >= 0.0);
    assert_eq!(v["grid"]["width"], 200);
    assert_eq!(v["grid"]["origin_x_m"], -10.0);
    assert_eq!(v["fires"]["q_danger_w_m2"], 2500.0);
    let fire = &v["fires"]["fires"][0];
    assert_eq!(fire["id"], 3);
    assert_eq!(fire["source"], "observed");
    // The paper's fire: d_safe 0.935 m at 2500 W/m².
    let d = fire["safe_distance_m"].as_f64().unwrap();
    assert!((d - 0.935).abs() < 0.001, "{d}");
    assert_eq!(v["config"]["h_robot_m"], 0.42);
    assert_eq!(v["services"]["planner"], true);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_and_invalid_robots() {
    let h = Harness::start(GatewayOptions::default()).await;
    let (status, v) = h.get("/api/v1/robots/spot9/state", None).await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    assert!(v["error"].as_str().unwrap().contains("spot9"), "{v}");
    let (status, _) = h
        .json(
            Method::POST,
            "/api/v1/robots/spot9/goal",
            None,
            Some(r#"{"x_m":0,"y_m":0}"#),
        )
        .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    let (status, v) = h.get("/api/v1/robots/sp*t/state", None).await;
    assert_eq!(status, StatusCode::BAD_REQUEST, "{v}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_map_is_a_png_once_there_is_a_grid() {
    let h = Harness::start(GatewayOptions::default()).await;
    let (status, v) = h.get("/api/v1/robots/spot1/map.png", None).await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    assert!(v["error"].as_str().unwrap().contains("no map"), "{v}");
    h.publish_state().await;
    let (status, headers, bytes) = h
        .request(Method::GET, "/api/v1/robots/spot1/map.png", None, None)
        .await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(headers["content-type"], "image/png");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let reader = decoder.read_info().unwrap();
    let info = reader.info();
    assert!(
        info.width >= 200 && info.height >= 200,
        "{}×{}",
        info.width,
        info.height
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_goal_goes_out_once_checked_against_the_map() {
    let mut h = Harness::start(secured()).await;
    let (status, v) = h
        .json(
            Method::POST,
            GOAL,
            Some(OPERATOR),
            Some(r#"{"x_m": 5, "y_m": 1.6}"#),
        )
        .await;
    assert_eq!(status, StatusCode::CONFLICT, "no map yet: {v}");
    assert!(v["error"].as_str().unwrap().contains("no map"), "{v}");
    h.publish_state().await;

    let (status, v) = h
        .json(
            Method::POST,
            GOAL,
            Some(OPERATOR),
            Some(r#"{"x_m": 5, "y_m": 1.6}"#),
        )
        .await;
    assert_eq!(status, StatusCode::ACCEPTED, "{v}");
    let goal_id = v["goal_id"].as_str().unwrap().to_owned();
    let sent = recv(&mut h.robot.goals).await;
    assert_eq!(sent.goal_id, goal_id);
    assert_eq!((sent.x_m, sent.y_m), (5.0, 1.6));
    assert_eq!(sent.robot_id, "spot1");
    assert_eq!(sent.stamp_ns, STAMP_NS, "stamped with the gateway's clock");
    let (_, state) = h.get("/api/v1/robots/spot1/state", Some(VIEWER)).await;
    assert_eq!(state["goal"]["goal_id"], goal_id.as_str());

    // Goal ids differ.
    let (_, v2) = h
        .json(
            Method::POST,
            GOAL,
            Some(OPERATOR),
            Some(r#"{"x_m": 4, "y_m": 1}"#),
        )
        .await;
    assert_ne!(v2["goal_id"], v["goal_id"]);
    let _ = recv(&mut h.robot.goals).await;

    // An unknown cell (255) is planned as free: accepted.
    let (status, _) = h
        .json(
            Method::POST,
            GOAL,
            Some(OPERATOR),
            Some(r#"{"x_m": -9.95, "y_m": -9.95}"#),
        )
        .await;
    assert_eq!(status, StatusCode::ACCEPTED);
    let _ = recv(&mut h.robot.goals).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refused_goals_say_which_check_failed_and_by_how_much() {
    let mut h = Harness::start(GatewayOptions::default()).await;
    h.publish_state().await;
    let cases = [
        (
            r#"{"x_m": 0.05, "y_m": 5.05}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "goal receives 4.1 kW/m², above the 2.5 kW/m² limit at caution 1.0",
        ),
        (
            r#"{"x_m": 2.2, "y_m": 0}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "inside an obstacle",
        ),
        (
            r#"{"x_m": 12.5, "y_m": 0}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "outside the map: 2.50 m east of its edge x = 10.00",
        ),
        (
            r#"{"x_m": -10.5, "y_m": -13}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "0.50 m west of its edge x = -10.00 and 3.00 m south of its edge y = -10.00",
        ),
        (
            r#"{"x_m": 1e999, "y_m": 0}"#,
            StatusCode::BAD_REQUEST,
            "bad JSON",
        ),
        (
            r#"{"x_m": "a", "y_m": 0}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "bad JSON",
        ),
        (r#"{"x_m": 1}"#, StatusCode::UNPROCESSABLE_ENTITY, "y_m"),
        (
            r#"{"x_m": 1, "y_m": 0, "z_m": 3}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "z_m",
        ),
        (r#"{"x_m": 1,"#, StatusCode::BAD_REQUEST, "bad JSON"),
    ];
    for (body, expected, message) in cases {
        let (status, v) = h.json(Method::POST, GOAL, None, Some(body)).await;
        assert_eq!(status, expected, "{body}: {v}");
        let error = v["error"].as_str().unwrap();
        assert!(error.contains(message), "{body}: {error}");
    }
    // The limit follows the caution in force: at caution 0.5 (q_danger 5 kW/m²) the same cell is fine.
    let mut relaxed = fires_message(STAMP_NS + 1, vec![observed_fire(3)]);
    relaxed.caution = 0.5;
    relaxed.q_danger_w_m2 = 5000.0;
    h.robot.fires.put(&relaxed).await.unwrap();
    common::eventually("the new caution", || async {
        let (_, s) = h.get("/api/v1/robots/spot1/state", None).await;
        (s["fires"]["caution"] == 0.5).then_some(())
    })
    .await;
    let (status, _) = h
        .json(
            Method::POST,
            GOAL,
            None,
            Some(r#"{"x_m": 0.05, "y_m": 5.05}"#),
        )
        .await;
    assert_eq!(status, StatusCode::ACCEPTED);
    // Nothing refused went out: the one goal sent is the accepted one.
    let goal = recv(&mut h.robot.goals).await;
    assert_eq!((goal.x_m, goal.y_m), (0.05, 5.05));
    assert!(h.robot.goals.try_recv().is_none());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bodies_must_be_small_json() {
    let h = Harness::start(GatewayOptions {
        body_limit_bytes: 256,
        ..GatewayOptions::default()
    })
    .await;
    h.publish_state().await;
    let big = format!(r#"{{"x_m": 1, "y_m": 1, "pad": "{}"}}"#, "x".repeat(1000));
    let (status, v) = h.json(Method::POST, GOAL, None, Some(&big)).await;
    assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE, "{v}");
    // No content type.
    let (status, _, bytes) = {
        use http_body_util::BodyExt as _;
        use tower::ServiceExt as _;
        let req = axum::http::Request::post(GOAL)
            .body(axum::body::Body::from(r#"{"x_m": 1, "y_m": 1}"#))
            .unwrap();
        let r = h.gateway.router().oneshot(req).await.unwrap();
        let status = r.status();
        let headers = r.headers().clone();
        (
            status,
            headers,
            r.into_body().collect().await.unwrap().to_bytes(),
        )
    };
    assert_eq!(status, StatusCode::UNSUPPORTED_MEDIA_TYPE);
    let v: Value = serde_json::from_slice(&bytes).unwrap();
    assert!(
        v["error"].as_str().unwrap().contains("application/json"),
        "{v}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancel_needs_an_active_goal() {
    let mut h = Harness::start(GatewayOptions::default()).await;
    h.publish_state().await;
    let (status, v) = h.json(Method::DELETE, GOAL, None, None).await;
    assert_eq!(status, StatusCode::CONFLICT);
    assert!(v["error"].as_str().unwrap().contains("no goal"), "{v}");

    let (_, v) = h
        .json(Method::POST, GOAL, None, Some(r#"{"x_m": 5, "y_m": 1.6}"#))
        .await;
    let goal_id = v["goal_id"].as_str().unwrap().to_owned();
    let _ = recv(&mut h.robot.goals).await;
    let (status, v) = h.json(Method::DELETE, GOAL, None, None).await;
    assert_eq!(status, StatusCode::ACCEPTED, "{v}");
    assert_eq!(v["goal_id"], goal_id.as_str());
    let stop = recv(&mut h.robot.stops).await;
    assert_eq!(stop.goal_id, goal_id, "a cancel names its goal");
    assert!(!stop.is_stop());

    // Once the planner says it has ended, there is nothing to cancel.
    h.robot
        .status
        .put(&status_message(STAMP_NS + 5, &goal_id, PlanState::Reached))
        .await
        .unwrap();
    common::eventually("the status", || async {
        let (_, s) = h.get("/api/v1/robots/spot1/state", None).await;
        (s["status"]["state"] == "reached").then_some(())
    })
    .await;
    let (status, v) = h.json(Method::DELETE, GOAL, None, None).await;
    assert_eq!(status, StatusCode::CONFLICT);
    assert!(
        v["error"]
            .as_str()
            .unwrap()
            .contains("already ended (reached)"),
        "{v}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stop_goes_out_without_a_goal() {
    let mut h = Harness::start(secured()).await;
    let (status, v) = h
        .json(
            Method::POST,
            "/api/v1/robots/spot1/stop",
            Some(OPERATOR),
            None,
        )
        .await;
    assert_eq!(status, StatusCode::ACCEPTED, "{v}");
    let stop = recv(&mut h.robot.stops).await;
    assert!(stop.is_stop());
    assert!(stop.reason.contains("olga"), "{}", stop.reason);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn config_changes_only_what_is_given() {
    let mut h = Harness::start(GatewayOptions::default()).await;
    let uri = "/api/v1/robots/spot1/config";
    let (status, v) = h
        .json(Method::PUT, uri, None, Some(r#"{"caution": 3}"#))
        .await;
    assert_eq!(status, StatusCode::CONFLICT, "no config seen yet: {v}");
    h.publish_state().await;

    let (status, v) = h
        .json(Method::PUT, uri, None, Some(r#"{"caution": 3}"#))
        .await;
    assert_eq!(status, StatusCode::OK, "{v}");
    assert_eq!(v["caution"], 3.0);
    assert_eq!(v["beta"], 10.0);
    assert_eq!(v["h_robot_m"], 0.42, "kept from the config in force");
    assert!((v["q_danger_w_m2"].as_f64().unwrap() - 2500.0 / 3.0).abs() < 1e-9);
    let sent = sent_by_the_gateway(&mut h.robot.configs).await;
    assert_eq!(
        (sent.caution, sent.beta, sent.h_robot_m, sent.robot_radius_m),
        (3.0, 10.0, 0.42, 0.0)
    );

    let (status, v) = h
        .json(
            Method::PUT,
            uri,
            None,
            Some(r#"{"beta": 2.5, "robot_radius_m": 0.3}"#),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{v}");
    let sent = sent_by_the_gateway(&mut h.robot.configs).await;
    assert_eq!(
        (sent.caution, sent.beta, sent.robot_radius_m),
        (3.0, 2.5, 0.3)
    );

    for (body, message) in [
        (r#"{"caution": -1}"#, "caution = -1 is out of range"),
        (
            r#"{"robot_radius_m": 50}"#,
            "robot_radius_m = 50 m is out of range",
        ),
        (r#"{"beta": 1e7}"#, "beta"),
        (r#"{"h_robot_m": 1}"#, "h_robot_m"),
    ] {
        let (status, v) = h.json(Method::PUT, uri, None, Some(body)).await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}: {v}");
        assert!(
            v["error"].as_str().unwrap().contains(message),
            "{body}: {v}"
        );
    }
    let own = config_message(STAMP_NS);
    while let Some(config) = h.robot.configs.try_recv() {
        assert_eq!(config, own, "nothing refused went out");
    }
}

/// The next config on `configs` that the robot did not put itself. The robot's session hears
/// its own config (`config_message`), once for each round of `publish_state`: on a loaded
/// machine it takes more than one, and a config of a later round may come after the gateway's.
async fn sent_by_the_gateway(configs: &mut Subscriber<FieldConfig>) -> FieldConfig {
    let own = config_message(STAMP_NS);
    loop {
        let config = recv(configs).await;
        if config != own {
            return config;
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_operator_fire_gets_the_id_the_field_service_gives_it() {
    let mut h = Harness::start(GatewayOptions {
        fire_confirm_timeout: Duration::from_millis(300),
        ..GatewayOptions::default()
    })
    .await;
    h.publish_state().await;
    let uri = "/api/v1/robots/spot1/fires";
    // Nobody answers: sent, but without an id.
    let (status, v) = h
        .json(
            Method::POST,
            uri,
            None,
            Some(r#"{"x_m": 3, "y_m": 4, "power_w": 50000}"#),
        )
        .await;
    assert_eq!(status, StatusCode::ACCEPTED, "{v}");
    assert_eq!(v["fire_id"], Value::Null);
    let sent = recv(&mut h.robot.operator_fires).await;
    assert_eq!(
        sent.action,
        OperatorFireAction::Add {
            fire_id: None,
            x_m: 3.0,
            y_m: 4.0,
            power_w: 50_000.0
        }
    );

    // A field service that answers with the fire in its map.
    let fires = h.robot.fires.clone();
    let mut requests = h
        .robot
        .bus
        .subscribe(firefield_proto::keys::topic::OPERATOR_FIRES, 4)
        .await
        .unwrap();
    let field = tokio::spawn(async move {
        let m = recv(&mut requests).await;
        let OperatorFireAction::Add {
            x_m, y_m, power_w, ..
        } = m.action
        else {
            panic!("expected an add");
        };
        let operator = Fire {
            id: 7,
            x_m,
            y_m,
            radius_m: 0.3,
            power_w,
            source: FireSource::Operator,
            last_seen_ns: STAMP_NS,
        };
        fires
            .put(&fires_message(
                STAMP_NS + 2,
                vec![observed_fire(3), operator],
            ))
            .await
            .unwrap();
    });
    let (status, v) = h
        .json(
            Method::POST,
            uri,
            None,
            Some(r#"{"x_m": -2, "y_m": 6, "power_w": 20000}"#),
        )
        .await;
    assert_eq!(status, StatusCode::ACCEPTED, "{v}");
    assert_eq!(v["fire_id"], 7);
    field.await.unwrap();

    for (body, status, message) in [
        (
            r#"{"x_m": 1, "y_m": 1, "power_w": 0}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "power_w = 0 W is out of range",
        ),
        (
            r#"{"x_m": 1, "y_m": 1, "power_w": -5}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "out of range",
        ),
        (
            r#"{"x_m": 1, "y_m": 1, "power_w": 1e12}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "out of range",
        ),
        (
            r#"{"x_m": 1, "y_m": 1}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "power_w",
        ),
    ] {
        let (s, v) = h.json(Method::POST, uri, None, Some(body)).await;
        assert_eq!(s, status, "{body}: {v}");
        assert!(
            v["error"].as_str().unwrap().contains(message),
            "{body}: {v}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clearing_a_fire_needs_a_known_fire_id() {
    let mut h = Harness::start(GatewayOptions::default()).await;
    h.publish_state().await;
    let (status, v) = h
        .json(Method::DELETE, "/api/v1/robots/spot1/fires/9", None, None)
        .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    assert!(
        v["error"]
            .as_str()
            .unwrap()
            .contains("no fire 9 (its fires: 3)"),
        "{v}"
    );
    let (status, _) = h
        .json(Method::DELETE, "/api/v1/robots/spot1/fires/x", None, None)
        .await;
    assert_eq!(status, StatusCode::BAD_REQUEST);
    let (status, v) = h
        .json(Method::DELETE, "/api/v1/robots/spot1/fires/3", None, None)
        .await;
    assert_eq!(status, StatusCode::ACCEPTED, "{v}");
    let sent = recv(&mut h.robot.operator_fires).await;
    assert_eq!(sent.action, OperatorFireAction::Clear { fire_id: 3 });
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_requests_time_out_with_a_json_error() {
    // The fire confirmation waits longer than the request may take.
    let h = Harness::start(GatewayOptions {
        request_timeout: Duration::from_millis(100),
        fire_confirm_timeout: Duration::from_secs(5),
        ..GatewayOptions::default()
    })
    .await;
    h.publish_state().await;
    let (status, v) = h
        .json(
            Method::POST,
            "/api/v1/robots/spot1/fires",
            None,
            Some(r#"{"x_m": 1, "y_m": 1, "power_w": 1000}"#),
        )
        .await;
    assert_eq!(status, StatusCode::REQUEST_TIMEOUT, "{v}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_routes_and_methods_are_json_errors() {
    let h = Harness::start(GatewayOptions::default()).await;
    let (status, v) = h.get("/api/v2/robots", None).await;
    assert_eq!(status, StatusCode::NOT_FOUND, "{v}");
    let (status, v) = h.json(Method::PATCH, GOAL, None, None).await;
    assert_eq!(status, StatusCode::METHOD_NOT_ALLOWED, "{v}");
    let (status, v) = h.get("/api/v1/robots/spot1/stream", None).await;
    assert!(
        status.is_client_error(),
        "a plain GET of the stream: {status} {v}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_openapi_file_lists_exactly_the_routes() {
    let h = Harness::start(secured()).await;
    let (status, v) = h.get("/api/v1/openapi.json", None).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(v["openapi"], "3.1.0");
    let documented: BTreeSet<(String, String)> = v["paths"]
        .as_object()
        .unwrap()
        .iter()
        .flat_map(|(path, ops)| {
            ops.as_object()
                .unwrap()
                .keys()
                .map(|m| (m.to_uppercase(), path.clone()))
                .collect::<Vec<_>>()
        })
        .collect();
    let served: BTreeSet<(String, String)> = ROUTES
        .iter()
        .map(|(m, p)| ((*m).to_owned(), (*p).to_owned()))
        .collect();
    assert_eq!(documented, served);
    // Every listed route is served (a concrete id in place of each parameter).
    for (method, path) in ROUTES {
        let uri = path.replace("{id}", "spot1").replace("{fire_id}", "1");
        let method = Method::from_bytes(method.as_bytes()).unwrap();
        let (status, _, _) = h.request(method.clone(), &uri, Some(OPERATOR), None).await;
        assert!(
            status != StatusCode::NOT_FOUND || uri.contains("fires/1") || uri.contains("map.png"),
            "{method} {uri}: {status}"
        );
        assert_ne!(status, StatusCode::METHOD_NOT_ALLOWED, "{method} {uri}");
    }
    // Every $ref resolves.
    let text = v.to_string();
    for piece in text.split("\"$ref\":\"#/").skip(1) {
        let pointer = format!("/{}", piece.split('"').next().unwrap());
        assert!(v.pointer(&pointer).is_some(), "dangling $ref {pointer}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_console_is_served_without_a_token_and_locked_down() {
    let h = Harness::start(secured()).await;
    for (uri, kind) in [
        ("/", "text/html"),
        ("/console.js", "text/javascript"),
        ("/console.css", "text/css"),
    ] {
        let (status, headers, body) = h.request(Method::GET, uri, None, None).await;
        assert_eq!(status, StatusCode::OK, "{uri}");
        assert!(
            headers["content-type"].to_str().unwrap().starts_with(kind),
            "{uri}"
        );
        let csp = headers["content-security-policy"].to_str().unwrap();
        assert!(csp.contains("default-src 'self'"), "{csp}");
        assert_eq!(headers["x-content-type-options"], "nosniff");
        assert!(!body.is_empty());
    }
    let (_, _, html) = h.request(Method::GET, "/", None, None).await;
    let html = String::from_utf8(html).unwrap();
    assert!(
        html.contains("/console.js") && html.contains("id=\"map\""),
        "{html}"
    );
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "no external assets"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_open_gateway_refuses_a_public_address() {
    let e = firefield_gateway::check_bind("0.0.0.0:8080".parse().unwrap(), false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("loopback only") && e.contains("--tokens"), "{e}");
    assert!(firefield_gateway::check_bind("127.0.0.1:8080".parse().unwrap(), false).is_ok());
    assert!(firefield_gateway::check_bind("[::1]:8080".parse().unwrap(), false).is_ok());
    assert!(firefield_gateway::check_bind("0.0.0.0:8080".parse().unwrap(), true).is_ok());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_path_that_does_not_decode_is_a_json_error() {
    // Found by tests/fuzz.rs: axum's own rejection was plain text.
    let h = Harness::start(secured()).await;
    for uri in [
        "/api/v1/robots/spot1/fires/%f8",
        "/api/v1/robots/%ff/state",
        "/api/v1/robots/%c3%28/goal",
    ] {
        let method = if uri.ends_with("state") {
            Method::GET
        } else {
            Method::DELETE
        };
        let (status, v) = h.json(method, uri, Some(OPERATOR), None).await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{uri}: {v}");
        assert!(v["error"].as_str().unwrap().contains("UTF-8"), "{uri}: {v}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_robots_own_reports_show_beside_the_planners_status() {
    let h = Harness::start(GatewayOptions::default()).await;
    let (_, s) = h.get("/api/v1/robots/spot1/state", None).await;
    assert_eq!(s["robot_status"], Value::Null, "{s}");
    let own = h
        .robot
        .bus
        .publisher(topic::ROBOT_STATUS, true)
        .await
        .unwrap();
    h.robot
        .status
        .put(&status_message(STAMP_NS, "g1", PlanState::Following))
        .await
        .unwrap();
    own.put(&status_message(STAMP_NS + 7, "g1", PlanState::LinkLost))
        .await
        .unwrap();
    let s = common::eventually("both statuses", || async {
        let (_, s) = h.get("/api/v1/robots/spot1/state", None).await;
        (s["robot_status"]["state"] == "link_lost" && s["status"]["state"] == "following")
            .then_some(s)
    })
    .await;
    assert_eq!(s["robot_status"]["goal_id"], "g1");
    assert_eq!(s["robot_status"]["stamp_ns"], STAMP_NS + 7);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_fleet_lists_every_robot_with_its_pose_and_the_fleets_fires() {
    let h = Harness::start(secured()).await;
    let (status, _) = h.get("/api/v1/fleet", None).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    // Before anything is published: the robot known by its services, no fleet map yet.
    let (status, v) = h.get("/api/v1/fleet", Some(VIEWER)).await;
    assert_eq!(status, StatusCode::OK, "{v}");
    assert_eq!(v["robots"][0]["robot_id"], "spot1", "{v}");
    assert_eq!(v["robots"][0]["pose"], Value::Null, "{v}");
    assert_eq!(v["robots"][0]["services"]["field"], true, "{v}");
    assert_eq!(
        (&v["fires"], &v["fires_stamp_ns"]),
        (&json!([]), &Value::Null)
    );

    // Two robots on one edge: spot1 with a goal it follows, spot2 only where it stands.
    let spot2 = h.robot.bus.with_robot(common::spot2());
    let spot2_pose = spot2.publisher(topic::POSE, true).await.unwrap();
    let goals = h.robot.bus.publisher(topic::GOAL, false).await.unwrap();
    let fleet_fires = common::fleet_publisher(&h.robot.bus).await;
    // A put on a publisher declared a moment ago goes nowhere until the session knows the
    // gateway subscribes: wait for that, as a real publisher that needs it does.
    tokio::time::timeout(Duration::from_secs(10), async {
        spot2_pose.wait_for_subscribers().await.unwrap();
        goals.wait_for_subscribers().await.unwrap();
        fleet_fires.wait_for_subscribers().await.unwrap();
    })
    .await
    .expect("the gateway subscribes within 10 s");
    h.robot
        .pose
        .put(&common::pose_of(&common::spot(), STAMP_NS, -5.0, 1.0, 0.5))
        .await
        .unwrap();
    spot2_pose
        .put(&common::pose_of(&common::spot2(), STAMP_NS, 3.0, -2.0, 1.5))
        .await
        .unwrap();
    let header = Header::map(STAMP_NS, &common::spot());
    goals
        .put(&Goal {
            stamp_ns: header.stamp_ns,
            frame_id: header.frame_id,
            robot_id: header.robot_id,
            goal_id: "g1".into(),
            x_m: 5.0,
            y_m: 1.6,
        })
        .await
        .unwrap();
    h.robot
        .status
        .put(&status_message(STAMP_NS, "g1", PlanState::Following))
        .await
        .unwrap();
    let map = common::fleet_map(STAMP_NS + 9);
    fleet_fires.put(&map).await.unwrap();

    let v = common::eventually("both robots and the fleet's fire", || async {
        let (_, v) = h.get("/api/v1/fleet", Some(VIEWER)).await;
        let robots = v["robots"].as_array()?;
        let complete = robots.len() == 2
            && robots.iter().all(|r| !r["pose"].is_null())
            && !robots[0]["goal"].is_null()
            && !robots[0]["state"].is_null()
            && !v["fires"].as_array()?.is_empty();
        complete.then_some(v)
    })
    .await;
    let robots = v["robots"].as_array().unwrap();
    assert_eq!(
        (&robots[0]["robot_id"], &robots[1]["robot_id"]),
        (&json!("spot1"), &json!("spot2")),
        "in robot id order: {v}"
    );
    assert_eq!(
        robots[0]["pose"],
        json!({"x_m": -5.0, "y_m": 1.0, "yaw_rad": 0.5})
    );
    assert_eq!(
        robots[0]["goal"],
        json!({"goal_id": "g1", "x_m": 5.0, "y_m": 1.6})
    );
    assert_eq!(robots[0]["state"], "following");
    assert!(robots[0]["age_s"].as_f64().unwrap() >= 0.0, "{v}");
    assert_eq!(
        robots[1]["pose"],
        json!({"x_m": 3.0, "y_m": -2.0, "yaw_rad": 1.5})
    );
    assert_eq!(
        (&robots[1]["goal"], &robots[1]["state"]),
        (&Value::Null, &Value::Null)
    );
    assert!(robots[1]["services"].is_object(), "{v}");
    // The fires with exactly the fields of the fleet map's fires.
    assert_eq!(v["fires"], serde_json::to_value(&map.fires).unwrap());
    assert_eq!(v["fires"][0]["seen_by"], json!(["spot1", "spot2"]));
    assert_eq!(v["fires_stamp_ns"], STAMP_NS + 9);
    // The robots' own routes are unchanged by the fleet.
    let (_, robots) = h.get("/api/v1/robots", Some(VIEWER)).await;
    assert_eq!(robots["robots"][1]["robot_id"], "spot2", "{robots}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gateway_started_after_the_fleet_map_was_put_still_has_it() {
    use tower::ServiceExt as _;
    // The edge's fleet service put its map before any gateway ran.
    let edge = Bus::open(&BusConfig::loopback_test(common::spot()))
        .await
        .unwrap();
    let fleet_fires = common::fleet_publisher(&edge).await;
    let map = common::fleet_map(STAMP_NS + 1);
    tokio::time::timeout(common::WAIT, fleet_fires.put(&map))
        .await
        .unwrap()
        .unwrap();
    let bus = Bus::open(&BusConfig {
        listen: Vec::new(),
        connect: edge.locators().await,
        ..BusConfig::loopback_test(common::spot())
    })
    .await
    .unwrap();
    let edge_zid = edge.session().zid();
    common::eventually("the gateway's session to reach the edge", || async {
        let peers: Vec<_> = bus.session().info().peers_zid().await.collect();
        peers.contains(&edge_zid).then_some(())
    })
    .await;
    let gateway = tokio::time::timeout(
        common::WAIT,
        Gateway::start(
            bus,
            Arc::new(SimClock::new(STAMP_NS)),
            GatewayOptions::default(),
        ),
    )
    .await
    .unwrap()
    .unwrap();
    // Nothing is put again: the map comes from the publisher's latched value.
    let v = common::eventually("the latched fleet map", || async {
        let req = axum::http::Request::get("/api/v1/fleet")
            .body(axum::body::Body::empty())
            .unwrap();
        let response = gateway.router().oneshot(req).await.unwrap();
        assert_eq!(response.status(), StatusCode::OK);
        let bytes = response.into_body().collect().await.unwrap().to_bytes();
        let v: Value = serde_json::from_slice(&bytes).unwrap();
        (!v["fires_stamp_ns"].is_null()).then_some(v)
    })
    .await;
    assert_eq!(v["fires_stamp_ns"], STAMP_NS + 1);
    assert_eq!(v["fires"], serde_json::to_value(&map.fires).unwrap());
}
