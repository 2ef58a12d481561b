//! GNSS velocity derived from positions, for logs whose receiver recorded fixes
//! (`sensor_msgs/msg/NavSatFix`) but no velocity topic.
//!
//! At each fix `p₁` (time `t₁`) between its neighbours `p₀` (`t₀`) and `p₂` (`t₂`), the
//! central difference `v₁ = (p₂ − p₀) / (t₂ − t₀)` in ENU (north = Δφ·(R_N + h), east =
//! Δλ·(R_E + h)·cos φ at the middle fix's latitude φ and height h, up = Δh; WGS-84 radii): the
//! velocity at `t₁` to second order for any spacing of the three, placed at the fix's own time
//! and position, so the epochs stay on the fix times. It is queued when `p₂` arrives (one
//! fix interval late, within the reader's reorder window).
//!
//! Its sigma, from the two fixes' horizontal sigmas and the interval: `σ_v = √(σ₀² + σ₂²) /
//! (t₂ − t₀)` (`σ_p/(√2·Δt)` for equal sigmas and spacing `Δt`); a fix with an unknown
//! covariance leaves it unknown (the configured `[gnss] velocity_sigma_mps` then applies).
//! Consecutive derived velocities share no fix, but every other one does (`v₁` and `v₃` both
//! use `p₂`, with opposite signs): the filter takes them as independent, which overstates what
//! a long run of them says about the velocity by at most that correlation (−½ for equal
//! sigmas). The position gives the latitude only (no position measurement: it is the same
//! information as the velocity). No velocity is derived across more than [`MAX_INTERVAL_NS`]
//! between neighbours (a gap) or from a fix not newer than the one before (dropped).

use dgkf_core::earth::Wgs84;
use dgkf_core::units::heading_difference_deg;

use crate::decode::cdr::RosFix;
use crate::samples::{Bad, GnssSample};

/// The longest interval between two consecutive fixes a velocity is derived across, ns: a
/// 1 Hz receiver's jitter, or one fix missed at 2 Hz, is not a gap.
pub const MAX_INTERVAL_NS: i64 = 2_500_000_000;

/// Derives velocities from consecutive fixes ([module docs](self)).
#[derive(Clone, Debug, Default)]
pub struct VelocityFromFixes {
    /// The two latest fixes, older first.
    before: Option<RosFix>,
    middle: Option<RosFix>,
}

impl VelocityFromFixes {
    /// The velocity at the previous fix, now that `fix` follows it (None until three fixes
    /// in a row without a gap); an implausible one (too fast, not finite) is an error.
    pub fn push(&mut self, fix: &RosFix) -> Result<Option<GnssSample>, Bad> {
        if let Some(m) = &self.middle {
            if fix.stamp_ns <= m.stamp_ns {
                return Ok(None);
            }
            if fix.stamp_ns - m.stamp_ns > MAX_INTERVAL_NS {
                // A gap: start again from this fix.
                (self.before, self.middle) = (None, None);
            }
        }
        let before = std::mem::replace(&mut self.before, self.middle.replace(fix.clone()));
        match (before, &self.middle, &self.before) {
            (Some(p0), Some(p2), Some(p1)) => central(&p0, p1, p2).map(Some),
            _ => Ok(None),
        }
    }
}

/// The central difference at `p1` from `p0` and `p2` ([module docs](self)).
fn central(p0: &RosFix, p1: &RosFix, p2: &RosFix) -> Result<GnssSample, Bad> {
    let dt = dgkf_core::units::ns_to_s(p2.stamp_ns - p0.stamp_ns);
    let (lat_deg, h) = (p1.latitude_deg, p1.altitude_m);
    let dlon_deg = heading_difference_deg(p2.longitude_deg, p0.longitude_deg);
    let (r_n, r_e) = Wgs84::default().radii_m(lat_deg.to_radians());
    // v = (p₂ − p₀) / (t₂ − t₀) in ENU.
    let vn = (p2.latitude_deg - p0.latitude_deg).to_radians() * (r_n + h) / dt;
    let ve = dlon_deg.to_radians() * (r_e + h) * lat_deg.to_radians().cos() / dt;
    let vu = (p2.altitude_m - p0.altitude_m) / dt;
    crate::decode::check::finite(&[vn, ve, vu, lat_deg, p1.longitude_deg, h])?;
    crate::decode::check::plausible(lat_deg, p1.longitude_deg, vn, ve)?;
    // σ_v = √(σ₀² + σ₂²) / (t₂ − t₀).
    let sigma = match (
        p0.horizontal_sigma_m(p0.stamp_ns),
        p2.horizontal_sigma_m(p2.stamp_ns),
    ) {
        (Some(s0), Some(s2)) => Some(s0.hypot(s2) / dt),
        _ => None,
    };
    Ok(GnssSample {
        time_ns: p1.stamp_ns,
        latitude_deg: lat_deg,
        longitude_deg: p1.longitude_deg,
        altitude_m: h,
        velocity_north_mps: vn,
        velocity_east_mps: ve,
        velocity_up_mps: vu,
        velocity_sigma_mps: sigma,
        position_sigma_m: None,
    })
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
    fn a_central_velocity_at_the_middle_fix_with_its_sigma() {
        let mut d = VelocityFromFixes::default();
        // 1 m/s north, 2 m/s east and 0.5 m/s up, fixes 0.25 s apart at 45° N.
        let (r_n, r_e) = Wgs84::default().radii_m(45f64.to_radians());
        let dlat = (0.25 / (r_n + 100.125)).to_degrees();
        let dlon = (0.5 / ((r_e + 100.125) * 45f64.to_radians().cos())).to_degrees();
        let at = |k: f64| {
            fix(
                10.0 + 0.25 * k,
                45.0 + k * dlat,
                7.0 + k * dlon,
                100.0 + k * 0.125,
                0.04,
            )
        };
        assert_eq!(d.push(&at(0.0)).unwrap(), None);
        assert_eq!(d.push(&at(1.0)).unwrap(), None);
        let g = d.push(&at(2.0)).unwrap().unwrap();
        // At the middle fix, its position.
        assert_eq!(g.time_ns, 10_250_000_000);
        assert_eq!((g.latitude_deg, g.longitude_deg), (45.0 + dlat, 7.0 + dlon));
        assert!((g.velocity_north_mps - 1.0).abs() < 1e-5, "{g:?}");
        assert!((g.velocity_east_mps - 2.0).abs() < 1e-5, "{g:?}");
        assert!((g.velocity_up_mps - 0.5).abs() < 1e-12, "{g:?}");
        // σ_v = √2 · 0.2 m / 0.5 s.
        let s = g.velocity_sigma_mps.unwrap();
        assert!((s - 2f64.sqrt() * 0.2 / 0.5).abs() < 1e-12, "{s}");
        assert_eq!(g.position_sigma_m, None);
        // The next fix gives the next one.
        assert_eq!(d.push(&at(3.0)).unwrap().unwrap().time_ns, 10_500_000_000);
    }

    #[test]
    fn no_velocity_across_a_gap_backwards_or_across_the_antimeridian_the_long_way() {
        let mut d = VelocityFromFixes::default();
        d.push(&fix(0.0, 10.0, 179.99998, 0.0, 1.0)).unwrap();
        d.push(&fix(1.0, 10.0, 179.99999, 0.0, 1.0)).unwrap();
        // Across ±180°: a short step east, not 360° west.
        let g = d
            .push(&fix(2.0, 10.0, -179.99999, 0.0, 1.0))
            .unwrap()
            .unwrap();
        assert!(
            g.velocity_east_mps > 0.0 && g.velocity_east_mps < 3.0,
            "{g:?}"
        );
        // Not newer: dropped, and the next fix continues from the one before it.
        assert_eq!(d.push(&fix(2.0, 10.0, 0.0, 0.0, 1.0)).unwrap(), None);
        assert_eq!(d.push(&fix(1.5, 10.0, 0.0, 0.0, 1.0)).unwrap(), None);
        assert!(d
            .push(&fix(3.0, 10.0, -179.99998, 0.0, 1.0))
            .unwrap()
            .is_some());
        // A gap (3 s): two more fixes before the next velocity.
        assert_eq!(d.push(&fix(6.0, 10.0, 0.0, 0.0, 1.0)).unwrap(), None);
        assert_eq!(d.push(&fix(6.5, 10.0, 0.0, 0.0, 1.0)).unwrap(), None);
        // Unknown covariance: unknown sigma.
        let mut f = fix(7.0, 10.0, 0.0, 0.0, 1.0);
        f.position_covariance_type = 0;
        assert_eq!(d.push(&f).unwrap().unwrap().velocity_sigma_mps, None);
        // A jump of a degree in 0.5 s is no vehicle's speed.
        let e = d.push(&fix(7.5, 11.0, 0.0, 0.0, 1.0)).unwrap_err();
        assert_eq!(e.kind, "out of range");
        // A 1 Hz receiver with jitter (1.02 s, 1.1 s) is not gapped.
        let mut d = VelocityFromFixes::default();
        for t in [0.0, 1.02, 2.12] {
            let v = d.push(&fix(t, 10.0, 0.0, 0.0, 1.0)).unwrap();
            assert_eq!(v.is_some(), t > 2.0, "{t}");
        }
    }
}
