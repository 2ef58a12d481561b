//! Strapdown mechanisation of a virtual directional gyro.
//!
//! ```text
//! C_nb' = C_nb [ω_ib^b ×] − [ω_in^n ×] C_nb,     ω_in^n = ω_ie^n + ω_en^n
//! ω_ie^n = (0, Ω cos φ, Ω sin φ)                  Earth rate (ENU)
//! ω_en^n = (−v_N/(R_N+h), v_E/(R_E+h), v_E tan φ/(R_E+h))   transport rate
//! v'     = C_nb f^b − (2 ω_ie^n + ω_en^n) × v + g^n,  g^n = (0, 0, −g(φ, h))
//! φ' = v_N/(R_N+h),  λ' = v_E/((R_E+h) cos φ)
//! ```
//!
//! The attitude is a unit quaternion `q_nb` (body → platform), advanced per IMU interval by
//! the body increment `exp(ω_ib^b dt / 2)` on the right and the platform increment
//! `exp(−ω_in^n dt / 2)` on the left (rates held over the interval, first-order; at the
//! 100 Hz of a vehicle IMU the neglected coning error is far below the gyro noise). Only the
//! horizontal channel is mechanised: the vertical velocity is held at what the caller sets
//! (zero, or GNSS's), and the height comes from GNSS — the seed's DG has no vertical channel
//! and a free inertial vertical channel diverges.

use dgkf_core::earth::Wgs84;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// The mechanised state: attitude of the body on the virtual platform, velocity, position.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Strapdown {
    /// Body (FLU) → platform (ENU).
    pub q_nb: UnitQuaternion<f64>,
    /// Velocity on the platform (ENU), m/s: x is the east integrator, y the north (H) one.
    pub velocity_enu_mps: Vector3<f64>,
    /// Latitude, rad.
    pub latitude_rad: f64,
    /// Longitude, rad.
    pub longitude_rad: f64,
    /// Height (from GNSS), m.
    pub height_m: f64,
    /// The Earth model.
    pub earth: Wgs84,
    /// The last specific force resolved on the platform (ENU), m/s²: the virtual DG's
    /// horizontal-correction accelerometers are its x (east) and y (north, H) components.
    pub specific_force_enu_mps2: Vector3<f64>,
}

impl Strapdown {
    /// A mechanisation starting at attitude `q_nb`, at rest, at the given position.
    pub fn new(
        q_nb: UnitQuaternion<f64>,
        latitude_rad: f64,
        longitude_rad: f64,
        height_m: f64,
    ) -> Self {
        Strapdown {
            q_nb,
            velocity_enu_mps: Vector3::zeros(),
            latitude_rad,
            longitude_rad,
            height_m,
            earth: Wgs84::default(),
            specific_force_enu_mps2: Vector3::zeros(),
        }
    }

    /// `C_nb` as a matrix.
    pub fn c_nb(&self) -> Matrix3<f64> {
        self.q_nb.to_rotation_matrix().into_inner()
    }

    /// The virtual DG's heading reading: the body's forward axis on the platform, deg
    /// clockwise from north in [0, 360).
    pub fn heading_deg(&self) -> f64 {
        let x = self.q_nb * Vector3::x();
        dgkf_core::units::wrap_heading_deg(x.x.atan2(x.y).to_degrees())
    }

    /// Advances by `dt_s` with body rate `omega_b_radps` (FLU, rad/s) and specific force
    /// `f_b_mps2` (FLU, m/s², including the reaction to gravity), both held over the interval.
    pub fn step(&mut self, omega_b_radps: &Vector3<f64>, f_b_mps2: &Vector3<f64>, dt_s: f64) {
        // A zero, negative or NaN interval advances nothing.
        if dt_s.is_nan() || dt_s <= 0.0 {
            return;
        }
        let v = self.velocity_enu_mps;
        let earth = self.earth.at(self.latitude_rad, self.height_m);
        let w_ie = earth.rate_enu_radps;
        let w_en = earth.transport_rate_enu_radps(&v);
        // Specific force on the platform at the interval's mid-attitude (both half-steps).
        let q_mid = UnitQuaternion::from_scaled_axis(-(w_ie + w_en) * (0.5 * dt_s))
            * self.q_nb
            * UnitQuaternion::from_scaled_axis(omega_b_radps * (0.5 * dt_s));
        let f_n = q_mid * f_b_mps2;
        self.specific_force_enu_mps2 = f_n;
        // C_nb' = C_nb [ω_ib ×] − [ω_in ×] C_nb
        self.q_nb = UnitQuaternion::from_scaled_axis(-(w_ie + w_en) * dt_s)
            * self.q_nb
            * UnitQuaternion::from_scaled_axis(omega_b_radps * dt_s);
        // v' = f^n − (2 ω_ie + ω_en) × v + g^n, horizontal only.
        let g = Vector3::new(0.0, 0.0, -earth.gravity_mps2);
        let dv = (f_n - (2.0 * w_ie + w_en).cross(&v) + g) * dt_s;
        self.velocity_enu_mps.x += dv.x;
        self.velocity_enu_mps.y += dv.y;
        let (r_n, r_e) = earth.radii_m;
        let v_mid = (v + self.velocity_enu_mps) * 0.5;
        self.latitude_rad += v_mid.y / (r_n + self.height_m) * dt_s;
        self.longitude_rad += v_mid.x / ((r_e + self.height_m) * earth.cos_lat) * dt_s;
    }

    /// Removes a platform error: `psi_enu` is the small rotation (rad, ENU) of the computed
    /// platform from the true one — `(β, −α, γ)` in docs/model.md's notation, tilt about east,
    /// tilt about north, azimuth about up. The attitude is rotated back; velocity is resolved on
    /// the platform, so the caller corrects it together (issue: "rotate attitude and velocity
    /// together").
    pub fn remove_platform_error(&mut self, psi_enu: &Vector3<f64>) {
        // Computed platform n' = R(ψ) n: body vectors read on n' are R(ψ)⁻¹ · (on n), so
        // C_n'b = R(−ψ) C_nb and the true C_nb = R(ψ) C_n'b.
        self.q_nb = UnitQuaternion::from_scaled_axis(*psi_enu) * self.q_nb;
    }
}

/// Attitude from a specific force measured at rest (levelling) and a heading: `f_b` (FLU,
/// m/s²) points up in the body frame; `heading_deg` is the body's forward axis clockwise from
/// north. `None` when `f_b` is zero or the forward axis is vertical.
pub fn level_from_specific_force(
    f_b: &Vector3<f64>,
    heading_deg: f64,
) -> Option<UnitQuaternion<f64>> {
    let up = f_b.try_normalize(1e-9)?;
    let forward = (Vector3::x() - up * up.x).try_normalize(1e-6)?;
    let (s, c) = heading_deg.to_radians().sin_cos();
    // North in body coordinates: the forward axis turned counter-clockwise (seen from above)
    // by the heading; east = north × up.
    let north = forward * c + up.cross(&forward) * s;
    let east = north.cross(&up);
    // C_nb's rows are the platform axes in body coordinates.
    let c_nb = Matrix3::from_rows(&[east.transpose(), north.transpose(), up.transpose()]);
    Some(UnitQuaternion::from_matrix(&c_nb))
}

#[cfg(test)]
mod tests {
    use super::*;

    const LAT: f64 = 0.7; // rad, ~40°

    fn earth_rate_in_body(sd: &Strapdown) -> Vector3<f64> {
        sd.q_nb.inverse() * sd.earth.rate_enu_radps(sd.latitude_rad)
    }

    #[test]
    fn level_platform_at_rest_stays_level_and_still() {
        // A perfect IMU at rest senses the Earth rate and the reaction to gravity; an hour of
        // mechanisation at 100 Hz must keep the platform level, north and still.
        let q = level_from_specific_force(&Vector3::new(0.0, 0.0, 9.8), 30.0).unwrap();
        let mut sd = Strapdown::new(q, LAT, -1.8, 1600.0);
        let w_b = earth_rate_in_body(&sd);
        let f_b = sd.q_nb.inverse() * Vector3::new(0.0, 0.0, sd.earth.gravity_mps2(LAT, 1600.0));
        for _ in 0..360_000 {
            sd.step(&w_b, &f_b, 0.01);
        }
        // Round-off only: ~1e-11 rad after 360 000 steps.
        assert!(
            (sd.heading_deg() - 30.0).abs() < 1e-7,
            "{}",
            sd.heading_deg()
        );
        assert!(sd.velocity_enu_mps.norm() < 1e-6, "{}", sd.velocity_enu_mps);
        let up_b = sd.q_nb.inverse() * Vector3::z();
        assert!((up_b - Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn uncompensated_earth_rate_shows_as_heading_drift() {
        // A gyro that misses the vertical Earth rate: the platform turns at −Ω sin φ about
        // up, i.e. the DG heading reading drifts at +Ω sin φ (clockwise), ~9.7°/h at 40°.
        let q = level_from_specific_force(&Vector3::new(0.0, 0.0, 9.8), 0.0).unwrap();
        let mut sd = Strapdown::new(q, LAT, 0.0, 0.0);
        let f_b = Vector3::new(0.0, 0.0, sd.earth.gravity_mps2(LAT, 0.0));
        let w_horizontal = Vector3::new(0.0, sd.earth.rate_radps * LAT.cos(), 0.0);
        for _ in 0..36_000 {
            let w_b = sd.q_nb.inverse() * w_horizontal;
            sd.step(&w_b, &f_b, 0.01);
        }
        let drift_deg = sd.heading_deg();
        let expected = (sd.earth.rate_radps * LAT.sin() * 360.0).to_degrees();
        assert!(
            (drift_deg - expected).abs() < 0.02 * expected,
            "{drift_deg} vs {expected}"
        );
    }

    #[test]
    fn yaw_rate_turns_the_heading_clockwise_for_negative_z_rate() {
        // FLU: a positive z rate turns left (counter-clockwise from above): heading decreases.
        let q = level_from_specific_force(&Vector3::new(0.0, 0.0, 9.8), 90.0).unwrap();
        let mut sd = Strapdown::new(q, LAT, 0.0, 0.0);
        let f_b = Vector3::new(0.0, 0.0, sd.earth.gravity_mps2(LAT, 0.0));
        let w = earth_rate_in_body(&sd) + Vector3::new(0.0, 0.0, 10f64.to_radians());
        for _ in 0..300 {
            sd.step(&w, &f_b, 0.01);
        }
        assert!(
            (sd.heading_deg() - 60.0).abs() < 1e-3,
            "{}",
            sd.heading_deg()
        );
    }

    #[test]
    fn forward_acceleration_integrates_on_the_platforms_axes() {
        // Heading 30°, 1 m/s² forward for 10 s: 10 m/s along 30° (v_E = 5, v_N = 8.66).
        let q = level_from_specific_force(&Vector3::new(0.0, 0.0, 9.8), 30.0).unwrap();
        let mut sd = Strapdown::new(q, LAT, 0.0, 0.0);
        let g = sd.earth.gravity_mps2(LAT, 0.0);
        for _ in 0..1000 {
            let w = earth_rate_in_body(&sd);
            sd.step(&w, &Vector3::new(1.0, 0.0, g), 0.01);
        }
        let v = sd.velocity_enu_mps;
        // Coriolis and transport terms over 10 s at ≤ 10 m/s: below 1e-2 m/s.
        assert!(
            (v.x - 5.0).abs() < 1e-2 && (v.y - 10.0 * 30f64.to_radians().cos()).abs() < 1e-2,
            "{v}"
        );
        // The platform follows the Earth's curvature (transport rate) while this body does not
        // pitch with it: a relative tilt of v t / R ≈ 1e-5 rad, seen in the horizontal force.
        let f = sd.specific_force_enu_mps2;
        assert!(
            (f.x - 0.5).abs() < 1e-3 && (f.y - 30f64.to_radians().cos()).abs() < 1e-3,
            "{f}"
        );
    }

    #[test]
    fn levelling_recovers_a_tilt_and_the_heading() {
        // Body pitched nose-up by 5°: at rest it senses gravity's reaction tilted back.
        let pitch = 5f64.to_radians();
        let f_b = Vector3::new(9.8 * pitch.sin(), 0.0, 9.8 * pitch.cos());
        let q = level_from_specific_force(&f_b, 200.0).unwrap();
        let up_b = q.inverse() * Vector3::z();
        assert!((up_b - f_b.normalize()).norm() < 1e-12);
        let sd = Strapdown::new(q, LAT, 0.0, 0.0);
        assert!((sd.heading_deg() - 200.0).abs() < 1e-9);
        // The forward axis is raised by the pitch.
        let x_n = q * Vector3::x();
        assert!((x_n.z - pitch.sin()).abs() < 1e-12);
        assert!(level_from_specific_force(&Vector3::zeros(), 0.0).is_none());
        assert!(level_from_specific_force(&Vector3::new(9.8, 0.0, 0.0), 0.0).is_none());
    }

    #[test]
    fn removing_a_platform_error_restores_the_attitude() {
        let q = level_from_specific_force(&Vector3::new(0.0, 0.0, 9.8), 45.0).unwrap();
        let mut sd = Strapdown::new(q, LAT, 0.0, 0.0);
        let psi = Vector3::new(1e-3, -2e-3, 5e-3);
        // The computed platform is rotated by ψ: C_n'b = R(−ψ) C_nb.
        sd.q_nb = UnitQuaternion::from_scaled_axis(-psi) * q;
        // An azimuth error γ > 0 (counter-clockwise) makes the reading larger by γ.
        let reading = sd.heading_deg();
        assert!(
            (reading - 45.0 - psi.z.to_degrees()).abs() < 1e-3,
            "{reading}"
        );
        sd.remove_platform_error(&psi);
        assert!(sd.q_nb.angle_to(&q) < 1e-15);
    }
}
