//! The tests of `plan`.

use super::*;
use nalgebra::Point2;
use proptest::prelude::*;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// A plain Dijkstra on the same graph (docs/method.md), written independently of the A* above.
fn dijkstra(spec: &GridSpec, occupancy: &[f32], beta: f64, start: Cell, goal: Cell) -> Option<f64> {
    let w = spec.width() as i64;
    let h = spec.height() as i64;
    let cost = |r: i64, c: i64| -> Option<f64> {
        if r < 0 || c < 0 || r >= h || c >= w {
            return None;
        }
        let o = f64::from(occupancy[(r * w + c) as usize]);
        (o < 1.0).then_some(1.0 + beta * o)
    };
    let mut dist = vec![f64::INFINITY; spec.len()];
    let mut done = vec![false; spec.len()];
    let s = spec.index(start);
    dist[s] = 0.0;
    loop {
        // O(n²) selection: slow and obviously right.
        let mut best = None;
        for i in 0..spec.len() {
            if !done[i] && dist[i].is_finite() && best.is_none_or(|b: usize| dist[i] < dist[b]) {
                best = Some(i);
            }
        }
        let u = best?;
        if u == spec.index(goal) {
            return Some(dist[u]);
        }
        done[u] = true;
        let (r, c) = ((u / spec.width()) as i64, (u % spec.width()) as i64);
        for dr in -1..=1 {
            for dc in -1..=1 {
                if dr == 0 && dc == 0 {
                    continue;
                }
                let Some(cv) = cost(r + dr, c + dc) else {
                    continue;
                };
                let len = if dr != 0 && dc != 0 {
                    if cost(r + dr, c).is_none() || cost(r, c + dc).is_none() {
                        continue;
                    }
                    spec.resolution_m() * 2f64.sqrt()
                } else {
                    spec.resolution_m()
                };
                let v = ((r + dr) * w + (c + dc)) as usize;
                dist[v] = dist[v].min(dist[u] + len * cv);
            }
        }
    }
}

// The A* as it was first written (std's binary heap, deeper entries first among equal f),
// kept to prove that the faster one finds plans as good.
#[derive(Debug, Clone, Copy, PartialEq)]
struct RefOpen {
    f: f64,
    g: f64,
    index: usize,
}

impl Eq for RefOpen {}

impl Ord for RefOpen {
    fn cmp(&self, other: &Self) -> Ordering {
        // Min-heap on f; among equal f, the deeper node (larger g) first.
        other
            .f
            .total_cmp(&self.f)
            .then_with(|| self.g.total_cmp(&other.g))
    }
}

impl PartialOrd for RefOpen {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// The cells from start to goal by the parent links, and the path's length.
fn ref_trace_back(
    spec: &GridSpec,
    parent: &[usize],
    start: usize,
    goal: usize,
) -> (Vec<Cell>, f64) {
    let res = spec.resolution_m();
    let mut cells = vec![spec.cell(goal)];
    let mut at = goal;
    let mut length_m = 0.0;
    while at != start {
        let p = parent[at];
        let (a, b) = (spec.cell(at), spec.cell(p));
        length_m += if a.0 != b.0 && a.1 != b.1 {
            res * std::f64::consts::SQRT_2
        } else {
            res
        };
        cells.push(b);
        at = p;
    }
    cells.reverse();
    (cells, length_m)
}

/// A* with the octile heuristic on per-cell costs (per metre).
fn reference_astar(
    spec: &GridSpec,
    cost: &[f64],
    start: Cell,
    goal: Cell,
    escape: bool,
) -> Result<Plan, PlanError> {
    let res = spec.resolution_m();
    let diagonal = res * std::f64::consts::SQRT_2;
    let heuristic = |(r, c): Cell| {
        let dr = r.abs_diff(goal.0) as f64;
        let dc = c.abs_diff(goal.1) as f64;
        res * (dr.max(dc) + (std::f64::consts::SQRT_2 - 1.0) * dr.min(dc))
    };
    let n = spec.len();
    let (w, h) = (spec.width(), spec.height());
    let mut g = vec![f64::INFINITY; n];
    let mut parent = vec![usize::MAX; n];
    let mut closed = vec![false; n];
    let mut open = BinaryHeap::new();
    let start_index = spec.index(start);
    let goal_index = spec.index(goal);
    g[start_index] = 0.0;
    open.push(RefOpen {
        f: heuristic(start),
        g: 0.0,
        index: start_index,
    });
    let mut expanded = 0usize;
    while let Some(RefOpen {
        g: g_here, index, ..
    }) = open.pop()
    {
        if closed[index] {
            continue;
        }
        closed[index] = true;
        expanded += 1;
        if index == goal_index {
            break;
        }
        let (r, c) = (index / w, index % w);
        // Each candidate move: passable target, not closed, cheaper than known.
        let mut relax = |j: usize, nr: usize, nc: usize, step: f64| {
            if closed[j] {
                return;
            }
            let candidate = g_here + step * cost[j];
            if candidate < g[j] {
                g[j] = candidate;
                parent[j] = index;
                open.push(RefOpen {
                    f: candidate + heuristic((nr, nc)),
                    g: candidate,
                    index: j,
                });
            }
        };
        let passable = |j: usize| cost[j].is_finite();
        let north = r + 1 < h && passable(index + w);
        let south = r > 0 && passable(index - w);
        let east = c + 1 < w && passable(index + 1);
        let west = c > 0 && passable(index - 1);
        if north {
            relax(index + w, r + 1, c, res);
        }
        if south {
            relax(index - w, r - 1, c, res);
        }
        if east {
            relax(index + 1, r, c + 1, res);
        }
        if west {
            relax(index - 1, r, c - 1, res);
        }
        // A diagonal needs both cells it cuts past to be passable (which also keeps it on the grid).
        if north && east && passable(index + w + 1) {
            relax(index + w + 1, r + 1, c + 1, diagonal);
        }
        if north && west && passable(index + w - 1) {
            relax(index + w - 1, r + 1, c - 1, diagonal);
        }
        if south && east && passable(index - w + 1) {
            relax(index - w + 1, r - 1, c + 1, diagonal);
        }
        if south && west && passable(index - w - 1) {
            relax(index - w - 1, r - 1, c - 1, diagonal);
        }
    }
    if !closed[goal_index] {
        return Err(PlanError::NoPath { start, goal });
    }
    let (cells, length_m) = ref_trace_back(spec, &parent, start_index, goal_index);
    Ok(Plan {
        cells,
        cost: g[goal_index],
        length_m,
        expanded,
        escape,
        escape_exit: None,
        escape_peak_w_m2: None,
        escape_rises: false,
    })
}

fn walled_costs(seed: u64, w: usize, h: usize) -> (GridSpec, Vec<f64>) {
    let spec = GridSpec::new(w, h, 0.1, 0.0, 0.0).unwrap();
    let mut rng = crate::rng::SplitMix64::new(seed);
    let mut occ: Vec<f32> = (0..spec.len())
        .map(|i| {
            let (r, c) = spec.cell(i);
            // Heat bumps and a few plateaus of equal cost, where ties abound.
            let bump = ((r as f64 * 0.13).sin() * (c as f64 * 0.07).cos()).max(0.0);
            if (r / 17 + c / 23) % 3 == 0 {
                0.0
            } else {
                bump as f32 * 0.8
            }
        })
        .collect();
    for _ in 0..(w * h / 400).max(3) {
        let (r0, c0) = (
            (rng.unit() * h as f64) as usize,
            (rng.unit() * w as f64) as usize,
        );
        let len = 3 + (rng.unit() * 0.4 * w.min(h) as f64) as usize;
        let vertical = rng.unit() < 0.5;
        for t in 0..len {
            let (r, c) = if vertical { (r0 + t, c0) } else { (r0, c0 + t) };
            if r < h && c < w {
                occ[r * w + c] = 1.0;
            }
        }
    }
    let map = CostMap::new(spec, occ, 10.0).unwrap();
    (spec, map.costs().to_vec())
}

/// `got` is as good as the reference's plan `want`: the same outcome, the same optimal cost
/// (to 1e-9, relative), and a path from start to goal of 8-connected moves through passable
/// cells, no diagonal cutting past an impassable cell, that costs what the plan says.
fn assert_equally_good(
    spec: &GridSpec,
    cost: &[f64],
    got: &Result<Plan, PlanError>,
    want: &Result<Plan, PlanError>,
    what: &str,
) {
    let (got, want) = match (got, want) {
        (Ok(got), Ok(want)) => (got, want),
        (Err(a), Err(b)) => {
            assert_eq!(a, b, "{what}");
            return;
        }
        _ => panic!("{what}: {got:?} vs the reference {want:?}"),
    };
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1e-300);
    assert!(
        close(got.cost, want.cost),
        "{what}: cost {} vs {}",
        got.cost,
        want.cost
    );
    assert_eq!(got.cells.first(), want.cells.first(), "{what}");
    assert_eq!(got.cells.last(), want.cells.last(), "{what}");
    assert_eq!(got.escape, want.escape, "{what}");
    let passable = |r: usize, c: usize| cost[spec.index((r, c))].is_finite();
    let (mut total, mut length) = (0.0, 0.0);
    for pair in got.cells.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        assert!(
            a.0.abs_diff(b.0) <= 1 && a.1.abs_diff(b.1) <= 1 && a != b,
            "{what}: {a:?} -> {b:?} is not a move"
        );
        assert!(passable(b.0, b.1), "{what}: {b:?} is lethal");
        let step = if a.0 != b.0 && a.1 != b.1 {
            assert!(
                passable(a.0, b.1) && passable(b.0, a.1),
                "{what}: {a:?} -> {b:?} cuts a corner"
            );
            spec.resolution_m() * std::f64::consts::SQRT_2
        } else {
            spec.resolution_m()
        };
        total += step * cost[spec.index(b)];
        length += step;
    }
    assert!(
        close(total, got.cost),
        "{what}: path costs {total}, plan says {}",
        got.cost
    );
    assert!(
        close(length, got.length_m) || got.cells.len() == 1,
        "{what}"
    );
}

#[test]
fn the_faster_astar_returns_plans_as_good_as_the_reference_and_always_the_same() {
    // One workspace for every search, through grids of four sizes: each plan is also the one a
    // fresh workspace gives.
    let mut kept = SearchWorkspace::new();
    for (seed, w, h) in [(1, 200, 200), (2, 120, 80), (3, 57, 91), (4, 300, 40)] {
        let (spec, mut cost) = walled_costs(seed, w, h);
        let corners = [
            (0, 0),
            (h - 1, w - 1),
            (0, w - 1),
            (h - 1, 0),
            (h / 2, w / 3),
        ];
        for &s in &corners {
            for &t in &corners {
                cost[spec.index(s)] = 1.0;
                cost[spec.index(t)] = 1.0;
                let got = astar(&spec, &cost, s, t, false, &mut kept);
                let want = reference_astar(&spec, &cost, s, t, false);
                let what = format!("seed {seed}, {s:?} -> {t:?}");
                assert_equally_good(&spec, &cost, &got, &want, &what);
                // Deterministic: the very same plan again, from a fresh workspace.
                let fresh = astar(&spec, &cost, s, t, false, &mut SearchWorkspace::new());
                assert_eq!(got, fresh, "{what}");
            }
        }
    }
    // Uniform cost: a plateau of ties everywhere.
    let spec = GridSpec::new(64, 48, 0.1, 0.0, 0.0).unwrap();
    let cost = vec![1.0; spec.len()];
    let got = astar(&spec, &cost, (0, 0), (47, 63), false, &mut kept);
    let want = reference_astar(&spec, &cost, (0, 0), (47, 63), false);
    assert_equally_good(&spec, &cost, &got, &want, "uniform");
    // Deeper entries first among ties: the plateau is crossed without flooding it.
    assert!(got.unwrap().expanded <= want.unwrap().expanded * 2);
}

/// The open list as A* uses it, against a plain list of every entry: each pop takes the least
/// key (pushed keys raised to the last popped one), the last pushed among equal keys, and an
/// entry of a closed cell is skipped by the caller. The open list drops such entries when it
/// meets them in a refill; the entries of open cells must come off in the same order (so plans
/// stay the same to the cell), whatever the keys' spread and ties.
#[test]
fn the_open_list_drops_closed_cells_without_changing_the_order() {
    let mut rng = crate::rng::SplitMix64::new(17);
    // Entries of closed cells met in the plain list: what the open list may drop.
    let mut stale = 0;
    for round in 0..300 {
        let cells = 8 + (rng.next_u64() % 200) as usize;
        let mut list = OpenList::default();
        // (key, order pushed, cell) of every entry pushed and not taken off.
        let mut plain: Vec<(u64, usize, u32)> = Vec::new();
        let mut closed = vec![false; cells];
        let (mut pushed, mut last) = (0usize, 0u64);
        let mut push = |list: &mut OpenList,
                        plain: &mut Vec<(u64, usize, u32)>,
                        f: f64,
                        cell: u32,
                        last: u64| {
            list.push(f, cell, 0);
            plain.push((order_key(f).max(last), pushed, cell));
            pushed += 1;
        };
        push(&mut list, &mut plain, 1.0, 0, last);
        let mut live_pops = 0;
        loop {
            let mut got = list.pop(|index| closed[index as usize]);
            // The plain list's next live entry: least key, then last pushed.
            let want = loop {
                let Some(at) = (0..plain.len()).min_by(|&a, &b| {
                    plain[a]
                        .0
                        .cmp(&plain[b].0)
                        .then(plain[b].1.cmp(&plain[a].1))
                }) else {
                    break None;
                };
                let entry = plain.swap_remove(at);
                if !closed[entry.2 as usize] {
                    break Some(entry);
                }
                stale += 1;
            };
            // The caller skips what a pop from bucket 0 may still give of a closed cell.
            while got.is_some_and(|e| closed[e.index as usize]) {
                got = list.pop(|index| closed[index as usize]);
            }
            assert_eq!(
                got.map(|e| (e.key, e.index)),
                want.map(|(key, _, cell)| (key, cell)),
                "round {round}, live pop {live_pops}"
            );
            let Some((key, _, cell)) = want else {
                break;
            };
            live_pops += 1;
            closed[cell as usize] = true;
            last = key;
            // Children: ties, near ties (a few ulps below, raised), small and large steps.
            for _ in 0..(rng.next_u64() % 6) {
                let child = (rng.next_u64() % cells as u64) as u32;
                if closed[child as usize] {
                    continue;
                }
                let parent_f = order_key_inverse(key);
                let f = match rng.next_u64() % 5 {
                    0 => parent_f,
                    1 => f64::from_bits(parent_f.to_bits() - rng.next_u64() % 4),
                    2 => parent_f + 0.1,
                    3 => parent_f + 0.1 * std::f64::consts::SQRT_2,
                    _ => parent_f + rng.range(0.0, 5.0),
                };
                push(&mut list, &mut plain, f, child, last);
            }
        }
    }
    // The rounds gave the open list entries of closed cells to drop, as A* does.
    assert!(stale > 1000, "{stale} entries of closed cells");
}

/// The `f64` of an [`order_key`] of a positive number.
fn order_key_inverse(key: u64) -> f64 {
    f64::from_bits(key ^ (1 << 63))
}

#[test]
fn plans_from_the_occupancy_are_as_good_as_the_reference_on_the_costs() {
    let mut rng = crate::rng::SplitMix64::new(99);
    for (w, h, beta) in [(150, 110, 10.0), (64, 64, 0.0), (91, 37, 3.7)] {
        let spec = GridSpec::new(w, h, 0.1, 0.0, 0.0).unwrap();
        let occupancy: Vec<f32> = (0..spec.len())
            .map(|i| {
                let (r, c) = spec.cell(i);
                let x = rng.unit();
                if x < 0.08 {
                    1.0
                } else if (r / 9 + c / 13) % 2 == 0 {
                    0.0
                } else {
                    (x * x) as f32
                }
            })
            .collect();
        let map = CostMap::new(spec, occupancy, beta).unwrap();
        let cells = [(0, 0), (h - 1, w - 1), (h / 2, 1), (3, w - 2)];
        for &s in &cells {
            for &t in &cells {
                if map.is_lethal(s) || map.is_lethal(t) {
                    continue;
                }
                let got = map.plan_cells(s, t);
                let want = reference_astar(&spec, map.costs(), s, t, false);
                let what = format!("{w}x{h}, {s:?} -> {t:?}");
                assert_equally_good(&spec, map.costs(), &got, &want, &what);
            }
        }
    }
}

fn free(n: usize) -> (GridSpec, Vec<f32>) {
    (
        GridSpec::new(n, n, 0.1, 0.0, 0.0).unwrap(),
        vec![0.0; n * n],
    )
}

#[test]
fn straight_and_diagonal_costs() {
    let (spec, occ) = free(10);
    let map = CostMap::new(spec, occ, 10.0).unwrap();
    let p = map.plan_cells((0, 0), (0, 9)).unwrap();
    assert!((p.cost - 0.9).abs() < 1e-12 && (p.length_m - 0.9).abs() < 1e-12);
    assert_eq!(p.cells.len(), 10);
    let p = map.plan_cells((0, 0), (9, 9)).unwrap();
    assert!((p.cost - 0.9 * 2f64.sqrt()).abs() < 1e-12);
    let p = map.plan_cells((3, 3), (3, 3)).unwrap();
    assert_eq!((p.cells.len(), p.cost), (1, 0.0));
}

#[test]
fn diagonals_do_not_cut_corners() {
    // . #
    // # .   : the two free cells touch only diagonally, past two walls.
    let spec = GridSpec::new(2, 2, 1.0, 0.0, 0.0).unwrap();
    let map = CostMap::new(spec, vec![0.0, 1.0, 1.0, 0.0], 1.0).unwrap();
    assert!(matches!(
        map.plan_cells((0, 0), (1, 1)),
        Err(PlanError::NoPath { .. })
    ));
}

#[test]
fn entering_a_cell_costs_its_occupancy() {
    let spec = GridSpec::new(3, 1, 1.0, 0.0, 0.0).unwrap();
    let map = CostMap::new(spec, vec![0.9, 0.5, 0.0], 10.0).unwrap();
    // Start's own cost is not paid: 1·(1 + 5) + 1·1.
    let p = map.plan_cells((0, 0), (0, 2)).unwrap();
    assert!((p.cost - 7.0).abs() < 1e-12);
}

#[test]
fn errors_have_distinct_statuses() {
    let (spec, mut occ) = free(10);
    occ[spec.index((5, 5))] = 1.0;
    let map = CostMap::new(spec, occ, 10.0).unwrap();
    let goal_lethal = map
        .plan(Point2::new(0.05, 0.05), Point2::new(0.55, 0.55))
        .unwrap_err();
    assert_eq!(goal_lethal.status(), "goal_in_hazard");
    assert_eq!(
        map.plan(Point2::new(-1.0, 0.0), Point2::new(0.05, 0.05))
            .unwrap_err()
            .status(),
        "start_outside_map"
    );
    assert_eq!(
        map.plan(Point2::new(0.05, 0.05), Point2::new(5.0, 0.0))
            .unwrap_err()
            .status(),
        "goal_outside_map"
    );
    assert_eq!(
        map.plan(Point2::new(f64::NAN, 0.0), Point2::new(0.05, 0.05))
            .unwrap_err()
            .status(),
        "invalid_input"
    );
    assert!(CostMap::new(spec, vec![0.0; 3], 1.0).is_err());
    assert!(CostMap::new(spec, vec![f32::NAN; 100], 1.0).is_err());
    assert!(CostMap::new(spec, vec![0.0; 100], -1.0).is_err());
}

#[test]
fn a_lethal_start_gets_an_escape_plan() {
    // A lethal blob of heat around the start, hottest at its centre; the goal beyond it.
    let (spec, mut occ) = free(20);
    let mut flux = vec![0.0f32; spec.len()];
    for r in 5..10 {
        for c in 5..10 {
            occ[spec.index((r, c))] = 1.0;
            let d = r.abs_diff(7).max(c.abs_diff(7)) as f32;
            flux[spec.index((r, c))] = 5000.0 - 1000.0 * d;
        }
    }
    let no_walls = vec![false; spec.len()];
    let blind = CostMap::new(spec, occ.clone(), 10.0).unwrap();
    assert!(matches!(
        blind.plan_cells((7, 7), (7, 19)),
        Err(PlanError::EscapeUnknown { start: (7, 7) })
    ));
    let map = blind.with_hazard(no_walls.clone(), flux.clone()).unwrap();
    let p = map.plan_cells((7, 7), (7, 19)).unwrap();
    assert!(p.escape);
    assert!(!p.escape_rises);
    assert_eq!(p.cells.first(), Some(&(7, 7)));
    assert_eq!(p.cells.last(), Some(&(7, 19)));
    // It leaves the blob by the shortest way (two cells to the right) and never re-enters.
    let lethal_steps = p
        .cells
        .iter()
        .filter(|&&c| occ[spec.index(c)] >= 1.0)
        .count();
    assert_eq!(lethal_steps, 3);
    assert_eq!(p.escape_exit, Some(3));
    // Its peak is the first cell it enters, the coolest of the start's neighbours.
    assert_eq!(p.escape_peak_w_m2, Some(4000.0));
    // A wall of other lethal cells that is not connected to the start still blocks.
    let mut occ2 = occ;
    for r in 0..20 {
        occ2[spec.index((r, 15))] = 1.0;
    }
    let map = CostMap::new(spec, occ2, 10.0)
        .unwrap()
        .with_hazard(no_walls, flux)
        .unwrap();
    assert!(matches!(
        map.plan_cells((7, 7), (7, 19)),
        Err(PlanError::NoPath { .. })
    ));
}

/// The cost map of a fire-aware grid: `fires` on a `size_m` map at 0.1 m centred on the
/// origin, with obstacle cells `walls`, at caution `caution`.
fn fire_map(size_m: f64, walls: &[bool], fires: &[crate::fire::Fire], caution: f64) -> CostMap {
    use crate::field::{LineOfSight, blend_occupancy, heat_flux};
    let spec = GridSpec::square(size_m, 0.1, None).unwrap();
    let walls = if walls.is_empty() {
        vec![false; spec.len()]
    } else {
        walls.to_vec()
    };
    let (flux, inside) = heat_flux(&spec, &walls, fires, LineOfSight::Bresenham);
    let q_danger = crate::fire::q_danger_w_m2(caution);
    let occ = blend_occupancy(&walls, &flux, &inside, q_danger);
    CostMap::new(spec, occ, 10.0)
        .unwrap()
        .with_hazard(walls, flux)
        .unwrap()
}

/// The heat flux along a plan's escape never rises, and it enters no obstacle.
fn assert_downhill(map: &CostMap, p: &Plan) {
    let hazard = map.hazard.as_ref().unwrap();
    let exit = p.escape_exit.unwrap();
    for pair in p.cells[..=exit].windows(2) {
        let (a, b) = (map.spec.index(pair[0]), map.spec.index(pair[1]));
        assert!(!hazard.is_obstacle(b), "into an obstacle at {:?}", pair[1]);
        if map.is_lethal(pair[1]) {
            assert!(
                hazard.heat_flux_w_m2(b) <= hazard.heat_flux_w_m2(a),
                "uphill {pair:?}"
            );
        }
    }
    for &c in &p.cells {
        assert!(!hazard.is_obstacle(map.spec.index(c)), "obstacle at {c:?}");
    }
}

#[test]
fn an_escape_beside_a_fire_leaves_downhill_and_goes_around() {
    // 78.5 kW at the origin, caution 3 (q_danger 833 W/m², safe distance 1.62 m); the robot
    // at (-1, 0) in its hazard, the goal at (1.8, 0) beyond the fire.
    let fire = crate::fire::Fire::from_power(0.0, 0.0, 78_500.0).unwrap();
    let map = fire_map(10.0, &[], &[fire], 3.0);
    let p = map
        .plan(Point2::new(-1.0, 0.0), Point2::new(1.8, 0.0))
        .unwrap();
    assert!(p.escape && !p.escape_rises);
    assert_downhill(&map, &p);
    let spec = map.spec;
    let closest = p
        .cells
        .iter()
        .map(|&c| {
            let centre = spec.centre(c);
            centre.x.hypot(centre.y)
        })
        .fold(f64::INFINITY, f64::min);
    // Never nearer the fire than where it stood (it was 0.07 m from the centre before).
    assert!(closest >= 0.95, "closest {closest}");
    // And out of the hazard it keeps the safe distance.
    let exit = p.escape_exit.unwrap();
    for &c in &p.cells[exit..] {
        assert!(!map.is_lethal(c));
    }
}

#[test]
fn an_escape_never_crosses_a_wall() {
    // The fire of the last test, and a wall along x = -1.3 from y = -2 to 2 right behind
    // the robot at (-1.1, 0): its shadow is the nearest cool place, and it is on the far side.
    let fire = crate::fire::Fire::from_power(0.0, 0.0, 78_500.0).unwrap();
    let spec = GridSpec::square(10.0, 0.1, None).unwrap();
    let mut walls = vec![false; spec.len()];
    for (i, wall) in walls.iter_mut().enumerate() {
        let centre = spec.centre(spec.cell(i));
        *wall = (-1.4..-1.2).contains(&centre.x) && centre.y.abs() < 2.0;
    }
    let map = fire_map(10.0, &walls, &[fire], 3.0);
    let p = map
        .plan(Point2::new(-1.1, 0.0), Point2::new(-3.0, 0.0))
        .unwrap();
    assert!(p.escape);
    assert_downhill(&map, &p);
}

#[test]
fn between_fires_with_no_way_downhill_the_escape_takes_the_lowest_peak() {
    // Three fires around the robot: the flux has a minimum where it stands, above q_danger.
    let fires: Vec<_> = [0.0f64, 120.0, 240.0]
        .iter()
        .map(|a| {
            let (s, c) = a.to_radians().sin_cos();
            crate::fire::Fire::from_power(1.2 * c, 1.2 * s, 150_000.0).unwrap()
        })
        .collect();
    let map = fire_map(12.0, &[], &fires, 1.0);
    let start = map.spec.cell_of(0.0, 0.0).unwrap();
    assert!(map.is_lethal(start));
    let p = map.plan(Point2::origin(), Point2::new(5.0, 5.0)).unwrap();
    assert!(p.escape && p.escape_rises);
    // Out between two fires, not through one: never inside a fire's hemisphere.
    for &c in &p.cells {
        let centre = map.spec.centre(c);
        assert!(
            fires.iter().all(|f| !f.contains(centre.x, centre.y)),
            "inside a fire at {c:?}"
        );
    }
}

#[test]
fn a_robot_walled_in_by_heat_and_walls_has_no_escape() {
    let (spec, mut occ) = free(9);
    let mut walls = vec![false; spec.len()];
    let mut flux = vec![0.0f32; spec.len()];
    for r in 0..9 {
        for c in 0..9 {
            let i = spec.index((r, c));
            let ring = r.abs_diff(4).max(c.abs_diff(4));
            if ring <= 2 {
                occ[i] = 1.0;
                flux[i] = 3000.0;
            }
            walls[i] = ring == 2;
        }
    }
    let map = CostMap::new(spec, occ, 10.0)
        .unwrap()
        .with_hazard(walls, flux)
        .unwrap();
    let e = map.plan_cells((4, 4), (0, 0)).unwrap_err();
    assert!(matches!(e, PlanError::NoEscape { start: (4, 4) }), "{e}");
    assert_eq!(e.status(), "no_path");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn astar_equals_dijkstra_on_random_grids(
        w in 2usize..14, h in 2usize..14,
        cells in proptest::collection::vec(prop_oneof![3 => 0.0f32..1.0, 1 => Just(1.0f32)], 14 * 14),
        beta in 0.0f64..20.0,
        s in (0usize..14, 0usize..14), t in (0usize..14, 0usize..14),
    ) {
        let spec = GridSpec::new(w, h, 0.1, 0.0, 0.0).unwrap();
        let mut occ = cells[..w * h].to_vec();
        let start = (s.0 % h, s.1 % w);
        let goal = (t.0 % h, t.1 % w);
        occ[spec.index(start)] = 0.0;
        occ[spec.index(goal)] = 0.0;
        let map = CostMap::new(spec, occ.clone(), beta).unwrap();
        let reference = dijkstra(&spec, &occ, beta, start, goal);
        match (map.plan_cells(start, goal), reference) {
            (Ok(plan), Some(best)) => {
                prop_assert!((plan.cost - best).abs() <= 1e-9 * best.max(1.0), "{} vs {}", plan.cost, best);
                // The path is connected, passable and costs what it claims.
                let mut total = 0.0;
                for pair in plan.cells.windows(2) {
                    let (a, b) = (pair[0], pair[1]);
                    prop_assert!(a.0.abs_diff(b.0) <= 1 && a.1.abs_diff(b.1) <= 1 && a != b);
                    let o = f64::from(occ[spec.index(b)]);
                    prop_assert!(o < 1.0);
                    let len = if a.0 != b.0 && a.1 != b.1 { 0.1 * 2f64.sqrt() } else { 0.1 };
                    total += len * (1.0 + beta * o);
                }
                prop_assert!((total - plan.cost).abs() <= 1e-9 * total.max(1.0));
            }
            (Err(PlanError::NoPath { .. }), None) => {}
            (got, want) => prop_assert!(false, "A* {got:?}, Dijkstra {want:?}"),
        }
    }
}
