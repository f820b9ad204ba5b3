//! `field/occupancy` and `field/heat_flux`: 2D grids in the map frame (docs/protocol.md).

use std::fmt;

use serde::{Deserialize, Serialize};

use super::{Header, impl_stamped};
use crate::ProtoError;
use crate::bulk;
use crate::lenient;
use crate::validate::{self, Limits, Validate, finite, positive};

/// Occupancy byte of a lethal cell (`O = 1`).
pub const OCCUPANCY_LETHAL: u8 = 254;
/// Occupancy byte of an unknown cell.
pub const OCCUPANCY_UNKNOWN: u8 = 255;

/// How a [`Grid`]'s `data` holds its cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GridEncoding {
    /// `"occupancy_u8"`: one byte per cell, `round(O·254)`; 254 lethal, 255 unknown.
    OccupancyU8,
    /// `"f32_le"`: one little-endian f32 per cell (heat flux in W/m²).
    F32Le,
}

impl GridEncoding {
    /// The wire name.
    #[must_use]
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::OccupancyU8 => "occupancy_u8",
            Self::F32Le => "f32_le",
        }
    }

    /// Bytes per cell.
    #[must_use]
    pub const fn cell_bytes(self) -> u64 {
        match self {
            Self::OccupancyU8 => 1,
            Self::F32Le => 4,
        }
    }
}

impl fmt::Display for GridEncoding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Geometry of a grid: cell `(row, col)` covers
/// `x ∈ [origin_x_m + col·res, origin_x_m + (col+1)·res)` and likewise `y` with `row`; rows
/// go up in y; cells are stored row-major.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Cell side, metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub resolution_m: f64,
    /// Map x of the outer corner of cell (0, 0), metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub origin_x_m: f64,
    /// Map y of the outer corner of cell (0, 0), metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub origin_y_m: f64,
}

impl GridSpec {
    /// `width × height`.
    #[must_use]
    pub fn cells(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height)
    }

    /// Non-zero dims with at most `max_cells` cells, a finite positive resolution and a
    /// finite origin; returns the cell count.
    pub fn check(&self, max_cells: u64) -> Result<u64, ProtoError> {
        let cells = validate::dims("grid", self.width, self.height, max_cells)?;
        positive("resolution_m", self.resolution_m)?;
        finite("origin_x_m", self.origin_x_m)?;
        finite("origin_y_m", self.origin_y_m)?;
        Ok(cells)
    }
}

/// `field/occupancy` (encoding `occupancy_u8`) and `field/heat_flux` (encoding `f32_le`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    /// See [`Header::stamp_ns`].
    pub stamp_ns: u64,
    /// See [`Header::frame_id`] (`map`).
    pub frame_id: String,
    /// See [`Header::robot_id`].
    pub robot_id: String,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Cell side, metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub resolution_m: f64,
    /// Map x of the outer corner of cell (0, 0), metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub origin_x_m: f64,
    /// Map y of the outer corner of cell (0, 0), metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub origin_y_m: f64,
    /// How `data` holds the cells.
    pub encoding: GridEncoding,
    /// The cells, row-major, rows going up in y; a CBOR byte string.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

impl Grid {
    fn new(header: Header, spec: GridSpec, encoding: GridEncoding, data: Vec<u8>) -> Self {
        Self {
            stamp_ns: header.stamp_ns,
            frame_id: header.frame_id,
            robot_id: header.robot_id,
            width: spec.width,
            height: spec.height,
            resolution_m: spec.resolution_m,
            origin_x_m: spec.origin_x_m,
            origin_y_m: spec.origin_y_m,
            encoding,
            data,
        }
    }

    /// An `occupancy_u8` grid from occupancy values `O` (row-major, `spec.cells()` of them):
    /// each is clamped to `[0, 1]` and stored as `round(O·254)`; NaN is stored as unknown
    /// (255).
    pub fn occupancy_from_f32(
        header: Header,
        spec: GridSpec,
        occupancy: &[f32],
    ) -> Result<Self, ProtoError> {
        check_values(&spec, occupancy.len(), GridEncoding::OccupancyU8)?;
        let data = occupancy.iter().map(|&o| occupancy_byte(o)).collect();
        Ok(Self::new(header, spec, GridEncoding::OccupancyU8, data))
    }

    /// An `occupancy_u8` grid from bytes already in the wire convention.
    pub fn occupancy_from_u8(
        header: Header,
        spec: GridSpec,
        occupancy: Vec<u8>,
    ) -> Result<Self, ProtoError> {
        check_values(&spec, occupancy.len(), GridEncoding::OccupancyU8)?;
        Ok(Self::new(
            header,
            spec,
            GridEncoding::OccupancyU8,
            occupancy,
        ))
    }

    /// An `f32_le` heat-flux grid from W/m² values (row-major, `spec.cells()` of them, all
    /// finite).
    pub fn heat_flux_from_f32(
        header: Header,
        spec: GridSpec,
        heat_flux_w_m2: &[f32],
    ) -> Result<Self, ProtoError> {
        check_values(&spec, heat_flux_w_m2.len(), GridEncoding::F32Le)?;
        if let Some((i, &q)) = heat_flux_w_m2
            .iter()
            .enumerate()
            .find(|(_, q)| !q.is_finite())
        {
            return Err(ProtoError::NotFinite {
                field: format!("heat_flux_w_m2[{i}]"),
                value: f64::from(q),
            });
        }
        let data = bulk::f32_to_le_bytes(heat_flux_w_m2);
        Ok(Self::new(header, spec, GridEncoding::F32Le, data))
    }

    /// The grid's geometry.
    #[must_use]
    pub fn spec(&self) -> GridSpec {
        GridSpec {
            width: self.width,
            height: self.height,
            resolution_m: self.resolution_m,
            origin_x_m: self.origin_x_m,
            origin_y_m: self.origin_y_m,
        }
    }

    /// Checks geometry and data length against `max_cells`.
    pub fn check_layout(&self, max_cells: u64) -> Result<(), ProtoError> {
        let cells = self.spec().check(max_cells)?;
        validate::data_len(
            "grid",
            self.data.len(),
            cells,
            self.encoding.cell_bytes(),
            || format!("{} × {} {}", self.width, self.height, self.encoding),
        )
    }

    fn expect_encoding(&self, expected: GridEncoding) -> Result<(), ProtoError> {
        if self.encoding == expected {
            Ok(())
        } else {
            Err(ProtoError::WrongEncoding {
                what: "grid",
                actual: self.encoding.to_string(),
                expected: expected.as_str(),
            })
        }
    }

    /// The occupancy bytes (`occupancy_u8` grids), checked against [`Limits::DEFAULT`].
    pub fn occupancy_u8(&self) -> Result<&[u8], ProtoError> {
        self.occupancy_u8_with(&Limits::DEFAULT)
    }

    /// [`Grid::occupancy_u8`] with explicit limits.
    pub fn occupancy_u8_with(&self, limits: &Limits) -> Result<&[u8], ProtoError> {
        self.expect_encoding(GridEncoding::OccupancyU8)?;
        self.check_layout(limits.max_cells)?;
        Ok(&self.data)
    }

    /// Occupancy `O = byte / 254` per cell (`occupancy_u8` grids); unknown cells (255) become
    /// `unknown` (e.g. 0.0 to treat them as free, 1.0 as lethal, NaN to keep them apart).
    pub fn occupancy_f32(&self, unknown: f32) -> Result<Vec<f32>, ProtoError> {
        self.occupancy_f32_with(unknown, &Limits::DEFAULT)
    }

    /// [`Grid::occupancy_f32`] with explicit limits.
    pub fn occupancy_f32_with(
        &self,
        unknown: f32,
        limits: &Limits,
    ) -> Result<Vec<f32>, ProtoError> {
        Ok(self
            .occupancy_u8_with(limits)?
            .iter()
            .map(|&b| {
                if b == OCCUPANCY_UNKNOWN {
                    unknown
                } else {
                    f32::from(b) / 254.0
                }
            })
            .collect())
    }

    /// Heat flux per cell, W/m² (`f32_le` grids), checked against [`Limits::DEFAULT`].
    pub fn heat_flux_w_m2(&self) -> Result<Vec<f32>, ProtoError> {
        self.heat_flux_w_m2_with(&Limits::DEFAULT)
    }

    /// [`Grid::heat_flux_w_m2`] with explicit limits.
    pub fn heat_flux_w_m2_with(&self, limits: &Limits) -> Result<Vec<f32>, ProtoError> {
        self.expect_encoding(GridEncoding::F32Le)?;
        self.check_layout(limits.max_cells)?;
        validate::f32_le_finite("data", &self.data)?;
        Ok(bulk::f32_le(&self.data).collect())
    }
}

/// The `occupancy_u8` byte of occupancy `o`: clamped to `[0, 1]`, `round(O·254)`; NaN is
/// unknown (255). What [`Grid::occupancy_from_f32`] stores, for a grid patched in place.
#[must_use]
#[inline]
pub fn occupancy_byte(o: f32) -> u8 {
    if o.is_nan() {
        OCCUPANCY_UNKNOWN
    } else {
        // `v.round() as u8`, without the call to libm's `roundf` (no SSE4.1 in the baseline
        // target): v is in [0, 254], so the cast truncates it to an integer `t`, `v - t` is
        // exact (a multiple of v's ulp, under 1), and round-half-away-from-zero adds one from
        // one half on.
        let v = o.clamp(0.0, 1.0) * 254.0;
        let t = v as u8;
        t + u8::from(v - f32::from(t) >= 0.5)
    }
}

/// Geometry valid (no cell limit: the values already exist in memory) and one value per cell.
fn check_values(spec: &GridSpec, len: usize, encoding: GridEncoding) -> Result<(), ProtoError> {
    let cells = spec.check(u64::MAX)?;
    if len as u64 == cells {
        Ok(())
    } else {
        Err(ProtoError::Invalid {
            field: "values".to_owned(),
            reason: format!(
                "{len} values for a {} × {} {encoding} grid of {cells} cells",
                spec.width, spec.height
            ),
        })
    }
}

impl Validate for Grid {
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError> {
        validate::header(&self.frame_id, &self.robot_id, limits)?;
        self.check_layout(limits.max_cells)?;
        match self.encoding {
            GridEncoding::OccupancyU8 => Ok(()),
            GridEncoding::F32Le => validate::f32_le_finite("data", &self.data),
        }
    }
}

impl_stamped!(Grid);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_occupancy_byte_rounds_as_round_does() {
        let want = |o: f32| {
            if o.is_nan() {
                OCCUPANCY_UNKNOWN
            } else {
                (o.clamp(0.0, 1.0) * 254.0).round() as u8
            }
        };
        // A spread of the f32 values in [0, 1], and every value within 256 ulps of each
        // rounding boundary k + 1/2 (and of each integer).
        let mut values: Vec<f32> = (0..=0x3f80_0000_u32)
            .step_by(997)
            .map(f32::from_bits)
            .collect();
        for k in 0..=508_u32 {
            let at = (k as f32 * 0.5) / 254.0;
            let bits = at.to_bits();
            values.extend((bits.saturating_sub(256)..=bits + 256).map(f32::from_bits));
        }
        values.extend([
            -0.0,
            -1.0,
            2.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            1.0,
        ]);
        for o in values {
            assert_eq!(occupancy_byte(o), want(o), "{o:e}");
        }
    }
}
