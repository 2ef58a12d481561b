//! The model interface and the forward filter that runs any model.

use nalgebra::{SMatrix, SVector};

use crate::disc::discretize;
use crate::kalman::{Estimate, UpdateOutcome};
use crate::{FilterError, Result};

/// Everything a model may need at one epoch (one GNSS velocity message), as plain numbers
/// assembled by the caller. SI units; angles in radians.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EpochInput {
    /// Epoch time, ns (sensor time of the GNSS message); identifies the epoch.
    pub time_ns: i64,
    /// The same time in seconds as the model computes intervals with (`sec + nsec·1e-9`).
    pub time_s: f64,
    /// Geodetic latitude, rad.
    pub latitude_rad: f64,
    /// GNSS north velocity, m/s.
    pub gnss_velocity_north_mps: f64,
    /// GNSS east velocity, m/s.
    pub gnss_velocity_east_mps: f64,
    /// One-sigma noise of each GNSS velocity component, m/s.
    pub gnss_velocity_sigma_mps: f64,
    /// Horizontal-correction accelerometer output along H at the epoch, m/s².
    pub dg_accel_mps2: f64,
    /// Horizontal-correction integrator output (north velocity along H) at the epoch, m/s.
    pub dg_velocity_mps: f64,
    /// Control applied by the device at the epoch: `[beta rad/s, gamma rad/s, velocity m/s²]`.
    pub control: [f64; 3],
    /// Vehicle east acceleration, m/s² (consistent-form models; from filtered GNSS velocity
    /// differences for DG logs).
    pub accel_east_mps2: f64,
    /// Vehicle north acceleration, m/s² (consistent form with the east channel).
    pub accel_north_mps2: f64,
    /// East-channel accelerometer output (along the horizontal axis orthogonal to H) at the
    /// epoch, m/s² (east-channel models only).
    pub dg_accel_east_mps2: f64,
    /// East-channel integrator output (east velocity along that axis) at the epoch, m/s.
    pub dg_velocity_east_mps: f64,
    /// Strapdown models: the body (FLU) → platform (ENU) rotation at the epoch, row-major
    /// (`C_nb[r][c]` at `3r + c`); zero for the DG models, which do not use it.
    pub body_to_platform: [f64; 9],
    /// Strapdown models: a zero-angular-rate update while stopped — the z gyro's residual
    /// (measured minus the Earth rate, after the current bias correction), rad/s, and its sigma.
    pub zero_rate: Option<(f64, f64)>,
    /// Strapdown models: a GNSS position measurement — the mechanised minus the GNSS
    /// position, (north, east) m, and its sigma, m.
    pub position_residual: Option<([f64; 2], f64)>,
    /// Strapdown models, first epoch: the body → platform rotation at the end of levelling
    /// (row-major, heading-corrected like the platform), which ties the initial tilt errors to
    /// the accelerometer biases ([`Model::initial_covariance_at`]).
    pub levelled_attitude: Option<[f64; 9]>,
}

/// A measurement `y = H x + v`, `v ~ N(0, R)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement<const N: usize, const M: usize> {
    /// Measured values `y`.
    pub y: SVector<f64, M>,
    /// Measurement matrix `H`.
    pub h: SMatrix<f64, M, N>,
    /// Measurement noise covariance `R`.
    pub r: SMatrix<f64, M, M>,
}

/// A linear error-state model `x' = A x + B u + G w`, `y = H x + v`, with N states and M
/// measurements per epoch. Implemented by [`crate::dg9::Dg9`] and later models; the filter,
/// smoother and observability code are generic over it.
pub trait Model<const N: usize, const M: usize> {
    /// State names in order (used in reports and observability output).
    fn state_names(&self) -> [&'static str; N];
    /// Index of the azimuth error `gamma` (rad) in the state.
    fn gamma_index(&self) -> usize;
    /// Initial covariance `P0`.
    fn initial_covariance(&self) -> SMatrix<f64, N, N>;
    /// Initial covariance at the first epoch `e`: `P0` unless the model knows more from the
    /// epoch (a strapdown model's levelling).
    fn initial_covariance_at(&self, _e: &EpochInput) -> SMatrix<f64, N, N> {
        self.initial_covariance()
    }
    /// System matrix `A` for the interval starting at epoch `e`.
    fn system_matrix(&self, e: &EpochInput) -> SMatrix<f64, N, N>;
    /// Noise intensity `G Gᵀ` (constant).
    fn noise_intensity(&self) -> SMatrix<f64, N, N>;
    /// Noise intensity over the interval starting at epoch `e`: the constant one unless the
    /// model's noise is resolved through a time-varying rotation (strapdown sensor noise).
    fn noise_intensity_at(&self, _e: &EpochInput) -> SMatrix<f64, N, N> {
        self.noise_intensity()
    }
    /// Known input `B u` held over the interval starting at epoch `e`.
    fn control(&self, e: &EpochInput) -> SVector<f64, N>;
    /// The measurement at epoch `e`.
    fn measurement(&self, e: &EpochInput) -> Measurement<N, M>;
    /// Does the model read the DG's east channel (`EpochInput::dg_*_east_*`)?
    fn uses_east_channel(&self) -> bool {
        false
    }
}

/// One forward-filter epoch.
#[derive(Clone, Copy, Debug)]
pub struct Step<const N: usize, const M: usize> {
    /// Epoch time, ns.
    pub time_ns: i64,
    /// Transition from the previous epoch: `Phi` and the prior `x⁻, P⁻` (None at the first epoch).
    pub transition: Option<(SMatrix<f64, N, N>, Estimate<N>)>,
    /// Posterior `x⁺, P⁺`.
    pub posterior: Estimate<N>,
    /// The measurement update (None for a coast epoch: prediction only).
    pub update: Option<UpdateOutcome<M>>,
}

/// Forward Kalman filter over a sequence of epochs (MODEL.md "Discretisation"):
/// at the first epoch `x = 0, P = P0` and an update; afterwards predict over
/// `dt = t_k - t_(k-1)` with A and u from epoch k-1, then update.
pub struct ForwardFilter<'m, Mo, const N: usize, const M: usize> {
    model: &'m Mo,
    estimate: Estimate<N>,
    previous: Option<EpochInput>,
    gate_nis: Option<f64>,
}

impl<'m, Mo: Model<N, M>, const N: usize, const M: usize> ForwardFilter<'m, Mo, N, M> {
    /// A filter at `x = 0, P = P0`. `gate_nis` is the NIS above which an update is rejected.
    pub fn new(model: &'m Mo, gate_nis: Option<f64>) -> Self {
        ForwardFilter {
            model,
            estimate: Estimate::new(model.initial_covariance()),
            previous: None,
            gate_nis,
        }
    }

    /// The model.
    pub fn model(&self) -> &'m Mo {
        self.model
    }

    /// The current estimate.
    pub fn estimate(&self) -> &Estimate<N> {
        &self.estimate
    }

    /// Replaces the control recorded for the last epoch, which the next prediction holds
    /// over its interval — for a device that computes its control from this epoch's estimate.
    pub fn set_last_control(&mut self, control: [f64; 3]) {
        if let Some(p) = self.previous.as_mut() {
            p.control = control;
        }
    }

    /// Closed-loop feedback: returns the current state estimate and sets it to zero, for a
    /// caller that has applied it as a correction to its mechanisation (P is unchanged: the
    /// reset is exact for an error-state model).
    pub fn take_state(&mut self) -> SVector<f64, N> {
        std::mem::replace(&mut self.estimate.x, SVector::zeros())
    }

    /// Processes one epoch: prediction (except at the first) and measurement update.
    pub fn step(&mut self, e: &EpochInput) -> Result<Step<N, M>> {
        self.step_with(e, true)
    }

    /// Like [`Self::step`]; with `measure = false` the epoch only predicts (a coast epoch
    /// inside a GNSS outage: the uncertainty grows, nothing is observed).
    pub fn step_with(&mut self, e: &EpochInput, measure: bool) -> Result<Step<N, M>> {
        let transition = match self.previous {
            None => {
                self.estimate = Estimate::new(self.model.initial_covariance_at(e));
                None
            }
            Some(prev) => {
                // dt = t_k - t_(k-1)
                let dt_s = e.time_s - prev.time_s;
                if e.time_ns <= prev.time_ns || dt_s.is_nan() || dt_s <= 0.0 {
                    return Err(FilterError::TimeNotIncreasing {
                        previous_ns: prev.time_ns,
                        time_ns: e.time_ns,
                    });
                }
                let a = self.model.system_matrix(&prev);
                let d = discretize(&a, &self.model.noise_intensity_at(&prev), dt_s)?;
                // x⁻ = Phi x⁺ + Gamma u,  Gamma u = (∫ expm(As) ds) (B u)
                let gamma_u = d.integral * self.model.control(&prev);
                self.estimate.predict(&d.phi, &d.qd, &gamma_u);
                Some((d.phi, self.estimate))
            }
        };
        let update = if measure {
            let m = self.model.measurement(e);
            Some(self.estimate.update(&m.y, &m.h, &m.r, self.gate_nis)?)
        } else {
            None
        };
        self.previous = Some(*e);
        Ok(Step {
            time_ns: e.time_ns,
            transition,
            posterior: self.estimate,
            update,
        })
    }
}
