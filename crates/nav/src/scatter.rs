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
    /// Each window's random walk, the sample's unit times √s: over the three axes, and per axis.
    windows: Vec<f64>,
    windows_per_axis: Vec<[f64; 3]>,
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
            let dt_s = self.dt_sum_s / n;
            self.windows.push((per_sample_var * dt_s).sqrt());
            self.windows_per_axis
                .push([0, 1, 2].map(|i| (cov[(i, i)] / 2.0 * dt_s).max(0.0).sqrt()));
        }
        (self.sum, self.sum_outer, self.dt_sum_s, self.n) =
            (Vector3::zeros(), Matrix3::zeros(), 0.0, 0);
    }

    /// The median random walk over the windows, the sample's unit times √s (m/s/√s, rad/√s;
    /// None: no window).
    pub fn random_walk(&self) -> Option<f64> {
        median(self.windows.clone())
    }

    /// The median random walk of each axis over the windows (vibration is seldom the same on
    /// every axis: the real car's engine shakes its IMU's pitch axis by 2.6°/s per sample and
    /// its yaw axis by 0.06°/s).
    pub fn random_walk_per_axis(&self) -> Option<[f64; 3]> {
        let axis = |i: usize| median(self.windows_per_axis.iter().map(|w| w[i]).collect());
        Some([axis(0)?, axis(1)?, axis(2)?])
    }
}

/// Median of χ² with one degree of freedom: the median of a squared N(0, σ²) is 0.4549 σ².
const CHI2_1_MEDIAN: f64 = 0.454_936_423_119_572_8;
/// The fewest second differences that give a GNSS velocity noise.
const MIN_SECOND_DIFFERENCES: usize = 20;

/// The GNSS velocity's white noise, measured from the records themselves (issue 17): a
/// receiver's stated velocity sigma is often cautious (the real drive's receiver states
/// 0.041 m/s where its records scatter by 0.021 m/s), and an overstated sigma makes both the
/// innovations and the GNSS course look worse than they are. Three consecutive records at a
/// steady interval give a second difference `v₊ − 2v + v₋` per axis, whose variance is `6 σ²`
/// for white noise; the vehicle's jerk adds `j Δt²`, which the median over the log's first
/// [`SPAN_S`] mostly leaves out (a motion that jerks all the time can only raise it: the
/// measurement is an upper bound).
///
/// A receiver that smooths its velocity has time-correlated noise, whose second differences
/// are far smaller than its error (a first-order smoothing of 1 s at 4 Hz: 0.44 of it), which
/// is why the measurement is reported, not applied. White noise's consecutive second
/// differences correlate by −2/3 ([`VelocityNoiseMeasure::lag1_correlation`]), first-order
/// smoothed noise's by about −1/2, motion raises it (the real drive's: −0.41, the flight's,
/// a velocity made from the autopilot's speed and course: −0.15).
#[derive(Clone, Debug, Default)]
pub struct VelocityScatter {
    start_ns: Option<i64>,
    /// The last two records: (time ns, east m/s, north m/s, stated sigma m/s).
    last: [Option<(i64, f64, f64, f64)>; 2],
    /// The previous second difference (east, north), m/s, while the records stay steady.
    previous: Option<[f64; 2]>,
    /// Squared second differences / 6, m²/s² (east and north).
    squares: Vec<f64>,
    /// Stated variances, m²/s².
    stated: Vec<f64>,
    /// Σ d_k d_(k+1) and Σ d_k² over consecutive second differences, m²/s².
    lag1_sum: f64,
    lag0_sum: f64,
}

/// What [`VelocityScatter`] measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VelocityNoiseMeasure {
    /// The records' white noise from their second differences, m/s.
    pub measured_mps: f64,
    /// The median stated sigma of the same records, m/s.
    pub stated_mps: f64,
    /// The correlation of consecutive second differences: −2/3 for white noise, towards 0
    /// and above for smoothed (time-correlated) noise or motion.
    pub lag1_correlation: f64,
}

impl VelocityScatter {
    /// An empty meter.
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether the span is covered.
    pub fn done(&self) -> bool {
        self.last[1]
            .zip(self.start_ns)
            .is_some_and(|((t, ..), s)| (t - s) as f64 * 1e-9 > SPAN_S)
    }

    /// Adds a record: time ns, east and north velocity m/s, its stated sigma m/s.
    pub fn push(&mut self, time_ns: i64, east_mps: f64, north_mps: f64, sigma_mps: f64) {
        if self.done()
            || ![east_mps, north_mps, sigma_mps]
                .iter()
                .all(|v| v.is_finite())
        {
            return;
        }
        if self.last[1].is_some_and(|b| time_ns <= b.0) {
            // A record out of order or repeated: not one of a triple.
            return;
        }
        self.start_ns.get_or_insert(time_ns);
        let now = (time_ns, east_mps, north_mps, sigma_mps);
        if let [Some(a), Some(b)] = self.last {
            let (dt1, dt2) = ((b.0 - a.0) as f64 * 1e-9, (time_ns - b.0) as f64 * 1e-9);
            // A steady interval: a gap or a changed rate is not a second difference.
            if dt1 > 0.0 && dt2 > 0.0 && dt1.max(dt2) < 2.0 && (dt1 - dt2).abs() <= 0.1 * dt1 {
                let d = [east_mps - 2.0 * b.1 + a.1, north_mps - 2.0 * b.2 + a.2];
                for (k, dk) in d.iter().enumerate() {
                    self.squares.push(dk * dk / 6.0);
                    self.lag0_sum += dk * dk;
                    if let Some(p) = self.previous {
                        self.lag1_sum += dk * p[k];
                    }
                }
                self.previous = Some(d);
                self.stated.push(b.3 * b.3);
            } else {
                self.previous = None;
            }
        }
        self.last = [self.last[1], Some(now)];
    }

    /// The measurement; None with too few records at a steady interval.
    pub fn noise(&self) -> Option<VelocityNoiseMeasure> {
        if self.stated.len() < MIN_SECOND_DIFFERENCES || self.lag0_sum <= 0.0 {
            return None;
        }
        Some(VelocityNoiseMeasure {
            measured_mps: (median(self.squares.clone())? / CHI2_1_MEDIAN).sqrt(),
            stated_mps: median(self.stated.clone())?.sqrt(),
            lag1_correlation: self.lag1_sum / self.lag0_sum,
        })
    }
}

/// The median (the upper one of an even count) of `v`; None when empty.
fn median(mut v: Vec<f64>) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    (!v.is_empty()).then(|| v[v.len() / 2])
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
        for axis in m.random_walk_per_axis().unwrap() {
            assert!((axis / expected - 1.0).abs() < 0.05, "{axis} vs {expected}");
        }
        assert!(m.done());
    }

    #[test]
    fn gnss_velocity_noise_is_its_white_noise_under_smooth_motion() {
        // 4 Hz records: σ = 0.02 m/s white noise on a vehicle accelerating and turning
        // smoothly (1 m/s² at 0.02 Hz), stated as 0.05 m/s.
        let mut m = VelocityScatter::new();
        let mut state = 7u64;
        let mut gauss = || {
            // Sum of 12 uniforms − 6: unit variance, near enough to normal for a median.
            (0..12)
                .map(|_| {
                    state = state
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    (state >> 11) as f64 / (1u64 << 53) as f64
                })
                .sum::<f64>()
                - 6.0
        };
        for k in 0..2500 {
            let t = k as f64 * 0.25;
            let w = 0.02 * std::f64::consts::TAU;
            let (e, n) = (10.0 + (t * w).sin() / w, 5.0 - (t * w).cos() / w);
            m.push(
                (t * 1e9) as i64,
                e + 0.02 * gauss(),
                n + 0.02 * gauss(),
                0.05,
            );
            if k == 10 {
                // A repeated record is left out instead of making a bad difference.
                m.push((t * 1e9) as i64, 99.0, 99.0, 0.05);
            }
        }
        let n = m.noise().unwrap();
        assert!((n.measured_mps / 0.02 - 1.0).abs() < 0.06, "{n:?}");
        assert_eq!(n.stated_mps, 0.05);
        assert!((n.lag1_correlation + 2.0 / 3.0).abs() < 0.05, "{n:?}");
        assert!(m.done());
        // The same noise smoothed (a first-order low-pass, 1 s at 4 Hz): small second
        // differences, but no longer white.
        let mut smoothed = VelocityScatter::new();
        let (mut e, mut n) = (0.0, 0.0);
        for k in 0..2500 {
            e += 0.25 * (0.1 * gauss() - e);
            n += 0.25 * (0.1 * gauss() - n);
            smoothed.push(k * 250_000_000, e, n, 0.3);
        }
        // x ← 0.75 x + 0.025 w: σ = 0.025 / √(1 − 0.75²) = 0.0378 m/s.
        let s = smoothed.noise().unwrap();
        assert!(s.measured_mps < 0.5 * 0.0378, "{s:?}");
        assert!((s.lag1_correlation + 0.5).abs() < 0.05, "{s:?}");
        // Too few records: nothing measured.
        let mut few = VelocityScatter::new();
        for k in 0..10 {
            few.push(k * 250_000_000, 1.0, 1.0, 0.05);
        }
        assert_eq!(few.noise(), None);
    }
}
