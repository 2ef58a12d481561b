//! The channels' clocks: a channel whose stamps are on another clock than the others (an
//! error naming the offset to set, or a wider reorder window for one logged late), a clock
//! that stepped back, and a file whose records are too far out of log-time order.

use crate::samples::{Bad, Role};
use crate::source::RawMessage;
use crate::stream::{SampleStream, CLOCK_MISMATCH_NS, OUT_OF_ORDER};
use crate::{ReadError, Result};

/// This many records of a channel in a row stamped before its last one used, while their log
/// times go on past that one's, are a clock that stepped back (an error, not skipped records).
pub(super) const CLOCK_STEP_RECORDS: usize = 10;

impl SampleStream {
    /// The first DG, GNSS or IMU record of its channel (stamped `t`, offsets applied) against
    /// the other channels' first records: stamp − log time differing by more than
    /// [`CLOCK_MISMATCH_NS`] is an error naming the offset that puts the channel on the
    /// GNSS's clock (or the other channel's); less widens the reorder window to hold the
    /// channels logged earlier until the late one's records come.
    pub(super) fn check_clock(&mut self, role: Role, t: i64, log_time_ns: u64) -> Result<()> {
        if !matches!(role, Role::Dg | Role::Gnss | Role::Imu)
            || self.clock_offset_ns.contains_key(&role)
        {
            return Ok(());
        }
        let d = t.saturating_sub(log_time_ns as i64);
        for (&other, &d_other) in &self.clock_offset_ns {
            let diff = d - d_other;
            if diff.abs() > CLOCK_MISMATCH_NS {
                // Move the channel whose stamps are further from the log times (the recorder's
                // clock) onto the other's: its offset becomes what it is plus the difference.
                let (fix, d_fix, to, d_to) = if d.abs() >= d_other.abs() {
                    (role, d, other, d_other)
                } else {
                    (other, d_other, role, d)
                };
                let configured = match fix {
                    Role::Imu => self.options.imu_time_offset_ns,
                    Role::Gnss => self.options.gnss_time_offset_ns,
                    _ => 0,
                };
                return Err(ReadError::ClockMismatch {
                    path: self.path(),
                    what: fix.what(),
                    other: to.what(),
                    diff_s: diff.abs() as f64 * 1e-9,
                    key: match fix {
                        Role::Imu => "[imu] time_offset_s",
                        Role::Gnss => "[gnss] time_offset_s",
                        _ => "",
                    },
                    offset_s: (configured + d_to - d_fix) as f64 * 1e-9,
                });
            }
            let needed = diff.abs().saturating_add(1_000_000_000);
            self.options.reorder_window_ns = self.options.reorder_window_ns.max(needed);
        }
        self.clock_offset_ns.insert(role, d);
        Ok(())
    }

    /// A record of `role` stamped `t`, before the channel's last one used: after
    /// [`CLOCK_STEP_RECORDS`] such records in a row whose log times go on past that one's, the
    /// sensor's clock has stepped back — an error naming the step (skipping on would lose the
    /// records until the clock catches up, and put the rest of the channel off in time).
    pub(super) fn clock_step(&mut self, role: Role, t: i64, m: &RawMessage) -> Result<()> {
        let Some(&last) = self.last_per_role.get(&role) else {
            return Ok(());
        };
        if t >= last || !matches!(role, Role::Dg | Role::Gnss | Role::Imu) {
            return Ok(());
        }
        let (run, first_ns) = self.backwards.entry(role).or_insert((0, t));
        *run += 1;
        // The first record after the step would have come one interval after the last one.
        let interval = self.interval_ns.get(&role).copied().unwrap_or(0);
        let (run, step_ns) = (*run, last + interval - *first_ns);
        let logged_on = self
            .last_log_ns
            .get(&role)
            .is_some_and(|&l| m.log_time_ns > l);
        if run >= CLOCK_STEP_RECORDS && logged_on {
            return Err(ReadError::ClockStep {
                path: self.path(),
                topic: m.channel.topic.clone(),
                step_s: -(step_ns as f64) * 1e-9,
                stamp_s: last as f64 * 1e-9,
                records: run,
            });
        }
        Ok(())
    }

    /// A record of `role` that came after later samples had left the reorder window: after
    /// [`CLOCK_STEP_RECORDS`] in a row, the file is not in log-time order (records grouped
    /// by topic) and has no chunk index to read it in order — an error, not records dropped.
    pub(super) fn file_order(&mut self, role: Role, bad: &Bad, m: &RawMessage) -> Result<()> {
        if bad.kind != OUT_OF_ORDER {
            return Ok(());
        }
        let n = self.late.entry(role).or_default();
        *n += 1;
        if *n >= CLOCK_STEP_RECORDS {
            return Err(ReadError::FileOrder {
                path: self.path(),
                topic: m.channel.topic.clone(),
                window_s: self.options.reorder_window_ns as f64 * 1e-9,
                order: self.source.read_order(),
            });
        }
        Ok(())
    }
}
