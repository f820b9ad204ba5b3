//! ROS `camera_info` YAML (as written by `camera_calibration`, Kalibr and Calibmar exports) to a
//! [`CameraModel`].
//!
//! Read: `image_width`, `image_height`, `camera_matrix` (3 × 3), `distortion_model` and
//! `distortion_coefficients`; other keys (`camera_name`, `rectification_matrix`,
//! `projection_matrix`, ...) are ignored. Distortion models:
//! - `plumb_bob` (or Kalibr's `radtan`): 5 coefficients `k1 k2 p1 p2 k3`, or 4 (`k3 = 0`);
//! - `rational_polynomial`: accepted only when `k4 k5 k6` (and any thin-prism / tilt terms
//!   after them) are zero, since it then is `plumb_bob`;
//! - `none`, `""`, or no distortion keys at all: no distortion. Coefficients without a
//!   `distortion_model` key are read as `plumb_bob`, ROS's default.

use std::path::Path;

use firefield_core::camera::{CameraError, CameraModel, PlumbBob};
use serde::Deserialize;

use crate::error::{IoError, read_bytes};

/// Why a `camera_info` file does not describe a supported camera.
///
/// Like every error of this crate, its message includes the inner error's, which is therefore
/// not also given as [`std::error::Error::source`].
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum CameraInfoError {
    #[error("invalid camera_info YAML: {0}")]
    Yaml(String),
    #[error("{name} says {rows}x{cols} but its data holds {len} values")]
    MatrixShape {
        name: &'static str,
        rows: usize,
        cols: usize,
        len: usize,
    },
    #[error("camera_matrix must be 3x3, found {rows}x{cols}")]
    NotThreeByThree { rows: usize, cols: usize },
    #[error("camera_matrix last row must be [0, 0, 1], found {0:?}")]
    NotIntrinsic([f64; 3]),
    #[error("distortion model `{model}` is not supported: {reason}")]
    UnsupportedModel { model: String, reason: &'static str },
    #[error("distortion model `{model}` needs {expected} coefficients, found {found}")]
    CoefficientCount {
        model: String,
        expected: &'static str,
        found: usize,
    },
    #[error("invalid camera: {0}")]
    Camera(CameraError),
}

#[derive(Debug, Deserialize)]
struct CameraInfoYaml {
    image_width: u32,
    image_height: u32,
    camera_matrix: MatrixYaml,
    distortion_model: Option<String>,
    distortion_coefficients: Option<MatrixYaml>,
}

#[derive(Debug, Deserialize)]
struct MatrixYaml {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

impl MatrixYaml {
    fn checked(&self, name: &'static str) -> Result<&[f64], CameraInfoError> {
        if self.rows.checked_mul(self.cols) == Some(self.data.len()) {
            Ok(&self.data)
        } else {
            Err(CameraInfoError::MatrixShape {
                name,
                rows: self.rows,
                cols: self.cols,
                len: self.data.len(),
            })
        }
    }
}

/// Parses the text of a `camera_info` YAML file.
pub fn parse_camera_info(text: &str) -> Result<CameraModel, CameraInfoError> {
    let info: CameraInfoYaml =
        serde_yaml::from_str(text).map_err(|e| CameraInfoError::Yaml(e.to_string()))?;

    let k = info.camera_matrix.checked("camera_matrix")?;
    let Ok(camera_matrix) = <[f64; 9]>::try_from(k) else {
        return Err(CameraInfoError::NotThreeByThree {
            rows: info.camera_matrix.rows,
            cols: info.camera_matrix.cols,
        });
    };
    let [.., k6, k7, k8] = camera_matrix;
    // Exact comparison on purpose: these are the literal constants of an intrinsic matrix.
    #[allow(clippy::float_cmp)]
    if [k6, k7, k8] != [0.0, 0.0, 1.0] {
        return Err(CameraInfoError::NotIntrinsic([k6, k7, k8]));
    }

    let coefficients = match &info.distortion_coefficients {
        Some(d) => d.checked("distortion_coefficients")?,
        None => &[],
    };
    let model = match info.distortion_model.as_deref() {
        Some(model) => model,
        None if coefficients.is_empty() => "none",
        None => "plumb_bob",
    };
    let distortion = plumb_bob(model, coefficients)?;
    CameraModel::new(
        info.image_width,
        info.image_height,
        camera_matrix,
        distortion,
    )
    .map_err(CameraInfoError::Camera)
}

/// Reads a `camera_info` YAML file.
pub fn read_camera_info(path: &Path) -> Result<CameraModel, IoError> {
    let wrap = |error| IoError::CameraInfo {
        path: path.to_path_buf(),
        error,
    };
    let bytes = read_bytes(path)?;
    let text = std::str::from_utf8(&bytes)
        .map_err(|_| wrap(CameraInfoError::Yaml("file is not UTF-8 text".to_owned())))?;
    parse_camera_info(text).map_err(wrap)
}

/// The `plumb_bob` distortion a model name and its coefficients describe.
fn plumb_bob(model: &str, coefficients: &[f64]) -> Result<PlumbBob, CameraInfoError> {
    let count_error = |expected| CameraInfoError::CoefficientCount {
        model: model.to_owned(),
        expected,
        found: coefficients.len(),
    };
    let five = match model {
        "none" | "" => {
            if coefficients.iter().any(|&c| c != 0.0) {
                return Err(CameraInfoError::UnsupportedModel {
                    model: model.to_owned(),
                    reason: "it means no distortion, yet the coefficients are not all zero",
                });
            }
            [0.0; 5]
        }
        "plumb_bob" | "radtan" => match *coefficients {
            [k1, k2, p1, p2] => [k1, k2, p1, p2, 0.0],
            [k1, k2, p1, p2, k3] => [k1, k2, p1, p2, k3],
            _ => return Err(count_error("4 or 5")),
        },
        "rational_polynomial" => {
            let (Some(first), Some(rest)) = (coefficients.get(..5), coefficients.get(5..)) else {
                return Err(count_error("at least 5"));
            };
            if rest.iter().any(|&c| c != 0.0) {
                return Err(CameraInfoError::UnsupportedModel {
                    model: model.to_owned(),
                    reason: "only plumb_bob is supported, and k4..k6 are not all zero",
                });
            }
            <[f64; 5]>::try_from(first).map_err(|_| count_error("at least 5"))?
        }
        _ => {
            return Err(CameraInfoError::UnsupportedModel {
                model: model.to_owned(),
                reason: "only plumb_bob (k1 k2 p1 p2 k3) is supported",
            });
        }
    };
    let [k1, k2, p1, p2, k3] = five;
    Ok(PlumbBob { k1, k2, p1, p2, k3 })
}
