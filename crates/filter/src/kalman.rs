//! The linear Kalman filter steps: prediction with a known input, Joseph-form update.

use nalgebra::{SMatrix, SVector};

use crate::{FilterError, Result};

/// A state estimate and its covariance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate<const N: usize> {
    /// State mean `x`.
    pub x: SVector<f64, N>,
    /// State covariance `P` (kept exactly symmetric).
    pub p: SMatrix<f64, N, N>,
}

/// What one measurement update did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateOutcome<const M: usize> {
    /// Innovation `nu = y - H x⁻`.
    pub innovation: SVector<f64, M>,
    /// Innovation covariance `S = H P⁻ Hᵀ + R`.
    pub s: SMatrix<f64, M, M>,
    /// Normalised innovation squared `nuᵀ S⁻¹ nu`.
    pub nis: f64,
    /// True when the gate rejected the update (the estimate was left unchanged).
    pub rejected: bool,
}

impl<const N: usize> Estimate<N> {
    /// Zero mean with covariance `p0`.
    pub fn new(p0: SMatrix<f64, N, N>) -> Self {
        Estimate {
            x: SVector::zeros(),
            p: p0,
        }
    }

    /// Standard deviations `sqrt(diag P)`.
    pub fn sigma(&self) -> SVector<f64, N> {
        self.p.diagonal().map(|v| v.max(0.0).sqrt())
    }

    /// Time update: `x⁻ = Phi x⁺ + Gamma u`, `P⁻ = Phi P⁺ Phiᵀ + Qd`.
    pub fn predict(
        &mut self,
        phi: &SMatrix<f64, N, N>,
        qd: &SMatrix<f64, N, N>,
        gamma_u: &SVector<f64, N>,
    ) {
        self.x = phi * self.x + gamma_u;
        let p = phi * self.p * phi.transpose() + qd;
        self.p = symmetrize(&p);
    }

    /// Measurement update with `y = H x + v`, `v ~ N(0, R)`, Joseph form:
    /// `K = P⁻ Hᵀ S⁻¹`, `x⁺ = x⁻ + K nu`, `P⁺ = (I - K H) P⁻ (I - K H)ᵀ + K R Kᵀ`.
    ///
    /// With `gate_nis = Some(c)` an update whose NIS exceeds `c` is rejected and the estimate
    /// stays at the prediction.
    pub fn update<const M: usize>(
        &mut self,
        y: &SVector<f64, M>,
        h: &SMatrix<f64, M, N>,
        r: &SMatrix<f64, M, M>,
        gate_nis: Option<f64>,
    ) -> Result<UpdateOutcome<M>> {
        if !y.iter().all(|v| v.is_finite()) {
            return Err(FilterError::NonFinite {
                what: "measurement",
            });
        }
        let innovation = y - h * self.x;
        let pht = self.p * h.transpose();
        let s = symmetrize(&(h * pht + r));
        let chol = s.cholesky().ok_or(FilterError::NotPositiveDefinite {
            what: "innovation covariance S (check the measurement sigmas)",
        })?;
        let nis = innovation.dot(&chol.solve(&innovation));
        let rejected = gate_nis.is_some_and(|c| nis > c);
        if !rejected {
            // K = P Hᵀ S⁻¹  ⇔  S Kᵀ = H P  (S and P symmetric): Kᵀ's right-hand sides are
            // the columns of (P Hᵀ)ᵀ, so K = cholesky_solve_t(L, P Hᵀ)
            let k = cholesky_solve_t(chol.l_dirty(), &pht);
            self.x += k * innovation;
            let ikh = SMatrix::<f64, N, N>::identity() - k * h;
            let p = ikh * self.p * ikh.transpose() + k * r * k.transpose();
            self.p = symmetrize(&p);
        }
        Ok(UpdateOutcome {
            innovation,
            s,
            nis,
            rejected,
        })
    }
}

/// `X` of `L Lᵀ X = B` for a Cholesky factor `L` (the lower triangle of `l`; what is above
/// its diagonal is not read), with `B` and `X` transposed: `bt = Bᵀ` holds one right-hand
/// side per row (R of them), and the result is `Xᵀ`.
///
/// The same operations in the same order as nalgebra's `Cholesky::solve` on each right-hand
/// side (forward substitution by axpy, then back substitution by its dot product of eight
/// accumulators), so the result is the same to the bit; but all right-hand sides advance
/// together, contiguous in `bt`'s columns, where nalgebra walks them one at a time.
pub fn cholesky_solve_t<const N: usize, const R: usize>(
    l: &SMatrix<f64, N, N>,
    bt: &SMatrix<f64, R, N>,
) -> SMatrix<f64, R, N> {
    let mut x = *bt;
    // L y = b: y_i = b_i / L_ii, then b_k += (-y_i) L_ki below it (nalgebra: (-y_i) L_ki + b_k).
    for i in 0..N {
        let d = l[(i, i)];
        let mut y = [0.0f64; R];
        for (c, yc) in y.iter_mut().enumerate() {
            *yc = x[(c, i)] / d;
            x[(c, i)] = *yc;
        }
        for k in i + 1..N {
            let lki = l[(k, i)];
            for (c, yc) in y.iter().enumerate() {
                x[(c, k)] += -yc * lki;
            }
        }
    }
    // Lᵀ x = y: x_i = (y_i - Σ_(k>i) L_ki x_k) / L_ii, the sum as nalgebra's `dot`: eight
    // accumulators over whole groups of eight terms, folded (0+4), (1+5), (2+6), (3+7) into
    // zero, then the remaining terms one by one.
    for i in (0..N).rev() {
        let len = N - 1 - i;
        let mut acc = [[0.0f64; R]; 8];
        let mut j = 0;
        while len - j >= 8 {
            for (m, a) in acc.iter_mut().enumerate() {
                let k = i + 1 + j + m;
                let lki = l[(k, i)];
                for (c, ac) in a.iter_mut().enumerate() {
                    *ac += lki * x[(c, k)];
                }
            }
            j += 8;
        }
        let mut dot = [0.0f64; R];
        for (c, dc) in dot.iter_mut().enumerate() {
            *dc += acc[0][c] + acc[4][c];
            *dc += acc[1][c] + acc[5][c];
            *dc += acc[2][c] + acc[6][c];
            *dc += acc[3][c] + acc[7][c];
        }
        for k in i + 1 + j..N {
            let lki = l[(k, i)];
            for (c, dc) in dot.iter_mut().enumerate() {
                *dc += lki * x[(c, k)];
            }
        }
        let d = l[(i, i)];
        for (c, dc) in dot.iter().enumerate() {
            x[(c, i)] = (x[(c, i)] - dc) / d;
        }
    }
    x
}

/// `(P + Pᵀ)/2`.
pub(crate) fn symmetrize<const N: usize>(p: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    (p + p.transpose()) * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::disc::discretize;

    /// A reproducible pseudo-random matrix, entries in (-0.5, 0.5) × `size`, some exactly 0.
    fn random<const R: usize, const C: usize>(seed: &mut u64, size: f64) -> SMatrix<f64, R, C> {
        SMatrix::from_fn(|_, _| {
            *seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = (*seed >> 11) as f64 / (1u64 << 53) as f64;
            if u < 0.1 {
                0.0
            } else {
                (u - 0.5) * size
            }
        })
    }

    fn solve_matches_nalgebra<const N: usize, const R: usize>(seed: u64) {
        let mut seed = seed;
        for _ in 0..20 {
            let g = random::<N, N>(&mut seed, 2.0);
            let a = g * g.transpose() + SMatrix::<f64, N, N>::identity() * 1e-3;
            let bt = random::<R, N>(&mut seed, 1e3);
            let chol = a.cholesky().unwrap();
            let ours = cholesky_solve_t(chol.l_dirty(), &bt);
            let theirs = chol.solve(&bt.transpose()).transpose();
            // Bit for bit (`==` would let +0 and −0 pass for each other).
            assert!(ours
                .iter()
                .zip(theirs.iter())
                .all(|(a, b)| a.to_bits() == b.to_bits()));
        }
    }

    #[test]
    fn cholesky_solve_t_is_nalgebras_solve_to_the_bit() {
        // The update's (S 6 × 6, 12 right-hand sides) and the smoother's (12 × 12) sizes, the
        // dot's eight-term groups (N > 8) and its tail alone (N ≤ 8), one right-hand side.
        solve_matches_nalgebra::<6, 12>(1);
        solve_matches_nalgebra::<12, 12>(2);
        solve_matches_nalgebra::<9, 3>(3);
        solve_matches_nalgebra::<17, 2>(4);
        solve_matches_nalgebra::<3, 1>(5);
    }

    #[test]
    fn scalar_filter_reaches_closed_form_steady_state() {
        // Random walk x' = q^(1/2) w observed as y = x + v: the prior variance converges to
        // the positive root of the discrete Riccati equation p² - q p - q r = 0.
        let (q, r) = (0.04, 0.25);
        let mut e = Estimate::<1>::new(SMatrix::<f64, 1, 1>::new(10.0));
        let phi = SMatrix::<f64, 1, 1>::identity();
        let qd = SMatrix::<f64, 1, 1>::new(q);
        let h = SMatrix::<f64, 1, 1>::new(1.0);
        let rm = SMatrix::<f64, 1, 1>::new(r);
        let mut prior = 0.0;
        for _ in 0..200 {
            e.predict(&phi, &qd, &SVector::zeros());
            prior = e.p[0];
            e.update(&SVector::<f64, 1>::new(0.3), &h, &rm, None)
                .unwrap();
        }
        let p_ss = (q + (q * q + 4.0 * q * r).sqrt()) / 2.0;
        assert!((prior - p_ss).abs() < 1e-12, "{prior} vs {p_ss}");
        let post = p_ss * r / (p_ss + r);
        assert!((e.p[0] - post).abs() < 1e-12);
    }

    #[test]
    fn joseph_update_keeps_covariance_symmetric_and_gate_rejects() {
        let a = SMatrix::<f64, 2, 2>::new(0.0, 1.0, 0.0, 0.0);
        let d = discretize(&a, &SMatrix::<f64, 2, 2>::new(0.0, 0.0, 0.0, 1e-2), 0.1).unwrap();
        let mut e = Estimate::<2>::new(SMatrix::<f64, 2, 2>::identity());
        let h = SMatrix::<f64, 1, 2>::new(1.0, 0.0);
        let r = SMatrix::<f64, 1, 1>::new(0.01);
        for i in 0..50 {
            e.predict(&d.phi, &d.qd, &SVector::zeros());
            let out = e
                .update(&SVector::<f64, 1>::new(i as f64 * 0.01), &h, &r, Some(25.0))
                .unwrap();
            assert!(!out.rejected);
            assert_eq!(e.p, e.p.transpose());
        }
        let before = e;
        let out = e
            .update(&SVector::<f64, 1>::new(100.0), &h, &r, Some(25.0))
            .unwrap();
        assert!(out.rejected && out.nis > 25.0);
        assert_eq!(e, before);
    }

    #[test]
    fn bad_measurement_noise_is_an_error_not_a_panic() {
        let mut e = Estimate::<1>::new(SMatrix::<f64, 1, 1>::new(0.0));
        let h = SMatrix::<f64, 1, 1>::new(1.0);
        let r = SMatrix::<f64, 1, 1>::new(0.0);
        assert!(e
            .update(&SVector::<f64, 1>::new(1.0), &h, &r, None)
            .is_err());
        assert!(e
            .update(&SVector::<f64, 1>::new(f64::NAN), &h, &r, None)
            .is_err());
    }
}
