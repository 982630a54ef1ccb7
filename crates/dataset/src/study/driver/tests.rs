//! Unit tests of the driver's own parts: trait checks, habits, the demand and approach laws,
//! snapshots and retuning, setup checks.

use super::fixtures::*;
use super::*;

#[test]
fn check_returns_the_traits_or_names_the_bad_one() {
    assert_eq!(quiet().check().unwrap().raw(), &quiet());
    let bad = DriverTraits {
        brake_stiffness: 0.9,
        ..quiet()
    };
    match bad.check() {
        Err(DatasetError::Config { field, value, .. }) => {
            assert_eq!(field, "traits.brake_stiffness");
            assert_eq!(value, 0.9);
        }
        other => panic!("expected a config error, got {other:?}"),
    }
}

#[test]
fn habits_scale_and_cap_the_limits() {
    let h = habits(DriverTraits {
        aggressiveness: 1.25,
        accel_max_mps2: 3.0,
        brake_max_mps2: 2.0,
        ..quiet()
    });
    assert_eq!(h.delay, 10);
    assert_eq!(h.a_lim, VEHICLE_ACCEL_MPS2); // 3.75 capped
    assert_eq!(h.b_lim, 2.5);
    assert_eq!(h.b_onset, 2.5);
    assert_eq!(h.v_floor, 1.5); // a rolling stopper's floor is their rolling speed
    assert_eq!(h.v_sign, 1.5);
    let full = habits(DriverTraits {
        full_stop: true,
        ..quiet()
    });
    assert_eq!((full.v_floor, full.v_sign), (CREEP_FLOOR_MPS, 0.0));
}

#[test]
fn pedal_demand_is_soft_limited() {
    let h = habits(quiet());
    // 2·tanh(0.45·2/2) and −2.5·tanh(0.55·4/2.5).
    assert!((pedal_demand(&h, 2.0) - 0.843_798_010_500_015_8).abs() < 1e-15);
    assert!((pedal_demand(&h, -4.0) + 1.766_048_300_993_088_3).abs() < 1e-15);
    assert!((pedal_demand(&h, 1e3) - 2.0).abs() < 1e-12);
    assert!((pedal_demand(&h, -1e3) + 2.5).abs() < 1e-12);
}

#[test]
fn follow_demand_reads_the_advisory_at_the_preview_point() {
    let h = habits(DriverTraits {
        offset_mps: 1.0,
        ..quiet()
    });
    // 10 m/s up to 40 m, 20 m/s from 41 m; at 10 m/s the preview point is 5 + 2·10 = 25 m
    // ahead, so a driver at 10 m reads 10 m/s and one at 20 m reads 20 m/s.
    let adv = Advisory::new(
        traces::AdvisoryBasis::Position,
        vec![0.0, 40.0, 41.0],
        vec![10.0, 10.0, 20.0],
    )
    .unwrap();
    // Aim 10 + 1 (offset, full weight above 8 m/s): error 1 m/s.
    let at10 = follow_demand(&h, &seen_now(0.0, 10.0, 10.0), &adv, 0.0);
    assert!((at10 - pedal_demand(&h, 1.0)).abs() < 1e-15);
    let at20 = follow_demand(&h, &seen_now(0.0, 20.0, 10.0), &adv, 0.5);
    assert!((at20 - pedal_demand(&h, 11.5)).abs() < 1e-15);
}

#[test]
fn approach_law_values() {
    // Faster than the crawl allows at 8 m: constant deceleration to 1.5 m/s there.
    assert_eq!(approach(4.0, 8.0, 0.0, 0.55, 2.5), -(16.0 - 2.25) / 16.0);
    // Slower: creep up at the brake gain.
    assert!((approach(1.0, 8.0, 0.0, 0.55, 2.5) - 0.275).abs() < 1e-15);
    // At 0.5 m the crawl allows sqrt(2·0.5·0.5) m/s.
    let allowed = 0.5_f64.sqrt();
    let a = approach(1.0, 0.5, 0.0, 0.55, 2.5);
    assert!((a + (1.0 - allowed * allowed) / 1.0).abs() < 1e-15);
    // Past the point: hold the brake, or settle on the target.
    assert_eq!(approach(1.0, -0.1, 0.0, 0.55, 2.5), -2.5);
    assert!((approach(0.02, -0.1, 0.0, 0.55, 2.5) + 0.011).abs() < 1e-15);
}

/// Forking and retuning: a restored drive repeats itself bit for bit, retuning to the same
/// traits changes nothing, and other traits change the future but not the past.
#[test]
fn snapshots_restore_and_retune_keeps_the_state() {
    use rand::SeedableRng;
    let route = light_road();
    let adv = Advisory::new(traces::AdvisoryBasis::Position, vec![0.0], vec![15.0]).unwrap();
    let setup = DriveSetup {
        route: &route,
        advisory: &adv,
        dt_s: DT,
        max_duration_s: 600.0,
    };
    let noisy = DriverTraits {
        attention_sd_mps: 1.0,
        ..quiet()
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let mut d = Driver::new(&setup, &noisy.check().unwrap(), DT, &mut rng);
    for _ in 0..300 {
        d.step(&mut rng);
    }
    let snap = d.snapshot();
    let past: Vec<f64> = d.trace.v.clone();
    let future = |d: &mut Driver<'_>| -> Vec<u64> {
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        (0..80)
            .map(|_| {
                d.step(&mut r);
                d.v().to_bits()
            })
            .collect()
    };
    let first = future(&mut d);
    d.restore(&snap);
    assert_eq!(d.trace.v, past);
    assert_eq!(future(&mut d), first);
    d.restore(&snap);
    d.retune(&noisy.check().unwrap());
    assert_eq!(future(&mut d), first);
    d.restore(&snap);
    let bolder = DriverTraits {
        offset_mps: 2.0,
        reaction_s: 0.5,
        ..noisy
    };
    d.retune(&bolder.check().unwrap());
    let other = future(&mut d);
    assert_ne!(other, first);
    assert_eq!(d.trace.v[..past.len()], past[..]);
    // After a restore the original habits are back.
    d.restore(&snap);
    assert_eq!(future(&mut d), first);
}

#[test]
fn setup_steps_are_checked() {
    let route = light_road();
    let adv = Advisory::new(traces::AdvisoryBasis::Position, vec![0.0], vec![5.0]).unwrap();
    let setup = DriveSetup {
        route: &route,
        advisory: &adv,
        dt_s: 0.1,
        max_duration_s: 60.0,
    };
    assert_eq!(setup.steps().unwrap(), (0.1, 600));
    for (dt, max, field) in [(1.5, 60.0, "dt_s"), (0.1, 59.0, "max_duration_s")] {
        let bad = DriveSetup {
            dt_s: dt,
            max_duration_s: max,
            ..setup
        };
        match bad.steps() {
            Err(DatasetError::Config { field: f, .. }) => assert_eq!(f, field),
            other => panic!("expected a config error, got {other:?}"),
        }
    }
}
