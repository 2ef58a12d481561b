//! Mechanisation for dgkf: a software directional gyro (DG) from strapdown IMU samples.
//!
//! A hardware DG is a platform whose spin axis H is held level and pointed north by torquing;
//! its horizontal-correction accelerometer and integrator measure along H. A strapdown IMU has
//! no platform: this crate computes one. [`Strapdown`] integrates the body rates into the
//! attitude of the body relative to a *virtual platform* that is kept level and north-pointing
//! by applying the Earth rate and the transport rate (the DG's own "compensation of the
//! trihedron's angular rates"), and integrates the specific force resolved on the platform's
//! north (H) and east axes — the virtual DG's two horizontal-correction integrators. Its heading
//! reading is the body's forward axis measured on the platform.
//!
//! Frames: the platform (navigation) frame is ENU (x east, y north, z up), as in MODEL.md; the
//! body frame is FLU (x forward, y left, z up), as ROS's `base_link`. `C_nb` maps body vectors
//! to the platform. Units: rad, rad/s, m/s, m/s², s.

#![deny(missing_docs)]

pub mod assembler;
pub mod mounting;
pub mod rest;
pub mod scatter;
pub mod software_dg;
pub mod source;
pub mod strapdown;

pub use assembler::{interpolate, Dropped, EpochAssembler};
pub use mounting::{Mounting, TfError, TfMounting};
pub use rest::RestSettings;
pub use software_dg::{AlignmentMethod, BankSettings, CourseAid, SoftwareDg, SoftwareDgSettings};
pub use source::{Alignment, EpochSource, SourceCounts};
pub use strapdown::{level_from_specific_force, Strapdown};
