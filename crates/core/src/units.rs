//! Units and angle helpers, defined once.
//!
//! Each constant is written the way the code that uses it computes it: `x * DEG` is
//! `x * (π / 180)` and `x * RAD2DEG` is `x * (180 / π)`, which round differently from
//! `x.to_radians()` / `x.to_degrees()` in the last bit; outputs are compared byte for byte,
//! so a call site keeps the form it was measured with.

use std::f64::consts::PI;

/// One degree, rad.
pub const DEG: f64 = PI / 180.0;
/// One arcminute, rad.
pub const ARCMIN: f64 = PI / 180.0 / 60.0;
/// One degree per hour, rad/s.
pub const DEG_PER_H: f64 = PI / 180.0 / 3600.0;
/// Radians to degrees.
pub const RAD2DEG: f64 = 180.0 / PI;
/// Radians to arcminutes.
pub const RAD2ARCMIN: f64 = RAD2DEG * 60.0;
/// Seconds in an hour's square root, √s per √h (`x per √h = x / RT_H per √s`).
pub const RT_H: f64 = 60.0;
/// Nanoseconds per second.
pub const NS_PER_S: i64 = 1_000_000_000;

/// A duration or a time in ns as seconds, `ns · 1e-9` (reports, gaps and intervals).
pub fn ns_to_s(ns: i64) -> f64 {
    ns as f64 * 1e-9
}

/// A sensor time in seconds as the model uses it: `sec + nsec·1e-9` in f64, exactly as the
/// reference implementation computes it, so that interpolation weights and intervals agree to
/// the last bit (MODEL.md "Discretisation"; the f64 rounding, ~2e-7 s at today's Unix times,
/// is far below any effect on the estimate, but not below the 1e-4 arcmin bar of a
/// state-by-state comparison).
pub fn seconds(time_ns: i64) -> f64 {
    time_ns.div_euclid(NS_PER_S) as f64 + time_ns.rem_euclid(NS_PER_S) as f64 * 1e-9
}

/// Seconds as the nearest whole nanosecond (times and offsets given in seconds).
pub fn s_to_ns(s: f64) -> i64 {
    (s * 1e9).round() as i64
}

/// A heading in degrees wrapped to [0, 360).
pub fn wrap_heading_deg(h: f64) -> f64 {
    h.rem_euclid(360.0)
}

/// `a − b` in degrees, wrapped to [−180, 180).
pub fn heading_difference_deg(a: f64, b: f64) -> f64 {
    (a - b + 180.0).rem_euclid(360.0) - 180.0
}

/// The heading a fraction `w` of the way from `a` to `b` (deg) the short way round, in [0, 360).
pub fn lerp_heading_deg(a: f64, b: f64, w: f64) -> f64 {
    wrap_heading_deg(a + w * heading_difference_deg(b, a))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_split_whole_and_fraction() {
        assert_eq!(seconds(1_500_000_000), 1.5);
        assert_eq!(seconds(-500_000_000), -0.5);
        assert_eq!(ns_to_s(2_000_000_000), 2.0);
        assert_eq!(s_to_ns(1.5e-9), 2);
        assert_eq!(wrap_heading_deg(-10.0), 350.0);
    }

    #[test]
    fn headings_wrap_the_short_way() {
        assert_eq!(heading_difference_deg(10.0, 350.0), 20.0);
        assert_eq!(heading_difference_deg(350.0, 10.0), -20.0);
        assert_eq!(lerp_heading_deg(350.0, 10.0, 0.5), 0.0);
        assert!((DEG * RAD2DEG - 1.0).abs() < 1e-15 && (ARCMIN * RAD2ARCMIN - 1.0).abs() < 1e-15);
    }
}
