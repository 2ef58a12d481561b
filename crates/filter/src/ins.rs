//! The software DG's error model (`kind = "ins"`, issue 6): the consistent form of MODEL.md
//! with both horizontal channels, for a virtual platform mechanised from a strapdown IMU
//! (`dgkf-nav`). Same platform angles and velocity errors as `dg15-consistent`; the sensor
//! errors are the IMU's, fixed in the **body**, so they reach the platform through the
//! attitude `C_nb` — which turns with the vehicle (the issue's "body-fixed gyro biases rotate
//! relative to the virtual platform").
//!
//! States (SI): `beta` (ψ_E), `gamma` (ψ_U), `dv_n`, `alpha` (−ψ_N) as in docs/model.md, `dv_e`,
//! gyro bias errors `bg_x, bg_y, bg_z` (body FLU, rad/s), accelerometer bias errors `ba_x,
//! ba_y` (body, m/s²), horizontal position errors `dp_n, dp_e` (m). With `T` mapping ENU angles to (beta, gamma, alpha):
//!
//! ```text
//! beta'  = -w_eta gamma - w_zeta alpha - dv_n/R  − (T C_nb bg)_beta
//! gamma' =  w_eta beta  - (v_N/R) alpha          − (T C_nb bg)_gamma
//! alpha' =  w_zeta beta + (v_N/R) gamma - dv_e/R − (T C_nb bg)_alpha
//! dv_n'  =  g beta - a_E gamma + (C_nb ba)_N          dv_e' = g alpha + a_N gamma + (C_nb ba)_E
//! bg' = w_bg,  ba' = w_ba                              (random walks)
//! dp_n' = dv_n                       dp_e' = dv_e           (position errors, m)
//! y1 = v_N,ins − v_N,gnss = dv_n     y2 = v_E,ins − v_E,gnss = dv_e
//! y3 = z-rate residual while stopped = bg_z  (zero-angular-rate update; masked otherwise)
//! y4 = p_N,ins − p_N,gnss = dp_n     y5 = p_E,ins − p_E,gnss = dp_e  (masked without a
//!                                                                     position measurement)
//! y6 = heading reading − GNSS course = gamma  (non-holonomic vehicles only; masked otherwise)
//! ```
//!
//! Gyro and accelerometer white noise enter as `−T C_nb n_g` and `C_nb n_a`, so their intensity
//! is rotated per interval ([`Model::noise_intensity_at`]). Tilt is learnt from velocity
//! (Schuler coupling), not from the accelerometer as a level sensor, so vehicle acceleration
//! is never read as tilt. The platform's computed rotation is `C_n'b = R(−ψ) C_nb`, `ψ = (β,
//! −α, γ)` — see `dgkf_nav::Strapdown::remove_platform_error`.

use dgkf_core::earth::Spherical;
use dgkf_core::units::{DEG, RT_H};
use nalgebra::{Matrix3, SMatrix, SVector};

use dgkf_core::{Epoch, GnssMeasurement, Platform};

use crate::model::{Measurement, Model};

/// Number of states.
pub const N: usize = 12;
/// Measurements per epoch: north and east velocity, zero-rate (masked when moving), north
/// and east position (masked without a position measurement), heading from the GNSS course
/// (masked but on a vehicle found to point where it moves, fast and straight).
pub const M: usize = 6;

/// State offsets.
pub mod idx {
    /// Tilt about east (ψ_E), rad.
    pub const BETA: usize = 0;
    /// Azimuth error (ψ_U), rad.
    pub const GAMMA: usize = 1;
    /// North velocity error, m/s.
    pub const DV_N: usize = 2;
    /// Tilt of the east axis (−ψ_N), rad.
    pub const ALPHA: usize = 3;
    /// East velocity error, m/s.
    pub const DV_E: usize = 4;
    /// Gyro bias errors, body x, y, z, rad/s.
    pub const BG: usize = 5;
    /// Accelerometer bias errors, body x, y, m/s².
    pub const BA: usize = 8;
    /// North position error, m.
    pub const DP_N: usize = 10;
    /// East position error, m.
    pub const DP_E: usize = 11;
}

/// Measurement rows (the order of `y`).
pub mod row {
    /// North velocity, m/s.
    pub const V_N: usize = 0;
    /// East velocity, m/s.
    pub const V_E: usize = 1;
    /// Zero angular rate of the z gyro, rad/s.
    pub const ZERO_RATE: usize = 2;
    /// North position, m.
    pub const P_N: usize = 3;
    /// East position, m.
    pub const P_E: usize = 4;
    /// Heading from the GNSS course, rad.
    pub const HEADING: usize = 5;
}

/// State names.
pub const STATE_NAMES: [&str; N] = [
    "beta", "gamma", "dv_n", "alpha", "dv_e", "bg_x", "bg_y", "bg_z", "ba_x", "ba_y", "dp_n",
    "dp_e",
];

/// Parameters of the strapdown error model, SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InsParams {
    /// Gravity, m/s².
    pub gravity_mps2: f64,
    /// Earth radius, m.
    pub earth_radius_m: f64,
    /// Earth rotation rate, rad/s.
    pub earth_rate_radps: f64,
    /// Gyro white noise per body axis (angle random walk), rad/√s.
    pub gyro_noise_rad_per_rt_s: [f64; 3],
    /// Accelerometer white noise (velocity random walk), m/s/√s.
    pub accel_noise_mps_per_rt_s: f64,
    /// Gyro bias random walk, rad/s/√s.
    pub gyro_bias_walk_radps_per_rt_s: f64,
    /// Accelerometer bias random walk, m/s²/√s.
    pub accel_bias_walk_mps2_per_rt_s: f64,
    /// Prior sigma of the tilts, rad.
    pub initial_tilt_sigma_rad: f64,
    /// Prior sigma of the azimuth, rad.
    pub initial_heading_sigma_rad: f64,
    /// Prior sigma of the velocity errors, m/s.
    pub initial_velocity_sigma_mps: f64,
    /// Prior sigma of the position errors, m.
    pub initial_position_sigma_m: f64,
    /// Prior sigma of the gyro bias errors, rad/s.
    pub initial_gyro_bias_sigma_radps: f64,
    /// Prior sigma of the accelerometer bias errors, m/s².
    pub initial_accel_bias_sigma_mps2: f64,
}

impl Default for InsParams {
    /// A consumer MEMS IMU after levelling at rest.
    fn default() -> Self {
        InsParams {
            gravity_mps2: Spherical::DEFAULT.gravity_mps2,
            earth_radius_m: Spherical::DEFAULT.radius_m,
            earth_rate_radps: Spherical::DEFAULT.rate_radps,
            gyro_noise_rad_per_rt_s: [0.02 * DEG; 3],
            // The floor: the log's own specific-force scatter raises it (`dgkf_nav::scatter`).
            accel_noise_mps_per_rt_s: 0.02,
            gyro_bias_walk_radps_per_rt_s: 10.0 * DEG / 3600.0 / RT_H,
            accel_bias_walk_mps2_per_rt_s: 1e-4,
            initial_tilt_sigma_rad: 0.1 * DEG,
            initial_heading_sigma_rad: 0.3 * DEG,
            initial_velocity_sigma_mps: 0.2,
            initial_position_sigma_m: 1.0,
            // `a * DEG / 3600.0` is `(a·(π/180))/3600`, which can differ from `a * DEG_PER_H` in
            // the last bit: kept as measured.
            initial_gyro_bias_sigma_radps: 20.0 * DEG / 3600.0,
            initial_accel_bias_sigma_mps2: 0.05,
        }
    }
}

/// ENU angles (ψ_E, ψ_N, ψ_U) → state angles (beta, gamma, alpha).
fn t_matrix() -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0)
}

/// `C_nb` of an epoch (zero without a strapdown platform).
pub fn c_nb(e: &Epoch) -> Matrix3<f64> {
    e.platform
        .map_or_else(Matrix3::zeros, |p| p.body_to_platform)
}

/// The strapdown error model (`kind = "ins"`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ins {
    /// Parameters.
    pub params: InsParams,
}

/// Rows of the (beta, gamma, alpha) angles in the state.
const ANGLES: [usize; 3] = [idx::BETA, idx::GAMMA, idx::ALPHA];

impl Model<N, M> for Ins {
    fn state_names(&self) -> [&'static str; N] {
        STATE_NAMES
    }
    fn gamma_index(&self) -> usize {
        idx::GAMMA
    }
    fn initial_covariance(&self) -> SMatrix<f64, N, N> {
        let p = &self.params;
        let s = SVector::<f64, N>::from_fn(|i, _| match i {
            idx::BETA | idx::ALPHA => p.initial_tilt_sigma_rad,
            idx::GAMMA => p.initial_heading_sigma_rad,
            idx::DV_N | idx::DV_E => p.initial_velocity_sigma_mps,
            5..=7 => p.initial_gyro_bias_sigma_radps,
            idx::DP_N | idx::DP_E => p.initial_position_sigma_m,
            _ => p.initial_accel_bias_sigma_mps2,
        });
        SMatrix::from_diagonal(&s.map(|v| v * v))
    }
    /// The first epoch's prior, from `P0` and two facts of the alignment.
    ///
    /// The heading is the GNSS course at this epoch: its sigma adds the course's own noise,
    /// `σ_v / v`, to `initial_heading_sigma_rad` (sideslip and mounting allowance).
    ///
    /// After levelling at rest the tilt errors are not independent of the accelerometer
    /// biases: levelling zeroes the measured horizontal specific force, so
    /// `g beta + (C_L ba)_N = 0` and `g alpha + (C_L ba)_E = 0` with `C_L` the attitude at
    /// levelling. The prior is `x = T z`: `beta = −(C_L ba)_N / g + e_beta`, `alpha =
    /// −(C_L ba)_E / g + e_alpha`, `e` independent with the tilt sigma (what levelling leaves
    /// and the drift until the heading is known), everything else as `P0`.
    fn initial_covariance_at(&self, e: &Epoch) -> SMatrix<f64, N, N> {
        let mut p0 = self.initial_covariance();
        let speed = e.nav.velocity_north_mps().hypot(e.nav.velocity_east_mps());
        if let Some(g) = e
            .gnss
            .filter(|g| speed > 0.0 && g.velocity_sigma_mps.is_finite())
        {
            let course_sigma = g.velocity_sigma_mps / speed;
            p0[(idx::GAMMA, idx::GAMMA)] += course_sigma.min(1.0).powi(2);
        }
        let Some(c) = e.platform.and_then(|p| p.levelled_attitude) else {
            return p0;
        };
        let g = self.params.gravity_mps2;
        let mut t = SMatrix::<f64, N, N>::identity();
        for k in 0..2 {
            t[(idx::BETA, idx::BA + k)] = -c[(1, k)] / g;
            t[(idx::ALPHA, idx::BA + k)] = -c[(0, k)] / g;
        }
        let p = t * p0 * t.transpose();
        (p + p.transpose()) * 0.5
    }
    fn system_matrix(&self, e: &Epoch) -> SMatrix<f64, N, N> {
        use idx::*;
        let p = &self.params;
        let (v_n, v_e) = (e.nav.velocity_north_mps(), e.nav.velocity_east_mps());
        let (r, lat) = (p.earth_radius_m, e.nav.latitude_rad());
        let [a_e, a_n] = e.accel_en_mps2;
        let w_eta = p.earth_rate_radps * lat.cos() + v_e / r;
        let w_zeta = p.earth_rate_radps * lat.sin() + v_e * lat.tan() / r;
        let mut a = SMatrix::<f64, N, N>::zeros();
        a[(BETA, GAMMA)] = -w_eta;
        a[(BETA, ALPHA)] = -w_zeta;
        a[(BETA, DV_N)] = -1.0 / r;
        a[(GAMMA, BETA)] = w_eta;
        a[(GAMMA, ALPHA)] = -v_n / r;
        a[(ALPHA, BETA)] = w_zeta;
        a[(ALPHA, GAMMA)] = v_n / r;
        a[(ALPHA, DV_E)] = -1.0 / r;
        a[(DV_N, BETA)] = p.gravity_mps2;
        a[(DV_N, GAMMA)] = -a_e;
        a[(DV_E, ALPHA)] = p.gravity_mps2;
        a[(DV_E, GAMMA)] = a_n;
        a[(DP_N, DV_N)] = 1.0;
        a[(DP_E, DV_E)] = 1.0;
        let c = c_nb(e);
        // angles' = … − T C_nb bg
        let tc = t_matrix() * c;
        for (row, &i) in ANGLES.iter().enumerate() {
            for k in 0..3 {
                a[(i, BG + k)] = -tc[(row, k)];
            }
        }
        // dv_n' = … + (C_nb ba)_N, dv_e' = … + (C_nb ba)_E (body x, y accelerometers)
        for k in 0..2 {
            a[(DV_N, BA + k)] = c[(1, k)];
            a[(DV_E, BA + k)] = c[(0, k)];
        }
        a
    }
    /// `A` at `start` with the azimuth's coupling into the velocities, `dv_n' = −a_E gamma`,
    /// `dv_e' = a_N gamma`, taken from the interval itself (its mean specific force, which
    /// `end` carries: `start`'s is the interval before) and only as far as the specific force
    /// stands out of the accelerometer noise.
    ///
    /// The coupling is the *true* horizontal specific force: the exact velocity error is
    /// `Ĉ f̃ − C f = Ĉ n − ψ × C f`, and rotating the noise `n` in `f̃` about the vertical
    /// leaves the GNSS velocity unchanged. Taken as the coefficient, the noise makes the
    /// azimuth look observed in a hover or any steady motion while it drifts: a heading tens
    /// of degrees wrong with a sigma of a few (docs/vehicles.md, "Hover"). The mean's noise
    /// has the variance `σ_e² = q_a / Δt` per axis, and the coefficient is `f̃` scaled by
    /// `max(0, 1 − 3 σ_e² / |f̃|²)`: nothing of a force the noise alone exceeds 22 % of the
    /// time (`|n|² / σ_e²` is χ² with 2 degrees of freedom), nearly all of one well beyond.
    /// The factor 3 and the noise-only `σ_e` are measured choices (docs/vehicles.md): 1 or 1.5
    /// left hover seeds inconsistent, and adding the tilt errors' share of gravity
    /// (`g² P_tilt`) blinded the yaw bank's members (tilt sigma in degrees) and made the real
    /// drive's heading without the course aid path-dependent.
    fn interval_system_matrix(&self, start: &Epoch, end: &Epoch, dt_s: f64) -> SMatrix<f64, N, N> {
        let mut a = self.system_matrix(start);
        let [f_e, f_n] = end.accel_en_mps2;
        let noise_var = self.params.accel_noise_mps_per_rt_s.powi(2) / dt_s;
        let f2 = f_e * f_e + f_n * f_n;
        let k = if f2 > 0.0 {
            (1.0 - 3.0 * noise_var / f2).max(0.0)
        } else {
            0.0
        };
        a[(idx::DV_N, idx::GAMMA)] = -k * f_e;
        a[(idx::DV_E, idx::GAMMA)] = k * f_n;
        a
    }
    fn noise_intensity(&self) -> SMatrix<f64, N, N> {
        self.noise_intensity_at(&Epoch {
            platform: Some(Platform {
                body_to_platform: Matrix3::identity(),
                zero_rate: None,
                levelled_attitude: None,
                heading_aid: None,
            }),
            ..Default::default()
        })
    }
    fn noise_intensity_at(&self, e: &Epoch) -> SMatrix<f64, N, N> {
        let p = &self.params;
        let c = c_nb(e);
        let mut w = SMatrix::<f64, N, N>::zeros();
        // Angles: T C diag(σ_g²) Cᵀ Tᵀ.
        let g = p.gyro_noise_rad_per_rt_s;
        let tc = t_matrix() * c;
        let q = tc * Matrix3::from_diagonal(&g.map(|s| s * s).into()) * tc.transpose();
        let q_angles = (q + q.transpose()) * 0.5;
        for (r, &i) in ANGLES.iter().enumerate() {
            for (s, &j) in ANGLES.iter().enumerate() {
                w[(i, j)] = q_angles[(r, s)];
            }
        }
        // Velocities: isotropic accelerometer noise stays isotropic after rotation.
        let qa = p.accel_noise_mps_per_rt_s.powi(2);
        w[(idx::DV_N, idx::DV_N)] = qa;
        w[(idx::DV_E, idx::DV_E)] = qa;
        for k in 0..3 {
            w[(idx::BG + k, idx::BG + k)] = p.gyro_bias_walk_radps_per_rt_s.powi(2);
        }
        for k in 0..2 {
            w[(idx::BA + k, idx::BA + k)] = p.accel_bias_walk_mps2_per_rt_s.powi(2);
        }
        w
    }
    fn control(&self, _e: &Epoch) -> SVector<f64, N> {
        // Corrections are fed back by resetting the mechanisation, not as a known input.
        SVector::zeros()
    }
    fn measurement(&self, e: &Epoch, g: &GnssMeasurement) -> Measurement<N, M> {
        // y = H x + v, one row per entry of `row`; a masked row has H = 0, y = 0, R = 1 (no
        // information).
        let mut h = SMatrix::<f64, M, N>::zeros();
        let mut y = SVector::<f64, M>::zeros();
        let mut r = SVector::<f64, M>::from_element(1.0);
        let v = g.velocity_sigma_mps.powi(2);
        h[(row::V_N, idx::DV_N)] = 1.0;
        h[(row::V_E, idx::DV_E)] = 1.0;
        y[row::V_N] = e.dg.velocity_mps - g.velocity_north_mps;
        y[row::V_E] = e.dg.east.unwrap_or_default().velocity_mps - g.velocity_east_mps;
        (r[row::V_N], r[row::V_E]) = (v, v);
        if let Some(z) = e.platform.and_then(|p| p.zero_rate) {
            h[(row::ZERO_RATE, idx::BG + 2)] = 1.0;
            y[row::ZERO_RATE] = z.residual_radps;
            r[row::ZERO_RATE] = z.sigma_radps * z.sigma_radps;
        }
        if let Some(p) = g.position_residual {
            h[(row::P_N, idx::DP_N)] = 1.0;
            h[(row::P_E, idx::DP_E)] = 1.0;
            (y[row::P_N], y[row::P_E]) = (p.north_m, p.east_m);
            let var = p.sigma_m * p.sigma_m;
            (r[row::P_N], r[row::P_E]) = (var, var);
        }
        if let Some(a) = e.platform.and_then(|p| p.heading_aid) {
            h[(row::HEADING, idx::GAMMA)] = 1.0;
            y[row::HEADING] = a.residual_rad;
            r[row::HEADING] = a.sigma_rad * a.sigma_rad;
        }
        Measurement {
            y,
            h,
            r: SMatrix::<f64, M, M>::from_diagonal(&r),
        }
    }
    fn uses_east_channel(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dg15::{self, Dg15Consistent, Dg15Params};
    use crate::disc::discretize;

    fn epoch(c: Matrix3<f64>) -> Epoch {
        let mut e = Epoch::at_operating_point(0.7f64.to_degrees(), [12.0, -5.0], 0.05);
        e.accel_en_mps2 = [0.4, -0.3];
        e.platform = Some(Platform {
            body_to_platform: c,
            zero_rate: None,
            levelled_attitude: None,
            heading_aid: None,
        });
        e
    }

    /// The epoch's platform, to change.
    fn platform(e: &mut Epoch) -> &mut Platform {
        e.platform.as_mut().expect("a strapdown epoch")
    }

    fn yaw(heading_deg: f64) -> Matrix3<f64> {
        // FLU body at this heading, level: x forward = (sin h, cos h, 0) in ENU.
        let (s, c) = heading_deg.to_radians().sin_cos();
        Matrix3::new(s, -c, 0.0, c, s, 0.0, 0.0, 0.0, 1.0)
    }

    /// The azimuth's coupling over an interval is the interval's own mean specific force (the
    /// end epoch's), nearly whole when it stands far out of its noise, none when the noise
    /// explains it; every other entry is `A` at the start.
    #[test]
    fn azimuth_coupling_takes_the_interval_force_beyond_its_noise() {
        let m = Ins {
            params: InsParams::default(),
        };
        let start = epoch(yaw(30.0));
        let dt_s = 0.1;
        let coupling = |f_en: [f64; 2]| {
            let mut end = start;
            end.accel_en_mps2 = f_en;
            let a = m.interval_system_matrix(&start, &end, dt_s);
            let mut rest = a;
            let a0 = m.system_matrix(&start);
            rest[(idx::DV_N, idx::GAMMA)] = a0[(idx::DV_N, idx::GAMMA)];
            rest[(idx::DV_E, idx::GAMMA)] = a0[(idx::DV_E, idx::GAMMA)];
            assert_eq!(rest, a0);
            (a[(idx::DV_N, idx::GAMMA)], a[(idx::DV_E, idx::GAMMA)])
        };
        // σ_e² = 0.02² / 0.1 = 0.004 m²/s⁴: 3 m/s² is taken at 99.9 %, from the end epoch
        // (the start's is [0.4, −0.3]).
        let (dvn, dve) = coupling([3.0, 0.0]);
        assert!((dvn + 3.0 * (1.0 - 0.012 / 9.0)).abs() < 1e-12 && dve == 0.0);
        // 0.2 m/s²: 1 − 0.012 / 0.04 = 70 %.
        let (_, dve) = coupling([0.0, 0.2]);
        assert!((dve - 0.2 * 0.7).abs() < 1e-12, "{dve}");
        // 0.1 m/s² is inside the noise: no coupling.
        assert_eq!(coupling([0.1, 0.0]), (0.0, 0.0));
        assert_eq!(coupling([0.0, 0.0]), (0.0, 0.0));
    }

    /// The platform block is dg15-consistent's (same angles, velocities, couplings).
    #[test]
    fn platform_block_is_the_consistent_east_channel_form() {
        let e = epoch(yaw(30.0));
        let a = Ins {
            params: InsParams::default(),
        }
        .system_matrix(&e);
        let p = Dg15Params::default();
        let d = Dg15Consistent { params: p }.system_matrix(&e);
        let map = [
            (idx::BETA, dg15::idx::BETA),
            (idx::GAMMA, dg15::idx::GAMMA),
            (idx::DV_N, dg15::idx::DV_N),
            (idx::ALPHA, dg15::idx::ALPHA),
            (idx::DV_E, dg15::idx::DV_E),
        ];
        for &(i, di) in &map {
            for &(j, dj) in &map {
                let (x, y) = (a[(i, j)], d[(di, dj)]);
                assert!(
                    (x - y).abs() <= 1e-12 * y.abs().max(1e-9),
                    "({i},{j}) {x} vs {y}"
                );
            }
        }
    }

    /// Body-fixed biases reach the platform through the attitude: heading east, the forward
    /// (body x) axis points east, so its gyro bias tilts the platform about east (beta);
    /// heading north, the same bias tilts it about north (alpha).
    #[test]
    fn body_biases_rotate_with_the_vehicle() {
        let ins = Ins {
            params: InsParams::default(),
        };
        let east = ins.system_matrix(&epoch(yaw(90.0)));
        let north = ins.system_matrix(&epoch(yaw(0.0)));
        // ψ' = −C bg: heading east, body x = E → ψ_E' = −bg_x → beta' = −bg_x.
        assert!((east[(idx::BETA, idx::BG)] + 1.0).abs() < 1e-12);
        assert!(east[(idx::ALPHA, idx::BG)].abs() < 1e-12);
        // Heading north, body x = N → ψ_N' = −bg_x → alpha' = +bg_x.
        assert!((north[(idx::ALPHA, idx::BG)] - 1.0).abs() < 1e-12);
        assert!(north[(idx::BETA, idx::BG)].abs() < 1e-12);
        // The z gyro always drives the azimuth: gamma' = −bg_z.
        assert!((east[(idx::GAMMA, idx::BG + 2)] + 1.0).abs() < 1e-12);
        // Forward accelerometer bias: along the heading.
        assert!((north[(idx::DV_N, idx::BA)] - 1.0).abs() < 1e-12);
        assert!((east[(idx::DV_E, idx::BA)] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn zero_rate_update_is_masked_when_moving() {
        let ins = Ins {
            params: InsParams::default(),
        };
        let mut e = epoch(yaw(0.0));
        let m = ins.measurement(&e, e.measured_gnss());
        assert_eq!(m.h.row(2).amax(), 0.0);
        assert_eq!(m.y[2], 0.0);
        platform(&mut e).zero_rate = Some(dgkf_core::ZeroRate {
            residual_radps: 1e-4,
            sigma_radps: 1e-5,
        });
        let m = ins.measurement(&e, e.measured_gnss());
        assert_eq!(m.h[(2, idx::BG + 2)], 1.0);
        assert_eq!(m.y[2], 1e-4);
        assert!((m.r[(2, 2)] - 1e-10).abs() < 1e-24);
    }

    #[test]
    fn position_rows_measure_the_position_errors_and_are_masked_without() {
        let ins = Ins {
            params: InsParams::default(),
        };
        let mut e = epoch(yaw(0.0));
        let m = ins.measurement(&e, e.measured_gnss());
        assert_eq!(m.h.rows(3, 2).amax(), 0.0);
        if let Some(g) = e.gnss.as_mut() {
            g.position_residual = Some(dgkf_core::PositionResidual {
                north_m: 0.03,
                east_m: -0.02,
                sigma_m: 0.01,
            });
        }
        let m = ins.measurement(&e, e.measured_gnss());
        assert_eq!(m.h[(3, idx::DP_N)], 1.0);
        assert_eq!(m.h[(4, idx::DP_E)], 1.0);
        assert_eq!((m.y[3], m.y[4]), (0.03, -0.02));
        assert!((m.r[(3, 3)] - 1e-4).abs() < 1e-18);
        // dp' = dv: the position errors integrate the velocity errors.
        let a = ins.system_matrix(&e);
        assert_eq!(a[(idx::DP_N, idx::DV_N)], 1.0);
        assert_eq!(a[(idx::DP_E, idx::DV_E)], 1.0);
    }

    /// Levelling zeroes the measured horizontal specific force: the prior's
    /// `g beta + (C_L ba)_N` has only the tilt residual's variance, while beta alone has the
    /// accelerometer bias's too; the course adds its `σ_v / v` to the heading.
    #[test]
    fn levelled_prior_ties_tilt_to_accel_bias() {
        let ins = Ins {
            params: InsParams::default(),
        };
        let p = ins.params;
        let c_l = yaw(30.0);
        let mut e = epoch(yaw(75.0));
        platform(&mut e).levelled_attitude = Some(c_l);
        let p0 = ins.initial_covariance_at(&e);
        let g = p.gravity_mps2;
        let mut l = SVector::<f64, N>::zeros();
        l[idx::BETA] = g;
        l[idx::BA] = c_l[(1, 0)];
        l[idx::BA + 1] = c_l[(1, 1)];
        let var_sum = (l.transpose() * p0 * l)[0];
        assert!((var_sum - (g * p.initial_tilt_sigma_rad).powi(2)).abs() < 1e-15);
        assert!(p0[(idx::BETA, idx::BETA)].sqrt() > 2.0 * p.initial_tilt_sigma_rad);
        assert!(p0.symmetric_eigen().eigenvalues.min() > 0.0);
        let speed = 12.0f64.hypot(5.0);
        let expected = p.initial_heading_sigma_rad.powi(2) + (0.05 / speed).powi(2);
        assert!((p0[(idx::GAMMA, idx::GAMMA)] - expected).abs() < 1e-18);
        // Without the levelled attitude only the heading changes.
        let mut plain = ins.initial_covariance();
        plain[(idx::GAMMA, idx::GAMMA)] = expected;
        let mut e2 = e;
        platform(&mut e2).levelled_attitude = None;
        assert_eq!(ins.initial_covariance_at(&e2), plain);
    }

    /// The rotated noise intensity is symmetric PSD and equals σ² I for isotropic gyros.
    #[test]
    fn rotated_noise_is_symmetric_and_isotropic_stays_so() {
        let ins = Ins {
            params: InsParams::default(),
        };
        let w = ins.noise_intensity_at(&epoch(yaw(37.0)));
        assert_eq!(w, w.transpose());
        let g = ins.params.gyro_noise_rad_per_rt_s[0].powi(2);
        for &i in &ANGLES {
            assert!((w[(i, i)] - g).abs() < 1e-15 * g.max(1.0));
        }
        let aniso = Ins {
            params: InsParams {
                gyro_noise_rad_per_rt_s: [1e-4, 4e-2, 1e-4],
                ..InsParams::default()
            },
        };
        let w = aniso.noise_intensity_at(&epoch(yaw(90.0)));
        // Heading east the noisy body y axis points north: its noise is on alpha (−ψ_N).
        assert!((w[(idx::ALPHA, idx::ALPHA)] - 1.6e-3).abs() < 1e-12);
        assert!(w.symmetric_eigen().eigenvalues.min() > -1e-18);
        // Discretises like any model.
        let d = discretize(&aniso.system_matrix(&epoch(yaw(90.0))), &w, 0.25).unwrap();
        assert!(d.qd.symmetric_eigen().eigenvalues.min() > -1e-18);
    }
}
