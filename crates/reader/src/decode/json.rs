//! The native `dgkf.*` JSON channels → samples, each checked (finite, in range) before it
//! is used.

use dgkf_core::units::{wrap_heading_deg, NS_PER_S};
use dgkf_core::{DgReading, EastChannel};
use serde::Deserialize;

use crate::decode::check::{finite, plausible};
use crate::samples::{Bad, DgSample, GnssSample, ImuSample, Role, Sample, TruthSample};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Time {
    sec: i64,
    nsec: i64,
}

impl Time {
    fn ns(&self) -> std::result::Result<i64, Bad> {
        if !(0..NS_PER_S).contains(&self.nsec) {
            return Err(Bad::new(
                "out of range",
                format!("timestamp nsec {} outside 0..1e9", self.nsec),
            ));
        }
        self.sec
            .checked_mul(NS_PER_S)
            .and_then(|s| s.checked_add(self.nsec))
            .ok_or_else(|| Bad::new("out of range", format!("timestamp sec {}", self.sec)))
    }
}

#[derive(Deserialize)]
struct DgJson {
    timestamp: Time,
    heading_deg: f64,
    accel_mps2: f64,
    velocity_mps: f64,
    #[serde(default)]
    control: Option<ControlJson>,
    #[serde(default)]
    accel_east_mps2: Option<f64>,
    #[serde(default)]
    velocity_east_mps: Option<f64>,
}

#[derive(Deserialize, Default)]
struct ControlJson {
    #[serde(default)]
    beta_radps: f64,
    #[serde(default)]
    gamma_radps: f64,
    #[serde(default)]
    velocity_mps2: f64,
}

#[derive(Deserialize)]
struct GnssJson {
    timestamp: Time,
    latitude_deg: f64,
    #[serde(default)]
    longitude_deg: f64,
    #[serde(default)]
    altitude_m: f64,
    velocity_north_mps: f64,
    velocity_east_mps: f64,
    #[serde(default)]
    velocity_up_mps: f64,
    #[serde(default)]
    velocity_sigma_mps: Option<f64>,
    #[serde(default)]
    position_sigma_m: Option<f64>,
}

#[derive(Deserialize)]
struct TruthJson {
    timestamp: Time,
    heading_deg: f64,
    #[serde(default)]
    x: Vec<f64>,
}

#[derive(Deserialize)]
struct Xyz {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Deserialize)]
struct ImuJson {
    timestamp: Time,
    angular_velocity: Xyz,
    linear_acceleration: Xyz,
}
/// Decodes one native JSON message of a known role.
pub fn decode(role: Role, encoding: &str, data: &[u8]) -> std::result::Result<Sample, Bad> {
    if encoding != "json" {
        return Err(Bad::new(
            "unsupported encoding",
            format!(
                "message encoding `{encoding}` is not supported for {} (expected json)",
                role.schema()
            ),
        ));
    }
    match role {
        Role::Dg => dg(data).map(Sample::Dg),
        Role::Gnss => gnss(data).map(Sample::Gnss),
        Role::Truth => truth(data).map(Sample::Truth),
        Role::Imu => imu(data).map(Sample::Imu),
        Role::GnssFix | Role::Tf | Role::Attitude => Err(Bad::new(
            "unsupported encoding",
            format!("{} is read from ROS 2 CDR only", role.schema()),
        )),
    }
}

/// The JSON message of `role` (`invalid json` when it does not parse as one).
fn json<'a, T: Deserialize<'a>>(role: Role, data: &'a [u8]) -> std::result::Result<T, Bad> {
    serde_json::from_slice(data).map_err(|e| {
        // ROS 2 CDR starts with its encapsulation header: say so, not where the JSON broke.
        if data.starts_with(&[0x00, 0x01, 0x00, 0x00]) {
            Bad::new(
                "ROS 2 CDR bytes, not json",
                format!(
                    "{}: the bytes start with CDR's encapsulation header 00 01 00 00, but the channel's message encoding says json",
                    role.schema()
                ),
            )
        } else {
            Bad::new("invalid json", format!("{}: {e}", role.schema()))
        }
    })
}

/// A native directional-gyro record: finite, the east channel whole or absent.
fn dg(data: &[u8]) -> std::result::Result<DgSample, Bad> {
    let m: DgJson = json(Role::Dg, data)?;
    let c = m.control.unwrap_or_default();
    finite(&[
        m.heading_deg,
        m.accel_mps2,
        m.velocity_mps,
        c.beta_radps,
        c.gamma_radps,
        c.velocity_mps2,
        m.accel_east_mps2.unwrap_or(0.0),
        m.velocity_east_mps.unwrap_or(0.0),
    ])?;
    let east = match (m.accel_east_mps2, m.velocity_east_mps) {
        (Some(accel_mps2), Some(velocity_mps)) => Some(EastChannel {
            accel_mps2,
            velocity_mps,
        }),
        (None, None) => None,
        _ => {
            return Err(Bad::new(
                "incomplete east channel",
                "accel_east_mps2 and velocity_east_mps must come together".to_string(),
            ))
        }
    };
    Ok(DgSample {
        time_ns: m.timestamp.ns()?,
        dg: DgReading {
            heading_deg: wrap_heading_deg(m.heading_deg),
            accel_mps2: m.accel_mps2,
            velocity_mps: m.velocity_mps,
            control: [c.beta_radps, c.gamma_radps, c.velocity_mps2],
            east,
        },
    })
}

/// A native GNSS velocity record: finite, in range, with positive sigmas when it has them.
fn gnss(data: &[u8]) -> std::result::Result<GnssSample, Bad> {
    let m: GnssJson = json(Role::Gnss, data)?;
    finite(&[
        m.latitude_deg,
        m.longitude_deg,
        m.altitude_m,
        m.velocity_north_mps,
        m.velocity_east_mps,
        m.velocity_up_mps,
        m.velocity_sigma_mps.unwrap_or(1.0),
    ])?;
    plausible(
        m.latitude_deg,
        m.longitude_deg,
        m.velocity_north_mps,
        m.velocity_east_mps,
    )?;
    for (key, v) in [
        ("velocity_sigma_mps", m.velocity_sigma_mps),
        ("position_sigma_m", m.position_sigma_m),
    ] {
        if let Some(s) = v {
            if !(s.is_finite() && s > 0.0) {
                return Err(Bad::new(
                    "out of range",
                    format!("{key} {s} is not positive"),
                ));
            }
        }
    }
    Ok(GnssSample {
        time_ns: m.timestamp.ns()?,
        latitude_deg: m.latitude_deg,
        longitude_deg: m.longitude_deg,
        altitude_m: m.altitude_m,
        velocity_north_mps: m.velocity_north_mps,
        velocity_east_mps: m.velocity_east_mps,
        velocity_up_mps: m.velocity_up_mps,
        velocity_sigma_mps: m.velocity_sigma_mps,
        position_sigma_m: m.position_sigma_m,
    })
}

/// A native truth record: finite, with 0, 9 or 15 states.
fn truth(data: &[u8]) -> std::result::Result<TruthSample, Bad> {
    let m: TruthJson = json(Role::Truth, data)?;
    if !matches!(m.x.len(), 0 | 9 | 15) {
        return Err(Bad::new(
            "invalid json",
            format!("dgkf.Truth: x has {} numbers, expected 9 or 15", m.x.len()),
        ));
    }
    finite(&m.x)?;
    finite(&[m.heading_deg])?;
    let mut x = [0.0; 15];
    x[..m.x.len()].copy_from_slice(&m.x);
    Ok(TruthSample {
        time_ns: m.timestamp.ns()?,
        heading_deg: m.heading_deg,
        x,
        states: m.x.len(),
    })
}

/// A native IMU sample: finite.
fn imu(data: &[u8]) -> std::result::Result<ImuSample, Bad> {
    let m: ImuJson = json(Role::Imu, data)?;
    let w = [
        m.angular_velocity.x,
        m.angular_velocity.y,
        m.angular_velocity.z,
    ];
    let f = [
        m.linear_acceleration.x,
        m.linear_acceleration.y,
        m.linear_acceleration.z,
    ];
    finite(&w)?;
    finite(&f)?;
    Ok(ImuSample {
        time_ns: m.timestamp.ns()?,
        angular_velocity_radps: w,
        linear_acceleration_mps2: f,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_dg_with_and_without_control() {
        let d = br#"{"timestamp":{"sec":1,"nsec":500},"heading_deg":-10.0,"accel_mps2":0.1,"velocity_mps":3.0}"#;
        let Sample::Dg(s) = decode(Role::Dg, "json", d).unwrap() else {
            panic!()
        };
        assert_eq!(s.time_ns, 1_000_000_500);
        assert_eq!(s.dg.heading_deg, 350.0);
        assert_eq!(s.dg.control, [0.0; 3]);
        let d = br#"{"timestamp":{"sec":1,"nsec":0},"heading_deg":10,"accel_mps2":0,"velocity_mps":3,"control":{"beta_radps":1e-5,"gamma_radps":2e-5,"velocity_mps2":3e-3}}"#;
        let Sample::Dg(s) = decode(Role::Dg, "json", d).unwrap() else {
            panic!()
        };
        assert_eq!(s.dg.control, [1e-5, 2e-5, 3e-3]);
    }

    #[test]
    fn rejects_bad_gnss() {
        let ok = br#"{"timestamp":{"sec":1,"nsec":0},"latitude_deg":50,"longitude_deg":30,"altitude_m":0,"velocity_north_mps":1,"velocity_east_mps":2,"velocity_up_mps":0}"#;
        assert!(decode(Role::Gnss, "json", ok).is_ok());
        let fast = br#"{"timestamp":{"sec":1,"nsec":0},"latitude_deg":50,"velocity_north_mps":400,"velocity_east_mps":2}"#;
        assert!(decode(Role::Gnss, "json", fast)
            .unwrap_err()
            .detail
            .contains("speed"));
        let lat = br#"{"timestamp":{"sec":1,"nsec":0},"latitude_deg":91,"velocity_north_mps":4,"velocity_east_mps":2}"#;
        assert_eq!(
            decode(Role::Gnss, "json", lat).unwrap_err().kind,
            "out of range"
        );
        let wrong = br#"{"timestamp":{"sec":1,"nsec":0},"latitude_deg":"x","velocity_north_mps":4,"velocity_east_mps":2}"#;
        assert_eq!(
            decode(Role::Gnss, "json", wrong).unwrap_err().kind,
            "invalid json"
        );
        let huge = br#"{"timestamp":{"sec":1,"nsec":0},"latitude_deg":1e999,"velocity_north_mps":4,"velocity_east_mps":2}"#;
        assert!(decode(Role::Gnss, "json", huge).is_err());
        assert_eq!(
            decode(Role::Gnss, "cdr", ok).unwrap_err().kind,
            "unsupported encoding"
        );
    }
}
