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
    /// The look-ahead gate's verdict on the updates it held, when it reached one this epoch
    /// ([`ForwardFilter::set_look_ahead`]).
    pub verdict: Option<Verdict>,
}

/// The look-ahead gate's verdict on the updates rejected since it began waiting.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// The updates after them agreed better with the estimate that rejected them (or none
    /// came in time): they stay rejected, as outliers.
    Rejected,
    /// The updates after them agreed better with the estimate that used them: the filter
    /// switched to that estimate this epoch, so they are used, late.
    Reinstated,
}

/// A look-ahead gate's wait: the filter carries on with the rejection, and beside it the
/// estimate had the rejected updates been taken, both predicted and updated alike, until
/// the gate has passed enough updates after them to judge.
#[derive(Clone, Copy, Debug)]
struct LookAhead<const N: usize> {
    /// The estimate that used the rejected updates (gate off), over the same linearisation
    /// as the filter's own (its closed-loop resets are subtracted from it).
    used: Estimate<N>,
    /// Updates the gate passed since the last rejection (the judges).
    taken: usize,
    /// Their NIS summed: the filter's (`rejected`), and the `used` estimate's.
    nis_rejected: f64,
    nis_used: f64,
    /// Time of the first rejected update of the group, ns.
    first_rejected_ns: i64,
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
    /// Look-ahead gate: updates to judge a rejection by, and the longest wait for them, ns
    /// (None: a rejection is final).
    look_ahead: Option<(usize, i64)>,
    waiting: Option<LookAhead<N>>,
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
            look_ahead: None,
            waiting: None,
        }
    }

    /// Makes the gate look ahead: a rejected update is judged by the next `updates` updates
    /// the gate passes (one taken with no gate, [`Self::set_gate`]`(None)`, is used but does
    /// not judge), within `max_wait_ns` of the group's first rejection (else it stays
    /// rejected). If their NIS summed is smaller with the rejected updates used than without,
    /// the estimate switches to the one that used them (see [`Verdict`]). Rejections before
    /// the verdict are judged together.
    /// The estimate that used them is linear in the filter's own — propagated with the same
    /// `Phi`, `Qd` and `H` — which is the error-state model's own approximation.
    pub fn set_look_ahead(&mut self, updates: usize, max_wait_ns: i64) {
        self.look_ahead = (updates > 0).then_some((updates, max_wait_ns));
    }

    /// Is a rejection waiting for the look-ahead gate's verdict?
    pub fn waiting(&self) -> bool {
        self.waiting.is_some()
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
        let x = std::mem::replace(&mut self.estimate.x, SVector::zeros());
        if let Some(w) = self.waiting.as_mut() {
            // The correction went into the mechanisation both estimates are relative to.
            w.used.x -= x;
        }
        x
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
                if let Some(w) = self.waiting.as_mut() {
                    w.used.predict(&d.phi, &d.qd, &gamma_u);
                }
                Some((d.phi, self.estimate))
            }
        };
        // A wait past its limit ends before this epoch's update, which may start a new one.
        let mut verdict = None;
        if let (Some(w), Some((_, max_wait_ns))) = (&self.waiting, self.look_ahead) {
            if e.time_ns - w.first_rejected_ns > max_wait_ns {
                self.waiting = None;
                verdict = Some(Verdict::Rejected);
            }
        }
        let update = match &e.gnss {
            Some(g) => {
                let m = self.model.measurement(e, g);
                let u = self.estimate.update(&m.y, &m.h, &m.r, self.gate_nis)?;
                if let Some(v) = self.look(e.time_ns, &m, &u)? {
                    verdict = Some(v);
                }
                Some(u)
            }
            None => None,
        };
        self.previous = Some(*e);
        Ok(Step {
            time_ns: e.time_ns,
            transition,
            posterior: self.estimate,
            update,
            verdict,
        })
    }

    /// The look-ahead gate after update `u` of measurement `m` (see [`Self::set_look_ahead`]):
    /// starts or extends a wait on a rejection, scores a taken update, and gives the verdict
    /// once enough were taken.
    fn look(
        &mut self,
        time_ns: i64,
        m: &Measurement<N, M>,
        u: &UpdateOutcome<M>,
    ) -> Result<Option<Verdict>> {
        let Some((updates, _)) = self.look_ahead else {
            return Ok(None);
        };
        if u.rejected {
            // A rejection left the estimate at its prior: the branch that uses it starts there
            // (or goes on from the earlier rejections it already used).
            let (mut used, first_rejected_ns) = self
                .waiting
                .map_or((self.estimate, time_ns), |w| (w.used, w.first_rejected_ns));
            used.update(&m.y, &m.h, &m.r, None)?;
            self.waiting = Some(LookAhead {
                used,
                taken: 0,
                nis_rejected: 0.0,
                nis_used: 0.0,
                first_rejected_ns,
            });
            return Ok(None);
        }
        let Some(mut w) = self.waiting.take() else {
            return Ok(None);
        };
        let used = w.used.update(&m.y, &m.h, &m.r, None)?;
        // Only an update the gate passed is a judge. One taken without a gate (the caller's
        // run rule after rejections in a row, or at rest) is used by both estimates but does
        // not count: a receiver error lasting several records makes the gate reject most of
        // them and the run rule take every third, and those would vouch for the rejected ones.
        if self.gate_nis.is_some() {
            w.taken += 1;
            w.nis_rejected += u.nis;
            w.nis_used += used.nis;
        }
        if w.taken < updates {
            self.waiting = Some(w);
            return Ok(None);
        }
        Ok(Some(if w.nis_used < w.nis_rejected {
            self.estimate = w.used;
            Verdict::Reinstated
        } else {
            Verdict::Rejected
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A level `x` random-walking (`q` = 0.1 in its units² per s), measured directly as
    /// the GNSS north velocity with its sigma.
    #[derive(Clone)]
    struct Level;

    impl Model<1, 1> for Level {
        fn state_names(&self) -> [&'static str; 1] {
            ["x"]
        }
        fn gamma_index(&self) -> usize {
            0
        }
        fn initial_covariance(&self) -> SMatrix<f64, 1, 1> {
            SMatrix::<f64, 1, 1>::new(1.0)
        }
        fn system_matrix(&self, _e: &Epoch) -> SMatrix<f64, 1, 1> {
            SMatrix::zeros()
        }
        fn noise_intensity(&self) -> SMatrix<f64, 1, 1> {
            SMatrix::<f64, 1, 1>::new(0.1)
        }
        fn control(&self, _e: &Epoch) -> SVector<f64, 1> {
            SVector::zeros()
        }
        fn measurement(&self, _e: &Epoch, g: &GnssMeasurement) -> Measurement<1, 1> {
            Measurement {
                y: SVector::<f64, 1>::new(g.velocity_north_mps),
                h: SMatrix::<f64, 1, 1>::new(1.0),
                r: SMatrix::<f64, 1, 1>::new(g.velocity_sigma_mps.powi(2)),
            }
        }
    }

    fn epoch(k: i64, y: f64) -> Epoch {
        Epoch {
            time_ns: k * 100_000_000,
            gnss: Some(GnssMeasurement {
                velocity_north_mps: y,
                velocity_sigma_mps: 0.1,
                ..Default::default()
            }),
            ..Default::default()
        }
    }

    /// Runs `ys` (one epoch every 0.1 s) through a gated filter, optionally looking ahead two
    /// updates, and returns the final estimate, the updates rejected and the verdicts. As in
    /// the software DG's run, the update after two rejected in a row is taken ungated.
    fn run(ys: &[f64], look_ahead: bool, closed_loop: bool) -> (f64, Vec<usize>, Vec<Verdict>) {
        let mut f = ForwardFilter::new(&Level, Some(25.0));
        if look_ahead {
            f.set_look_ahead(2, 1_000_000_000);
        }
        let (mut rejected, mut verdicts, mut total) = (vec![], vec![], 0.0);
        for (k, &y) in ys.iter().enumerate() {
            let run_ends = rejected.len() >= 2 && rejected[rejected.len() - 2..] == [k - 2, k - 1];
            f.set_gate((!run_ends).then_some(25.0));
            // A closed loop applies each estimate to its "mechanisation" (here the level the
            // measurements are taken against) and restarts the error from zero.
            let s = f.step(&epoch(k as i64, y - total)).unwrap();
            if s.update.unwrap().rejected {
                rejected.push(k);
            }
            verdicts.extend(s.verdict);
            if closed_loop {
                total += f.take_state()[0];
            }
        }
        (total + f.estimate().x[0], rejected, verdicts)
    }

    #[test]
    fn look_ahead_keeps_a_spike_rejected_and_reinstates_a_real_step() {
        for closed_loop in [false, true] {
            // A spike: one record 1 m/s (10 sigma) off, the rest at 0.
            let mut spike = vec![0.0; 40];
            spike[30] = 1.0;
            let (x, rejected, verdicts) = run(&spike, true, closed_loop);
            assert_eq!(rejected, [30]);
            assert_eq!(verdicts, [Verdict::Rejected]);
            assert!(x.abs() < 0.05, "{x}");
            assert_eq!(
                run(&spike, false, closed_loop).0,
                x,
                "a spike stays rejected"
            );

            // A real step to 1 m/s at record 30: the gate rejects its first two records, the
            // run rule takes the third, and the updates after it agree with the two.
            let step: Vec<f64> = (0..40).map(|k| if k >= 30 { 1.0 } else { 0.0 }).collect();
            let (with, rejected_with, verdicts) = run(&step, true, closed_loop);
            let (without, rejected_without, _) = run(&step, false, closed_loop);
            assert!(rejected_with.contains(&30), "{rejected_with:?}");
            assert!(verdicts.contains(&Verdict::Reinstated), "{verdicts:?}");
            assert!(
                (with - 1.0).abs() < (without - 1.0).abs(),
                "look-ahead {with} (rejected {rejected_with:?}) vs none {without} ({rejected_without:?})"
            );
        }
    }

    #[test]
    fn a_wait_ends_within_its_limit_however_the_rejections_go_on() {
        // Every record 10 m/s off and no run rule: the gate rejects them all, so no update is
        // ever taken to judge them; each wait ends 1 s after its first rejection, and the
        // record that ends it starts the next.
        let mut f = ForwardFilter::new(&Level, Some(25.0));
        f.set_look_ahead(2, 1_000_000_000);
        let mut waited_since = None;
        let mut verdicts = 0;
        for k in 0..60 {
            let s = f.step(&epoch(k, if k < 20 { 0.0 } else { 10.0 })).unwrap();
            if let Some(v) = s.verdict {
                assert_eq!(v, Verdict::Rejected);
                verdicts += 1;
                // The epoch that ends a wait starts the next with its own rejection.
                assert!(s.update.unwrap().rejected && f.waiting(), "at {k}");
                waited_since = None;
            }
            match (f.waiting(), waited_since) {
                (true, None) => waited_since = Some(k),
                (true, Some(first)) => assert!(k - first <= 10, "waited from {first} to {k}"),
                (false, _) => waited_since = None,
            }
        }
        assert!(verdicts >= 3, "{verdicts}");
    }

    #[test]
    fn updates_taken_with_no_gate_do_not_judge() {
        // A record 1 m/s off is rejected; the next two, as far off, are taken with no gate (as
        // the run rule takes them): they would vouch for it, but only updates the gate passed
        // judge, so the wait goes on until two more the gate passes give the verdict.
        let mut f = ForwardFilter::new(&Level, Some(25.0));
        f.set_look_ahead(2, 10_000_000_000);
        for k in 0..30 {
            f.step(&epoch(k, 0.0)).unwrap();
        }
        let s = f.step(&epoch(30, 1.0)).unwrap();
        assert!(s.update.unwrap().rejected && f.waiting());
        f.set_gate(None);
        for k in 31..33 {
            let s = f.step(&epoch(k, 1.0)).unwrap();
            assert_eq!(s.verdict, None, "an ungated update judged at {k}");
            assert!(f.waiting());
        }
        f.set_gate(Some(25.0));
        let mut verdicts = vec![];
        for k in 33..40 {
            verdicts.extend(f.step(&epoch(k, 1.0)).unwrap().verdict);
        }
        assert_eq!(verdicts, [Verdict::Reinstated]);
    }
}
