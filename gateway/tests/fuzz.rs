//! Bounded fuzzing of the gateway's JSON API in CI: generated bodies — random JSON built from
//! the API's own field names and hostile values, damaged JSON, and raw bytes — sent to every
//! command route. Each answer must be JSON with a status the API documents (never a 500),
//! errors must say why, and the gateway must stay healthy. The inputs come from a fixed seed
//! (reproducible); `FIREFIELD_FUZZ_CASES` raises their number for a longer run.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::time::Duration;

use axum::http::{Method, StatusCode};
use common::{Harness, OPERATOR};
use firefield_gateway::GatewayOptions;
use proptest::prelude::*;
use proptest::strategy::ValueTree as _;
use proptest::test_runner::TestRunner;
use serde_json::Value;

/// The API's field names (so generated objects often look almost right), and a few others.
fn key() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("x_m".to_owned()),
        Just("y_m".to_owned()),
        Just("power_w".to_owned()),
        Just("caution".to_owned()),
        Just("beta".to_owned()),
        Just("robot_radius_m".to_owned()),
        Just("fire_id".to_owned()),
        Just("goal_id".to_owned()),
        "[a-z_]{1,10}",
    ]
}

fn leaf() -> impl Strategy<Value = Value> {
    prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::Bool),
        any::<i64>().prop_map(Value::from),
        any::<u64>().prop_map(Value::from),
        any::<f64>().prop_map(Value::from),
        (-50.0..50.0_f64).prop_map(Value::from),
        Just(Value::from(f64::MAX)),
        Just(Value::from(-0.0)),
        ".{0,16}".prop_map(Value::String),
    ]
}

fn value() -> impl Strategy<Value = Value> {
    leaf().prop_recursive(3, 24, 6, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..4).prop_map(Value::Array),
            prop::collection::btree_map(key(), inner, 0..6)
                .prop_map(|m| Value::Object(m.into_iter().collect())),
        ]
    })
}

/// A body: JSON, JSON cut or corrupted, numbers JSON cannot hold in an f64, or bytes.
fn body() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => value().prop_map(|v| v.to_string()),
        1 => (value(), any::<prop::sample::Index>()).prop_map(|(v, at)| {
            let text = v.to_string();
            let cut = at.index(text.len() + 1);
            text.chars().take(cut).collect()
        }),
        1 => (key(), "-?[0-9]{1,3}e[0-9]{3,4}")
            .prop_map(|(k, n)| format!(r#"{{"{k}": {n}, "y_m": 1}}"#)),
        1 => prop::collection::vec(any::<u8>(), 0..64)
            .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
    ]
}

/// Where the bodies go.
fn route() -> impl Strategy<Value = (Method, String)> {
    prop_oneof![
        Just((Method::POST, "/api/v1/robots/spot1/goal".to_owned())),
        Just((Method::PUT, "/api/v1/robots/spot1/config".to_owned())),
        Just((Method::POST, "/api/v1/robots/spot1/fires".to_owned())),
        Just((Method::POST, "/api/v1/robots/spot1/stop".to_owned())),
        Just((Method::DELETE, "/api/v1/robots/spot1/goal".to_owned())),
        "[A-Za-z0-9%._~-]{0,12}"
            .prop_map(|id| (Method::DELETE, format!("/api/v1/robots/spot1/fires/{id}"))),
        "[A-Za-z0-9%._~-]{0,12}".prop_map(|r| (Method::POST, format!("/api/v1/robots/{r}/goal"))),
    ]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn generated_bodies_get_documented_json_answers_and_never_a_crash() {
    let h = Harness::start(GatewayOptions {
        // A valid fire waits this long for the field service (absent here) to name it.
        fire_confirm_timeout: Duration::from_millis(20),
        tokens: Some(common::tokens()),
        ..GatewayOptions::default()
    })
    .await;
    h.publish_state().await;
    let cases: usize = std::env::var("FIREFIELD_FUZZ_CASES")
        .ok()
        .and_then(|n| n.parse().ok())
        .unwrap_or(400);
    let mut runner = TestRunner::deterministic();
    let strategy = (route(), body());
    let documented = [
        StatusCode::OK,
        StatusCode::ACCEPTED,
        StatusCode::BAD_REQUEST,
        StatusCode::NOT_FOUND,
        StatusCode::METHOD_NOT_ALLOWED,
        StatusCode::CONFLICT,
        StatusCode::PAYLOAD_TOO_LARGE,
        StatusCode::UNSUPPORTED_MEDIA_TYPE,
        StatusCode::UNPROCESSABLE_ENTITY,
        StatusCode::GATEWAY_TIMEOUT,
    ];
    let mut seen = std::collections::BTreeMap::new();
    for _ in 0..cases {
        let ((method, uri), body) = strategy.new_tree(&mut runner).unwrap().current();
        // `json` asserts a JSON answer, and an `error` string on every failure.
        let (status, v) = tokio::time::timeout(
            Duration::from_secs(10),
            h.json(method.clone(), &uri, Some(OPERATOR), Some(&body)),
        )
        .await
        .unwrap_or_else(|_| panic!("{method} {uri} {body:?}: no answer in 10 s"));
        assert!(
            documented.contains(&status),
            "{method} {uri} {body:?}: {status} {v}"
        );
        *seen.entry(status.as_u16()).or_insert(0_u32) += 1;
    }
    // The generator reaches both the refusals and the accepted commands.
    assert!(
        seen.contains_key(&422) && seen.contains_key(&400),
        "{seen:?}"
    );
    assert!(seen.contains_key(&202), "{seen:?}");
    let (status, health) = h.get("/healthz", None).await;
    assert_eq!(status, StatusCode::OK, "{health}");
    eprintln!("answers by status over {cases} cases: {seen:?}");
}
