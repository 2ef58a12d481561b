//! The DG log simulation: the truth error state, the DG and GNSS records made from it, and the
//! closed-loop device running its filter on them.

use std::path::Path;

use dgkf_core::units::seconds;
use dgkf_core::{DgReading, EastChannel, Epoch, GnssMeasurement, NavState};
use dgkf_filter::accel::AccelFromGnss;
use dgkf_filter::dg15::{self, Dg15, Dg15Consistent};
use dgkf_filter::dg9::{Dg9, Dg9Consistent};
use dgkf_filter::disc::discretize;
use dgkf_filter::kind::ModelParams;
use dgkf_filter::model::Model;
use dgkf_nav::interpolate;
use dgkf_reader::{DgSample, GnssSample};
use dgkf_writer::messages::Time;
use dgkf_writer::{AtomicFile, McapOut};
use nalgebra::{SMatrix, SVector};

use crate::device::{embed_matrix, embed_vector, MakeDevice, NT};
use crate::rng::Rng;
use crate::{Integrator, Scenario, SimError};

/// What was written.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimStats {
    /// Simulated duration, s.
    pub duration_s: f64,
    /// DG records.
    pub dg_records: usize,
    /// GNSS records.
    pub gnss_records: usize,
    /// GNSS records with an injected outlier.
    pub gnss_outliers: usize,
    /// Epochs at which the closed-loop device ran its filter.
    pub device_epochs: usize,
}
/// GNSS and DG times this close are one instant, ns.
const SAME_INSTANT_NS: i64 = 1000;

/// `x = L n` with `L Lᵀ = Q` for a PSD (possibly singular) Q, via its eigen-decomposition.
fn sqrt_psd<const K: usize>(q: &SMatrix<f64, K, K>) -> SMatrix<f64, K, K> {
    let e = nalgebra::DMatrix::from_column_slice(K, K, q.as_slice()).symmetric_eigen();
    let d = nalgebra::DMatrix::from_diagonal(&e.eigenvalues.map(|l| l.max(0.0).sqrt()));
    SMatrix::<f64, K, K>::from_column_slice((e.eigenvectors * d).as_slice())
}

/// Simulates `scenario` with `seed` and writes `/dg`, `/gnss` and `/truth` to `output`.
pub fn simulate(scenario: &Scenario, seed: u64, output: &Path) -> Result<SimStats, SimError> {
    let mut rng = Rng::new(seed);
    let params = scenario.params();
    let params15 = scenario.params15();
    let east = scenario.east_channel;
    let model = Dg9 { params };
    let consistent = Dg9Consistent { params };
    let model15 = Dg15 { params: params15 };
    let consistent15 = Dg15Consistent { params: params15 };
    // The truth's noise intensity (the east channel's states stay zero without it).
    let w = if east {
        model15.noise_intensity()
    } else {
        embed_matrix(&model.noise_intensity())
    };
    let mut mcap = McapOut::new(AtomicFile::create(output)?)?;
    let ch_dg = mcap.channel("/dg", "dgkf.DirectionalGyro")?;
    let ch_gnss = mcap.channel("/gnss", "dgkf.GnssVelocity")?;
    let ch_truth = mcap.channel("/truth", "dgkf.Truth")?;
    let t0_ns = (scenario.start_unix_s * 1e9).round() as i64;
    let to_ns = |t: f64| t0_ns + (t * 1e9).round() as i64;

    // The prior draw: dg9's nine states first (the same draws with or without the east
    // channel), then the east channel's six.
    let sigma0 = params15.prior_sigmas();
    let n_truth = if east { NT } else { 9 };
    let mut x = SVector::<f64, NT>::zeros();
    for i in 0..n_truth {
        x[i] = sigma0[i] * rng.normal();
    }
    let n_dg =
        ((scenario.duration_s - scenario.dg_start_s) / scenario.dg_period_s).floor() as usize + 40;
    let n_gnss = ((scenario.duration_s - scenario.gnss_start_s) / scenario.gnss_period_s)
        .ceil()
        .max(0.0) as usize;
    let mut next_gnss = 0usize;
    let k = scenario.control_gains;
    let (mut dg_records, mut gnss_records, mut gnss_outliers) = (0, 0, 0);

    // The closed-loop device: its own forward filter on exactly what `process` will see, and
    // the response of the truth to its control, x = x_free + x_ctrl, with x_ctrl propagated by
    // the filter's own discrete model (so the estimation error cannot depend on the control).
    let closed = scenario.closed_loop();
    let mut device = scenario.device_model.visit(
        &ModelParams {
            dg: params,
            east: params15.east,
            ins: Default::default(),
        },
        MakeDevice,
    );
    let mut device_accel = AccelFromGnss::new(scenario.device_accel_tau_s);
    let mut device_accel_north = AccelFromGnss::new(scenario.device_accel_tau_s);
    let ch_device = if closed {
        Some(mcap.channel("/sim/device_state", "dgkf.ErrorState")?)
    } else {
        None
    };
    let mut x_ctrl = SVector::<f64, NT>::zeros();
    // (epoch time ns, x_ctrl at the epoch, the epoch's input, the control held from it)
    let mut anchor: Option<(i64, SVector<f64, NT>, Epoch)> = None;
    let mut device_u = [0.0; 3];
    let mut previous_dg: Option<DgSample> = None;
    let mut gnss_now: Option<GnssSample> = None;
    let mut device_epochs = 0usize;
    for i in 0..n_dg {
        let t = scenario.dg_start_s + i as f64 * scenario.dg_period_s;
        let t_ns = to_ns(t);
        // GNSS records up to this DG time come first (time order in the file).
        while next_gnss < n_gnss {
            let tg = scenario.gnss_start_s + next_gnss as f64 * scenario.gnss_period_s;
            // Within 1 µs of this DG record counts as the same instant (f64 grids of the two
            // periods round differently); the GNSS record then takes the DG record's time.
            let tg_ns = match to_ns(tg) - t_ns {
                d if d > SAME_INSTANT_NS => break,
                d if d.abs() <= SAME_INSTANT_NS => t_ns,
                _ => to_ns(tg),
            };
            let index = next_gnss;
            next_gnss += 1;
            if scenario
                .gnss_outages
                .iter()
                .any(|w| tg >= w[0] && tg < w[0] + w[1])
            {
                continue;
            }
            let (_, v_true, _) = scenario.motion(tg);
            let sig = scenario.gnss_sigma_min_mps
                + (scenario.gnss_sigma_max_mps - scenario.gnss_sigma_min_mps) * rng.uniform();
            let noise = sig * scenario.gnss_noise_scale;
            let (mut vn, ve) = (
                v_true[0] + rng.normal() * noise,
                v_true[1] + rng.normal() * noise,
            );
            if scenario.gnss_outlier_every > 0
                && index % scenario.gnss_outlier_every == scenario.gnss_outlier_every - 1
            {
                vn += scenario.gnss_outlier_mps;
                gnss_outliers += 1;
            }
            let mut rec = serde_json::json!({
                "timestamp": Time::from_ns(tg_ns),
                "latitude_deg": scenario.latitude_deg + scenario.latitude_rate_deg_s * tg,
                "longitude_deg": scenario.longitude_deg,
                "altitude_m": 150.0,
                "velocity_north_mps": vn, "velocity_east_mps": ve, "velocity_up_mps": 0.0,
            });
            if scenario.gnss_sigma_in_records && !index.is_multiple_of(3) {
                rec["velocity_sigma_mps"] = sig.into();
            }
            mcap.json(ch_gnss, tg_ns as u64, &rec)?;
            gnss_records += 1;
            if closed && tg_ns == t_ns {
                gnss_now = Some(GnssSample {
                    time_ns: t_ns,
                    latitude_deg: rec["latitude_deg"].as_f64().unwrap_or_default(),
                    longitude_deg: scenario.longitude_deg,
                    altitude_m: 150.0,
                    velocity_north_mps: vn,
                    velocity_east_mps: ve,
                    velocity_up_mps: 0.0,
                    velocity_sigma_mps: rec["velocity_sigma_mps"].as_f64(),
                    position_sigma_m: None,
                });
            }
        }
        if closed && scenario.integrator != Integrator::Physical {
            if let Some((t_k, x_k, e_k)) = &anchor {
                // x_ctrl(t) = Phi(τ) x_ctrl(t_k) + (∫expm) B u_k, τ as the filter computes it.
                let tau = seconds(t_ns) - seconds(*t_k);
                let (a_k, bu_k) = device.system(e_k);
                let d = discretize(&a_k, &w, tau)?;
                x_ctrl = d.phi * x_k + d.integral * bu_k;
            }
        }
        let xt = x + x_ctrl;
        let (heading, [vn, ve], _) = scenario.motion(t);
        let u = [k[0] * x[0], k[1] * x[1], k[2] * x[2]];
        let mut dg = DgSample {
            time_ns: t_ns,
            dg: DgReading {
                heading_deg: (heading + xt[1].to_degrees()).rem_euclid(360.0),
                accel_mps2: params.gravity_mps2 * xt[0]
                    + xt[7]
                    + xt[8]
                    + rng.normal() * params.accel_noise_sigma_mps2,
                velocity_mps: match scenario.integrator {
                    Integrator::Projection => vn * xt[1].cos() - ve * xt[1].sin() + xt[2],
                    Integrator::Linearised => vn - ve * xt[1] + xt[2],
                    Integrator::Physical => vn + xt[2],
                },
                control: if closed { device_u } else { u },
                // The east channel: accelerometer g·alpha + dae_c + dae_r + noise along the axis
                // orthogonal to H, integrator v·e (+ dv_e) in the same three truths.
                east: east.then(|| {
                    use dg15::idx::{ALPHA, DAE_C, DAE_R, DV_E};
                    let g = xt[1];
                    EastChannel {
                        accel_mps2: params.gravity_mps2 * xt[ALPHA]
                            + xt[DAE_C]
                            + xt[DAE_R]
                            + rng.normal() * params15.east.accel_noise_sigma_mps2,
                        velocity_mps: match scenario.integrator {
                            Integrator::Projection => ve * g.cos() + vn * g.sin() + xt[DV_E],
                            Integrator::Linearised => ve + vn * g + xt[DV_E],
                            Integrator::Physical => ve + xt[DV_E],
                        },
                    }
                }),
            },
        };
        if let (Some(g), Some(prev)) = (gnss_now.take(), previous_dg) {
            // A device epoch: the DG as `process` interpolates it, the filter step, the new
            // control from the posterior, then the control `process` will read back.
            let at = interpolate(&prev, &dg, t_ns);
            let e = Epoch {
                time_ns: t_ns,
                nav: g.nav(),
                gnss: Some(GnssMeasurement {
                    velocity_north_mps: g.velocity_north_mps,
                    velocity_east_mps: g.velocity_east_mps,
                    velocity_sigma_mps: g
                        .velocity_sigma_mps
                        .unwrap_or(scenario.device_velocity_sigma_mps),
                    position_residual: None,
                }),
                dg: at,
                accel_en_mps2: [
                    device_accel.update(seconds(t_ns), g.velocity_east_mps),
                    device_accel_north.update(seconds(t_ns), g.velocity_north_mps),
                ],
                ..Default::default()
            };
            let (xh, sigma) = device.step(&e)?;
            let kc = scenario.closed_loop_gains;
            let comp = if scenario.compensate_x_drift {
                xh[3]
            } else {
                0.0
            };
            device_u = [kc[0] * xh[0] - comp, kc[1] * xh[1], kc[2] * xh[2]];
            dg.dg.control = device_u;
            let held = interpolate(&prev, &dg, t_ns).control;
            device.set_last_control(held);
            let mut e_k = e;
            e_k.dg.control = held;
            anchor = Some((t_ns, x_ctrl, e_k));
            if let Some(ch) = ch_device {
                mcap.json(
                    ch,
                    t_ns as u64,
                    &dgkf_writer::messages::ErrorState {
                        timestamp: Time::from_ns(t_ns),
                        x: &xh,
                        sigma: &sigma,
                    },
                )?;
            }
            device_epochs += 1;
        }
        previous_dg = Some(dg);
        let mut rec = serde_json::json!({
            "timestamp": Time::from_ns(t_ns),
            "heading_deg": dg.dg.heading_deg,
            "accel_mps2": dg.dg.accel_mps2,
            "velocity_mps": dg.dg.velocity_mps,
        });
        if let Some(east) = dg.dg.east {
            rec["accel_east_mps2"] = east.accel_mps2.into();
            rec["velocity_east_mps"] = east.velocity_mps.into();
        }
        if k != [0.0; 3] || closed {
            let c = dg.dg.control;
            rec["control"] =
                serde_json::json!({"beta_radps": c[0], "gamma_radps": c[1], "velocity_mps2": c[2]});
        }
        mcap.json(ch_dg, to_ns(t) as u64, &rec)?;
        let truth = serde_json::json!({
            "timestamp": Time::from_ns(to_ns(t)),
            "heading_deg": heading,
            "x": &xt.as_slice()[..n_truth],
        });
        mcap.json(ch_truth, to_ns(t) as u64, &truth)?;
        dg_records += 1;
        // Propagate the truth to the next DG time, in substeps, each with the exact
        // discretisation. A projection truth follows dg9 (the device's control enters through
        // x_ctrl above); a physical one follows the consistent form with the true east
        // acceleration, and the device's control acts on it directly.
        let physical = scenario.integrator == Integrator::Physical;
        let h = scenario.dg_period_s / scenario.internal_substeps as f64;
        for j in 0..scenario.internal_substeps {
            let (_, [vn_j, ve_j], [an_j, ae_j]) = scenario.motion(t + j as f64 * h);
            let e = Epoch {
                nav: NavState {
                    latitude_deg: scenario.latitude_deg,
                    velocity_enu_mps: [ve_j, vn_j, 0.0],
                    ..Default::default()
                },
                dg: DgReading {
                    control: if physical && closed { device_u } else { u },
                    ..Default::default()
                },
                accel_en_mps2: [ae_j, an_j],
                ..Default::default()
            };
            let (a, bu) = match (east, physical) {
                (false, true) => (
                    embed_matrix(&consistent.system_matrix(&e)),
                    embed_vector(&model.control(&e)),
                ),
                (false, false) => (
                    embed_matrix(&model.system_matrix(&e)),
                    embed_vector(&model.control(&e)),
                ),
                (true, true) => (consistent15.system_matrix(&e), model15.control(&e)),
                (true, false) => (model15.system_matrix(&e), model15.control(&e)),
            };
            let d = discretize(&a, &w, h)?;
            x = d.phi * x + d.integral * bu;
            if east {
                let noise = SVector::<f64, NT>::from_fn(|_, _| rng.normal());
                x += sqrt_psd(&d.qd) * noise;
            } else {
                // Nine draws on dg9's block: the same noise as a dg9-only truth.
                let noise = SVector::<f64, 9>::from_fn(|_, _| rng.normal());
                let q9: SMatrix<f64, 9, 9> = d.qd.fixed_view::<9, 9>(0, 0).into_owned();
                x += embed_vector(&(sqrt_psd(&q9) * noise));
            }
        }
    }
    mcap.finish()?.commit()?;
    Ok(SimStats {
        duration_s: scenario.duration_s,
        dg_records,
        gnss_records,
        gnss_outliers,
        device_epochs,
    })
}
