//! The picture as a user relies on it: sizes, colours at known map points, north up, errors,
//! downsampling, PNG round trip. Set `FIREFIELD_RENDER_CHECK=/tmp/render_check.png` to also
//! write the picture of a realistic scene for a person to look at.

// The helpers below are test code too: a panic there is a failed test.
#![allow(clippy::unwrap_used)]

use firefield_core::field::{LineOfSight, blend_occupancy, heat_flux};
use firefield_core::fire::Fire;
use firefield_core::grid::GridSpec;
use firefield_core::plan::CostMap;
use firefield_render::{
    FIRE, FREE, GOAL, Layout, MAX_IMAGE_SIDE_PX, MAX_MAP_SIDE_PX, MapLayers, OBSTACLE, PATH, ROBOT,
    RenderError, Rgb, RgbImage, SAFE_RING, START, default_px_per_cell, encode_png, render_map,
};
use nalgebra::Point2;

fn spec(w: usize, h: usize, res: f64) -> GridSpec {
    GridSpec::new(w, h, res, -1.0, -1.0).unwrap()
}

fn pixel_at(img: &RgbImage, layout: &Layout, x: f64, y: f64) -> Rgb {
    let (px, py) = layout.pixel_at(x, y).unwrap();
    img.pixel(px, py).unwrap()
}

fn pixel_of(img: &RgbImage, layout: &Layout, x: f64, y: f64) -> Rgb {
    let f = layout.pixel_of(x, y);
    img.pixel(f.x.floor() as u32, f.y.floor() as u32).unwrap()
}

/// A 40 × 30 grid at 0.1 m with one obstacle cell at (row 20, col 5), the rest free.
struct Small {
    spec: GridSpec,
    occupancy: Vec<f32>,
    obstacle: Vec<bool>,
}

impl Small {
    fn new() -> Self {
        let spec = spec(40, 30, 0.1);
        let mut obstacle = vec![false; spec.len()];
        obstacle[spec.index((20, 5))] = true;
        let occupancy = obstacle.iter().map(|&o| f32::from(u8::from(o))).collect();
        Self {
            spec,
            occupancy,
            obstacle,
        }
    }

    fn layers(&self) -> MapLayers<'_> {
        MapLayers {
            obstacle: Some(&self.obstacle),
            ..MapLayers::new(self.spec, &self.occupancy)
        }
    }
}

#[test]
fn the_image_has_the_layout_size_and_holds_the_map_area() {
    let s = Small::new();
    let img = render_map(&s.layers(), 5).unwrap();
    let layout = Layout::new(&s.spec, 5, false).unwrap();
    assert_eq!((img.width, img.height), (layout.width, layout.height));
    assert_eq!(img.data.len(), img.width as usize * img.height as usize * 3);
    assert_eq!((layout.map_width, layout.map_height), (200, 150));
    assert!(
        img.width > layout.map_left + layout.map_width,
        "legend on the right"
    );
    // A title adds a band on top, the map moves down.
    let titled = MapLayers {
        title: Some("Kitchen fire"),
        ..s.layers()
    };
    let img_t = render_map(&titled, 5).unwrap();
    let layout_t = Layout::new(&s.spec, 5, true).unwrap();
    assert_eq!(
        (img_t.width, img_t.height),
        (layout_t.width, layout_t.height)
    );
    assert!(layout_t.map_top > layout.map_top);
}

#[test]
fn obstacle_cells_are_black_and_free_cells_white() {
    let s = Small::new();
    let img = render_map(&s.layers(), 5).unwrap();
    let layout = Layout::new(&s.spec, 5, false).unwrap();
    let wall = s.spec.centre((20, 5));
    assert_eq!(pixel_at(&img, &layout, wall.x, wall.y), OBSTACLE);
    let free = s.spec.centre((3, 30));
    assert_eq!(pixel_at(&img, &layout, free.x, free.y), FREE);
    // Every pixel of the obstacle cell's 5 × 5 block, and nothing next to it.
    let (px, py) = layout.pixel_at(free.x, free.y).unwrap();
    assert_eq!(img.pixel(px, py), Some(FREE));
    let centre = s.spec.centre((20, 5));
    let (cx, cy) = layout.pixel_at(centre.x, centre.y).unwrap();
    for dy in -2..=2_i32 {
        for dx in -2..=2_i32 {
            let p = img.pixel(cx.wrapping_add_signed(dx), cy.wrapping_add_signed(dy));
            assert_eq!(p, Some(OBSTACLE), "{dx}, {dy}");
        }
    }
    assert_eq!(img.pixel(cx + 3, cy), Some(FREE));
}

#[test]
fn north_is_up_the_top_grid_row_is_the_top_of_the_map() {
    let spec = spec(10, 8, 0.5);
    let mut occupancy = vec![0.0_f32; spec.len()];
    let mut obstacle = vec![false; spec.len()];
    for col in 0..10 {
        obstacle[spec.index((7, col))] = true;
        occupancy[spec.index((7, col))] = 1.0;
    }
    let layers = MapLayers {
        obstacle: Some(&obstacle),
        ..MapLayers::new(spec, &occupancy)
    };
    let img = render_map(&layers, 4).unwrap();
    let layout = Layout::new(&spec, 4, false).unwrap();
    let mid = layout.map_left + layout.map_width / 2;
    // The first pixel row of the map area is the obstacle row, the last one is free.
    assert_eq!(img.pixel(mid, layout.map_top), Some(OBSTACLE));
    assert_eq!(
        img.pixel(mid, layout.map_top + layout.map_height - 1),
        Some(FREE)
    );
    // And map y grows up the image.
    let y_low = layout.pixel_of(0.0, 0.0).y;
    let y_high = layout.pixel_of(0.0, 2.0).y;
    assert!(y_high < y_low);
    assert!((y_low - y_high - 2.0 * layout.px_per_m()).abs() < 1e-9);
}

#[test]
fn the_path_start_goal_and_robot_are_drawn_where_they_are() {
    let s = Small::new();
    let path = [
        Point2::new(0.0, 0.5),
        Point2::new(1.5, 0.5),
        Point2::new(2.0, 1.2),
    ];
    let layers = MapLayers {
        path: &path,
        start: Some(Point2::new(-0.5, -0.5)),
        goal: Some(Point2::new(2.5, 1.5)),
        robot: Some((0.0, 1.2, 0.3)),
        ..s.layers()
    };
    let img = render_map(&layers, 8).unwrap();
    let layout = Layout::new(&s.spec, 8, false).unwrap();
    assert_eq!(pixel_of(&img, &layout, 0.0, 0.5), PATH);
    assert_eq!(pixel_of(&img, &layout, 0.75, 0.5), PATH);
    assert_eq!(pixel_of(&img, &layout, 2.0, 1.2), PATH);
    // The path is about 2 px wide: the line sits on its pixel rows, the cell below is free.
    assert_eq!(pixel_of(&img, &layout, 0.75, 0.3), FREE);
    assert_eq!(pixel_of(&img, &layout, -0.5, -0.5), START);
    assert_eq!(pixel_of(&img, &layout, 2.5, 1.5), GOAL);
    assert_eq!(pixel_of(&img, &layout, 0.0, 1.2), ROBOT);
    // The robot's triangle points along its yaw: ahead is magenta, behind is not.
    let ahead = Point2::new(0.0 + 0.2 * 0.3_f64.cos(), 1.2 + 0.2 * 0.3_f64.sin());
    let behind = Point2::new(0.0 - 0.35 * 0.3_f64.cos(), 1.2 - 0.35 * 0.3_f64.sin());
    assert_eq!(pixel_of(&img, &layout, ahead.x, ahead.y), ROBOT);
    assert_ne!(pixel_of(&img, &layout, behind.x, behind.y), ROBOT);
}

#[test]
fn fires_and_heat_are_coloured_weak_heat_is_not() {
    let spec = spec(60, 60, 0.1);
    let fire = Fire::from_power(2.0, 2.0, 78_500.0).unwrap();
    let flux: Vec<f32> = (0..spec.len())
        .map(|i| {
            let centre = spec.centre(spec.cell(i));
            fire.flux_at_w_m2(centre.x, centre.y) as f32
        })
        .collect();
    let occupancy_of =
        |flux: &[f32]| -> Vec<f32> { flux.iter().map(|&q| (q / 2500.0).min(1.0)).collect() };
    // A cell far from the fire with a weak flux (2 % of q_danger).
    let far_cell = (2, 2);
    let mut far_flux = flux.clone();
    far_flux[spec.index(far_cell)] = 50.0;
    let occupancy = occupancy_of(&far_flux);
    let fires = [fire];
    let layers = MapLayers {
        heat_flux_w_m2: Some(&far_flux),
        fires: &fires,
        ..MapLayers::new(spec, &occupancy)
    };
    let img = render_map(&layers, 6).unwrap();
    let layout = Layout::new(&spec, 6, false).unwrap();
    assert_eq!(pixel_of(&img, &layout, 2.0, 2.0), FIRE);
    // Just outside the safe distance (0.93 m) the cell is heat-coloured, not grey.
    let d = fire.safe_distance_m(2500.0);
    let c = pixel_of(&img, &layout, 2.0, 2.0 - d - 0.15);
    assert!(c[0] > c[2] + 40, "not a warm colour: {c:?}");
    let centre = spec.centre(far_cell);
    let c = pixel_at(&img, &layout, centre.x, centre.y);
    assert!(c[0] > 200 && c[1] > 200 && c[2] < 235 && c != FREE, "{c:?}");
    let mut no_heat = far_flux.clone();
    no_heat[spec.index(far_cell)] = 5.0;
    let occupancy = occupancy_of(&no_heat);
    let layers = MapLayers {
        heat_flux_w_m2: Some(&no_heat),
        occupancy: &occupancy,
        ..layers
    };
    let img = render_map(&layers, 6).unwrap();
    // 0.2 % of q_danger: below the 1 % cut, left uncoloured (the occupancy there is ~0).
    let c = pixel_at(&img, &layout, centre.x, centre.y);
    assert_eq!(c, FREE);
}

#[test]
fn the_safe_distance_ring_is_dashed_at_the_safe_distance() {
    let spec = spec(60, 60, 0.1);
    let fire = Fire::from_power(2.0, 2.0, 78_500.0).unwrap();
    let flux: Vec<f32> = (0..spec.len())
        .map(|i| {
            let centre = spec.centre(spec.cell(i));
            fire.flux_at_w_m2(centre.x, centre.y) as f32
        })
        .collect();
    let occupancy: Vec<f32> = flux.iter().map(|&q| (q / 2500.0).min(1.0)).collect();
    let fires = [fire];
    let layers = MapLayers {
        heat_flux_w_m2: Some(&flux),
        fires: &fires,
        ..MapLayers::new(spec, &occupancy)
    };
    let img = render_map(&layers, 6).unwrap();
    let layout = Layout::new(&spec, 6, false).unwrap();
    let white_at = |r_m: f64, degrees: std::ops::Range<i32>| {
        degrees
            .filter(|&deg| {
                let a = f64::from(deg).to_radians();
                pixel_of(&img, &layout, 2.0 + r_m * a.cos(), 2.0 + r_m * a.sin()) == SAFE_RING
            })
            .count()
    };
    let d = fire.safe_distance_m(2500.0);
    // White dashes over the heat colours, about 60 % of the way round: neither absent nor solid.
    let on_ring = white_at(d, 0..360);
    assert!((150..300).contains(&on_ring), "{on_ring}");
    // Nothing white a few pixels inside or outside the ring (away from the power label on the
    // right, which has a white halo).
    let px = 1.0 / layout.px_per_m();
    assert_eq!(white_at(d - 5.0 * px, 0..360), 0);
    assert_eq!(white_at(d + 5.0 * px, 60..300), 0);
}

#[test]
fn a_layer_of_the_wrong_length_is_refused() {
    let s = Small::new();
    let short = vec![0.0_f32; s.spec.len() - 1];
    let err = render_map(&MapLayers::new(s.spec, &short), 4).unwrap_err();
    assert!(matches!(
        err,
        RenderError::LengthMismatch {
            layer: "occupancy",
            len: 1199,
            expected: 1200
        }
    ));
    let flux = vec![0.0_f32; 3];
    let layers = MapLayers {
        heat_flux_w_m2: Some(&flux),
        ..s.layers()
    };
    assert!(matches!(
        render_map(&layers, 4),
        Err(RenderError::LengthMismatch {
            layer: "heat_flux_w_m2",
            ..
        })
    ));
    let obstacle = vec![true; 1201];
    let layers = MapLayers {
        obstacle: Some(&obstacle),
        ..s.layers()
    };
    assert!(matches!(
        render_map(&layers, 4),
        Err(RenderError::LengthMismatch {
            layer: "obstacle",
            ..
        })
    ));
    assert!(matches!(
        render_map(&s.layers(), 0),
        Err(RenderError::ZeroScale)
    ));
    for q in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let layers = MapLayers {
            q_danger_w_m2: q,
            ..s.layers()
        };
        assert!(matches!(
            render_map(&layers, 4),
            Err(RenderError::BadDangerThreshold(_))
        ));
    }
}

#[test]
fn a_huge_grid_is_downsampled_within_the_cap_keeping_the_worst_cell() {
    let spec = GridSpec::new(9000, 400, 0.05, 0.0, 0.0).unwrap();
    let mut occupancy = vec![0.0_f32; spec.len()];
    let lethal = (201, 4501);
    occupancy[spec.index(lethal)] = 1.0;
    let layers = MapLayers::new(spec, &occupancy);
    let img = render_map(&layers, default_px_per_cell(&spec)).unwrap();
    assert!(img.width <= MAX_IMAGE_SIDE_PX && img.height <= MAX_IMAGE_SIDE_PX);
    let layout = Layout::new(&spec, 1, false).unwrap();
    assert!(layout.map_width <= MAX_MAP_SIDE_PX);
    assert_eq!(layout.cells_per_px, 3);
    assert_eq!((img.width, img.height), (layout.width, layout.height));
    // The one lethal cell survives as its block's pixel; its neighbours' blocks are free.
    let centre = spec.centre(lethal);
    let (px, py) = layout.pixel_at(centre.x, centre.y).unwrap();
    assert_eq!(img.pixel(px, py), Some(firefield_render::LETHAL));
    assert_eq!(img.pixel(px + 1, py), Some(FREE));
    assert_eq!(img.pixel(px, py + 1), Some(FREE));
}

#[test]
fn the_default_scale_suits_the_usual_grids() {
    let s200 = GridSpec::square(20.0, 0.1, None).unwrap();
    assert_eq!(default_px_per_cell(&s200), 4);
    let img = render_map(
        &MapLayers::new(s200, &vec![0.0; s200.len()]),
        default_px_per_cell(&s200),
    )
    .unwrap();
    assert!((800..1100).contains(&img.width), "{}", img.width);
    let s2000 = GridSpec::square(20.0, 0.01, None).unwrap();
    assert_eq!(default_px_per_cell(&s2000), 1);
    let l = Layout::new(&s2000, default_px_per_cell(&s2000), true).unwrap();
    assert!(l.map_width == 2000 && l.width <= 4000, "{}", l.width);
    let tiny = GridSpec::new(3, 2, 1.0, 0.0, 0.0).unwrap();
    assert!(default_px_per_cell(&tiny) * 3 >= 750);
}

#[test]
fn the_png_decodes_to_the_same_picture() {
    let s = Small::new();
    let layers = MapLayers {
        title: Some("round trip"),
        start: Some(Point2::origin()),
        ..s.layers()
    };
    let img = render_map(&layers, 3).unwrap();
    let bytes = encode_png(&img).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (img.width, img.height));
    assert_eq!(info.color_type, png::ColorType::Rgb);
    assert_eq!(&buf[..info.buffer_size()], &img.data[..]);
}

#[test]
fn a_broken_image_is_not_encoded() {
    let bad = RgbImage {
        width: 4,
        height: 4,
        data: vec![0; 47],
    };
    assert!(matches!(
        encode_png(&bad),
        Err(RenderError::ImageData { expected: 48, .. })
    ));
    let empty = RgbImage {
        width: 0,
        height: 4,
        data: vec![],
    };
    assert!(matches!(
        encode_png(&empty),
        Err(RenderError::EmptyImage { .. })
    ));
}

#[test]
fn garbage_in_the_optional_layers_is_drawn_around_not_panicked_on() {
    let s = Small::new();
    let mut occupancy = s.occupancy.clone();
    occupancy[0] = f32::NAN;
    occupancy[1] = 7.0;
    occupancy[2] = -3.0;
    let flux = vec![f32::INFINITY; s.spec.len()];
    let path = [
        Point2::new(f64::NAN, 0.0),
        Point2::new(1e12, -1e12),
        Point2::origin(),
        Point2::new(-1e15, 3.0),
    ];
    let fires = [
        Fire {
            x_m: 1e9,
            y_m: f64::NAN,
            radius_m: -1.0,
            power_w: f64::INFINITY,
            extent_m: None,
        },
        Fire {
            x_m: 1e6,
            y_m: 0.0,
            radius_m: 1e5,
            power_w: 1e12,
            extent_m: None,
        },
    ];
    let title = "µ ünïcode and a very long title ".repeat(20);
    let layers = MapLayers {
        occupancy: &occupancy,
        heat_flux_w_m2: Some(&flux),
        fires: &fires,
        path: &path,
        start: Some(Point2::new(f64::INFINITY, 0.0)),
        goal: Some(Point2::new(1e300, 1e300)),
        robot: Some((0.0, 0.0, f64::NAN)),
        title: Some(&title),
        ..s.layers()
    };
    let img = render_map(&layers, 4).unwrap();
    let layout = Layout::new(&s.spec, 4, true).unwrap();
    assert_eq!(
        pixel_at(&img, &layout, -0.95, -0.95),
        firefield_render::UNKNOWN
    );
}

/// The demo scene: the default 20 m map, two walls, two fires (the paper's 78.5 kW one and a
/// smaller one), A* from the start to the goal around the fires.
#[test]
fn a_realistic_scene_renders_and_can_be_looked_at() {
    let spec = GridSpec::square(20.0, 0.1, None).unwrap();
    let mut obstacle = vec![false; spec.len()];
    for (i, o) in obstacle.iter_mut().enumerate() {
        let centre = spec.centre(spec.cell(i));
        let wall_a = (-6.0..6.0).contains(&centre.x)
            && (3.0..3.3).contains(&centre.y)
            && !(-1.0..0.5).contains(&centre.x);
        let wall_b = (4.0..4.3).contains(&centre.x) && (-8.0..-1.0).contains(&centre.y);
        let pillar = (centre.x + 5.0).hypot(centre.y + 4.0) < 0.6;
        *o = wall_a || wall_b || pillar;
    }
    let fires = [
        Fire::from_power(1.5, 0.0, 78_500.0).unwrap(),
        Fire::from_radius(-3.0, 6.0, 0.2).unwrap(),
    ];
    let (flux, inside) = heat_flux(&spec, &obstacle, &fires, LineOfSight::Bresenham);
    let occupancy = blend_occupancy(&obstacle, &flux, &inside, 2500.0);
    let cost = CostMap::new(spec, occupancy.clone(), 10.0).unwrap();
    let start = Point2::new(-7.5, -7.5);
    let goal = Point2::new(6.0, 7.0);
    let path = cost.plan(start, goal).unwrap().poses(&spec);
    let robot = path[path.len() / 3];
    let next = path[path.len() / 3 + 1];
    let yaw = (next.y - robot.y).atan2(next.x - robot.x);
    let layers = MapLayers {
        heat_flux_w_m2: Some(&flux),
        obstacle: Some(&obstacle),
        fires: &fires,
        path: &path,
        start: Some(start),
        goal: Some(goal),
        robot: Some((robot.x, robot.y, yaw)),
        title: Some("spot1 - field/occupancy + heat_flux"),
        ..MapLayers::new(spec, &occupancy)
    };
    let img = render_map(&layers, default_px_per_cell(&spec)).unwrap();
    let bytes = encode_png(&img).unwrap();
    let layout = Layout::new(&spec, default_px_per_cell(&spec), true).unwrap();
    assert_eq!(pixel_of(&img, &layout, start.x, start.y), START);
    assert_eq!(pixel_of(&img, &layout, 1.5, 0.0), FIRE);
    if let Some(out) = std::env::var_os("FIREFIELD_RENDER_CHECK") {
        std::fs::write(out, &bytes).unwrap();
    }
}
