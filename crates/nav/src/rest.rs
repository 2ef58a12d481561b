//! Rest from the IMU (issue 13): the vehicle is at rest only while its gyros and
//! accelerometers are quiet, not merely while GNSS reports no speed — a multirotor hovering and
//! yawing in place has zero GNSS speed, and an average taken then would read its yaw rate as
//! gyro bias and its tilt from thrust and vibration as level.
//!
//! Quiet means: over the trailing window of `window_s`, the scatter (standard deviation, per
//! axis, combined as the norm over the three axes) of the body rates is below
//! `gyro_std_max_radps` and that of the specific force below `accel_std_max_mps2`.

use std::collections::VecDeque;

use dgkf_core::units::{ns_to_s, DEG};
use nalgebra::Vector3;

/// The rest thresholds (`[imu] rest_*`), SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RestSettings {
    /// Length of the trailing window, s.
    pub window_s: f64,
    /// Largest scatter of the body rates (norm of the per-axis standard deviations), rad/s.
    pub gyro_std_max_radps: f64,
    /// Largest scatter of the specific force (norm of the per-axis standard deviations), m/s².
    pub accel_std_max_mps2: f64,
    /// Largest change of the window's mean body rate (norm) from its value when the rest
    /// began, rad/s: a bias is constant, a slow turn or a rotor spinning up is not.
    pub rate_change_max_radps: f64,
}

impl Default for RestSettings {
    /// A car with its engine running stays below 3°/s and 0.3 m/s² (1 s windows of the real
    /// drive while stopped, 95th percentile 2.8°/s and 0.28 m/s²); a multirotor in hover scatters
    /// 4–10°/s and 1.2–1.7 m/s² (the real flight). The thresholds sit between the two.
    fn default() -> Self {
        RestSettings {
            window_s: 1.0,
            gyro_std_max_radps: 4.0 * DEG,
            accel_std_max_mps2: 0.5,
            rate_change_max_radps: 0.2 * DEG,
        }
    }
}

/// The trailing window's samples and running sums.
#[derive(Clone, Debug)]
pub struct RestDetector {
    settings: RestSettings,
    window: VecDeque<(i64, Vector3<f64>, Vector3<f64>)>,
    /// Sums of the rates and specific forces relative to the window's reference sample (for
    /// numerical conditioning), and of their squares.
    sum: [Vector3<f64>; 2],
    sum_sq: [Vector3<f64>; 2],
    reference: [Vector3<f64>; 2],
    /// The sum of the rates (relative to the reference) of the window's first `first_len`
    /// samples: its first half, kept as the window slides (O(1) per sample).
    first_sum: Vector3<f64>,
    first_len: usize,
    /// The window spans `window_s` (it has dropped a sample).
    full: bool,
    /// The mean rate of the first quiet window of the current rest (None: not at rest).
    rest_rate: Option<Vector3<f64>>,
}

impl RestDetector {
    /// A detector with `settings`.
    pub fn new(settings: RestSettings) -> Self {
        RestDetector {
            settings,
            window: VecDeque::new(),
            sum: [Vector3::zeros(); 2],
            sum_sq: [Vector3::zeros(); 2],
            reference: [Vector3::zeros(); 2],
            first_sum: Vector3::zeros(),
            first_len: 0,
            full: false,
            rest_rate: None,
        }
    }

    /// Moves the first half's boundary to half the window's samples.
    fn split_halves(&mut self) {
        let half = self.window.len() / 2;
        while self.first_len < half {
            self.first_sum += self.window[self.first_len].1 - self.reference[0];
            self.first_len += 1;
        }
        while self.first_len > half {
            self.first_len -= 1;
            self.first_sum -= self.window[self.first_len].1 - self.reference[0];
        }
    }

    fn add(&mut self, w: &Vector3<f64>, f: &Vector3<f64>, sign: f64) {
        for (k, v) in [w, f].into_iter().enumerate() {
            let d = v - self.reference[k];
            self.sum[k] += d * sign;
            self.sum_sq[k] += d.component_mul(&d) * sign;
        }
    }

    /// Adds a sample (time ns, body rate rad/s, specific force m/s²); returns whether the
    /// trailing window is quiet (always false until the window is full).
    pub fn push(&mut self, time_ns: i64, w: Vector3<f64>, f: Vector3<f64>) -> bool {
        // A step back in time or a gap longer than the window starts a new window.
        let restart = self
            .window
            .back()
            .is_some_and(|&(t, _, _)| time_ns < t || ns_to_s(time_ns - t) > self.settings.window_s);
        if restart || self.window.is_empty() {
            self.window.clear();
            self.sum = [Vector3::zeros(); 2];
            self.sum_sq = [Vector3::zeros(); 2];
            self.reference = [w, f];
            self.first_sum = Vector3::zeros();
            self.first_len = 0;
            self.full = false;
        }
        self.window.push_back((time_ns, w, f));
        self.add(&w, &f, 1.0);
        while let Some(&(t0, w0, f0)) = self.window.front() {
            if ns_to_s(time_ns - t0) <= self.settings.window_s {
                break;
            }
            self.full = true;
            self.window.pop_front();
            self.add(&w0, &f0, -1.0);
            if self.first_len > 0 {
                self.first_len -= 1;
                self.first_sum -= w0 - self.reference[0];
            }
        }
        self.split_halves();
        let calm = self.full
            && self.scatter().is_some_and(|(g, a)| {
                g <= self.settings.gyro_std_max_radps && a <= self.settings.accel_std_max_mps2
            });
        let rate = self.mean().map_or_else(Vector3::zeros, |(w, _)| w);
        let max_change = self.settings.rate_change_max_radps;
        // The mean rate must hold still within the window (its two halves agree) and since
        // the rest began.
        // The halves' means differ by their noise too: σ √(4/n) for n samples.
        let noise = self.scatter().map_or(0.0, |(g, _)| {
            3.0 * g * (4.0 / self.window.len().max(1) as f64).sqrt()
        });
        let quiet = calm
            && self.halves_agree(max_change + noise)
            && self
                .rest_rate
                .is_none_or(|r| (rate - r).norm() <= max_change);
        self.rest_rate = if quiet {
            self.rest_rate.or(Some(rate))
        } else {
            None
        };
        quiet
    }

    /// Do the mean rates of the window's two halves differ by less than `max_radps`?
    fn halves_agree(&self, max_radps: f64) -> bool {
        let (h, n) = (self.first_len, self.window.len());
        if h == 0 || h >= n {
            return false;
        }
        // Both means relative to the reference sample: their difference is the halves'.
        let first = self.first_sum / h as f64;
        let second = (self.sum[0] - self.first_sum) / (n - h) as f64;
        (first - second).norm() <= max_radps
    }

    /// Does the window span its whole length?
    pub fn full(&self) -> bool {
        self.full
    }

    /// The window's means: (rates rad/s, specific force m/s²).
    pub fn mean(&self) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let n = self.window.len() as f64;
        (n > 0.0).then(|| {
            (
                self.reference[0] + self.sum[0] / n,
                self.reference[1] + self.sum[1] / n,
            )
        })
    }

    /// The window's scatter: (rates rad/s, specific force m/s²), norms of the per-axis
    /// standard deviations.
    pub fn scatter(&self) -> Option<(f64, f64)> {
        let n = self.window.len() as f64;
        if n < 2.0 {
            return None;
        }
        let std = |k: usize| {
            let mean = self.sum[k] / n;
            (self.sum_sq[k] / n - mean.component_mul(&mean))
                .map(|v| v.max(0.0))
                .sum()
                .sqrt()
        };
        Some((std(0), std(1)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn feed(
        d: &mut RestDetector,
        t0_s: f64,
        seconds: f64,
        sample: impl Fn(f64) -> [f64; 6],
    ) -> bool {
        let mut quiet = false;
        let n = (seconds * 100.0) as usize;
        for k in 0..n {
            let t = t0_s + k as f64 * 0.01;
            let s = sample(t);
            quiet = d.push(
                (t * 1e9) as i64,
                Vector3::new(s[0], s[1], s[2]),
                Vector3::new(s[3], s[4], s[5]),
            );
        }
        quiet
    }

    #[test]
    fn still_is_quiet_and_vibration_or_turning_is_not() {
        let mut d = RestDetector::new(RestSettings::default());
        // A bias of 1°/s and gravity, with small noise: quiet.
        let still = |t: f64| {
            [
                0.0,
                0.0,
                DEG + 1e-3 * (t * 91.0).sin(),
                0.01 * (t * 57.0).sin(),
                0.0,
                9.8,
            ]
        };
        assert!(feed(&mut d, 0.0, 2.0, still));
        // Hover: 1.5 m/s² of vibration on the specific force.
        let hover = |t: f64| [0.0, 0.0, 0.0, 1.5 * (t * 150.0).sin(), 0.0, 9.8];
        assert!(!feed(&mut d, 2.0, 2.0, hover));
        // Yawing in place at a changing rate.
        let yaw = |t: f64| [0.0, 0.0, 30.0 * DEG * (t * 2.0).sin(), 0.0, 0.0, 9.8];
        assert!(!feed(&mut d, 4.0, 2.0, yaw));
        // Quiet again once a whole window is still.
        assert!(feed(&mut d, 6.0, 1.5, still));
        // A rotor spinning up: small scatter, but the mean rate moves away from the rest's.
        let spin_up = |t: f64| [0.0, 0.0, DEG + 2.0 * DEG * (t - 7.5), 0.0, 0.0, 9.8];
        assert!(!feed(&mut d, 7.5, 1.0, spin_up));
    }

    /// The first half's running sum is the direct sum over the window's first half, as the
    /// window fills, slides, restarts after a gap and a step back.
    #[test]
    fn the_halves_sum_runs_with_the_window() {
        let mut d = RestDetector::new(RestSettings {
            window_s: 0.37,
            ..RestSettings::default()
        });
        let mut t_ns = 0i64;
        for k in 0..3000 {
            t_ns += match k {
                1200 => 2_000_000_000,
                2000 => -50_000_000,
                _ => 7_000_000 + (k % 5) * 1_000_000,
            };
            let x = k as f64 * 0.01;
            d.push(
                t_ns,
                Vector3::new(x.sin(), (3.0 * x).cos(), 0.1 * x),
                Vector3::new(0.0, 0.0, 9.8),
            );
            let half = d.window.len() / 2;
            assert_eq!(d.first_len, half);
            let direct: Vector3<f64> = d
                .window
                .iter()
                .take(half)
                .map(|s| s.1 - d.reference[0])
                .sum();
            assert!((direct - d.first_sum).norm() < 1e-9, "at sample {k}");
        }
    }

    #[test]
    fn not_quiet_before_the_window_is_full_or_after_a_gap() {
        let mut d = RestDetector::new(RestSettings::default());
        let still = |_: f64| [0.0, 0.0, 0.0, 0.0, 0.0, 9.8];
        assert!(!feed(&mut d, 0.0, 0.9, still));
        assert!(feed(&mut d, 0.9, 0.5, still));
        assert!(!feed(&mut d, 5.0, 0.5, still));
    }
}
