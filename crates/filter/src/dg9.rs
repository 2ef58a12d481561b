//! The seed paper's 9-state model of a directional gyro with integral-positional horizontal
//! correction (`[model] kind = "dg9"`), exactly as in MODEL.md.
//!
//! State (SI): `beta` tilt of H about east (rad), `gamma` azimuth error of H (rad, positive
//! counter-clockwise seen from above), `dv_n` integrator velocity error (m/s), gyro drifts
//! `wdx_c, wdx_r, wdz_c, wdz_r` (rad/s; `_c` systematic, `_r` first-order Gauss–Markov),
//! accelerometer errors `dan_c, dan_r` (m/s²).
//!
//! ```text
//! beta'  = -w_eta gamma - dv_n/R + wdx_c + wdx_r + u_beta      w_eta = u cos(phi) + v_E/R
//! gamma' =  w_eta beta           + wdz_c + wdz_r + u_gamma
//! dv_n'  =  g beta               + dan_c + dan_r + u_v
//! w*_r'  = -w*_r/tau + sigma sqrt(2/tau) w,    constants' = 0
//! y1 = g beta + dan_c + dan_r + n1              (accelerometer along H)
//! y2 = dv_n - v_E gamma - dv_gnss               (integrator minus GNSS north velocity)
//! ```

use dgkf_core::earth::Spherical;
use dgkf_core::units::{ARCMIN, DEG_PER_H};
use nalgebra::{SMatrix, SVector};

use dgkf_core::{Epoch, GnssMeasurement};

use crate::model::{Measurement, Model};

/// Number of states.
pub const N: usize = 9;
/// Number of measurements per epoch.
pub const M: usize = 2;

/// State offsets.
pub mod idx {
    /// Tilt of H about the east axis, rad.
    pub const BETA: usize = 0;
    /// Azimuth error of H, rad.
    pub const GAMMA: usize = 1;
    /// Integrator north-velocity error, m/s.
    pub const DV_N: usize = 2;
    /// Systematic x-gyro drift, rad/s.
    pub const WDX_C: usize = 3;
    /// Random (Gauss–Markov) x-gyro drift, rad/s.
    pub const WDX_R: usize = 4;
    /// Systematic z-gyro drift, rad/s.
    pub const WDZ_C: usize = 5;
    /// Random z-gyro drift, rad/s.
    pub const WDZ_R: usize = 6;
    /// Systematic accelerometer error, m/s².
    pub const DAN_C: usize = 7;
    /// Random accelerometer error, m/s².
    pub const DAN_R: usize = 8;
}

/// State names in MODEL.md order.
pub const STATE_NAMES: [&str; N] = [
    "beta", "gamma", "dv_n", "wdx_c", "wdx_r", "wdz_c", "wdz_r", "dan_c", "dan_r",
];

/// Physical parameters of the DG error model, all SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DgParams {
    /// Gravity g, m/s².
    pub gravity_mps2: f64,
    /// Earth radius R, m.
    pub earth_radius_m: f64,
    /// Earth rotation rate u, rad/s.
    pub earth_rate_radps: f64,
    /// Steady-state sigma of the random x-gyro drift, rad/s.
    pub gyro_x_random_sigma_radps: f64,
    /// Correlation time of the random x-gyro drift, s.
    pub gyro_x_random_tau_s: f64,
    /// Steady-state sigma of the random z-gyro drift, rad/s.
    pub gyro_z_random_sigma_radps: f64,
    /// Correlation time of the random z-gyro drift, s.
    pub gyro_z_random_tau_s: f64,
    /// Prior sigma of the systematic x-gyro drift, rad/s.
    pub gyro_x_systematic_sigma0_radps: f64,
    /// Prior sigma of the systematic z-gyro drift, rad/s.
    pub gyro_z_systematic_sigma0_radps: f64,
    /// Steady-state sigma of the random accelerometer error, m/s².
    pub accel_random_sigma_mps2: f64,
    /// Correlation time of the random accelerometer error, s.
    pub accel_random_tau_s: f64,
    /// Prior sigma of the systematic accelerometer error, m/s².
    pub accel_systematic_sigma0_mps2: f64,
    /// Accelerometer measurement noise (y1), m/s².
    pub accel_noise_sigma_mps2: f64,
    /// Prior sigma of beta, rad.
    pub initial_beta_sigma_rad: f64,
    /// Prior sigma of gamma, rad.
    pub initial_gamma_sigma_rad: f64,
    /// Prior sigma of dv_n, m/s.
    pub initial_velocity_sigma_mps: f64,
}

impl Default for DgParams {
    /// The defaults documented in INTERFACES.md.
    fn default() -> Self {
        DgParams {
            gravity_mps2: Spherical::DEFAULT.gravity_mps2,
            earth_radius_m: Spherical::DEFAULT.radius_m,
            earth_rate_radps: Spherical::DEFAULT.rate_radps,
            gyro_x_random_sigma_radps: 0.5 * DEG_PER_H,
            gyro_x_random_tau_s: 300.0,
            gyro_z_random_sigma_radps: 0.5 * DEG_PER_H,
            gyro_z_random_tau_s: 300.0,
            gyro_x_systematic_sigma0_radps: 2.0 * DEG_PER_H,
            gyro_z_systematic_sigma0_radps: 2.0 * DEG_PER_H,
            accel_random_sigma_mps2: 0.002,
            accel_random_tau_s: 100.0,
            accel_systematic_sigma0_mps2: 0.01,
            accel_noise_sigma_mps2: 0.01,
            initial_beta_sigma_rad: 10.0 * ARCMIN,
            initial_gamma_sigma_rad: 120.0 * ARCMIN,
            initial_velocity_sigma_mps: 0.1,
        }
    }
}

impl DgParams {
    /// Prior sigmas in state order (Gauss–Markov states at their steady-state sigma).
    pub fn prior_sigmas(&self) -> SVector<f64, N> {
        SVector::<f64, N>::from([
            self.initial_beta_sigma_rad,
            self.initial_gamma_sigma_rad,
            self.initial_velocity_sigma_mps,
            self.gyro_x_systematic_sigma0_radps,
            self.gyro_x_random_sigma_radps,
            self.gyro_z_systematic_sigma0_radps,
            self.gyro_z_random_sigma_radps,
            self.accel_systematic_sigma0_mps2,
            self.accel_random_sigma_mps2,
        ])
    }

    /// Angular rate of the geographic trihedron about north, `w_eta = u cos(phi) + v_E/R`, rad/s.
    pub fn w_eta_radps(&self, latitude_rad: f64, velocity_east_mps: f64) -> f64 {
        self.earth_rate_radps * latitude_rad.cos() + velocity_east_mps / self.earth_radius_m
    }

    /// The A matrix shared by the dg9 family, without the model-specific acceleration terms.
    pub fn base_system_matrix(
        &self,
        latitude_rad: f64,
        velocity_east_mps: f64,
    ) -> SMatrix<f64, N, N> {
        use idx::*;
        let w_eta = self.w_eta_radps(latitude_rad, velocity_east_mps);
        let mut a = SMatrix::<f64, N, N>::zeros();
        a[(BETA, GAMMA)] = -w_eta;
        a[(BETA, DV_N)] = -1.0 / self.earth_radius_m;
        a[(BETA, WDX_C)] = 1.0;
        a[(BETA, WDX_R)] = 1.0;
        a[(GAMMA, BETA)] = w_eta;
        a[(GAMMA, WDZ_C)] = 1.0;
        a[(GAMMA, WDZ_R)] = 1.0;
        a[(DV_N, BETA)] = self.gravity_mps2;
        a[(DV_N, DAN_C)] = 1.0;
        a[(DV_N, DAN_R)] = 1.0;
        a[(WDX_R, WDX_R)] = -1.0 / self.gyro_x_random_tau_s;
        a[(WDZ_R, WDZ_R)] = -1.0 / self.gyro_z_random_tau_s;
        a[(DAN_R, DAN_R)] = -1.0 / self.accel_random_tau_s;
        a
    }

    /// `G Gᵀ`: Gauss–Markov driving intensities `sigma² · 2/tau` on the random states.
    pub fn noise_intensity(&self) -> SMatrix<f64, N, N> {
        let gm = |sigma: f64, tau: f64| sigma * sigma * 2.0 / tau;
        let mut w = SMatrix::<f64, N, N>::zeros();
        w[(idx::WDX_R, idx::WDX_R)] = gm(self.gyro_x_random_sigma_radps, self.gyro_x_random_tau_s);
        w[(idx::WDZ_R, idx::WDZ_R)] = gm(self.gyro_z_random_sigma_radps, self.gyro_z_random_tau_s);
        w[(idx::DAN_R, idx::DAN_R)] = gm(self.accel_random_sigma_mps2, self.accel_random_tau_s);
        w
    }

    /// `B u` with B = identity on rows beta, gamma, dv_n.
    pub fn control(&self, e: &Epoch) -> SVector<f64, N> {
        let u = e.dg.control;
        let mut bu = SVector::<f64, N>::zeros();
        bu[idx::BETA] = u[0];
        bu[idx::GAMMA] = u[1];
        bu[idx::DV_N] = u[2];
        bu
    }

    /// Check that every parameter is finite and positive where it must be.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("gravity_mps2", self.gravity_mps2),
            ("earth_radius_m", self.earth_radius_m),
            ("gyro x_random_tau_s", self.gyro_x_random_tau_s),
            ("gyro z_random_tau_s", self.gyro_z_random_tau_s),
            ("accel random_tau_s", self.accel_random_tau_s),
            ("accel noise_sigma_mps2", self.accel_noise_sigma_mps2),
        ];
        check_positive(&positive)?;
        check_prior_sigmas(&STATE_NAMES, self.prior_sigmas().as_slice())?;
        if !self.earth_rate_radps.is_finite() {
            return Err("earth_rate_radps must be finite".into());
        }
        Ok(())
    }
}

/// Every `(name, value)` finite and positive, else an error naming the first that is not.
pub(crate) fn check_positive(values: &[(&str, f64)]) -> Result<(), String> {
    match values.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        Some((name, v)) => Err(format!("{name} must be a positive number, got {v}")),
        None => Ok(()),
    }
}

/// Every prior sigma positive (a zero prior makes P singular), named by its state.
pub(crate) fn check_prior_sigmas(names: &[&str], sigmas: &[f64]) -> Result<(), String> {
    match names
        .iter()
        .zip(sigmas)
        .find(|(_, v)| !(v.is_finite() && **v > 0.0))
    {
        Some((name, v)) => Err(format!(
            "the prior sigma of {name} must be positive (a zero prior makes P singular), got {v}"
        )),
        None => Ok(()),
    }
}

/// The paper form (`kind = "dg9"`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dg9 {
    /// Parameters.
    pub params: DgParams,
}

impl Model<N, M> for Dg9 {
    fn state_names(&self) -> [&'static str; N] {
        STATE_NAMES
    }
    fn gamma_index(&self) -> usize {
        idx::GAMMA
    }
    fn initial_covariance(&self) -> SMatrix<f64, N, N> {
        SMatrix::from_diagonal(&self.params.prior_sigmas().map(|s| s * s))
    }
    fn system_matrix(&self, e: &Epoch) -> SMatrix<f64, N, N> {
        self.params
            .base_system_matrix(e.nav.latitude_rad(), e.nav.velocity_east_mps())
    }
    fn noise_intensity(&self) -> SMatrix<f64, N, N> {
        self.params.noise_intensity()
    }
    fn control(&self, e: &Epoch) -> SVector<f64, N> {
        self.params.control(e)
    }
    fn measurement(&self, e: &Epoch, g: &GnssMeasurement) -> Measurement<N, M> {
        use idx::*;
        let p = &self.params;
        let mut h = SMatrix::<f64, M, N>::zeros();
        // y1 = g beta + dan_c + dan_r
        h[(0, BETA)] = p.gravity_mps2;
        h[(0, DAN_C)] = 1.0;
        h[(0, DAN_R)] = 1.0;
        // y2 = dv_n - v_E gamma
        h[(1, GAMMA)] = -g.velocity_east_mps;
        h[(1, DV_N)] = 1.0;
        let y = SVector::<f64, M>::new(e.dg.accel_mps2, e.dg.velocity_mps - g.velocity_north_mps);
        let r = SMatrix::<f64, M, M>::from_diagonal(&SVector::<f64, M>::new(
            p.accel_noise_sigma_mps2.powi(2),
            g.velocity_sigma_mps.powi(2),
        ));
        Measurement { y, h, r }
    }
}

/// The consistent form (`kind = "dg9-consistent"`, MODEL.md "The paper's idealisation of the
/// integrator"): the integrator integrates the specific force along the turned H axis, so
/// `dv_n' = g β − a_E γ + dan_c + dan_r + u_v` and `y2 = dv_n − dv_gnss` has no γ term. Heading
/// is then learnt from horizontal (east) acceleration, as in a strapdown INS.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dg9Consistent {
    /// Parameters.
    pub params: DgParams,
}

impl Model<N, M> for Dg9Consistent {
    fn state_names(&self) -> [&'static str; N] {
        STATE_NAMES
    }
    fn gamma_index(&self) -> usize {
        idx::GAMMA
    }
    fn initial_covariance(&self) -> SMatrix<f64, N, N> {
        Dg9 {
            params: self.params,
        }
        .initial_covariance()
    }
    fn system_matrix(&self, e: &Epoch) -> SMatrix<f64, N, N> {
        let mut a = self
            .params
            .base_system_matrix(e.nav.latitude_rad(), e.nav.velocity_east_mps());
        // dv_n' = … − a_E γ
        a[(idx::DV_N, idx::GAMMA)] = -e.accel_en_mps2[0];
        a
    }
    fn noise_intensity(&self) -> SMatrix<f64, N, N> {
        self.params.noise_intensity()
    }
    fn control(&self, e: &Epoch) -> SVector<f64, N> {
        self.params.control(e)
    }
    fn measurement(&self, e: &Epoch, g: &GnssMeasurement) -> Measurement<N, M> {
        let mut m = Dg9 {
            params: self.params,
        }
        .measurement(e, g);
        // y2 = dv_n − dv_gnss: no −v_E γ.
        m.h[(1, idx::GAMMA)] = 0.0;
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observability::{analyse, of_model};

    fn epoch(heading_deg: f64, speed: f64) -> Epoch {
        let psi = heading_deg.to_radians();
        Epoch::at_operating_point(50.0, [speed * psi.cos(), speed * psi.sin()], 0.1)
    }

    fn obs(e: &Epoch) -> crate::observability::Observability<N> {
        let m = Dg9 {
            params: DgParams::default(),
        };
        analyse(
            &m.system_matrix(e),
            &m.measurement(e, e.measured_gnss()).h,
            &m.params.prior_sigmas(),
            1e-9,
        )
        .unwrap()
    }

    #[test]
    fn paper_case_rank_and_null_directions() {
        // Straight leg at 45°, 20 m/s, lat 50°: scaled rank 7 (MODEL.md), two null directions.
        let e = epoch(45.0, 20.0);
        let o = obs(&e);
        assert_eq!(o.rank, 7, "{:?}", o.singular_values);
        assert_eq!(o.unobservable_directions.len(), 2);
        // One of them is the analytic constant-velocity ambiguity: a heading error gamma
        // hidden by an integrator error dv_n = v_E·gamma (y2 unchanged) and an x-drift
        // wdx_c = (w_eta + v_E/R)·gamma that keeps beta' = 0.
        let p = DgParams::default();
        let s = p.prior_sigmas();
        let v_e = e.nav.velocity_east_mps();
        let mut expected = SVector::<f64, N>::zeros();
        expected[idx::GAMMA] = 1.0 / s[idx::GAMMA];
        expected[idx::DV_N] = v_e / s[idx::DV_N];
        expected[idx::WDX_C] =
            (p.w_eta_radps(e.nav.latitude_rad(), v_e) + v_e / p.earth_radius_m) / s[idx::WDX_C];
        let expected = expected.normalize();
        let best = o
            .unobservable_directions
            .iter()
            .map(|d| d.dot(&expected).abs())
            .fold(0.0, f64::max);
        assert!(best > 1.0 - 1e-9, "{best}");
        // The other ties the tilt to the accelerometer bias (g·beta + dan_c), so neither the
        // systematic accelerometer error nor heading is observable alone on a straight leg;
        // the Gauss–Markov parts are (their dynamics differ).
        for (i, name) in STATE_NAMES.iter().enumerate() {
            let expect_obs = matches!(*name, "wdx_r" | "wdz_r" | "dan_r");
            assert_eq!(o.state_observable[i], expect_obs, "{name}");
        }
    }

    #[test]
    fn consistent_form_learns_heading_only_from_acceleration() {
        // MODEL.md: rank 5 on a straight constant-velocity leg, 8 accelerating east at 0.5 m/s².
        let m = Dg9Consistent {
            params: DgParams::default(),
        };
        // States scaled by the prior sigmas (of_model's scaling).
        let mut e = epoch(45.0, 20.0);
        let o = of_model(&m, &e, e.measured_gnss(), 1e-9).unwrap();
        assert_eq!(o.rank, 5, "{:?}", o.singular_values);
        assert!(!o.state_observable[idx::GAMMA]);
        e.accel_en_mps2[0] = 0.5;
        let o = of_model(&m, &e, e.measured_gnss(), 1e-9).unwrap();
        assert_eq!(o.rank, 8, "{:?}", o.singular_values);
        assert!(o.state_observable[idx::GAMMA]);
    }

    #[test]
    fn consistent_form_equals_paper_form_at_rest_in_east() {
        // With v_E = 0 and a_E = 0 both forms are the same model.
        let p = DgParams::default();
        let e = epoch(0.0, 20.0);
        let (a, b) = (Dg9 { params: p }, Dg9Consistent { params: p });
        assert_eq!(a.system_matrix(&e), b.system_matrix(&e));
        assert_eq!(
            a.measurement(&e, e.measured_gnss()).h,
            b.measurement(&e, e.measured_gnss()).h
        );
    }

    #[test]
    fn heading_north_loses_azimuth() {
        // v_E = 0: rank drops to 5 and gamma is no longer observable on its own.
        let o = obs(&epoch(0.0, 20.0));
        assert_eq!(o.rank, 5, "{:?}", o.singular_values);
        assert!(!o.state_observable[idx::GAMMA]);
    }
}
