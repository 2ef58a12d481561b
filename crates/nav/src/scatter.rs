//! The accelerometers' velocity random walk and the gyros' angle random walk, measured from the
//! log (issue 13): on a vehicle with motors or an engine the specific force and the body rates
//! scatter from sample to sample by far more than the sensors' noise — vibration (aliased by a
//! slow sampling: the simulated fixed-wing's 0.4°/s at 47.3 Hz, read at 10 Hz, is 7.6°/√h),
//! which the mechanisation integrates into velocity and attitude as random walks. Its size is
//! read from the samples themselves: over each window of [`WINDOW_S`], the
//! sample-to-sample differences' covariance `D` gives the per-sample variance `tr(D) / 2 / 3`
//! (a difference holds two samples' noise; the mean over the three axes, whatever the
//! mounting), times the sample interval: a velocity random walk, m²/s³. The log's value is the
//! median over its first [`SPAN_S`] (real motion changes slowly from sample to sample and
//! hardly counts; a rest lowers the median only as far as its share of the log).
//!
//! On the real flight it is 3.6 m/s/√h, on the real drive 2.3 m/s/√h, on the simulated drive
//! 0.3 m/s/√h (where the configured floor, 1.2 m/s/√h, stays).

use nalgebra::{Matrix3, Vector3};

/// Window length, s.
pub const WINDOW_S: f64 = 1.0;
/// Windows from the log's first this many seconds of IMU samples count, s.
pub const SPAN_S: f64 = 600.0;

/// Collects the windows of one three-axis sensor.
#[derive(Clone, Debug, Default)]
pub struct Scatter {
    start_ns: Option<i64>,
    window_start_ns: Option<i64>,
    previous: Option<(i64, Vector3<f64>)>,
    sum: Vector3<f64>,
    sum_outer: Matrix3<f64>,
    dt_sum_s: f64,
    n: usize,
    /// Each window's random walk, the sample's unit times √s.
    windows: Vec<f64>,
}

impl Scatter {
    /// An empty meter.
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether the span is covered (later samples are not needed).
    pub fn done(&self) -> bool {
        self.previous
            .zip(self.start_ns)
            .is_some_and(|((t, _), s)| (t - s) as f64 * 1e-9 > SPAN_S)
    }

    /// Adds a sample: time ns, specific force m/s² or body rate rad/s (any frame fixed to the
    /// IMU).
    pub fn push(&mut self, time_ns: i64, f: Vector3<f64>) {
        if self.done() || !f.iter().all(|v| v.is_finite()) {
            return;
        }
        self.start_ns.get_or_insert(time_ns);
        let window_start = *self.window_start_ns.get_or_insert(time_ns);
        if let Some((t, f_p)) = self.previous {
            let dt_s = (time_ns - t) as f64 * 1e-9;
            // Gaps and steps back end the window without counting.
            if dt_s > 0.0 && dt_s < 0.5 {
                let d = f - f_p;
                self.sum += d;
                self.sum_outer += d * d.transpose();
                self.dt_sum_s += dt_s;
                self.n += 1;
            }
        }
        self.previous = Some((time_ns, f));
        if (time_ns - window_start) as f64 * 1e-9 >= WINDOW_S {
            self.close_window();
            self.window_start_ns = Some(time_ns);
        }
    }

    fn close_window(&mut self) {
        if self.n >= 5 {
            let n = self.n as f64;
            let mean = self.sum / n;
            let cov = (self.sum_outer - mean * mean.transpose() * n) / (n - 1.0);
            let per_sample_var = (cov.trace() / 2.0 / 3.0).max(0.0);
            self.windows
                .push((per_sample_var * self.dt_sum_s / n).sqrt());
        }
        (self.sum, self.sum_outer, self.dt_sum_s, self.n) =
            (Vector3::zeros(), Matrix3::zeros(), 0.0, 0);
    }

    /// The median random walk over the windows, the sample's unit times √s (m/s/√s, rad/√s;
    /// None: no window).
    pub fn random_walk(&self) -> Option<f64> {
        let mut w = self.windows.clone();
        w.sort_by(f64::total_cmp);
        (!w.is_empty()).then(|| w[w.len() / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn white_noise_gives_its_random_walk_and_slow_motion_does_not_count() {
        // A deterministic stand-in for white noise: a sequence with the sample-to-sample
        // independence of an LCG, scaled to σ = 0.5 m/s² per sample, at 100 Hz; plus a slow
        // manoeuvre of 2 m/s² at 0.2 Hz.
        let mut m = Scatter::new();
        let mut state = 12345u64;
        let mut uniform = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let sigma = 0.5;
        for k in 0..61_000 {
            let t = k as f64 * 0.01;
            let slow = 2.0 * (t * 0.2 * std::f64::consts::TAU).sin();
            // Uniform on [−½, ½] has σ = 1/√12.
            let n = Vector3::new(uniform(), uniform(), uniform()) * sigma * 12f64.sqrt();
            m.push((t * 1e9) as i64, n + Vector3::new(slow, 0.0, 9.8));
        }
        let vrw = m.random_walk().unwrap();
        let expected = sigma * 0.01f64.sqrt();
        assert!((vrw / expected - 1.0).abs() < 0.05, "{vrw} vs {expected}");
        assert!(m.done());
    }
}
