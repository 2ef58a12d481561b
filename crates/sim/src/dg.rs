//! The DG log simulation: the truth error state, the DG and GNSS records made from it, and the
//! closed-loop device running its filter on them.

use std::path::Path;

use dgkf_core::units::{s_to_ns, seconds, wrap_heading_deg};
use dgkf_core::{DgReading, EastChannel, Epoch, GnssMeasurement, NavState};
use dgkf_filter::accel::AccelFromGnss;
use dgkf_filter::dg15::{self, Dg15, Dg15Consistent, Dg15Params};
use dgkf_filter::dg9::{Dg9, Dg9Consistent, DgParams};
use dgkf_filter::disc::discretize;
use dgkf_filter::kind::ModelParams;
use dgkf_filter::model::Model;
use dgkf_nav::interpolate;
use dgkf_reader::{DgSample, GnssSample};
use dgkf_writer::messages::Time;
use dgkf_writer::{AtomicFile, McapOut};
use nalgebra::{SMatrix, SVector};

use crate::device::{embed_matrix, embed_vector, Device, MakeDevice, NT};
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

/// The prior draw: dg9's nine states first (the same draws with or without the east
/// channel), then the east channel's six. The truth's states in use and the draw.
fn prior_draw(rng: &mut Rng, params15: &Dg15Params, east: bool) -> (usize, SVector<f64, NT>) {
    let sigma0 = params15.prior_sigmas();
    let n_truth = if east { NT } else { 9 };
    let mut x = SVector::<f64, NT>::zeros();
    for i in 0..n_truth {
        x[i] = sigma0[i] * rng.normal();
    }
    (n_truth, x)
}

/// How many DG records (the duration's and 40 more) and GNSS record slots the scenario has.
fn record_counts(scenario: &Scenario) -> (usize, usize) {
    let n_dg =
        ((scenario.duration_s - scenario.dg_start_s) / scenario.dg_period_s).floor() as usize + 40;
    let n_gnss = ((scenario.duration_s - scenario.gnss_start_s) / scenario.gnss_period_s)
        .ceil()
        .max(0.0) as usize;
    (n_dg, n_gnss)
}

/// Simulates `scenario` with `seed` and writes `/dg`, `/gnss` and `/truth` to `output`.
pub fn simulate(scenario: &Scenario, seed: u64, output: &Path) -> Result<SimStats, SimError> {
    let mut sim = Simulation::new(scenario, seed, output)?;
    for i in 0..sim.n_dg {
        let t = scenario.dg_start_s + i as f64 * scenario.dg_period_s;
        let t_ns = sim.to_ns(t);
        // GNSS records up to this DG time come first (time order in the file).
        sim.gnss_records_until(t_ns)?;
        sim.control_response(t_ns)?;
        let xt = sim.x + sim.x_ctrl;
        let (heading, [vn, ve], _) = scenario.motion(t);
        let k = sim.k;
        let u = [k[0] * sim.x[0], k[1] * sim.x[1], k[2] * sim.x[2]];
        let mut dg = sim.dg_sample(t_ns, &xt, heading, [vn, ve], u);
        if let (Some(g), Some(prev)) = (sim.gnss_now.take(), sim.previous_dg) {
            sim.device_epoch(t_ns, g, prev, &mut dg)?;
        }
        sim.previous_dg = Some(dg);
        sim.dg_record(t, &dg, heading, &xt)?;
        sim.propagate_truth(t, u)?;
    }
    sim.finish()
}

/// The state of one simulation: the truth, the log being written, the closed-loop device and
/// the counts.
struct Simulation<'a> {
    scenario: &'a Scenario,
    rng: Rng,
    params: DgParams,
    params15: Dg15Params,
    east: bool,
    model: Dg9,
    consistent: Dg9Consistent,
    model15: Dg15,
    consistent15: Dg15Consistent,
    /// The truth's noise intensity (the east channel's states stay zero without it).
    w: SMatrix<f64, NT, NT>,
    mcap: McapOut<AtomicFile>,
    ch_dg: u16,
    ch_gnss: u16,
    ch_truth: u16,
    t0_ns: i64,
    /// The truth's states in use: dg9's nine, or fifteen with the east channel.
    n_truth: usize,
    /// The truth error state without the device's control response.
    x: SVector<f64, NT>,
    n_dg: usize,
    n_gnss: usize,
    next_gnss: usize,
    /// Feedback gains on the truth.
    k: [f64; 3],
    /// A closed-loop device (see [`Simulation::new`]).
    closed: bool,
    device: Box<dyn Device>,
    device_accel: AccelFromGnss,
    device_accel_north: AccelFromGnss,
    ch_device: Option<u16>,
    x_ctrl: SVector<f64, NT>,
    /// (epoch time ns, x_ctrl at the epoch, the epoch's input, the control held from it)
    anchor: Option<(i64, SVector<f64, NT>, Epoch)>,
    device_u: [f64; 3],
    previous_dg: Option<DgSample>,
    /// A GNSS record at the current DG record's time (closed loop): a device epoch.
    gnss_now: Option<GnssSample>,
    dg_records: usize,
    gnss_records: usize,
    gnss_outliers: usize,
    device_epochs: usize,
}

impl<'a> Simulation<'a> {
    /// The log's channels, the prior draw of the truth, the record counts and the device.
    fn new(scenario: &'a Scenario, seed: u64, output: &Path) -> Result<Self, SimError> {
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
        let t0_ns = s_to_ns(scenario.start_unix_s);

        let (n_truth, x) = prior_draw(&mut rng, &params15, east);
        let (n_dg, n_gnss) = record_counts(scenario);

        // The closed-loop device: its own forward filter on exactly what `process` will see, and
        // the response of the truth to its control, x = x_free + x_ctrl, with x_ctrl propagated by
        // the filter's own discrete model (so the estimation error cannot depend on the control).
        let closed = scenario.closed_loop();
        let device = scenario.device_model.visit(
            &ModelParams {
                dg: params,
                east: params15.east,
                ins: Default::default(),
            },
            MakeDevice,
        );
        let device_accel = AccelFromGnss::new(scenario.device_accel_tau_s);
        let device_accel_north = AccelFromGnss::new(scenario.device_accel_tau_s);
        let ch_device = if closed {
            Some(mcap.channel("/sim/device_state", "dgkf.ErrorState")?)
        } else {
            None
        };
        Ok(Simulation {
            scenario,
            rng,
            params,
            params15,
            east,
            model,
            consistent,
            model15,
            consistent15,
            w,
            mcap,
            ch_dg,
            ch_gnss,
            ch_truth,
            t0_ns,
            n_truth,
            x,
            n_dg,
            n_gnss,
            next_gnss: 0,
            k: scenario.control_gains,
            closed,
            device,
            device_accel,
            device_accel_north,
            ch_device,
            x_ctrl: SVector::<f64, NT>::zeros(),
            anchor: None,
            device_u: [0.0; 3],
            previous_dg: None,
            gnss_now: None,
            dg_records: 0,
            gnss_records: 0,
            gnss_outliers: 0,
            device_epochs: 0,
        })
    }

    /// Log time of `t` s from the scenario start, ns.
    fn to_ns(&self, t: f64) -> i64 {
        self.t0_ns + s_to_ns(t)
    }

    /// Writes the GNSS records up to the DG record at `t_ns` (outages skipped, outliers
    /// injected); one at that very instant is kept for the closed-loop device.
    fn gnss_records_until(&mut self, t_ns: i64) -> Result<(), SimError> {
        let scenario = self.scenario;
        while self.next_gnss < self.n_gnss {
            let tg = scenario.gnss_start_s + self.next_gnss as f64 * scenario.gnss_period_s;
            // Within 1 µs of this DG record counts as the same instant (f64 grids of the two
            // periods round differently); the GNSS record then takes the DG record's time.
            let tg_ns = match self.to_ns(tg) - t_ns {
                d if d > SAME_INSTANT_NS => break,
                d if d.abs() <= SAME_INSTANT_NS => t_ns,
                _ => self.to_ns(tg),
            };
            let index = self.next_gnss;
            self.next_gnss += 1;
            if scenario
                .gnss_outages
                .iter()
                .any(|w| tg >= w[0] && tg < w[0] + w[1])
            {
                continue;
            }
            let (_, v_true, _) = scenario.motion(tg);
            let sig = scenario.gnss_sigma_min_mps
                + (scenario.gnss_sigma_max_mps - scenario.gnss_sigma_min_mps) * self.rng.uniform();
            let noise = sig * scenario.gnss_noise_scale;
            let (mut vn, ve) = (
                v_true[0] + self.rng.normal() * noise,
                v_true[1] + self.rng.normal() * noise,
            );
            if scenario.gnss_outlier_every > 0
                && index % scenario.gnss_outlier_every == scenario.gnss_outlier_every - 1
            {
                vn += scenario.gnss_outlier_mps;
                self.gnss_outliers += 1;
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
            self.mcap.json(self.ch_gnss, tg_ns as u64, &rec)?;
            self.gnss_records += 1;
            if self.closed && tg_ns == t_ns {
                self.gnss_now = Some(GnssSample {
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
        Ok(())
    }

    /// The truth's response to the device's control at `t_ns` (a projection truth; a physical
    /// one takes the control directly in [`Self::propagate_truth`]).
    fn control_response(&mut self, t_ns: i64) -> Result<(), SimError> {
        if self.closed && self.scenario.integrator != Integrator::Physical {
            if let Some((t_k, x_k, e_k)) = &self.anchor {
                // x_ctrl(t) = Phi(τ) x_ctrl(t_k) + (∫expm) B u_k, τ as the filter computes it.
                let tau = seconds(t_ns) - seconds(*t_k);
                let (a_k, bu_k) = self.device.system(e_k);
                let d = discretize(&a_k, &self.w, tau)?;
                self.x_ctrl = d.phi * x_k + d.integral * bu_k;
            }
        }
        Ok(())
    }

    /// The DG's outputs at `t_ns` from the truth `xt` and the true motion (heading, velocity
    /// north/east), with the control `u` on the truth (or the device's).
    fn dg_sample(
        &mut self,
        t_ns: i64,
        xt: &SVector<f64, NT>,
        heading: f64,
        [vn, ve]: [f64; 2],
        u: [f64; 3],
    ) -> DgSample {
        let scenario = self.scenario;
        let params = self.params;
        DgSample {
            time_ns: t_ns,
            dg: DgReading {
                heading_deg: wrap_heading_deg(heading + xt[1].to_degrees()),
                accel_mps2: params.gravity_mps2 * xt[0]
                    + xt[7]
                    + xt[8]
                    + self.rng.normal() * params.accel_noise_sigma_mps2,
                velocity_mps: match scenario.integrator {
                    Integrator::Projection => vn * xt[1].cos() - ve * xt[1].sin() + xt[2],
                    Integrator::Linearised => vn - ve * xt[1] + xt[2],
                    Integrator::Physical => vn + xt[2],
                },
                control: if self.closed { self.device_u } else { u },
                // The east channel: accelerometer g·alpha + dae_c + dae_r + noise along the axis
                // orthogonal to H, integrator v·e (+ dv_e) in the same three truths.
                east: self.east.then(|| {
                    use dg15::idx::{ALPHA, DAE_C, DAE_R, DV_E};
                    let g = xt[1];
                    EastChannel {
                        accel_mps2: params.gravity_mps2 * xt[ALPHA]
                            + xt[DAE_C]
                            + xt[DAE_R]
                            + self.rng.normal() * self.params15.east.accel_noise_sigma_mps2,
                        velocity_mps: match scenario.integrator {
                            Integrator::Projection => ve * g.cos() + vn * g.sin() + xt[DV_E],
                            Integrator::Linearised => ve + vn * g + xt[DV_E],
                            Integrator::Physical => ve + xt[DV_E],
                        },
                    }
                }),
            },
        }
    }

    /// A device epoch at `t_ns` on the GNSS record `g`: the DG as `process` interpolates it
    /// (between `prev` and `dg`), the filter step, the new control from the posterior (into
    /// `dg`), then the control `process` will read back.
    fn device_epoch(
        &mut self,
        t_ns: i64,
        g: GnssSample,
        prev: DgSample,
        dg: &mut DgSample,
    ) -> Result<(), SimError> {
        let scenario = self.scenario;
        let at = interpolate(&prev, dg, t_ns);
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
                self.device_accel.update(seconds(t_ns), g.velocity_east_mps),
                self.device_accel_north
                    .update(seconds(t_ns), g.velocity_north_mps),
            ],
            ..Default::default()
        };
        let (xh, sigma) = self.device.step(&e)?;
        let kc = scenario.closed_loop_gains;
        let comp = if scenario.compensate_x_drift {
            xh[3]
        } else {
            0.0
        };
        self.device_u = [kc[0] * xh[0] - comp, kc[1] * xh[1], kc[2] * xh[2]];
        dg.dg.control = self.device_u;
        let held = interpolate(&prev, dg, t_ns).control;
        self.device.set_last_control(held);
        let mut e_k = e;
        e_k.dg.control = held;
        self.anchor = Some((t_ns, self.x_ctrl, e_k));
        if let Some(ch) = self.ch_device {
            self.mcap.json(
                ch,
                t_ns as u64,
                &dgkf_writer::messages::ErrorState {
                    timestamp: Time::from_ns(t_ns),
                    x: &xh,
                    sigma: &sigma,
                },
            )?;
        }
        self.device_epochs += 1;
        Ok(())
    }

    /// Writes the `/dg` record `dg` at `t` and the `/truth` record (true heading, truth `xt`).
    fn dg_record(
        &mut self,
        t: f64,
        dg: &DgSample,
        heading: f64,
        xt: &SVector<f64, NT>,
    ) -> Result<(), SimError> {
        let mut rec = serde_json::json!({
            "timestamp": Time::from_ns(self.to_ns(t)),
            "heading_deg": dg.dg.heading_deg,
            "accel_mps2": dg.dg.accel_mps2,
            "velocity_mps": dg.dg.velocity_mps,
        });
        if let Some(east) = dg.dg.east {
            rec["accel_east_mps2"] = east.accel_mps2.into();
            rec["velocity_east_mps"] = east.velocity_mps.into();
        }
        if self.k != [0.0; 3] || self.closed {
            let c = dg.dg.control;
            rec["control"] =
                serde_json::json!({"beta_radps": c[0], "gamma_radps": c[1], "velocity_mps2": c[2]});
        }
        self.mcap.json(self.ch_dg, self.to_ns(t) as u64, &rec)?;
        let truth = serde_json::json!({
            "timestamp": Time::from_ns(self.to_ns(t)),
            "heading_deg": heading,
            "x": &xt.as_slice()[..self.n_truth],
        });
        self.mcap
            .json(self.ch_truth, self.to_ns(t) as u64, &truth)?;
        self.dg_records += 1;
        Ok(())
    }

    /// Propagates the truth from the DG time `t` to the next, in substeps, each with the exact
    /// discretisation. A projection truth follows dg9 (the device's control enters through
    /// x_ctrl); a physical one follows the consistent form with the true east acceleration, and
    /// the device's control acts on it directly.
    fn propagate_truth(&mut self, t: f64, u: [f64; 3]) -> Result<(), SimError> {
        let scenario = self.scenario;
        let (east, closed) = (self.east, self.closed);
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
                    control: if physical && closed { self.device_u } else { u },
                    ..Default::default()
                },
                accel_en_mps2: [ae_j, an_j],
                ..Default::default()
            };
            let (a, bu) = match (east, physical) {
                (false, true) => (
                    embed_matrix(&self.consistent.system_matrix(&e)),
                    embed_vector(&self.model.control(&e)),
                ),
                (false, false) => (
                    embed_matrix(&self.model.system_matrix(&e)),
                    embed_vector(&self.model.control(&e)),
                ),
                (true, true) => (
                    self.consistent15.system_matrix(&e),
                    self.model15.control(&e),
                ),
                (true, false) => (self.model15.system_matrix(&e), self.model15.control(&e)),
            };
            let d = discretize(&a, &self.w, h)?;
            self.x = d.phi * self.x + d.integral * bu;
            if east {
                let noise = SVector::<f64, NT>::from_fn(|_, _| self.rng.normal());
                self.x += sqrt_psd(&d.qd) * noise;
            } else {
                // Nine draws on dg9's block: the same noise as a dg9-only truth.
                let noise = SVector::<f64, 9>::from_fn(|_, _| self.rng.normal());
                let q9: SMatrix<f64, 9, 9> = d.qd.fixed_view::<9, 9>(0, 0).into_owned();
                self.x += embed_vector(&(sqrt_psd(&q9) * noise));
            }
        }
        Ok(())
    }

    /// Closes the log.
    fn finish(self) -> Result<SimStats, SimError> {
        self.mcap.finish()?.commit()?;
        Ok(SimStats {
            duration_s: self.scenario.duration_s,
            dg_records: self.dg_records,
            gnss_records: self.gnss_records,
            gnss_outliers: self.gnss_outliers,
            device_epochs: self.device_epochs,
        })
    }
}
