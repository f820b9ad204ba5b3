use super::*;
use crate::msg::{GridSpec, Header};
use crate::{RobotId, Validate};

fn spec(width: u32, height: u32) -> GridSpec {
    GridSpec {
        width,
        height,
        resolution_m: 0.1,
        origin_x_m: -5.0,
        origin_y_m: 2.5,
    }
}

fn occupancy(stamp_ns: u64, width: u32, height: u32, cells: Vec<u8>) -> Grid {
    let spot = RobotId::new("spot1").unwrap();
    Grid::occupancy_from_u8(Header::map(stamp_ns, &spot), spec(width, height), cells).unwrap()
}

fn flux(stamp_ns: u64, width: u32, height: u32, values: &[f32]) -> Grid {
    let spot = RobotId::new("spot1").unwrap();
    Grid::heat_flux_from_f32(Header::map(stamp_ns, &spot), spec(width, height), values).unwrap()
}

/// 1024 × 1024 occupancy (1 MiB), all free.
fn big(stamp_ns: u64) -> Grid {
    occupancy(stamp_ns, 1024, 1024, vec![0; 1024 * 1024])
}

fn set(grid: &mut Grid, stamp_ns: u64, cells: &[(usize, usize, u8)]) {
    grid.stamp_ns = stamp_ns;
    for &(row, col, value) in cells {
        grid.data[row * grid.width as usize + col] = value;
    }
}

#[test]
fn the_window_bounds_every_changed_cell_and_nothing_more() {
    let a = occupancy(1, 6, 5, vec![0; 30]);
    let mut b = a.clone();
    assert_eq!(changed_window(&a, &b), None);
    set(&mut b, 2, &[(1, 4, 9), (3, 2, 7)]);
    assert_eq!(
        changed_window(&a, &b),
        Some(Window {
            col: 2,
            row: 1,
            width: 3,
            height: 3
        })
    );
    // f32 cells: compared four bytes at a time, in cells.
    let mut values = vec![0.5_f32; 12];
    let f = flux(1, 4, 3, &values);
    values[7] = 1.5; // row 1, col 3
    let g = flux(2, 4, 3, &values);
    assert_eq!(
        changed_window(&f, &g),
        Some(Window {
            col: 3,
            row: 1,
            width: 1,
            height: 1
        })
    );
    // Another geometry: no window, the grid is new.
    let other = occupancy(2, 5, 6, vec![0; 30]);
    assert_eq!(changed_window(&a, &other), None);
}

#[test]
fn small_grids_and_large_changes_go_in_full() {
    // The paper's 200 × 200 heat flux: 160 kB, under the threshold.
    let values = vec![1.0_f32; 200 * 200];
    let a = flux(1, 200, 200, &values);
    let mut changed = values.clone();
    changed[0] = 2.0;
    assert!(window_update(&a, &flux(2, 200, 200, &changed)).is_none());
    // A change over half the grid.
    let a = big(1);
    let mut b = a.clone();
    set(&mut b, 2, &[(0, 0, 1), (600, 1023, 1)]);
    assert!(window_update(&a, &b).is_none());
    // Under half: an update.
    let mut c = a.clone();
    set(&mut c, 2, &[(0, 0, 1), (400, 1023, 1)]);
    let update = window_update(&a, &c).unwrap();
    assert_eq!(
        update.window(),
        Window {
            col: 0,
            row: 0,
            width: 1024,
            height: 401
        }
    );
    assert_eq!(update.base_stamp_ns, 1);
    update.validate().unwrap();
}

#[test]
fn the_encoder_sends_updates_only_on_a_unique_later_base() {
    let mut encoder = GridEncoder::default();
    let a = big(10);
    assert_eq!(encoder.encode(a.clone()), Encoded::Full);
    let mut b = a.clone();
    set(&mut b, 11, &[(5, 5, 254)]);
    let Encoded::Update(u) = encoder.encode(b.clone()) else {
        panic!("one cell changed")
    };
    assert_eq!(
        (u.base_stamp_ns, u.stamp_ns, u.data.as_slice()),
        (10, 11, &[254_u8][..])
    );
    assert_eq!(encoder.last(), Some(&b));
    // The same stamp again: in full, and the next one too (its base's stamp is not unique).
    let mut c = b.clone();
    set(&mut c, 11, &[(6, 6, 254)]);
    assert_eq!(encoder.encode(c.clone()), Encoded::Full);
    let mut d = c.clone();
    set(&mut d, 12, &[(7, 7, 254)]);
    assert_eq!(encoder.encode(d.clone()), Encoded::Full);
    let mut e = d.clone();
    set(&mut e, 13, &[(8, 8, 254)]);
    assert!(matches!(encoder.encode(e), Encoded::Update(_)));
    // A stamp that goes back: in full.
    let mut f = d;
    set(&mut f, 5, &[(9, 9, 254)]);
    assert_eq!(encoder.encode(f), Encoded::Full);
}

#[test]
fn the_window_encoder_decides_as_the_grid_encoder_from_the_changed_window() {
    // The same grids through both: the same decisions and updates, the window encoder
    // told only the changed cells' bounding box.
    type Cells = &'static [(usize, usize, u8)];
    let mut grids = vec![big(10)];
    let changes: [(u64, Cells); 6] = [
        (11, &[(5, 5, 254)]),
        (11, &[(6, 6, 254)]),
        (12, &[(7, 7, 254), (300, 9, 3)]),
        (13, &[(0, 0, 1), (600, 1023, 1)]),
        (14, &[(8, 8, 254)]),
        (5, &[(9, 9, 254)]),
    ];
    for (stamp, cells) in changes {
        let mut next = grids.last().unwrap().clone();
        set(&mut next, stamp, cells);
        grids.push(next);
    }
    let mut by_grid = GridEncoder::default();
    let mut by_window = WindowEncoder::default();
    let mut updates = 0;
    for (k, grid) in grids.iter().enumerate() {
        let changed = k
            .checked_sub(1)
            .and_then(|p| changed_window(&grids[p], grid));
        let want = by_grid.encode(grid.clone());
        updates += usize::from(matches!(want, Encoded::Update(_)));
        assert_eq!(by_window.encode(grid, changed), want, "grid {k}");
    }
    assert_eq!(updates, 2);
    // A superset of the changed cells is sent as given; no window, or another geometry,
    // goes in full.
    let (a, mut b) = (big(20), big(21));
    set(&mut b, 21, &[(5, 5, 254)]);
    let mut encoder = WindowEncoder::default();
    assert_eq!(encoder.encode(&a, None), Encoded::Full);
    let wider = Window {
        col: 4,
        row: 5,
        width: 3,
        height: 2,
    };
    let Encoded::Update(u) = encoder.encode(&b, Some(wider)) else {
        panic!("a small window")
    };
    assert_eq!((u.window(), u.base_stamp_ns), (wider, 20));
    let mut assembler = GridAssembler::default();
    assembler.apply_full(a);
    assert_eq!(assembler.apply_update(&u).unwrap(), &b);
    let mut c = b.clone();
    set(&mut c, 22, &[(6, 6, 254)]);
    assert_eq!(encoder.encode(&c, None), Encoded::Full);
    let other = occupancy(23, 5, 6, vec![0; 30]);
    assert_eq!(encoder.encode(&other, Some(wider)), Encoded::Full);
}

#[test]
fn a_heartbeat_applies_on_the_grid_it_names_and_is_refused_by_one_behind() {
    let (a, mut b) = (big(1), big(2));
    set(&mut b, 2, &[(0, 0, 7), (40, 40, 254)]);
    let mut encoder = WindowEncoder::default();
    assert_eq!(encoder.heartbeat(&a), None, "nothing given yet");
    assert_eq!(encoder.encode(&a, None), Encoded::Full);
    let Encoded::Update(ab) = encoder.encode(&b, changed_window(&a, &b)) else {
        panic!("a small change")
    };
    assert_eq!(encoder.heartbeat(&a), None, "a is no longer the last grid");
    let beat = encoder
        .heartbeat(&b)
        .expect("b is the last grid, its stamp unique");
    beat.validate().unwrap();
    assert_eq!((beat.stamp_ns, beat.base_stamp_ns), (2, 2));
    assert_eq!(
        (beat.window_width, beat.window_height, beat.data.as_slice()),
        (1, 1, &[7][..])
    );

    let mut current = GridAssembler::default();
    current.apply_full(a.clone());
    current.apply_update(&ab).unwrap();
    assert_eq!(
        current.apply_update(&beat).unwrap(),
        &b,
        "the grid held, unchanged"
    );
    let mut behind = GridAssembler::default();
    behind.apply_full(a.clone());
    assert_eq!(
        behind.apply_update(&beat),
        Err(AssembleError::WrongBase {
            base_stamp_ns: 2,
            current_stamp_ns: 1
        })
    );
    assert_eq!(behind.grid(), Some(&a));

    // A stamp not later than one sent before may name two states: no heartbeat on it.
    let mut c = b.clone();
    set(&mut c, 2, &[(9, 9, 254)]);
    assert_eq!(encoder.encode(&c, changed_window(&b, &c)), Encoded::Full);
    assert_eq!(encoder.heartbeat(&c), None);
    // Nor on a grid too small for updates: its full republish is cheap.
    let small = occupancy(3, 6, 5, vec![0; 30]);
    let mut encoder = WindowEncoder::default();
    encoder.encode(&small, None);
    assert_eq!(encoder.heartbeat(&small), None);
}

#[test]
fn the_assembler_applies_updates_on_their_base_only() {
    let a = big(1);
    let mut b = a.clone();
    set(&mut b, 2, &[(3, 4, 100), (10, 20, 254)]);
    let mut c = b.clone();
    set(&mut c, 3, &[(500, 500, 255)]);
    let ab = window_update(&a, &b).unwrap();
    let bc = window_update(&b, &c).unwrap();

    let mut assembler = GridAssembler::default();
    assert_eq!(assembler.apply_update(&ab), Err(AssembleError::NoBase));
    assembler.apply_full(a.clone());
    // An update on a state it does not hold (ab missed): refused, nothing changes.
    assert!(matches!(
        assembler.apply_update(&bc),
        Err(AssembleError::WrongBase {
            base_stamp_ns: 2,
            current_stamp_ns: 1
        })
    ));
    assert_eq!(assembler.grid(), Some(&a));
    assert_eq!(assembler.apply_update(&ab).unwrap(), &b);
    assert_eq!(assembler.apply_update(&bc).unwrap(), &c);
    // Applied twice: its base is gone.
    assert!(assembler.apply_update(&bc).is_err());

    // Another geometry, robot, or a window that does not fit: refused.
    let mut other = bc.clone();
    other.base_stamp_ns = 3;
    other.width = 1000;
    assert!(matches!(
        assembler.apply_update(&other),
        Err(AssembleError::OtherGrid(_))
    ));
    let mut robot = bc.clone();
    robot.base_stamp_ns = 3;
    robot.robot_id = "spot2".to_owned();
    assert!(matches!(
        assembler.apply_update(&robot),
        Err(AssembleError::OtherGrid(_))
    ));
    let mut outside = bc.clone();
    outside.base_stamp_ns = 3;
    outside.col = 1024;
    assert_eq!(
        assembler.apply_update(&outside),
        Err(AssembleError::BadWindow)
    );
    let mut short = bc;
    short.base_stamp_ns = 3;
    short.data.clear();
    assert_eq!(
        assembler.apply_update(&short),
        Err(AssembleError::BadWindow)
    );
    assert_eq!(assembler.grid(), Some(&c));
    // A full grid resynchronises.
    assert_eq!(assembler.apply_full(a.clone()), &a);
}

#[test]
fn f32_updates_assemble_the_heat_flux_bit_for_bit() {
    let n = 300 * 300;
    let mut values: Vec<f32> = (0..n).map(|i| i as f32 * 0.25).collect();
    let a = flux(1, 300, 300, &values);
    for v in &mut values[300 * 100 + 50..300 * 100 + 80] {
        *v = -0.0;
    }
    let b = flux(2, 300, 300, &values);
    let update = window_update(&a, &b).unwrap();
    assert_eq!(
        update.window(),
        Window {
            col: 50,
            row: 100,
            width: 30,
            height: 1
        }
    );
    assert_eq!(update.data.len(), 120);
    let mut assembler = GridAssembler::default();
    assembler.apply_full(a);
    assert_eq!(assembler.apply_update(&update).unwrap(), &b);
}
