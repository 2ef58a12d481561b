//! The typed epoch: what an epoch source (the hardware-DG assembler, the software DG) hands
//! the estimator at one GNSS time — or at a coast time inside an outage — and what the writer
//! and the report read back. One representation per quantity: time in ns, angles in the unit
//! their name says, optional things as `Option`.

use nalgebra::Matrix3;

/// The DG's reading at an epoch (a hardware DG's record interpolated at the epoch, or the
/// software DG's virtual one).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DgReading {
    /// Heading reading, deg clockwise from north in [0, 360).
    pub heading_deg: f64,
    /// Horizontal-correction accelerometer along H, m/s².
    pub accel_mps2: f64,
    /// Horizontal-correction integrator output (north velocity along H), m/s.
    pub velocity_mps: f64,
    /// Control applied by the device: `[beta rad/s, gamma rad/s, velocity m/s²]` (zero when
    /// absent).
    pub control: [f64; 3],
    /// The east channel, when the DG has one.
    pub east: Option<EastChannel>,
}

/// A DG's east channel: the accelerometer and integrator along the horizontal axis orthogonal
/// to H (`accel_east_mps2`, `velocity_east_mps` in dgkf.DirectionalGyro).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EastChannel {
    /// Accelerometer output, m/s².
    pub accel_mps2: f64,
    /// Integrator output (east velocity along that axis), m/s.
    pub velocity_mps: f64,
}

/// Where the vehicle is and how it moves at the epoch: the GNSS fix's values at a measured
/// epoch; at a coast epoch the best there is without one — the last fix's, held, for a
/// hardware DG (the model needs a latitude and a velocity to propagate), the mechanisation's
/// position and horizontal velocity for the software DG.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NavState {
    /// Geodetic latitude, deg.
    pub latitude_deg: f64,
    /// Longitude, deg.
    pub longitude_deg: f64,
    /// Altitude, m.
    pub altitude_m: f64,
    /// Velocity (east, north, up), m/s.
    pub velocity_enu_mps: [f64; 3],
}

impl NavState {
    /// North velocity, m/s.
    pub fn velocity_north_mps(&self) -> f64 {
        self.velocity_enu_mps[1]
    }
    /// East velocity, m/s.
    pub fn velocity_east_mps(&self) -> f64 {
        self.velocity_enu_mps[0]
    }
    /// Latitude, rad.
    pub fn latitude_rad(&self) -> f64 {
        self.latitude_deg.to_radians()
    }
}

/// The GNSS measurement of a measured epoch.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GnssMeasurement {
    /// North velocity, m/s.
    pub velocity_north_mps: f64,
    /// East velocity, m/s.
    pub velocity_east_mps: f64,
    /// One-sigma noise of each velocity component, m/s (the record's own, else the configured
    /// default).
    pub velocity_sigma_mps: f64,
    /// A GNSS position measurement (strapdown models): mechanised minus GNSS position.
    pub position_residual: Option<PositionResidual>,
}

/// Mechanised minus GNSS position, on the platform's horizontal axes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PositionResidual {
    /// North, m.
    pub north_m: f64,
    /// East, m.
    pub east_m: f64,
    /// One-sigma noise of each component, m.
    pub sigma_m: f64,
}

/// A zero-angular-rate update while stopped: the z gyro's residual (measured minus the Earth
/// rate, after the current bias correction) and its sigma.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ZeroRate {
    /// Residual, rad/s.
    pub residual_radps: f64,
    /// One-sigma noise, rad/s.
    pub sigma_radps: f64,
}

/// A heading measurement: the DG's heading reading minus an independent heading (the GNSS
/// course, on a vehicle found to point where it moves), and its sigma.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HeadingAid {
    /// Reading minus the aiding heading, rad.
    pub residual_rad: f64,
    /// One-sigma noise, rad.
    pub sigma_rad: f64,
}

/// A strapdown platform (the software DG's): what the strapdown models read beyond the DG.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Platform {
    /// Body (FLU) → platform (ENU) rotation `C_nb`.
    pub body_to_platform: Matrix3<f64>,
    /// A zero-angular-rate update (measured epochs while stopped).
    pub zero_rate: Option<ZeroRate>,
    /// First epoch only: the body → platform rotation at the end of levelling
    /// (heading-corrected like the platform), which ties the initial tilt errors to the
    /// accelerometer biases.
    pub levelled_attitude: Option<Matrix3<f64>>,
    /// A heading measurement from the GNSS course (non-holonomic vehicles, fast and straight).
    pub heading_aid: Option<HeadingAid>,
}

/// One epoch.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Epoch {
    /// Sensor time, ns (of the GNSS record; of the DG or IMU sample at a coast epoch).
    pub time_ns: i64,
    /// The navigation state at the epoch.
    pub nav: NavState,
    /// The GNSS measurement; `None` at a coast epoch (predict only).
    pub gnss: Option<GnssMeasurement>,
    /// The DG's reading.
    pub dg: DgReading,
    /// Vehicle horizontal acceleration (east, north), m/s², for the consistent-form models:
    /// the mechanisation's specific force (the mean over the interval ending at this epoch),
    /// or filtered GNSS velocity differences for a hardware DG.
    pub accel_en_mps2: [f64; 2],
    /// The strapdown platform (software DG epochs only).
    pub platform: Option<Platform>,
    /// True heading from the log's `/truth`, deg, when it has one.
    pub truth_heading_deg: Option<f64>,
    /// The on-board estimator's heading (px4 VehicleAttitude, or an Imu orientation with a
    /// valid covariance), deg, when the log carries one.
    pub reference_heading_deg: Option<f64>,
}

impl Epoch {
    /// A measured epoch at an operating point (observability, tests): at `latitude_deg`,
    /// moving at (north, east) `velocity_ne_mps` as GNSS measures it with `sigma_mps`, the DG
    /// reading zero.
    pub fn at_operating_point(
        latitude_deg: f64,
        velocity_ne_mps: [f64; 2],
        sigma_mps: f64,
    ) -> Epoch {
        let [north, east] = velocity_ne_mps;
        Epoch {
            nav: NavState {
                latitude_deg,
                velocity_enu_mps: [east, north, 0.0],
                ..Default::default()
            },
            gnss: Some(GnssMeasurement {
                velocity_north_mps: north,
                velocity_east_mps: east,
                velocity_sigma_mps: sigma_mps,
                position_residual: None,
            }),
            ..Default::default()
        }
    }

    /// The GNSS measurement of a measured epoch (operating points and tests; the filter
    /// itself matches on [`Epoch::gnss`]).
    ///
    /// # Panics
    /// At a coast epoch.
    pub fn measured_gnss(&self) -> &GnssMeasurement {
        self.gnss.as_ref().expect("a measured epoch")
    }

    /// Is this a measured epoch (not a coast one)?
    pub fn measured(&self) -> bool {
        self.gnss.is_some()
    }
}

/// DG records further apart than this are not interpolated across, ns.
pub const MAX_DG_GAP_NS: i64 = 1_000_000_000;
/// With no GNSS record for this long, coast (predict-only) epochs are made (at DG record or
/// IMU sample times), ns; after the first, at the log's GNSS record interval ([`CoastClock`]),
/// at most this.
pub const COAST_INTERVAL_NS: i64 = 1_000_000_000;

/// When an epoch source makes its next coast epoch: an outage's length (normally
/// [`COAST_INTERVAL_NS`]) after the last measured epoch, then every GNSS record interval, so
/// that the heading track keeps the rate it had through an outage: at one epoch a second, a
/// reader interpolating the heading between them in a turn would see errors the filter does
/// not make. The interval is the median of the last [`COAST_INTERVALS`] between measured
/// epochs shorter than an outage (one odd pair of records does not set it), and at least a
/// fiftieth of the outage's length (20 ms: coast epochs at 50 Hz at most).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoastClock {
    /// No GNSS record for this long is an outage, ns.
    outage_ns: i64,
    /// The last epoch, ns, and whether it was measured.
    last: Option<(i64, bool)>,
    /// The last measured epoch, ns.
    last_measured_ns: Option<i64>,
    /// The last intervals between two measured epochs, ns, oldest overwritten first.
    intervals_ns: [i64; COAST_INTERVALS],
    /// How many of `intervals_ns` are filled.
    intervals: usize,
}

/// Intervals between measured epochs whose median sets the coast epochs' interval.
pub const COAST_INTERVALS: usize = 5;

impl CoastClock {
    /// A clock for which no GNSS record for `outage_ns` is an outage.
    pub fn new(outage_ns: i64) -> Self {
        CoastClock {
            outage_ns,
            last: None,
            last_measured_ns: None,
            intervals_ns: [0; COAST_INTERVALS],
            intervals: 0,
        }
    }

    /// A measured epoch at `time_ns`.
    pub fn measured(&mut self, time_ns: i64) {
        if let Some(t) = self.last_measured_ns {
            let interval = time_ns - t;
            if interval > 0 && interval < self.outage_ns {
                self.intervals_ns[self.intervals % COAST_INTERVALS] = interval;
                self.intervals += 1;
            }
        }
        self.last_measured_ns = Some(time_ns);
        self.last = Some((time_ns, true));
    }

    /// A coast epoch at `time_ns`.
    pub fn coasted(&mut self, time_ns: i64) {
        self.last = Some((time_ns, false));
    }

    /// Is a coast epoch due at `time_ns` (none before the first measured epoch)?
    pub fn due(&self, time_ns: i64) -> bool {
        let Some((last_ns, measured)) = self.last else {
            return false;
        };
        let wait_ns = match self.gnss_interval_ns() {
            Some(i) if !measured => i.max(self.outage_ns / 50),
            _ => self.outage_ns,
        };
        time_ns.saturating_sub(last_ns) >= wait_ns
    }

    /// The median of the intervals seen, ns (the upper one of an even count).
    fn gnss_interval_ns(&self) -> Option<i64> {
        let n = self.intervals.min(COAST_INTERVALS);
        let mut seen = self.intervals_ns;
        let seen = &mut seen[..n];
        seen.sort_unstable();
        seen.get(n / 2).copied()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coast_epochs_keep_the_gnss_rate_once_an_outage_is_seen() {
        let mut c = CoastClock::new(100);
        assert!(!c.due(1_000), "nothing before the first measured epoch");
        c.measured(0);
        c.measured(25);
        assert!(!c.due(124));
        assert!(c.due(125), "an outage: the first coast epoch");
        c.coasted(125);
        assert!(!c.due(149));
        assert!(c.due(150), "then at the GNSS interval");
        c.coasted(150);
        c.measured(160);
        assert!(!c.due(259), "a new measurement: an outage's length again");
        // Intervals as long as an outage are not the GNSS rate: an outage's length then.
        let mut slow = CoastClock::new(100);
        slow.measured(0);
        slow.measured(300);
        slow.coasted(400);
        assert!(!slow.due(499));
        assert!(slow.due(500));
        // One odd pair of records (1 apart) does not set the rate: the median of the last
        // intervals does, and never below a fiftieth of an outage.
        let mut odd = CoastClock::new(100);
        for t in [0, 25, 50, 51, 76] {
            odd.measured(t);
        }
        odd.coasted(176);
        assert!(
            !odd.due(200) && odd.due(201),
            "25, the median of 25, 25, 1, 25"
        );
        let mut fast = CoastClock::new(100);
        for t in [0, 1, 2, 3] {
            fast.measured(t);
        }
        fast.coasted(103);
        assert!(!fast.due(104) && fast.due(105), "at least 2");
    }
}
