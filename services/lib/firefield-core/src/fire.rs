//! The fire model of docs/method.md: a hemisphere radiating by the Stefan–Boltzmann law, its
//! heat flux falling with the inverse square of the distance, and the danger threshold.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

/// Stefan–Boltzmann constant σ, W m⁻² K⁻⁴ (CODATA 2018, exact in SI since 2019).
pub const STEFAN_BOLTZMANN_W_M2_K4: f64 = 5.670_374_419e-8;
/// Assumed fire surface temperature T0 = 1200 °C.
pub const FIRE_TEMPERATURE_K: f64 = 1473.15;
/// Correction factor γ of the paper's Eq. 2.
pub const GAMMA: f64 = 0.4;
/// Radiative fraction χ (Hamins et al.).
pub const CHI: f64 = 0.35;
/// Danger threshold at caution 1, W/m² (the paper's 2.5 kW/m²).
pub const Q_DANGER_BASE_W_M2: f64 = 2500.0;
/// Caution below this is taken as this (the paper's `max(0.1, φ)`).
pub const MIN_CAUTION: f64 = 0.1;

/// Why a fire could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FireError {
    #[error("{name} must be finite, got {value}")]
    NotFinite { name: &'static str, value: f64 },
    #[error("{name} must be positive, got {value}")]
    NotPositive { name: &'static str, value: f64 },
    #[error("{name} must not be negative, got {value}")]
    Negative { name: &'static str, value: f64 },
}

fn finite(name: &'static str, value: f64) -> Result<f64, FireError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(FireError::NotFinite { name, value })
    }
}

fn positive(name: &'static str, value: f64) -> Result<f64, FireError> {
    if finite(name, value)? > 0.0 {
        Ok(value)
    } else {
        Err(FireError::NotPositive { name, value })
    }
}

/// Radiated power of a hemisphere of radius `radius_m`: `P = σ · 2πR² · T0⁴ · γ`.
#[must_use]
pub fn power_from_radius_w(radius_m: f64) -> f64 {
    STEFAN_BOLTZMANN_W_M2_K4 * hemisphere_area_m2(radius_m) * FIRE_TEMPERATURE_K.powi(4) * GAMMA
}

/// Emitting area of the hemisphere, `A = 2πR²`.
#[must_use]
pub fn hemisphere_area_m2(radius_m: f64) -> f64 {
    2.0 * std::f64::consts::PI * radius_m * radius_m
}

/// The hemisphere radius that radiates `power_w`, inverse of [`power_from_radius_w`].
#[must_use]
pub fn radius_from_power_m(power_w: f64) -> f64 {
    let area_m2 = power_w / (STEFAN_BOLTZMANN_W_M2_K4 * FIRE_TEMPERATURE_K.powi(4) * GAMMA);
    (area_m2 / (2.0 * std::f64::consts::PI)).sqrt()
}

/// Radius of the circle circumscribing an `a × b` rectangle, `R = sqrt(a² + b²) / 2`.
#[must_use]
pub fn radius_from_footprint_m(a_m: f64, b_m: f64) -> f64 {
    a_m.hypot(b_m) / 2.0
}

/// Radius of the fire fitted to an axis-aligned bounding box: the circle circumscribing the
/// rectangle of the two largest of its three extents.
#[must_use]
pub fn radius_from_extents_m(extents_m: [f64; 3]) -> f64 {
    let mut e = extents_m;
    e.sort_by(|x, y| y.total_cmp(x));
    radius_from_footprint_m(e[0], e[1])
}

/// The danger threshold `q_danger = 2500 W/m² / max(0.1, φ)` for caution `φ`.
#[must_use]
pub fn q_danger_w_m2(caution: f64) -> f64 {
    Q_DANGER_BASE_W_M2 / caution.max(MIN_CAUTION)
}

/// The caution parameter φ, validated on construction (finite, non-negative).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Caution(f64);

impl Caution {
    pub fn new(caution: f64) -> Result<Self, FireError> {
        if finite("caution", caution)? < 0.0 {
            return Err(FireError::Negative {
                name: "caution",
                value: caution,
            });
        }
        Ok(Self(caution))
    }

    #[must_use]
    pub fn value(self) -> f64 {
        self.0
    }

    #[must_use]
    pub fn q_danger_w_m2(self) -> f64 {
        q_danger_w_m2(self.0)
    }
}

impl Default for Caution {
    fn default() -> Self {
        Self(1.0)
    }
}

/// A modelled fire: a hemisphere of radius `radius_m` at `(x_m, y_m)` radiating `power_w`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fire {
    pub x_m: f64,
    pub y_m: f64,
    pub radius_m: f64,
    pub power_w: f64,
    /// The horizontal extent of the hot cluster the fire was fitted to (`None`: a fire given
    /// by its radius or power, an operator's): where the burning object is, which does not
    /// shade its own heat ([`crate::footprint`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub extent_m: Option<Extent>,
}

/// An axis-aligned rectangle of the map, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Extent {
    pub min_xy_m: [f64; 2],
    pub max_xy_m: [f64; 2],
}

impl Fire {
    /// A fire of the given hemisphere radius; its power follows from the Stefan–Boltzmann law.
    pub fn from_radius(x_m: f64, y_m: f64, radius_m: f64) -> Result<Self, FireError> {
        let radius_m = positive("fire radius_m", radius_m)?;
        Ok(Self {
            x_m: finite("fire x_m", x_m)?,
            y_m: finite("fire y_m", y_m)?,
            radius_m,
            power_w: power_from_radius_w(radius_m),
            extent_m: None,
        })
    }

    /// A fire of known power (an operator's estimate); its radius is that of the hemisphere that
    /// radiates this power.
    pub fn from_power(x_m: f64, y_m: f64, power_w: f64) -> Result<Self, FireError> {
        let power_w = positive("fire power_w", power_w)?;
        Ok(Self {
            x_m: finite("fire x_m", x_m)?,
            y_m: finite("fire y_m", y_m)?,
            radius_m: radius_from_power_m(power_w),
            power_w,
            extent_m: None,
        })
    }

    /// The fire's centre on the map, m.
    #[must_use]
    pub fn xy_m(&self) -> Point2<f64> {
        Point2::new(self.x_m, self.y_m)
    }

    /// The fire's [`FluxKernel`]: its heat flux at any point, as every heat flux of the crate
    /// is computed.
    #[must_use]
    #[inline]
    pub fn flux_kernel(&self) -> FluxKernel {
        FluxKernel::new(self)
    }

    /// Radiative heat flux at `distance_m` from the centre, `q(r) = P χ / (4π r²)`; inside the
    /// hemisphere (`r < R`) it is `q(R)`. The [`FluxKernel`] at `d² = r · r`, `r` the distance
    /// clamped to `R` first (the same bits as the kernel's own clamp for every distance that is
    /// not negative; a negative or NaN distance gives `q(R)`).
    #[must_use]
    pub fn flux_at_distance_w_m2(&self, distance_m: f64) -> f64 {
        let r = distance_m.max(self.radius_m);
        self.flux_kernel().at_d2_w_m2(r * r)
    }

    /// Heat flux at a map point (2D distance to the centre): [`FluxKernel::at_w_m2`], bit for
    /// bit what the field adds for this fire at a cell centre `(x_m, y_m)`.
    #[must_use]
    pub fn flux_at_w_m2(&self, x_m: f64, y_m: f64) -> f64 {
        self.flux_kernel().at_w_m2(x_m, y_m)
    }

    /// Whether a map point lies inside the fire's hemisphere (a lethal cell).
    #[must_use]
    pub fn contains(&self, x_m: f64, y_m: f64) -> bool {
        (x_m - self.x_m).hypot(y_m - self.y_m) < self.radius_m
    }

    /// The distance at which the flux falls to `q_danger`, `sqrt(P χ / (4π q_danger))`.
    #[must_use]
    pub fn safe_distance_m(&self, q_danger_w_m2: f64) -> f64 {
        safe_distance_m(self.power_w, q_danger_w_m2)
    }

    /// Emitting area `2πR²`.
    #[must_use]
    pub fn area_m2(&self) -> f64 {
        hemisphere_area_m2(self.radius_m)
    }
}

/// One fire's radiative heat flux: the one evaluation of the inverse-square law that every
/// heat flux of the crate comes from ([`Fire::flux_at_w_m2`], [`Fire::flux_at_distance_w_m2`],
/// the field's passes in [`crate::field`], the incremental field's re-evaluation in
/// [`crate::incremental`]), so that they agree bit for bit by construction.
///
/// It computes `q(r) = P χ / (4π r²)`, W/m², for `P` the fire's power (W), `χ` the radiative
/// fraction [`CHI`] and `r` the 2D distance (m) from the fire's centre, clamped to the
/// hemisphere's radius `R`: inside the hemisphere (`r < R`) the flux is `q(R)`.
///
/// The floating-point evaluation is part of the contract (IEEE 754 binary64, rounding to
/// nearest; Rust fuses no multiply-add unless asked):
/// 1. once per fire, `k = (P · χ) / (4 · π)` (W) and `R² = R · R` (m²);
/// 2. per point `(x, y)`, `dx = x − x_fire`, `dy = y − y_fire` and `d² = dx · dx + dy · dy`,
///    the two products rounded, then their sum ([`Self::d2_m2`]; not `hypot(dx, dy)²`);
/// 3. `q = k / max(d², R²)`, the maximum taken as `if d² > R² { d² } else { R² }`
///    ([`Self::clamped_d2_m2`]: `d².max(R²)` for every `R²` that is not NaN, and `R²` for a NaN
///    `d²`).
///
/// The field sums the fluxes of several fires per cell in f64, in the fires' order, from +0.0
/// (a fire a cell does not see adds +0.0), then rounds the sum to f32.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FluxKernel {
    x_m: f64,
    y_m: f64,
    /// `R²`, m².
    radius2_m2: f64,
    /// `P χ / (4π)`, W.
    k_w: f64,
}

impl FluxKernel {
    /// The kernel of `fire` (step 1 of the evaluation).
    #[must_use]
    #[inline]
    pub fn new(fire: &Fire) -> Self {
        Self {
            x_m: fire.x_m,
            y_m: fire.y_m,
            radius2_m2: fire.radius_m * fire.radius_m,
            k_w: fire.power_w * CHI / (4.0 * std::f64::consts::PI),
        }
    }

    /// The squared 2D distance `d² = dx · dx + dy · dy` from the fire's centre to `(x_m, y_m)`,
    /// m² (step 2).
    #[must_use]
    #[inline]
    pub fn d2_m2(&self, x_m: f64, y_m: f64) -> f64 {
        let (dx, dy) = (x_m - self.x_m, y_m - self.y_m);
        dx * dx + dy * dy
    }

    /// `max(d², R²)`, m²: the squared distance clamped to the hemisphere (step 3's maximum).
    #[must_use]
    #[inline]
    pub fn clamped_d2_m2(&self, d2_m2: f64) -> f64 {
        // Branch-free (a compare and a select, which vectorise); `f64::max` would also test for
        // NaN, which no d² of a finite point and a valid fire is.
        if d2_m2 > self.radius2_m2 {
            d2_m2
        } else {
            self.radius2_m2
        }
    }

    /// The heat flux at squared distance `d2_m2` (m²) from the centre, W/m² (step 3).
    #[must_use]
    #[inline]
    pub fn at_d2_w_m2(&self, d2_m2: f64) -> f64 {
        self.k_w / self.clamped_d2_m2(d2_m2)
    }

    /// The heat flux at the map point `(x_m, y_m)`, W/m²: [`Self::at_d2_w_m2`] of
    /// [`Self::d2_m2`].
    #[must_use]
    #[inline]
    pub fn at_w_m2(&self, x_m: f64, y_m: f64) -> f64 {
        self.at_d2_w_m2(self.d2_m2(x_m, y_m))
    }

    /// Whether squared distance `d2_m2` lies inside the hemisphere, `d² < R²`: the field's
    /// lethal inside-a-fire cells.
    #[must_use]
    #[inline]
    pub fn is_inside(&self, d2_m2: f64) -> bool {
        d2_m2 < self.radius2_m2
    }
}

/// The safe distance of a fire of power `power_w`: `sqrt(P χ / (4π q_danger))`.
#[must_use]
pub fn safe_distance_m(power_w: f64, q_danger_w_m2: f64) -> f64 {
    (power_w * CHI / (4.0 * std::f64::consts::PI * q_danger_w_m2)).sqrt()
}

/// The safe distance implied by a flux `measured_w_m2` measured at `distance_m` from the fire,
/// assuming the inverse-square law: `d · sqrt(q_measured / q_danger)`.
#[must_use]
pub fn measured_safe_distance_m(measured_w_m2: f64, distance_m: f64, q_danger_w_m2: f64) -> f64 {
    distance_m * (measured_w_m2 / q_danger_w_m2).sqrt()
}

/// The total radiative output implied by a flux measured at a distance, assuming isotropic
/// radiation: `q · 4π d²` (the paper's "approximately 16 kW").
#[must_use]
pub fn measured_radiative_power_w(measured_w_m2: f64, distance_m: f64) -> f64 {
    measured_w_m2 * 4.0 * std::f64::consts::PI * distance_m * distance_m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_to(x: f64, digits: i32) -> f64 {
        let s = 10f64.powi(digits);
        (x * s).round() / s
    }

    /// The paper's validation numbers (docs/method.md).
    #[test]
    fn the_papers_validation_numbers_come_out() {
        let fire = Fire::from_power(0.0, 0.0, 78_500.0).unwrap();
        // 10.797 kW/m²: the paper prints 10.79 (truncated); two decimals either way within 0.01.
        let q = fire.flux_at_distance_w_m2(0.45);
        assert!((q / 1000.0 - 10.79).abs() < 0.01, "{q}");
        let d = fire.safe_distance_m(q_danger_w_m2(1.0));
        // The paper prints 0.93 m (0.935 m to three digits).
        assert_eq!((d * 100.0).floor() / 100.0, 0.93);
        assert_eq!(round_to(d, 3), 0.935);
        assert!((fire.area_m2() - 0.735).abs() < 5e-4, "{}", fire.area_m2());
        assert_eq!(round_to(fire.radius_m, 3), 0.342);
        // The calorimetric 6.4 kW/m² at 0.45 m.
        let measured = measured_safe_distance_m(6400.0, 0.45, 2500.0);
        assert!((0.71..=0.72).contains(&round_to(measured, 2)), "{measured}");
        assert_eq!(round_to(d - measured, 2), 0.22);
        assert_eq!(
            round_to(measured_radiative_power_w(6400.0, 0.45) / 1000.0, 0),
            16.0
        );
    }

    #[test]
    fn radius_0_342_radiates_78_5_kw() {
        let p = power_from_radius_w(0.342);
        assert_eq!(round_to(p / 1000.0, 1), 78.5);
        assert!((radius_from_power_m(p) - 0.342).abs() < 1e-12);
    }

    #[test]
    fn flux_follows_the_inverse_square_outside_the_hemisphere() {
        let fire = Fire::from_radius(1.0, 2.0, 0.3).unwrap();
        let q1 = fire.flux_at_distance_w_m2(1.0);
        let q2 = fire.flux_at_distance_w_m2(2.0);
        assert!((q1 / q2 - 4.0).abs() < 1e-12);
        // Inside the hemisphere the flux is clamped to q(R).
        assert_eq!(
            fire.flux_at_distance_w_m2(0.0),
            fire.flux_at_distance_w_m2(0.3)
        );
        assert!(fire.contains(1.1, 2.1));
        assert!(!fire.contains(1.0, 2.31));
        // q(d_safe) = q_danger.
        let qd = q_danger_w_m2(2.0);
        let d = fire.safe_distance_m(qd);
        assert!((fire.flux_at_distance_w_m2(d) - qd).abs() < 1e-9);
    }

    proptest::proptest! {
        /// The kernel evaluates in the order it documents, bit for bit, and `Fire`'s fluxes are
        /// the kernel's.
        #[test]
        fn the_flux_kernel_keeps_its_evaluation_order(
            power_w in 1.0f64..1e7, fx in -50.0f64..50.0, fy in -50.0f64..50.0,
            x in -60.0f64..60.0, y in -60.0f64..60.0, distance_m in 0.0f64..60.0,
        ) {
            let fire = Fire::from_power(fx, fy, power_w).unwrap();
            let kernel = fire.flux_kernel();
            let k = (fire.power_w * CHI) / (4.0 * std::f64::consts::PI);
            let r2 = fire.radius_m * fire.radius_m;
            let (dx, dy) = (x - fx, y - fy);
            let d2 = dx * dx + dy * dy;
            let want = k / d2.max(r2);
            proptest::prop_assert_eq!(kernel.d2_m2(x, y).to_bits(), d2.to_bits());
            proptest::prop_assert_eq!(kernel.at_w_m2(x, y).to_bits(), want.to_bits());
            proptest::prop_assert_eq!(fire.flux_at_w_m2(x, y).to_bits(), want.to_bits());
            proptest::prop_assert_eq!(kernel.is_inside(d2), d2 < r2);
            // By distance: the same bits as the kernel at d = distance².
            let by_d2 = kernel.at_d2_w_m2(distance_m * distance_m);
            proptest::prop_assert_eq!(fire.flux_at_distance_w_m2(distance_m).to_bits(), by_d2.to_bits());
        }

        /// Outside the hemisphere q(r)·r² is the same at every distance, and q(d_safe) = q_danger.
        #[test]
        fn flux_follows_the_inverse_square(
            power_w in 1.0f64..1e7, r1 in 0.0f64..50.0, r2 in 0.0f64..50.0, caution in 0.0f64..10.0,
        ) {
            let fire = Fire::from_power(0.0, 0.0, power_w).unwrap();
            let (r1, r2) = (r1.max(fire.radius_m), r2.max(fire.radius_m));
            let a = fire.flux_at_distance_w_m2(r1) * r1 * r1;
            let b = fire.flux_at_distance_w_m2(r2) * r2 * r2;
            proptest::prop_assert!((a - b).abs() <= 1e-9 * a);
            let qd = q_danger_w_m2(caution);
            let d = fire.safe_distance_m(qd);
            if d >= fire.radius_m {
                proptest::prop_assert!((fire.flux_at_distance_w_m2(d) / qd - 1.0).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn caution_scales_the_threshold_with_a_floor() {
        assert_eq!(q_danger_w_m2(1.0), 2500.0);
        assert_eq!(q_danger_w_m2(2.0), 1250.0);
        assert_eq!(q_danger_w_m2(0.05), 25_000.0);
        assert_eq!(q_danger_w_m2(0.0), 25_000.0);
        assert!(Caution::new(-1.0).is_err());
        assert!(Caution::new(f64::NAN).is_err());
    }

    #[test]
    fn footprint_and_extents_fit_the_circumscribed_circle() {
        assert!((radius_from_footprint_m(0.6, 0.8) - 0.5).abs() < 1e-15);
        // The smallest extent (height here) is ignored.
        assert!((radius_from_extents_m([0.1, 0.8, 0.6]) - 0.5).abs() < 1e-15);
    }

    #[test]
    fn bad_fires_are_refused() {
        assert!(Fire::from_radius(0.0, 0.0, 0.0).is_err());
        assert!(Fire::from_radius(f64::NAN, 0.0, 1.0).is_err());
        assert!(Fire::from_power(0.0, 0.0, -5.0).is_err());
        assert!(Fire::from_power(0.0, f64::INFINITY, 5.0).is_err());
    }
}
