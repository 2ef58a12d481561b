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
/// With no GNSS record for this long, coast (predict-only) epochs are made at this interval
/// (at DG record or IMU sample times), ns.
pub const COAST_INTERVAL_NS: i64 = 1_000_000_000;
