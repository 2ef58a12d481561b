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
        self.radii_from_sin_sq(lat_rad.sin().powi(2))
    }

    /// Normal gravity (Somigliana, with the free-air gradient), m/s².
    pub fn gravity_mps2(&self, lat_rad: f64, height_m: f64) -> f64 {
        let s2 = lat_rad.sin().powi(2);
        self.gravity_from(s2, (1.0 - self.eccentricity_sq * s2).sqrt(), height_m)
    }

    /// Earth rate in the platform frame (ENU), rad/s.
    pub fn rate_enu_radps(&self, lat_rad: f64) -> Vector3<f64> {
        self.rate_from(lat_rad.sin(), lat_rad.cos())
    }

    /// Transport rate of the platform (ENU) for velocity `v_enu` at latitude and height, rad/s.
    pub fn transport_rate_enu_radps(
        &self,
        lat_rad: f64,
        height_m: f64,
        v_enu: &Vector3<f64>,
    ) -> Vector3<f64> {
        transport_rate(self.radii_m(lat_rad), lat_rad.tan(), height_m, v_enu)
    }

    /// Everything above at one latitude and height, each trigonometric function and square
    /// root taken once (the mechanisation's every sample needs them all); the same values to
    /// the bit as the functions one by one.
    pub fn at(&self, lat_rad: f64, height_m: f64) -> LocalEarth {
        let (sin, cos) = (lat_rad.sin(), lat_rad.cos());
        let s2 = sin.powi(2);
        let w = (1.0 - self.eccentricity_sq * s2).sqrt();
        LocalEarth {
            radii_m: self.radii_from(w),
            gravity_mps2: self.gravity_from(s2, w, height_m),
            rate_enu_radps: self.rate_from(sin, cos),
            cos_lat: cos,
            tan_lat: lat_rad.tan(),
            height_m,
        }
    }

    fn radii_from_sin_sq(&self, s2: f64) -> (f64, f64) {
        self.radii_from((1.0 - self.eccentricity_sq * s2).sqrt())
    }

    /// The radii from `w = √(1 − e² sin² φ)`.
    fn radii_from(&self, w: f64) -> (f64, f64) {
        let r_e = self.semi_major_axis_m / w;
        let r_n = self.semi_major_axis_m * (1.0 - self.eccentricity_sq) / (w * w * w);
        (r_n, r_e)
    }

    /// Gravity from `sin² φ` and `w = √(1 − e² sin² φ)`.
    fn gravity_from(&self, s2: f64, w: f64, height_m: f64) -> f64 {
        9.780_325_335_9 * (1.0 + 0.001_931_852_652_41 * s2) / w - 3.086e-6 * height_m
    }

    fn rate_from(&self, sin: f64, cos: f64) -> Vector3<f64> {
        Vector3::new(0.0, self.rate_radps * cos, self.rate_radps * sin)
    }
}

/// [`Wgs84`] at one latitude and height ([`Wgs84::at`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LocalEarth {
    /// Meridian and prime-vertical radii of curvature, m.
    pub radii_m: (f64, f64),
    /// Normal gravity, m/s².
    pub gravity_mps2: f64,
    /// Earth rate in the platform frame (ENU), rad/s.
    pub rate_enu_radps: Vector3<f64>,
    /// cos φ.
    pub cos_lat: f64,
    /// tan φ.
    pub tan_lat: f64,
    /// The height it is taken at, m.
    pub height_m: f64,
}

impl LocalEarth {
    /// Transport rate of the platform (ENU) for velocity `v_enu`, rad/s.
    pub fn transport_rate_enu_radps(&self, v_enu: &Vector3<f64>) -> Vector3<f64> {
        transport_rate(self.radii_m, self.tan_lat, self.height_m, v_enu)
    }
}

fn transport_rate(
    (r_n, r_e): (f64, f64),
    tan_lat: f64,
    height_m: f64,
    v_enu: &Vector3<f64>,
) -> Vector3<f64> {
    let (rn, re) = (r_n + height_m, r_e + height_m);
    Vector3::new(-v_enu.y / rn, v_enu.x / re, v_enu.x * tan_lat / re)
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

    #[test]
    fn local_earth_is_the_functions_one_by_one_to_the_bit() {
        let e = Wgs84::default();
        let v = Vector3::new(13.7, -4.1, 0.3);
        for lat_deg in [-89.9, -61.3, -0.7, 0.0, 1e-9, 40.097, 52.5, 89.99] {
            let lat: f64 = f64::to_radians(lat_deg);
            for h in [-400.0, 0.0, 1600.0, 11_000.0] {
                let at = e.at(lat, h);
                assert_eq!(at.radii_m, e.radii_m(lat));
                assert_eq!(at.gravity_mps2, e.gravity_mps2(lat, h));
                assert_eq!(at.rate_enu_radps, e.rate_enu_radps(lat));
                assert_eq!(at.cos_lat, lat.cos());
                assert_eq!(
                    at.transport_rate_enu_radps(&v),
                    e.transport_rate_enu_radps(lat, h, &v)
                );
            }
        }
        // Both sides above share the helpers: the values themselves, as the one-by-one
        // functions gave them before `at` existed (their bits at 1d233e0).
        let gold: [(f64, f64, [u64; 9]); 3] = [
            (
                -61.3,
                -400.0,
                [
                    0x41585b0fbbb4598b,
                    0x415864c08d3ac1b9,
                    0x4023a49107585bc6,
                    0x3f025c18c4f8cafc,
                    0xbf10c47380a522ca,
                    0x3ea58c74f5f9ca1a,
                    0x3ec1f91bac48d2bf,
                    0xbed06a0c45d05daa,
                    0x3fdebbfb561282d7,
                ],
            ),
            (
                40.097,
                1600.0,
                [
                    0x415844d0aa7322c1,
                    0x41585d50facad729,
                    0x402397fc285a7b63,
                    0x3f0d3eda9139e7de,
                    0x3f089fd8a95613ce,
                    0x3ea59e789568362c,
                    0x3ec1fd26caefab6f,
                    0x3ebe4af89ecdf160,
                    0x3fe87a832c30cfea,
                ],
            ),
            (
                89.99,
                11_000.0,
                [
                    0x4158699a67ec2386,
                    0x4158699a6801aa10,
                    0x402398b2c61b5dce,
                    0x3e4b54d1efac5ddd,
                    0x3f131da7cc755f92,
                    0x3ea575d549fd56f0,
                    0x3ec1ed5c520a185a,
                    0x3f8913b3b30e7df6,
                    0x3f26e05a676cb4e9,
                ],
            ),
        ];
        for (lat_deg, h, bits) in gold {
            let at = e.at(f64::to_radians(lat_deg), h);
            let t = at.transport_rate_enu_radps(&v);
            let values = [
                at.radii_m.0,
                at.radii_m.1,
                at.gravity_mps2,
                at.rate_enu_radps.y,
                at.rate_enu_radps.z,
                t.x,
                t.y,
                t.z,
                at.cos_lat,
            ];
            assert_eq!(values.map(f64::to_bits), bits, "at {lat_deg}°, {h} m");
        }
    }
}
