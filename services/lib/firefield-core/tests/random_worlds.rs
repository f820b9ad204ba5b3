//! Plans in random worlds keep the robot safe (issue 16, item 9).
//!
//! Each world is built as the services build one: LiDAR-like points (a floor near z = 0 in
//! every cell, walls of 1–2 m as rows of points, some with a doorway, and boxes) make a
//! [`HeightGrid`]; one to three fires of 10–300 kW stand anywhere, some on a box (a burning
//! object, so the footprint rule that it does not shade itself is exercised); the caution is in
//! [0.5, 3] and the robot radius up to 0.6 m. [`Field::compute`] runs Algorithm 1 with linear
//! line of sight (every tenth world also with Bresenham's, which must agree bit for bit), and
//! the cost map gets the obstacles and the heat flux an escape needs. Starts are drawn among the
//! safe cells, the hazard's cells (on purpose: those plans are escapes) and anywhere; goals
//! mostly among the safe cells.
//!
//! Every plan found is checked against the field, independently of the planner's own
//! bookkeeping:
//!
//! 1. it is a chain of 8-connected moves from the start's cell to the goal's, and never enters a
//!    geometric obstacle (the start excepted, when it was drawn in one);
//! 2. no diagonal move cuts a corner past an obstacle, nor, out of the hazard, past a lethal
//!    cell;
//! 3. out of the hazard (the whole plan, or an escape's cells from its exit on) every cell is
//!    safe: not lethal, its modelled flux at most `q_danger`, outside every fire, and no cell
//!    within the robot radius of its centre is an obstacle, inside a fire or at `q_danger` or
//!    more (checked by scanning the disk, not by reading the field's inflation);
//! 4. an escape starts in the hazard, stays in it until its exit, enters no obstacle, never
//!    moves to a hotter cell of the hazard unless it says it must (`escape_rises`, and then a
//!    search of the downhill moves confirms that no downhill way out exists), and reports its
//!    peak flux as the hottest cell it entered.
//!
//! Every failure is checked too: a goal in a lethal cell is refused, and only such a goal; "no
//! path" and "no escape" are confirmed by breadth-first searches of the same moves. The run
//! asserts that most queries were planned and that many were escapes, so that it cannot pass
//! vacuously, and a second test corrupts real plans and fields to show that every check bites.
//!
//! The worlds come from fixed seeds (SplitMix64), so a run is the same everywhere. 200 worlds
//! run by default; `FIREFIELD_WORLDS=N` runs N, and `FIREFIELD_SEED=S` runs the one world a
//! failure names.

// Tests: a panic is a failure with its message, and flux values are compared exactly.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::float_cmp)]

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

use firefield_core::field::{Field, FieldParams, HeightGrid, LineOfSight};
use firefield_core::fire::{Caution, Fire};
use firefield_core::footprint;
use firefield_core::grid::{Cell, GridSpec};
use firefield_core::plan::{CostMap, DEFAULT_BETA, Plan, PlanError};
use firefield_core::rng::SplitMix64;
use nalgebra::{Point2, Point3, Vector2};

/// Worlds run when `FIREFIELD_WORLDS` is not set.
const DEFAULT_WORLDS: u64 = 200;
/// Start and goal pairs planned in every world (on the same field).
const QUERIES_PER_WORLD: usize = 4;
const RESOLUTION_M: f64 = 0.1;
/// Anything this much taller than the ground is an obstacle.
const H_ROBOT_M: f64 = 0.5;
/// Spacing of the points along walls and over boxes, m (finer than a cell).
const POINT_STEP_M: f64 = 0.02;
/// Robot radii drawn from, m: multiples of a cell and two between.
const RADII_M: [f64; 9] = [0.0, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6];
/// Every this many worlds, the field is computed with Bresenham's line of sight too.
const BRESENHAM_EVERY: u64 = 10;
/// Salts that give the points and the queries of a world their own random streams.
const POINTS_SALT: u64 = 0x05ee_d0ff_1e1d;
const QUERIES_SALT: u64 = 0x005e_ed0f_9a75;

/// A wall: a row of points from `from` to `to` at `height_m`, with no points over the doorway
/// (a range of the fraction along the wall), if any.
#[derive(Debug, Clone)]
struct Wall {
    from: Point2<f64>,
    to: Point2<f64>,
    height_m: f64,
    door: Option<(f64, f64)>,
}

/// An axis-aligned box, its top at `height_m`, points over all of it.
#[derive(Debug, Clone)]
struct Block {
    centre: Point2<f64>,
    half_m: Vector2<f64>,
    height_m: f64,
}

/// One random world: everything needed to rebuild its field.
#[derive(Debug, Clone)]
struct World {
    seed: u64,
    spec: GridSpec,
    walls: Vec<Wall>,
    blocks: Vec<Block>,
    fires: Vec<Fire>,
    caution: f64,
    robot_radius_m: f64,
    beta: f64,
}

/// Uniform in `0..n`.
fn below(rng: &mut SplitMix64, n: usize) -> usize {
    ((rng.unit() * n as f64) as usize).min(n.saturating_sub(1))
}

impl World {
    fn random(seed: u64) -> Self {
        let mut rng = SplitMix64::new(seed);
        let (w, h) = (60 + below(&mut rng, 61), 60 + below(&mut rng, 61));
        let (x0, y0) = (rng.range(-10.0, 5.0), rng.range(-10.0, 5.0));
        let spec = GridSpec::new(w, h, RESOLUTION_M, x0, y0).unwrap();
        let (x1, y1) = (x0 + w as f64 * RESOLUTION_M, y0 + h as f64 * RESOLUTION_M);
        let point = |rng: &mut SplitMix64| Point2::new(rng.range(x0, x1), rng.range(y0, y1));
        let walls = (0..below(&mut rng, 6))
            .map(|_| {
                let from = point(&mut rng);
                let angle = if rng.unit() < 0.6 {
                    std::f64::consts::FRAC_PI_2 * below(&mut rng, 4) as f64
                } else {
                    rng.range(0.0, std::f64::consts::TAU)
                };
                let length = rng.range(1.0, 0.7 * (x1 - x0).max(y1 - y0));
                let door = (rng.unit() < 0.4).then(|| {
                    let (middle, half) = (rng.range(0.2, 0.8), rng.range(0.2, 0.5) / length);
                    (middle - half, middle + half)
                });
                Wall {
                    from,
                    to: Point2::new(from.x + length * angle.cos(), from.y + length * angle.sin()),
                    height_m: rng.range(1.0, 2.0),
                    door,
                }
            })
            .collect();
        let blocks: Vec<Block> = (0..below(&mut rng, 4))
            .map(|_| Block {
                centre: point(&mut rng),
                half_m: Vector2::new(rng.range(0.1, 0.6), rng.range(0.1, 0.6)),
                height_m: rng.range(0.7, 1.5),
            })
            .collect();
        let fires = (0..=below(&mut rng, 3))
            .map(|_| {
                let at = if !blocks.is_empty() && rng.unit() < 0.4 {
                    // A burning box.
                    let block = &blocks[below(&mut rng, blocks.len())];
                    let (c, half) = (block.centre, block.half_m);
                    Point2::new(
                        c.x + rng.range(-0.3, 0.3) * half.x,
                        c.y + rng.range(-0.3, 0.3) * half.y,
                    )
                } else {
                    point(&mut rng)
                };
                // 10 kW to 300 kW, log-uniform.
                Fire::from_power(at.x, at.y, 10_000.0 * 30f64.powf(rng.unit())).unwrap()
            })
            .collect();
        let caution = rng.range(0.5, 3.0);
        let robot_radius_m = RADII_M[below(&mut rng, RADII_M.len())];
        let beta = if rng.unit() < 0.5 {
            DEFAULT_BETA
        } else {
            rng.range(0.0, 20.0)
        };
        Self {
            seed,
            spec,
            walls,
            blocks,
            fires,
            caution,
            robot_radius_m,
            beta,
        }
    }

    /// What a LiDAR would see of the world: the floor in every cell, the walls and the boxes.
    fn lidar_points(&self) -> Vec<Point3<f64>> {
        let mut rng = SplitMix64::new(self.seed ^ POINTS_SALT);
        let spec = &self.spec;
        let mut points = Vec::with_capacity(spec.len() * 2);
        for i in 0..spec.len() {
            let centre = spec.centre(spec.cell(i));
            let jitter = 0.4 * RESOLUTION_M;
            points.push(Point3::new(
                centre.x + rng.range(-jitter, jitter),
                centre.y + rng.range(-jitter, jitter),
                rng.range(0.0, 0.02),
            ));
        }
        for wall in &self.walls {
            let d = wall.to - wall.from;
            let n = (d.x.hypot(d.y) / POINT_STEP_M).ceil().max(1.0) as usize;
            for k in 0..=n {
                let t = k as f64 / n as f64;
                if wall.door.is_some_and(|(a, b)| (a..b).contains(&t)) {
                    continue;
                }
                let p = wall.from + d * t;
                // A wall is seen at several heights; only its top counts.
                points.push(Point3::new(p.x, p.y, 0.5 * wall.height_m));
                points.push(Point3::new(p.x, p.y, wall.height_m));
            }
        }
        for block in &self.blocks {
            let (nx, ny) = (
                (2.0 * block.half_m.x / POINT_STEP_M).ceil() as usize,
                (2.0 * block.half_m.y / POINT_STEP_M).ceil() as usize,
            );
            for i in 0..=nx {
                for j in 0..=ny {
                    let x = block.centre.x - block.half_m.x
                        + 2.0 * block.half_m.x * i as f64 / nx as f64;
                    let y = block.centre.y - block.half_m.y
                        + 2.0 * block.half_m.y * j as f64 / ny as f64;
                    points.push(Point3::new(x, y, block.height_m));
                }
            }
        }
        points
    }

    fn params(&self) -> FieldParams {
        FieldParams::new(
            Caution::new(self.caution).unwrap(),
            H_ROBOT_M,
            self.robot_radius_m,
        )
        .unwrap()
    }

    /// The world's field, the robot (for the local ground) at the map's centre.
    fn field(&self, heights: &HeightGrid, mode: LineOfSight) -> Field {
        let spec = &self.spec;
        let centre = Point2::new(
            spec.origin_x_m() + 0.5 * spec.width() as f64 * RESOLUTION_M,
            spec.origin_y_m() + 0.5 * spec.height() as f64 * RESOLUTION_M,
        );
        Field::compute(heights, centre, &self.fires, self.params(), mode)
    }

    /// The cost map the services plan on.
    fn cost_map(&self, field: &Field) -> CostMap {
        CostMap::new(field.spec, field.occupancy.clone(), self.beta)
            .unwrap()
            .with_hazard(field.obstacle.clone(), field.heat_flux_w_m2.clone())
            .unwrap()
    }
}

/// Where a query's start was drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum StartKind {
    /// A cell that is not lethal.
    Safe,
    /// A lethal cell that is not an obstacle: the plan must be an escape.
    InHazard,
    /// Any cell at all, obstacles included.
    Anywhere,
}

/// One start and goal to plan between, in map coordinates.
#[derive(Debug, Clone, Copy)]
struct Query {
    start_kind: StartKind,
    start: Point2<f64>,
    goal: Point2<f64>,
}

/// The world's queries, drawn from its field.
fn queries(world: &World, field: &Field) -> Vec<Query> {
    let mut rng = SplitMix64::new(world.seed ^ QUERIES_SALT);
    let spec = &field.spec;
    let lethal = |i: usize| field.occupancy[i] >= 1.0;
    let safe: Vec<usize> = (0..spec.len()).filter(|&i| !lethal(i)).collect();
    let hazard: Vec<usize> = (0..spec.len())
        .filter(|&i| lethal(i) && !field.obstacle[i])
        .collect();
    // A point of the cell, not its centre: the planner must find the cell itself.
    let point_in = |rng: &mut SplitMix64, i: usize| {
        let centre = spec.centre(spec.cell(i));
        let jitter = 0.45 * RESOLUTION_M;
        Point2::new(
            centre.x + rng.range(-jitter, jitter),
            centre.y + rng.range(-jitter, jitter),
        )
    };
    let pick = |rng: &mut SplitMix64, from: &[usize]| {
        if from.is_empty() {
            below(rng, spec.len())
        } else {
            from[below(rng, from.len())]
        }
    };
    (0..QUERIES_PER_WORLD)
        .map(|_| {
            let u = rng.unit();
            let (start_kind, start) = if u < 0.45 && !safe.is_empty() {
                (StartKind::Safe, pick(&mut rng, &safe))
            } else if u < 0.85 && !hazard.is_empty() {
                (StartKind::InHazard, pick(&mut rng, &hazard))
            } else {
                (StartKind::Anywhere, below(&mut rng, spec.len()))
            };
            let goal = if rng.unit() < 0.85 {
                pick(&mut rng, &safe)
            } else {
                below(&mut rng, spec.len())
            };
            Query {
                start_kind,
                start: point_in(&mut rng, start),
                goal: point_in(&mut rng, goal),
            }
        })
        .collect()
}

/// The field as the checks read it: lethal cells, obstacles, flux, `q_danger`.
struct View<'a> {
    field: &'a Field,
    spec: GridSpec,
    q_danger_w_m2: f64,
}

impl<'a> View<'a> {
    fn new(field: &'a Field) -> Self {
        Self {
            field,
            spec: field.spec,
            q_danger_w_m2: field.params.caution().q_danger_w_m2(),
        }
    }

    fn lethal(&self, c: Cell) -> bool {
        self.field.occupancy[self.spec.index(c)] >= 1.0
    }

    fn obstacle(&self, c: Cell) -> bool {
        self.field.obstacle[self.spec.index(c)]
    }

    fn flux(&self, c: Cell) -> f64 {
        f64::from(self.field.heat_flux_w_m2[self.spec.index(c)])
    }

    /// Inside a fire or at `q_danger` or more: where the robot's body must not be.
    fn in_danger(&self, c: Cell) -> bool {
        self.field.inside_fire[self.spec.index(c)] || self.flux(c) >= self.q_danger_w_m2
    }

    /// The 8 neighbours of `c` on the grid.
    fn neighbours(&self, (r, c): Cell) -> impl Iterator<Item = Cell> + use<> {
        let (h, w) = (self.spec.height(), self.spec.width());
        (-1isize..=1)
            .flat_map(|dr| (-1isize..=1).map(move |dc| (dr, dc)))
            .filter(|&d| d != (0, 0))
            .filter_map(move |(dr, dc)| {
                let (r, c) = (r.checked_add_signed(dr)?, c.checked_add_signed(dc)?);
                (r < h && c < w).then_some((r, c))
            })
    }

    /// The grid cells whose centre lies within the robot radius of `c`'s (`c` included).
    fn body(&self, (r, c): Cell) -> Vec<Cell> {
        let radius_cells = self.field.params.robot_radius_m() / self.spec.resolution_m();
        // Squared cell distances are integers: this is `d ≤ ρ`, with room for rounding.
        let reach2 = (radius_cells * radius_cells + 1e-6).floor() as isize;
        let reach = (reach2 as f64).sqrt().floor() as isize;
        let (h, w) = (self.spec.height(), self.spec.width());
        let mut cells = Vec::new();
        for dr in -reach..=reach {
            for dc in -reach..=reach {
                if dr * dr + dc * dc > reach2 {
                    continue;
                }
                let (Some(r), Some(c)) = (r.checked_add_signed(dr), c.checked_add_signed(dc))
                else {
                    continue;
                };
                if r < h && c < w {
                    cells.push((r, c));
                }
            }
        }
        cells
    }

    /// Whether a breadth-first search from `from` by the moves `may_move(a, b)` allows arrives
    /// at a cell `arrived(c)` (the start excluded); cells arrived at are not searched beyond.
    fn search(
        &self,
        from: Cell,
        may_move: impl Fn(Cell, Cell) -> bool,
        arrived: impl Fn(Cell) -> bool,
    ) -> bool {
        let mut seen = vec![false; self.spec.len()];
        seen[self.spec.index(from)] = true;
        let mut queue = VecDeque::from([from]);
        while let Some(a) = queue.pop_front() {
            for b in self.neighbours(a) {
                let j = self.spec.index(b);
                if seen[j] || !may_move(a, b) {
                    continue;
                }
                seen[j] = true;
                if arrived(b) {
                    return true;
                }
                queue.push_back(b);
            }
        }
        false
    }

    /// Whether A*'s moves (into cells that are not lethal, no corner cut past a lethal cell)
    /// lead from `start` to `goal`.
    fn connected(&self, start: Cell, goal: Cell) -> bool {
        let may_move = |a: Cell, b: Cell| {
            !self.lethal(b) && sides(a, b).iter().flatten().all(|&s| !self.lethal(s))
        };
        start == goal || self.search(start, may_move, |c| c == goal)
    }

    /// Whether an escape may move from `a` (a cell of the hazard) to `b`: into no obstacle, no
    /// corner cut past one, and, `downhill`, into a cell of the hazard only if it is no hotter.
    fn escape_move(&self, a: Cell, b: Cell, downhill: bool) -> bool {
        !self.obstacle(b)
            && sides(a, b).iter().flatten().all(|&s| !self.obstacle(s))
            && !(downhill && self.lethal(b) && self.flux(b) > self.flux(a))
    }

    /// Whether an escape's moves lead from `start` out of the hazard.
    fn way_out(&self, start: Cell, downhill: bool) -> bool {
        self.search(
            start,
            |a, b| self.escape_move(a, b, downhill),
            |c| !self.lethal(c),
        )
    }

    /// The lowest peak flux (over the cells entered) of the ways out of the hazard from `start`
    /// by an escape's moves, by a bottleneck search; `None` when there is no way out.
    fn lowest_peak(&self, start: Cell, downhill: bool) -> Option<f64> {
        let s = self.spec.index(start);
        let mut best = vec![f64::INFINITY; self.spec.len()];
        best[s] = 0.0;
        // Fluxes are never negative: their bits are in their order.
        let mut heap = BinaryHeap::from([Reverse((0.0f64.to_bits(), s))]);
        while let Some(Reverse((bits, i))) = heap.pop() {
            let peak = f64::from_bits(bits);
            let a = self.spec.cell(i);
            if peak > best[i] {
                continue;
            }
            if i != s && !self.lethal(a) {
                return Some(peak);
            }
            for b in self.neighbours(a) {
                let j = self.spec.index(b);
                let through = peak.max(self.flux(b));
                if through < best[j] && self.escape_move(a, b, downhill) {
                    best[j] = through;
                    heap.push(Reverse((through.to_bits(), j)));
                }
            }
        }
        None
    }
}

/// The two cells a diagonal move from `a` to `b` cuts past (none for a straight move).
fn sides(a: Cell, b: Cell) -> [Option<Cell>; 2] {
    if a.0 != b.0 && a.1 != b.1 {
        [Some((a.0, b.1)), Some((b.0, a.1))]
    } else {
        [None, None]
    }
}

/// Everything wrong with `plan` from `start` to `goal` on `field`; empty when it is safe.
fn plan_violations(field: &Field, plan: &Plan, start: Cell, goal: Cell) -> Vec<String> {
    let view = View::new(field);
    let mut found = shape_violations(&view, plan, start, goal);
    if !found.is_empty() {
        return found;
    }
    // The cells from which the plan must be safe: all of them, or an escape's from its exit.
    let safe_from = if plan.escape {
        match plan.escape_exit {
            Some(exit) if exit > 0 && exit < plan.cells.len() => exit,
            other => return vec![format!("an escape with the exit {other:?}")],
        }
    } else {
        if plan.escape_exit.is_some() || plan.escape_peak_w_m2.is_some() || plan.escape_rises {
            found.push("a plan that is no escape has an escape's exit, peak or rise".into());
        }
        if view.lethal(start) {
            found.push(format!(
                "the start {start:?} is lethal, yet the plan is no escape"
            ));
        }
        0
    };
    for (k, &c) in plan.cells.iter().enumerate() {
        // A start drawn in an obstacle is left at once; it is the only obstacle allowed.
        if view.obstacle(c) && k > 0 {
            found.push(format!("step {k} enters the geometric obstacle {c:?}"));
        }
    }
    for (k, pair) in plan.cells.windows(2).enumerate() {
        for side in sides(pair[0], pair[1]).into_iter().flatten() {
            if view.obstacle(side) {
                found.push(format!(
                    "step {} cuts a corner past the obstacle {side:?}",
                    k + 1
                ));
            } else if k >= safe_from && view.lethal(side) {
                found.push(format!(
                    "step {} cuts a corner past the lethal cell {side:?}",
                    k + 1
                ));
            }
        }
    }
    for (k, &c) in plan.cells.iter().enumerate().skip(safe_from) {
        found.extend(
            cell_violations(&view, c)
                .into_iter()
                .map(|what| format!("cell {k}, {c:?}, out of the hazard: {what}")),
        );
    }
    if plan.escape {
        found.extend(escape_violations(&view, plan, start, safe_from));
    }
    found
}

/// A chain of moves from the start's cell to the goal's, of the length it claims.
fn shape_violations(view: &View, plan: &Plan, start: Cell, goal: Cell) -> Vec<String> {
    let mut found = Vec::new();
    if plan.cells.first() != Some(&start) || plan.cells.last() != Some(&goal) {
        found.push(format!(
            "the plan runs from {:?} to {:?}, not from {start:?} to {goal:?}",
            plan.cells.first(),
            plan.cells.last()
        ));
    }
    let mut length_m = 0.0;
    for (k, pair) in plan.cells.windows(2).enumerate() {
        let (a, b) = (pair[0], pair[1]);
        if a == b || a.0.abs_diff(b.0) > 1 || a.1.abs_diff(b.1) > 1 {
            found.push(format!("step {} from {a:?} to {b:?} is not a move", k + 1));
        }
        let diagonal = sides(a, b)[0].is_some();
        length_m += view.spec.resolution_m()
            * if diagonal {
                std::f64::consts::SQRT_2
            } else {
                1.0
            };
    }
    if (length_m - plan.length_m).abs() > 1e-9 * length_m.max(1.0) {
        found.push(format!(
            "the plan claims {} m, its moves are {length_m} m",
            plan.length_m
        ));
    }
    found
}

/// What is wrong with a cell out of the hazard: lethal, too hot, or the robot's body in danger.
fn cell_violations(view: &View, c: Cell) -> Vec<String> {
    let mut found = Vec::new();
    let i = view.spec.index(c);
    if view.lethal(c) {
        found.push("it is lethal".to_string());
    }
    if view.flux(c) > view.q_danger_w_m2 {
        found.push(format!(
            "its flux {} W/m² is above q_danger {} W/m²",
            view.flux(c),
            view.q_danger_w_m2
        ));
    }
    if view.field.inside_fire[i] {
        found.push("it is inside a fire".to_string());
    }
    if view.field.inflated[i] {
        found.push("it is within the robot radius of an obstacle (inflated)".to_string());
    }
    for b in view.body(c) {
        if view.obstacle(b) {
            found.push(format!("the robot's body reaches the obstacle {b:?}"));
        }
        if view.in_danger(b) {
            found.push(format!(
                "the robot's body reaches {b:?}, in danger at {} W/m²",
                view.flux(b)
            ));
        }
    }
    found
}

/// An escape: out of a lethal start, in the hazard until its exit, downhill unless it must
/// rise, its peak the hottest cell it entered.
fn escape_violations(view: &View, plan: &Plan, start: Cell, exit: usize) -> Vec<String> {
    let mut found = Vec::new();
    if !view.lethal(start) {
        found.push(format!("an escape from {start:?}, which is not lethal"));
    }
    let escape = &plan.cells[..=exit];
    for (k, &c) in escape.iter().enumerate().take(exit).skip(1) {
        if !view.lethal(c) {
            found.push(format!(
                "the escape is out of the hazard at cell {k}, {c:?}, before its exit {exit}"
            ));
        }
    }
    if !plan.escape_rises {
        for (k, pair) in escape.windows(2).enumerate() {
            let (a, b) = (pair[0], pair[1]);
            if view.lethal(b) && view.flux(b) > view.flux(a) {
                found.push(format!(
                    "the flux rises in the hazard at step {}: {} to {} W/m²",
                    k + 1,
                    view.flux(a),
                    view.flux(b)
                ));
            }
        }
    } else if view.way_out(start, true) {
        found.push("the escape rises, but a downhill way out exists".to_string());
    }
    let lowest = view.lowest_peak(start, !plan.escape_rises);
    if plan.escape_peak_w_m2 != lowest {
        found.push(format!(
            "the escape's peak is {:?} W/m², the lowest of the ways out {lowest:?}",
            plan.escape_peak_w_m2
        ));
    }
    let peak = escape[1..]
        .iter()
        .map(|&c| view.flux(c))
        .fold(0.0, f64::max);
    if plan.escape_peak_w_m2 != Some(peak) {
        found.push(format!(
            "the escape's peak is {:?} W/m², its cells' {peak}",
            plan.escape_peak_w_m2
        ));
    }
    found
}

/// Everything wrong with the outcome of planning `query` on `field`.
fn outcome_violations(
    field: &Field,
    query: &Query,
    outcome: &Result<Plan, PlanError>,
) -> Vec<String> {
    let view = View::new(field);
    let spec = &field.spec;
    let start = spec.cell_of(query.start.x, query.start.y).unwrap();
    let goal = spec.cell_of(query.goal.x, query.goal.y).unwrap();
    if view.lethal(goal) {
        let occupancy = field.occupancy[spec.index(goal)];
        return match outcome {
            Err(PlanError::GoalInHazard {
                row,
                col,
                occupancy: o,
                ..
            }) if (*row, *col) == goal && o.to_bits() == occupancy.to_bits() => Vec::new(),
            other => vec![format!(
                "the goal {goal:?} is lethal, and the outcome is {other:?}"
            )],
        };
    }
    match outcome {
        Ok(plan) => plan_violations(field, plan, start, goal),
        Err(PlanError::NoPath { .. }) if view.lethal(start) => {
            if view.way_out(start, false) {
                Vec::new()
            } else {
                vec!["no path, but there is no way out of the hazard either (no escape)".into()]
            }
        }
        Err(PlanError::NoPath { start: s, goal: g }) => {
            if (*s, *g) != (start, goal) {
                vec![format!(
                    "no path from {s:?} to {g:?}, but the query is {start:?} to {goal:?}"
                )]
            } else if view.connected(start, goal) {
                vec!["no path, but A*'s moves connect the start to the goal".into()]
            } else {
                Vec::new()
            }
        }
        Err(PlanError::NoEscape { start: s }) => {
            if *s != start || !view.lethal(start) {
                vec![format!(
                    "no escape from {s:?}, but the start {start:?} is not lethal"
                )]
            } else if view.way_out(start, false) {
                vec!["no escape, but a way out of the hazard exists".into()]
            } else {
                Vec::new()
            }
        }
        Err(e) => vec![format!("unexpected error: {e}")],
    }
}

/// What the run saw.
#[derive(Debug, Default)]
struct Tally {
    worlds: usize,
    queries: usize,
    /// Queries whose start was drawn in the hazard on purpose.
    starts_in_the_hazard: usize,
    plans: usize,
    escapes: usize,
    escapes_that_rise: usize,
    starts_in_an_obstacle: usize,
    goal_in_hazard: usize,
    no_path: usize,
    no_escape: usize,
    /// Worlds whose fields were compared, Bresenham against linear line of sight.
    sight_compared: usize,
    /// Worlds with a fire whose own footprint holds obstacle cells (a burning box).
    burning_boxes: usize,
    broken: usize,
}

impl Tally {
    fn count(&mut self, field: &Field, query: &Query, outcome: &Result<Plan, PlanError>) {
        self.queries += 1;
        self.starts_in_the_hazard += usize::from(query.start_kind == StartKind::InHazard);
        let start = field.spec.cell_of(query.start.x, query.start.y).unwrap();
        if field.obstacle[field.spec.index(start)] {
            self.starts_in_an_obstacle += 1;
        }
        match outcome {
            Ok(plan) => {
                self.plans += 1;
                self.escapes += usize::from(plan.escape);
                self.escapes_that_rise += usize::from(plan.escape_rises);
            }
            Err(PlanError::GoalInHazard { .. }) => self.goal_in_hazard += 1,
            Err(PlanError::NoPath { .. }) => self.no_path += 1,
            Err(PlanError::NoEscape { .. }) => self.no_escape += 1,
            Err(_) => {}
        }
    }
}

/// The heat flux and the occupancy of two fields differ somewhere (compared bit for bit).
fn fields_differ(a: &Field, b: &Field) -> Option<String> {
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let grids = [
        (
            "heat flux",
            bits(&a.heat_flux_w_m2) != bits(&b.heat_flux_w_m2),
        ),
        ("occupancy", bits(&a.occupancy) != bits(&b.occupancy)),
        ("inside of the fires", a.inside_fire != b.inside_fire),
        ("thermally lethal cells", a.heat_lethal != b.heat_lethal),
    ];
    let differ: Vec<&str> = grids
        .iter()
        .filter(|(_, d)| *d)
        .map(|(name, _)| *name)
        .collect();
    (!differ.is_empty())
        .then(|| format!("Bresenham and linear line of sight differ in the {differ:?}"))
}

/// Builds the world of `seed`, plans its queries and checks every outcome; returns the
/// failures, each with what it takes to reproduce it.
fn explore(seed: u64, tally: &mut Tally) -> Vec<String> {
    let world = World::random(seed);
    let mut heights = HeightGrid::new(world.spec);
    heights.insert(&world.lidar_points());
    let field = world.field(&heights, LineOfSight::Linear);
    let mut failures = Vec::new();
    let reproduce = |what: String| format!("FIREFIELD_SEED={seed}: {what}\n  world: {world:?}");
    tally.worlds += 1;
    if seed % BRESENHAM_EVERY == 0 {
        tally.sight_compared += 1;
        if let Some(what) = fields_differ(&world.field(&heights, LineOfSight::Bresenham), &field) {
            failures.push(reproduce(what));
        }
    }
    let burning_box = field
        .fires
        .iter()
        .any(|fire| !footprint::own_obstacle_cells(&field.spec, &field.obstacle, fire).is_empty());
    tally.burning_boxes += usize::from(burning_box);
    let map = world.cost_map(&field);
    for query in queries(&world, &field) {
        let outcome = map.plan(query.start, query.goal);
        tally.count(&field, &query, &outcome);
        let found = outcome_violations(&field, &query, &outcome);
        if !found.is_empty() {
            tally.broken += 1;
            failures.push(reproduce(format!(
                "{query:?}\n  {}\n  outcome: {outcome:?}",
                found.join("\n  ")
            )));
        }
    }
    failures
}

fn env_u64(name: &str) -> Option<u64> {
    let value = std::env::var(name).ok()?;
    Some(
        value
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("{name}={value} is not a number")),
    )
}

#[test]
fn every_plan_in_a_random_world_is_safe() {
    let single = env_u64("FIREFIELD_SEED");
    let seeds: Vec<u64> = match single {
        Some(seed) => vec![seed],
        None => (0..env_u64("FIREFIELD_WORLDS").unwrap_or(DEFAULT_WORLDS)).collect(),
    };
    let mut tally = Tally::default();
    let failures: Vec<String> = seeds
        .iter()
        .flat_map(|&seed| explore(seed, &mut tally))
        .collect();
    println!("{tally:#?}");
    assert!(
        failures.is_empty(),
        "{} failures in {} worlds ({tally:?}); the first ones:\n{}",
        failures.len(),
        tally.worlds,
        failures
            .iter()
            .take(8)
            .cloned()
            .collect::<Vec<_>>()
            .join("\n\n")
    );
    if single.is_some() {
        return;
    }
    // Not vacuous: most queries were planned, many of them escapes, and the line of sight
    // and the footprint rule were exercised.
    let share = |n: usize| n as f64 / tally.queries as f64;
    assert!(share(tally.plans) >= 0.5, "too few plans: {tally:?}");
    assert!(share(tally.escapes) >= 0.05, "too few escapes: {tally:?}");
    assert!(
        tally.sight_compared > 0 && tally.burning_boxes > 0,
        "{tally:?}"
    );
}

/// The first plan of the worlds from seed 0 on for which `wanted` holds, with its field.
fn first_plan(wanted: impl Fn(&Field, &Plan) -> bool) -> (Field, Plan, Cell, Cell) {
    for seed in 0..1000 {
        let world = World::random(seed);
        let mut heights = HeightGrid::new(world.spec);
        heights.insert(&world.lidar_points());
        let field = world.field(&heights, LineOfSight::Linear);
        let map = world.cost_map(&field);
        for query in queries(&world, &field) {
            let Ok(plan) = map.plan(query.start, query.goal) else {
                continue;
            };
            if wanted(&field, &plan) {
                let start = field.spec.cell_of(query.start.x, query.start.y).unwrap();
                let goal = field.spec.cell_of(query.goal.x, query.goal.y).unwrap();
                assert!(plan_violations(&field, &plan, start, goal).is_empty());
                return (field, plan, start, goal);
            }
        }
    }
    panic!("no world has the plan wanted");
}

/// Asserts that `plan` on `field` breaks a rule, and that one of the complaints says `what`.
fn assert_caught(field: &Field, plan: &Plan, (start, goal): (Cell, Cell), what: &str) {
    let found = plan_violations(field, plan, start, goal);
    assert!(
        found.iter().any(|f| f.contains(what)),
        "expected a complaint about {what:?}, got {found:#?}"
    );
}

#[test]
fn the_checks_catch_a_plan_that_breaks_a_rule() {
    // A plan out of the hazard with a diagonal move in its middle, for a robot of some radius.
    let (field, plan, start, goal) = first_plan(|field, plan| {
        !plan.escape
            && field.params.robot_radius_m() >= 0.1
            && plan.cells.len() >= 5
            && sides(plan.cells[1], plan.cells[2])[0].is_some()
    });
    let ends = (start, goal);
    let i = |c: Cell| field.spec.index(c);
    let middle = plan.cells[2];
    let mut walled = field.clone();
    walled.obstacle[i(middle)] = true;
    assert_caught(&walled, &plan, ends, "enters the geometric obstacle");
    let side = sides(plan.cells[1], plan.cells[2])[0].unwrap();
    let mut cornered = field.clone();
    cornered.occupancy[i(side)] = 1.0;
    assert_caught(&cornered, &plan, ends, "cuts a corner past the lethal cell");
    cornered.obstacle[i(side)] = true;
    assert_caught(&cornered, &plan, ends, "cuts a corner past the obstacle");
    let mut hot = field.clone();
    hot.heat_flux_w_m2[i(middle)] = (2.0 * View::new(&field).q_danger_w_m2) as f32;
    assert_caught(&hot, &plan, ends, "above q_danger");
    // An obstacle or a danger one cell beside the path: within the robot's radius.
    let beside = View::new(&field)
        .neighbours(middle)
        .find(|&c| (c.0 == middle.0 || c.1 == middle.1) && !plan.cells.contains(&c))
        .unwrap();
    let mut brushed = field.clone();
    brushed.obstacle[i(beside)] = true;
    assert_caught(
        &brushed,
        &plan,
        ends,
        "the robot's body reaches the obstacle",
    );
    let mut scorched = field.clone();
    scorched.inside_fire[i(beside)] = true;
    assert_caught(&scorched, &plan, ends, "the robot's body reaches");
    let mut skipped = plan.clone();
    skipped.cells.remove(2);
    assert_caught(&field, &skipped, ends, "is not a move");

    // A downhill escape with at least two cells in the hazard and a way on after its exit.
    let (field, plan, start, goal) = first_plan(|_, plan| {
        plan.escape
            && !plan.escape_rises
            && plan
                .escape_exit
                .is_some_and(|exit| exit >= 2 && exit + 1 < plan.cells.len())
    });
    let ends = (start, goal);
    let i = |c: Cell| field.spec.index(c);
    let exit = plan.escape_exit.unwrap();
    let mut walled = field.clone();
    walled.obstacle[i(plan.cells[1])] = true;
    assert_caught(&walled, &plan, ends, "enters the geometric obstacle");
    let mut uphill = field.clone();
    uphill.heat_flux_w_m2[i(plan.cells[1])] = uphill.heat_flux_w_m2[i(start)] + 1000.0;
    assert_caught(&uphill, &plan, ends, "the flux rises in the hazard");
    assert_caught(&uphill, &plan, ends, "its cells'");
    let mut lethal_after = field.clone();
    lethal_after.occupancy[i(plan.cells[exit + 1])] = 1.0;
    assert_caught(&lethal_after, &plan, ends, "it is lethal");
    let mut early = field.clone();
    early.occupancy[i(plan.cells[1])] = 0.5;
    assert_caught(&early, &plan, ends, "out of the hazard at cell 1");
    let mut false_rise = plan.clone();
    false_rise.escape_rises = true;
    assert_caught(&field, &false_rise, ends, "a downhill way out exists");
}

#[test]
fn the_checks_catch_an_escape_that_is_not_the_lowest_way_out() {
    // A corridor, the start in a hazard between two ways out: left, the way of peak 200 W/m²,
    // right, downhill too but of peak 250 W/m². An escape to the right is not the lowest.
    let spec = GridSpec::new(7, 1, RESOLUTION_M, 0.0, 0.0).unwrap();
    let corridor = Field {
        spec,
        params: FieldParams::new(Caution::default(), H_ROBOT_M, 0.0).unwrap(),
        ground_m: Some(0.0),
        obstacle: vec![false; 7],
        inflated: vec![false; 7],
        heat_flux_w_m2: vec![0.0, 100.0, 200.0, 300.0, 250.0, 240.0, 0.0],
        inside_fire: vec![false; 7],
        heat_lethal: vec![false; 7],
        heat_inflated: vec![false; 7],
        occupancy: vec![0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0],
        fires: Vec::new(),
    };
    let right = Plan {
        cells: vec![(0, 3), (0, 4), (0, 5), (0, 6)],
        cost: 0.0,
        length_m: 3.0 * RESOLUTION_M,
        expanded: 0,
        escape: true,
        escape_exit: Some(3),
        escape_peak_w_m2: Some(250.0),
        escape_rises: false,
    };
    assert_caught(
        &corridor,
        &right,
        ((0, 3), (0, 6)),
        "the lowest of the ways out Some(200.0)",
    );
    let left = Plan {
        cells: vec![(0, 3), (0, 2), (0, 1), (0, 0)],
        escape_peak_w_m2: Some(200.0),
        ..right
    };
    assert!(plan_violations(&corridor, &left, (0, 3), (0, 0)).is_empty());
}
