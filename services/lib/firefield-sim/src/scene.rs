//! The simulated world as a few analytic shapes, and the ray casting every sensor uses:
//! the ground plane `z = 0`, walls (boxes along a segment), burner trays (axis-aligned boxes)
//! and, while a device is lit, its flames (an axis-aligned box of hot, semi-transparent gas).

use nalgebra::{Point2, Vector2, Vector3};

use crate::scenario::{Device, Scenario, Wall};

/// Burner tray footprint along x, m.
pub const TRAY_LENGTH_M: f64 = 0.5;
/// Burner tray footprint along y, m.
pub const TRAY_WIDTH_M: f64 = 0.4;
/// Burner tray height, m (below `h_robot`: Spot walks over it).
pub const TRAY_HEIGHT_M: f64 = 0.1;
/// Top of the flames above the ground, m (flames fill the tray's footprint from its top up).
pub const FLAME_TOP_M: f64 = 0.55;
/// Walls at least this tall block the fire's radiation in the simulator's truth, m.
pub const WALL_BLOCKS_HEAT_ABOVE_M: f64 = 0.3;

/// An axis-aligned box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Aabb {
    pub min: Vector3<f64>,
    pub max: Vector3<f64>,
}

impl Aabb {
    /// The parameter interval `[t_in, t_out]` (with `t_out ≥ max(t_in, 0)`) over which the ray
    /// `o + t·d` is inside the box, by the slab method.
    pub fn interval(&self, o: &Vector3<f64>, d: &Vector3<f64>) -> Option<(f64, f64)> {
        let mut t_in = f64::NEG_INFINITY;
        let mut t_out = f64::INFINITY;
        for k in 0..3 {
            if d[k].abs() < 1e-12 {
                if o[k] < self.min[k] || o[k] > self.max[k] {
                    return None;
                }
                continue;
            }
            let inv = 1.0 / d[k];
            let (a, b) = ((self.min[k] - o[k]) * inv, (self.max[k] - o[k]) * inv);
            let (a, b) = if a <= b { (a, b) } else { (b, a) };
            t_in = t_in.max(a);
            t_out = t_out.min(b);
        }
        (t_out >= t_in.max(0.0)).then_some((t_in, t_out))
    }

    /// The ray's first entry into the box at `t ≥ 0` (0 when it starts inside).
    pub fn hit(&self, o: &Vector3<f64>, d: &Vector3<f64>) -> Option<f64> {
        self.interval(o, d).map(|(t_in, _)| t_in.max(0.0))
    }
}

/// A wall in its own frame: centre `c`, unit direction `u` along the wall, unit normal `n`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct WallBox {
    c: [f64; 2],
    u: [f64; 2],
    n: [f64; 2],
    half_length_m: f64,
    half_thickness_m: f64,
    pub height_m: f64,
}

impl WallBox {
    fn new(w: &Wall) -> Self {
        let (dx, dy) = (w.to[0] - w.from[0], w.to[1] - w.from[1]);
        let len = dx.hypot(dy).max(1e-9);
        Self {
            c: [0.5 * (w.from[0] + w.to[0]), 0.5 * (w.from[1] + w.to[1])],
            u: [dx / len, dy / len],
            n: [-dy / len, dx / len],
            half_length_m: 0.5 * len,
            half_thickness_m: 0.5 * w.thickness_m,
            height_m: w.height_m,
        }
    }

    /// Map point `(x, y)` in the wall's frame (along, across).
    fn local_xy(&self, x: f64, y: f64) -> Point2<f64> {
        let (px, py) = (x - self.c[0], y - self.c[1]);
        Point2::new(
            px * self.u[0] + py * self.u[1],
            px * self.n[0] + py * self.n[1],
        )
    }

    /// Map direction `(dx, dy)` in the wall's frame.
    fn dir_to_local(&self, dx: f64, dy: f64) -> Vector2<f64> {
        Vector2::new(
            dx * self.u[0] + dy * self.u[1],
            dx * self.n[0] + dy * self.n[1],
        )
    }

    fn local_box(&self) -> Aabb {
        Aabb {
            min: Vector3::new(-self.half_length_m, -self.half_thickness_m, 0.0),
            max: Vector3::new(self.half_length_m, self.half_thickness_m, self.height_m),
        }
    }

    /// First hit of the ray `o + t·d` (map frame) with the wall, `t ≥ 0`.
    fn hit(&self, o: &Vector3<f64>, d: &Vector3<f64>) -> Option<f64> {
        let (lo, ld) = (self.local_xy(o.x, o.y), self.dir_to_local(d.x, d.y));
        self.local_box().hit(
            &Vector3::new(lo.x, lo.y, o.z),
            &Vector3::new(ld.x, ld.y, d.z),
        )
    }

    /// Whether the map point lies inside the wall's footprint.
    pub fn contains_xy(&self, x: f64, y: f64) -> bool {
        let l = self.local_xy(x, y);
        l.x.abs() <= self.half_length_m && l.y.abs() <= self.half_thickness_m
    }

    /// Whether the 2D segment `a → b` crosses (or touches) the wall's footprint.
    pub fn blocks_segment(&self, a: Point2<f64>, b: Point2<f64>) -> bool {
        let la = self.local_xy(a.x, a.y);
        let ld = self.dir_to_local(b.x - a.x, b.y - a.y);
        // A flat 2D slab test: z is a dummy axis the segment never leaves.
        self.local_box()
            .interval(
                &Vector3::new(la.x, la.y, 0.0),
                &Vector3::new(ld.x, ld.y, 0.0),
            )
            .is_some_and(|(t_in, _)| t_in <= 1.0)
    }
}

/// A device's shapes: its tray (or the burning object standing for it) and its flames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct DeviceShape {
    pub device: Device,
    pub tray: Aabb,
    pub flame: Aabb,
}

impl DeviceShape {
    fn new(device: &Device) -> Self {
        let [length, width, height] =
            device
                .object_m
                .unwrap_or([TRAY_LENGTH_M, TRAY_WIDTH_M, TRAY_HEIGHT_M]);
        let (hx, hy) = (0.5 * length, 0.5 * width);
        let (x, y) = (device.x_m, device.y_m);
        Self {
            device: *device,
            tray: Aabb {
                min: Vector3::new(x - hx, y - hy, 0.0),
                max: Vector3::new(x + hx, y + hy, height),
            },
            flame: Aabb {
                min: Vector3::new(x - hx, y - hy, height),
                max: Vector3::new(x + hx, y + hy, height + FLAME_TOP_M - TRAY_HEIGHT_M),
            },
        }
    }

    /// Whether the device is a burning object (its surfaces burn), not a burner tray.
    pub fn is_object(&self) -> bool {
        self.device.object_m.is_some()
    }

    /// Horizontal distance from a map point to the tray's footprint (0 inside).
    pub fn footprint_distance_m(&self, x: f64, y: f64) -> f64 {
        let dx = (x - self.device.x_m).abs() - 0.5 * (self.tray.max.x - self.tray.min.x);
        let dy = (y - self.device.y_m).abs() - 0.5 * (self.tray.max.y - self.tray.min.y);
        dx.max(0.0).hypot(dy.max(0.0))
    }
}

/// What a ray stops on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Surface {
    Ground,
    Wall,
    /// The tray of device `i`.
    Tray(usize),
    /// Nothing within range.
    Sky,
}

/// The result of casting one ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Trace {
    /// Ray parameter of the opaque hit (`INFINITY` for the sky).
    pub t: f64,
    pub surface: Surface,
    /// The first lit flame the ray crosses before the opaque hit: `[t_in, t_out]`, clipped.
    pub first_flame: Option<(f64, f64)>,
    /// Total length, in ray parameter, through lit flames before the opaque hit.
    pub flame_chord: f64,
}

/// The world: walls and devices.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Scene {
    pub walls: Vec<WallBox>,
    pub devices: Vec<DeviceShape>,
}

impl Scene {
    pub fn new(scenario: &Scenario) -> Self {
        Self {
            walls: scenario.walls.iter().map(WallBox::new).collect(),
            devices: scenario.devices.iter().map(DeviceShape::new).collect(),
        }
    }

    /// Which devices burn at mission time `t_s`.
    pub fn lit(&self, t_s: f64) -> Vec<bool> {
        self.devices.iter().map(|d| d.device.is_lit(t_s)).collect()
    }

    /// Casts `o + t·d` up to `t_max`. `lit[i]` says whether device `i`'s flames exist; flames are
    /// only traced when `flames` is set (LiDAR sees through them).
    pub fn trace(
        &self,
        o: &Vector3<f64>,
        d: &Vector3<f64>,
        t_max: f64,
        lit: &[bool],
        flames: bool,
    ) -> Trace {
        let mut t = f64::INFINITY;
        let mut surface = Surface::Sky;
        if d.z < 0.0 && o.z >= 0.0 {
            t = -o.z / d.z;
            surface = Surface::Ground;
        }
        for w in &self.walls {
            if let Some(tw) = w.hit(o, d).filter(|&tw| tw < t) {
                t = tw;
                surface = Surface::Wall;
            }
        }
        for (i, dev) in self.devices.iter().enumerate() {
            if let Some(tt) = dev.tray.hit(o, d).filter(|&tt| tt < t) {
                t = tt;
                surface = Surface::Tray(i);
            }
        }
        if t > t_max {
            t = f64::INFINITY;
            surface = Surface::Sky;
        }
        let mut first_flame: Option<(f64, f64)> = None;
        let mut flame_chord = 0.0;
        if flames {
            let stop = t.min(t_max);
            for (dev, _) in self.devices.iter().zip(lit).filter(|&(_, &is_lit)| is_lit) {
                let Some((t_in, t_out)) = dev.flame.interval(o, d) else {
                    continue;
                };
                let (t_in, t_out) = (t_in.max(0.0), t_out.min(stop));
                if t_out <= t_in {
                    continue;
                }
                flame_chord += t_out - t_in;
                if first_flame.is_none_or(|(f_in, _)| t_in < f_in) {
                    first_flame = Some((t_in, t_out));
                }
            }
        }
        Trace {
            t,
            surface,
            first_flame,
            flame_chord,
        }
    }

    /// Whether a wall tall enough to stop radiation lies across the 2D segment `a → b`.
    pub fn heat_blocked(&self, a: Point2<f64>, b: Point2<f64>) -> bool {
        self.walls
            .iter()
            .filter(|w| w.height_m > WALL_BLOCKS_HEAT_ABOVE_M)
            .any(|w| w.blocks_segment(a, b))
    }

    /// Whether a map point lies inside any wall's footprint.
    pub fn in_wall(&self, x: f64, y: f64) -> bool {
        self.walls.iter().any(|w| w.contains_xy(x, y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boxes_are_hit_where_expected() {
        let b = Aabb {
            min: Vector3::new(1.0, -1.0, 0.0),
            max: Vector3::new(2.0, 1.0, 1.0),
        };
        let o = Vector3::new(0.0, 0.0, 0.5);
        assert_eq!(
            b.interval(&o, &Vector3::new(1.0, 0.0, 0.0)),
            Some((1.0, 2.0))
        );
        assert_eq!(b.interval(&o, &Vector3::new(-1.0, 0.0, 0.0)), None);
        assert_eq!(b.interval(&o, &Vector3::new(0.0, 1.0, 0.0)), None);
        assert_eq!(
            b.hit(&Vector3::new(1.5, 0.0, 0.5), &Vector3::new(1.0, 0.0, 0.0)),
            Some(0.0)
        );
    }

    #[test]
    fn walls_block_segments_and_rays() {
        let w = WallBox::new(&Wall {
            from: [-2.0, 1.0],
            to: [2.0, 1.0],
            height_m: 1.5,
            thickness_m: 0.1,
        });
        let o = Point2::origin();
        assert!(w.blocks_segment(o, Point2::new(0.0, 2.0)));
        assert!(!w.blocks_segment(o, Point2::new(0.0, 0.9)));
        assert!(!w.blocks_segment(o, Point2::new(4.0, 1.5)));
        assert!(w.contains_xy(1.9, 1.04) && !w.contains_xy(2.1, 1.0));
        let t = w
            .hit(&Vector3::new(0.0, 3.0, 1.0), &Vector3::new(0.0, -1.0, 0.0))
            .unwrap();
        assert!((t - 1.95).abs() < 1e-12);
        assert!(
            w.hit(&Vector3::new(0.0, 3.0, 1.6), &Vector3::new(0.0, -1.0, 0.0))
                .is_none()
        );
    }
}
