//! The write stage: what the writer thread is asked to write, and how each epoch becomes
//! the output channels' messages.

use dgkf_reader::samples::Skipped;
use dgkf_writer::messages::{self, Heading, Time};
use dgkf_writer::{AtomicFile, McapOut, WriteError};

pub(crate) const RAD2DEG: f64 = 180.0 / std::f64::consts::PI;

pub(crate) const RAD2ARCMIN: f64 = RAD2DEG * 60.0;

pub(crate) const EARTH_RADIUS_FOR_POSE_M: f64 = 6_371_000.0;

/// The corrected heading `raw − γ̂` (deg, in [0, 360)) — the one formula behind the heading
/// channels and the truth metrics.
pub(crate) fn corrected_heading_deg(raw_heading_deg: f64, gamma_rad: f64) -> f64 {
    (raw_heading_deg - gamma_rad * RAD2DEG).rem_euclid(360.0)
}

/// Numbers carried through the smoother with each epoch.
pub(crate) const AUX: usize = 9;

pub(crate) const AUX_RAW_HEADING: usize = 0;

pub(crate) const AUX_LAT: usize = 1;

pub(crate) const AUX_LON: usize = 2;

pub(crate) const AUX_ALT: usize = 3;

pub(crate) const AUX_VE: usize = 4;

pub(crate) const AUX_VN: usize = 5;

pub(crate) const AUX_VU: usize = 6;

/// 1.0 for a measured epoch, 0.0 for a coast epoch.
pub(crate) const AUX_MEASURED: usize = 7;

/// True heading at the epoch from `/truth`, deg (NaN without truth).
pub(crate) const AUX_TRUTH_HEADING: usize = 8;

pub(crate) struct Channels {
    pub(crate) fwd_heading: u16,
    pub(crate) fwd_state: u16,
    pub(crate) innovation: u16,
    pub(crate) location: u16,
    pub(crate) pose: u16,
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

impl Out<'_> {
    pub(crate) fn heading_and_state<const N: usize>(
        &mut self,
        channels: (u16, u16),
        time_ns: i64,
        est_x: &[f64; N],
        est_sigma: &[f64; N],
        gamma_index: usize,
        raw_heading_deg: f64,
    ) -> Result<f64, WriteError> {
        let t = Time::from_ns(time_ns);
        let log_ns = time_ns.max(0) as u64;
        let gamma = est_x[gamma_index];
        let heading_deg = corrected_heading_deg(raw_heading_deg, gamma);
        self.mcap.json(
            channels.0,
            log_ns,
            &Heading {
                timestamp: t,
                heading_deg,
                heading_sigma_deg: est_sigma[gamma_index] * RAD2DEG,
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

    /// Location and pose of a measured epoch (a coast epoch has no GNSS fix: none written).
    pub(crate) fn location_and_pose(
        &mut self,
        time_ns: i64,
        heading_deg: f64,
        aux: &[f64; AUX],
    ) -> Result<(), WriteError> {
        if aux[AUX_MEASURED] == 0.0 {
            return Ok(());
        }
        let t = Time::from_ns(time_ns);
        let log_ns = time_ns.max(0) as u64;
        let heading = heading_deg.to_radians();
        let (lat, lon, alt) = (aux[AUX_LAT], aux[AUX_LON], aux[AUX_ALT]);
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
                x: aux[AUX_VE],
                y: aux[AUX_VN],
                z: aux[AUX_VU],
            },
        };
        self.mcap.json(self.ch.location, log_ns, &fix)?;
        let o = *self.origin.get_or_insert([lat, lon, alt]);
        // Local ENU about the first fix (flat-Earth, metres).
        let position = messages::Vector3 {
            x: (lon - o[1]).to_radians() * o[0].to_radians().cos() * EARTH_RADIUS_FOR_POSE_M,
            y: (lat - o[0]).to_radians() * EARTH_RADIUS_FOR_POSE_M,
            z: alt - o[2],
        };
        let pose = messages::PoseInFrame {
            timestamp: t,
            frame_id: "enu",
            pose: messages::Pose {
                position,
                orientation: messages::enu_orientation(heading),
            },
        };
        self.mcap.json(self.ch.pose, log_ns, &pose)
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
        time_ns: i64,
        x: [f64; N],
        sigma: [f64; N],
        /// Innovation, NIS, rejected (None for a coast epoch).
        update: Option<([f64; M], f64, bool)>,
        aux: [f64; AUX],
        best: bool,
    },
    /// A smoothed epoch (heading, state, location, pose).
    Smoothed {
        time_ns: i64,
        x: [f64; N],
        sigma: [f64; N],
        aux: [f64; AUX],
    },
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
                OutRecord::Forward {
                    time_ns,
                    x,
                    sigma,
                    update,
                    aux,
                    best,
                } => {
                    let channels = (out.ch.fwd_heading, out.ch.fwd_state);
                    let heading = out.heading_and_state(
                        channels,
                        time_ns,
                        &x,
                        &sigma,
                        gamma_index,
                        aux[AUX_RAW_HEADING],
                    )?;
                    if let Some((innovation, nis, rejected)) = update {
                        out.mcap.json(
                            out.ch.innovation,
                            time_ns.max(0) as u64,
                            &messages::Innovation {
                                timestamp: Time::from_ns(time_ns),
                                innovation: &innovation,
                                nis,
                                rejected,
                            },
                        )?;
                    }
                    if best {
                        out.location_and_pose(time_ns, heading, &aux)?;
                    }
                }
                OutRecord::Smoothed {
                    time_ns,
                    x,
                    sigma,
                    aux,
                } => {
                    let channels = out
                        .ch
                        .smoothed
                        .expect("smoothed records only when smoothing");
                    let heading = out.heading_and_state(
                        channels,
                        time_ns,
                        &x,
                        &sigma,
                        gamma_index,
                        aux[AUX_RAW_HEADING],
                    )?;
                    out.location_and_pose(time_ns, heading, &aux)?;
                }
            }
        }
    }
    Ok(out)
}
