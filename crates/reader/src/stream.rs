//! Decoded samples in sensor-time order: a reorder window over the records as read, the
//! per-channel statistics and the records skipped (and why).

use std::collections::BTreeMap;
use std::path::PathBuf;

use std::sync::Arc;

use crate::decode::derive::VelocityFromFixes;
use crate::decode::MAX_SPEED_MPS;
use crate::decode::{ChannelDecoder, Ros, RosVelocity};
use crate::reorder::{Queued, Reorder};
use crate::samples::{AttitudeSample, Bad, GnssSample, Role, RoleFinder, Sample, Skipped, Topics};
use crate::source::{InputChunk, McapSource, RawMessage, SourceItem};
use crate::{ReadError, Result, RoleProblem};
use dgkf_core::earth::Wgs84;

/// Per-channel counts kept while streaming.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ChannelStats {
    /// Schema name ("" when none).
    pub schema: String,
    /// Role of the channel, if it has one.
    pub role: Option<Role>,
    /// Messages seen.
    pub messages: u64,
    /// Messages decoded and used.
    pub used: u64,
    /// Skipped messages by reason.
    pub skipped: BTreeMap<String, u64>,
    /// GNSS velocities derived from this channel's fixes ([`crate::decode::derive`]).
    pub derived_velocities: u64,
    /// Attitude samples taken from this IMU channel's orientations ([`crate::samples::attitude`]).
    pub imu_orientations: u64,
}

/// Options of [`SampleStream`].
#[derive(Clone, Debug)]
pub struct StreamOptions {
    /// Topic overrides.
    pub topics: Topics,
    /// Reordering window, ns: samples may arrive this much out of sensor-time order.
    pub reorder_window_ns: i64,
    /// Turn the first bad record into an error.
    pub strict: bool,
    /// Added to every IMU sample's time, ns.
    pub imu_time_offset_ns: i64,
    /// Added to every GNSS record's time, ns.
    pub gnss_time_offset_ns: i64,
}

impl Default for StreamOptions {
    fn default() -> Self {
        StreamOptions {
            topics: Topics::default(),
            reorder_window_ns: 2_000_000_000,
            strict: false,
            imu_time_offset_ns: 0,
            gnss_time_offset_ns: 0,
        }
    }
}

/// Decoded samples in sensor-time order, with the raw messages handed to an observer
/// (for pass-through) as they are read.
pub struct SampleStream {
    source: McapSource,
    options: StreamOptions,
    /// Role and decoder per channel id (None = no role).
    roles: BTreeMap<u16, Option<(Role, Arc<ChannelDecoder>)>>,
    finder: RoleFinder,
    stats: BTreeMap<String, ChannelStats>,
    /// Decoded samples waiting for their time to be settled.
    queue: Reorder,
    arrival: u64,
    newest_ns: i64,
    emitted_ns: Option<i64>,
    /// The arrival of the sample returned last ([`SampleStream::last_arrival`]).
    emitted_arrival: u64,
    last_per_role: BTreeMap<Role, i64>,
    skipped_log: Vec<Skipped>,
    last_fix: Option<crate::decode::cdr::RosFix>,
    /// The latest NavSatFix said "no fix": the GNSS velocities recorded now are not used.
    fix_lost: bool,
    /// NavSatFix records in a row that jumped from the last fix used (and the first of them).
    jumps: (usize, Option<crate::decode::cdr::RosFix>),
    /// A queued GNSS velocity has no fix at its stamp yet.
    awaiting_fix: bool,
    frames: Frames,
    /// Per role, the samples that jumped ahead of their channel and of every other one (or the
    /// channel's first), held until it is known whether their time was real
    /// ([`SampleStream::hold_or_queue`]).
    held: BTreeMap<Role, Vec<Held>>,
    /// Per role, the typical interval between its records, ns (a running mean of those not
    /// much longer than it).
    interval_ns: BTreeMap<Role, i64>,
    /// Per role (DG, GNSS, IMU), its first record's stamp minus its log time, ns (with the
    /// configured time offsets): channels on different clocks, or logged late, differ.
    clock_offset_ns: BTreeMap<Role, i64>,
    /// The DG, GNSS and IMU roles the summary lists: nothing leaves the queue until each has
    /// its first record (or [`CLOCK_MISMATCH_NS`] of samples are queued), so that a channel
    /// logged late widens the reorder window before its first records would be out of order.
    awaited: std::collections::BTreeSet<Role>,
    /// The first sample queued, ns.
    first_queued_ns: Option<i64>,
    /// Per role, the log time of its last record used, ns.
    last_log_ns: BTreeMap<Role, u64>,
    /// Per role, the records in a row that came after later samples had been processed.
    late: BTreeMap<Role, usize>,
    /// Per role, the records in a row stamped before its last one used, and the first one's
    /// stamp, ns.
    backwards: BTreeMap<Role, (usize, i64)>,
    /// When GNSS velocities are derived from the fixes.
    derive: Derive,
    velocity_from_fixes: VelocityFromFixes,
    done: bool,
}

/// What the IMU's mounting is found from: the `/tf_static` transforms read so far and the
/// `header.frame_id` of the IMU channel's first message (ROS IMUs only).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Frames {
    /// Every transform read, in file order (a later one for the same child replaces it).
    pub transforms: Vec<crate::decode::cdr::RosTransform>,
    /// The IMU's frame (None: no ROS IMU message yet).
    pub imu_frame: Option<String>,
    /// Counts the changes: a reader that has seen this version has seen everything above.
    pub version: u64,
}

/// A sample held by [`SampleStream::hold_or_queue`].
#[derive(Clone, Debug)]
struct Held {
    sample: Sample,
    orientation: Option<AttitudeSample>,
    topic: String,
    log_time_ns: u64,
    /// How far it is ahead of its channel's previous record, ns (0: the channel's first).
    jump_ns: i64,
    /// Its place in the queue's order among samples of the same time (as if it had not been
    /// held), and the next for its orientation.
    arrival: u64,
}

/// Up to this many records in a row ahead of their channel's line are held: more, and the
/// jump is real (a gap in the recording) or a clock step.
const HOLD_RECORDS: usize = CLOCK_STEP_RECORDS;

/// A record is held when it is ahead of its channel's previous record and of every channel's
/// newest by more than this many typical intervals of its channel ...
const HOLD_INTERVALS: i64 = 4;
/// ... and by more than this, ns.
const HOLD_MIN_NS: i64 = 50_000_000;

/// Channels whose stamps differ from their log times by more than this against each other
/// are on different clocks (a boot clock against UTC, GPS time's 18 s against UTC): an error
/// naming the offset to set. Less is a channel logged late: the reorder window widens to
/// take it.
pub const CLOCK_MISMATCH_NS: i64 = 5_000_000_000;

/// The skip reason of a record that came after later samples were processed.
const OUT_OF_ORDER: &str = "out of order";

/// Fixes in a row that jump from the last fix used before they are taken as the new place.
const JUMP_FIXES: usize = 5;
/// Receiver noise allowed on top of the distance a vehicle covers between two fixes, m.
const JUMP_SLACK_M: f64 = 100.0;

/// This many records of a channel in a row stamped before its last one used, while their log
/// times go on past that one's, are a clock that stepped back (an error, not skipped records).
const CLOCK_STEP_RECORDS: usize = 10;

/// When [`SampleStream`] derives GNSS velocities from fixes ([`crate::decode::derive`]): decided by
/// the file's summary when it has one (no GNSS velocity channel with messages: derive), else
/// while no GNSS velocity channel has been seen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Derive {
    Yes,
    No,
    UntilVelocityChannel,
}

impl SampleStream {
    /// Bytes of the file read so far and its length (for progress).
    pub fn progress_bytes(&self) -> (u64, u64) {
        self.source.progress_bytes()
    }

    /// Streams `source` with `options`.
    pub fn new(source: McapSource, options: StreamOptions) -> Self {
        let summary_roles = source
            .summary()
            .and_then(|records| crate::info::roles_in_summary(records, &options.topics));
        let derive = match &summary_roles {
            Some(roles) if roles.contains(&Role::Gnss) => Derive::No,
            Some(_) => Derive::Yes,
            None => Derive::UntilVelocityChannel,
        };
        let awaited = summary_roles
            .unwrap_or_default()
            .into_iter()
            .filter(|r| matches!(r, Role::Dg | Role::Gnss | Role::Imu))
            .collect();
        SampleStream {
            source,
            roles: BTreeMap::new(),
            finder: RoleFinder::new(options.topics.clone()),
            stats: BTreeMap::new(),
            queue: Reorder::default(),
            arrival: 0,
            newest_ns: i64::MIN,
            emitted_ns: None,
            emitted_arrival: 0,
            last_per_role: BTreeMap::new(),
            skipped_log: Vec::new(),
            last_fix: None,
            fix_lost: false,
            jumps: (0, None),
            awaiting_fix: false,
            frames: Frames::default(),
            held: BTreeMap::new(),
            interval_ns: BTreeMap::new(),
            clock_offset_ns: BTreeMap::new(),
            awaited,
            first_queued_ns: None,
            last_log_ns: BTreeMap::new(),
            backwards: BTreeMap::new(),
            late: BTreeMap::new(),
            derive,
            velocity_from_fixes: VelocityFromFixes::default(),
            done: false,
            options,
        }
    }

    /// Per-topic statistics so far.
    pub fn stats(&self) -> &BTreeMap<String, ChannelStats> {
        &self.stats
    }

    /// The topic that has each role.
    pub fn claimed(&self) -> &BTreeMap<Role, String> {
        self.finder.claimed()
    }

    /// The static transforms and the IMU's frame read so far.
    pub fn frames(&self) -> &Frames {
        &self.frames
    }

    /// The order of arrival of the sample returned last: among samples of one time (after
    /// truth, which comes first) the earlier arrival comes first. A reader that moves some
    /// samples' times (the latency probes) orders by (time, truth first, arrival) as the
    /// stream would have.
    pub fn last_arrival(&self) -> u64 {
        self.emitted_arrival
    }

    /// Takes the records skipped since the last call.
    pub fn take_skipped(&mut self) -> Vec<Skipped> {
        std::mem::take(&mut self.skipped_log)
    }

    /// The file being read.
    pub fn path(&self) -> PathBuf {
        self.source.path().to_path_buf()
    }

    /// The whole file's SHA-256 as it was read ([`McapSource::input_sha256`]).
    pub fn input_sha256(&self) -> Option<[u8; 32]> {
        self.source.input_sha256()
    }

    /// GNSS velocities derived from fixes so far ([`crate::decode::derive`]).
    pub fn derived_velocities(&self) -> u64 {
        self.stats.values().map(|s| s.derived_velocities).sum()
    }

    /// The channel's role and decoder (found once per channel); a px4 schema that cannot be
    /// used is an error.
    fn role_of(
        &mut self,
        ch: &mcap::Channel<'static>,
    ) -> Result<Option<(Role, Arc<ChannelDecoder>)>> {
        if let Some(r) = self.roles.get(&ch.id) {
            return Ok(r.clone());
        }
        let written = ch.schema.as_ref().map(|s| s.name.as_str()).unwrap_or("");
        let schema_name = &*crate::samples::ros2_schema_name(written);
        let role = self.finder.assign(&ch.topic, schema_name);
        if let Some(r) =
            role.filter(|r| !schema_name.is_empty() && !r.schemas().contains(&schema_name))
        {
            return Err(ReadError::Roles {
                path: self.path(),
                problem: Box::new(RoleProblem::TopicSchema {
                    key: r.topics_key().unwrap_or_default(),
                    topic: ch.topic.clone(),
                    schema: written.to_string(),
                    what: r.what(),
                    expected: r.schemas().join(" or "),
                }),
            });
        }
        if let Some(r) = self.finder.rival() {
            return Err(ReadError::Roles {
                path: self.path(),
                problem: Box::new(RoleProblem::Ambiguous {
                    what: r.role.what(),
                    first: r.first.0.clone(),
                    first_schema: r.first.1.clone(),
                    second: r.second.0.clone(),
                    second_schema: r.second.1.clone(),
                    key: r.role.topics_key().unwrap_or_default(),
                }),
            });
        }
        let st = self.stats.entry(ch.topic.clone()).or_default();
        st.role = role;
        st.schema = written.to_string();
        let with_decoder = match role {
            Some(role) => {
                let decoder =
                    ChannelDecoder::for_schema(ch.schema.as_deref()).map_err(|source| {
                        ReadError::Schema {
                            path: self.path(),
                            topic: ch.topic.clone(),
                            source: Box::new(source),
                        }
                    })?;
                Some((role, Arc::new(decoder)))
            }
            None => None,
        };
        self.roles.insert(ch.id, with_decoder.clone());
        Ok(with_decoder)
    }

    fn skip(&mut self, m: &RawMessage, bad: Bad) -> Result<()> {
        self.skip_at(&m.channel.topic, m.log_time_ns, bad)
    }

    /// Skips the message of `topic` at `log_time_ns` (an error in strict mode).
    fn skip_at(&mut self, topic: &str, log_time_ns: u64, bad: Bad) -> Result<()> {
        let reason = bad.to_string();
        if self.options.strict {
            return Err(ReadError::BadRecord {
                path: self.path(),
                topic: topic.to_string(),
                log_time_ns,
                reason,
            });
        }
        let st = self.stats.entry(topic.to_string()).or_default();
        // Count by kind, keep the detail in the log.
        *st.skipped.entry(bad.kind.to_string()).or_default() += 1;
        self.skipped_log.push(Skipped {
            topic: topic.to_string(),
            log_time_ns,
            reason,
        });
        Ok(())
    }

    /// The first DG, GNSS or IMU record of its channel (stamped `t`, offsets applied) against
    /// the other channels' first records: stamp − log time differing by more than
    /// [`CLOCK_MISMATCH_NS`] is an error naming the offset that puts the channel on the
    /// GNSS's clock (or the other channel's); less widens the reorder window to hold the
    /// channels logged earlier until the late one's records come.
    fn check_clock(&mut self, role: Role, t: i64, log_time_ns: u64) -> Result<()> {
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
    fn settle_held(&mut self, role: Role, t: i64, log_ns: u64, m: &RawMessage) -> Result<bool> {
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

    /// A record of `role` stamped `t`, before the channel's last one used: after
    /// [`CLOCK_STEP_RECORDS`] such records in a row whose log times go on past that one's, the
    /// sensor's clock has stepped back — an error naming the step (skipping on would lose the
    /// records until the clock catches up, and put the rest of the channel off in time).
    fn clock_step(&mut self, role: Role, t: i64, m: &RawMessage) -> Result<()> {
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
    fn file_order(&mut self, role: Role, bad: &Bad, m: &RawMessage) -> Result<()> {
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
    fn settle_at_end(&mut self) -> Result<()> {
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
    fn hold_or_queue(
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

    /// Reads the next raw message, decoding it if it has a role. Returns the raw message so
    /// the caller can copy it through; decoded samples are queued for [`Self::pop_ready`].
    /// (Chunks, if the source captures them, are passed over.)
    pub fn next_raw(&mut self) -> Option<Result<RawMessage>> {
        loop {
            match self.next_source_item()? {
                Ok(SourceItem::Message(m)) => return Some(Ok(m)),
                Ok(SourceItem::Chunk(_)) => {}
                Err(e) => return Some(Err(e)),
            }
        }
    }

    /// The source's next item; a message is counted and decoded first if it has a role.
    fn next_source_item(&mut self) -> Option<Result<SourceItem>> {
        if self.done {
            return None;
        }
        let m = match self.source.next_item() {
            None => {
                if let Err(e) = self.settle_at_end() {
                    self.done = true;
                    return Some(Err(e));
                }
                self.done = true;
                return None;
            }
            Some(Err(e)) => {
                self.done = true;
                return Some(Err(e));
            }
            Some(Ok(SourceItem::Message(m))) => m,
            Some(Ok(SourceItem::Chunk(c))) => {
                if c.passed_over {
                    // Its messages are not read: counted from its index.
                    for ch in &c.channels {
                        if let Err(e) = self.role_of(ch) {
                            self.done = true;
                            return Some(Err(e));
                        }
                        let n = c.index.get(&ch.id).map_or(0, Vec::len);
                        self.stats.entry(ch.topic.clone()).or_default().messages += n as u64;
                    }
                }
                return Some(Ok(SourceItem::Chunk(c)));
            }
        };
        match self.stats.get_mut(&m.channel.topic) {
            Some(st) => st.messages += 1,
            None => {
                self.stats
                    .entry(m.channel.topic.clone())
                    .or_default()
                    .messages += 1;
            }
        }
        let accepted = match self.role_of(&m.channel) {
            Ok(Some((role, decoder))) => self.accept(role, &decoder, &m),
            Ok(None) => Ok(()),
            Err(e) => Err(e),
        };
        if let Err(e) = accepted {
            self.done = true;
            return Some(Err(e));
        }
        Some(Ok(SourceItem::Message(m)))
    }

    /// A fix recorded after the velocity records it belongs to: the queued GNSS samples
    /// (within the reorder window) that found no fix at their stamp take this one's position.
    fn attach_late_fix(&mut self, f: &crate::decode::cdr::RosFix) {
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

    /// Decodes a message of `role` and queues its sample, or keeps what a fix or transform
    /// gives; a message that cannot be used is skipped (an error in strict mode).
    fn accept(&mut self, role: Role, decoder: &ChannelDecoder, m: &RawMessage) -> Result<()> {
        let c = &m.channel;
        let mut orientation = None;
        let sample = match decoder.decode(role, &c.message_encoding, &m.data) {
            Ok(Ros::Sample(s)) => s,
            Ok(Ros::Imu(s, a, frame)) => {
                orientation = a;
                if self.frames.imu_frame.is_none() {
                    self.frames.imu_frame = Some(frame);
                    self.frames.version += 1;
                }
                Sample::Imu(s)
            }
            Ok(Ros::Velocity(_)) if self.fix_lost => {
                return self.skip(
                    m,
                    Bad::new(
                        crate::decode::NO_FIX,
                        "GNSS velocity while the latest NavSatFix says the receiver has no fix",
                    ),
                )
            }
            Ok(Ros::Velocity(g)) => match self.positioned(g) {
                Some(g) => Sample::Gnss(g),
                None => {
                    return self.skip(
                        m,
                        Bad::new(
                            "no position yet",
                            "GNSS velocity before the first valid NavSatFix",
                        ),
                    )
                }
            },
            Ok(Ros::Fix(f)) => {
                self.fix_lost = false;
                if let Some(bad) = self.position_jump(&f) {
                    return self.skip(m, bad);
                }
                self.count_used(&m.channel.topic);
                if self.awaiting_fix {
                    self.attach_late_fix(&f);
                }
                let derived = self.derived_velocity(&f);
                self.last_fix = Some(f);
                return match derived {
                    Ok(Some(g)) => self.queue_derived(m, g),
                    Ok(None) => Ok(()),
                    Err(bad) => self.skip(m, bad),
                };
            }
            Ok(Ros::Tf(t)) => {
                self.count_used(&m.channel.topic);
                self.frames.transforms.extend(t);
                self.frames.version += 1;
                return Ok(());
            }
            Err(reason) => {
                if role == Role::GnssFix && reason.kind == crate::decode::NO_FIX {
                    self.fix_lost = true;
                }
                return self.skip(m, reason);
            }
        };
        let sample = self.with_time_offset(sample);
        let join = self.settle_held(role, sample.time_ns(), m.log_time_ns, m)?;
        if let Some(bad) = self.order_problem(role, sample.time_ns()) {
            self.clock_step(role, sample.time_ns(), m)?;
            self.file_order(role, &bad, m)?;
            return self.skip(m, bad);
        }
        self.backwards.remove(&role);
        self.late.remove(&role);
        self.hold_or_queue(role, sample, orientation, m, join)
    }

    /// Queues the orientation an IMU message of `topic` carries as an attitude sample, unless
    /// a channel has the attitude role (px4 VehicleAttitude) or its time is out of order (it
    /// is the IMU sample's, so only another attitude source can make it so): dropped then,
    /// the IMU sample still used.
    fn queue_imu_orientation(&mut self, topic: &str, a: AttitudeSample, arrival: Option<u64>) {
        if self.finder.claimed().contains_key(&Role::Attitude)
            || self.order_problem(Role::Attitude, a.time_ns).is_some()
        {
            return;
        }
        self.stats
            .entry(topic.to_string())
            .or_default()
            .imu_orientations += 1;
        match arrival {
            Some(n) => self.queue_as(Role::Attitude, Sample::Attitude(a), n),
            None => self.queue(Role::Attitude, Sample::Attitude(a)),
        }
    }

    /// The GNSS velocity derived from the fixes up to `f`, when this log's are derived.
    fn derived_velocity(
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
    fn queue_derived(&mut self, m: &RawMessage, g: GnssSample) -> Result<()> {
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
    fn position_jump(&mut self, f: &crate::decode::cdr::RosFix) -> Option<Bad> {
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
    fn positioned(&mut self, v: RosVelocity) -> Option<GnssSample> {
        let f = self.last_fix.as_ref()?;
        let mut g = v.at_fix(f);
        g.position_sigma_m = f.horizontal_sigma_m(g.time_ns);
        // Its own fix may still come (recorded after the velocity).
        self.awaiting_fix |= g.position_sigma_m.is_none() && f.stamp_ns < g.time_ns;
        Some(g)
    }

    /// The sample with its sensor's configured time offset added.
    fn with_time_offset(&self, sample: Sample) -> Sample {
        match sample {
            Sample::Imu(mut s) if self.options.imu_time_offset_ns != 0 => {
                s.time_ns = s.time_ns.saturating_add(self.options.imu_time_offset_ns);
                Sample::Imu(s)
            }
            Sample::Gnss(mut g) if self.options.gnss_time_offset_ns != 0 => {
                g.time_ns = g.time_ns.saturating_add(self.options.gnss_time_offset_ns);
                Sample::Gnss(g)
            }
            other => other,
        }
    }

    /// Why a sample of `role` at `t` ns cannot be queued: its time repeats or goes back from
    /// the role's previous one, or a later sample has already left the queue.
    fn order_problem(&self, role: Role, t: i64) -> Option<Bad> {
        if let Some(&last) = self.last_per_role.get(&role) {
            if t == last {
                return Some(Bad::new(
                    "duplicate timestamp",
                    format!("{t} ns repeats the previous record"),
                ));
            }
            // A stamp's jitter (up to two of its channel's intervals back) is put in order by
            // the reorder window; further back it is a record out of its channel's line.
            let jitter_ns = self.interval_ns.get(&role).map_or(0, |i| 2 * i);
            if t < last && (last - t > jitter_ns || self.emitted_ns.is_some_and(|e| t < e)) {
                return Some(Bad::new(
                    "timestamp backwards",
                    format!("{t} ns after {last} ns"),
                ));
            }
        }
        if self.emitted_ns.is_some_and(|e| t < e) {
            return Some(Bad::new(
                OUT_OF_ORDER,
                format!(
                    "{t} ns arrived after later samples were processed (beyond the reorder window)"
                ),
            ));
        }
        None
    }

    /// Queues a sample of `role`, for [`Self::pop_ready`].
    fn queue(&mut self, role: Role, sample: Sample) {
        let arrival = self.arrival;
        self.arrival += 1;
        self.queue_as(role, sample, arrival);
    }

    /// Queues a sample of `role` as the `arrival`-th (the order among samples of one time).
    fn queue_as(&mut self, role: Role, sample: Sample, arrival: u64) {
        let t = sample.time_ns();
        self.first_queued_ns.get_or_insert(t);
        let last = self.last_per_role.entry(role).or_insert(t);
        *last = (*last).max(t);
        self.newest_ns = self.newest_ns.max(t);
        self.queue.push(
            role,
            Queued {
                time_ns: t,
                arrival,
                sample,
            },
        );
    }

    /// Counts a message of `topic` as used.
    fn count_used(&mut self, topic: &str) {
        match self.stats.get_mut(topic) {
            Some(st) => st.used += 1,
            None => self.stats.entry(topic.to_string()).or_default().used += 1,
        }
    }

    /// The next decoded sample in time order, reading as much of the file as that takes
    /// (raw messages are not returned; use the iterator for those).
    pub fn next_sample(&mut self) -> Option<Result<Sample>> {
        loop {
            match self.next()? {
                Ok(Item::Sample(s)) => return Some(Ok(s)),
                Ok(Item::Raw(_) | Item::Chunk(_)) => {}
                Err(e) => return Some(Err(e)),
            }
        }
    }

    /// The decoded samples waiting in the reorder queue (in no particular order).
    pub fn queued(&self) -> impl Iterator<Item = &Sample> {
        self.queue.iter().map(|q| &q.sample)
    }

    /// The next sample whose time is settled (older than the newest by the reorder window,
    /// or any sample once the file has been read to the end).
    pub fn pop_ready(&mut self) -> Option<Sample> {
        let t = self.queue.peek()?.time_ns;
        if !self.done
            && t > self
                .newest_ns
                .saturating_sub(self.options.reorder_window_ns)
        {
            return None;
        }
        let waiting = self
            .awaited
            .iter()
            .any(|r| !self.clock_offset_ns.contains_key(r));
        if waiting
            && !self.done
            && self
                .first_queued_ns
                .is_some_and(|f| self.newest_ns.saturating_sub(f) < CLOCK_MISMATCH_NS)
        {
            return None;
        }
        let q = self.queue.pop()?;
        self.emitted_ns = Some(q.time_ns);
        self.emitted_arrival = q.arrival;
        Some(q.sample)
    }
}

/// What [`SampleStream`] yields: every raw message as it is read (for pass-through) and every
/// decoded sample once its time is settled, in sensor-time order.
#[derive(Clone, Debug)]
pub enum Item {
    /// A message as stored in the file.
    Raw(RawMessage),
    /// A chunk as stored in the file, before its messages (when the source captures chunks).
    Chunk(Box<InputChunk>),
    /// A decoded sample.
    Sample(Sample),
}

impl Iterator for SampleStream {
    type Item = Result<Item>;

    fn next(&mut self) -> Option<Result<Item>> {
        if let Some(s) = self.pop_ready() {
            return Some(Ok(Item::Sample(s)));
        }
        if self.done {
            return None;
        }
        match self.next_source_item() {
            Some(Ok(SourceItem::Message(m))) => Some(Ok(Item::Raw(m))),
            Some(Ok(SourceItem::Chunk(c))) => Some(Ok(Item::Chunk(c))),
            Some(Err(e)) => Some(Err(e)),
            // End of file: the rest of the queue is settled now.
            None => self.pop_ready().map(|s| Ok(Item::Sample(s))),
        }
    }
}
