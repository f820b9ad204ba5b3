//! `firefield fuse`: registers one depth frame with one thermal image (docs/method.md,
//! "Thermal–depth registration").

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use firefield_core::detect::DEFAULT_HOT_K;
use firefield_core::registration::{self, DEFAULT_SCALE_K_PER_COUNT, ThermalImage};
use firefield_io::{NpyData, PlyCloud, PlyFormat, Precision};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};
use serde::Serialize;

use crate::args;
use crate::files::{self, Kind};
use crate::output::{Outcome, Timing};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Depth: a PLY cloud in the depth camera's optical frame, or a 16-bit PNG depth image.
    #[arg(long)]
    depth: PathBuf,
    /// Thermal image: a .npy of kelvin (f32/f64) or a 16-bit PNG of counts.
    #[arg(long)]
    thermal: PathBuf,
    /// ROS camera_info YAML of the thermal camera.
    #[arg(long)]
    thermal_info: PathBuf,
    /// ROS camera_info YAML of the depth camera (required for a depth image).
    #[arg(long)]
    depth_info: Option<PathBuf>,
    /// The extrinsic TX,TY,TZ,QX,QY,QZ,QW: p_thermal = R(q)·p_depth + t.
    #[arg(long, value_name = "TX,TY,TZ,QX,QY,QZ,QW", value_parser = args::transform, allow_hyphen_values = true)]
    thermal_from_depth: [f64; 7],
    /// Kelvin per count of a 16-bit thermal PNG.
    #[arg(long, default_value_t = DEFAULT_SCALE_K_PER_COUNT, value_parser = args::positive)]
    thermal_scale_k: f64,
    /// Metres per unit of a 16-bit depth PNG.
    #[arg(long, default_value_t = 0.001, value_parser = args::positive)]
    depth_scale_m: f64,
    /// Points hotter than this are counted as hot, K.
    #[arg(long, default_value_t = DEFAULT_HOT_K, value_parser = args::finite)]
    hot_k: f64,
    /// Which points of a pixel take its reading: `paper` (every point that lands on it, the
    /// paper's rule and the conformance cases') or `z-buffer` (only the nearest, what the
    /// thermal camera sees; the perception service's).
    #[arg(long, value_enum, default_value_t = OcclusionArg::Paper)]
    occlusion: OcclusionArg,
    /// The temperature-annotated cloud to write (binary little-endian PLY).
    #[arg(long)]
    out: PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum OcclusionArg {
    Paper,
    ZBuffer,
}

#[derive(Debug, Serialize)]
struct Summary {
    n_points_in: usize,
    n_invalid: usize,
    n_outside_view: usize,
    /// Points in view but hidden from the thermal camera behind a nearer surface (no
    /// temperature; not counted in `n_no_reading` nor `n_with_temperature`).
    n_occluded: usize,
    n_no_reading: usize,
    n_with_temperature: usize,
    n_hot: usize,
    n_points_out: usize,
    hot_k: f64,
    out: PathBuf,
    /// Compute time, ms (file I/O excluded).
    timing_ms: Timing,
}

pub fn run(a: &Args) -> Result<Outcome> {
    let camera = firefield_io::read_camera_info(&a.thermal_info)?;
    let image = read_thermal(a)?;
    let (points, precision) = read_depth(a)?;
    let [tx, ty, tz, qx, qy, qz, qw] = a.thermal_from_depth;
    let thermal_from_depth = Isometry3::from_parts(
        Translation3::new(tx, ty, tz),
        UnitQuaternion::from_quaternion(Quaternion::new(qw, qx, qy, qz)),
    );
    let mut timing = Timing::default();
    let registered = timing
        .time("registration", || {
            let occlusion = match a.occlusion {
                OcclusionArg::Paper => registration::Occlusion::Paper,
                OcclusionArg::ZBuffer => registration::Occlusion::ZBuffer,
            };
            registration::register_with(
                &points,
                &thermal_from_depth,
                &camera,
                &image,
                a.hot_k,
                occlusion,
            )
        })
        .with_context(|| format!("{} and {}", a.thermal.display(), a.thermal_info.display()))?;
    let kept = registered.points().copied().collect();
    let n_points_out = registered.temperature_k.len();
    let cloud = PlyCloud::with_temperature(kept, registered.temperature_k, precision)?;
    firefield_io::write_ply(&a.out, &cloud, PlyFormat::BinaryLittleEndian)?;
    let s = registered.stats;
    let summary = Summary {
        n_points_in: s.n_points_in,
        n_invalid: s.n_invalid,
        n_outside_view: s.n_outside_view,
        n_occluded: s.n_occluded,
        n_no_reading: s.n_no_reading,
        n_with_temperature: s.n_with_temperature,
        n_hot: s.n_hot,
        n_points_out,
        hot_k: a.hot_k,
        out: a.out.clone(),
        timing_ms: timing,
    };
    Outcome::new(&summary, a.json)
}

fn read_thermal(a: &Args) -> Result<ThermalImage> {
    let path = &a.thermal;
    let (kind, bytes) = files::read_sniffed(path, &[Kind::Npy, Kind::Png])?;
    let image = if kind == Kind::Png {
        let img =
            firefield_io::decode_png_u16(&bytes).with_context(|| path.display().to_string())?;
        ThermalImage::from_counts(img.width, img.height, &img.data, a.thermal_scale_k)
    } else {
        let array = firefield_io::parse_npy(&bytes).with_context(|| path.display().to_string())?;
        let [rows, cols] = array.shape[..] else {
            bail!(
                "{}: expected a 2-D thermal image (rows, cols), found shape {:?}",
                path.display(),
                array.shape
            );
        };
        let (Ok(width), Ok(height)) = (u32::try_from(cols), u32::try_from(rows)) else {
            bail!(
                "{}: image of {rows} × {cols} pixels is too large",
                path.display()
            );
        };
        match &array.data {
            NpyData::F32(k) => ThermalImage::from_kelvin(width, height, k.clone()),
            NpyData::F64(k) => {
                ThermalImage::from_kelvin(width, height, k.iter().map(|&v| v as f32).collect())
            }
            NpyData::U16(c) => ThermalImage::from_counts(width, height, c, a.thermal_scale_k),
            _ => bail!(
                "{}: expected kelvin as float32/float64 (or uint16 counts), found dtype {}",
                path.display(),
                array.dtype_name()
            ),
        }
    };
    image.with_context(|| path.display().to_string())
}

fn read_depth(a: &Args) -> Result<(Vec<Point3<f64>>, Precision)> {
    let path = &a.depth;
    let (kind, bytes) = files::read_sniffed(path, &[Kind::Ply, Kind::Png])?;
    if kind == Kind::Ply {
        let cloud = files::parse_ply(path, &bytes)?;
        return Ok((cloud.points, cloud.precision));
    }
    let Some(info) = &a.depth_info else {
        bail!(
            "{}: a depth image needs the depth camera's intrinsics: give --depth-info CAMERA_INFO.yaml",
            path.display()
        );
    };
    let camera = firefield_io::read_camera_info(info)?;
    let img = firefield_io::decode_png_u16(&bytes).with_context(|| path.display().to_string())?;
    if (img.width, img.height) != (camera.width(), camera.height()) {
        bail!(
            "{}: depth image is {} × {} but {} says {} × {}",
            path.display(),
            img.width,
            img.height,
            info.display(),
            camera.width(),
            camera.height()
        );
    }
    let points = registration::depth_image_points(&img.data, &camera, a.depth_scale_m)
        .with_context(|| path.display().to_string())?;
    Ok((points, Precision::F32))
}
