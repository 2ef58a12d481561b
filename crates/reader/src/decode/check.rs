//! The checks every decoder applies to what it decoded before it is used: finite values, a
//! position in range and a plausible speed.

use crate::samples::Bad;

/// Largest plausible vehicle speed, m/s: faster GNSS records are rejected.
pub const MAX_SPEED_MPS: f64 = 300.0;

pub(crate) fn finite(values: &[f64]) -> std::result::Result<(), Bad> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Bad::new("not finite", "a value is NaN or infinite"))
    }
}

/// A GNSS position in range (latitude within ±90°, longitude within ±360°) and a horizontal
/// speed up to [`MAX_SPEED_MPS`].
pub(crate) fn plausible(
    latitude_deg: f64,
    longitude_deg: f64,
    north_mps: f64,
    east_mps: f64,
) -> std::result::Result<(), Bad> {
    if latitude_deg.abs() > 90.0 || longitude_deg.abs() > 360.0 {
        return Err(Bad::new(
            "out of range",
            format!("latitude {latitude_deg} deg, longitude {longitude_deg} deg"),
        ));
    }
    let speed = north_mps.hypot(east_mps);
    if speed > MAX_SPEED_MPS {
        return Err(Bad::new(
            "out of range",
            format!("speed {speed:.1} m/s above {MAX_SPEED_MPS} m/s"),
        ));
    }
    Ok(())
}
