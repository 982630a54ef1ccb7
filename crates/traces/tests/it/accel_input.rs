//! The acceleration input of the learning features (`WindowSpec::accel`): the recorded channel
//! keeps today's features bit for bit; the backward difference is computed by hand on a small
//! run; windows and the scaler follow the spec's choice.

use traces::learn::{
    AccelInput, F_A, FeatureRow, MinMaxScaler, N_INPUTS, WindowSet, WindowSpec, feature_row,
    features,
};
use traces::{Channels, Phase, Run, RunRules};

/// Five samples at 0.5 s from t = 10 s. Speeds 2, 3, 3.5, 3.5, 2.5 m/s, so the backward
/// differences are 0 (first sample), 2, 1, 0, −2 m/s². The recorded acceleration is
/// deliberately unrelated (a lagging pedal), so the two choices give different features. A
/// light 600 m ahead (beyond a 500 m cap) for the first three samples, none after.
fn hand_made_run() -> Run {
    let v = [2.0, 3.0, 3.5, 3.5, 2.5];
    let v_ref = [3.0, 3.0, 3.0, 4.0, 4.0];
    let c = Channels {
        t_s: vec![10.0, 10.5, 11.0, 11.5, 12.0],
        x_m: vec![0.0, 1.25, 2.875, 4.625, 6.125],
        v_mps: v.to_vec(),
        a_mps2: vec![0.7, 0.9, 1.1, 0.3, -0.4],
        v_ref_mps: v_ref.to_vec(),
        v_limit_mps: vec![20.0; 5],
        d_tl_m: vec![Some(600.0), Some(598.75), Some(597.125), None, None],
        tl_phase: vec![
            Phase::Red,
            Phase::Red,
            Phase::Green,
            Phase::None,
            Phase::None,
        ],
        err_mps: v.iter().zip(v_ref).map(|(v, r)| v - r).collect(),
    };
    let rules = RunRules::DEFAULT.without_min_duration();
    Run::new("hand", "d", c, &rules).unwrap()
}

/// The features as `features` computed them before the acceleration choice existed: the
/// recorded channel as the acceleration input.
fn todays_features(run: &Run, cap: f64) -> Vec<FeatureRow> {
    let c = run.channels();
    (0..run.len())
        .map(|i| {
            [
                c.v_mps[i],
                c.a_mps2[i],
                c.d_tl_m[i].map_or(cap, |d| d.min(cap)),
                c.v_ref_mps[i],
                f64::from(c.tl_phase[i].code()),
                c.err_mps[i],
                0.0,
            ]
        })
        .collect()
}

fn bits(rows: &[FeatureRow]) -> Vec<u64> {
    rows.iter().flatten().map(|v| v.to_bits()).collect()
}

#[test]
fn backward_difference_features_of_a_hand_made_run() {
    let run = hand_made_run();
    let spec = WindowSpec::default().with_accel(AccelInput::BackwardDifference);
    let f = spec.features(&run, None).unwrap();
    let a: Vec<f64> = f.iter().map(|r| r[F_A]).collect();
    // (v[i] − v[i−1]) / 0.5 s, and 0 at the first sample.
    assert_eq!(a, [0.0, 2.0, 1.0, 0.0, -2.0]);
    // Every other feature is the recorded one's.
    let rec = WindowSpec::default().features(&run, None).unwrap();
    for (b, r) in f.iter().zip(&rec) {
        for k in (0..N_INPUTS).filter(|&k| k != F_A) {
            assert_eq!(b[k].to_bits(), r[k].to_bits());
        }
    }
    assert_eq!(
        f[0],
        [2.0, 0.0, 500.0, 3.0, 3.0, -1.0, 0.0],
        "capped distance, red = 3"
    );
    assert_eq!(
        f[4],
        [2.5, -2.0, 500.0, 4.0, 0.0, -1.5, 0.0],
        "no light = cap; no SPaT input, its slot 0"
    );
}

#[test]
fn accel_input_value_is_the_one_definition() {
    let bd = AccelInput::BackwardDifference;
    assert_eq!(bd.value(None, 3.0, 7.0, 9.9), 0.0);
    assert_eq!(bd.value(Some((2.0, 5.0)), 2.5, 6.0, 9.9), 2.0);
    assert_eq!(
        AccelInput::Recorded.value(Some((2.0, 5.0)), 2.5, 6.0, 9.9),
        9.9
    );
    assert_eq!(AccelInput::Recorded.value(None, 2.5, 6.0, -1.5), -1.5);
    for a in AccelInput::ALL {
        assert_eq!(AccelInput::from_name(a.name()), Some(a));
    }
    assert_eq!(AccelInput::Recorded.name(), "recorded");
    assert_eq!(AccelInput::BackwardDifference.name(), "backward_difference");
    assert_eq!(AccelInput::from_name("forward_difference"), None);
}

#[test]
fn recorded_keeps_todays_features_windows_and_scaler_bit_for_bit() {
    // Nothing changes unless asked: the default spec, `new` and `default` read the recorded
    // channel.
    assert_eq!(WindowSpec::default().accel, AccelInput::Recorded);
    assert_eq!(AccelInput::default(), AccelInput::Recorded);
    assert_eq!(
        WindowSpec::new(30, 5, 1, 500.0).unwrap().accel,
        AccelInput::Recorded
    );
    let run = hand_made_run();
    let want = todays_features(&run, 500.0);
    assert_eq!(bits(&features(&run, 500.0)), bits(&want));
    assert_eq!(
        bits(&WindowSpec::default().features(&run, None).unwrap()),
        bits(&want)
    );
    let c = run.channels();
    for (i, w) in want.iter().enumerate() {
        let row = feature_row(
            c.v_mps[i],
            c.a_mps2[i],
            c.d_tl_m[i],
            c.v_ref_mps[i],
            c.tl_phase[i],
            c.err_mps[i],
            500.0,
        );
        assert_eq!(bits(&[row]), bits(&[*w]));
    }
    // Windows of 2 + 1 samples: the inputs are today's rows as f32.
    let spec = WindowSpec::new(2, 1, 1, 500.0).unwrap();
    let set = WindowSet::build(&[&run], None, spec).unwrap();
    assert_eq!(set.len(), 3);
    for (i, o) in set.origin.iter().enumerate() {
        let x: Vec<f32> = want[o.start..o.start + 2]
            .iter()
            .flat_map(|r| &r[..N_INPUTS])
            .map(|&v| v as f32)
            .collect();
        assert_eq!(set.x_of(i), &x[..]);
    }
    let s = MinMaxScaler::fit(&[&run], 500.0).unwrap();
    assert_eq!(s, MinMaxScaler::fit_for(&[&run], None, &spec).unwrap());
    assert_eq!((s.min[F_A], s.max[F_A]), (-0.4, 1.1));
}

#[test]
fn windows_and_scaler_follow_the_backward_difference() {
    let run = hand_made_run();
    let spec = WindowSpec::new(2, 1, 1, 500.0)
        .unwrap()
        .with_accel(AccelInput::BackwardDifference);
    let set = WindowSet::build(&[&run], None, spec).unwrap();
    assert_eq!(set.spec.accel, AccelInput::BackwardDifference);
    // History accelerations of windows starting at 0, 1, 2: the backward difference of the
    // whole run, so a window not starting at the run's start sees its predecessor's speed.
    let a: Vec<Vec<f32>> = (0..set.len())
        .map(|i| set.x_of(i).chunks(N_INPUTS).map(|r| r[F_A]).collect())
        .collect();
    assert_eq!(a, [vec![0.0, 2.0], vec![2.0, 1.0], vec![1.0, 0.0]]);
    // Targets and known channels do not involve the acceleration.
    let rec = WindowSet::build(&[&run], None, spec.with_accel(AccelInput::Recorded)).unwrap();
    assert_eq!((&set.y, &set.known), (&rec.y, &rec.known));
    let s = MinMaxScaler::fit_for(&[&run], None, &spec).unwrap();
    assert_eq!((s.min[F_A], s.max[F_A]), (-2.0, 2.0));
    let r = MinMaxScaler::fit(&[&run], 500.0).unwrap();
    for k in (0..N_INPUTS).filter(|&k| k != F_A) {
        assert_eq!((s.min[k], s.max[k]), (r.min[k], r.max[k]));
    }
    // A bad cap is refused whichever acceleration.
    let bad = WindowSpec {
        d_tl_cap_m: -1.0,
        ..spec
    };
    assert!(MinMaxScaler::fit_for(&[&run], None, &bad).is_err());
}
