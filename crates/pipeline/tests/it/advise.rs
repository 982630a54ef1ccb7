//! The advise stage's driver models: the designers' residual noise (none for a run the EDM
//! itself drove), and the noisy EDM's determinism.

use advisory::DriverModel;
use pipeline::advise::{EdmDriver, Noise, residual_noise};

fn route() -> traces::Route {
    dataset::read_route(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fixtures/route.toml"
    ))
    .expect("route")
}

fn moderate() -> edm::EdmParams {
    edm::calibration("moderate").expect("calibration").params
}

#[test]
fn an_edm_drive_has_no_residual_noise_against_its_own_edm() {
    let route = route();
    let params = moderate();
    let adv = edm::advisory_for_route(&route, &params, 0.1).expect("advisory");
    let edm = EdmDriver {
        id: "m".into(),
        params,
        noise: None,
    };
    let run = edm.drive(&route, &adv).expect("drive");
    let n = residual_noise(&route, &run, &adv, &params).expect("noise");
    assert!(n.sd_mps < 1e-9, "{n:?}");
    assert_eq!(n.length_m, 10.0);
}

#[test]
fn a_noisy_edm_is_deterministic_per_seed_and_noise_free_at_zero() {
    let route = route();
    let params = moderate();
    let adv = edm::advisory_for_route(&route, &params, 0.1).expect("advisory");
    let noise = Noise {
        sd_mps: 1.0,
        length_m: 200.0,
    };
    let drive = |noise: Option<(Noise, u64)>| {
        EdmDriver {
            id: "m".into(),
            params,
            noise,
        }
        .drive(&route, &adv)
        .expect("drive")
    };
    let plain = drive(None);
    let (a, b, c) = (
        drive(Some((noise, 1))),
        drive(Some((noise, 1))),
        drive(Some((noise, 2))),
    );
    assert_eq!(a, b);
    assert_ne!(a.channels().v_mps, c.channels().v_mps);
    assert_ne!(a.channels().v_mps, plain.channels().v_mps);
    let zero = Noise {
        sd_mps: 0.0,
        length_m: 200.0,
    };
    assert_eq!(
        drive(Some((zero, 1))).channels().v_mps,
        plain.channels().v_mps
    );
    // The noise of a noisy drive against the plain EDM: about the sd drawn (one draw over
    // 8 km with a 200 m correlation length; the EDM smooths it, so less, but not nothing).
    let est = residual_noise(&route, &a, &adv, &params).expect("noise");
    assert!(est.sd_mps > 0.2 && est.sd_mps < 1.5, "{est:?}");
}
