//! The hybrid's values: R = 0 is the EDM bit for bit, residuals stay within the bound, the
//! horizon bound acts on a forecast's later steps only and never on a drive, no residual
//! pushes through a red light or a stop sign, same inputs give the same drive, and bad
//! settings are refused by name.

use crate::scene;
use edm::{SimOptions, Start, State};
use hybrid::{HybridConfigRaw, HybridError, squash};
use lstmed::internals::stream_rng;
use lstmed::params::{Architecture, Weights};
use lstmed::{Lstmed, LstmedConfigRaw};
use traces::learn::{AccelInput, MinMaxScaler, WindowSpec};
use traces::sanity::{DriveRules, drive_violations};

/// A randomly initialised model (10 s history, 5 s horizon, 1 Hz): its forecasts are
/// nonsense, which is what the bound and the stop authority must survive.
pub(crate) fn random_model(seed: u64) -> Lstmed {
    let cfg = LstmedConfigRaw {
        n_e: 8,
        n_d: 8,
        history: 10,
        horizon: 5,
        ..LstmedConfigRaw::default()
    }
    .check()
    .expect("config");
    let arch = Architecture::new(&cfg);
    let w = Weights::init(&arch, &mut stream_rng(seed, 0));
    let spec = WindowSpec {
        history: 10,
        horizon: 5,
        stride: 1,
        d_tl_cap_m: 500.0,
        accel: AccelInput::Recorded,
        spat_cap_s: None,
    };
    let scaler = MinMaxScaler {
        min: vec![0.0, -3.0, 0.0, 0.0, 0.0, -10.0],
        max: vec![20.0, 3.0, 500.0, 20.0, 3.0, 10.0],
    };
    Lstmed::new(cfg, spec, scaler, w).expect("model")
}

#[test]
fn a_zero_bound_is_the_edm_bit_for_bit() {
    let (route, adv, p) = scene();
    let model = random_model(3);
    let opts = SimOptions::default();
    let cfg = HybridConfigRaw {
        bound_mps2: 0.0,
        horizon_bound_mps2: None,
        residual: None,
        joint: None,
    }
    .check()
    .expect("R = 0");
    let d = hybrid::drive(&model, &route, &adv, &p, &opts, &cfg).expect("drive");
    let plain = edm::simulate_run(&route, &adv, &p, &opts).expect("edm");
    assert_eq!(d.run, plain);
    assert_eq!(d.stats.abs_sum_mps2, 0.0);
    assert!(d.stats.updates > 100, "{:?}", d.stats);

    let c = plain.channels();
    let start = Start::from(State {
        t_s: c.t_s[900],
        x_m: c.x_m[900],
        v_mps: c.v_mps[900],
    });
    let (tr, _) =
        hybrid::forecast(&route, &adv, &p, &start, &[30.0; 5], 1.0, 0.1, &cfg).expect("forecast");
    let want = edm::simulate_from(&route, &adv, &p, &start, 5.0, 0.1).expect("from");
    assert_eq!(tr, want);
}

#[test]
fn the_horizon_bound_acts_after_a_forecasts_first_step_and_never_on_a_drive() {
    let (route, adv, p) = scene();
    let model = random_model(3);
    let opts = SimOptions::default();
    let at = |r: f64, h: Option<f64>| {
        HybridConfigRaw {
            bound_mps2: r,
            horizon_bound_mps2: h,
            residual: None,
            joint: None,
        }
        .check()
        .expect("bounds")
    };
    let plain = edm::simulate_run(&route, &adv, &p, &opts).expect("edm");
    let c = plain.channels();
    // From the drive's fastest moment: on free road, where the residual acts.
    let k = (0..c.v_mps.len())
        .max_by(|&i, &j| c.v_mps[i].total_cmp(&c.v_mps[j]))
        .expect("samples");
    let start = Start::from(State {
        t_s: c.t_s[k],
        x_m: c.x_m[k],
        v_mps: c.v_mps[k],
    });
    // A learned forecast far above the EDM's: every step's residual saturates.
    let learned = [60.0; 5];
    let forecast = |cfg| {
        hybrid::forecast(&route, &adv, &p, &start, &learned, 1.0, 0.1, &cfg).expect("forecast")
    };
    let (edm, _) = forecast(at(0.0, None));
    let (later, stats) = forecast(at(0.0, Some(2.0)));
    // R = 0: the first second is the EDM's, bit for bit (10 samples at 0.1 s) ...
    assert_eq!(later.v_mps[..10], edm.v_mps[..10]);
    // ... and the later seconds are pulled up by the horizon bound, by at most 2 m/s² more
    // than the EDM's acceleration (speed gained over the EDM ≤ 2 m/s² × the time since 1 s).
    for k in 10..later.v_mps.len() {
        let gain = later.v_mps[k] - edm.v_mps[k];
        let since = (k + 1 - 10) as f64 * 0.1;
        assert!(gain >= 0.0 && gain <= 2.0 * since + 1e-9, "{k}: {gain}");
    }
    assert!(later.v_mps[49] > edm.v_mps[49] + 1.0);
    // Five updates, each asking for more than its bound: the first at R = 0, four at
    // 2 m/s² (tanh of at least 5).
    assert_eq!((stats.updates, stats.saturated), (5, 5));
    let mean = stats.mean_abs_mps2();
    assert!(mean > 4.0 * 2.0 * 0.9999 / 5.0 && mean <= 1.6, "{stats:?}");
    // Unset, the horizon bound is R: the forecast is the one of a uniform bound.
    assert_eq!(at(0.7, None).horizon_bound_mps2(), 0.7);
    assert_eq!(forecast(at(0.7, None)), forecast(at(0.7, Some(0.7))));
    // A drive takes one model step at a time: the horizon bound never reaches it.
    let d = |h| hybrid::drive(&model, &route, &adv, &p, &opts, &at(0.5, h)).expect("drive");
    assert_eq!(d(None), d(Some(3.0)));
}

#[test]
fn a_batch_of_drives_is_one_call_per_drive() {
    let (route, adv, p) = scene();
    let model = random_model(5);
    let cfg = HybridConfigRaw::default().check().expect("default");
    let jobs: Vec<hybrid::DriveJob<'_>> = (0..5)
        .map(|i| {
            let mut raw = p.to_raw();
            raw.a += 0.1 * f64::from(i);
            hybrid::DriveJob {
                advisory: &adv,
                params: raw.check().expect("p"),
                opts: SimOptions::default(),
            }
        })
        .collect();
    let many = hybrid::drive_many(&model, &route, &jobs, &cfg);
    assert_eq!(many.len(), jobs.len());
    let mut runs = Vec::new();
    for (j, d) in jobs.iter().zip(many) {
        let one = hybrid::drive(&model, &route, j.advisory, &j.params, &j.opts, &cfg).expect("one");
        let d = d.expect("batch");
        assert_eq!(d, one);
        runs.push(d.run);
    }
    // The drivers differ, and so do their drives.
    assert!(runs.windows(2).all(|w| w[0] != w[1]));
}

#[test]
fn residuals_are_bounded_and_stops_stay_the_physics() {
    let (route, adv, p) = scene();
    let rules = DriveRules::default();
    for (seed, bound) in [(1, 0.5), (2, 1.0), (5, 3.0)] {
        let model = random_model(seed);
        let cfg = HybridConfigRaw {
            bound_mps2: bound,
            horizon_bound_mps2: None,
            residual: None,
            joint: None,
        }
        .check()
        .expect("bound");
        let opts = SimOptions::default();
        let d = hybrid::drive(&model, &route, &adv, &p, &opts, &cfg).expect("drive");
        let plain = edm::simulate_run(&route, &adv, &p, &opts).expect("edm");
        assert_ne!(d.run, plain, "the residual acted (seed {seed})");
        assert!(d.stats.mean_abs_mps2() <= bound);
        assert!(d.stats.mean_abs_mps2() > 0.0);
        let v = drive_violations(&d.run, &route, &rules);
        assert_eq!(v.red_crossings, 0, "seed {seed}: {v:?}");
        assert_eq!(v.signs_not_served, 0, "seed {seed}: {v:?}");
        assert!(d.run.channels().v_mps.iter().all(|&v| v >= 0.0));
        // Deterministic: the same inputs give the same drive.
        let again = hybrid::drive(&model, &route, &adv, &p, &opts, &cfg).expect("again");
        assert_eq!(again, d);
    }
    // The squashing never leaves [−R, R] and is odd and monotone.
    let mut last = -f64::INFINITY;
    for i in -400..=400 {
        let raw = f64::from(i) * 0.05;
        let r = squash(raw, 0.5);
        assert!(r.abs() <= 0.5 && r >= last, "{raw} → {r}");
        assert_eq!(squash(-raw, 0.5), -r);
        last = r;
    }
    assert_eq!(squash(1e300, 0.5), 0.5);
    assert_eq!(squash(3.0, 0.0), 0.0);
}

#[test]
fn bad_settings_are_refused_by_name() {
    for b in [-0.1, 3.5, f64::NAN, f64::INFINITY] {
        match (HybridConfigRaw {
            bound_mps2: b,
            horizon_bound_mps2: None,
            residual: None,
            joint: None,
        })
        .check()
        {
            Err(HybridError::Config {
                field: "bound_mps2",
                ..
            }) => {}
            other => panic!("{b}: {other:?}"),
        }
        match (HybridConfigRaw {
            horizon_bound_mps2: Some(b),
            ..HybridConfigRaw::default()
        })
        .check()
        {
            Err(HybridError::Config {
                field: "horizon_bound_mps2",
                ..
            }) => {}
            other => panic!("horizon {b}: {other:?}"),
        }
    }
    let (route, adv, p) = scene();
    let model = random_model(1);
    let cfg = HybridConfigRaw::default().check().expect("default");
    assert_eq!(cfg.bound_mps2(), hybrid::DEFAULT_BOUND_MPS2);
    let opts = SimOptions {
        dt_s: 0.3,
        ..SimOptions::default()
    };
    assert!(matches!(
        hybrid::drive(&model, &route, &adv, &p, &opts, &cfg),
        Err(HybridError::Step { .. })
    ));
    let start = Start::from(State::default());
    assert!(matches!(
        hybrid::forecast(&route, &adv, &p, &start, &[], 1.0, 0.1, &cfg),
        Err(HybridError::NoForecast)
    ));
}
