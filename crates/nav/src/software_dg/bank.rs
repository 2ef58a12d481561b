//! Heading acquisition with no magnetometer and no heading = course assumption (issue 13): a
//! Gaussian sum over yaw — a bank of the software DG's own closed-loop filters (mechanisation
//! plus `ins` error filter), started at headings spread evenly on the circle and weighted by
//! the likelihood of their GNSS velocity innovations (as PX4's EKF-GSF yaw estimator weights
//! its models, but each member here is the full strapdown filter dgkf then runs, which the
//! issue's prototype found more robust than small 3-state models).
//!
//! Why it works: the platform's horizontal specific force is the body's, turned by the yaw. A
//! wrong yaw resolves the vehicle's accelerations in the wrong direction, so its integrated
//! velocity leaves the GNSS velocity and its innovations grow; the filter of a member near the
//! truth pulls its yaw in (the `-a_E gamma`, `a_N gamma` couplings of docs/model.md), and the
//! members' weights `w_i ∝ w_i · N(ν_i; 0, S_i)` concentrate on it. The combined yaw is the
//! weighted circular mean; its variance `Σ w_i (σ_i² + (ψ_i − ψ̄)²)` includes the spread.
//!
//! When it cannot work: with no horizontal acceleration at all (constant velocity, or at rest)
//! every yaw explains the GNSS velocity equally; the weights stay spread and the heading is not
//! acquired (the run says so). Any change of velocity — starting, stopping, turning, a
//! multirotor's manoeuvres — is enough.

use dgkf_core::units::{wrap_heading_deg, RAD2DEG};
use dgkf_core::Epoch;
use dgkf_filter::ins::{idx, Ins, M, N};
use dgkf_filter::kalman::UpdateOutcome;
use dgkf_filter::model::ForwardFilter;
use dgkf_reader::GnssSample;
use nalgebra::{SMatrix, Vector3};

use super::mech::{EpochContext, Mech};
use super::settings::BankSettings;

/// A member's NIS counts at most this much in its likelihood: one gross GNSS error must not
/// remove the right member for good.
const NIS_CAP: f64 = 25.0;

/// One yaw hypothesis.
struct Member {
    mech: Mech,
    kf: ForwardFilter<Ins, N, M>,
    log_likelihood: f64,
}

/// The acquired heading: the winning member, the epoch it made at the acquisition time
/// (before its update) and the prior covariance the main filter starts from there.
pub(super) struct Acquired {
    pub mech: Mech,
    pub epoch: Epoch,
    pub prior: SMatrix<f64, N, N>,
    /// The combined yaw sigma at acquisition, deg.
    pub heading_sigma_deg: f64,
}

/// The bank.
pub(super) struct YawBank {
    members: Vec<Member>,
    pub(crate) settings: BankSettings,
    pub(crate) updates: usize,
    /// The smallest combined yaw sigma so far, deg (for the error when nothing is acquired).
    pub best_sigma_deg: f64,
}

impl YawBank {
    /// Members at headings `k · 360° / n` from `mech`'s (levelled, heading arbitrary), each with
    /// `ins`'s priors except the heading's: half the spacing.
    pub fn new(mech: &Mech, ins: &Ins, settings: BankSettings) -> Self {
        let n = settings.hypotheses.max(1);
        let spacing = std::f64::consts::TAU / n as f64;
        let mut model = *ins;
        model.params.initial_heading_sigma_rad = spacing / 2.0;
        let members = (0..n)
            .map(|k| {
                let mut m = mech.clone();
                m.rotate(&Vector3::new(0.0, 0.0, k as f64 * spacing));
                Member {
                    mech: m,
                    kf: ForwardFilter::new(&model, None),
                    log_likelihood: 0.0,
                }
            })
            .collect();
        YawBank {
            members,
            settings,
            updates: 0,
            best_sigma_deg: f64::INFINITY,
        }
    }

    /// GNSS records weighed so far.
    pub fn updates(&self) -> usize {
        self.updates
    }

    /// Every member's mechanisation.
    pub fn mechs(&mut self) -> impl Iterator<Item = &mut Mech> {
        self.members.iter_mut().map(|m| &mut m.mech)
    }

    /// The most likely member's mechanisation (the one an outlier check compares with).
    pub fn best_mech(&self) -> Option<&Mech> {
        self.best().map(|k| &self.members[k].mech)
    }

    /// The most likely member (the largest weight).
    fn best(&self) -> Option<usize> {
        (0..self.members.len()).max_by(|&a, &b| {
            self.members[a]
                .log_likelihood
                .total_cmp(&self.members[b].log_likelihood)
        })
    }

    /// Weighs GNSS record `g` in every member; returns the acquired heading when the bank has
    /// decided (the bank is then spent).
    pub fn gnss(&mut self, g: &GnssSample, ctx: &EpochContext) -> Option<Acquired> {
        let mut made = Vec::with_capacity(self.members.len());
        // A member whose filter fails (a numerical failure far from the truth) drops out.
        self.members.retain_mut(|m| {
            let e = m.mech.epoch(g.time_ns, g.nav(), Some(g), ctx);
            match m.kf.step(&e) {
                Ok(step) => {
                    if let Some(u) = &step.update {
                        m.log_likelihood += log_likelihood(u);
                    }
                    let prior = step.transition.map(|(_, est)| est.p);
                    made.push((e, prior));
                    true
                }
                Err(_) => false,
            }
        });
        self.updates += 1;
        let yaw_sigma_rad = self.combined_yaw_sigma_rad()?;
        self.best_sigma_deg = self.best_sigma_deg.min(yaw_sigma_rad * RAD2DEG);
        let decided = self.updates >= self.settings.min_updates
            && yaw_sigma_rad <= self.settings.acquire_sigma_rad;
        if decided {
            let best = self.best()?;
            let (epoch, prior) = made.swap_remove(best);
            let member = self.members.swap_remove(best);
            return Some(Acquired {
                prior: prior.unwrap_or_else(|| member.kf.estimate().p),
                mech: member.mech,
                epoch,
                heading_sigma_deg: yaw_sigma_rad * RAD2DEG,
            });
        }
        for m in &mut self.members {
            let x = m.kf.take_state();
            m.mech.feedback(x.as_slice());
        }
        None
    }

    /// The combined yaw sigma over the members' normalised weights, rad (None: no member
    /// left).
    fn combined_yaw_sigma_rad(&self) -> Option<f64> {
        let top = self
            .members
            .iter()
            .map(|m| m.log_likelihood)
            .fold(f64::NEG_INFINITY, f64::max);
        if !top.is_finite() {
            return None;
        }
        let raw: Vec<f64> = self
            .members
            .iter()
            .map(|m| (m.log_likelihood - top).exp())
            .collect();
        let total: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / total).collect();
        // Each member's yaw after its update: the mechanised heading less its estimated error.
        let yaw: Vec<(f64, f64)> = self
            .members
            .iter()
            .map(|m| {
                let est = m.kf.estimate();
                let gamma = est.x[idx::GAMMA];
                (
                    m.mech.sd.heading_deg().to_radians() - gamma,
                    est.p[(idx::GAMMA, idx::GAMMA)],
                )
            })
            .collect();
        let (s, c) = yaw
            .iter()
            .zip(&weights)
            .fold((0.0, 0.0), |(s, c), ((p, _), w)| {
                (s + w * p.sin(), c + w * p.cos())
            });
        let mean = s.atan2(c);
        let var: f64 = yaw
            .iter()
            .zip(&weights)
            .map(|((p, v), w)| {
                let d = (wrap_heading_deg((p - mean).to_degrees() + 180.0) - 180.0).to_radians();
                w * (v + d * d)
            })
            .sum();
        Some(var.sqrt())
    }
}

/// The log-likelihood of an update's velocity innovations (rows 0 and 1; the other rows are
/// masked alike in every member), `−½ (ν ᵀ S⁻¹ ν + ln det S)`, with the NIS capped.
fn log_likelihood(u: &UpdateOutcome<M>) -> f64 {
    let s = u.s.fixed_view::<2, 2>(0, 0).into_owned();
    let nu = u.innovation.fixed_rows::<2>(0).into_owned();
    let Some(chol) = s.cholesky() else {
        return f64::NEG_INFINITY;
    };
    let nis = nu.dot(&chol.solve(&nu)).min(NIS_CAP);
    let ln_det = 2.0 * chol.l().diagonal().iter().map(|d| d.ln()).sum::<f64>();
    -0.5 * (nis + ln_det)
}
