//! The seed's model with a second horizontal-correction channel along the horizontal axis
//! orthogonal to H (the "east channel"): 15 states, 4 measurements per epoch. Paper form
//! (`kind = "dg15"`) and consistent form (`kind = "dg15-consistent"`); docs/model.md, "The east
//! channel", derives every term.
//!
//! States 0..9 are dg9's, in dg9's order; the east channel adds `alpha` — tilt of the east axis,
//! positive when its east end rises (a rotation about south, so that its accelerometer reads
//! `+g·alpha` as the H accelerometer reads `+g·beta`), rad — `dv_e` east integrator error
//! (m/s), `wdy_c, wdy_r` gyro drift about the H (north) axis, systematic and Gauss–Markov
//! (rad/s, signed so that they enter `alpha'` with `+`), and `dae_c, dae_r` east accelerometer
//! errors (m/s²). With `w_xi = −v_N/R`, `w_eta = u cos φ + v_E/R`, `w_zeta = u sin φ + v_E tan φ/R`:
//!
//! ```text
//! beta'  = -w_eta gamma - w_zeta alpha - dv_n/R + wdx_c + wdx_r + u_beta
//! gamma' =  w_eta beta  - (v_N/R) alpha        + wdz_c + wdz_r + u_gamma
//! dv_n'  =  g beta [- a_E gamma]               + dan_c + dan_r + u_v
//! alpha' =  w_zeta beta + (v_N/R) gamma - dv_e/R + wdy_c + wdy_r
//! dv_e'  =  g alpha [+ a_N gamma]              + dae_c + dae_r
//! y1 = g beta  + dan_c + dan_r + n1            y2 = dv_n [- v_E gamma] - dv_N,gnss
//! y3 = g alpha + dae_c + dae_r + n3            y4 = dv_e [+ v_N gamma] - dv_E,gnss
//! ```
//!
//! Bracketed terms: `[- a_E γ]`, `[+ a_N γ]` in the consistent form only; `[- v_E γ]`,
//! `[+ v_N γ]` in the paper form only. With the east states at zero the first nine evolve
//! exactly as dg9's (`tests` below). The recorded control acts on beta, gamma, dv_n as in dg9;
//! the east channel has no recorded control.

use nalgebra::{SMatrix, SVector};

use crate::dg9::{self, DgParams};
use dgkf_core::{Epoch, GnssMeasurement};

use crate::model::{Measurement, Model};

/// Number of states.
pub const N: usize = 15;
/// Number of measurements per epoch.
pub const M: usize = 4;

/// State offsets (0..9 are [`dg9::idx`]).
pub mod idx {
    pub use crate::dg9::idx::*;
    /// Tilt of the east axis (east end up), rad.
    pub const ALPHA: usize = 9;
    /// East integrator velocity error, m/s.
    pub const DV_E: usize = 10;
    /// Systematic gyro drift about H, rad/s.
    pub const WDY_C: usize = 11;
    /// Random (Gauss–Markov) gyro drift about H, rad/s.
    pub const WDY_R: usize = 12;
    /// Systematic east accelerometer error, m/s².
    pub const DAE_C: usize = 13;
    /// Random east accelerometer error, m/s².
    pub const DAE_R: usize = 14;
}

/// State names: dg9's, then the east channel's.
pub const STATE_NAMES: [&str; N] = [
    "beta", "gamma", "dv_n", "wdx_c", "wdx_r", "wdz_c", "wdz_r", "dan_c", "dan_r", "alpha", "dv_e",
    "wdy_c", "wdy_r", "dae_c", "dae_r",
];

/// The east channel's sensor errors and priors, SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EastParams {
    /// Steady-state sigma of the random gyro drift about H, rad/s.
    pub gyro_y_random_sigma_radps: f64,
    /// Its correlation time, s.
    pub gyro_y_random_tau_s: f64,
    /// Prior sigma of the systematic gyro drift about H, rad/s.
    pub gyro_y_systematic_sigma0_radps: f64,
    /// Steady-state sigma of the random east accelerometer error, m/s².
    pub accel_random_sigma_mps2: f64,
    /// Its correlation time, s.
    pub accel_random_tau_s: f64,
    /// Prior sigma of the systematic east accelerometer error, m/s².
    pub accel_systematic_sigma0_mps2: f64,
    /// East accelerometer measurement noise (y3), m/s².
    pub accel_noise_sigma_mps2: f64,
    /// Prior sigma of alpha, rad.
    pub initial_alpha_sigma_rad: f64,
    /// Prior sigma of dv_e, m/s.
    pub initial_velocity_sigma_mps: f64,
}

impl EastParams {
    /// The east channel built like the H channel of `p` (same sensor class): the x gyro's
    /// drift figures for the gyro about H, the H accelerometer's for the east one, beta's and
    /// dv_n's priors for alpha and dv_e.
    pub fn like(p: &DgParams) -> EastParams {
        EastParams {
            gyro_y_random_sigma_radps: p.gyro_x_random_sigma_radps,
            gyro_y_random_tau_s: p.gyro_x_random_tau_s,
            gyro_y_systematic_sigma0_radps: p.gyro_x_systematic_sigma0_radps,
            accel_random_sigma_mps2: p.accel_random_sigma_mps2,
            accel_random_tau_s: p.accel_random_tau_s,
            accel_systematic_sigma0_mps2: p.accel_systematic_sigma0_mps2,
            accel_noise_sigma_mps2: p.accel_noise_sigma_mps2,
            initial_alpha_sigma_rad: p.initial_beta_sigma_rad,
            initial_velocity_sigma_mps: p.initial_velocity_sigma_mps,
        }
    }
}

/// Parameters of the 15-state models: dg9's plus the east channel's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dg15Params {
    /// The H channel, gyro z and the constants (as dg9).
    pub dg: DgParams,
    /// The east channel.
    pub east: EastParams,
}

impl Default for Dg15Params {
    fn default() -> Self {
        let dg = DgParams::default();
        Dg15Params {
            dg,
            east: EastParams::like(&dg),
        }
    }
}

impl Dg15Params {
    /// Prior sigmas in state order (Gauss–Markov states at their steady-state sigma).
    pub fn prior_sigmas(&self) -> SVector<f64, N> {
        let d = self.dg.prior_sigmas();
        let e = &self.east;
        SVector::<f64, N>::from_fn(|i, _| match i {
            0..9 => d[i],
            idx::ALPHA => e.initial_alpha_sigma_rad,
            idx::DV_E => e.initial_velocity_sigma_mps,
            idx::WDY_C => e.gyro_y_systematic_sigma0_radps,
            idx::WDY_R => e.gyro_y_random_sigma_radps,
            idx::DAE_C => e.accel_systematic_sigma0_mps2,
            _ => e.accel_random_sigma_mps2,
        })
    }

    /// Check every parameter (dg9's, then the east channel's).
    pub fn validate(&self) -> Result<(), String> {
        self.dg.validate()?;
        let e = &self.east;
        dg9::check_positive(&[
            ("gyro y_random_tau_s", e.gyro_y_random_tau_s),
            ("accel_east random_tau_s", e.accel_random_tau_s),
            ("accel_east noise_sigma_mps2", e.accel_noise_sigma_mps2),
        ])?;
        let sigmas = self.prior_sigmas();
        dg9::check_prior_sigmas(&STATE_NAMES[dg9::N..], &sigmas.as_slice()[dg9::N..])
    }

    /// The A matrix shared by both forms (without the consistent form's acceleration terms).
    pub fn base_system_matrix(&self, e: &Epoch) -> SMatrix<f64, N, N> {
        use idx::*;
        let p = &self.dg;
        let (v_n, v_e) = (e.nav.velocity_north_mps(), e.nav.velocity_east_mps());
        let (r, lat) = (p.earth_radius_m, e.nav.latitude_rad());
        let w_zeta = p.earth_rate_radps * lat.sin() + v_e * lat.tan() / r;
        let mut a = SMatrix::<f64, N, N>::zeros();
        a.fixed_view_mut::<{ dg9::N }, { dg9::N }>(0, 0)
            .copy_from(&p.base_system_matrix(lat, v_e));
        // beta' = … − w_zeta alpha;  gamma' = … − (v_N/R) alpha
        a[(BETA, ALPHA)] = -w_zeta;
        a[(GAMMA, ALPHA)] = -v_n / r;
        // alpha' = w_zeta beta + (v_N/R) gamma − dv_e/R + wdy_c + wdy_r
        a[(ALPHA, BETA)] = w_zeta;
        a[(ALPHA, GAMMA)] = v_n / r;
        a[(ALPHA, DV_E)] = -1.0 / r;
        a[(ALPHA, WDY_C)] = 1.0;
        a[(ALPHA, WDY_R)] = 1.0;
        // dv_e' = g alpha + dae_c + dae_r
        a[(DV_E, ALPHA)] = p.gravity_mps2;
        a[(DV_E, DAE_C)] = 1.0;
        a[(DV_E, DAE_R)] = 1.0;
        a[(WDY_R, WDY_R)] = -1.0 / self.east.gyro_y_random_tau_s;
        a[(DAE_R, DAE_R)] = -1.0 / self.east.accel_random_tau_s;
        a
    }

    /// `G Gᵀ`: Gauss–Markov driving intensities `sigma² · 2/tau` on the random states.
    pub fn noise_intensity(&self) -> SMatrix<f64, N, N> {
        let gm = |sigma: f64, tau: f64| sigma * sigma * 2.0 / tau;
        let mut w = SMatrix::<f64, N, N>::zeros();
        w.fixed_view_mut::<{ dg9::N }, { dg9::N }>(0, 0)
            .copy_from(&self.dg.noise_intensity());
        let e = &self.east;
        w[(idx::WDY_R, idx::WDY_R)] = gm(e.gyro_y_random_sigma_radps, e.gyro_y_random_tau_s);
        w[(idx::DAE_R, idx::DAE_R)] = gm(e.accel_random_sigma_mps2, e.accel_random_tau_s);
        w
    }

    /// The measurement shared by both forms (without the paper form's `γ` terms).
    fn base_measurement(&self, e: &Epoch, gnss: &GnssMeasurement) -> Measurement<N, M> {
        use idx::*;
        let g = self.dg.gravity_mps2;
        let mut h = SMatrix::<f64, M, N>::zeros();
        // y1 = g beta + dan_c + dan_r;  y2 = dv_n
        h[(0, BETA)] = g;
        h[(0, DAN_C)] = 1.0;
        h[(0, DAN_R)] = 1.0;
        h[(1, DV_N)] = 1.0;
        // y3 = g alpha + dae_c + dae_r;  y4 = dv_e
        h[(2, ALPHA)] = g;
        h[(2, DAE_C)] = 1.0;
        h[(2, DAE_R)] = 1.0;
        h[(3, DV_E)] = 1.0;
        let east = e.dg.east.unwrap_or_default();
        let y = SVector::<f64, M>::new(
            e.dg.accel_mps2,
            e.dg.velocity_mps - gnss.velocity_north_mps,
            east.accel_mps2,
            east.velocity_mps - gnss.velocity_east_mps,
        );
        let v = gnss.velocity_sigma_mps.powi(2);
        let r = SMatrix::<f64, M, M>::from_diagonal(&SVector::<f64, M>::new(
            self.dg.accel_noise_sigma_mps2.powi(2),
            v,
            self.east.accel_noise_sigma_mps2.powi(2),
            v,
        ));
        Measurement { y, h, r }
    }

    fn control(&self, e: &Epoch) -> SVector<f64, N> {
        let mut bu = SVector::<f64, N>::zeros();
        bu.fixed_rows_mut::<{ dg9::N }>(0)
            .copy_from(&self.dg.control(e));
        bu
    }
}

/// Paper form with the east channel (`kind = "dg15"`): the seed's projection idealisation on
/// both integrators, `y2 = dv_n − v_E γ − dv_N`, `y4 = dv_e + v_N γ − dv_E`, so γ stays
/// observable on north–south legs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dg15 {
    /// Parameters.
    pub params: Dg15Params,
}

/// Consistent form with the east channel (`kind = "dg15-consistent"`): both integrators
/// integrate the specific force along their turned axes, `dv_n' = … − a_E γ`,
/// `dv_e' = … + a_N γ`, no γ in y2, y4 — heading is learnt from acceleration in any direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dg15Consistent {
    /// Parameters.
    pub params: Dg15Params,
}

macro_rules! common_model_items {
    () => {
        fn state_names(&self) -> [&'static str; N] {
            STATE_NAMES
        }
        fn gamma_index(&self) -> usize {
            idx::GAMMA
        }
        fn initial_covariance(&self) -> SMatrix<f64, N, N> {
            SMatrix::from_diagonal(&self.params.prior_sigmas().map(|s| s * s))
        }
        fn noise_intensity(&self) -> SMatrix<f64, N, N> {
            self.params.noise_intensity()
        }
        fn control(&self, e: &Epoch) -> SVector<f64, N> {
            self.params.control(e)
        }
        fn uses_east_channel(&self) -> bool {
            true
        }
    };
}

impl Model<N, M> for Dg15 {
    common_model_items!();
    fn system_matrix(&self, e: &Epoch) -> SMatrix<f64, N, N> {
        self.params.base_system_matrix(e)
    }
    fn measurement(&self, e: &Epoch, g: &GnssMeasurement) -> Measurement<N, M> {
        let mut m = self.params.base_measurement(e, g);
        // y2 = dv_n − v_E γ;  y4 = dv_e + v_N γ
        m.h[(1, idx::GAMMA)] = -g.velocity_east_mps;
        m.h[(3, idx::GAMMA)] = g.velocity_north_mps;
        m
    }
}

impl Model<N, M> for Dg15Consistent {
    common_model_items!();
    fn system_matrix(&self, e: &Epoch) -> SMatrix<f64, N, N> {
        let mut a = self.params.base_system_matrix(e);
        // dv_n' = … − a_E γ;  dv_e' = … + a_N γ
        let [a_e, a_n] = e.accel_en_mps2;
        a[(idx::DV_N, idx::GAMMA)] = -a_e;
        a[(idx::DV_E, idx::GAMMA)] = a_n;
        a
    }
    fn measurement(&self, e: &Epoch, g: &GnssMeasurement) -> Measurement<N, M> {
        self.params.base_measurement(e, g)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dg9::{Dg9, Dg9Consistent};
    use crate::disc::discretize;
    use crate::model::ForwardFilter;
    use crate::observability::analyse;
    use dgkf_core::units::seconds;
    use dgkf_core::EastChannel;

    /// A measured epoch at `latitude_deg` moving at (north, east) `v_ne`, accelerating, with a
    /// control applied.
    fn epoch_at(latitude_deg: f64, v_ne: [f64; 2]) -> Epoch {
        let mut e = Epoch::at_operating_point(latitude_deg, v_ne, 0.1);
        e.accel_en_mps2 = [0.3, -0.2];
        e.dg.control = [1e-5, -2e-5, 3e-4];
        e
    }

    fn epoch(heading_deg: f64, speed: f64) -> Epoch {
        let psi = heading_deg.to_radians();
        epoch_at(50.0, [speed * psi.cos(), speed * psi.sin()])
    }

    /// The shared block of A, H, Q and B u equals dg9's (paper and consistent forms).
    #[test]
    fn shared_states_have_dg9s_equations() {
        let p = Dg15Params::default();
        let e = epoch(30.0, 20.0);
        let pairs: [(&dyn Model<N, M>, &dyn Model<9, 2>); 2] = [
            (&Dg15 { params: p }, &Dg9 { params: p.dg }),
            (
                &Dg15Consistent { params: p },
                &Dg9Consistent { params: p.dg },
            ),
        ];
        for (m15, m9) in pairs {
            let a15 = m15.system_matrix(&e);
            assert_eq!(a15.fixed_view::<9, 9>(0, 0), m9.system_matrix(&e));
            let h15 = m15.measurement(&e, e.measured_gnss()).h;
            assert_eq!(
                h15.fixed_view::<2, 9>(0, 0),
                m9.measurement(&e, e.measured_gnss()).h
            );
            // The H channel's measurements do not see the east states.
            assert_eq!(h15.fixed_view::<2, 6>(0, 9), SMatrix::<f64, 2, 6>::zeros());
            assert_eq!(
                m15.noise_intensity().fixed_view::<9, 9>(0, 0),
                m9.noise_intensity()
            );
            assert_eq!(m15.control(&e).fixed_rows::<9>(0), m9.control(&e));
            let p15 = m15.initial_covariance();
            assert_eq!(p15.fixed_view::<9, 9>(0, 0), m9.initial_covariance());
        }
    }

    /// With the east states at zero, the shared states evolve as dg9's: exactly where the
    /// cross-coupling through the platform rates vanishes (equator, heading east: w_zeta = 0,
    /// v_N = 0), and elsewhere within that coupling's size (w_zeta·t, (v_N/R)·t ≲ 1e-4 over
    /// 60 s) — a sign error in a shared term would break both by orders of magnitude.
    #[test]
    fn shared_states_evolve_identically_when_the_east_channel_is_unused() {
        let p = Dg15Params::default();
        let decoupled = epoch_at(0.0, [0.0, 20.0]);
        for (e, tolerance) in [(decoupled, 1e-12), (epoch(30.0, 20.0), 1e-4)] {
            let models: [(SMatrix<f64, N, N>, SMatrix<f64, 9, 9>); 2] = [
                (
                    Dg15 { params: p }.system_matrix(&e),
                    Dg9 { params: p.dg }.system_matrix(&e),
                ),
                (
                    Dg15Consistent { params: p }.system_matrix(&e),
                    Dg9Consistent { params: p.dg }.system_matrix(&e),
                ),
            ];
            for (a15, a9) in models {
                let d15 = discretize(&a15, &SMatrix::zeros(), 0.1).unwrap();
                let d9 = discretize(&a9, &SMatrix::zeros(), 0.1).unwrap();
                let mut y9 = SVector::<f64, 9>::from_fn(|i, _| (i as f64 + 1.0) * 1e-4);
                let mut y15 = SVector::<f64, N>::zeros();
                y15.fixed_rows_mut::<9>(0).copy_from(&y9);
                let u9 = Dg9 { params: p.dg }.control(&e);
                let u15 = Dg15 { params: p }.control(&e);
                for _ in 0..600 {
                    y9 = d9.phi * y9 + d9.integral * u9;
                    y15 = d15.phi * y15 + d15.integral * u15;
                }
                for i in 0..9 {
                    let d = (y15[i] - y9[i]).abs();
                    assert!(
                        d <= tolerance * y9[i].abs().max(1e-9),
                        "state {i}: {} vs {}",
                        y15[i],
                        y9[i]
                    );
                }
            }
        }
    }

    /// The γ couplings from geometry: H and the east axis turned counter-clockwise by γ are
    /// `h = (−sin γ, cos γ)`, `e = (cos γ, sin γ)` in (east, north); the paper form's
    /// integrators see `v·h`, `v·e`, the consistent form's integrate `a·h`, `a·e`. The models'
    /// coefficients of γ are the derivatives at γ = 0.
    #[test]
    fn gamma_couplings_match_the_turned_axes() {
        let p = Dg15Params::default();
        let e = epoch(30.0, 20.0);
        let (v, a) = (
            [e.nav.velocity_east_mps(), e.nav.velocity_north_mps()],
            e.accel_en_mps2,
        );
        let along = |w: [f64; 2], g: f64| {
            (
                w[1] * g.cos() - w[0] * g.sin(),
                w[0] * g.cos() + w[1] * g.sin(),
            )
        };
        let d = 1e-6;
        let dv = |w: [f64; 2]| {
            let (hp, ep) = along(w, d);
            let (hm, em) = along(w, -d);
            ((hp - hm) / (2.0 * d), (ep - em) / (2.0 * d))
        };
        let (dh_v, de_v) = dv(v);
        let (dh_a, de_a) = dv(a);
        let h = Dg15 { params: p }.measurement(&e, e.measured_gnss()).h;
        assert!((h[(1, idx::GAMMA)] - dh_v).abs() < 1e-6);
        assert!((h[(3, idx::GAMMA)] - de_v).abs() < 1e-6);
        let a15 = Dg15Consistent { params: p }.system_matrix(&e);
        assert!((a15[(idx::DV_N, idx::GAMMA)] - dh_a).abs() < 1e-9);
        assert!((a15[(idx::DV_E, idx::GAMMA)] - de_a).abs() < 1e-9);
    }

    /// Both horizontal channels are Schuler-tuned: (beta, dv_n) and (alpha, dv_e) oscillate
    /// with ω² = g/R (a sign error in `−dv_e/R` or `g alpha` would make it grow).
    #[test]
    fn both_channels_are_schuler_loops() {
        let p = Dg15Params::default();
        let a = Dg15 { params: p }.system_matrix(&epoch(30.0, 0.0));
        let w2 = p.dg.gravity_mps2 / p.dg.earth_radius_m;
        for (tilt, vel) in [(idx::BETA, idx::DV_N), (idx::ALPHA, idx::DV_E)] {
            // det of the 2×2 block [[0, a_tv], [a_vt, 0]] = −a_tv·a_vt must be +ω².
            let k = -a[(tilt, vel)] * a[(vel, tilt)];
            assert!((k - w2).abs() < 1e-12 * w2, "{k} vs {w2}");
            assert_eq!(a[(tilt, tilt)], 0.0);
        }
    }

    fn obs<Mo: Model<N, M>>(m: &Mo, p: &Dg15Params, e: &Epoch) -> usize {
        analyse(
            &m.system_matrix(e),
            &m.measurement(e, e.measured_gnss()).h,
            &p.prior_sigmas(),
            1e-9,
        )
        .unwrap()
        .rank
    }

    /// Paper form: the east channel keeps γ observable at v_E = 0 — the rank no longer drops
    /// when heading north (dg9: 7 at 45°, 5 at north).
    #[test]
    fn paper_form_rank_does_not_drop_at_north() {
        let p = Dg15Params::default();
        let m = Dg15 { params: p };
        let mut at_45 = epoch(45.0, 20.0);
        let mut north = epoch(0.0, 20.0);
        at_45.accel_en_mps2[0] = 0.0;
        north.accel_en_mps2[0] = 0.0;
        let (r45, r0) = (obs(&m, &p, &at_45), obs(&m, &p, &north));
        eprintln!("dg15 paper form: rank {r45} at 45°, {r0} at north");
        assert_eq!(r45, r0, "rank at 45° {r45}, at north {r0}");
        // dg9 loses two ranks there (7 → 5).
        let m9 = Dg9 { params: p.dg };
        let r9 = |e: &Epoch| {
            analyse(
                &m9.system_matrix(e),
                &m9.measurement(e, e.measured_gnss()).h,
                &p.dg.prior_sigmas(),
                1e-9,
            )
            .unwrap()
            .rank
        };
        assert_eq!((r9(&at_45), r9(&north)), (7, 5));
    }

    /// Consistent form: heading is learnt from north acceleration too (dg9-consistent only
    /// from east acceleration).
    #[test]
    fn consistent_form_learns_heading_from_north_acceleration() {
        let p = Dg15Params::default();
        let m = Dg15Consistent { params: p };
        let mut e = epoch(0.0, 20.0);
        e.accel_en_mps2 = [0.0, 0.0];
        let still = analyse(
            &m.system_matrix(&e),
            &m.measurement(&e, e.measured_gnss()).h,
            &p.prior_sigmas(),
            1e-9,
        )
        .unwrap();
        assert!(!still.state_observable[idx::GAMMA]);
        e.accel_en_mps2[1] = 0.5;
        let accelerating = analyse(
            &m.system_matrix(&e),
            &m.measurement(&e, e.measured_gnss()).h,
            &p.prior_sigmas(),
            1e-9,
        )
        .unwrap();
        assert!(accelerating.state_observable[idx::GAMMA]);
        assert!(accelerating.rank > still.rank);
        // dg9-consistent on the same north-accelerating epoch does not learn γ.
        let m9 = Dg9Consistent { params: p.dg };
        let o9 = analyse(
            &m9.system_matrix(&e),
            &m9.measurement(&e, e.measured_gnss()).h,
            &p.dg.prior_sigmas(),
            1e-9,
        )
        .unwrap();
        assert!(!o9.state_observable[idx::GAMMA]);
    }

    /// One Kalman step done independently of `disc` and `kalman`: the Van Loan block
    /// exponentials (nalgebra's Padé `exp`) for `Phi`, `Qd` and `∫expm(As) ds`, then the
    /// textbook update `K = P⁻Hᵀ S⁻¹`, `P⁺ = (I − KH) P⁻`, with A, Q and B u from the previous
    /// epoch and H, R, y from this one.
    fn reference_step<Mo: Model<N, M>>(
        m: &Mo,
        x: &SVector<f64, N>,
        p: &SMatrix<f64, N, N>,
        prev: &Epoch,
        e: &Epoch,
    ) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        let dt = seconds(e.time_ns) - seconds(prev.time_ns);
        let a = m.system_matrix(prev);
        let mut van_loan = SMatrix::<f64, { 2 * N }, { 2 * N }>::zeros();
        van_loan.fixed_view_mut::<N, N>(0, 0).copy_from(&(-a * dt));
        van_loan
            .fixed_view_mut::<N, N>(0, N)
            .copy_from(&(m.noise_intensity() * dt));
        van_loan
            .fixed_view_mut::<N, N>(N, N)
            .copy_from(&(a.transpose() * dt));
        let f = van_loan.exp();
        let phi: SMatrix<f64, N, N> = f.fixed_view::<N, N>(N, N).transpose();
        let qd = phi * f.fixed_view::<N, N>(0, N);
        let mut integ = SMatrix::<f64, { 2 * N }, { 2 * N }>::zeros();
        integ.fixed_view_mut::<N, N>(0, 0).copy_from(&(a * dt));
        integ
            .fixed_view_mut::<N, N>(0, N)
            .copy_from(&(SMatrix::<f64, N, N>::identity() * dt));
        let gamma: SMatrix<f64, N, N> = integ.exp().fixed_view::<N, N>(0, N).into();
        let x_prior = phi * x + gamma * m.control(prev);
        let p_prior = phi * p * phi.transpose() + qd;
        let meas = m.measurement(e, e.measured_gnss());
        let s = meas.h * p_prior * meas.h.transpose() + meas.r;
        let k = p_prior * meas.h.transpose() * s.try_inverse().unwrap();
        let x_post = x_prior + k * (meas.y - meas.h * x_prior);
        let p_post = (SMatrix::<f64, N, N>::identity() - k * meas.h) * p_prior;
        (x_post, p_post)
    }

    /// The generic forward filter runs the 15-state models unchanged: over epochs whose A, H, y
    /// and control change (heading, speed and acceleration vary), every posterior equals an
    /// independent step from the same previous posterior — which fails if the filter used this
    /// epoch's A or control instead of the previous one's, dropped Qd or Gamma u, or mixed up a
    /// 15-state block. Measured: |Δx| ≤ 1.3e-13 σ, |ΔP_ij| ≤ 8.7e-16 σ_i σ_j (the series
    /// against Padé, Joseph against the short form); the bounds leave ×100 for round-off.
    #[test]
    fn forward_filter_runs_the_east_channel_models() {
        let p = Dg15Params::default();
        fn check<Mo: Model<N, M> + Clone>(m: &Mo) -> (f64, f64, f64) {
            let mut f = ForwardFilter::new(m, None);
            let mut prev: Option<(Epoch, SVector<f64, N>, SMatrix<f64, N, N>)> = None;
            let (mut worst_x, mut worst_p) = (0.0f64, 0.0f64);
            let mut gamma_sigma_first = 0.0;
            for k in 0..50 {
                let t = k as f64 * 0.1;
                let mut e = epoch(10.0 + 3.0 * t, 15.0 + t);
                e.time_ns = (t * 1e9).round() as i64;
                e.dg.velocity_mps = 0.05 * (k as f64 * 0.7).sin();
                e.dg.accel_mps2 = 1e-3 * (k as f64 * 0.9).sin();
                e.dg.east = Some(EastChannel {
                    accel_mps2: -2e-3 * (k as f64 * 0.3).cos(),
                    velocity_mps: -0.03 * (k as f64 * 0.4).cos(),
                });
                e.accel_en_mps2[1] = 0.5 * (t * 0.8).sin();
                e.dg.control = [1e-5 * t, -2e-5, 3e-4 * (t * 0.5).cos()];
                let s = f.step(&e).unwrap();
                let (x, pp) = (s.posterior.x, s.posterior.p);
                if let Some((pe, px, ppp)) = &prev {
                    let (xr, pr) = reference_step(m, px, ppp, pe, &e);
                    let sig = pr.diagonal().map(f64::sqrt);
                    for i in 0..N {
                        worst_x = worst_x.max((x[i] - xr[i]).abs() / sig[i]);
                        for j in 0..N {
                            worst_p =
                                worst_p.max((pp[(i, j)] - pr[(i, j)]).abs() / (sig[i] * sig[j]));
                        }
                    }
                } else {
                    gamma_sigma_first = pp[(idx::GAMMA, idx::GAMMA)].sqrt();
                }
                prev = Some((e, x, pp));
            }
            let gamma_sigma_last = prev.unwrap().2[(idx::GAMMA, idx::GAMMA)].sqrt();
            (worst_x, worst_p, gamma_sigma_last / gamma_sigma_first)
        }
        for (name, (dx, dp, shrink)) in [
            ("dg15", check(&Dg15 { params: p })),
            ("dg15-consistent", check(&Dg15Consistent { params: p })),
        ] {
            eprintln!("{name}: max |Δx|/σ {dx:.1e}, max |ΔP_ij|/(σ_i σ_j) {dp:.1e}, σ_γ ratio {shrink:.3}");
            assert!(
                dx < 1e-11,
                "{name}: x differs from the reference by {dx} sigma"
            );
            assert!(dp < 1e-13, "{name}: P differs from the reference by {dp}");
            // The filter learns heading from the east channel's geometry: σ_γ shrinks.
            assert!(shrink < 0.99, "{name}: sigma_gamma ratio {shrink}");
        }
    }
}
