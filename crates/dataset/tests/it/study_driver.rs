//! The virtual driver's mechanisms one at a time, on a plain road with hand-made advisories:
//! the reaction delay, overshoot from the pedal lag, stochasticity, and the input checks.

use dataset::DatasetError;
use dataset::study::{DriveSetup, DriverTraits, drive};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use traces::{Advisory, AdvisoryBasis, Route, RouteSpec, ZoneSpec};

/// 3 km, one 30 m/s zone, no stops.
fn plain_road() -> Route {
    RouteSpec {
        name: "plain".into(),
        length_m: 3000.0,
        zones: vec![ZoneSpec {
            start_m: 0.0,
            end_m: 3000.0,
            limit_mps: Some(30.0),
            limit_mph: None,
        }],
        stop_signs: vec![],
        signals: vec![],
    }
    .check()
    .unwrap()
}

/// A position-based step from `from` to `to` m/s at 1000 m.
fn step(from: f64, to: f64) -> Advisory {
    Advisory::new(
        AdvisoryBasis::Position,
        vec![0.0, 1000.0, 1000.5, 3000.0],
        vec![from, from, to, to],
    )
    .unwrap()
}

/// A calm, noiseless driver with central traits.
fn quiet() -> DriverTraits {
    DriverTraits {
        reaction_s: 1.0,
        preview_s: 2.0,
        preview_min_m: 5.0,
        gain_accel_per_s: 0.45,
        gain_brake_per_s: 0.55,
        accel_max_mps2: 2.0,
        brake_max_mps2: 2.5,
        aggressiveness: 1.0,
        pedal_lag_s: 0.5,
        offset_mps: 0.0,
        attention_sd_mps: 0.0,
        attention_tau_s: 6.0,
        attention_smooth_s: 5.0,
        brake_stiffness: 1.3,
        stop_decel_mps2: 2.0,
        rolling_speed_mps: 1.5,
        stop_gap_m: 2.0,
        dwell_s: 1.0,
        full_stop: false,
    }
}

fn run_with(adv: &Advisory, traits: &DriverTraits, seed: u64) -> traces::Run {
    let route = plain_road();
    let setup = DriveSetup {
        route: &route,
        advisory: adv,
        dt_s: 0.1,
        max_duration_s: 1800.0,
    };
    drive(
        &setup,
        traits,
        "r",
        "d",
        &mut ChaCha8Rng::seed_from_u64(seed),
    )
    .unwrap()
}

/// First time past 800 m (the start's overshoot has settled) at which the driver decelerates
/// by more than 0.3 m/s².
fn brake_onset(run: &traces::Run) -> f64 {
    let c = run.channels();
    (0..run.len())
        .find(|&k| c.x_m[k] > 800.0 && c.a_mps2[k] < -0.3)
        .map(|k| c.t_s[k])
        .unwrap()
}

/// A longer reaction delay moves the response to an advised slow-down later by the same time.
#[test]
fn reaction_delay_shifts_the_response() {
    let adv = step(15.0, 5.0);
    let fast = run_with(
        &adv,
        &DriverTraits {
            reaction_s: 0.5,
            ..quiet()
        },
        1,
    );
    let slow = run_with(
        &adv,
        &DriverTraits {
            reaction_s: 1.5,
            ..quiet()
        },
        1,
    );
    // Measured from the moment the preview point (5 m + 2 s·v ahead) reaches the step.
    let sees = |run: &traces::Run| {
        let c = run.channels();
        (0..run.len())
            .find(|&k| c.x_m[k] + 5.0 + 2.0 * c.v_mps[k] >= 1000.0)
            .map(|k| c.t_s[k])
            .unwrap()
    };
    let shift = (brake_onset(&slow) - sees(&slow)) - (brake_onset(&fast) - sees(&fast));
    assert!((shift - 1.0).abs() <= 0.15, "onset shift {shift} s");
    // Both settle on the new advice.
    for run in [&fast, &slow] {
        let c = run.channels();
        let k = c.x_m.partition_point(|&x| x < 2000.0);
        assert!((c.v_mps[k] - 5.0).abs() < 0.2, "{}", c.v_mps[k]);
    }
}

/// With the preview the driver starts braking before reaching the step (it reads ahead).
#[test]
fn preview_reads_the_advisory_ahead() {
    let adv = step(15.0, 5.0);
    let run = run_with(&adv, &quiet(), 1);
    let c = run.channels();
    let k = (0..run.len())
        .find(|&k| c.x_m[k] > 800.0 && c.a_mps2[k] < -0.3)
        .unwrap();
    // Look-ahead 5 + 2·15 = 35 m, minus the distance covered during the 1 s delay.
    assert!(
        (940.0..1000.0).contains(&c.x_m[k]),
        "onset at {} m",
        c.x_m[k]
    );
}

/// A brisk, delayed driver with a slow powertrain overshoots a speed-up and swings back; a
/// gentle, quick one does not.
#[test]
fn delay_and_lag_make_the_driver_overshoot() {
    let adv = step(10.0, 20.0);
    let peak_after = |run: &traces::Run| {
        let c = run.channels();
        let k0 = c.x_m.partition_point(|&x| x < 1000.0);
        let peak = (k0..run.len())
            .max_by(|&a, &b| c.v_mps[a].total_cmp(&c.v_mps[b]))
            .unwrap();
        let trough = c.v_mps[peak..]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        (c.v_mps[peak], trough)
    };
    let brisk = DriverTraits {
        gain_accel_per_s: 1.0,
        gain_brake_per_s: 1.0,
        pedal_lag_s: 1.2,
        reaction_s: 1.4,
        ..quiet()
    };
    let (peak, trough) = peak_after(&run_with(&adv, &brisk, 2));
    assert!(peak > 20.5, "peak {peak}");
    assert!(trough < 19.9, "swings back below the advice: {trough}");
    let gentle = DriverTraits {
        gain_accel_per_s: 0.25,
        pedal_lag_s: 0.25,
        reaction_s: 0.5,
        ..quiet()
    };
    let (peak, _) = peak_after(&run_with(&adv, &gentle, 2));
    assert!(peak < 20.15, "peak {peak}");
}

/// The habit offset shifts the cruising speed by about its value.
#[test]
fn offset_shifts_the_cruise_speed() {
    let adv = step(15.0, 15.0);
    let run = run_with(
        &adv,
        &DriverTraits {
            offset_mps: 1.5,
            ..quiet()
        },
        3,
    );
    let c = run.channels();
    let k = c.x_m.partition_point(|&x| x < 2000.0);
    assert!((c.v_mps[k] - 16.5).abs() < 0.1, "{}", c.v_mps[k]);
}

/// The driver is stochastic: the same traits and advisory with other noise give a different
/// drive, which no deterministic model (such as any EDM calibration) can reproduce both of.
#[test]
fn the_same_driver_never_drives_the_same_twice() {
    let adv = step(15.0, 8.0);
    let noisy = DriverTraits {
        attention_sd_mps: 1.5,
        ..quiet()
    };
    let a = run_with(&adv, &noisy, 10);
    let b = run_with(&adv, &noisy, 11);
    let n = a.len().min(b.len());
    let (va, vb) = (&a.channels().v_mps, &b.channels().v_mps);
    let rms = ((0..n).map(|k| (va[k] - vb[k]).powi(2)).sum::<f64>() / n as f64).sqrt();
    assert!(rms > 0.4, "rms difference {rms}");
    // Without noise the drive is a deterministic function of the traits.
    let c = run_with(&adv, &quiet(), 10);
    let d = run_with(&adv, &quiet(), 11);
    assert_eq!(c.channels().v_mps, d.channels().v_mps);
}

/// A driver who cannot finish in time is an error naming the run; bad traits and steps are
/// rejected before driving.
#[test]
fn bad_inputs_are_errors() {
    let route = plain_road();
    let zero = Advisory::new(AdvisoryBasis::Position, vec![0.0], vec![0.0]).unwrap();
    let setup = DriveSetup {
        route: &route,
        advisory: &zero,
        dt_s: 0.1,
        max_duration_s: 60.0,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    match drive(&setup, &quiet(), "stuck", "d", &mut rng) {
        Err(DatasetError::DriveTimeout {
            run_id,
            limit_s,
            x_m,
        }) => {
            assert_eq!(run_id, "stuck");
            assert_eq!(limit_s, 60.0);
            assert!(x_m > 0.0 && x_m < 100.0, "creeps, {x_m} m");
        }
        other => panic!("expected a timeout, got {other:?}"),
    }
    let nan = DriverTraits {
        reaction_s: f64::NAN,
        ..quiet()
    };
    match drive(&setup, &nan, "r", "d", &mut rng) {
        Err(DatasetError::Config { field, .. }) => assert_eq!(field, "traits.reaction_s"),
        other => panic!("expected a config error, got {other:?}"),
    }
    let bad_dt = DriveSetup { dt_s: 0.0, ..setup };
    assert!(matches!(
        drive(&bad_dt, &quiet(), "r", "d", &mut rng),
        Err(DatasetError::Config { .. })
    ));
}
