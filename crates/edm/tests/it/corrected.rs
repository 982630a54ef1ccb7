//! The corrected engine (`simulate_run_corrected`, `simulate_from_corrected`): no residual is
//! the plain EDM bit for bit, a residual cannot push through a required stop, and bad bounds
//! or residuals are refused by name.

use edm::{
    EdmError, SimOptions, Start, State, simulate_from, simulate_from_corrected, simulate_run,
    simulate_run_corrected,
};
use traces::sanity::{DriveRules, drive_violations};

use crate::common::fixture_route;

fn moderate() -> (traces::Route, traces::Advisory, edm::EdmParams) {
    let route = fixture_route();
    let p = edm::calibration("moderate").expect("named").params;
    let adv = edm::advisory_for_route(&route, &p, 0.1).expect("advisory");
    (route, adv, p)
}

#[test]
fn a_zero_residual_is_the_plain_edm_bit_for_bit() {
    let (route, adv, p) = moderate();
    let opts = SimOptions::default();
    let plain = simulate_run(&route, &adv, &p, &opts).expect("plain");
    let mut calls = 0usize;
    let mut counting = |_k: usize, _t: f64, _x: f64, _v: f64, _a: f64| {
        calls += 1;
        0.0
    };
    let corrected =
        simulate_run_corrected(&route, &adv, &p, &opts, 1.0, &mut counting).expect("r=0");
    assert_eq!(corrected, plain);
    assert_eq!(calls, plain.len());
    let mut zero = |_k: usize, _t: f64, _x: f64, _v: f64, _a: f64| 0.0;
    // The backbone's acceleration handed to the corrector is the plain run's channel.
    let mut seen = Vec::new();
    let mut record = |_k: usize, _t: f64, _x: f64, _v: f64, a: f64| {
        seen.push(a);
        0.0
    };
    simulate_run_corrected(&route, &adv, &p, &opts, 0.0, &mut record).expect("bound 0");
    assert_eq!(seen, plain.channels().a_mps2);

    let c = plain.channels();
    let k = 1234;
    let start = Start {
        state: State {
            t_s: c.t_s[k],
            x_m: c.x_m[k],
            v_mps: c.v_mps[k],
        },
        rest_since_s: None,
    };
    let a = simulate_from(&route, &adv, &p, &start, 5.0, 0.1).expect("from");
    let b = simulate_from_corrected(&route, &adv, &p, &start, 5.0, 0.1, 0.5, &mut zero)
        .expect("from, r=0");
    assert_eq!(a, b);
}

#[test]
fn a_residual_speeds_up_the_free_road_but_never_pushes_through_a_stop() {
    let (route, adv, p) = moderate();
    let opts = SimOptions::default();
    let plain = simulate_run(&route, &adv, &p, &opts).expect("plain");
    let mut push = |_k: usize, _t: f64, _x: f64, _v: f64, _a: f64| 1.0;
    let fast = simulate_run_corrected(&route, &adv, &p, &opts, 1.0, &mut push).expect("+1");
    let rules = DriveRules::default();
    let (vp, vf) = (
        drive_violations(&plain, &route, &rules),
        drive_violations(&fast, &route, &rules),
    );
    // Every stop still served, no red crossed, the drive finished.
    assert_eq!(vf.red_crossings, 0, "{vf:?}");
    assert_eq!(vf.signs_not_served, 0, "{vf:?}");
    assert_eq!(vf.unfinished, 0, "{vf:?}");
    assert_eq!(vp.red_crossings + vp.signs_not_served, 0, "{vp:?}");
    // The residual acted: the mean speed is higher and the top speed too.
    let mean = |r: &traces::Run| r.channels().v_mps.iter().sum::<f64>() / r.len() as f64;
    let max = |r: &traces::Run| r.channels().v_mps.iter().copied().fold(0.0, f64::max);
    assert!(
        mean(&fast) > mean(&plain) + 0.1,
        "{} {}",
        mean(&fast),
        mean(&plain)
    );
    assert!(max(&fast) > max(&plain) + 0.1);
    assert!(fast.channels().v_mps.iter().all(|&v| v >= 0.0));
}

#[test]
fn bad_bounds_and_residuals_are_refused_by_name() {
    let (route, adv, p) = moderate();
    let opts = SimOptions::default();
    let mut zero = |_k: usize, _t: f64, _x: f64, _v: f64, _a: f64| 0.0;
    for bound in [-0.1, f64::NAN, 9.5] {
        let e = simulate_run_corrected(&route, &adv, &p, &opts, bound, &mut zero).unwrap_err();
        assert!(
            matches!(
                e,
                EdmError::Option {
                    field: "residual_bound_mps2",
                    ..
                }
            ),
            "{e}"
        );
    }
    let mut big = |k: usize, _t: f64, _x: f64, _v: f64, _a: f64| if k == 50 { 2.0 } else { 0.0 };
    let e = simulate_run_corrected(&route, &adv, &p, &opts, 1.0, &mut big).unwrap_err();
    assert!(
        matches!(e, EdmError::Option { field: "residual", value, .. } if value == 2.0),
        "{e}"
    );
    let mut nan = |_k: usize, _t: f64, _x: f64, _v: f64, _a: f64| f64::NAN;
    let start = Start::from(State::default());
    let e = simulate_from_corrected(&route, &adv, &p, &start, 5.0, 0.1, 1.0, &mut nan).unwrap_err();
    assert!(
        matches!(
            e,
            EdmError::Option {
                field: "residual",
                ..
            }
        ),
        "{e}"
    );
}
