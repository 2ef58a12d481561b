//! Glitch holding: a record that jumps ahead of its channel and of every other one is held
//! until the records after it tell whether its time was real (a gap in the recording: it is
//! queued) or a glitch (a future stamp: it is skipped alone), or a clock step (an error).

use crate::samples::{AttitudeSample, Bad, Role, Sample};
use crate::source::RawMessage;
use crate::stream::clock::CLOCK_STEP_RECORDS;
use crate::stream::{Held, SampleStream};
use crate::{ReadError, Result};

/// Up to this many records in a row ahead of their channel's line are held: more, and the
/// jump is real (a gap in the recording) or a clock step.
const HOLD_RECORDS: usize = CLOCK_STEP_RECORDS;

/// A record is held when it is ahead of its channel's previous record and of every channel's
/// newest by more than this many typical intervals of its channel ...
const HOLD_INTERVALS: i64 = 4;
/// ... and by more than this, ns.
const HOLD_MIN_NS: i64 = 50_000_000;

impl SampleStream {
    /// The held samples of `role` (if any) against this record (stamped `t`, logged at
    /// `log_ns`):
    /// - back on the channel's line (after its previous record, well before the held ones):
    ///   they were out of line, skipped alone;
    /// - at or past them, with log times that jumped as far: their time was real (a gap in
    ///   the recording), queued;
    /// - at or past them, with log times that did not jump: true is returned, the record
    ///   joins them; [`HOLD_RECORDS`] so in a row are a clock step (an error);
    /// - before the channel's previous record: left held.
    ///
    /// A channel's first record is held until its second: one well after it was ahead of
    /// the records after it (skipped), else it is queued.
    pub(super) fn settle_held(
        &mut self,
        role: Role,
        t: i64,
        log_ns: u64,
        m: &RawMessage,
    ) -> Result<bool> {
        let Some(run) = self.held.remove(&role) else {
            return Ok(false);
        };
        let first = &run[0];
        let h_ns = first.sample.time_ns();
        let bound = self.hold_bound_ns(role);
        if first.jump_ns == 0 {
            // The channel's first record (no interval known yet): a second one more than
            // HOLD_MIN_NS before it disputes it, and the third decides which of the two is
            // out of line (the one it is further from).
            if run.len() == 2 {
                let (a, b) = (h_ns, run[1].sample.time_ns());
                let keep_second = t.abs_diff(b) < t.abs_diff(a);
                let mut run = run.into_iter();
                let (first, second) = (run.next().expect("two"), run.next().expect("two"));
                let (mut out, kept) = if keep_second {
                    (first, second)
                } else {
                    (second, first)
                };
                out.jump_ns = (out.sample.time_ns() - kept.sample.time_ns()).abs();
                self.skip_out_of_line(&out, "the other records at its channel's start")?;
                self.release(role, kept)?;
                return Ok(false);
            }
            if t.saturating_add(HOLD_MIN_NS) < h_ns && log_ns >= first.log_time_ns {
                self.held.insert(role, run);
                return Ok(true);
            }
            for h in run {
                self.release(role, h)?;
            }
            return Ok(false);
        }
        let last = self.last_per_role.get(&role).copied().unwrap_or(i64::MIN);
        if t <= last {
            self.held.insert(role, run);
            return Ok(false);
        }
        if t < h_ns {
            for h in &run {
                self.skip_out_of_line(h, "its channel's records before and after it")?;
            }
            return Ok(false);
        }
        let last_log = self.last_log_ns.get(&role).copied().unwrap_or(0);
        let log_jump =
            i64::try_from(first.log_time_ns.saturating_sub(last_log)).unwrap_or(i64::MAX);
        if first.jump_ns.saturating_sub(log_jump) <= bound {
            for h in run {
                self.release(role, h)?;
            }
            return Ok(false);
        }
        if run.len() + 1 >= HOLD_RECORDS {
            return Err(ReadError::ClockStep {
                path: self.path(),
                topic: m.channel.topic.clone(),
                step_s: first.jump_ns.saturating_sub(log_jump) as f64 * 1e-9,
                stamp_s: last as f64 * 1e-9,
                records: run.len() + 1,
            });
        }
        self.held.insert(role, run);
        Ok(true)
    }

    /// How far ahead of its channel's line a record of `role` is held, ns.
    fn hold_bound_ns(&self, role: Role) -> i64 {
        self.interval_ns
            .get(&role)
            .map_or(i64::MAX, |i| (HOLD_INTERVALS * i).max(HOLD_MIN_NS))
    }

    /// Queues a held sample whose time turned out real.
    fn release(&mut self, role: Role, h: Held) -> Result<()> {
        self.check_clock(role, h.sample.time_ns(), h.log_time_ns)?;
        self.last_log_ns.insert(role, h.log_time_ns);
        self.count_used(&h.topic);
        self.queue_as(role, h.sample, h.arrival);
        if let Some(a) = h.orientation {
            self.queue_imu_orientation(&h.topic, a, Some(h.arrival + 1));
        }
        Ok(())
    }

    /// Releases the held samples that another channel's records have now reached.
    fn release_reached(&mut self) -> Result<()> {
        let reached: Vec<Role> = self
            .held
            .iter()
            .filter(|(_, run)| run[0].sample.time_ns() <= self.newest_ns)
            .map(|(&r, _)| r)
            .collect();
        for r in reached {
            for h in self.held.remove(&r).unwrap_or_default() {
                self.release(r, h)?;
            }
        }
        Ok(())
    }

    /// At the end of the file, the samples still held: a channel's only record is queued;
    /// others nothing after them confirmed (their channel jumped ahead of every channel)
    /// are skipped alone.
    pub(super) fn settle_at_end(&mut self) -> Result<()> {
        for (role, run) in std::mem::take(&mut self.held) {
            for h in run {
                if h.jump_ns == 0 {
                    self.release(role, h)?;
                } else {
                    self.skip_out_of_line(
                        &h,
                        "its channel's record before it, and no record after it confirms that time (the file ends)",
                    )?;
                }
            }
        }
        Ok(())
    }

    /// Skips held record `h` as out of its channel's line: `ahead_of` says what it is ahead of.
    fn skip_out_of_line(&mut self, h: &Held, ahead_of: &str) -> Result<()> {
        self.skip_at(
            &h.topic,
            h.log_time_ns,
            Bad::new(
                "timestamp out of line",
                format!(
                    "{} ns is {:.3} s ahead of {ahead_of}",
                    h.sample.time_ns(),
                    h.jump_ns as f64 * 1e-9
                ),
            ),
        )
    }

    /// Queues `sample` (of `role`, from message `m`), or holds it: a DG, GNSS or IMU record
    /// ahead of its channel's previous record and of every channel's newest by more than
    /// [`HOLD_INTERVALS`] of its channel's intervals (and [`HOLD_MIN_NS`]) is either a clock
    /// glitch (a future stamp: the next record goes back to the old timeline) or real time
    /// (the next record, or another channel's, reaches it). Taken as it came, a glitch would
    /// make every later record of its channel "backwards" until its time.
    pub(super) fn hold_or_queue(
        &mut self,
        role: Role,
        sample: Sample,
        orientation: Option<AttitudeSample>,
        m: &RawMessage,
        join: bool,
    ) -> Result<()> {
        let t = sample.time_ns();
        let timed = matches!(role, Role::Dg | Role::Gnss | Role::Imu);
        let previous = self.last_per_role.get(&role).copied();
        let bound = self.hold_bound_ns(role);
        let arrival = self.arrival;
        let held = |jump_ns| Held {
            sample,
            orientation,
            topic: m.channel.topic.clone(),
            log_time_ns: m.log_time_ns,
            jump_ns,
            arrival,
        };
        match (timed, previous) {
            (true, _) if join => {
                let h = held(t - previous.unwrap_or(t));
                self.held.entry(role).or_default().push(h);
                self.arrival += 2;
                return Ok(());
            }
            (true, None) => {
                self.held.insert(role, vec![held(0)]);
                self.arrival += 2;
                return Ok(());
            }
            (true, Some(last)) => {
                let jump = t - last;
                if jump > bound && t.saturating_sub(self.newest_ns) > bound {
                    self.held.insert(role, vec![held(jump)]);
                    self.arrival += 2;
                    return Ok(());
                }
                if (1..=bound).contains(&jump) {
                    let i = self.interval_ns.entry(role).or_insert(jump);
                    *i += (jump - *i) / 16;
                }
            }
            (false, _) => {}
        }
        self.check_clock(role, t, m.log_time_ns)?;
        self.last_log_ns.insert(role, m.log_time_ns);
        self.count_used(&m.channel.topic);
        self.queue(role, sample);
        if let Some(a) = orientation {
            self.queue_imu_orientation(&m.channel.topic, a, None);
        }
        self.release_reached()
    }
}
