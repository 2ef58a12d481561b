//! `dgkf observability`: a model's observability at one operating point.

use std::collections::BTreeMap;

use dgkf_core::{Epoch, Platform};
use dgkf_filter::kind::ModelVisitor;
use dgkf_filter::model::Model;
use dgkf_filter::observability::of_model;

use crate::config::Settings;
use crate::report::{named_components, OBS_TOLERANCE};

/// `dgkf observability`: the model's observability at one operating point, as text or JSON.
pub fn observability_text(
    settings: &Settings,
    latitude_deg: f64,
    speed_mps: f64,
    heading_deg: f64,
    accel_east_mps2: f64,
    accel_north_mps2: f64,
    json: bool,
) -> Result<String, dgkf_filter::FilterError> {
    let psi = heading_deg.to_radians();
    let mut e = Epoch::at_operating_point(
        latitude_deg,
        [speed_mps * psi.cos(), speed_mps * psi.sin()],
        settings.default_velocity_sigma_mps,
    );
    e.accel_en_mps2 = [accel_east_mps2, accel_north_mps2];
    // A level platform at the heading (the strapdown model's; the DG models ignore it).
    e.platform = Some(Platform {
        body_to_platform: level_heading(heading_deg),
        zero_rate: None,
        levelled_attitude: None,
        heading_aid: None,
    });
    let name = settings.kind.name();
    let o = settings
        .kind
        .visit(&settings.model_params(), AtOperatingPoint(&e))?;
    let dirs = &o.dirs;
    let names: Vec<&str> = o.states.iter().map(|s| s.0).collect();
    if json {
        let v = serde_json::json!({
            "model": name,
            "latitude_deg": latitude_deg, "speed_mps": speed_mps, "heading_deg": heading_deg,
            "accel_east_mps2": accel_east_mps2, "accel_north_mps2": accel_north_mps2,
            "rank": o.rank, "states_total": names.len(), "tolerance": o.tolerance,
            "scaling": "states scaled by their prior sigmas",
            "singular_values": o.singular_values,
            "states": o.states.iter().map(|(n, ob)| serde_json::json!({"name": n, "observable": ob})).collect::<Vec<_>>(),
            "unobservable_directions": dirs,
        });
        return Ok(format!(
            "{}\n",
            serde_json::to_string_pretty(&v).unwrap_or_default()
        ));
    }
    let mut s = format!(
        "model {name} at latitude {latitude_deg} deg, speed {speed_mps} m/s, heading {heading_deg} deg\n\
         rank {} of {} (states scaled by prior sigmas, singular values <= {:e} x largest are zero)\n",
        o.rank,
        names.len(),
        o.tolerance
    );
    s.push_str("singular values:");
    for v in &o.singular_values {
        s.push_str(&format!(" {v:.3e}"));
    }
    s.push('\n');
    for &(n, ob) in &o.states {
        s.push_str(&format!(
            "  {n:<8} {}\n",
            if ob {
                "observable"
            } else {
                "NOT observable alone"
            }
        ));
    }
    for (i, d) in dirs.iter().enumerate() {
        let parts: Vec<String> = d.iter().map(|(n, v)| format!("{v:+.4} {n}")).collect();
        s.push_str(&format!(
            "unobservable direction {}: {}\n",
            i + 1,
            parts.join(" ")
        ));
    }
    Ok(s)
}

/// The observability of a model at one epoch, named.
struct AtOperatingPoint<'e>(&'e Epoch);

impl ModelVisitor for AtOperatingPoint<'_> {
    type Output = Result<ObsSummary, dgkf_filter::FilterError>;
    fn visit<Mo: Model<N, M> + Clone + 'static, const N: usize, const M: usize>(
        self,
        m: &Mo,
    ) -> Self::Output {
        let o = of_model(m, self.0, self.0.measured_gnss(), OBS_TOLERANCE)?;
        let names = m.state_names();
        Ok(ObsSummary {
            rank: o.rank,
            tolerance: o.tolerance,
            dirs: o
                .unobservable_directions
                .iter()
                .map(|d| named_components(&names, d.as_slice()))
                .collect(),
            singular_values: o.singular_values,
            states: names.iter().copied().zip(o.state_observable).collect(),
        })
    }
}

/// What `dgkf observability` prints, for any model size.
struct ObsSummary {
    rank: usize,
    tolerance: f64,
    singular_values: Vec<f64>,
    states: Vec<(&'static str, bool)>,
    dirs: Vec<BTreeMap<&'static str, f64>>,
}

/// `C_nb` of a level body at `heading_deg` (FLU body, ENU platform).
fn level_heading(heading_deg: f64) -> nalgebra::Matrix3<f64> {
    let (s, c) = heading_deg.to_radians().sin_cos();
    nalgebra::Matrix3::new(s, -c, 0.0, c, s, 0.0, 0.0, 0.0, 1.0)
}
