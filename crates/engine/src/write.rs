//! The write stage: what the writer thread is asked to write, and how each epoch becomes
//! the output channels' messages.

use dgkf_core::earth::Spherical;
use dgkf_core::units::{wrap_heading_deg, RAD2ARCMIN, RAD2DEG};
use dgkf_core::{Epoch, NavState};
use dgkf_reader::samples::Skipped;

use crate::channel::Weigh;
use dgkf_writer::messages::{self, Heading, Time};
use dgkf_writer::{AtomicFile, McapOut, OwnIds, WriteError};

/// The corrected heading `raw − γ̂` (deg, in [0, 360)) — the one formula behind the heading
/// channels and the truth metrics.
pub(crate) fn corrected_heading_deg(raw_heading_deg: f64, gamma_rad: f64) -> f64 {
    wrap_heading_deg(raw_heading_deg - gamma_rad * RAD2DEG)
}

/// What the output records carry of an epoch beside its estimate: the DG's raw heading, where
/// the vehicle was, whether GNSS measured it, and the true heading when the log has one. The
/// smoother's tape stores it with each epoch ([`Track::to_tape`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Track {
    pub(crate) raw_heading_deg: f64,
    pub(crate) nav: NavState,
    pub(crate) measured: bool,
    pub(crate) truth_heading_deg: Option<f64>,
    pub(crate) reference_heading_deg: Option<f64>,
}

impl Track {
    /// f64s per track on the smoother's tape.
    pub(crate) const LEN: usize = 10;

    pub(crate) fn of(e: &Epoch) -> Self {
        Track {
            raw_heading_deg: e.dg.heading_deg,
            nav: e.nav,
            measured: e.measured(),
            truth_heading_deg: e.truth_heading_deg,
            reference_heading_deg: e.reference_heading_deg,
        }
    }

    /// The tape's encoding: raw heading, latitude, longitude, altitude, velocity east, north,
    /// up, 1/0 for measured/coast, true heading or NaN, reference heading or NaN.
    pub(crate) fn to_tape(self) -> [f64; Self::LEN] {
        let n = &self.nav;
        let [ve, vn, vu] = n.velocity_enu_mps;
        [
            self.raw_heading_deg,
            n.latitude_deg,
            n.longitude_deg,
            n.altitude_m,
            ve,
            vn,
            vu,
            if self.measured { 1.0 } else { 0.0 },
            self.truth_heading_deg.unwrap_or(f64::NAN),
            self.reference_heading_deg.unwrap_or(f64::NAN),
        ]
    }

    /// Decodes [`Track::to_tape`].
    pub(crate) fn from_tape(a: &[f64; Self::LEN]) -> Self {
        Track {
            raw_heading_deg: a[0],
            nav: NavState {
                latitude_deg: a[1],
                longitude_deg: a[2],
                altitude_m: a[3],
                velocity_enu_mps: [a[4], a[5], a[6]],
            },
            measured: a[7] != 0.0,
            truth_heading_deg: (!a[8].is_nan()).then_some(a[8]),
            reference_heading_deg: (!a[9].is_nan()).then_some(a[9]),
        }
    }
}

pub(crate) struct Channels {
    pub(crate) fwd_heading: u16,
    pub(crate) fwd_state: u16,
    pub(crate) innovation: u16,
    pub(crate) location: u16,
    pub(crate) pose: u16,
    pub(crate) tf: u16,
    pub(crate) log: u16,
    pub(crate) smoothed: Option<(u16, u16)>,
}

/// Writes the output channels of one epoch.
pub(crate) struct Out<'p> {
    pub(crate) mcap: McapOut<AtomicFile>,
    pub(crate) ch: Channels,
    pub(crate) origin: Option<[f64; 3]>,
    pub(crate) input_name: &'p str,
}

impl<'p> Out<'p> {
    /// The output file (written to a temporary name until committed) and its channels.
    pub(crate) fn create(
        output: &std::path::Path,
        input_name: &'p str,
        smooth: bool,
    ) -> Result<Self, WriteError> {
        let mut mcap = McapOut::with_ids(AtomicFile::create(output)?, OwnIds::Reserved)?;
        let ch = Channels {
            fwd_heading: mcap.channel("/dgkf/forward/heading", "dgkf.Heading")?,
            fwd_state: mcap.channel("/dgkf/forward/state", "dgkf.ErrorState")?,
            innovation: mcap.channel("/dgkf/innovation", "dgkf.Innovation")?,
            location: mcap.channel("/dgkf/location", "foxglove.LocationFix")?,
            pose: mcap.channel("/dgkf/pose", "foxglove.PoseInFrame")?,
            tf: mcap.channel("/dgkf/tf", "foxglove.FrameTransform")?,
            log: mcap.channel("/dgkf/log", "foxglove.Log")?,
            smoothed: if smooth {
                Some((
                    mcap.channel("/dgkf/smoothed/heading", "dgkf.Heading")?,
                    mcap.channel("/dgkf/smoothed/state", "dgkf.ErrorState")?,
                ))
            } else {
                None
            },
        };
        Ok(Out {
            mcap,
            ch,
            origin: None,
            input_name,
        })
    }

    /// The heading and state records of an estimate on `channels`; returns the heading.
    pub(crate) fn heading_and_state<const N: usize>(
        &mut self,
        channels: (u16, u16),
        est: &Estimated<N>,
        gamma_index: usize,
    ) -> Result<f64, WriteError> {
        let (time_ns, est_x, est_sigma) = (est.time_ns, &est.x, &est.sigma);
        let raw_heading_deg = est.track.raw_heading_deg;
        let t = Time::from_ns(time_ns);
        let log_ns = time_ns.max(0) as u64;
        let gamma = est_x[gamma_index];
        let heading_deg = corrected_heading_deg(raw_heading_deg, gamma);
        let heading_sigma_deg = est_sigma[gamma_index] * RAD2DEG;
        self.mcap.json(
            channels.0,
            log_ns,
            &Heading {
                timestamp: t,
                heading_deg,
                heading_sigma_deg,
                heading_minus_sigma_deg: heading_deg - heading_sigma_deg,
                heading_plus_sigma_deg: heading_deg + heading_sigma_deg,
                raw_heading_deg,
                gamma_arcmin: gamma * RAD2ARCMIN,
            },
        )?;
        self.mcap.json(
            channels.1,
            log_ns,
            &messages::ErrorState {
                timestamp: t,
                x: est_x,
                sigma: est_sigma,
            },
        )?;
        Ok(heading_deg)
    }

    /// Takes the first measured epoch's fix as the origin of `/dgkf/pose`.
    pub(crate) fn note_origin(&mut self, track: &Track) {
        if track.measured && self.origin.is_none() {
            let n = &track.nav;
            self.origin = Some([n.latitude_deg, n.longitude_deg, n.altitude_m]);
        }
    }

    /// Location and pose of a measured epoch (a coast epoch has no GNSS fix: none written);
    /// the pose in metres east, north and up of the origin ([`Out::note_origin`]).
    pub(crate) fn location_and_pose(
        &mut self,
        time_ns: i64,
        heading_deg: f64,
        track: &Track,
    ) -> Result<(), WriteError> {
        if !track.measured {
            return Ok(());
        }
        let t = Time::from_ns(time_ns);
        let log_ns = time_ns.max(0) as u64;
        let heading = heading_deg.to_radians();
        let n = &track.nav;
        let (lat, lon, alt) = (n.latitude_deg, n.longitude_deg, n.altitude_m);
        let fix = messages::LocationFix {
            timestamp: t,
            frame_id: "gnss",
            latitude: lat,
            longitude: lon,
            altitude: alt,
            position_covariance: [0.0; 9],
            position_covariance_type: 0,
            heading,
            velocity: messages::Vector3 {
                x: n.velocity_enu_mps[0],
                y: n.velocity_enu_mps[1],
                z: n.velocity_enu_mps[2],
            },
        };
        self.mcap.json(self.ch.location, log_ns, &fix)?;
        let o = *self.origin.get_or_insert([lat, lon, alt]);
        // Local ENU about the log's first fix (flat-Earth, metres).
        let position = messages::Vector3 {
            x: (lon - o[1]).to_radians() * o[0].to_radians().cos() * Spherical::DEFAULT.radius_m,
            y: (lat - o[0]).to_radians() * Spherical::DEFAULT.radius_m,
            z: alt - o[2],
        };
        let orientation = messages::enu_orientation(heading);
        let pose = messages::PoseInFrame {
            timestamp: t,
            frame_id: "enu",
            pose: messages::Pose {
                position,
                orientation,
            },
        };
        self.mcap.json(self.ch.pose, log_ns, &pose)?;
        // The same as a transform enu → base_link, for a 3D view that follows the vehicle
        // (an input's /tf_static hangs the IMU's frame below base_link).
        let tf = messages::FrameTransform {
            timestamp: t,
            parent_frame_id: "enu",
            child_frame_id: "base_link",
            translation: position,
            rotation: orientation,
        };
        self.mcap.json(self.ch.tf, log_ns, &tf)
    }

    pub(crate) fn log_skipped(&mut self, s: &Skipped) -> Result<(), WriteError> {
        let text = format!("skipped a record on {}: {}", s.topic, s.reason);
        self.mcap.json(
            self.ch.log,
            s.log_time_ns,
            &messages::Log {
                timestamp: Time::from_ns(s.log_time_ns.min(i64::MAX as u64) as i64),
                level: 3,
                message: &text,
                name: "dgkf",
                file: self.input_name,
                line: 0,
            },
        )
    }
}

/// What the writer thread is asked to write.
pub(crate) enum OutRecord<const N: usize, const M: usize> {
    /// An input message to copy through.
    Copy(dgkf_reader::RawMessage),
    /// An input chunk to copy through as it is.
    Chunk(Box<dgkf_reader::InputChunk>),
    /// A skipped input record, for /dgkf/log.
    Skipped(Skipped),
    /// A forward epoch (heading, state, innovation, and location/pose when it is the best).
    Forward {
        est: Estimated<N>,
        /// The update (None for a coast epoch).
        update: Option<UpdateRecord<M>>,
        best: bool,
    },
    /// A smoothed epoch (heading, state, location, pose).
    Smoothed(Estimated<N>),
}

/// A measurement update to write on /dgkf/innovation.
#[derive(Clone, Copy)]
pub(crate) struct UpdateRecord<const M: usize> {
    pub(crate) innovation: [f64; M],
    pub(crate) nis: f64,
    /// The gate rejected it at its epoch.
    pub(crate) rejected: bool,
    /// The gate's NIS threshold it met (None: no gate applied).
    pub(crate) gate_nis: Option<f64>,
    /// Rejected, then used late: the look-ahead gate found the updates after it agreed.
    pub(crate) reinstated: bool,
}

/// An estimate to write: the state and its sigma at an epoch, with the epoch's track.
pub(crate) struct Estimated<const N: usize> {
    pub(crate) time_ns: i64,
    pub(crate) x: [f64; N],
    pub(crate) sigma: [f64; N],
    pub(crate) track: Track,
}

impl<const N: usize, const M: usize> Weigh for OutRecord<N, M> {
    fn bytes(&self) -> usize {
        match self {
            OutRecord::Copy(m) => m.data.len(),
            OutRecord::Chunk(c) => c.record.len(),
            _ => 0,
        }
    }
}

pub(crate) fn write_loop<const N: usize, const M: usize>(
    mut out: Out<'_>,
    rx: std::sync::mpsc::Receiver<Vec<OutRecord<N, M>>>,
    gamma_index: usize,
) -> Result<Out<'_>, WriteError> {
    for batch in rx {
        for r in batch {
            match r {
                OutRecord::Copy(m) => out.mcap.copy(
                    &m.channel,
                    m.sequence,
                    m.log_time_ns,
                    m.publish_time_ns,
                    &m.data,
                )?,
                OutRecord::Chunk(c) => out.mcap.copy_chunk(c)?,
                OutRecord::Skipped(s) => out.log_skipped(&s)?,
                OutRecord::Forward { est, update, best } => {
                    // Forward records come in time order, before any smoothed one: the first
                    // measured one is the log's first fix, the poses' origin in every mode.
                    out.note_origin(&est.track);
                    let channels = (out.ch.fwd_heading, out.ch.fwd_state);
                    let heading = out.heading_and_state(channels, &est, gamma_index)?;
                    if let Some(u) = update {
                        out.mcap.json(
                            out.ch.innovation,
                            est.time_ns.max(0) as u64,
                            &messages::Innovation {
                                timestamp: Time::from_ns(est.time_ns),
                                innovation: &u.innovation,
                                nis: u.nis,
                                rejected: u.rejected,
                                gate_nis: u.gate_nis,
                                reinstated: u.reinstated,
                            },
                        )?;
                    }
                    if best {
                        out.location_and_pose(est.time_ns, heading, &est.track)?;
                    }
                }
                OutRecord::Smoothed(est) => {
                    let channels = out
                        .ch
                        .smoothed
                        .expect("smoothed records only when smoothing");
                    let heading = out.heading_and_state(channels, &est, gamma_index)?;
                    out.location_and_pose(est.time_ns, heading, &est.track)?;
                }
            }
        }
    }
    Ok(out)
}
