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

/// Three participants drawn from the default population (seeded), ids p01–p03.
fn participants() -> (Vec<dataset::study::Participant>, dataset::study::Population) {
    use rand::SeedableRng;
    let population = dataset::study::Population::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let parts = (1..=3)
        .map(|i| dataset::study::Participant {
            driver_id: format!("p{i:02}"),
            traits: population.draw_participant(&mut rng),
        })
        .collect();
    (parts, population)
}

#[test]
fn the_oracle_designers_are_the_evaluators_on_other_seeds_and_off_by_default() {
    use pipeline::advise::{
        Designers, MAX_ORACLE_SEEDS, ORACLE_SEEDS, SEEDS, StageOptions, evaluators_of,
        oracle_designers_of,
    };
    use std::collections::BTreeSet;
    // Off by default: the stage's default designers are the deterministic EDMs.
    assert_eq!(
        StageOptions::default().designers,
        Designers::Edm { noise_seeds: 0 }
    );
    assert!(!StageOptions::default().loss_split);
    assert_eq!(ORACLE_SEEDS, SEEDS);

    let (parts, population) = participants();
    let held: BTreeSet<String> = ["p01".to_owned(), "p03".to_owned()].into();
    for plan_seed in [0_u64, 1, 42, u64::MAX] {
        let eval = evaluators_of(&parts, &held, &population, plan_seed);
        let oracle = oracle_designers_of(&parts, &held, &population, plan_seed, MAX_ORACLE_SEEDS)
            .expect("oracle");
        assert_eq!(eval.len(), 2 * SEEDS as usize);
        assert_eq!(oracle.len(), 2 * MAX_ORACLE_SEEDS as usize);
        // The same participants with the same habits...
        for d in eval.iter().chain(&oracle) {
            assert!(held.contains(&d.driver_id), "{}", d.driver_id);
            let p = parts
                .iter()
                .find(|p| p.driver_id == d.driver_id)
                .expect("p");
            assert_eq!(d.traits, p.traits);
        }
        // ... and not one shared noise draw (and no seed repeated within either set).
        let es: BTreeSet<u64> = eval.iter().map(|d| d.seed).collect();
        let os: BTreeSet<u64> = oracle.iter().map(|d| d.seed).collect();
        assert_eq!(es.len(), eval.len());
        assert_eq!(os.len(), oracle.len());
        assert_eq!(es.intersection(&os).count(), 0, "plan seed {plan_seed}");
    }
    // Out-of-range seed counts are errors, not panics.
    assert!(oracle_designers_of(&parts, &held, &population, 0, 0).is_err());
    assert!(oracle_designers_of(&parts, &held, &population, 0, MAX_ORACLE_SEEDS + 1).is_err());

    // Shared habits, other noise: p01's first oracle drive differs from its first evaluation
    // drive of the same advisory, and each is reproducible.
    let route = route();
    let adv = edm::advisory_for_route(&route, &moderate(), 0.1).expect("advisory");
    let eval = evaluators_of(&parts, &held, &population, 3);
    let oracle = oracle_designers_of(&parts, &held, &population, 3, 1).expect("oracle");
    let (e, o) = (&eval[0], &oracle[0]);
    assert_eq!((e.driver_id.as_str(), o.driver_id.as_str()), ("p01", "p01"));
    let (re, ro) = (
        e.drive(&route, &adv).expect("drive"),
        o.drive(&route, &adv).expect("drive"),
    );
    assert_ne!(re.channels().v_mps, ro.channels().v_mps);
    assert_eq!(o.drive(&route, &adv).expect("drive"), ro);
}
