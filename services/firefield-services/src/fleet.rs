//! The fleet service (edge): every robot's fire map in, the fleet's map and each robot's view of
//! it out (docs/protocol.md, "Fleets"), so that a fire one robot sees protects the others.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use firefield_bus::{Bus, Clock, Publisher};
use firefield_nodes::fleet::FleetMap;
use firefield_nodes::posts::{Duty, Posts};
use firefield_proto::RobotId;
use firefield_proto::keys::{self, Service, topic};
use firefield_proto::msg::{Fires, FleetFires, Goal, PlanState};

use crate::{FieldOptions, PlannerOptions, ServiceError, Shutdown, ShutdownHandle, run_planner};

/// Which robots the fleet service merges.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Robots {
    /// Every robot whose field publishes `field/fires`.
    Every,
    /// Only these.
    Only(Vec<RobotId>),
}

impl Robots {
    fn takes(&self, robot: &str) -> bool {
        match self {
            Self::Every => true,
            Self::Only(ids) => ids.iter().any(|id| id.as_str() == robot),
        }
    }
}

/// A robot's view publisher (latched), once its field matches it or after [`NEW_VIEW_WAIT`]: a
/// put on a publisher declared a moment ago goes nowhere until the session knows who
/// subscribes. The robot's field subscribes when it starts, so this is a short wait; a field
/// that is not there gets its view as a late joiner.
async fn view_publisher(bus: &Bus, robot: &RobotId) -> Result<Publisher<FleetFires>, ServiceError> {
    let publisher = bus
        .with_robot(robot.clone())
        .publisher(topic::FLEET_FIRES, true)
        .await?;
    let _ = tokio::time::timeout(NEW_VIEW_WAIT, publisher.wait_for_subscribers()).await;
    Ok(publisher)
}

/// How long the fleet service waits for a new robot's field to match its view's publisher.
const NEW_VIEW_WAIT: std::time::Duration = std::time::Duration::from_secs(1);

/// The fleet service: subscribes `firefield/*/field/fires`, merges them ([`FleetMap`]) and
/// publishes `firefield/fleet/fires` and each robot's `field/fleet_fires` (both latched) when
/// they change. Runs on the edge, beside the robots' field services.
pub async fn run_fleet(bus: Bus, robots: Robots, shutdown: Shutdown) -> Result<(), ServiceError> {
    run_fleet_for(bus, robots, None, shutdown).await
}

/// [`run_fleet`]; with `served`, the views go only to the robots of that set (those this edge
/// serves), and to each as it joins the set.
async fn run_fleet_for(
    bus: Bus,
    robots: Robots,
    mut served: Option<tokio::sync::watch::Receiver<BTreeSet<RobotId>>>,
    mut shutdown: Shutdown,
) -> Result<(), ServiceError> {
    let mut fires = bus.subscribe_fleet(topic::FIRES, 64).await?;
    let all: Publisher<FleetFires> = bus.publisher_key(keys::fleet_fires(), true).await?;
    let mut views: BTreeMap<RobotId, Publisher<FleetFires>> = BTreeMap::new();
    let mut map = FleetMap::default();
    tracing::info!(?robots, "fleet service up");
    loop {
        let msg = tokio::select! {
            () = shutdown.wait() => break,
            m = fires.recv() => match m {
                Some(m) => m,
                None => break,
            },
            Some(now) = async {
                match served.as_mut() {
                    Some(rx) => rx.changed().await.ok().map(|()| rx.borrow_and_update().clone()),
                    None => std::future::pending().await,
                }
            } => {
                // Views for the robots served from now on; none for those let go.
                views.retain(|robot, _| now.contains(robot));
                for robot in now {
                    if let std::collections::btree_map::Entry::Vacant(slot) = views.entry(robot) {
                        let view = view_publisher(&bus, slot.key()).await?;
                        view.put(&map.view_for(slot.key())).await?;
                        slot.insert(view);
                    }
                }
                continue;
            }
        };
        if !robots.takes(&msg.robot_id) {
            continue;
        }
        let change = map.on_fires(&msg);
        let ours = |robot: &RobotId| served.as_ref().is_none_or(|rx| rx.borrow().contains(robot));
        if let Some(robot) = change.new_robot.as_ref().filter(|r| ours(r)) {
            if !views.contains_key(robot) {
                views.insert(robot.clone(), view_publisher(&bus, robot).await?);
            }
        }
        if change.map {
            let message = map.message();
            tracing::info!(fires = message.fires.len(), "fleet fire map changed");
            all.put(&message).await?;
            for (robot, view) in &views {
                view.put(&map.view_for(robot)).await?;
            }
        } else if let Some(robot) = &change.new_robot {
            if let Some(view) = views.get(robot) {
                view.put(&map.view_for(robot)).await?;
            }
        }
    }
    tracing::info!("fleet service stopped");
    Ok(())
}

/// What [`run_edge`] runs for each robot.
#[derive(Debug, Clone)]
pub struct EdgeOptions {
    /// The field service's start-up settings (one shared map frame: the same map for all).
    pub field: FieldOptions,
    pub planner: PlannerOptions,
    /// This command post's id among several (docs/protocol.md, "Several command posts"): of the
    /// edges that can serve a robot, the lowest id does. `None`: the session's Zenoh id.
    pub edge_id: Option<String>,
}

impl EdgeOptions {
    /// The edge of `scenario`'s map and field settings, keeping `state_dir` (the fire maps and
    /// goals across restarts) if given, with the default planner timing.
    pub fn for_scenario(
        scenario: &firefield_sim::Scenario,
        state_dir: Option<crate::persist::StateDir>,
        edge_id: Option<String>,
    ) -> Result<Self, ServiceError> {
        let setup = |e: firefield_sim::ScenarioError| ServiceError::Setup(e.to_string());
        Ok(Self {
            field: FieldOptions {
                spec: scenario.map.spec().map_err(setup)?,
                params: scenario.field.params().map_err(setup)?,
                state_dir: state_dir.clone(),
            },
            planner: PlannerOptions {
                state_dir,
                ..PlannerOptions::default()
            },
            edge_id,
        })
    }
}

/// The services that announce a robot: a robot is known once one of them is alive.
const ROBOT_SERVICES: [Service; 2] = [Service::Perception, Service::Sim];

/// What the edge heard of a robot, to take it over: its last goal still to reach and its last
/// fire map, whoever served it.
#[derive(Debug, Default)]
struct Heard {
    goals: BTreeMap<RobotId, Goal>,
    fires: BTreeMap<RobotId, Fires>,
}

impl Heard {
    fn on_goal(&mut self, goal: Goal) {
        if let Ok(robot) = RobotId::new(&goal.robot_id) {
            self.goals.insert(robot, goal);
        }
    }

    /// A plan status: the end of the goal (reached, no path, in hazard, cancelled, stopped)
    /// leaves nothing to take over.
    fn on_status(&mut self, s: &firefield_proto::msg::Status) {
        if matches!(
            s.state,
            PlanState::Reached
                | PlanState::NoPath
                | PlanState::GoalInHazard
                | PlanState::Cancelled
                | PlanState::Stopped
        ) {
            self.on_end(&s.robot_id, &s.goal_id);
        }
    }

    /// A stop, a cancel or the end of the goal: nothing to take over.
    fn on_end(&mut self, robot_id: &str, goal_id: &str) {
        if let Ok(robot) = RobotId::new(robot_id) {
            if self
                .goals
                .get(&robot)
                .is_some_and(|g| goal_id.is_empty() || g.goal_id == goal_id)
            {
                self.goals.remove(&robot);
            }
        }
    }
}

/// A robot this edge serves: its services' shutdown, its `serving` token, and the goal it
/// re-announced (latched, for its new planner), if any.
struct Served {
    stop: ShutdownHandle,
    _serving: zenoh::liveliness::LivelinessToken,
    _goal: Option<Publisher<Goal>>,
}

/// The edge of a fleet: a field and a planner service for each robot it serves, and the fleet
/// service, all on `bus`'s session. It claims each robot of `robots` (for [`Robots::Every`],
/// each robot whose perception or simulator announces itself, from the moment it does) with a
/// liveliness token `firefield/{robot}/claim/{edge_id}`; of the edges that claim a robot, the
/// lowest id serves it ([`Posts`]) and declares `firefield/{robot}/serving/{edge_id}`. When the
/// edge serving a robot dies, the next takes it over: its field starts from the robot's last
/// `field/fires`, and the robot's last goal still to reach is announced again for its planner.
/// Returns when `shutdown` fires and all have stopped, or with the first service's error.
pub async fn run_edge(
    bus: Bus,
    clock: Arc<dyn Clock>,
    robots: Robots,
    options: EdgeOptions,
    shutdown: Shutdown,
) -> Result<(), ServiceError> {
    let edge_id = options
        .edge_id
        .clone()
        .unwrap_or_else(|| bus.session().zid().to_string());
    RobotId::check(&edge_id).map_err(|e| ServiceError::Setup(format!("edge id: {e}")))?;
    let (served_tx, served_rx) = tokio::sync::watch::channel(BTreeSet::new());
    let mut tasks = tokio::task::JoinSet::new();
    tasks.spawn(run_fleet_for(
        bus.clone(),
        robots.clone(),
        Some(served_rx),
        shutdown.clone(),
    ));
    let mut ears = Ears::open(&bus, &robots).await?;
    let mut edge = Edge {
        posts: Posts::new(&edge_id),
        bus,
        clock,
        options,
        heard: Heard::default(),
        claimed: BTreeMap::new(),
        served: BTreeMap::new(),
        served_tx,
    };
    let mut known: Vec<RobotId> = match &robots {
        Robots::Only(ids) => ids.clone(),
        Robots::Every => Vec::new(),
    };
    tracing::info!(edge = %edge_id, ?robots, "edge up");
    let mut stopping = shutdown.clone();
    let mut result = Ok(());
    loop {
        for robot in known.drain(..) {
            edge.claim(robot, &mut tasks).await?;
        }
        tokio::select! {
            () = stopping.wait(), if result.is_ok() => break,
            Ok(sample) = ears.claims.recv_async() => edge.on_claim(&sample, &mut tasks).await?,
            sample = async {
                match ears.announced.as_ref() {
                    Some(s) => s.recv_async().await.ok(),
                    None => std::future::pending().await,
                }
            } => {
                if let Some(robot) = sample.as_ref().and_then(announced_robot) {
                    if robots.takes(robot.as_str()) {
                        known.push(robot);
                    }
                }
            }
            Some(g) = ears.goals.recv() => edge.heard.on_goal(g),
            Some(s) = ears.stops.recv() => edge.heard.on_end(&s.robot_id, &s.goal_id),
            Some(s) = ears.statuses.recv() => edge.heard.on_status(&s),
            Some(f) = ears.fires.recv() => {
                if let Ok(robot) = RobotId::new(&f.robot_id) {
                    edge.heard.fires.insert(robot, f);
                }
            }
            Some(joined) = tasks.join_next() => {
                let joined = joined.map_err(|e| ServiceError::Setup(format!("a service task failed: {e}")));
                if let Err(e) = joined.and_then(|r| r) {
                    tracing::error!(error = %e, "an edge service stopped");
                    result = Err(e);
                    break;
                }
            }
        }
    }
    for s in edge.served.values() {
        s.stop.stop();
    }
    if result.is_err() {
        tasks.abort_all();
    }
    while let Some(joined) = tasks.join_next().await {
        if let Ok(Err(e)) = joined {
            tracing::warn!(error = %e, "an edge service stopped with an error");
        }
    }
    result
}

type LivelinessSubscriber =
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

/// What the edge listens to besides its services: the command posts' claims, the robots
/// announcing themselves (for [`Robots::Every`]), and what it keeps to take a robot over.
struct Ears {
    claims: LivelinessSubscriber,
    announced: Option<LivelinessSubscriber>,
    goals: firefield_bus::Subscriber<Goal>,
    stops: firefield_bus::Subscriber<firefield_proto::msg::Stop>,
    statuses: firefield_bus::Subscriber<firefield_proto::msg::Status>,
    fires: firefield_bus::Subscriber<Fires>,
}

impl Ears {
    async fn open(bus: &Bus, robots: &Robots) -> Result<Self, ServiceError> {
        let liveliness = |key: String| {
            let session = bus.session().clone();
            async move {
                session
                    .liveliness()
                    .declare_subscriber(key.clone())
                    .history(true)
                    .await
                    .map_err(|e| ServiceError::Setup(format!("liveliness of {key}: {e}")))
            }
        };
        Ok(Self {
            claims: liveliness(keys::fleet_claims()).await?,
            announced: match robots {
                Robots::Only(_) => None,
                Robots::Every => Some(liveliness(keys::fleet_alive()).await?),
            },
            goals: bus.subscribe_fleet(topic::GOAL, 64).await?,
            stops: bus.subscribe_fleet(topic::STOP, 64).await?,
            statuses: bus.subscribe_fleet(topic::STATUS, 64).await?,
            fires: bus.subscribe_fleet(topic::FIRES, 64).await?,
        })
    }
}

/// The robot a liveliness sample announces: a robot's perception or simulator appearing.
fn announced_robot(sample: &zenoh::sample::Sample) -> Option<RobotId> {
    if sample.kind() != zenoh::sample::SampleKind::Put {
        return None;
    }
    let parsed = keys::parse(sample.key_expr().as_str())?;
    parsed
        .service()
        .is_some_and(|s| ROBOT_SERVICES.contains(&s))
        .then_some(parsed.robot_id)
}

/// One command post's state.
struct Edge {
    posts: Posts,
    bus: Bus,
    clock: Arc<dyn Clock>,
    options: EdgeOptions,
    heard: Heard,
    /// This edge's claim tokens.
    claimed: BTreeMap<RobotId, zenoh::liveliness::LivelinessToken>,
    served: BTreeMap<RobotId, Served>,
    /// The robots served, for the fleet service's views.
    served_tx: tokio::sync::watch::Sender<BTreeSet<RobotId>>,
}

impl Edge {
    /// Claims `robot` (once), and serves it if this edge is the first claim.
    async fn claim(
        &mut self,
        robot: RobotId,
        tasks: &mut ServiceTasks,
    ) -> Result<(), ServiceError> {
        if self.claimed.contains_key(&robot) {
            return Ok(());
        }
        let me = self.posts.me().to_owned();
        let token = token(&self.bus, "claim", keys::claim(&robot, &me)).await?;
        self.claimed.insert(robot.clone(), token);
        let duty = self.posts.on_claim(&robot, &me, true);
        self.act(duty, tasks).await
    }

    /// Another edge's claim appeared or vanished.
    async fn on_claim(
        &mut self,
        sample: &zenoh::sample::Sample,
        tasks: &mut ServiceTasks,
    ) -> Result<(), ServiceError> {
        let Some(parsed) = keys::parse(sample.key_expr().as_str()) else {
            return Ok(());
        };
        if parsed.group != keys::CLAIM_GROUP || parsed.name == self.posts.me() {
            return Ok(());
        }
        let alive = sample.kind() == zenoh::sample::SampleKind::Put;
        let duty = self.posts.on_claim(&parsed.robot_id, &parsed.name, alive);
        self.act(duty, tasks).await
    }

    async fn act(
        &mut self,
        duty: Option<Duty>,
        tasks: &mut ServiceTasks,
    ) -> Result<(), ServiceError> {
        let Some(duty) = duty else {
            return Ok(());
        };
        let ctx = Context {
            bus: &self.bus,
            clock: &self.clock,
            options: &self.options,
            heard: &self.heard,
            edge_id: self.posts.me(),
        };
        ctx.act(duty, &mut self.served, tasks).await?;
        // (Nobody listening: the fleet service has stopped, and so is this edge.)
        let _ = self.served_tx.send(self.served.keys().cloned().collect());
        Ok(())
    }
}

/// What acting on a duty needs.
struct Context<'a> {
    bus: &'a Bus,
    clock: &'a Arc<dyn Clock>,
    options: &'a EdgeOptions,
    heard: &'a Heard,
    edge_id: &'a str,
}

impl Context<'_> {
    /// Starts serving a robot (its field from its last fire map, its last goal announced again
    /// for its planner), or stops.
    async fn act(
        &self,
        duty: Duty,
        served: &mut BTreeMap<RobotId, Served>,
        tasks: &mut ServiceTasks,
    ) -> Result<(), ServiceError> {
        let robot = match duty {
            Duty::Release(robot) => {
                if let Some(s) = served.remove(&robot) {
                    tracing::info!(robot = %robot, "another edge serves the robot now");
                    s.stop.stop();
                }
                return Ok(());
            }
            Duty::Serve(robot) => robot,
        };
        let robot_bus = self.bus.with_robot(robot.clone());
        let token = token(self.bus, "serving", keys::serving(&robot, self.edge_id)).await?;
        // Latched before the planner starts: its start-up query finds it.
        let goal = match self.heard.goals.get(&robot) {
            Some(goal) => {
                let publisher = robot_bus.publisher(topic::GOAL, true).await?;
                publisher.put(goal).await?;
                tracing::info!(robot = %robot, goal = %goal.goal_id, "goal taken over");
                Some(publisher)
            }
            None => None,
        };
        let stop = ShutdownHandle::new();
        tracing::info!(robot = %robot, edge = %self.edge_id, "serving the robot: field and planner up");
        tasks.spawn(crate::edge::run_field_seeded(
            robot_bus.clone(),
            self.clock.clone(),
            self.options.field.clone(),
            self.heard.fires.get(&robot).cloned(),
            stop.subscribe(),
        ));
        tasks.spawn(run_planner(
            robot_bus,
            self.clock.clone(),
            self.options.planner.clone(),
            stop.subscribe(),
        ));
        served.insert(
            robot,
            Served {
                stop,
                _serving: token,
                _goal: goal,
            },
        );
        Ok(())
    }
}

type ServiceTasks = tokio::task::JoinSet<Result<(), ServiceError>>;

/// Declares the liveliness token `key` on `bus`: a command post's claim of a robot or its
/// serving token (`what` names it in the error).
async fn token(
    bus: &Bus,
    what: &str,
    key: Result<String, firefield_proto::ProtoError>,
) -> Result<zenoh::liveliness::LivelinessToken, ServiceError> {
    let key = key.map_err(|e| ServiceError::Setup(e.to_string()))?;
    bus.session()
        .liveliness()
        .declare_token(key.clone())
        .await
        .map_err(|e| ServiceError::Setup(format!("{what} {key}: {e}")))
}
