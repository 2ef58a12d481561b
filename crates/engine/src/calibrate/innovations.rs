//! The GNSS sigma scales of a software-DG run, from the log's own innovations (issue 17): a
//! receiver's stated sigma is often cautious (the real drive's velocity innovations are about
//! half their stated variance) or, for a smoothed receiver, optimistic, and a filter that
//! believes it states a heading sigma that is as wrong — too wide for its gate to reject
//! anything, or too narrow to hold the error.
//!
//! Covariance matching (Mehra 1970; Groves, *Principles of GNSS, Inertial, and Multisensor
//! Integrated Navigation*, 2nd ed., §3.4.4): with the model right, each innovation component
//! has `E[νᵢ²] = (H P⁻ Hᵀ)ᵢᵢ + Rᵢᵢ`, so over the updates of a probe run (the real run's
//! settings, forward only, over [`super::latency::PROBE_SPAN_S`] after its first epoch)
//! `νᵢ² − (Sᵢᵢ − Rᵢᵢ)` is the measurement noise the log shows ([`super::latency::Sums`]).
//! The velocity's is fitted as `(scale σ_stated)² + (k |a|)²`: a receiver's velocity is worse
//! in hard acceleration (on the real drive the NIS per dimension rises from 0.7 on straights
//! to 1.9 in the parking lot's 2–3 m/s² turns), as a timing error of `δt` against the IMU
//! makes it `a δt`. The position's is `(scale σ_stated)²`. The run is repeated with the new
//! values until they move by less than [`CONVERGED`] (the prior `P⁻` depends on the `R`
//! assumed). Updates the gate would reject are left out (none with `[imu] gate = false`): an
//! outlier is not noise; so are positions held at `[gnss] position_sigma_floor_m`, whose R
//! does not scale. `[gnss] velocity_sigma_scale`, `velocity_sigma_per_accel_s` and
//! `position_sigma_scale` fix any of them instead.

use std::path::Path;

use serde::Serialize;

use super::latency::{common_span, sweep, Probed, Sums};
use crate::config::Settings;
use crate::error::ProcessError;

/// Probe runs at most.
const MAX_RUNS: usize = 4;
/// The scales are taken when a run moves them by less than this share.
pub const CONVERGED: f64 = 0.01;
/// Components a group needs for its scale to be estimated (fewer: the receiver's sigma as it
/// states it).
pub const MIN_COMPONENTS: usize = 100;
/// The scales are kept within these.
pub const SCALE_RANGE: (f64, f64) = (0.1, 10.0);
/// The acceleration term is at most this, s (`[gnss] velocity_sigma_per_accel_s`'s range).
pub const PER_ACCEL_MAX_S: f64 = 1.0;
/// A change of the acceleration term below this is no change, s.
const PER_ACCEL_RESOLUTION_S: f64 = 0.001;

/// A GNSS sigma scale and where it came from (report `gnss.velocity_noise` and
/// `gnss.position_noise`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SigmaScale {
    /// Every sigma of the group is taken times this.
    pub sigma_scale: f64,
    /// `innovations` (estimated), `config` (`[gnss] *_sigma_scale`) or `stated` (1: too few
    /// components to estimate it from, `MIN_COMPONENTS`).
    pub source: &'static str,
    /// Innovation components it was estimated from (with `innovations`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub components: Option<usize>,
}

impl SigmaScale {
    fn fixed(v: Option<f64>) -> Self {
        SigmaScale {
            sigma_scale: v.unwrap_or(1.0),
            source: if v.is_some() { "config" } else { "stated" },
            components: None,
        }
    }
}

/// The GNSS noise a run uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GnssNoise {
    pub velocity: SigmaScale,
    /// The velocity sigma's acceleration term `k`, s, and where it came from (as a scale).
    pub velocity_per_accel: SigmaScale,
    pub position: SigmaScale,
    /// The probe runs had position updates (the log's positions are used).
    pub positions_seen: bool,
}

/// The GNSS noise for a run with `settings` (its latency and velocity lag already set): what
/// is configured, the rest estimated.
pub(crate) fn noise_scales(input: &Path, settings: &Settings) -> Result<GnssNoise, ProcessError> {
    let fixed_k = settings.gnss_velocity_sigma_per_accel_s;
    let mut noise = GnssNoise {
        velocity: SigmaScale::fixed(settings.gnss_velocity_sigma_scale),
        velocity_per_accel: SigmaScale {
            sigma_scale: fixed_k.unwrap_or(0.0),
            ..SigmaScale::fixed(fixed_k)
        },
        position: SigmaScale::fixed(settings.gnss_position_sigma_scale),
        positions_seen: false,
    };
    let free_scale = settings.gnss_velocity_sigma_scale.is_none();
    let free_k = fixed_k.is_none();
    let free_p = settings.gnss_position_sigma_scale.is_none() && settings.software.use_positions;
    if !(free_scale || free_k || free_p) {
        return Ok(noise);
    }
    // What the real run's gate would reject is left out (with `[imu] gate = false`, nothing).
    let gate = dgkf_filter::gate::nis_threshold(settings.gate_sigma, dgkf_filter::ins::M)
        .filter(|_| settings.imu_gate);
    let mut s = settings.clone();
    for _ in 0..MAX_RUNS {
        s.software.velocity_sigma_scale = noise.velocity.sigma_scale;
        s.software.velocity_sigma_per_accel_s = noise.velocity_per_accel.sigma_scale;
        s.software.position_sigma_scale = noise.position.sigma_scale;
        let probe = [(0.0, s.software.velocity_lag_s)];
        let (results, _) = sweep(input, &s, 0.0, &probe, false)?;
        let (v, p) = sums(&results, gate);
        noise.positions_seen |= results.iter().flatten().any(|u| u.matching.position_used);
        let mut moved = false;
        let estimated = |value: f64, n: usize| SigmaScale {
            sigma_scale: value,
            source: "innovations",
            components: Some(n),
        };
        if (free_scale || free_k) && v.n >= MIN_COMPONENTS && v.rr > 0.0 {
            let k = noise.velocity_per_accel.sigma_scale;
            // A fit that is not finite (degenerate sums) leaves the values as they are.
            let (alpha, beta) = fit_velocity(&v, free_scale, free_k, k);
            if alpha.is_finite() && beta.is_finite() {
                if free_scale {
                    let scale = (noise.velocity.sigma_scale * alpha.max(0.0).sqrt())
                        .clamp(SCALE_RANGE.0, SCALE_RANGE.1);
                    moved |= (scale / noise.velocity.sigma_scale - 1.0).abs() >= CONVERGED;
                    noise.velocity = estimated(scale, v.n);
                }
                if free_k && v.aa > 0.0 {
                    let k_next = beta.max(0.0).sqrt().min(PER_ACCEL_MAX_S);
                    moved |= (k_next - k).abs() >= CONVERGED * k.max(PER_ACCEL_RESOLUTION_S);
                    noise.velocity_per_accel = estimated(k_next, v.n);
                }
            }
        }
        let ratio = p.zr / p.rr;
        if free_p && p.n >= MIN_COMPONENTS && p.rr > 0.0 && ratio.is_finite() {
            let scale = (noise.position.sigma_scale * ratio.max(0.0).sqrt())
                .clamp(SCALE_RANGE.0, SCALE_RANGE.1);
            moved |= (scale / noise.position.sigma_scale - 1.0).abs() >= CONVERGED;
            noise.position = estimated(scale, p.n);
        }
        if !moved {
            break;
        }
    }
    Ok(noise)
}

/// The velocity fit `z ≈ α r + β a²` (weighted least squares over `v`): α multiplies the
/// current scale², β is k². With the scale fixed α = 1; with `k` fixed β = k². A negative β
/// (no sign of an acceleration term) is taken as 0 and α fitted alone.
fn fit_velocity(v: &Sums, free_scale: bool, free_k: bool, k: f64) -> (f64, f64) {
    match (free_scale, free_k) {
        (true, true) => {
            // Nearly collinear r and a² (the acceleration hardly varies) leave β undetermined:
            // α alone then.
            let det = v.rr * v.aa - v.ra * v.ra;
            let beta = (v.rr * v.za - v.ra * v.zr) / det;
            if det > 1e-9 * v.rr * v.aa && beta > 0.0 {
                ((v.aa * v.zr - v.ra * v.za) / det, beta)
            } else {
                (v.zr / v.rr, 0.0)
            }
        }
        (true, false) => ((v.zr - k * k * v.ra) / v.rr, k * k),
        _ => (1.0, ((v.za - v.ra) / v.aa).max(0.0)),
    }
}

/// The velocity and position sums of a probe's updates over its span after settling, without
/// those the gate (`gate`: its NIS) would reject.
fn sums(results: &[Vec<Probed>], gate: Option<f64>) -> (Sums, Sums) {
    let (mut v, mut p) = (Sums::default(), Sums::default());
    if let Some((from, to)) = common_span(results) {
        for u in results.iter().flatten() {
            if (from..=to).contains(&u.time_ns) && gate.is_none_or(|g| u.nis <= g) {
                v.merge(&u.matching.velocity);
                p.merge(&u.matching.position);
            }
        }
    }
    (v, p)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Components whose noise is exactly `alpha r + beta a²` (z at its expectation) give back
    /// alpha and beta; without an acceleration term beta is 0.
    #[test]
    fn the_fit_recovers_the_scale_and_the_acceleration_term() {
        let (alpha, beta) = (0.14, 0.017f64.powi(2));
        let mut v = Sums::default();
        for i in 0..400 {
            let a2 = (i % 7) as f64 * 0.8;
            let r = 0.0417f64.powi(2);
            // The filter assumed R = r (+ nothing): S − R = 1e-4, ν² = z + (S − R).
            let z = alpha * r + beta * a2;
            v.add((z + 1e-4).sqrt(), 1e-4 + r, r, r, a2);
        }
        let (a, b) = fit_velocity(&v, true, true, 0.0);
        assert!(
            (a - alpha).abs() < 1e-9 && (b - beta).abs() < 1e-12,
            "{a} {b}"
        );
        // The scale fixed: β alone, from what α = 1 leaves.
        let (a, b) = fit_velocity(&v, false, true, 0.0);
        assert_eq!(a, 1.0);
        assert!(b == 0.0, "{b}");
        // k fixed at the truth: α alone.
        let (a, _) = fit_velocity(&v, true, false, 0.017);
        assert!((a - alpha).abs() < 1e-9, "{a}");
        // No acceleration term in the data: β is 0, α the plain ratio.
        let mut flat = Sums::default();
        for i in 0..400 {
            let r = 0.01f64;
            flat.add((0.5 * r).sqrt(), r, r, r, (i % 5) as f64);
        }
        let (a, b) = fit_velocity(&flat, true, true, 0.0);
        assert!((a - 0.5).abs() < 1e-9 && b == 0.0, "{a} {b}");
    }
}
