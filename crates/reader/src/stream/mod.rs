//! Decoded samples in sensor-time order: a reorder window over the records as read, the
//! per-channel statistics and the records skipped (and why).
//!
//! The stream is the layer above the decoders ([`crate::decode`]) and the source
//! ([`crate::source`]). Inside it: [`interface`] (its options and what it yields), [`reorder`]
//! (the reorder queue) and [`roles`] (the roles a file's summary lists) at the bottom;
//! [`SampleStream`] here (its state, the source read, the samples queued and released);
//! [`channels`] (each channel's role and decoder), [`hold`] (glitch holding), [`clock`] (the
//! channels' clocks) and [`fixes`] (GNSS fixes merged into the samples) above it, each adding
//! methods to [`SampleStream`] — this module calls those methods and names none of their
//! items.

mod channels;
mod clock;
mod fixes;
mod hold;
pub mod interface;
mod reorder;
pub mod roles;

pub use interface::{ChannelStats, Frames, Item, StreamOptions};

use std::collections::BTreeMap;
use std::path::PathBuf;

use std::sync::Arc;

use crate::decode::derive::VelocityFromFixes;
use crate::decode::{ChannelDecoder, Ros};
use crate::samples::{AttitudeSample, Bad, Role, RoleFinder, Sample, Skipped};
use crate::source::{McapSource, RawMessage, SourceItem};
use crate::stream::reorder::{Queued, Reorder};
use crate::{ReadError, Result};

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

/// Channels whose stamps differ from their log times by more than this against each other
/// are on different clocks (a boot clock against UTC, GPS time's 18 s against UTC): an error
/// naming the offset to set. Less is a channel logged late: the reorder window widens to
/// take it.
pub const CLOCK_MISMATCH_NS: i64 = 5_000_000_000;

/// The skip reason of a record that came after later samples were processed.
const OUT_OF_ORDER: &str = "out of order";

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
            .and_then(|records| crate::stream::roles::roles_in_summary(records, &options.topics));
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
