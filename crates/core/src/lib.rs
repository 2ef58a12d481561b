//! What every dgkf stage shares: the one Earth model ([`earth`]), units and angle helpers
//! ([`units`]), and the typed [`Epoch`] that flows from an epoch source (the hardware-DG
//! assembler or the software DG) through the estimator to the writer.
//!
//! Conventions: the platform (navigation) frame is ENU (x east, y north, z up); headings are
//! degrees clockwise from north; every quantity carries its unit in its name; times are sensor
//! times in integer nanoseconds, converted to seconds only where arithmetic needs them
//! ([`units::seconds`]).

#![deny(missing_docs)]

pub mod earth;
pub mod epoch;
pub mod units;

pub use epoch::{
    DgReading, EastChannel, Epoch, GnssMeasurement, HeadingAid, NavState, Platform,
    PositionResidual, ZeroRate,
};
