//! The strapdown error model (`dgkf_filter::ins`) against the mechanisation it describes
//! (`dgkf_nav::Strapdown`): errors injected into the IMU readings grow in the mechanised
//! platform exactly as the model's transition matrix predicts.

use dgkf_core::{Epoch, NavState, Platform};
use dgkf_filter::disc::discretize;
use dgkf_filter::ins::{idx, Ins, InsParams, N};
use dgkf_filter::model::Model;
use dgkf_nav::{level_from_specific_force, Strapdown};
use nalgebra::{Rotation3, SVector, Vector3};

#[test]
fn injected_sensor_errors_grow_as_the_model_predicts() {
    let lat = 0.7;
    for heading_deg in [0.0, 60.0, 200.0] {
        let q = level_from_specific_force(&Vector3::new(0.0, 0.0, 9.8), heading_deg).unwrap();
        let mut sd = Strapdown::new(q, lat, 0.0, 0.0);
        let g = sd.earth.gravity_mps2(lat, 0.0);
        let w_true = q.inverse() * sd.earth.rate_enu_radps(lat);
        let f_true = q.inverse() * Vector3::new(0.0, 0.0, g);
        let bg = Vector3::new(2e-5, -1e-5, 3e-5);
        let ba = Vector3::new(2e-3, -1e-3, 0.0);
        let (dt, steps) = (0.01, 2000);
        for _ in 0..steps {
            sd.step(&(w_true + bg), &(f_true + ba), dt);
        }
        // The computed platform is rotated by ψ: C' = R(−ψ) C.
        let r = Rotation3::from_matrix_unchecked(
            sd.c_nb() * q.to_rotation_matrix().matrix().transpose(),
        );
        let psi = -r.scaled_axis();
        let v = sd.velocity_enu_mps;
        let mut measured = SVector::<f64, N>::zeros();
        measured[idx::BETA] = psi.x;
        measured[idx::GAMMA] = psi.z;
        measured[idx::ALPHA] = -psi.y;
        measured[idx::DV_N] = v.y;
        measured[idx::DV_E] = v.x;

        let body_to_platform = q.to_rotation_matrix().into_inner();
        let ins = Ins {
            params: InsParams {
                gravity_mps2: g,
                ..InsParams::default()
            },
        };
        let e = Epoch {
            nav: NavState {
                latitude_deg: lat.to_degrees(),
                ..Default::default()
            },
            platform: Some(Platform {
                body_to_platform,
                zero_rate: None,
                levelled_attitude: None,
                heading_aid: None,
            }),
            ..Default::default()
        };
        let d = discretize(
            &ins.system_matrix(&e),
            &ins.noise_intensity_at(&e),
            dt * steps as f64,
        )
        .unwrap();
        let mut x0 = SVector::<f64, N>::zeros();
        for k in 0..3 {
            x0[idx::BG + k] = bg[k];
        }
        x0[idx::BA] = ba.x;
        x0[idx::BA + 1] = ba.y;
        let predicted = d.phi * x0;
        // The model, like the seed's, omits the Coriolis coupling of velocity errors
        // (2Ω × δv ≈ 4e-6 m/s² at these 0.03 m/s): ~1e-4 m/s over 20 s.
        for (i, name) in dgkf_filter::ins::STATE_NAMES.iter().enumerate().take(5) {
            let (p, m) = (predicted[i], measured[i]);
            let floor = if matches!(i, idx::DV_N | idx::DV_E) {
                1e-4
            } else {
                1e-8
            };
            assert!(
                (p - m).abs() <= 0.01 * p.abs().max(m.abs()) + floor,
                "heading {heading_deg}: {name} predicted {p:e}, mechanised {m:e}"
            );
        }
    }
}
