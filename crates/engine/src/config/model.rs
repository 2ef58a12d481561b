//! `[model]`: the model kind and the Earth's constants, defaults from [`DgParams::default`].

use dgkf_filter::dg9::DgParams;
use dgkf_filter::kind::ModelKind;
use serde::{Deserialize, Serialize};

/// `[model]`.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelSection {
    /// The model: `dg9` (the seed paper's 9-state model), `dg9-consistent`, `dg15` and
    /// `dg15-consistent` (with the east channel), `ins` (strapdown IMU logs).
    pub kind: ModelKind,
    /// Gravity, m/s².
    pub gravity_mps2: f64,
    /// Earth radius, m.
    pub earth_radius_m: f64,
    /// Earth rotation rate, rad/s.
    pub earth_rate_radps: f64,
}

impl Default for ModelSection {
    fn default() -> Self {
        let p = DgParams::default();
        ModelSection {
            kind: ModelKind::default(),
            gravity_mps2: p.gravity_mps2,
            earth_radius_m: p.earth_radius_m,
            earth_rate_radps: p.earth_rate_radps,
        }
    }
}
