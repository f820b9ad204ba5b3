//! Opening from a Zenoh JSON5 file, and the errors of bad files and endpoints.

use firefield_bus::{Bus, BusConfig, BusError};

use crate::common::{listener, spot, within};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_json5_file_opens() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("peer.json5");
    std::fs::write(
        &path,
        r#"{
  // A peer on loopback, discovering nobody.
  mode: "peer",
  listen: { endpoints: ["tcp/127.0.0.1:0"] },
  scouting: { multicast: { enabled: false } },
}"#,
    )
    .unwrap();
    let mut cfg = BusConfig::new(spot());
    cfg.zenoh_config = Some(path);
    let bus = within("open", Bus::open(&cfg)).await.unwrap();
    let locators = within("locators", bus.locators()).await;
    assert!(
        !locators.is_empty() && locators.iter().all(|l| l.starts_with("tcp/127.0.0.1:")),
        "{locators:?}"
    );
    within("close", bus.close()).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn missing_or_broken_files_give_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.json5");
    let mut cfg = BusConfig::new(spot());
    cfg.zenoh_config = Some(missing.clone());
    let e = within("open", Bus::open(&cfg)).await.unwrap_err();
    assert!(matches!(e, BusError::ConfigFile { .. }), "{e:?}");
    let e = e.to_string();
    assert!(
        e.starts_with(&format!("zenoh config {}: ", missing.display()))
            && e.contains("No such file"),
        "{e}"
    );

    let broken = dir.path().join("broken.json5");
    std::fs::write(&broken, "{ mode: \"peer\",\n  listen: { endpoints: [ }\n").unwrap();
    cfg.zenoh_config = Some(broken.clone());
    let e = within("open", Bus::open(&cfg))
        .await
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        format!(
            "zenoh config {}: line 2, column 26: expected array, boolean, null, number, \
             object, or string",
            broken.display()
        )
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_taken_port_names_the_endpoint() {
    let a = listener().await;
    let taken = within("locators", a.locators()).await.remove(0);
    let mut cfg = BusConfig::loopback_test(spot());
    cfg.listen = vec![taken.clone()];
    let e = within("open", Bus::open(&cfg)).await.unwrap_err();
    assert!(matches!(e, BusError::Open { .. }), "{e:?}");
    let e = e.to_string();
    assert!(
        e.starts_with(&format!(
            "cannot open the zenoh session (listen [{taken}], connect []): "
        )) && e.contains("Address already in use")
            && !e.contains(".rs:")
            && !e.contains('\n'),
        "{e}"
    );
}
