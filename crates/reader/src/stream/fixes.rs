//! GNSS fixes merged into the GNSS samples: a ROS velocity takes the latest fix's position
//! (or a fix recorded after it), a fix too far from the last one used is a position jump, and
//! velocities are derived from the fixes of logs that have no velocity channel.

use dgkf_core::earth::Wgs84;

use crate::decode::{RosVelocity, MAX_SPEED_MPS};
use crate::samples::{Bad, GnssSample, Role, Sample};
use crate::source::RawMessage;
use crate::stream::{Derive, SampleStream};
use crate::Result;

/// Fixes in a row that jump from the last fix used before they are taken as the new place.
const JUMP_FIXES: usize = 5;
/// Receiver noise allowed on top of the distance a vehicle covers between two fixes, m.
const JUMP_SLACK_M: f64 = 100.0;

impl SampleStream {
    /// A fix recorded after the velocity records it belongs to: the queued GNSS samples
    /// (within the reorder window) that found no fix at their stamp take this one's position.
    pub(super) fn attach_late_fix(&mut self, f: &crate::decode::cdr::RosFix) {
        let offset = self.options.gnss_time_offset_ns;
        self.queue.for_each_mut(|sample| {
            if let Sample::Gnss(g) = sample {
                let sigma = f.horizontal_sigma_m(g.time_ns.saturating_sub(offset));
                if let (None, Some(sigma)) = (g.position_sigma_m, sigma) {
                    f.position_into(g);
                    g.position_sigma_m = Some(sigma);
                }
            }
        });
        self.awaiting_fix = false;
    }

    /// The GNSS velocity derived from the fixes up to `f`, when this log's are derived.
    pub(super) fn derived_velocity(
        &mut self,
        f: &crate::decode::cdr::RosFix,
    ) -> std::result::Result<Option<GnssSample>, Bad> {
        let deriving = match self.derive {
            Derive::Yes => true,
            Derive::No => false,
            Derive::UntilVelocityChannel => !self.finder.claimed().contains_key(&Role::Gnss),
        };
        if !deriving {
            return Ok(None);
        }
        self.velocity_from_fixes
            .push(f)
            .map_err(|b| Bad::new("bad derived velocity", b.to_string()))
    }

    /// Queues a GNSS velocity derived from fixes, the latest of which is `m`.
    pub(super) fn queue_derived(&mut self, m: &RawMessage, g: GnssSample) -> Result<()> {
        let sample = self.with_time_offset(Sample::Gnss(g));
        if let Some(bad) = self.order_problem(Role::Gnss, sample.time_ns()) {
            return self.skip(m, Bad::new("bad derived velocity", bad.to_string()));
        }
        self.stats
            .entry(m.channel.topic.clone())
            .or_default()
            .derived_velocities += 1;
        self.queue(Role::Gnss, sample);
        Ok(())
    }

    /// Why fix `f` is not used: it is farther from the last fix used than any vehicle gets
    /// in the time between them ([`crate::MAX_SPEED_MPS`] and 100 m for the receivers'
    /// noise). After [`JUMP_FIXES`] such fixes in a row, the first of them within reach of
    /// the others, the vehicle is there (a log that starts with a bad fix, or one spliced)
    /// and the fixes are used from it on.
    pub(super) fn position_jump(&mut self, f: &crate::decode::cdr::RosFix) -> Option<Bad> {
        let reach = |a: &crate::decode::cdr::RosFix, b: &crate::decode::cdr::RosFix| {
            let dt = ((b.stamp_ns - a.stamp_ns) as f64 * 1e-9).abs();
            let (r_n, r_e) = Wgs84::default().radii_m(a.latitude_deg.to_radians());
            let dn = (b.latitude_deg - a.latitude_deg).to_radians() * r_n;
            let dlon = (b.longitude_deg - a.longitude_deg + 540.0).rem_euclid(360.0) - 180.0;
            let de = dlon.to_radians() * r_e * a.latitude_deg.to_radians().cos();
            let distance = dn.hypot(de);
            (distance, MAX_SPEED_MPS * dt + JUMP_SLACK_M)
        };
        let last = self.last_fix.as_ref()?;
        let (distance, bound) = reach(last, f);
        if distance <= bound {
            self.jumps = (0, None);
            return None;
        }
        let (n, first) = &mut self.jumps;
        let together = first.as_ref().is_none_or(|p| {
            let (d, b) = reach(p, f);
            d <= b
        });
        *n = if together { *n + 1 } else { 1 };
        if *n == 1 {
            *first = Some(f.clone());
        }
        if *n >= JUMP_FIXES {
            self.jumps = (0, None);
            return None;
        }
        Some(Bad::new(
            "position jump",
            format!(
                "NavSatFix {distance:.0} m from the previous fix used, more than a vehicle covers in the time between ({bound:.0} m)"
            ),
        ))
    }

    /// A ROS GNSS velocity with the latest fix's position (None before the first fix).
    pub(super) fn positioned(&mut self, v: RosVelocity) -> Option<GnssSample> {
        let f = self.last_fix.as_ref()?;
        let mut g = v.at_fix(f);
        g.position_sigma_m = f.horizontal_sigma_m(g.time_ns);
        // Its own fix may still come (recorded after the velocity).
        self.awaiting_fix |= g.position_sigma_m.is_none() && f.stamp_ns < g.time_ns;
        Some(g)
    }
}
