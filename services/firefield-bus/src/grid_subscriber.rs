//! A subscriber of a grid topic that assembles the full grid from the full grids on its key
//! and the windowed updates on its `_update` key (see [`firefield_proto::updates`]).

use std::collections::{BTreeMap, VecDeque};
use std::fmt;
use std::time::{Duration, Instant};

use firefield_proto::keys::{self, Topic, Typed};
use firefield_proto::msg::{Grid, GridUpdate};
use firefield_proto::updates::{AssembleError, GridAssembler};

use futures_util::FutureExt;
use zenoh::sample::Sample;

use crate::bus::{Bus, Subscriber};
use crate::error::BusError;
use crate::limiter::WarnLimiter;

/// Updates held at most: a burst beyond this drops the oldest, and the grid is behind until it
/// is resynchronised (see [`GridSubscriber`]).
const UPDATE_CAPACITY: usize = 16;

/// A grid behind is resynchronised at most this often (per subscriber): the updates that keep
/// arriving on the old base do not each send a query.
pub const RESYNC_MIN_INTERVAL: Duration = Duration::from_millis(500);

/// How long an update that came before its base waits for it before the grid is
/// resynchronised. Full grids are bulk, sent at a lower priority than updates
/// ([`Topic::bulk`]): an update sent right after a full grid may overtake it on the way.
pub const RESYNC_GRACE: Duration = Duration::from_millis(250);

/// Updates that came before their base held at most per robot, the oldest dropped first.
const PENDING_CAPACITY: usize = 8;

/// A robot whose grid is behind an update that came.
#[derive(Debug)]
struct Behind {
    robot: String,
    /// The newest update refused: the grid is behind until it holds this stamp.
    stamp_ns: u64,
    /// When the first update was refused.
    since: Instant,
}

/// Full grids of one grid topic and their windowed updates, assembled per robot.
///
/// [`GridSubscriber::recv`] returns the current full grid each time it changes: a full grid
/// as it came (a republish of the grid held too), or the grid an update gave. The publisher's
/// heartbeat of the grid held is not returned: it only tells that the grid is current
/// ([`GridSubscriber::heard_at`]). An update that does not apply (its base is not the
/// grid held: its base is still on the way, an update was missed, or none is held yet) is
/// counted ([`GridSubscriber::refused`]) and held, to apply as soon as its base comes. If the
/// grid has not caught up with it after [`RESYNC_GRACE`], the robot's grid is resynchronised:
/// [`GridSubscriber::recv`] asks the grid's key for its current full grid (the late joiner's
/// answer, a Zenoh `get`), at most every [`RESYNC_MIN_INTERVAL`], and returns it if it is newer
/// than the grid held ([`GridSubscriber::resyncs`]). Until then, or if nobody answers, the grid
/// stays as it was until the next full grid (the field service's periodic republish). A
/// heartbeat on a grid newer than the one held is refused the same way, and so resynchronises
/// a subscriber that missed the last update. A full grid a resync returned is not returned
/// again when its own put arrives.
pub struct GridSubscriber {
    topic: Topic,
    full: Subscriber<Grid>,
    updates: Subscriber<GridUpdate>,
    /// For the resynchronising queries.
    bus: Bus,
    /// The robot whose grid is behind, to resynchronise.
    behind: Option<Behind>,
    last_resync: Option<Instant>,
    /// The resynchronising query under way (a task of its own, so that a `recv` dropped in a
    /// `select!` does not abandon it), and the robot it asks for.
    resync: Option<(String, tokio::task::JoinHandle<Vec<Sample>>)>,
    /// The (robot, stamp) of the grids resyncs returned, so that their own puts, arriving
    /// after, are not returned again (one per robot, the latest).
    resynced: BTreeMap<String, u64>,
    resyncs: u64,
    /// Per robot (a fleet subscription sees several).
    assemblers: BTreeMap<String, GridAssembler>,
    /// Per robot, the updates that came before their base, oldest first.
    pending: BTreeMap<String, VecDeque<GridUpdate>>,
    refused: u64,
    stale: u64,
    /// Per robot, when its publisher last confirmed the grid held.
    heard: BTreeMap<String, Instant>,
    warnings: WarnLimiter,
}

impl fmt::Debug for GridSubscriber {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("GridSubscriber")
            .field("topic", &self.topic)
            .field("robots", &self.assemblers.len())
            .field("refused", &self.refused)
            .finish_non_exhaustive()
    }
}

impl Bus {
    /// A [`GridSubscriber`] of `topic` (`field/occupancy` or `field/heat_flux`) for this
    /// bus's robot, holding at most `capacity` full grids. Another topic has no updates: it
    /// is subscribed alone.
    pub async fn subscribe_grid(
        &self,
        topic: Typed<Grid>,
        capacity: usize,
    ) -> Result<GridSubscriber, BusError> {
        let topic = topic.topic();
        let robot = self.robot_id();
        let update_key = topic.update_topic().unwrap_or(topic).key(robot);
        self.grid_subscriber(topic, topic.key(robot), update_key, capacity)
            .await
    }

    /// [`Bus::subscribe_grid`] for every robot (`firefield/*/{topic}` and its update key).
    pub async fn subscribe_grid_fleet(
        &self,
        topic: Typed<Grid>,
        capacity: usize,
    ) -> Result<GridSubscriber, BusError> {
        let topic = topic.topic();
        let update_key = topic.update_topic().unwrap_or(topic).fleet_key();
        self.grid_subscriber(topic, topic.fleet_key(), update_key, capacity)
            .await
    }

    async fn grid_subscriber(
        &self,
        topic: Topic,
        key: String,
        update_key: String,
        capacity: usize,
    ) -> Result<GridSubscriber, BusError> {
        // The updates first: one put while the full grid's history is fetched is not lost.
        let updates = self.subscribe_key(update_key, UPDATE_CAPACITY).await?;
        let full = self.subscribe_key(key, capacity).await?;
        Ok(GridSubscriber {
            topic,
            full,
            updates,
            bus: self.clone(),
            behind: None,
            last_resync: None,
            resync: None,
            resynced: BTreeMap::new(),
            resyncs: 0,
            assemblers: BTreeMap::new(),
            pending: BTreeMap::new(),
            refused: 0,
            stale: 0,
            heard: BTreeMap::new(),
            warnings: WarnLimiter::default(),
        })
    }
}

/// Sleeps until `at`, forever when `None`.
async fn sleep_until(at: Option<Instant>) {
    match at {
        Some(at) => tokio::time::sleep_until(tokio::time::Instant::from_std(at)).await,
        None => std::future::pending().await,
    }
}

/// The answers of the resync under way, when it has them (pending forever when none is under
/// way). Cancel-safe: the task runs on, and is polled again by the next call.
async fn resync_answers(
    resync: &mut Option<(String, tokio::task::JoinHandle<Vec<Sample>>)>,
) -> (String, Vec<Sample>) {
    let Some((_, task)) = resync.as_mut() else {
        return std::future::pending().await;
    };
    // A query task that panicked or was cancelled answered nothing.
    let samples = task.await.unwrap_or_default();
    let robot = resync.take().map(|(robot, _)| robot).unwrap_or_default();
    (robot, samples)
}

/// The answers of the resync under way if its task has finished.
fn finished_resync(
    resync: &mut Option<(String, tokio::task::JoinHandle<Vec<Sample>>)>,
) -> Option<(String, Vec<Sample>)> {
    if !resync.as_ref()?.1.is_finished() {
        return None;
    }
    let (robot, task) = resync.take()?;
    // Finished: the join completes at once.
    let samples = task.now_or_never().and_then(Result::ok).unwrap_or_default();
    Some((robot, samples))
}

/// What arrived first.
enum Next {
    Full(Grid),
    Update(GridUpdate),
    Resync((String, Vec<Sample>)),
}

impl GridSubscriber {
    /// The grid topic.
    #[must_use]
    pub fn topic(&self) -> Topic {
        self.topic
    }

    /// Updates that did not apply to the grid held when they came: each is held for its base
    /// (applied when it comes), and the grid is older than the field's until that base, a
    /// resync or the next full grid brings it up to date. (With several robots behind at
    /// once, each is resynchronised in turn, as its next update is refused.)
    #[must_use]
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// Updates dropped because the grid held is already as new as theirs (a full grid, such as
    /// the periodic republish, overtook them): nothing was lost.
    #[must_use]
    pub fn stale(&self) -> u64 {
        self.stale
    }

    /// Full grids that resyncs got and returned (grids newer than the one held, asked for after
    /// an update did not apply).
    #[must_use]
    pub fn resyncs(&self) -> u64 {
        self.resyncs
    }

    /// Invalid payloads dropped on either key.
    #[must_use]
    pub fn dropped(&self) -> u64 {
        self.full.dropped() + self.updates.dropped()
    }

    /// When the publisher last confirmed the grid held for `robot_id`: a full grid, an update
    /// that applied, or the publisher's heartbeat of the grid held (an update on the grid
    /// itself, see [`firefield_proto::updates::WindowEncoder::heartbeat`], which
    /// [`GridSubscriber::recv`] does not return: it changes nothing). A grid behind, whose
    /// updates and heartbeats are refused, is not heard until it is resynchronised.
    #[must_use]
    pub fn heard_at(&self, robot_id: &str) -> Option<Instant> {
        self.heard.get(robot_id).copied()
    }

    /// The current grid of `robot_id`, if any.
    #[must_use]
    pub fn grid(&self, robot_id: &str) -> Option<&Grid> {
        self.assemblers.get(robot_id).and_then(GridAssembler::grid)
    }

    /// The next full grid, received or assembled; `None` once the session is closed.
    ///
    /// Cancel-safe: a `recv` abandoned in a `select!` loses nothing.
    pub async fn recv(&mut self) -> Option<Grid> {
        loop {
            if let Some(grid) = self.apply_pending() {
                return Some(grid);
            }
            let resync_at = self.start_resync();
            // Full grids first: of a grid and the update on top of it, both waiting, the grid
            // goes first.
            let next = tokio::select! {
                biased;
                grid = self.full.recv() => Next::Full(grid?),
                update = self.updates.recv() => Next::Update(update?),
                answers = resync_answers(&mut self.resync) => Next::Resync(answers),
                () = sleep_until(resync_at) => continue,
            };
            let grid = match next {
                Next::Full(grid) => self.on_full_received(grid),
                Next::Update(update) => self.on_update(update),
                Next::Resync(answers) => self.on_resync(answers),
            };
            if grid.is_some() {
                return grid;
            }
        }
    }

    /// Starts the query of a robot whose grid is behind, if none is under way and the last one
    /// is [`RESYNC_MIN_INTERVAL`] old; when one is wanted but must wait, the instant it may go.
    fn start_resync(&mut self) -> Option<Instant> {
        if self.resync.is_some() {
            return None;
        }
        let behind = self.behind.as_ref()?;
        let caught_up = self
            .grid(&behind.robot)
            .is_some_and(|g| g.stamp_ns >= behind.stamp_ns);
        if caught_up {
            self.behind = None;
            return None;
        }
        let at = self
            .last_resync
            .map(|at| at + RESYNC_MIN_INTERVAL)
            .map_or(behind.since + RESYNC_GRACE, |at| {
                at.max(behind.since + RESYNC_GRACE)
            });
        if at > Instant::now() {
            return Some(at);
        }
        let robot = &behind.robot;
        // Outside a runtime (a `try_recv` from plain code) nothing is asked until a `recv`.
        let Ok(runtime) = tokio::runtime::Handle::try_current() else {
            return None;
        };
        let key = keys::key_of(robot, self.topic);
        let query =
            crate::bus::query_latest(self.bus.session().clone(), key, self.bus.history_timeout());
        self.resync = Some((robot.clone(), runtime.spawn(query)));
        self.behind = None;
        self.last_resync = Some(Instant::now());
        None
    }

    /// The answers of a resync query of `robot`: its newest full grid, if newer than the one
    /// held.
    fn on_resync(&mut self, (robot, samples): (String, Vec<Sample>)) -> Option<Grid> {
        let answers = self.full.accept_latest(&samples);
        let newest = answers
            .into_iter()
            .filter(|g| g.robot_id == robot)
            .max_by_key(|g| g.stamp_ns)?;
        let held = self.assemblers.get(&robot).and_then(GridAssembler::grid);
        if held.is_some_and(|h| h.stamp_ns >= newest.stamp_ns) {
            return None;
        }
        self.resyncs += 1;
        self.resynced.insert(robot, newest.stamp_ns);
        Some(self.on_full(newest))
    }

    /// A full grid as received: `None` for the put of a grid a resync already returned. That
    /// put is bulk, so an update on the resynced grid may overtake it: it is then older than
    /// the grid held, and returning it would take the grid back in time.
    fn on_full_received(&mut self, grid: Grid) -> Option<Grid> {
        if self.resynced.get(&grid.robot_id) == Some(&grid.stamp_ns) {
            self.resynced.remove(&grid.robot_id);
            let held = self.grid(&grid.robot_id).map(|h| h.stamp_ns);
            if held.is_some_and(|h| h >= grid.stamp_ns) {
                return None;
            }
        }
        Some(self.on_full(grid))
    }

    /// The next full grid if one is already there (received or assembled).
    pub fn try_recv(&mut self) -> Option<Grid> {
        if let Some(grid) = self.apply_pending() {
            return Some(grid);
        }
        self.start_resync();
        if let Some(answers) = finished_resync(&mut self.resync) {
            if let Some(grid) = self.on_resync(answers) {
                return Some(grid);
            }
        }
        while let Some(grid) = self.full.try_recv() {
            if let Some(grid) = self.on_full_received(grid) {
                return Some(grid);
            }
        }
        while let Some(update) = self.updates.try_recv() {
            if let Some(grid) = self.on_update(update) {
                return Some(grid);
            }
        }
        None
    }

    fn on_full(&mut self, grid: Grid) -> Grid {
        self.heard.insert(grid.robot_id.clone(), Instant::now());
        self.assemblers
            .entry(grid.robot_id.clone())
            .or_default()
            .apply_full(grid)
            .clone()
    }

    /// The grid `update` gives, if it applies. When it names another base and a full grid is
    /// already waiting (the two keys arrive through two channels, so the grid an update is on
    /// may still be in the other), that grid is returned and the update tried again next.
    fn on_update(&mut self, update: GridUpdate) -> Option<Grid> {
        let assembler = self.assemblers.entry(update.robot_id.clone()).or_default();
        let error = match assembler.apply_update(&update) {
            Ok(grid) => {
                self.heard.insert(update.robot_id.clone(), Instant::now());
                // A heartbeat (an update on its own state) confirms the grid, changing nothing.
                return (update.base_stamp_ns != update.stamp_ns).then(|| grid.clone());
            }
            Err(e) => e,
        };
        if let AssembleError::WrongBase {
            current_stamp_ns, ..
        } = error
        {
            if update.stamp_ns <= current_stamp_ns {
                self.stale += 1;
                return None;
            }
        }
        let robot = update.robot_id.clone();
        let (stamp_ns, now) = (update.stamp_ns, Instant::now());
        let awaits_base = matches!(
            error,
            AssembleError::NoBase | AssembleError::WrongBase { .. }
        );
        if awaits_base {
            // Held for its base, which may be on the way (or already waiting: then it goes
            // first, and the update applies on it next).
            let pending = self.pending.entry(robot.clone()).or_default();
            if pending.len() == PENDING_CAPACITY {
                pending.pop_front();
            }
            pending.push_back(update);
            if let Some(grid) = self.full.try_recv() {
                return Some(self.on_full(grid));
            }
        }
        self.refused += 1;
        match &mut self.behind {
            Some(b) if b.robot == robot => b.stamp_ns = b.stamp_ns.max(stamp_ns),
            _ => {
                self.behind = Some(Behind {
                    robot: robot.clone(),
                    stamp_ns,
                    since: now,
                });
            }
        }
        let key = keys::key_of(&robot, self.topic.update_topic().unwrap_or(self.topic));
        if let Some(suppressed) = self.warnings.admit(&key, now) {
            tracing::info!(
                key,
                refused = self.refused,
                suppressed,
                "grid update not applied (held for its base, or the full grid is asked for): {error}"
            );
        }
        None
    }

    /// The grid the first held update that now applies gives (its base came); held updates
    /// the grid is already as new as are dropped (counted as [`Self::stale`]).
    fn apply_pending(&mut self) -> Option<Grid> {
        let mut found = None;
        for (robot, pending) in &mut self.pending {
            let held = self.assemblers.get(robot).and_then(GridAssembler::grid);
            let Some(held) = held.map(|g| g.stamp_ns) else {
                continue;
            };
            while pending.front().is_some_and(|u| u.stamp_ns <= held) {
                pending.pop_front();
                self.stale += 1;
            }
            if let Some(i) = pending.iter().position(|u| u.base_stamp_ns == held) {
                found = pending.remove(i);
                break;
            }
        }
        self.pending.retain(|_, pending| !pending.is_empty());
        let update = found?;
        let assembler = self.assemblers.entry(update.robot_id.clone()).or_default();
        let grid = assembler.apply_update(&update).ok().cloned();
        if grid.is_some() {
            self.heard.insert(update.robot_id, Instant::now());
        }
        grid
    }
}
