//! GNSS velocity derived from positions, for logs whose receiver recorded fixes
//! (`sensor_msgs/msg/NavSatFix`) but no velocity topic.
//!
//! Between two consecutive fixes `p₁` (time `t₁`) and `p₂` (`t₂`), `Δt = t₂ − t₁`:
//! `v = (p₂ − p₁) / Δt` in ENU (north = Δφ·(R_N + h), east = Δλ·(R_E + h)·cos φ at the mean
//! latitude φ and height h, up = Δh; WGS-84 radii), a two-point difference that is the
//! velocity at the time midway, `(t₁ + t₂) / 2`, where the sample is placed with the mean
//! position. Its sigma from the fixes' horizontal sigmas: `σ_v = √(σ₁² + σ₂²) / Δt`
//! (`√2·σ_p/Δt` for equal sigmas); a fix with an unknown covariance leaves it unknown (the
//! configured `[gnss] velocity_sigma_mps` then applies). The position gives the latitude only
//! (no position measurement: it is the same information as the velocity). No velocity is
//! derived across more than [`MAX_INTERVAL_NS`] (a gap) or from a fix not newer than the one
//! before.

use dgkf_core::earth::Wgs84;
use dgkf_core::units::heading_difference_deg;

use crate::cdr::RosFix;
use crate::samples::{Bad, GnssSample};

/// The longest interval between two fixes a velocity is derived over, ns.
pub const MAX_INTERVAL_NS: i64 = 2_000_000_000;

/// Derives velocities from consecutive fixes ([module docs](self)).
#[derive(Clone, Debug, Default)]
pub struct VelocityFromFixes {
    previous: Option<RosFix>,
}

impl VelocityFromFixes {
    /// The velocity between the previous fix and `fix` (None for the first fix, after a gap,
    /// or when `fix` is not newer); an implausible one (too fast, not finite) is an error.
    pub fn push(&mut self, fix: &RosFix) -> Result<Option<GnssSample>, Bad> {
        let Some(p) = self.previous.replace(fix.clone()) else {
            return Ok(None);
        };
        let dt_ns = fix.stamp_ns.saturating_sub(p.stamp_ns);
        if dt_ns <= 0 {
            self.previous = Some(p);
            return Ok(None);
        }
        if dt_ns > MAX_INTERVAL_NS {
            return Ok(None);
        }
        let dt = dgkf_core::units::ns_to_s(dt_ns);
        let lat_deg = 0.5 * (p.latitude_deg + fix.latitude_deg);
        let h = 0.5 * (p.altitude_m + fix.altitude_m);
        let dlon_deg = heading_difference_deg(fix.longitude_deg, p.longitude_deg);
        let (r_n, r_e) = Wgs84::default().radii_m(lat_deg.to_radians());
        // v = Δp / Δt in ENU.
        let vn = (fix.latitude_deg - p.latitude_deg).to_radians() * (r_n + h) / dt;
        let ve = dlon_deg.to_radians() * (r_e + h) * lat_deg.to_radians().cos() / dt;
        let vu = (fix.altitude_m - p.altitude_m) / dt;
        crate::decode::finite(&[vn, ve, vu])?;
        let longitude_deg = p.longitude_deg + 0.5 * dlon_deg;
        crate::decode::plausible(lat_deg, longitude_deg, vn, ve)?;
        // σ_v = √(σ₁² + σ₂²) / Δt.
        let sigma = match (
            p.horizontal_sigma_m(p.stamp_ns),
            fix.horizontal_sigma_m(fix.stamp_ns),
        ) {
            (Some(s1), Some(s2)) => Some(s1.hypot(s2) / dt),
            _ => None,
        };
        Ok(Some(GnssSample {
            time_ns: p.stamp_ns + dt_ns / 2,
            latitude_deg: lat_deg,
            longitude_deg,
            altitude_m: h,
            velocity_north_mps: vn,
            velocity_east_mps: ve,
            velocity_up_mps: vu,
            velocity_sigma_mps: sigma,
            position_sigma_m: None,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fix(t_s: f64, lat: f64, lon: f64, alt: f64, var: f64) -> RosFix {
        RosFix {
            stamp_ns: (t_s * 1e9) as i64,
            status: 0,
            latitude_deg: lat,
            longitude_deg: lon,
            altitude_m: alt,
            position_covariance: [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, var],
            position_covariance_type: 2,
        }
    }

    #[test]
    fn a_velocity_midway_between_two_fixes_with_its_sigma() {
        let mut d = VelocityFromFixes::default();
        assert_eq!(d.push(&fix(10.0, 45.0, 7.0, 100.0, 0.04)).unwrap(), None);
        // 1 m/s north, 2 m/s east and 0.5 m/s up over 0.5 s at 45° N.
        let (r_n, r_e) = Wgs84::default().radii_m(45f64.to_radians());
        let dlat = (0.5 / (r_n + 100.125)).to_degrees();
        let dlon = (1.0 / ((r_e + 100.125) * 45f64.to_radians().cos())).to_degrees();
        let g = d
            .push(&fix(10.5, 45.0 + dlat, 7.0 + dlon, 100.25, 0.04))
            .unwrap()
            .unwrap();
        assert_eq!(g.time_ns, 10_250_000_000);
        assert!((g.velocity_north_mps - 1.0).abs() < 1e-6, "{g:?}");
        assert!((g.velocity_east_mps - 2.0).abs() < 1e-6, "{g:?}");
        assert!((g.velocity_up_mps - 0.5).abs() < 1e-12, "{g:?}");
        // σ_v = √2 · 0.2 m / 0.5 s.
        let s = g.velocity_sigma_mps.unwrap();
        assert!((s - 2f64.sqrt() * 0.2 / 0.5).abs() < 1e-12, "{s}");
        assert_eq!(g.position_sigma_m, None);
        assert!((g.latitude_deg - (45.0 + dlat / 2.0)).abs() < 1e-12);
    }

    #[test]
    fn no_velocity_across_a_gap_backwards_or_across_the_antimeridian_the_long_way() {
        let mut d = VelocityFromFixes::default();
        d.push(&fix(0.0, 10.0, 179.99999, 0.0, 1.0)).unwrap();
        // Across ±180°: a short step east, not 360° west.
        let g = d
            .push(&fix(1.0, 10.0, -179.99999, 0.0, 1.0))
            .unwrap()
            .unwrap();
        assert!(
            g.velocity_east_mps > 0.0 && g.velocity_east_mps < 3.0,
            "{g:?}"
        );
        assert_eq!(d.push(&fix(1.0, 10.0, 0.0, 0.0, 1.0)).unwrap(), None);
        assert_eq!(d.push(&fix(0.5, 10.0, 0.0, 0.0, 1.0)).unwrap(), None);
        assert_eq!(d.push(&fix(4.0, 10.0, 0.0, 0.0, 1.0)).unwrap(), None);
        // Unknown covariance: unknown sigma.
        let mut f = fix(4.5, 10.0, 0.0, 0.0, 1.0);
        f.position_covariance_type = 0;
        assert_eq!(d.push(&f).unwrap().unwrap().velocity_sigma_mps, None);
        // A jump of a degree in 0.5 s is no vehicle's speed.
        let e = d.push(&fix(5.0, 11.0, 0.0, 0.0, 1.0)).unwrap_err();
        assert_eq!(e.kind, "out of range");
    }
}
