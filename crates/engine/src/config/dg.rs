//! The DG models' sections — `[gyro]`, `[accel]`, `[accel_east]` and `[initial]` — with their
//! defaults (from [`DgParams::default`]), their conversion to [`DgParams`] and [`EastParams`],
//! and the models' own range checks.

use dgkf_core::units::{ARCMIN, DEG_PER_H as DEG_H};
use dgkf_filter::dg15::EastParams;
use dgkf_filter::dg9::DgParams;
use serde::{Deserialize, Serialize};

use super::model::ModelSection;

/// `[gyro]`.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct GyroSection {
    /// Steady-state sigma of the random x drift, deg/h.
    pub x_random_sigma_deg_h: f64,
    /// Its correlation time, s.
    pub x_random_tau_s: f64,
    /// Steady-state sigma of the random z drift, deg/h.
    pub z_random_sigma_deg_h: f64,
    /// Its correlation time, s.
    pub z_random_tau_s: f64,
    /// Prior sigma of the systematic x drift, deg/h.
    pub x_systematic_sigma0_deg_h: f64,
    /// Prior sigma of the systematic z drift, deg/h.
    pub z_systematic_sigma0_deg_h: f64,
    /// East-channel models: steady-state sigma of the random drift about H, deg/h (unset:
    /// `x_random_sigma_deg_h`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub y_random_sigma_deg_h: Option<f64>,
    /// Its correlation time, s (unset: `x_random_tau_s`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub y_random_tau_s: Option<f64>,
    /// Prior sigma of the systematic drift about H, deg/h (unset: `x_systematic_sigma0_deg_h`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub y_systematic_sigma0_deg_h: Option<f64>,
}

impl Default for GyroSection {
    /// [`DgParams::default`] in the section's units (the conversions round-trip exactly:
    /// `defaults_come_from_the_models` checks it).
    fn default() -> Self {
        let p = DgParams::default();
        GyroSection {
            x_random_sigma_deg_h: p.gyro_x_random_sigma_radps / DEG_H,
            x_random_tau_s: p.gyro_x_random_tau_s,
            z_random_sigma_deg_h: p.gyro_z_random_sigma_radps / DEG_H,
            z_random_tau_s: p.gyro_z_random_tau_s,
            x_systematic_sigma0_deg_h: p.gyro_x_systematic_sigma0_radps / DEG_H,
            z_systematic_sigma0_deg_h: p.gyro_z_systematic_sigma0_radps / DEG_H,
            y_random_sigma_deg_h: None,
            y_random_tau_s: None,
            y_systematic_sigma0_deg_h: None,
        }
    }
}

/// `[accel]`.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct AccelSection {
    /// Steady-state sigma of the random accelerometer error, m/s².
    pub random_sigma_mps2: f64,
    /// Its correlation time, s.
    pub random_tau_s: f64,
    /// Prior sigma of the systematic accelerometer error, m/s².
    pub systematic_sigma0_mps2: f64,
    /// y1 measurement noise, m/s².
    pub noise_sigma_mps2: f64,
}

impl Default for AccelSection {
    /// [`DgParams::default`]'s accelerometer.
    fn default() -> Self {
        let p = DgParams::default();
        AccelSection {
            random_sigma_mps2: p.accel_random_sigma_mps2,
            random_tau_s: p.accel_random_tau_s,
            systematic_sigma0_mps2: p.accel_systematic_sigma0_mps2,
            noise_sigma_mps2: p.accel_noise_sigma_mps2,
        }
    }
}

/// `[accel_east]`: every key optional, falling back to `[accel]`.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct AccelEastSection {
    /// Steady-state sigma of the random east accelerometer error, m/s².
    #[serde(skip_serializing_if = "Option::is_none")]
    pub random_sigma_mps2: Option<f64>,
    /// Its correlation time, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub random_tau_s: Option<f64>,
    /// Prior sigma of the systematic east accelerometer error, m/s².
    #[serde(skip_serializing_if = "Option::is_none")]
    pub systematic_sigma0_mps2: Option<f64>,
    /// y3 measurement noise, m/s².
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise_sigma_mps2: Option<f64>,
}

/// `[initial]`.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitialSection {
    /// Prior sigma of beta, arcmin.
    pub beta_sigma_arcmin: f64,
    /// Prior sigma of gamma, arcmin.
    pub gamma_sigma_arcmin: f64,
    /// Prior sigma of dv_n, m/s.
    pub velocity_sigma_mps: f64,
    /// East-channel models: prior sigma of alpha, arcmin (unset: `beta_sigma_arcmin`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alpha_sigma_arcmin: Option<f64>,
    /// Prior sigma of dv_e, m/s (unset: `velocity_sigma_mps`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub east_velocity_sigma_mps: Option<f64>,
}

impl Default for InitialSection {
    /// [`DgParams::default`]'s priors in the section's units.
    fn default() -> Self {
        let p = DgParams::default();
        InitialSection {
            beta_sigma_arcmin: p.initial_beta_sigma_rad / ARCMIN,
            gamma_sigma_arcmin: p.initial_gamma_sigma_rad / ARCMIN,
            velocity_sigma_mps: p.initial_velocity_sigma_mps,
            alpha_sigma_arcmin: None,
            east_velocity_sigma_mps: None,
        }
    }
}

/// `[model]`, `[gyro]`, `[accel]`, `[accel_east]` and `[initial]` in SI, checked by the DG
/// models' own ranges.
pub(super) fn params(
    model: &ModelSection,
    gyro: &GyroSection,
    accel: &AccelSection,
    accel_east: &AccelEastSection,
    initial: &InitialSection,
) -> Result<(DgParams, EastParams), String> {
    let params = dg_params(model, gyro, accel, initial);
    params.validate()?;
    let east = east_params(gyro, accel, accel_east, initial);
    dgkf_filter::dg15::Dg15Params { dg: params, east }.validate()?;
    Ok((params, east))
}

/// `[model]`, `[gyro]`, `[accel]` and `[initial]` in SI (checked by the caller).
fn dg_params(
    model: &ModelSection,
    gyro: &GyroSection,
    accel: &AccelSection,
    initial: &InitialSection,
) -> DgParams {
    DgParams {
        gravity_mps2: model.gravity_mps2,
        earth_radius_m: model.earth_radius_m,
        earth_rate_radps: model.earth_rate_radps,
        gyro_x_random_sigma_radps: gyro.x_random_sigma_deg_h * DEG_H,
        gyro_x_random_tau_s: gyro.x_random_tau_s,
        gyro_z_random_sigma_radps: gyro.z_random_sigma_deg_h * DEG_H,
        gyro_z_random_tau_s: gyro.z_random_tau_s,
        gyro_x_systematic_sigma0_radps: gyro.x_systematic_sigma0_deg_h * DEG_H,
        gyro_z_systematic_sigma0_radps: gyro.z_systematic_sigma0_deg_h * DEG_H,
        accel_random_sigma_mps2: accel.random_sigma_mps2,
        accel_random_tau_s: accel.random_tau_s,
        accel_systematic_sigma0_mps2: accel.systematic_sigma0_mps2,
        accel_noise_sigma_mps2: accel.noise_sigma_mps2,
        initial_beta_sigma_rad: initial.beta_sigma_arcmin * ARCMIN,
        initial_gamma_sigma_rad: initial.gamma_sigma_arcmin * ARCMIN,
        initial_velocity_sigma_mps: initial.velocity_sigma_mps,
    }
}

/// The east channel in SI: `[gyro] y_*`, `[accel_east]` and the east priors, each unset key
/// falling back to its H-channel counterpart (checked by the caller).
fn east_params(
    g: &GyroSection,
    accel: &AccelSection,
    a: &AccelEastSection,
    i: &InitialSection,
) -> EastParams {
    EastParams {
        gyro_y_random_sigma_radps: g.y_random_sigma_deg_h.unwrap_or(g.x_random_sigma_deg_h) * DEG_H,
        gyro_y_random_tau_s: g.y_random_tau_s.unwrap_or(g.x_random_tau_s),
        gyro_y_systematic_sigma0_radps: g
            .y_systematic_sigma0_deg_h
            .unwrap_or(g.x_systematic_sigma0_deg_h)
            * DEG_H,
        accel_random_sigma_mps2: a.random_sigma_mps2.unwrap_or(accel.random_sigma_mps2),
        accel_random_tau_s: a.random_tau_s.unwrap_or(accel.random_tau_s),
        accel_systematic_sigma0_mps2: a
            .systematic_sigma0_mps2
            .unwrap_or(accel.systematic_sigma0_mps2),
        accel_noise_sigma_mps2: a.noise_sigma_mps2.unwrap_or(accel.noise_sigma_mps2),
        initial_alpha_sigma_rad: i.alpha_sigma_arcmin.unwrap_or(i.beta_sigma_arcmin) * ARCMIN,
        initial_velocity_sigma_mps: i.east_velocity_sigma_mps.unwrap_or(i.velocity_sigma_mps),
    }
}
