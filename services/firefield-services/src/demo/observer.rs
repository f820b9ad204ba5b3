//! The demo's view of the mission, as an operator tool would watch it (the walk, the modelled
//! heat flux at each of its samples), and its summary.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use firefield_bus::{Bus, Clock, GridSubscriber, SimClock, Subscriber};
use firefield_core::grid::GridSpec;
use firefield_nodes::convert::grid_spec;
use firefield_proto::keys::topic;
use firefield_proto::msg::{Fires, Path, PlanState, Status};
use firefield_sim::Scenario;
use nalgebra::Point2;

use super::{DemoSummary, FireSummary};
use crate::ServiceError;
use crate::robot::TrajectorySample;

/// A value with the stamp it came with.
pub(crate) struct Timed<T> {
    pub(crate) stamp_ns: u64,
    pub(crate) value: T,
}

/// The demo's view of the mission, as an operator tool would watch it.
pub(crate) struct Observer {
    statuses: Subscriber<Status>,
    paths: Subscriber<Path>,
    /// Full grids and their windowed updates, assembled.
    fluxes: GridSubscriber,
    occupancies: GridSubscriber,
    fires: Subscriber<Fires>,
    /// The robot's walk as the simulator records it.
    trajectory: Arc<Mutex<Vec<TrajectorySample>>>,
    /// The modelled flux at each sample of the walk judged so far: that of the grid in effect at
    /// its stamp (the last one stamped no later; the first grid for samples before it).
    estimated: Vec<Option<f64>>,
    /// The heat-flux grid in effect: the latest one.
    flux: Option<Timed<(GridSpec, Vec<f32>)>>,
    last_fires: Option<Fires>,
    last_occupancy: Option<(GridSpec, Vec<f32>)>,
    final_state: Option<PlanState>,
    path_count: usize,
    last_path: Vec<Point2<f64>>,
}

impl Observer {
    pub(crate) async fn new(
        hub: &Bus,
        trajectory: Arc<Mutex<Vec<TrajectorySample>>>,
    ) -> Result<Self, ServiceError> {
        Ok(Self {
            statuses: hub.subscribe(topic::STATUS, 64).await?,
            paths: hub.subscribe(topic::PATH, 64).await?,
            fluxes: hub.subscribe_grid(topic::HEAT_FLUX, 64).await?,
            occupancies: hub.subscribe_grid(topic::OCCUPANCY, 4).await?,
            fires: hub.subscribe(topic::FIRES, 16).await?,
            trajectory,
            estimated: Vec::new(),
            flux: None,
            last_fires: None,
            last_occupancy: None,
            final_state: None,
            path_count: 0,
            last_path: Vec::new(),
        })
    }

    /// Watches until the goal is reached or refused, the simulated time is over, the real
    /// time runs out, or `until` completes. Without a goal it follows every goal's status and
    /// stops only on `until` or the times.
    pub(crate) async fn watch(
        &mut self,
        goal_id: Option<&str>,
        clock: &SimClock,
        end_ns: u64,
        timeout: Duration,
        until: impl std::future::Future<Output = ()>,
    ) {
        let deadline = tokio::time::Instant::now() + timeout;
        let until = until;
        tokio::pin!(until);
        let mut check = tokio::time::interval(Duration::from_millis(20));
        loop {
            tokio::select! {
                () = tokio::time::sleep_until(deadline) => break,
                () = &mut until => break,
                Some(s) = self.statuses.recv() => {
                    if goal_id.is_none_or(|g| g == s.goal_id) {
                        self.final_state = Some(s.state);
                        let done = matches!(s.state, PlanState::Reached | PlanState::NoPath | PlanState::GoalInHazard);
                        if done && goal_id.is_some() {
                            break;
                        }
                    }
                }
                Some(p) = self.paths.recv() => {
                    if goal_id.is_none_or(|g| g == p.goal_id) {
                        self.path_count += 1;
                        self.last_path = p.poses.iter().copied().map(Point2::from).collect();
                    }
                }
                Some(g) = self.fluxes.recv() => self.on_heat_flux(&g),
                Some(g) = self.occupancies.recv() => {
                    if let (Ok(s), Ok(v)) = (grid_spec(&g), g.occupancy_f32(0.0)) {
                        self.last_occupancy = Some((s, v));
                    }
                }
                Some(f) = self.fires.recv() => self.last_fires = Some(f),
                _ = check.tick() => {
                    if clock.now_ns() >= end_ns { break; }
                }
            }
        }
    }
}

impl Observer {
    /// Takes the fire maps that arrived while stopping.
    pub(crate) fn drain_fires(&mut self) {
        while let Some(f) = self.fires.try_recv() {
            self.last_fires = Some(f);
        }
    }

    /// A heat-flux grid. The field's grids come in the order of their stamps, so a later one
    /// settles which grid was in effect for every sample before it: those are judged now, and
    /// only the newest grid is kept (the memory of a long mission stays flat). Two grids may
    /// carry one stamp: the field updates after each input, and two inputs of one instant (a
    /// LiDAR scan and the hot clusters of a frame) give two grids, the second the state at that
    /// stamp. It replaces the first, as the field service's republish of a grid (the same stamp,
    /// the same cells) replaces it with itself; an older one than the grid in effect is stale.
    fn on_heat_flux(&mut self, g: &firefield_proto::msg::Grid) {
        let (Ok(spec), Ok(flux)) = (grid_spec(g), g.heat_flux_w_m2()) else {
            return;
        };
        match &self.flux {
            Some(last) if g.stamp_ns < last.stamp_ns => return,
            Some(last) if g.stamp_ns > last.stamp_ns => self.judge_before(g.stamp_ns),
            _ => {}
        }
        self.flux = Some(Timed {
            stamp_ns: g.stamp_ns,
            value: (spec, flux),
        });
    }

    /// Judges the samples stamped before `stamp_ns` by the grid in effect (none before the
    /// first grid: those wait for it).
    fn judge_before(&mut self, stamp_ns: u64) {
        let Some(grid) = &self.flux else {
            return;
        };
        let Ok(samples) = self.trajectory.lock() else {
            return;
        };
        while let Some(sample) = samples.get(self.estimated.len()) {
            if sample.now_ns >= stamp_ns {
                break;
            }
            self.estimated.push(flux_at(&grid.value, sample));
        }
    }
}

/// The modelled flux at a sample's position in a heat-flux grid.
pub(super) fn flux_at(
    (spec, flux): &(GridSpec, Vec<f32>),
    sample: &TrajectorySample,
) -> Option<f64> {
    let cell = spec.cell_of(sample.x_m, sample.y_m)?;
    flux.get(spec.index(cell)).map(|&q| f64::from(q))
}

pub(crate) fn summarise(
    scenario: &Scenario,
    samples: &[TrajectorySample],
    observed: Observer,
    q_danger_w_m2: f64,
) -> DemoSummary {
    let Observer {
        estimated,
        flux,
        last_fires,
        last_occupancy: occupancy,
        final_state,
        path_count,
        last_path,
        ..
    } = observed;
    let fires = last_fires.as_ref();
    // Samples not judged yet are in the last grid's time (or before any grid).
    let estimated_at = |i: usize, sample: &TrajectorySample| match estimated.get(i) {
        Some(q) => *q,
        None => flux.as_ref().and_then(|g| flux_at(&g.value, sample)),
    };
    let mut summary = DemoSummary {
        scenario: scenario.name.clone(),
        reached_goal: final_state == Some(PlanState::Reached),
        final_state: final_state.map(|s| s.as_str().to_owned()),
        sim_time_s: samples.last().map_or(0.0, |s| s.t_s),
        path_length_m: 0.0,
        min_fire_distance_m: None,
        max_heat_flux_w_m2: 0.0,
        max_true_heat_flux_w_m2: 0.0,
        heat_dose_j_m2: 0.0,
        true_heat_dose_j_m2: 0.0,
        replans: path_count.saturating_sub(1),
        q_danger_w_m2,
        fires: fires
            .map(|f| {
                f.fires
                    .iter()
                    .map(|f| FireSummary {
                        x_m: f.x_m,
                        y_m: f.y_m,
                        radius_m: f.radius_m,
                        power_w: f.power_w,
                        safe_distance_m: firefield_core::fire::safe_distance_m(
                            f.power_w,
                            q_danger_w_m2,
                        ),
                    })
                    .collect()
            })
            .unwrap_or_default(),
        robots: Vec::new(),
        trajectory: samples.iter().map(|s| Point2::new(s.x_m, s.y_m)).collect(),
        last_path,
        occupancy,
        heat_flux: flux.as_ref().map(|g| g.value.clone()),
    };
    for (i, pair) in samples.windows(2).enumerate() {
        let (a, b) = (&pair[0], &pair[1]);
        let dt = (b.t_s - a.t_s).max(0.0);
        summary.path_length_m += (b.x_m - a.x_m).hypot(b.y_m - a.y_m);
        let q = estimated_at(i + 1, b).unwrap_or(0.0);
        summary.heat_dose_j_m2 += q * dt;
        summary.true_heat_dose_j_m2 += b.true_heat_flux_w_m2 * dt;
    }
    for (i, s) in samples.iter().enumerate() {
        summary.max_heat_flux_w_m2 = summary
            .max_heat_flux_w_m2
            .max(estimated_at(i, s).unwrap_or(0.0));
        summary.max_true_heat_flux_w_m2 =
            summary.max_true_heat_flux_w_m2.max(s.true_heat_flux_w_m2);
        for d in &scenario.devices {
            let distance = (s.x_m - d.x_m).hypot(s.y_m - d.y_m);
            summary.min_fire_distance_m = Some(
                summary
                    .min_fire_distance_m
                    .map_or(distance, |m: f64| m.min(distance)),
            );
        }
    }
    summary
}
