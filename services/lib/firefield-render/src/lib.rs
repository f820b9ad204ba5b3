//! Field grids to a picture an operator reads at a glance (docs/cli.md, `firefield render`).
//!
//! [`render_map`] draws a [`MapLayers`] into an [`RgbImage`]; [`encode_png`] turns that into PNG
//! bytes. The picture, north up (map `y` up the image, grid row 0 at the bottom):
//!
//! - occupancy in grey: free white, fading to mid grey as the cost rises, dark grey where
//!   lethal (occupancy ≥ 1), geometric obstacles black (the darkest), unknown (NaN) pale blue;
//! - the heat flux as an inferno-like colour map on a logarithmic scale from 1 % of
//!   `q_danger` (weaker cells are left uncoloured) to `max(10 · q_danger, hottest cell)`, blended
//!   over the grey: the weak far field is a pale yellow tint, the danger zone opaque crimson to
//!   purple;
//! - a vertical colour bar on the right, ticks in kW/m², a red mark and label at `q_danger`;
//! - each fire as a filled orange disc of its radius with its power in kW beside it, and a dashed
//!   white ring at its safe distance;
//! - the path as a 2-px cyan line with a dark edge, the start as a green disc, the goal as a
//!   blue cross, the robot as a magenta triangle pointing along its yaw;
//! - a scale bar of 1 m under the map (another round length when 1 m would be too short or too
//!   long to read), the cell size, and the optional title above.
//!
//! Big pictures get a larger font and thicker strokes. The map area is capped at
//! [`MAX_MAP_SIDE_PX`] a side: a larger `px_per_cell` is clamped, and a grid with more cells a
//! side than that is downsampled, each pixel showing the worst of its block of cells (largest
//! occupancy, largest flux, obstacle if any cell is one).
//!
//! Everything is pure and synchronous; nothing here reads a clock or a file.

mod colour;
mod draw;
mod font;
mod layout;
mod render;

pub use colour::{
    COSTLY, DANGER_MARK, FIRE, FIRE_EDGE, FREE, GOAL, HeatScale, INK, LETHAL, OBSTACLE, OUTLINE,
    PATH, PATH_EDGE, ROBOT, SAFE_RING, START, UNKNOWN, format_number, ramp,
};
pub use draw::Rgb;
pub use layout::{Layout, MAX_IMAGE_SIDE_PX, MAX_MAP_SIDE_PX, TARGET_MAP_SIDE_PX};

use firefield_core::fire::{Fire, Q_DANGER_BASE_W_M2};
use firefield_core::grid::GridSpec;
use nalgebra::Point2;

/// Why a picture could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("{layer} has {len} cells, the grid has {expected}")]
    LengthMismatch {
        layer: &'static str,
        len: usize,
        expected: usize,
    },
    #[error("px_per_cell must be at least 1")]
    ZeroScale,
    #[error("the danger threshold must be a positive, finite W/m², got {0}")]
    BadDangerThreshold(f64),
    #[error("image of {width} × {height} px needs {expected} bytes of RGB8, has {len}")]
    ImageData {
        width: u32,
        height: u32,
        expected: usize,
        len: usize,
    },
    #[error("an image of {width} × {height} px has no pixels")]
    EmptyImage { width: u32, height: u32 },
    #[error("PNG encoding failed: {0}")]
    Png(#[from] png::EncodingError),
}

/// Everything one picture shows. Only `spec`, `occupancy` and `q_danger_w_m2` are required;
/// [`MapLayers::new`] fills the rest with "nothing to draw", for struct-update syntax.
#[derive(Debug, Clone, Copy)]
pub struct MapLayers<'a> {
    pub spec: GridSpec,
    /// Occupancy in [0, 1] per cell (1 = lethal; NaN = unknown), `spec.len()` values.
    pub occupancy: &'a [f32],
    /// Heat flux per cell, W/m² (non-finite and negative values are not drawn).
    pub heat_flux_w_m2: Option<&'a [f32]>,
    /// Geometric obstacles, drawn darkest.
    pub obstacle: Option<&'a [bool]>,
    pub fires: &'a [Fire],
    /// The danger threshold, W/m²: the safe-distance rings and the mark on the colour bar.
    pub q_danger_w_m2: f64,
    /// The planned path in map coordinates, a polyline.
    pub path: &'a [Point2<f64>],
    pub start: Option<Point2<f64>>,
    pub goal: Option<Point2<f64>>,
    /// Robot `(x_m, y_m, yaw_rad)`, yaw counter-clockwise from map `+x`.
    pub robot: Option<(f64, f64, f64)>,
    pub title: Option<&'a str>,
}

impl<'a> MapLayers<'a> {
    /// The occupancy alone, at the default danger threshold (2500 W/m², caution 1).
    #[must_use]
    pub fn new(spec: GridSpec, occupancy: &'a [f32]) -> Self {
        Self {
            spec,
            occupancy,
            heat_flux_w_m2: None,
            obstacle: None,
            fires: &[],
            q_danger_w_m2: Q_DANGER_BASE_W_M2,
            path: &[],
            start: None,
            goal: None,
            robot: None,
            title: None,
        }
    }

    /// Checks every layer against the grid and the threshold.
    pub fn validate(&self) -> Result<(), RenderError> {
        let expected = self.spec.len();
        let check = |layer: &'static str, len: usize| {
            if len == expected {
                Ok(())
            } else {
                Err(RenderError::LengthMismatch {
                    layer,
                    len,
                    expected,
                })
            }
        };
        check("occupancy", self.occupancy.len())?;
        if let Some(q) = self.heat_flux_w_m2 {
            check("heat_flux_w_m2", q.len())?;
        }
        if let Some(o) = self.obstacle {
            check("obstacle", o.len())?;
        }
        if !(self.q_danger_w_m2.is_finite() && self.q_danger_w_m2 > 0.0) {
            return Err(RenderError::BadDangerThreshold(self.q_danger_w_m2));
        }
        Ok(())
    }
}

/// An RGB8 picture, row-major, top row first.
#[derive(Clone, PartialEq, Eq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl std::fmt::Debug for RgbImage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RgbImage")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("data_len", &self.data.len())
            .finish()
    }
}

impl RgbImage {
    /// The colour of pixel `(x, y)` (x right, y down), `None` outside the image.
    #[must_use]
    pub fn pixel(&self, x: u32, y: u32) -> Option<Rgb> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        let p = self.data.get(i..i + 3)?;
        Some([p[0], p[1], p[2]])
    }
}

/// Draws the layers at `px_per_cell` pixels a cell side (see [`Layout::new`] for the clamping
/// and the downsampling of large grids). Errors on a layer whose length is not the grid's, a
/// zero scale, or a threshold that is not a positive finite number.
pub fn render_map(layers: &MapLayers<'_>, px_per_cell: u32) -> Result<RgbImage, RenderError> {
    layers.validate()?;
    let layout = Layout::of(layers, px_per_cell)?;
    Ok(render::render(layers, &layout))
}

/// A scale that draws the grid about [`TARGET_MAP_SIDE_PX`] (800 px) along its longer side:
/// 4 for a 200 × 200 grid, and never below 1, so a 2000 × 2000 grid is drawn 2000 px wide. A
/// grid with more than [`MAX_MAP_SIDE_PX`] cells a side is downsampled by [`render_map`].
#[must_use]
pub fn default_px_per_cell(spec: &GridSpec) -> u32 {
    let side = spec.width().max(spec.height()).max(1) as u64;
    let target = u64::from(TARGET_MAP_SIDE_PX);
    ((target + side / 2) / side).clamp(1, u64::from(MAX_MAP_SIDE_PX)) as u32
}

/// PNG bytes (8-bit RGB) of a picture. Errors when `data` does not hold `width × height`
/// RGB pixels or the image is empty.
pub fn encode_png(img: &RgbImage) -> Result<Vec<u8>, RenderError> {
    if img.width == 0 || img.height == 0 {
        return Err(RenderError::EmptyImage {
            width: img.width,
            height: img.height,
        });
    }
    let expected = (img.width as usize)
        .checked_mul(img.height as usize)
        .and_then(|n| n.checked_mul(3));
    if expected != Some(img.data.len()) {
        return Err(RenderError::ImageData {
            width: img.width,
            height: img.height,
            expected: expected.unwrap_or(usize::MAX),
            len: img.data.len(),
        });
    }
    let mut bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut bytes, img.width, img.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header()?;
        writer.write_image_data(&img.data)?;
        writer.finish()?;
    }
    Ok(bytes)
}
