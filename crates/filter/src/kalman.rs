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
            // K = P Hᵀ S⁻¹  ⇔  S Kᵀ = H P  (S and P symmetric)
            let k = chol.solve(&pht.transpose()).transpose();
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

/// `(P + Pᵀ)/2`.
pub(crate) fn symmetrize<const N: usize>(p: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    (p + p.transpose()) * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::disc::discretize;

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
