//! Observability of a linear model at one operating point.
//!
//! `O = [H; H A; H A²; …; H A^(N-1)]`. Its raw rank depends on units (entries span 1/R ≈ 1.6e-7
//! to g ≈ 9.8), so the rank is taken on the scaled problem `x = S z`, `S = diag(prior sigmas)`:
//! `O_s = O S`. The rank counts singular values above `tolerance · σ_max`; the right singular
//! vectors of the others span the unobservable directions (in scaled units). A state is
//! reported observable when its unit vector is orthogonal to every unobservable direction
//! (|projection| < 1e-6).

use dgkf_core::{Epoch, GnssMeasurement};
use nalgebra::{DMatrix, SMatrix, SVector};

use crate::model::Model;
use crate::FilterError;

/// Result of [`analyse`].
#[derive(Clone, Debug, PartialEq)]
pub struct Observability<const N: usize> {
    /// Numerical rank of the scaled observability matrix.
    pub rank: usize,
    /// Relative tolerance used: singular values `≤ tolerance · σ_max` count as zero.
    pub tolerance: f64,
    /// Singular values of the scaled matrix, largest first.
    pub singular_values: Vec<f64>,
    /// Unit vectors (scaled coordinates) spanning the unobservable subspace.
    pub unobservable_directions: Vec<SVector<f64, N>>,
    /// Per state: is its own direction observable?
    pub state_observable: [bool; N],
}

/// The observability of `model` at epoch `e`, measured by `g`, with the states scaled by their
/// prior sigmas (`sqrt(diag P0)`), the scaling the report and `dgkf observability` state.
pub fn of_model<Mo: Model<N, M>, const N: usize, const M: usize>(
    model: &Mo,
    e: &Epoch,
    g: &GnssMeasurement,
    tolerance: f64,
) -> crate::Result<Observability<N>> {
    let scale = model.initial_covariance().diagonal().map(f64::sqrt);
    analyse(
        &model.system_matrix(e),
        &model.measurement(e, g).h,
        &scale,
        tolerance,
    )
}

/// SVD sweeps allowed before the decomposition counts as failed (a well-posed N ≤ 15 problem
/// needs tens; NaN or overflowing entries would otherwise loop for ever).
const MAX_SVD_ITERATIONS: usize = 10_000;

/// Analyse `(A, H)` with states scaled by `scale` (e.g. prior sigmas). An observability matrix
/// that is not finite (overflowing parameters, a NaN operating point) is an error, not a hang.
pub fn analyse<const N: usize, const M: usize>(
    a: &SMatrix<f64, N, N>,
    h: &SMatrix<f64, M, N>,
    scale: &SVector<f64, N>,
    tolerance: f64,
) -> crate::Result<Observability<N>> {
    let s = SMatrix::<f64, N, N>::from_diagonal(scale);
    let s_inv =
        SMatrix::<f64, N, N>::from_diagonal(&scale.map(|v| if v != 0.0 { 1.0 / v } else { 0.0 }));
    // In z coordinates: A_s = S⁻¹ A S, H_s = H S.
    let a_s = s_inv * a * s;
    let h_s = h * s;
    let mut o = DMatrix::<f64>::zeros(M * N, N);
    let mut block = h_s;
    for k in 0..N {
        o.view_mut((k * M, 0), (M, N)).copy_from(&block);
        block *= a_s;
    }
    if o.iter().any(|v| !v.is_finite()) {
        return Err(FilterError::NonFinite {
            what: "the observability matrix (check the operating point and the model's parameters)",
        });
    }
    // Pad to square-or-taller (it is: M·N ≥ N) and take the full V. The tolerance is
    // nalgebra's own for `svd()` (5 ε); only the sweeps are bounded.
    let svd = o
        .try_svd(false, true, 5.0 * f64::EPSILON, MAX_SVD_ITERATIONS)
        .ok_or(FilterError::NonFinite {
            what: "the observability matrix's SVD (it did not converge)",
        })?;
    let v_t = svd.v_t.ok_or(FilterError::NonFinite {
        what: "the observability matrix's SVD",
    })?;
    let mut pairs: Vec<(f64, usize)> = svd
        .singular_values
        .iter()
        .copied()
        .enumerate()
        .map(|(i, s)| (s, i))
        .collect();
    pairs.sort_by(|x, y| y.0.total_cmp(&x.0));
    let sigma_max = pairs.first().map(|p| p.0).unwrap_or(0.0);
    let rank = pairs.iter().filter(|p| p.0 > tolerance * sigma_max).count();
    let unobservable_directions: Vec<SVector<f64, N>> = pairs[rank..]
        .iter()
        .map(|&(_, i)| SVector::<f64, N>::from_fn(|j, _| v_t[(i, j)]))
        .collect();
    let mut state_observable = [true; N];
    for (i, obs) in state_observable.iter_mut().enumerate() {
        *obs = unobservable_directions.iter().all(|d| d[i].abs() < 1e-6);
    }
    Ok(Observability {
        rank,
        tolerance,
        singular_values: pairs.iter().map(|p| p.0).collect(),
        unobservable_directions,
        state_observable,
    })
}
