//! Vehicle acceleration for the consistent-form models from GNSS velocity alone.

/// One horizontal acceleration component (east, or north for the east-channel models) from GNSS
/// velocity differences, low-passed (first order, time constant
/// `tau_s`): `a ← a + dt/(tau + dt) · ((v_E,k − v_E,k−1)/dt − a)`. Causal, so it lags by
/// about `tau + dt/2`. `process` and the simulator's device share it, so a replay of a
/// consistent-form device reproduces it exactly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AccelFromGnss {
    tau_s: f64,
    previous: Option<(f64, f64)>,
    accel_east_mps2: f64,
}

impl AccelFromGnss {
    /// A filter with time constant `tau_s` (s; 0 = plain differences), starting at zero.
    pub fn new(tau_s: f64) -> Self {
        AccelFromGnss {
            tau_s,
            previous: None,
            accel_east_mps2: 0.0,
        }
    }

    /// Feeds the GNSS velocity component (m/s) at `time_s` (s); returns the estimate, m/s².
    pub fn update(&mut self, time_s: f64, velocity_east_mps: f64) -> f64 {
        if let Some((t0, v0)) = self.previous {
            let dt = time_s - t0;
            if dt > 0.0 {
                let raw = (velocity_east_mps - v0) / dt;
                self.accel_east_mps2 += dt / (self.tau_s + dt) * (raw - self.accel_east_mps2);
            }
        }
        self.previous = Some((time_s, velocity_east_mps));
        self.accel_east_mps2
    }

    /// The current estimate, m/s².
    pub fn current(&self) -> f64 {
        self.accel_east_mps2
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn converges_to_a_constant_acceleration() {
        let mut f = AccelFromGnss::new(1.0);
        let mut a = 0.0;
        for k in 0..200 {
            let t = k as f64 * 0.1;
            a = f.update(t, 3.0 + 0.5 * t);
        }
        // (1 − dt/(τ+dt))^199 ≈ 6e-9 of the initial error remains.
        assert!((a - 0.5).abs() < 1e-7, "{a}");
        assert_eq!(f.current(), a);
    }
}
