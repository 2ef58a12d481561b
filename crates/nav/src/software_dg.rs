//! The software DG (issues 6 and 13): a strapdown IMU log turned into DG epochs for the `ins`
//! model, on any vehicle.
//!
//! **Levelling** and the initial gyro biases come from IMU samples taken at rest — the IMU
//! quiet ([`crate::rest`]) and GNSS, when it has reported, below `stop_speed_mps` — once at
//! least [`LEVEL_MIN_S`] of samples were averaged and the rest ends. A log that does not start at rest
//! (in the air, moving) is levelled in motion from one window's mean specific force, with no
//! gyro bias and the wide priors [`MOTION_TILT_SIGMA_RAD`] and [`MOTION_GYRO_BIAS_SIGMA_RADPS`]:
//! the filter learns tilt and biases from the GNSS velocity.
//!
//! **Heading**: by default from the yaw bank (`bank`: a Gaussian sum over yaw, no assumption on
//! where the vehicle points), or, for a vehicle known to be non-holonomic (`[imu] alignment =
//! "course"`), from the GNSS course the first time the speed exceeds `align_speed_mps` on a
//! steady course. No output before that. From then on every GNSS velocity record is an epoch —
//! the virtual DG's heading reading, its two integrators (the mechanised north and east
//! velocity, carried from the last IMU sample to the GNSS time), its platform attitude and,
//! when the record's position is good enough, the mechanised minus the GNSS position — and a
//! coast epoch is written without GNSS (from 1 s after the last record, at the GNSS records'
//! interval: `dgkf_core::epoch::CoastClock`). At rest the epoch carries a
//! zero-angular-rate update on the z gyro. After each epoch the filter's estimate is fed back
//! into the mechanisation (attitude, velocity, position and biases together) and the filter's
//! state reset to zero.
//!
//! **Integration**: an IMU interval is mechanised with the mean of its two end samples
//! (trapezoidal) when the IMU is slow ([`TRAPEZOID_MIN_RATE_HZ`]), which keeps the rotation of
//! fast turns sampled at 10–30 Hz; else with the earlier sample held.

mod bank;
mod mech;
mod settings;

use std::collections::VecDeque;

use dgkf_core::epoch::{CoastClock, COAST_INTERVAL_NS};
use dgkf_core::units::{heading_difference_deg, ns_to_s, s_to_ns, DEG};
use dgkf_core::Epoch;
use dgkf_filter::ins::Ins;
use dgkf_reader::{GnssSample, ImuSample, Sample};
use nalgebra::Vector3;

use bank::YawBank;
use mech::{EpochContext, Mech};
use settings::gnss_stopped;
pub use settings::{AlignmentMethod, BankSettings, CourseAid, SoftwareDgSettings};

use crate::rest::RestDetector;
use crate::source::{Alignment, EpochSource, SourceCounts};
use crate::{level_from_specific_force, Mounting, Strapdown};

/// The outlier check applies within this of the last measured epoch, ns.
const OUTLIER_RECENT_NS: i64 = 2_000_000_000;
/// Shortest rest averaged for levelling and the initial gyro biases, s of IMU samples (100
/// samples at 100 Hz; a 5 Hz IMU needs as long, not 20 s), and the fewest samples.
pub const LEVEL_MIN_S: f64 = 1.0;
/// See [`LEVEL_MIN_S`].
pub const LEVEL_MIN_SAMPLES: usize = 5;
/// Prior sigma of the tilts after levelling in motion, rad: a window's mean specific force is
/// off the vertical by the vehicle's mean horizontal acceleration over g (1 m/s² ≈ 6°).
pub const MOTION_TILT_SIGMA_RAD: f64 = 5.0 * DEG;
/// Prior sigma of the gyro biases without a rest to measure them, rad/s (a MEMS gyro's
/// turn-on bias, up to about 1°/s).
pub const MOTION_GYRO_BIAS_SIGMA_RADPS: f64 = 0.5 * DEG;

/// IMUs sampled slower than this (Hz) are integrated with the trapezoidal rule (the mean
/// of the interval's two end samples), faster ones with the earlier sample held: on the real
/// drive (100 Hz) the trapezoid cost 0.02° of smoothed heading, on the 50 Hz flight it made no
/// difference, on the simulated 10 Hz fixed-wing it matters (docs/vehicles.md).
const TRAPEZOID_MIN_RATE_HZ: f64 = 40.0;

/// Fast straight epochs compared before deciding whether the vehicle points where it moves.
const NH_EPOCHS: usize = 40;
/// It does when its heading and the GNSS course differ by less than this RMS over them, deg
/// (a car: 0.3°; a multirotor flying sideways: tens of degrees; a fixed-wing: its crab).
const NH_MAX_RMS_DEG: f64 = 5.0;

/// Does the vehicle point where it moves (a car: non-holonomic)?
#[derive(Clone, Copy, Debug, PartialEq)]
enum PointsWhereItMoves {
    /// Not known yet: heading − course so far on fast straight epochs (count, sum of squares
    /// deg²).
    Unknown(usize, f64),
    Yes,
    No,
}

impl PointsWhereItMoves {
    /// The decision after one more fast straight epoch with heading − course `d_deg`: made
    /// after NH_EPOCHS of them, from their RMS.
    fn with(self, d_deg: f64) -> Self {
        match self {
            PointsWhereItMoves::Unknown(n, sum) if n + 1 >= NH_EPOCHS => {
                if ((sum + d_deg * d_deg) / (n + 1) as f64).sqrt() <= NH_MAX_RMS_DEG {
                    PointsWhereItMoves::Yes
                } else {
                    PointsWhereItMoves::No
                }
            }
            PointsWhereItMoves::Unknown(n, sum) => {
                PointsWhereItMoves::Unknown(n + 1, sum + d_deg * d_deg)
            }
            decided => decided,
        }
    }
}

/// The GNSS course over ground of `g`, deg clockwise from north.
fn course_deg(g: &GnssSample) -> f64 {
    g.velocity_east_mps.atan2(g.velocity_north_mps).to_degrees()
}

/// Where the software DG is.
enum Phase {
    /// Waiting for rest (or motion) to level.
    Levelling,
    /// Levelled; the yaw bank is weighing headings.
    Acquiring(Box<YawBank>),
    /// Levelled; waiting for a steady course (course alignment).
    Course(Box<Mech>),
    /// Heading known: making epochs.
    Aligned(Box<Mech>),
}

/// Samples averaged at rest: (specific force sum, rate sum, count).
#[derive(Clone, Copy, Debug, Default)]
struct Level {
    f: Vector3<f64>,
    w: Vector3<f64>,
    n: usize,
    /// Times of the first and the latest sample averaged, ns.
    first_ns: Option<i64>,
    last_ns: i64,
}

impl Level {
    /// Enough rest averaged: LEVEL_MIN_SAMPLES and LEVEL_MIN_S of samples (n intervals of the
    /// mean spacing).
    fn enough(&self) -> bool {
        let Some(first) = self.first_ns else {
            return false;
        };
        let n = self.n as f64;
        let span_s = ns_to_s(self.last_ns - first) * n / (n - 1.0).max(1.0);
        self.n >= LEVEL_MIN_SAMPLES && span_s >= LEVEL_MIN_S - 1e-6
    }
}

/// The software DG.
pub struct SoftwareDg {
    settings: SoftwareDgSettings,
    /// The error model, for the yaw bank's filters.
    ins: Ins,
    /// GNSS velocity sigma for records without one, m/s.
    default_velocity_sigma_mps: f64,
    mounting: Mounting,
    mounting_fixed: bool,
    /// The mounting in use came from /tf_static (so a later one may replace it).
    mounting_from_tf: bool,
    rest: RestDetector,
    level: Level,
    phase: Phase,
    /// The previous sample in base_link: (time ns, rate rad/s, specific force m/s²).
    previous: Option<(i64, Vector3<f64>, Vector3<f64>)>,
    latest_gnss: Option<GnssSample>,
    /// When the next coast epoch is due.
    coast: CoastClock,
    /// A coast epoch due at this IMU sample time, ns, made when the next sample comes.
    coast_due_ns: Option<i64>,
    ready: VecDeque<Epoch>,
    counts: SourceCounts,
    /// Time of the last measured epoch, ns.
    last_measured_ns: Option<i64>,
    /// The last GNSS position used as a measurement (its epoch's nav: time, position and
    /// velocity), and the positions rejected since.
    last_position: Option<(i64, dgkf_core::NavState)>,
    positions_rejected_in_a_row: usize,
    /// Course rate between the two latest GNSS records, deg/s (None: not known yet).
    course_rate_degps: Option<f64>,
    /// The start of the current rest period, ns.
    rest_since_ns: Option<i64>,
    /// The main filter's prior at its first epoch (the yaw bank's winner's), column-major.
    prior: Option<Vec<f64>>,
    /// Found from the log: the GNSS course aids the heading only on a vehicle that points
    /// where it moves.
    points_where_it_moves: PointsWhereItMoves,
    /// An IMU gap longer than `max_imu_gap_s` after the heading was found: (last sample
    /// before it, the sample after it), ns.
    imu_gap_ns: Option<(i64, i64)>,
}

/// Is `g` an outlier? A GNSS velocity further than `[imu] outlier_velocity_mps` from `m`'s
/// mechanisation, within a few seconds of the last measured epoch (so not after an outage, when
/// the mechanisation may have drifted) and once `m` has been measured at all (`measured`): no
/// epoch (coasting continues); the caller counts it.
fn is_outlier(
    settings: &SoftwareDgSettings,
    last_measured_ns: Option<i64>,
    m: &Mech,
    g: &GnssSample,
    measured: bool,
) -> bool {
    let recent = last_measured_ns.is_some_and(|t| g.time_ns - t <= OUTLIER_RECENT_NS);
    settings
        .outlier_velocity_mps
        .is_some_and(|limit| measured && recent && m.velocity_miss_mps(g, settings) > limit)
}

/// A GNSS position may be this far (m) from where the last one used and the velocities
/// between put it ...
const POSITION_JUMP_M: f64 = 2.0;
/// ... plus this much per second between them (m/s).
const POSITION_DRIFT_MPS: f64 = 0.5;

/// North and east from `a` to `b`, m (a local plane: fine over the few hundred metres between
/// two GNSS records).
fn enu_step_m(a: &dgkf_core::NavState, b: &dgkf_core::NavState) -> (f64, f64) {
    let (r_n, r_e) = dgkf_core::earth::Wgs84::default().radii_m(a.latitude_deg.to_radians());
    let dlon = heading_difference_deg(b.longitude_deg, a.longitude_deg);
    (
        (b.latitude_deg - a.latitude_deg).to_radians() * r_n,
        dlon.to_radians() * r_e * a.latitude_deg.to_radians().cos(),
    )
}
/// Positions rejected in a row before the next re-anchors the mechanisation's position (the
/// receiver's positions moved as a whole).
const POSITION_REJECTIONS_MAX: usize = 8;

impl SoftwareDg {
    /// A software DG with the error model `ins` (the yaw bank's filters use it); its mounting
    /// is `settings.mounting`, else `/tf_static`'s when it comes, else the identity. GNSS
    /// records without a velocity sigma get `default_velocity_sigma_mps`.
    pub fn new(settings: SoftwareDgSettings, ins: Ins, default_velocity_sigma_mps: f64) -> Self {
        SoftwareDg {
            settings,
            ins,
            default_velocity_sigma_mps,
            mounting_fixed: settings.mounting.is_some(),
            mounting_from_tf: false,
            mounting: settings.mounting.unwrap_or_else(Mounting::identity),
            rest: RestDetector::new(settings.rest),
            level: Level::default(),
            phase: Phase::Levelling,
            previous: None,
            latest_gnss: None,
            coast: CoastClock::new(COAST_INTERVAL_NS),
            coast_due_ns: None,
            ready: VecDeque::new(),
            counts: SourceCounts::default(),
            last_measured_ns: None,
            last_position: None,
            positions_rejected_in_a_row: 0,
            course_rate_degps: None,
            rest_since_ns: None,
            prior: None,
            points_where_it_moves: match (settings.course_aid, settings.alignment) {
                (CourseAid::Never, _) => PointsWhereItMoves::No,
                (CourseAid::Always, _) | (CourseAid::Auto, AlignmentMethod::Course) => {
                    PointsWhereItMoves::Yes
                }
                (CourseAid::Auto, AlignmentMethod::YawBank) => PointsWhereItMoves::Unknown(0, 0.0),
            },
            imu_gap_ns: None,
        }
    }

    /// The mounting from `/tf_static` ([`Mounting::from_frames`]), unless fixed by config
    /// or by an earlier one.
    pub fn set_mounting_from_tf(&mut self, mounting: Mounting) {
        // `[mounting]` wins; a later /tf_static replaces an earlier one until the heading is
        // found (tf2's rule; after that the epoch stage refuses a change).
        let replaceable = self.mounting_from_tf && !matches!(self.phase, Phase::Aligned(_));
        if !self.mounting_fixed || replaceable {
            self.mounting = mounting;
            self.mounting_fixed = true;
            self.mounting_from_tf = true;
            // A mounting that arrives late (a /tf_static recorded after the first IMU
            // samples) restarts the levelling, unless the heading is already known.
            if !matches!(self.phase, Phase::Aligned(_)) {
                self.restart_levelling();
                self.previous = None;
            }
        }
    }

    /// Starts the levelling again: nothing averaged, no rest window.
    fn restart_levelling(&mut self) {
        self.level = Level::default();
        self.phase = Phase::Levelling;
        self.rest = RestDetector::new(self.settings.rest);
    }

    fn base(&self, v: [f64; 3]) -> Vector3<f64> {
        self.mounting.to_base(&Vector3::from(v))
    }

    /// Has GNSS stopped? Its speed below `stop_speed_mps`, or below three times its velocity
    /// sigma when that is larger (a noisy receiver's speed at rest is mostly its noise: a
    /// walker's 0.4 m/s receiver read 0.2 m/s at rest half the time). The IMU decides rest; this
    /// only keeps a smooth ride at constant speed from counting.
    fn stopped(&self) -> bool {
        self.latest_gnss
            .is_none_or(|g| gnss_stopped(&g, &self.settings, self.default_velocity_sigma_mps))
    }

    /// Records the rest periods (IMU quiet and GNSS stopped), for the report.
    fn note_rest(&mut self, time_ns: i64, at_rest: bool) {
        match (at_rest, self.rest_since_ns) {
            // The detector has just seen a whole quiet window: the rest began with it.
            (true, None) => {
                let window_ns = s_to_ns(self.settings.rest.window_s);
                self.rest_since_ns = Some(time_ns - window_ns);
            }
            (false, Some(start)) => {
                self.close_rest(start, time_ns);
                self.rest_since_ns = None;
            }
            _ => {}
        }
    }

    /// Ends the rest period `start..end_ns`; one that begins less than the detector's window
    /// after the previous one ended continues it (a single noisy window is not a take-off).
    fn close_rest(&mut self, start: i64, end_ns: i64) {
        let gap_ns = s_to_ns(self.settings.rest.window_s);
        match self.counts.rest_periods_ns.last_mut() {
            Some(last) if start - last.1 < gap_ns => last.1 = end_ns,
            _ => self.counts.rest_periods_ns.push((start, end_ns)),
        }
    }

    fn imu(&mut self, s: &ImuSample) {
        self.coast_if_due(None);
        let (w, f) = (
            self.base(s.angular_velocity_radps),
            self.base(s.linear_acceleration_mps2),
        );
        let quiet = self.rest.push(s.time_ns, w, f);
        let at_rest = quiet && self.stopped();
        self.note_rest(s.time_ns, at_rest);
        if let Phase::Levelling = self.phase {
            self.levelling(s.time_ns, w, f, at_rest);
            self.previous = Some((s.time_ns, w, f));
            return;
        }
        // The interval from the previous sample is mechanised with the mean of its two ends.
        if let Some((t_p, w_p, f_p)) = self.previous {
            let dt = ns_to_s(s.time_ns - t_p);
            if dt >= self.settings.max_imu_gap_s && self.imu_gap(t_p, s.time_ns) {
                self.previous = Some((s.time_ns, w, f));
                return;
            }
            if dt > 0.0 && dt < self.settings.max_imu_gap_s {
                // Below TRAPEZOID_MIN_RATE_HZ the interval's readings are the mean of its two
                // ends (a low-rate, instantaneous IMU loses rotation in turns otherwise); at
                // higher rates the earlier sample is held over the interval.
                let (w_m, f_m) = if dt > 1.0 / TRAPEZOID_MIN_RATE_HZ {
                    ((w_p + w) * 0.5, (f_p + f) * 0.5)
                } else {
                    (w_p, f_p)
                };
                match &mut self.phase {
                    Phase::Acquiring(bank) => bank
                        .mechs()
                        .for_each(|m| m.step(s.time_ns, &w_m, &f_m, dt, quiet)),
                    Phase::Course(m) | Phase::Aligned(m) => {
                        m.step(s.time_ns, &w_m, &f_m, dt, quiet)
                    }
                    Phase::Levelling => {}
                }
            }
        }
        self.previous = Some((s.time_ns, w, f));
        // Coast epochs without GNSS (after alignment): 1 s after the last record, then at the
        // GNSS records' interval. Made when the next sample comes: a GNSS record at this
        // very time (samples of one time come IMU first) is an epoch here instead.
        if matches!(self.phase, Phase::Aligned(_)) && self.coast.due(s.time_ns) {
            self.coast_due_ns = Some(s.time_ns);
        }
    }

    /// The coast epoch due at the last IMU sample, if any, where the mechanisation is (it has
    /// not moved since): before a later sample, or not at all when a GNSS record comes at its
    /// time (`measured_at`: that record's time).
    fn coast_if_due(&mut self, measured_at: Option<i64>) {
        let Some(t) = self.coast_due_ns.take() else {
            return;
        };
        if measured_at.is_some_and(|g| g <= t) {
            return;
        }
        if let Phase::Aligned(m) = &mut self.phase {
            let ctx = EpochContext {
                settings: &self.settings,
                default_velocity_sigma_mps: self.default_velocity_sigma_mps,
                last_imu_ns: Some(t),
                course: None,
            };
            // Where the mechanisation is: no GNSS record to say otherwise.
            let e = m.epoch(t, m.nav(), None, &ctx);
            self.push_epoch(e);
        }
    }

    /// Levelling: averages while at rest, and starts mechanising once the rest ends (at least
    /// LEVEL_MIN_S averaged) or, with no rest, once GNSS has reported and the IMU is busy.
    fn levelling(&mut self, time_ns: i64, w: Vector3<f64>, f: Vector3<f64>, at_rest: bool) {
        if at_rest {
            self.level.f += f;
            self.level.w += w;
            self.level.n += 1;
            self.level.first_ns.get_or_insert(time_ns);
            self.level.last_ns = time_ns;
            return;
        }
        let Some(g) = self.latest_gnss else {
            return;
        };
        let lat = g.latitude_deg.to_radians();
        let (f0, w0, in_motion) = if self.level.enough() {
            let n = self.level.n as f64;
            (self.level.f / n, self.level.w / n, false)
        } else {
            // A rest too short so far that is interrupted for less than a window (one noisy
            // window, GNSS speed noise) may go on: wait before levelling in motion.
            let window_ns = s_to_ns(self.settings.rest.window_s);
            if self.level.first_ns.is_some() && time_ns - self.level.last_ns < window_ns {
                return;
            }
            // No rest (yet): level in motion once a whole window is not quiet.
            match self.rest.mean() {
                Some((_, f_mean)) if self.rest.full() => (f_mean, Vector3::zeros(), true),
                _ => return,
            }
        };
        let Some(q) = level_from_specific_force(&f0, 0.0) else {
            return;
        };
        let sd = Strapdown::new(q, lat, g.longitude_deg.to_radians(), g.altitude_m);
        // At rest the gyros read the Earth rate plus their biases; the heading is not known
        // yet, so only the vertical Earth rate is removed (the horizontal part, ≤ Ω cos φ, is
        // left to the filter's bias prior). In motion the biases are not known at all.
        let bias = if in_motion {
            Vector3::zeros()
        } else {
            w0 - Vector3::new(0.0, 0.0, sd.earth.rate_radps * lat.sin())
        };
        let mut mech = Mech::new(sd, bias, self.settings.velocity_lag_s);
        // The velocity and position start at the latest GNSS record's (in motion the vehicle
        // may be doing 20 m/s: a mechanisation started at rest would make the first
        // innovations that large, and the filters would bend tilts and biases to explain
        // them).
        mech.reset_to_gnss(&g, &self.settings);
        self.counts.levelled_in_motion = in_motion;
        self.phase = match self.settings.alignment {
            AlignmentMethod::Course => Phase::Course(Box::new(mech)),
            AlignmentMethod::YawBank => {
                let mut ins = self.ins;
                if in_motion {
                    ins.params.initial_tilt_sigma_rad = MOTION_TILT_SIGMA_RAD;
                    ins.params.initial_gyro_bias_sigma_radps = MOTION_GYRO_BIAS_SIGMA_RADPS;
                }
                Phase::Acquiring(Box::new(YawBank::new(&mech, &ins, self.settings.bank)))
            }
        };
    }

    /// An IMU gap from `from_ns` to `to_ns` longer than the mechanisation may bridge: before
    /// the heading is found, levelling starts again (returns true: the sample is not
    /// mechanised); after it, the gap (ended by this IMU sample) is kept for the run to end on.
    fn imu_gap(&mut self, from_ns: i64, to_ns: i64) -> bool {
        match self.phase {
            Phase::Levelling | Phase::Acquiring(_) => {
                self.restart_levelling();
                true
            }
            Phase::Course(_) | Phase::Aligned(_) => {
                self.imu_gap_ns.get_or_insert((from_ns, to_ns));
                false
            }
        }
    }

    fn gnss(&mut self, g: &GnssSample) {
        self.coast_if_due(Some(g.time_ns));
        let scaled = GnssSample {
            velocity_sigma_mps: Some(
                g.velocity_sigma_mps
                    .unwrap_or(self.default_velocity_sigma_mps)
                    * self.settings.velocity_sigma_scale,
            ),
            ..*g
        };
        let g = &scaled;
        // GNSS going on while the IMU is silent: the mechanisation stands still, so the record
        // is not used (an IMU that resumes after this ends the run; one that never does only
        // leaves the log's last GNSS records unused).
        if let Some((t_p, _, _)) = self.previous {
            if ns_to_s(g.time_ns - t_p) >= self.settings.max_imu_gap_s {
                if matches!(self.phase, Phase::Course(_) | Phase::Aligned(_)) {
                    self.counts.dropped_in_imu_gap += 1;
                    return;
                }
                self.imu_gap(t_p, g.time_ns);
            }
        }
        let previous = self.latest_gnss.replace(*g);
        let course = course_deg(g);
        // Course rate over the last two records (deg/s); unknown counts as turning.
        let course_rate = previous.and_then(|p| {
            let dt = ns_to_s(g.time_ns - p.time_ns);
            let d = heading_difference_deg(course, course_deg(&p)).abs();
            (dt > 0.0).then(|| d / dt)
        });
        // Steady over the last three records: both rates known and below the limit.
        let steady = match (course_rate, self.course_rate_degps) {
            (Some(now), Some(before)) => {
                now.max(before) < self.settings.align_max_course_rate_degps
            }
            _ => false,
        };
        self.course_rate_degps = course_rate;
        let speed = g.velocity_north_mps.hypot(g.velocity_east_mps);
        let fast_straight = speed > self.settings.align_speed_mps && steady;
        match &self.phase {
            Phase::Levelling => {}
            Phase::Acquiring(_) => self.acquiring(g),
            Phase::Course(_) => {
                if fast_straight {
                    self.align_to_course(g, course, speed);
                } else if let Phase::Course(m) = &mut self.phase {
                    // The course is the heading only when driving straight: wait for speed
                    // and a steady course (while turning, course and heading differ by the
                    // sideslip).
                    m.sd.height_m = g.altitude_m;
                    m.clear_interval();
                }
            }
            Phase::Aligned(_) => self.aligned(g, fast_straight.then_some((course, speed))),
        }
    }

    /// The context an epoch is made in, with `settings` (a copy of the DG's, so that the
    /// phase can be borrowed mutably beside it).
    fn context<'a>(&self, settings: &'a SoftwareDgSettings) -> EpochContext<'a> {
        EpochContext {
            settings,
            default_velocity_sigma_mps: self.default_velocity_sigma_mps,
            last_imu_ns: self.previous.map(|p| p.0),
            course: None,
        }
    }

    /// A GNSS record while the yaw bank looks for the heading.
    fn acquiring(&mut self, g: &GnssSample) {
        let settings = self.settings;
        let ctx = self.context(&settings);
        let Phase::Acquiring(bank) = &mut self.phase else {
            return;
        };
        bank.mechs().for_each(|m| m.sd.height_m = g.altitude_m);
        // Outliers are checked against the most likely member: one that reached every member
        // would shift their velocities and likelihoods alike.
        let measured = bank.updates() > 0;
        if bank
            .best_mech()
            .is_some_and(|m| is_outlier(&settings, self.last_measured_ns, m, g, measured))
        {
            self.counts.outliers_rejected += 1;
            return;
        }
        self.last_measured_ns = Some(g.time_ns);
        match bank.gnss(g, &ctx) {
            Some(a) => {
                self.counts.alignment = Some(Alignment {
                    method: "yaw-bank",
                    time_ns: g.time_ns,
                    heading_sigma_deg: a.heading_sigma_deg,
                    levelled_in_motion: self.counts.levelled_in_motion,
                });
                self.prior = Some(a.prior.as_slice().to_vec());
                self.phase = Phase::Aligned(Box::new(a.mech));
                self.push_epoch(a.epoch);
            }
            None => {
                self.counts.acquisition_best_sigma_deg = Some(bank.best_sigma_deg);
                self.counts.acquisition_updates = (bank.updates, bank.settings.min_updates);
            }
        }
    }

    /// The course alignment on a fast straight record: γ = reading − course, removed from the
    /// platform; the velocity and position integrated with the unknown heading are replaced by
    /// GNSS's.
    fn align_to_course(&mut self, g: &GnssSample, course: f64, speed_mps: f64) {
        let settings = self.settings;
        let ctx = self.context(&settings);
        let Phase::Course(m) = &mut self.phase else {
            return;
        };
        m.sd.height_m = g.altitude_m;
        let gamma = heading_difference_deg(m.sd.heading_deg(), course);
        m.rotate(&Vector3::new(0.0, 0.0, gamma.to_radians()));
        m.reset_to_gnss(g, &settings);
        let e = m.epoch(g.time_ns, g.nav(), Some(g), &ctx);
        // The prior's heading sigma (Ins::initial_covariance_at): the allowance and the
        // course's own noise.
        let sigma_v = g
            .velocity_sigma_mps
            .unwrap_or(self.default_velocity_sigma_mps);
        let heading_sigma_rad = self
            .ins
            .params
            .initial_heading_sigma_rad
            .hypot(sigma_v / speed_mps);
        self.counts.alignment = Some(Alignment {
            method: "course",
            time_ns: g.time_ns,
            heading_sigma_deg: heading_sigma_rad.to_degrees(),
            levelled_in_motion: self.counts.levelled_in_motion,
        });
        if let Phase::Course(m) = std::mem::replace(&mut self.phase, Phase::Levelling) {
            self.phase = Phase::Aligned(m);
        }
        self.last_measured_ns = Some(g.time_ns);
        self.push_epoch(e);
    }

    /// A GNSS record after the alignment; `fast_straight`: (course deg, speed m/s) when the
    /// record is fast and on a steady course.
    fn aligned(&mut self, g: &GnssSample, fast_straight: Option<(f64, f64)>) {
        let settings = self.settings;
        let mut ctx = self.context(&settings);
        let Phase::Aligned(m) = &mut self.phase else {
            return;
        };
        m.sd.height_m = g.altitude_m;
        if let Some((course, speed)) = fast_straight {
            // Heading − course on fast straight epochs decides, once, whether the course aids
            // the heading; from then on it does on every such epoch, with the course's own
            // noise and a sideslip allowance.
            let d = heading_difference_deg(m.sd.heading_deg(), course);
            self.points_where_it_moves = self.points_where_it_moves.with(d);
            if self.points_where_it_moves == PointsWhereItMoves::Yes {
                let sigma_v = g
                    .velocity_sigma_mps
                    .unwrap_or(self.default_velocity_sigma_mps);
                let allowance = self.ins.params.initial_heading_sigma_rad;
                ctx.course = Some((course, allowance.hypot(sigma_v / speed)));
            }
        }
        if is_outlier(&settings, self.last_measured_ns, m, g, true) {
            self.counts.outliers_rejected += 1;
            return;
        }
        self.last_measured_ns = Some(g.time_ns);
        let e = m.epoch(g.time_ns, g.nav(), Some(g), &ctx);
        self.push_epoch(e);
    }

    fn push_epoch(&mut self, mut e: Epoch) {
        // A GNSS position that is not where the last one used and the GNSS velocities between
        // put it is a glitch: its velocity stays.
        if e.gnss.is_some_and(|g| g.position_residual.is_some()) {
            let jumped = self.last_position.as_ref().is_some_and(|(t, last)| {
                let dt_s = ns_to_s(e.time_ns - t).max(0.0);
                let (dn, de) = enu_step_m(last, &e.nav);
                let [ve0, vn0, _] = last.velocity_enu_mps;
                let [ve1, vn1, _] = e.nav.velocity_enu_mps;
                let (pn, pe) = (0.5 * (vn0 + vn1) * dt_s, 0.5 * (ve0 + ve1) * dt_s);
                (dn - pn).hypot(de - pe) > POSITION_JUMP_M + POSITION_DRIFT_MPS * dt_s
            });
            if jumped && self.positions_rejected_in_a_row < POSITION_REJECTIONS_MAX {
                self.positions_rejected_in_a_row += 1;
                self.counts.position_outliers += 1;
                if let Some(g) = e.gnss.as_mut() {
                    g.position_residual = None;
                }
            } else if jumped {
                // Many in a row: the receiver's positions moved as a whole (a datum or
                // correction-service change). The mechanisation moves with them, not through
                // the filter: a residual that size, fused, would pull the attitude.
                let residual = e.gnss.as_mut().and_then(|g| g.position_residual.take());
                if let (Some(r), Phase::Aligned(m)) = (residual, &mut self.phase) {
                    m.shift_position_m(r.north_m, r.east_m);
                }
                self.positions_rejected_in_a_row = 0;
                self.last_position = Some((e.time_ns, e.nav));
            } else {
                self.positions_rejected_in_a_row = 0;
                self.last_position = Some((e.time_ns, e.nav));
            }
        }
        self.counts.position_updates +=
            usize::from(e.gnss.is_some_and(|g| g.position_residual.is_some()));
        if e.measured() {
            self.coast.measured(e.time_ns);
        } else {
            self.coast.coasted(e.time_ns);
        }
        self.ready.push_back(e);
    }
}

impl EpochSource for SoftwareDg {
    fn imu_gap_ns(&self) -> Option<(i64, i64)> {
        self.imu_gap_ns
    }
    fn push(&mut self, sample: &Sample) {
        match sample {
            Sample::Imu(s) => self.imu(s),
            Sample::Gnss(g) => {
                self.counts.gnss_received += 1;
                self.gnss(g)
            }
            _ => {}
        }
    }
    fn pop(&mut self) -> Option<Epoch> {
        self.ready.pop_front()
    }
    fn finish(&mut self) -> SourceCounts {
        if let (Some(start), Some((t, _, _))) = (self.rest_since_ns.take(), self.previous) {
            self.close_rest(start, t);
        }
        std::mem::take(&mut self.counts)
    }
    fn tf_mounting(&mut self, mounting: Mounting) {
        self.set_mounting_from_tf(mounting);
    }
    fn feedback(&mut self, x: &[f64]) {
        if let Phase::Aligned(m) = &mut self.phase {
            m.feedback(x);
        }
    }
    fn closed_loop(&self) -> bool {
        true
    }
    fn take_prior(&mut self) -> Option<Vec<f64>> {
        self.prior.take()
    }
}
