//! Exact discretisation of a linear time-invariant interval.
//!
//! For `x' = A x + B u + G w` (w unit-intensity white noise, u held constant over the
//! interval) the exact discrete model over `dt` is
//!
//! ```text
//! x_k = Phi x_{k-1} + Gamma u + w_d,   Phi   = expm(A dt)
//!                                      Gamma = (∫0^dt expm(A s) ds) B
//!                                      Qd    = ∫0^dt expm(A s) G Gᵀ expm(Aᵀ s) ds
//! ```
//!
//! These are the blocks Van Loan's method reads off `expm` of the 2N × 2N matrices
//! `[[-A, G Gᵀ], [0, Aᵀ]]` and `[[A, I], [0, 0]]`. We compute the same blocks without forming
//! the 2N matrices (so every size stays static): scale `dt` down by `2^s` until
//! `‖A‖₁ h ≤ 1`, sum the Taylor series of the three blocks to round-off, then square back up
//! with the doubling identities
//!
//! ```text
//! Phi(2h) = Phi(h)²
//! I(2h)   = I(h) + Phi(h) I(h)                 I(h) = ∫0^h expm(A s) ds
//! Q(2h)   = Q(h) + Phi(h) Q(h) Phi(h)ᵀ
//! ```
//!
//! The Taylor coefficients of `Q` follow from `Q' = A Q + Q Aᵀ + W`, `Q(0) = 0`:
//! `Q(h) = Σ_k M_k h^(k+1)/(k+1)!` with `M_0 = W`, `M_k = A M_(k-1) + M_(k-1) Aᵀ`.

use nalgebra::SMatrix;

use crate::{FilterError, Result};

/// The exact discrete-time model of one interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Discrete<const N: usize> {
    /// State transition matrix `Phi = expm(A dt)`.
    pub phi: SMatrix<f64, N, N>,
    /// `∫0^dt expm(A s) ds`; multiply by B to get the control matrix Gamma.
    pub integral: SMatrix<f64, N, N>,
    /// Process noise covariance `Qd` (symmetric positive semi-definite).
    pub qd: SMatrix<f64, N, N>,
}

/// Largest number of Taylor terms; the scaling makes ~25 enough for full precision.
const MAX_TERMS: usize = 60;

/// Scaling target `‖A‖₁ h`. Squarings cost dense products while Taylor terms cost only
/// sparse ones (A's non-zeros), so scale little: at 1 the Q series ratio `2‖A‖h` is ≤ 2 and
/// converges to round-off in ~25 terms without cancellation for these (nearly nilpotent,
/// weakly damped) systems.
const MAX_SCALED_NORM: f64 = 1.0;

/// A Taylor term smaller than this (relative) no longer changes a sum in f64. (Stopping at
/// EPSILON instead would save two terms, 17 % of the time, and agree with the reference just
/// as closely — but the closed-loop east-channel simulations amplify last-bit differences,
/// see docs/results.md, and every figure in the docs would move; kept as it was.)
const TERM_TOLERANCE: f64 = f64::EPSILON * 1e-2;

/// Discretise `x' = A x + G w` over `dt_s` seconds, with `w_intensity = G Gᵀ`.
///
/// `dt_s` must be finite and non-negative; `dt_s = 0` gives `Phi = I`, `Qd = 0`.
pub fn discretize<const N: usize>(
    a: &SMatrix<f64, N, N>,
    w_intensity: &SMatrix<f64, N, N>,
    dt_s: f64,
) -> Result<Discrete<N>> {
    if !dt_s.is_finite() || dt_s < 0.0 {
        return Err(FilterError::BadInterval { dt_s });
    }
    if !a.iter().chain(w_intensity.iter()).all(|v| v.is_finite()) {
        return Err(FilterError::NonFinite {
            what: "system or noise matrix",
        });
    }
    // Scaling: h = dt / 2^s with ‖A‖₁ h ≤ MAX_SCALED_NORM.
    let norm = a.column_iter().map(|c| c.abs().sum()).fold(0.0, f64::max);
    let mut squarings = 0u32;
    let mut h = dt_s;
    while norm * h > MAX_SCALED_NORM && squarings < 60 {
        h *= 0.5;
        squarings += 1;
    }

    // A is sparse in every model here (a dozen entries of 81): the series only ever
    // multiplies by A from the left, so do that product over A's non-zeros, listed once.
    // (Column-major: column j of A times row j of m adds into out; the list keeps that
    // order, so the sums are the same to the bit as a scan of A would give.)
    let mut nonzeros = [(0u16, 0u16, 0.0f64); 160];
    let mut count = 0;
    let mut dense = false;
    'scan: for j in 0..N {
        for i in 0..N {
            let v = a[(i, j)];
            if v != 0.0 {
                if count == nonzeros.len() {
                    dense = true;
                    break 'scan;
                }
                nonzeros[count] = (i as u16, j as u16, v);
                count += 1;
            }
        }
    }
    // The series keeps its terms transposed (`*_t` = termᵀ): A's product from the left then
    // adds whole columns, contiguous in nalgebra's column-major storage (so the compiler
    // vectorises it), where a row of `A m` would be strided. Every entry is the same sum of
    // the same products in the same order as without the transposes, bit for bit.
    let a_times_t = |m_t: &SMatrix<f64, N, N>, scale: f64| {
        // (A m)ᵀ: column i += A[i, j] scale · column j of mᵀ, over A's non-zeros in order.
        let mut out = SMatrix::<f64, N, N>::zeros();
        let (dst, src) = (out.as_mut_slice(), m_t.as_slice());
        let mut add = |i: usize, j: usize, v: f64| {
            let column = &mut dst[i * N..(i + 1) * N];
            for (o, m) in column.iter_mut().zip(&src[j * N..(j + 1) * N]) {
                *o += v * m;
            }
        };
        if dense {
            for j in 0..N {
                for i in 0..N {
                    let v = a[(i, j)];
                    if v != 0.0 {
                        add(i, j, v * scale);
                    }
                }
            }
        } else {
            for &(i, j, v) in &nonzeros[..count] {
                add(usize::from(i), usize::from(j), v * scale);
            }
        }
        out
    };
    let id = SMatrix::<f64, N, N>::identity();
    let mut phi_t = id;
    let mut integral_t = id * h;
    let w_h_t = (w_intensity * h).transpose();
    let mut qd_t = w_h_t;
    // term_a = A^k h^k / k!, term_m = M_k h^(k+1) / (k+1)! (both transposed)
    let mut term_a_t = id;
    let mut term_m_t = w_h_t;
    // Stop when a term no longer changes the sums: Phi ≥ I in size, Q ≥ its first term W h.
    let phi_size = 1.0;
    let q_size = max_abs(&term_m_t).max(f64::MIN_POSITIVE);
    for k in 1..MAX_TERMS {
        let kf = k as f64;
        term_a_t = a_times_t(&term_a_t, h / kf);
        // M_k = A M_(k-1) + M_(k-1) Aᵀ = am + amᵀ, so M_kᵀ = am_t + am_tᵀ entry for entry.
        let am_t = a_times_t(&term_m_t, h / (kf + 1.0));
        term_m_t = am_t + am_t.transpose();
        phi_t += term_a_t;
        integral_t += term_a_t * (h / (kf + 1.0));
        qd_t += term_m_t;
        if max_abs(&term_a_t) <= TERM_TOLERANCE * phi_size
            && max_abs(&term_m_t) <= TERM_TOLERANCE * q_size
        {
            break;
        }
    }
    let (mut phi, mut integral, mut qd) =
        (phi_t.transpose(), integral_t.transpose(), qd_t.transpose());
    for _ in 0..squarings {
        qd += phi * qd * phi.transpose();
        integral += phi * integral;
        phi *= phi;
    }
    // Qd is symmetric in exact arithmetic; remove round-off asymmetry.
    let qd = (qd + qd.transpose()) * 0.5;
    Ok(Discrete { phi, integral, qd })
}

/// `max |m_ij|` (nalgebra's `amax` also tracks the index and is several times slower).
/// Inputs are checked finite, so a plain comparison (no NaN handling) is enough. Eight running
/// maxima instead of one: a single one waits on every comparison before the next (the
/// series' stopping test was most of its time), and a maximum is the same in any order.
fn max_abs<const N: usize>(m: &SMatrix<f64, N, N>) -> f64 {
    let mut best = [0.0f64; 8];
    let chunks = m.as_slice().chunks_exact(8);
    let rest = chunks.remainder();
    for chunk in chunks {
        for (b, v) in best.iter_mut().zip(chunk) {
            let a = v.abs();
            if a > *b {
                *b = a;
            }
        }
    }
    for (b, v) in best.iter_mut().zip(rest) {
        let a = v.abs();
        if a > *b {
            *b = a;
        }
    }
    best.into_iter().fold(0.0, |m, b| if b > m { b } else { m })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Matrix3};

    #[test]
    fn gauss_markov_scalar_matches_closed_form() {
        // x' = -mu x + sigma sqrt(2 mu) w: Phi = e^(-mu dt), Qd = sigma² (1 - e^(-2 mu dt)).
        let (mu, sigma, dt) = (1.0 / 300.0, 2e-6, 0.1);
        let a = SMatrix::<f64, 1, 1>::new(-mu);
        let w = SMatrix::<f64, 1, 1>::new(sigma * sigma * 2.0 * mu);
        let d = discretize(&a, &w, dt).unwrap();
        let phi = (-mu * dt).exp();
        assert!((d.phi[0] - phi).abs() < 1e-15);
        let q = -sigma * sigma * (-2.0 * mu * dt).exp_m1();
        assert!((d.qd[0] - q).abs() < 1e-14 * q);
        assert!((d.integral[0] + (-mu * dt).exp_m1() / mu).abs() < 1e-15);
    }

    #[test]
    fn phi_matches_short_taylor_for_small_dt() {
        let a = Matrix3::new(0.0, -7e-5, -1.6e-7, 7e-5, 0.0, 0.0, 9.8, 0.0, 0.0);
        let w = Matrix3::zeros();
        for dt in [1e-4, 1e-3, 1e-2] {
            let d = discretize(&a, &w, dt).unwrap();
            let a_dt = a * dt;
            let taylor = Matrix3::identity() + a_dt + a_dt * a_dt / 2.0;
            // The remainder is A³dt³/6 in size.
            let bound = (a_dt * a_dt * a_dt).amax() / 6.0 * 1.01 + 1e-16;
            assert!((d.phi - taylor).amax() <= bound, "dt {dt}");
        }
    }

    #[test]
    fn rotation_is_exact() {
        // A = [[0, -w], [w, 0]] → Phi is a rotation by w dt, even for a long interval.
        let w = 2.0;
        let a = Matrix2::new(0.0, -w, w, 0.0);
        let d = discretize(&a, &Matrix2::zeros(), 3.0).unwrap();
        let (s, c) = (w * 3.0f64).sin_cos();
        assert!((d.phi - Matrix2::new(c, -s, s, c)).amax() < 1e-13);
    }

    /// expm(A s) by many small RK4-exact steps, independent of the code under test.
    fn expm_fine(a: &Matrix3<f64>, s: f64, steps: usize) -> Matrix3<f64> {
        let h = s / steps as f64;
        let ah = a * h;
        let step = Matrix3::identity()
            + ah
            + ah * ah / 2.0
            + ah * ah * ah / 6.0
            + ah * ah * ah * ah / 24.0;
        let mut m = Matrix3::identity();
        for _ in 0..steps {
            m = step * m;
        }
        m
    }

    #[test]
    fn qd_is_symmetric_psd_and_equals_fine_integration() {
        let a = Matrix3::new(0.0, -7e-5, -1.6e-7, 7e-5, -0.01, 0.0, 9.8, 0.3, -0.02);
        let g = Matrix3::new(1e-3, 0.0, 0.0, 2e-3, 1e-3, 0.0, 0.0, 5e-4, 3e-3);
        let w = g * g.transpose();
        let dt = 0.7;
        let d = discretize(&a, &w, dt).unwrap();
        assert_eq!(d.qd, d.qd.transpose());
        let eig = d.qd.symmetric_eigenvalues();
        assert!(eig.iter().all(|&l| l >= -1e-18), "{eig}");
        // Composite Simpson over [0, dt].
        let n = 400;
        let mut q = Matrix3::zeros();
        let mut integral = Matrix3::zeros();
        for i in 0..=n {
            let s = dt * i as f64 / n as f64;
            let e = expm_fine(&a, s, 200);
            let wgt = if i == 0 || i == n {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            };
            q += e * w * e.transpose() * wgt;
            integral += e * wgt;
        }
        q *= dt / n as f64 / 3.0;
        integral *= dt / n as f64 / 3.0;
        assert!((d.qd - q).amax() < 1e-9 * q.amax(), "{} vs {}", d.qd, q);
        assert!((d.integral - integral).amax() < 1e-9 * integral.amax());
        assert!((d.phi - expm_fine(&a, dt, 2000)).amax() < 1e-11);
    }

    /// The series as it was before its terms were kept transposed: a plain scan of A's
    /// non-zeros into rows of `A m` (no list, no squaring: `h` small enough).
    fn series_untransposed<const N: usize>(
        a: &SMatrix<f64, N, N>,
        w: &SMatrix<f64, N, N>,
        h: f64,
    ) -> (SMatrix<f64, N, N>, SMatrix<f64, N, N>, SMatrix<f64, N, N>) {
        let a_times = |m: &SMatrix<f64, N, N>, scale: f64| {
            let mut out = SMatrix::<f64, N, N>::zeros();
            for j in 0..N {
                for i in 0..N {
                    let v = a[(i, j)];
                    if v != 0.0 {
                        let v = v * scale;
                        for c in 0..N {
                            out[(i, c)] += v * m[(j, c)];
                        }
                    }
                }
            }
            out
        };
        let id = SMatrix::<f64, N, N>::identity();
        let (mut phi, mut integral, mut qd) = (id, id * h, w * h);
        let (mut term_a, mut term_m) = (id, w * h);
        let q_size = max_abs(&term_m).max(f64::MIN_POSITIVE);
        for k in 1..MAX_TERMS {
            let kf = k as f64;
            term_a = a_times(&term_a, h / kf);
            let am = a_times(&term_m, h / (kf + 1.0));
            term_m = am + am.transpose();
            phi += term_a;
            integral += term_a * (h / (kf + 1.0));
            qd += term_m;
            if max_abs(&term_a) <= TERM_TOLERANCE && max_abs(&term_m) <= TERM_TOLERANCE * q_size {
                break;
            }
        }
        (phi, integral, (qd + qd.transpose()) * 0.5)
    }

    /// Every entry the same bits (`==` would let +0 and −0 pass for each other).
    fn assert_same_bits<const N: usize>(
        d: &Discrete<N>,
        (phi, integral, qd): (SMatrix<f64, N, N>, SMatrix<f64, N, N>, SMatrix<f64, N, N>),
    ) {
        let bits = |m: &SMatrix<f64, N, N>| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&d.phi), bits(&phi));
        assert_eq!(bits(&d.integral), bits(&integral));
        assert_eq!(bits(&d.qd), bits(&qd));
    }

    /// A reproducible pseudo-random matrix with about `fill` of its entries non-zero.
    fn sparse<const N: usize>(seed: &mut u64, fill: f64, size: f64) -> SMatrix<f64, N, N> {
        SMatrix::from_fn(|_, _| {
            let mut next = || {
                *seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (*seed >> 11) as f64 / (1u64 << 53) as f64
            };
            if next() < fill {
                (next() - 0.5) * size
            } else {
                0.0
            }
        })
    }

    #[test]
    fn transposed_series_is_the_plain_one_to_the_bit() {
        // The models' own matrices (sparse: the list), an asymmetric W (so the first Q term
        // is not symmetric), and a dense A beyond the list's length (the scan).
        use crate::model::Model;
        let mut e = dgkf_core::Epoch::at_operating_point(40.0, [10.4, 6.0], 0.05);
        e.accel_en_mps2 = [0.4, -0.3];
        let (sin, cos) = 30f64.to_radians().sin_cos();
        e.platform = Some(dgkf_core::Platform {
            body_to_platform: Matrix3::new(sin, -cos, 0.0, cos, sin, 0.0, 0.0, 0.0, 1.0),
            zero_rate: None,
            levelled_attitude: None,
            heading_aid: None,
        });
        let ins = crate::ins::Ins {
            params: Default::default(),
        };
        let cases_12 = [
            (
                ins.interval_system_matrix(&e, &e, 0.1),
                ins.noise_intensity_at(&e),
            ),
            (
                sparse::<12>(&mut 1, 0.2, 4.0),
                sparse::<12>(&mut 2, 0.5, 1e-3),
            ),
        ];
        for (a, w) in cases_12 {
            let h = 0.5 / a.column_iter().map(|c| c.abs().sum()).fold(1e-9, f64::max);
            let d = discretize(&a, &w, h).unwrap();
            assert_same_bits(&d, series_untransposed(&a, &w, h));
        }
        let (a, w) = (
            sparse::<13>(&mut 3, 1.0, 0.2),
            sparse::<13>(&mut 4, 1.0, 1e-2),
        );
        let d = discretize(&a, &w, 0.1).unwrap();
        assert_same_bits(&d, series_untransposed(&a, &w, 0.1));
    }

    #[test]
    fn rejects_bad_interval() {
        let a = Matrix2::<f64>::zeros();
        assert!(discretize(&a, &a, -1.0).is_err());
        assert!(discretize(&a, &a, f64::NAN).is_err());
        let d = discretize(&a, &a, 0.0).unwrap();
        assert_eq!(d.phi, Matrix2::identity());
    }
}
