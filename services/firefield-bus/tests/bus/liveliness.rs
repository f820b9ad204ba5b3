//! Liveliness tokens appear to other sessions and vanish with the token or the session.

use firefield_proto::keys::{self, Service};

use crate::common::{eventually, liveliness_keys, pair, within};

async fn alive_keys(bus: &firefield_bus::Bus) -> Vec<String> {
    liveliness_keys(bus, &keys::fleet_alive()).await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tokens_appear_and_disappear() {
    let (a, b) = pair().await;
    let planner = within("token", a.alive(Service::Planner)).await.unwrap();
    assert_eq!(planner.key(), "firefield/spot1/alive/planner");
    eventually("the planner token appears", || async {
        alive_keys(&b)
            .await
            .contains(&"firefield/spot1/alive/planner".to_owned())
            .then_some(())
    })
    .await;

    drop(planner);
    eventually("the planner token disappears", || async {
        (!alive_keys(&b)
            .await
            .contains(&"firefield/spot1/alive/planner".to_owned()))
        .then_some(())
    })
    .await;

    // A token still held vanishes when its session closes.
    let field = within("token", a.alive(Service::Field)).await.unwrap();
    eventually("the field token appears", || async {
        (alive_keys(&b).await == ["firefield/spot1/alive/field"]).then_some(())
    })
    .await;
    within("close", a.close()).await;
    eventually("the field token disappears with its session", || async {
        alive_keys(&b).await.is_empty().then_some(())
    })
    .await;
    drop(field);
}
