//! A subscriber of a grid topic that assembles the full grid from the full grids on its key
//! and the windowed updates on its `_update` key (see [`firefield_proto::updates`]).

use std::collections::BTreeMap;
use std::fmt;
use std::time::Instant;

use firefield_proto::keys::{self, Topic};
use firefield_proto::msg::{Grid, GridUpdate};
use firefield_proto::updates::{AssembleError, GridAssembler};

use crate::bus::{Bus, Subscriber};
use crate::error::BusError;
use crate::limiter::WarnLimiter;

/// Updates held at most: a burst beyond this drops the oldest, and the grid waits for the next
/// full one (at most one republish of the field service later: see its `edge` module).
const UPDATE_CAPACITY: usize = 16;

/// Full grids of one grid topic and their windowed updates, assembled per robot.
///
/// [`GridSubscriber::recv`] returns the current full grid each time it changes: a full grid
/// as it came, or the grid an update gave. An update that does not apply (its base is not the
/// grid held: an update was missed, or none is held yet) is dropped and counted
/// ([`GridSubscriber::refused`]); the robot's grid stays as it was until the next full grid.
pub struct GridSubscriber {
    topic: Topic,
    full: Subscriber<Grid>,
    updates: Subscriber<GridUpdate>,
    /// Per robot (a fleet subscription sees several).
    assemblers: BTreeMap<String, GridAssembler>,
    /// An update to try again after the full grid returned before it.
    retry: Option<GridUpdate>,
    refused: u64,
    stale: u64,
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
        topic: Topic,
        capacity: usize,
    ) -> Result<GridSubscriber, BusError> {
        let robot = self.robot_id();
        let update_key = topic.update_topic().unwrap_or(topic).key(robot);
        self.grid_subscriber(topic, topic.key(robot), update_key, capacity)
            .await
    }

    /// [`Bus::subscribe_grid`] for every robot (`firefield/*/{topic}` and its update key).
    pub async fn subscribe_grid_fleet(
        &self,
        topic: Topic,
        capacity: usize,
    ) -> Result<GridSubscriber, BusError> {
        let fleet = |t: Topic| format!("{}/*/{}", keys::ROOT, t.suffix());
        let update_key = fleet(topic.update_topic().unwrap_or(topic));
        self.grid_subscriber(topic, fleet(topic), update_key, capacity)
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
            assemblers: BTreeMap::new(),
            retry: None,
            refused: 0,
            stale: 0,
            warnings: WarnLimiter::default(),
        })
    }
}

/// What arrived first.
enum Next {
    Full(Grid),
    Update(GridUpdate),
}

impl GridSubscriber {
    /// The grid topic.
    #[must_use]
    pub fn topic(&self) -> Topic {
        self.topic
    }

    /// Updates dropped because they did not apply to the grid held, which is then older than
    /// the field's until the next full grid (at most one republish of the field service later).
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

    /// Invalid payloads dropped on either key.
    #[must_use]
    pub fn dropped(&self) -> u64 {
        self.full.dropped() + self.updates.dropped()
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
            if let Some(update) = self.retry.take() {
                if let Some(grid) = self.on_update(update) {
                    return Some(grid);
                }
            }
            // Full grids first: of a grid and the update on top of it, both waiting, the grid
            // goes first.
            let next = tokio::select! {
                biased;
                grid = self.full.recv() => Next::Full(grid?),
                update = self.updates.recv() => Next::Update(update?),
            };
            let grid = match next {
                Next::Full(grid) => Some(self.on_full(grid)),
                Next::Update(update) => self.on_update(update),
            };
            if grid.is_some() {
                return grid;
            }
        }
    }

    /// The next full grid if one is already there (received or assembled).
    pub fn try_recv(&mut self) -> Option<Grid> {
        if let Some(update) = self.retry.take() {
            if let Some(grid) = self.on_update(update) {
                return Some(grid);
            }
        }
        if let Some(grid) = self.full.try_recv() {
            return Some(self.on_full(grid));
        }
        while let Some(update) = self.updates.try_recv() {
            if let Some(grid) = self.on_update(update) {
                return Some(grid);
            }
        }
        None
    }

    fn on_full(&mut self, grid: Grid) -> Grid {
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
            Ok(grid) => return Some(grid.clone()),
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
        if matches!(
            error,
            AssembleError::NoBase | AssembleError::WrongBase { .. }
        ) {
            if let Some(grid) = self.full.try_recv() {
                self.retry = Some(update);
                return Some(self.on_full(grid));
            }
        }
        self.refused += 1;
        let key = format!(
            "{}/{}/{}",
            keys::ROOT,
            update.robot_id,
            self.topic.update_topic().unwrap_or(self.topic)
        );
        if let Some(suppressed) = self.warnings.admit(&key, Instant::now()) {
            tracing::info!(
                key,
                refused = self.refused,
                suppressed,
                "grid update not applied, waiting for the next full grid: {error}"
            );
        }
        None
    }
}
