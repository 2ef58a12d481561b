//! The one Earth model of dgkf.
//!
//! Two forms sit side by side, each where it belongs:
//! - [`Wgs84`]: the ellipsoid's radii of curvature, normal gravity and rotation rate, for the
//!   strapdown mechanisation (crates/nav) and the simulator's truth (crates/sim);
//! - [`Spherical`]: the seed paper's spherical Earth — the dg models' `[model] gravity_mps2`,
//!   `earth_radius_m` and `earth_rate_radps`, whose defaults the dg9 contract (and its
//!   reference match) fixes; also the flat-Earth radius of `/dgkf/pose`.

use nalgebra::Vector3;

/// WGS-84 rotation rate Ω, rad/s.
pub const WGS84_RATE_RADPS: f64 = 7.292_115e-5;

/// WGS-84 Earth: radii of curvature, normal gravity, rotation rate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wgs84 {
    /// Semi-major axis, m.
    pub semi_major_axis_m: f64,
    /// First eccentricity squared.
    pub eccentricity_sq: f64,
    /// Rotation rate Ω, rad/s.
    pub rate_radps: f64,
}

impl Default for Wgs84 {
    fn default() -> Self {
        Wgs84 {
            semi_major_axis_m: 6_378_137.0,
            eccentricity_sq: 6.694_379_990_14e-3,
            rate_radps: WGS84_RATE_RADPS,
        }
    }
}

impl Wgs84 {
    /// Meridian (north–south) and prime-vertical (east–west) radii of curvature at latitude
    /// `lat_rad`, m.
    pub fn radii_m(&self, lat_rad: f64) -> (f64, f64) {
        let s2 = lat_rad.sin().powi(2);
        let w = (1.0 - self.eccentricity_sq * s2).sqrt();
        let r_e = self.semi_major_axis_m / w;
        let r_n = self.semi_major_axis_m * (1.0 - self.eccentricity_sq) / (w * w * w);
        (r_n, r_e)
    }

    /// Normal gravity (Somigliana, with the free-air gradient), m/s².
    pub fn gravity_mps2(&self, lat_rad: f64, height_m: f64) -> f64 {
        let s2 = lat_rad.sin().powi(2);
        9.780_325_335_9 * (1.0 + 0.001_931_852_652_41 * s2)
            / (1.0 - self.eccentricity_sq * s2).sqrt()
            - 3.086e-6 * height_m
    }

    /// Earth rate in the platform frame (ENU), rad/s.
    pub fn rate_enu_radps(&self, lat_rad: f64) -> Vector3<f64> {
        Vector3::new(
            0.0,
            self.rate_radps * lat_rad.cos(),
            self.rate_radps * lat_rad.sin(),
        )
    }

    /// Transport rate of the platform (ENU) for velocity `v_enu` at latitude and height, rad/s.
    pub fn transport_rate_enu_radps(
        &self,
        lat_rad: f64,
        height_m: f64,
        v_enu: &Vector3<f64>,
    ) -> Vector3<f64> {
        let (r_n, r_e) = self.radii_m(lat_rad);
        let (rn, re) = (r_n + height_m, r_e + height_m);
        Vector3::new(-v_enu.y / rn, v_enu.x / re, v_enu.x * lat_rad.tan() / re)
    }
}

/// The seed paper's spherical Earth (the dg models' configured constants).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spherical {
    /// Gravity g, m/s².
    pub gravity_mps2: f64,
    /// Radius R, m.
    pub radius_m: f64,
    /// Rotation rate u, rad/s.
    pub rate_radps: f64,
}

impl Spherical {
    /// The defaults of INTERFACES.md: standard gravity, the mean radius, WGS-84's rate.
    pub const DEFAULT: Spherical = Spherical {
        gravity_mps2: 9.80665,
        radius_m: 6_371_000.0,
        rate_radps: WGS84_RATE_RADPS,
    };
}

impl Default for Spherical {
    fn default() -> Self {
        Spherical::DEFAULT
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wgs84_values() {
        let e = Wgs84::default();
        assert!((e.gravity_mps2(0.0, 0.0) - 9.780_325).abs() < 1e-6);
        assert!((e.gravity_mps2(std::f64::consts::FRAC_PI_2, 0.0) - 9.832_185).abs() < 1e-5);
        let (r_n, r_e) = e.radii_m(0.0);
        assert!((r_e - 6_378_137.0).abs() < 1e-6 && (r_n - 6_335_439.3).abs() < 1.0);
        // Moving east at 20 m/s on the equator: the platform turns about north at v/R.
        let w = e.transport_rate_enu_radps(0.0, 0.0, &Vector3::new(20.0, 0.0, 0.0));
        assert!((w.y - 20.0 / 6_378_137.0).abs() < 1e-15 && w.x == 0.0);
        assert_eq!(Spherical::default().radius_m, 6_371_000.0);
    }
}
