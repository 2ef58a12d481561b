//! Fixed-interval Rauch–Tung–Striebel smoother with bounded memory.
//!
//! The forward pass pushes one record per epoch onto a [`Tape`] (a LIFO store); the
//! backward pass pops them in reverse. A record holds what the backward recursion needs and
//! nothing more:
//!
//! ```text
//! C_k   = P⁺_k Phi_(k+1)ᵀ (P⁻_(k+1))⁻¹          (by Cholesky solve, in the backward pass)
//! x^s_k = x⁺_k + C_k (x^s_(k+1) - x⁻_(k+1))
//! P^s_k = P⁺_k + C_k (P^s_(k+1) - P⁻_(k+1)) C_kᵀ
//! ```
//!
//! so a record is `t, x⁺, P⁺ (upper triangle), Phi_(k+1), x⁻_(k+1), P⁻_(k+1) (upper triangle)`
//! plus `A`
//! caller numbers carried along (e.g. the raw heading): `2 + 2N + N(N+1) + N² + A` f64. The
//! smoother holds only the pending epoch; memory is whatever the tape keeps resident. With a
//! file-backed tape (the `dgkf` binary spills to a temporary file in blocks) a day-long log
//! smooths in constant RAM; [`MemoryTape`] keeps everything in a `Vec` (tests, short logs).

use nalgebra::{SMatrix, SVector};

use crate::kalman::{cholesky_solve_t, symmetrize, Estimate};
use crate::{FilterError, Result};

/// The error a tape's storage reports.
pub type TapeError = Box<dyn std::error::Error + Send + Sync>;

/// A LIFO store of fixed-length `f64` records.
pub trait Tape {
    /// Appends one record.
    fn push(&mut self, record: &[f64]) -> std::result::Result<(), TapeError>;
    /// Removes the most recent record into `record`; `Ok(false)` when the tape is empty.
    fn pop(&mut self, record: &mut [f64]) -> std::result::Result<bool, TapeError>;
}

/// A tape that keeps its records in memory.
#[derive(Debug, Default)]
pub struct MemoryTape {
    data: Vec<f64>,
}

impl Tape for MemoryTape {
    fn push(&mut self, record: &[f64]) -> std::result::Result<(), TapeError> {
        self.data.extend_from_slice(record);
        Ok(())
    }
    fn pop(&mut self, record: &mut [f64]) -> std::result::Result<bool, TapeError> {
        let n = record.len();
        if self.data.len() < n {
            return Ok(false);
        }
        let start = self.data.len() - n;
        record.copy_from_slice(&self.data[start..]);
        self.data.truncate(start);
        Ok(true)
    }
}

/// Number of `f64` in one tape record for state size `N` and `A` caller numbers.
pub const fn record_len(n: usize, a: usize) -> usize {
    2 + 2 * n + n * (n + 1) + n * n + a
}

/// One smoothed epoch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Smoothed<const N: usize, const A: usize> {
    /// Epoch time, ns (as given to [`RtsSmoother::push`]).
    pub time_ns: i64,
    /// Smoothed estimate `x^s`, `P^s`.
    pub estimate: Estimate<N>,
    /// The caller's numbers pushed with this epoch.
    pub aux: [f64; A],
}

/// The forward half of the smoother: collects epochs.
pub struct RtsSmoother<T: Tape, const N: usize, const A: usize> {
    tape: T,
    pending: Option<(i64, Estimate<N>, [f64; A])>,
    record: Vec<f64>,
    epochs: usize,
}

impl<T: Tape, const N: usize, const A: usize> RtsSmoother<T, N, A> {
    /// A smoother writing to `tape` (which should be empty).
    pub fn new(tape: T) -> Self {
        RtsSmoother {
            tape,
            pending: None,
            record: vec![0.0; record_len(N, A)],
            epochs: 0,
        }
    }

    /// Number of epochs pushed so far.
    pub fn epochs(&self) -> usize {
        self.epochs
    }

    /// Records epoch k: its posterior, and — unless it starts a new segment — the transition
    /// from the previous epoch (`phi` and the prior it produced).
    pub fn push(
        &mut self,
        time_ns: i64,
        transition: Option<(&SMatrix<f64, N, N>, &Estimate<N>)>,
        posterior: &Estimate<N>,
        aux: [f64; A],
    ) -> Result<()> {
        // The gain is left to the backward pass, which has time to spare while the output
        // is written; the forward pass only stores what it needs.
        if let Some((t_prev, post_prev, aux_prev)) = self.pending.take() {
            self.write(t_prev, &post_prev, transition, &aux_prev)?;
        }
        self.pending = Some((time_ns, *posterior, aux));
        self.epochs += 1;
        Ok(())
    }

    fn write(
        &mut self,
        time_ns: i64,
        post: &Estimate<N>,
        link: Option<(&SMatrix<f64, N, N>, &Estimate<N>)>,
        aux: &[f64; A],
    ) -> Result<()> {
        let r = &mut self.record;
        // The time travels bit-exact (an i64 in an f64's bits).
        r[0] = f64::from_bits(time_ns as u64);
        let mut i = 1;
        i = put_slice(r, i, post.x.as_slice());
        i = put_upper(r, i, &post.p);
        r[i] = if link.is_some() { 1.0 } else { 0.0 };
        i += 1;
        match link {
            Some((phi, prior)) => {
                i = put_slice(r, i, phi.as_slice());
                i = put_slice(r, i, prior.x.as_slice());
                i = put_upper(r, i, &prior.p);
            }
            None => {
                let n = N * N + N + N * (N + 1) / 2;
                r[i..i + n].fill(0.0);
                i += n;
            }
        }
        put_slice(r, i, aux);
        self.tape.push(&self.record).map_err(FilterError::Tape)
    }

    /// Ends the forward pass; the returned iterator yields smoothed epochs last to first.
    pub fn finish(mut self) -> Result<Backward<T, N, A>> {
        if let Some((t, post, aux)) = self.pending.take() {
            self.write(t, &post, None, &aux)?;
        }
        Ok(Backward {
            tape: self.tape,
            record: self.record,
            next: None,
            remaining: self.epochs,
        })
    }
}

/// The backward pass: yields smoothed epochs from the last to the first.
pub struct Backward<T: Tape, const N: usize, const A: usize> {
    tape: T,
    record: Vec<f64>,
    /// Smoothed estimate of epoch k+1 and its link record (`Phi_(k+1)` etc. live in record k).
    next: Option<Estimate<N>>,
    remaining: usize,
}

impl<T: Tape, const N: usize, const A: usize> Backward<T, N, A> {
    /// Number of epochs not yet yielded.
    pub fn remaining(&self) -> usize {
        self.remaining
    }
}

impl<T: Tape, const N: usize, const A: usize> Iterator for Backward<T, N, A> {
    type Item = Result<Smoothed<N, A>>;

    fn next(&mut self) -> Option<Self::Item> {
        match self.tape.pop(&mut self.record) {
            Err(e) => return Some(Err(FilterError::Tape(e))),
            Ok(false) => return None,
            Ok(true) => {}
        }
        self.remaining = self.remaining.saturating_sub(1);
        let r = &self.record;
        let time_ns = r[0].to_bits() as i64;
        let mut i = 1;
        let x = SVector::<f64, N>::from_column_slice(&r[i..i + N]);
        i += N;
        let p = read_upper::<N>(r, &mut i);
        let linked = r[i] != 0.0;
        i += 1;
        let phi = SMatrix::<f64, N, N>::from_column_slice(&r[i..i + N * N]);
        i += N * N;
        let x_prior = SVector::<f64, N>::from_column_slice(&r[i..i + N]);
        i += N;
        let p_prior = read_upper::<N>(r, &mut i);
        let mut aux = [0.0; A];
        aux.copy_from_slice(&r[i..i + A]);
        let post = Estimate { x, p };
        let estimate = match (linked, self.next) {
            (true, Some(s)) => {
                // C_kᵀ = (P⁻_(k+1))⁻¹ Phi P⁺_k  ⇔  P⁻_(k+1) C_kᵀ = Phi P⁺_k
                let Some(chol) = p_prior.cholesky() else {
                    return Some(Err(FilterError::NotPositiveDefinite {
                        what: "predicted covariance P⁻ in the smoother gain",
                    }));
                };
                let c = cholesky_solve_t(chol.l_dirty(), &(phi * post.p).transpose());
                Estimate {
                    // x^s_k = x⁺_k + C_k (x^s_(k+1) - x⁻_(k+1))
                    x: post.x + c * (s.x - x_prior),
                    // P^s_k = P⁺_k + C_k (P^s_(k+1) - P⁻_(k+1)) C_kᵀ
                    p: symmetrize(&(post.p + c * (s.p - p_prior) * c.transpose())),
                }
            }
            _ => post,
        };
        self.next = Some(estimate);
        Some(Ok(Smoothed {
            time_ns,
            estimate,
            aux,
        }))
    }
}

/// Copies `v` into `r` at `i`; returns the next offset.
fn put_slice(r: &mut [f64], i: usize, v: &[f64]) -> usize {
    r[i..i + v.len()].copy_from_slice(v);
    i + v.len()
}

/// Writes the upper triangle of `p` column by column into `r` at `i`; returns the next offset.
fn put_upper<const N: usize>(r: &mut [f64], mut i: usize, p: &SMatrix<f64, N, N>) -> usize {
    for col in 0..N {
        i = put_slice(r, i, &p.column(col).as_slice()[..=col]);
    }
    i
}

/// Reads an upper triangle written by [`put_upper`] at `*i` into a symmetric matrix.
fn read_upper<const N: usize>(r: &[f64], i: &mut usize) -> SMatrix<f64, N, N> {
    let mut p = SMatrix::<f64, N, N>::zeros();
    for col in 0..N {
        let v = &r[*i..*i + col + 1];
        *i += col + 1;
        for (row, &x) in v.iter().enumerate() {
            p[(row, col)] = x;
            p[(col, row)] = x;
        }
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::disc::discretize;
    use nalgebra::{DMatrix, DVector};

    /// RTS on a linear-Gaussian problem equals the batch least-squares (MAP) solution
    /// over all states, with its covariance equal to the inverse information matrix.
    #[test]
    fn rts_equals_batch_least_squares() {
        const N: usize = 2;
        let a = SMatrix::<f64, N, N>::new(0.0, 1.0, 0.0, -0.1);
        let w = SMatrix::<f64, N, N>::new(0.0, 0.0, 0.0, 0.5);
        let d = discretize(&a, &w, 0.5).unwrap();
        let h = SMatrix::<f64, 1, N>::new(1.0, 0.0);
        let r = SMatrix::<f64, 1, 1>::new(0.3);
        let p0 = SMatrix::<f64, N, N>::new(2.0, 0.0, 0.0, 1.0);
        let u = SVector::<f64, N>::new(0.05, 0.0);
        let ys = [0.3, 0.1, -0.4, 0.2, 0.9, 1.1, 0.7, 1.5];
        let k = ys.len();

        let mut est = Estimate::new(p0);
        let mut sm = RtsSmoother::<_, N, 1>::new(MemoryTape::default());
        for (i, &y) in ys.iter().enumerate() {
            let prior = if i > 0 {
                est.predict(&d.phi, &d.qd, &u);
                Some(est)
            } else {
                None
            };
            est.update(&SVector::<f64, 1>::new(y), &h, &r, None)
                .unwrap();
            sm.push(i as i64, prior.as_ref().map(|p| (&d.phi, p)), &est, [y])
                .unwrap();
        }
        let mut smoothed: Vec<_> = sm.finish().unwrap().map(|s| s.unwrap()).collect();
        smoothed.reverse();

        // Batch: minimise |x0|²_P0⁻¹ + Σ|x_i - Phi x_(i-1) - u|²_Qd⁻¹ + Σ|y_i - H x_i|²_R⁻¹.
        let n = N * k;
        let mut info = DMatrix::<f64>::zeros(n, n);
        let mut rhs = DVector::<f64>::zeros(n);
        let add = |info: &mut DMatrix<f64>,
                   rhs: &mut DVector<f64>,
                   jac: &DMatrix<f64>,
                   wgt: &DMatrix<f64>,
                   res0: &DVector<f64>| {
            // residual = jac * X - res0
            *info += jac.transpose() * wgt * jac;
            *rhs += jac.transpose() * wgt * res0;
        };
        let p0i = DMatrix::from_fn(N, N, |i, j| p0[(i, j)])
            .try_inverse()
            .unwrap();
        let qdi = DMatrix::from_fn(N, N, |i, j| d.qd[(i, j)])
            .try_inverse()
            .unwrap();
        let ri = DMatrix::from_element(1, 1, 1.0 / r[0]);
        let mut j0 = DMatrix::zeros(N, n);
        j0.view_mut((0, 0), (N, N)).fill_with_identity();
        add(&mut info, &mut rhs, &j0, &p0i, &DVector::zeros(N));
        for i in 1..k {
            let mut j = DMatrix::zeros(N, n);
            j.view_mut((0, N * i), (N, N)).fill_with_identity();
            for rr in 0..N {
                for cc in 0..N {
                    j[(rr, N * (i - 1) + cc)] = -d.phi[(rr, cc)];
                }
            }
            add(
                &mut info,
                &mut rhs,
                &j,
                &qdi,
                &DVector::from_column_slice(u.as_slice()),
            );
        }
        for (i, &y) in ys.iter().enumerate() {
            let mut j = DMatrix::zeros(1, n);
            j[(0, N * i)] = 1.0;
            add(&mut info, &mut rhs, &j, &ri, &DVector::from_element(1, y));
        }
        let cov = info.clone().try_inverse().unwrap();
        let xb = &cov * rhs;
        for (i, s) in smoothed.iter().enumerate() {
            assert_eq!(s.aux[0], ys[i]);
            for rr in 0..N {
                assert!(
                    (s.estimate.x[rr] - xb[N * i + rr]).abs() < 1e-10,
                    "epoch {i}"
                );
                for cc in 0..N {
                    let b = cov[(N * i + rr, N * i + cc)];
                    assert!((s.estimate.p[(rr, cc)] - b).abs() < 1e-10);
                }
            }
        }
    }

    #[test]
    fn memory_tape_is_lifo() {
        let mut t = MemoryTape::default();
        t.push(&[1.0, 2.0]).unwrap();
        t.push(&[3.0, 4.0]).unwrap();
        let mut r = [0.0; 2];
        assert!(t.pop(&mut r).unwrap());
        assert_eq!(r, [3.0, 4.0]);
        assert!(t.pop(&mut r).unwrap());
        assert_eq!(r, [1.0, 2.0]);
        assert!(!t.pop(&mut r).unwrap());
    }
}
