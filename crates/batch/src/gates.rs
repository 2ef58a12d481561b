//! Gates: pass/fail thresholds on each log's report, each failure one line naming the value
//! and the threshold.

use serde_json::Value;

/// Pass/fail thresholds on each log's report (unset: not checked).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Gates {
    /// Fail a log whose final heading sigma (the report's `final.gamma_sigma_arcmin`) exceeds
    /// this, deg.
    pub max_heading_sigma_deg: Option<f64>,
    /// Fail a log with more than this share of its GNSS updates rejected by the gate.
    pub max_rejected_fraction: Option<f64>,
    /// Fail a log with less than this share of its epochs measured by GNSS (not coasted).
    pub min_measured_fraction: Option<f64>,
    /// Fail a log with `/truth` whose heading RMS error (smoothed, else forward) exceeds
    /// this, arcmin.
    pub max_truth_rms_arcmin: Option<f64>,
}

impl Gates {
    /// Each threshold is a finite number of its range; the error names the flag.
    pub fn check(&self) -> Result<(), String> {
        let fraction = |name: &str, v: Option<f64>| match v {
            Some(v) if !(0.0..=1.0).contains(&v) => {
                Err(format!("--{name} must be within 0..1, got {v}"))
            }
            _ => Ok(()),
        };
        let positive = |name: &str, v: Option<f64>| match v {
            Some(v) if !(v.is_finite() && v >= 0.0) => {
                Err(format!("--{name} must be a number >= 0, got {v}"))
            }
            _ => Ok(()),
        };
        fraction("max-rejected-fraction", self.max_rejected_fraction)?;
        fraction("min-measured-fraction", self.min_measured_fraction)?;
        positive("max-heading-sigma-deg", self.max_heading_sigma_deg)?;
        positive("max-truth-rms-arcmin", self.max_truth_rms_arcmin)
    }

    /// The gates `report` fails, each as one line naming the value and the threshold.
    pub fn failed(&self, report: &Value) -> Vec<String> {
        let num = |v: &Value| v.as_f64();
        let mut failed = Vec::new();
        // A value the report lacks (or a non-finite one, written as null) fails its gate.
        let missing = |gate: &str, what: &str| format!("{gate}: the report has no {what}");
        if let Some(max) = self.max_heading_sigma_deg {
            match num(&report["final"]["gamma_sigma_arcmin"]) {
                Some(sigma) if sigma / 60.0 <= max => {}
                Some(sigma) => failed.push(format!(
                    "max-heading-sigma-deg: final heading sigma {:.3}° > {max}°",
                    sigma / 60.0
                )),
                None => failed.push(missing("max-heading-sigma-deg", "final heading sigma")),
            }
        }
        let gnss = &report["gnss"];
        let (measured, rejected) = (num(&gnss["epochs"]), num(&gnss["rejected"]));
        if self.max_rejected_fraction.is_some() && (measured.is_none() || rejected.is_none()) {
            failed.push(missing("max-rejected-fraction", "GNSS update counts"));
        }
        if self.min_measured_fraction.is_some()
            && (measured.is_none() || num(&report["epochs"]).is_none())
        {
            failed.push(missing("min-measured-fraction", "epoch counts"));
        }
        if let (Some(max), Some(m), Some(r)) = (self.max_rejected_fraction, measured, rejected) {
            // `gnss.epochs` counts every GNSS update, the rejected ones among them.
            let share = if m > 0.0 { r / m } else { 0.0 };
            if share > max {
                failed.push(format!(
                    "max-rejected-fraction: {share:.4} of the GNSS updates rejected > {max}"
                ));
            }
        }
        if let (Some(min), Some(m), Some(all)) =
            (self.min_measured_fraction, measured, num(&report["epochs"]))
        {
            let share = if all > 0.0 { m / all } else { 0.0 };
            if share < min {
                failed.push(format!(
                    "min-measured-fraction: {share:.4} of the epochs measured < {min}"
                ));
            }
        }
        if let Some(max) = self.max_truth_rms_arcmin {
            let truth = &report["truth"];
            let rms = num(&truth["smoothed"]["rms_arcmin"])
                .or_else(|| num(&truth["forward"]["rms_arcmin"]));
            match rms {
                Some(rms) if rms > max => failed.push(format!(
                    "max-truth-rms-arcmin: heading RMS error {rms:.3}′ > {max}′"
                )),
                Some(_) => {}
                None => failed.push(
                    "max-truth-rms-arcmin: the log has no /truth to compare with".to_string(),
                ),
            }
        }
        failed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn gates_name_the_value_and_the_threshold() {
        let report = json!({
            "epochs": 100,
            "gnss": {"epochs": 80, "rejected": 20},
            "final": {"gamma_sigma_arcmin": 30.0},
            "truth": {"forward": {"rms_arcmin": 5.0}},
        });
        let gates = Gates {
            max_heading_sigma_deg: Some(0.4),
            max_rejected_fraction: Some(0.1),
            min_measured_fraction: Some(0.9),
            max_truth_rms_arcmin: Some(4.0),
        };
        let failed = gates.failed(&report);
        assert_eq!(failed.len(), 4, "{failed:?}");
        assert!(failed[0].contains("0.500°"), "{failed:?}");
        assert!(failed[1].contains("0.2500"), "{failed:?}");
        assert!(failed[2].contains("0.8000"), "{failed:?}");
        assert!(failed[3].contains("5.000"), "{failed:?}");
        let loose = Gates {
            max_heading_sigma_deg: Some(1.0),
            max_rejected_fraction: Some(0.5),
            min_measured_fraction: Some(0.5),
            max_truth_rms_arcmin: Some(10.0),
        };
        assert!(loose.failed(&report).is_empty());
        assert!(Gates::default().failed(&report).is_empty());
        assert!(Gates {
            max_rejected_fraction: Some(1.5),
            ..Gates::default()
        }
        .check()
        .is_err());
    }

    #[test]
    fn a_value_the_report_lacks_fails_its_gate() {
        let gates = Gates {
            max_heading_sigma_deg: Some(1.0),
            max_rejected_fraction: Some(0.5),
            min_measured_fraction: Some(0.5),
            max_truth_rms_arcmin: Some(10.0),
        };
        let failed = gates.failed(&json!({"final": {"gamma_sigma_arcmin": null}}));
        assert_eq!(failed.len(), 4, "{failed:?}");
        assert!(failed[0].contains("no final heading sigma"), "{failed:?}");
        assert!(failed[3].contains("no /truth"), "{failed:?}");
    }
}
