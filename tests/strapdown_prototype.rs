//! Issue 6 prototype (not yet `process`): the software DG on the real drive, forward only —
//! levelling and gyro bias at rest, heading from the GNSS course above 5 m/s, the `ins` error
//! model on GNSS velocity with a zero-rate update while stopped, and every estimate fed back
//! into the `dgkf-nav` mechanisation (`ForwardFilter::take_state`). Prints the heading vs GNSS
//! course on straight fast epochs (the metric of `../shared/tools/heading_vs_course.py`).
//! `cargo test --release --test strapdown_prototype -- --ignored --nocapture`
#![allow(clippy::needless_range_loop)]

mod common;
use common::*;

use dgkf_filter::ins::{idx, Ins, InsParams};
use dgkf_filter::model::{EpochInput, ForwardFilter};
use dgkf_nav::{level_from_specific_force, Mounting, Strapdown};
use dgkf_reader::{McapSource, Sample, SampleStream, StreamOptions};
use nalgebra::Vector3;

fn env(k: &str, d: f64) -> f64 {
    std::env::var(k)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(d)
}

#[test]
#[ignore = "prototype: run by hand (see the module doc)"]
fn software_dg_on_the_real_drive_forward_only() {
    let path = shared().join("data/drive_0708.mcap").display().to_string();
    let outage: Vec<(f64, f64)> = Vec::new();
    let mut s = SampleStream::new(
        McapSource::open(std::path::Path::new(&path)).unwrap(),
        StreamOptions::default(),
    );
    let mut samples = Vec::new();
    while let Some(x) = s.next_sample() {
        let x = x.unwrap();
        if matches!(x, Sample::Imu(_) | Sample::Gnss(_)) {
            samples.push(x);
        }
    }
    let m = match s.transforms().first() {
        Some(t) => {
            let [x, y, z, w] = t.rotation;
            Mounting::from_ros_quaternion(x, y, z, w).unwrap()
        }
        None => Mounting::identity(),
    };
    let imus: Vec<_> = samples
        .iter()
        .filter_map(|x| {
            if let Sample::Imu(i) = x {
                Some(*i)
            } else {
                None
            }
        })
        .collect();
    let gnss: Vec<_> = samples
        .iter()
        .filter_map(|x| {
            if let Sample::Gnss(g) = x {
                Some(*g)
            } else {
                None
            }
        })
        .collect();
    let base = |v: [f64; 3]| m.to_base(&Vector3::from(v));
    let lat0 = gnss[0].latitude_deg.to_radians();
    // Rest at the start: level and initial gyro bias from the first second.
    let n0 = 100;
    let f0: Vector3<f64> = imus[..n0]
        .iter()
        .map(|i| base(i.linear_acceleration_mps2))
        .sum::<Vector3<f64>>()
        / n0 as f64;
    let w0: Vector3<f64> = imus[..n0]
        .iter()
        .map(|i| base(i.angular_velocity_radps))
        .sum::<Vector3<f64>>()
        / n0 as f64;
    let q = level_from_specific_force(&f0, 0.0).unwrap();
    let mut sd = Strapdown::new(
        q,
        lat0,
        gnss[0].longitude_deg.to_radians(),
        gnss[0].altitude_m,
    );
    let earth_b = q.inverse() * sd.earth.rate_enu_radps(lat0);
    let mut bg = w0 - Vector3::new(0.0, 0.0, earth_b.z);
    let mut ba = Vector3::zeros();
    eprintln!(
        "initial gyro bias deg/h {:?}",
        (bg * 3600f64.to_degrees()).as_slice()
    );
    let deg = std::f64::consts::PI / 180.0;
    let ins = Ins {
        params: InsParams {
            gyro_noise_rad_per_rt_s: [
                env("ARW", 0.02) * deg,
                env("ARWY", 0.2) * deg,
                env("ARW", 0.02) * deg,
            ],
            accel_noise_mps_per_rt_s: env("VRW", 0.02),
            gyro_bias_walk_radps_per_rt_s: env("BGW", 5.0) * deg / 3600.0,
            accel_bias_walk_mps2_per_rt_s: 2e-4,
            initial_gyro_bias_sigma_radps: 30.0 * deg / 3600.0,
            initial_accel_bias_sigma_mps2: 0.1,
            initial_heading_sigma_rad: 3.0 * deg,
            initial_tilt_sigma_rad: 1.0 * deg,
            ..InsParams::default()
        },
    };
    let mut kf: Option<ForwardFilter<Ins, 10, 3>> = None;
    let (mut gi, mut zsum, mut zn) = (0usize, 0.0, 0usize);
    let t_gnss0 = gnss[0].time_ns;
    let mut out = Vec::new(); // (t, heading, speed, course)
    let mut fsum = Vector3::zeros();
    let mut fn_ = 0usize;
    for k in 0..imus.len() - 1 {
        let i = imus[k];
        let dt = (imus[k + 1].time_ns - i.time_ns) as f64 * 1e-9;
        let w = base(i.angular_velocity_radps) - bg;
        let f = base(i.linear_acceleration_mps2) - Vector3::new(ba.x, ba.y, 0.0);
        sd.step(&w, &f, dt);
        fsum += sd.specific_force_enu_mps2;
        fn_ += 1;
        let earth_b = sd.q_nb.inverse() * sd.earth.rate_enu_radps(sd.latitude_rad);
        zsum += w.z - earth_b.z;
        zn += 1;
        let t_next = imus[k + 1].time_ns;
        while gi < gnss.len() && gnss[gi].time_ns <= t_next {
            let g = gnss[gi];
            gi += 1;
            let rel = (g.time_ns - t_gnss0) as f64 * 1e-9;
            let in_outage = outage.iter().any(|&(a, d)| rel >= a && rel < a + d);
            let speed = g.velocity_north_mps.hypot(g.velocity_east_mps);
            let course = g.velocity_east_mps.atan2(g.velocity_north_mps);
            sd.height_m = g.altitude_m;
            sd.latitude_rad = g.latitude_deg.to_radians();
            if kf.is_none() {
                if speed > 5.0 && !in_outage {
                    let gamma = (sd.heading_deg().to_radians() - course + std::f64::consts::PI)
                        .rem_euclid(2.0 * std::f64::consts::PI)
                        - std::f64::consts::PI;
                    sd.remove_platform_error(&Vector3::new(0.0, 0.0, gamma));
                    sd.velocity_enu_mps =
                        Vector3::new(g.velocity_east_mps, g.velocity_north_mps, 0.0);
                    kf = Some(ForwardFilter::new(&ins, None));
                    eprintln!("aligned at {rel:.1} s, speed {speed:.1}");
                } else {
                    zsum = 0.0;
                    zn = 0;
                    fsum = Vector3::zeros();
                    fn_ = 0;
                    continue;
                }
            }
            let f = kf.as_mut().unwrap();
            let cnb = dgkf_filter::ins::row_major(&sd.c_nb());
            let stopped = speed < 0.2;
            let fmean = fsum / fn_.max(1) as f64;
            let e = EpochInput {
                time_ns: g.time_ns,
                time_s: g.time_ns as f64 * 1e-9,
                latitude_rad: g.latitude_deg.to_radians(),
                gnss_velocity_north_mps: g.velocity_north_mps,
                gnss_velocity_east_mps: g.velocity_east_mps,
                gnss_velocity_sigma_mps: g.velocity_sigma_mps.unwrap_or(0.05).max(0.02),
                dg_velocity_mps: sd.velocity_enu_mps.y,
                dg_velocity_east_mps: sd.velocity_enu_mps.x,
                accel_east_mps2: fmean.x,
                accel_north_mps2: fmean.y,
                body_to_platform: cnb,
                zero_rate: (stopped && zn > 0)
                    .then(|| (zsum / zn as f64, 0.2 * deg / (zn as f64).sqrt())),
                ..Default::default()
            };
            f.step_with(&e, !in_outage).unwrap();
            let x = f.take_state();
            sd.remove_platform_error(&Vector3::new(x[idx::BETA], -x[idx::ALPHA], x[idx::GAMMA]));
            sd.velocity_enu_mps.y -= x[idx::DV_N];
            sd.velocity_enu_mps.x -= x[idx::DV_E];
            for j in 0..3 {
                bg[j] += x[idx::BG + j];
            }
            ba.x += x[idx::BA];
            ba.y += x[idx::BA + 1];
            zsum = 0.0;
            zn = 0;
            fsum = Vector3::zeros();
            fn_ = 0;
            out.push((
                rel,
                sd.heading_deg(),
                speed,
                course.to_degrees().rem_euclid(360.0),
                in_outage,
            ));
        }
    }
    eprintln!(
        "final gyro bias deg/h {:?}",
        (bg * 3600f64.to_degrees()).as_slice()
    );
    // Metric: straight fast epochs: speed > 5, course rate < 2 deg/s (±1 epoch).
    let mut e2 = Vec::new();
    let mut e2o = Vec::new();
    let mut emean = Vec::new();
    for k in 1..out.len() - 1 {
        let d = |a: f64, b: f64| ((a - b + 540.0) % 360.0) - 180.0;
        let r1 = d(out[k].3, out[k - 1].3).abs() / (out[k].0 - out[k - 1].0);
        let r2 = d(out[k + 1].3, out[k].3).abs() / (out[k + 1].0 - out[k].0);
        if out[k].2 > 5.0 && r1.max(r2) < 2.0 {
            let e = d(out[k].1, out[k].3);
            e2.push(e * e);
            emean.push(e);
            if out[k].4 {
                e2o.push(e * e);
            }
        }
    }
    let rms = |v: &Vec<f64>| (v.iter().sum::<f64>() / v.len().max(1) as f64).sqrt();
    let mean = emean.iter().sum::<f64>() / emean.len() as f64;
    eprintln!("forward heading vs course: RMS {:.3} deg (mean {mean:+.3}) over {} epochs; inside outages {:.3} deg over {}", rms(&e2), e2.len(), rms(&e2o), e2o.len());
    // The prototype's level today (2026-12-13: 1.15 deg), not the target (< 0.75 deg).
    assert!(rms(&e2) < 1.5 && e2.len() > 700);
}
