//! The model interface and the forward filter that runs any model.

use dgkf_core::units::seconds;
use dgkf_core::{Epoch, GnssMeasurement};
use nalgebra::{SMatrix, SVector};

use crate::disc::discretize;
use crate::kalman::{Estimate, UpdateOutcome};
use crate::{FilterError, Result};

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
    fn initial_covariance_at(&self, _e: &Epoch) -> SMatrix<f64, N, N> {
        self.initial_covariance()
    }
    /// System matrix `A` for the interval starting at epoch `e`.
    fn system_matrix(&self, e: &Epoch) -> SMatrix<f64, N, N>;
    /// System matrix for the interval of `dt_s` from epoch `start` to epoch `end`: `A` at
    /// `start` (MODEL.md's discretisation) unless the model takes something from the interval
    /// itself (a strapdown model's mean specific force, which `end` carries).
    fn interval_system_matrix(
        &self,
        start: &Epoch,
        _end: &Epoch,
        _dt_s: f64,
    ) -> SMatrix<f64, N, N> {
        self.system_matrix(start)
    }
    /// Noise intensity `G Gᵀ` (constant).
    fn noise_intensity(&self) -> SMatrix<f64, N, N>;
    /// Noise intensity over the interval starting at epoch `e`: the constant one unless the
    /// model's noise is resolved through a time-varying rotation (strapdown sensor noise).
    fn noise_intensity_at(&self, _e: &Epoch) -> SMatrix<f64, N, N> {
        self.noise_intensity()
    }
    /// Known input `B u` held over the interval starting at epoch `e`.
    fn control(&self, e: &Epoch) -> SVector<f64, N>;
    /// The measurement at epoch `e`, whose GNSS measurement is `g`.
    fn measurement(&self, e: &Epoch, g: &GnssMeasurement) -> Measurement<N, M>;
    /// Does the model read the DG's east channel ([`dgkf_core::DgReading::east`])?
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
pub struct ForwardFilter<Mo, const N: usize, const M: usize> {
    model: Mo,
    estimate: Estimate<N>,
    previous: Option<Epoch>,
    gate_nis: Option<f64>,
    /// The first epoch's prior, when the caller knows it (else the model's).
    first_prior: Option<SMatrix<f64, N, N>>,
}

impl<Mo: Model<N, M> + Clone, const N: usize, const M: usize> ForwardFilter<Mo, N, M> {
    /// A filter of (a copy of) `model` at `x = 0, P = P0`. `gate_nis` is the NIS above which
    /// an update is rejected.
    pub fn new(model: &Mo, gate_nis: Option<f64>) -> Self {
        ForwardFilter {
            model: model.clone(),
            estimate: Estimate::new(model.initial_covariance()),
            previous: None,
            gate_nis,
            first_prior: None,
        }
    }

    /// Sets the prior covariance of the first epoch in place of the model's
    /// `initial_covariance_at` (no effect once the first epoch is processed).
    pub fn set_initial_covariance(&mut self, p0: SMatrix<f64, N, N>) {
        if self.previous.is_none() {
            self.first_prior = Some(crate::kalman::symmetrize(&p0));
        }
    }

    /// Replaces the gate (`None`: every update is taken) from the next update on.
    pub fn set_gate(&mut self, gate_nis: Option<f64>) {
        self.gate_nis = gate_nis;
    }

    /// The gate the next update meets (`None`: none).
    pub fn gate(&self) -> Option<f64> {
        self.gate_nis
    }

    /// The model.
    pub fn model(&self) -> &Mo {
        &self.model
    }

    /// The current estimate.
    pub fn estimate(&self) -> &Estimate<N> {
        &self.estimate
    }

    /// Replaces the control recorded for the last epoch, which the next prediction holds
    /// over its interval — for a device that computes its control from this epoch's estimate.
    pub fn set_last_control(&mut self, control: [f64; 3]) {
        if let Some(p) = self.previous.as_mut() {
            p.dg.control = control;
        }
    }

    /// Closed-loop feedback: returns the current state estimate and sets it to zero, for a
    /// caller that has applied it as a correction to its mechanisation (P is unchanged: the
    /// reset is exact for an error-state model).
    pub fn take_state(&mut self) -> SVector<f64, N> {
        std::mem::replace(&mut self.estimate.x, SVector::zeros())
    }

    /// Processes one epoch: prediction (except at the first) and, when the epoch has a GNSS
    /// measurement, the update (a coast epoch inside a GNSS outage only predicts: the
    /// uncertainty grows, nothing is observed).
    pub fn step(&mut self, e: &Epoch) -> Result<Step<N, M>> {
        let transition = match self.previous {
            None => {
                let p0 = self
                    .first_prior
                    .take()
                    .unwrap_or_else(|| self.model.initial_covariance_at(e));
                self.estimate = Estimate::new(p0);
                None
            }
            Some(prev) => {
                // dt = t_k - t_(k-1)
                let dt_s = seconds(e.time_ns) - seconds(prev.time_ns);
                if e.time_ns <= prev.time_ns || dt_s.is_nan() || dt_s <= 0.0 {
                    return Err(FilterError::TimeNotIncreasing {
                        previous_ns: prev.time_ns,
                        time_ns: e.time_ns,
                    });
                }
                let a = self.model.interval_system_matrix(&prev, e, dt_s);
                let d = discretize(&a, &self.model.noise_intensity_at(&prev), dt_s)?;
                // x⁻ = Phi x⁺ + Gamma u,  Gamma u = (∫ expm(As) ds) (B u)
                let gamma_u = d.integral * self.model.control(&prev);
                self.estimate.predict(&d.phi, &d.qd, &gamma_u);
                Some((d.phi, self.estimate))
            }
        };
        let update = match &e.gnss {
            Some(g) => {
                let m = self.model.measurement(e, g);
                Some(self.estimate.update(&m.y, &m.h, &m.r, self.gate_nis)?)
            }
            None => None,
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
