//! Car-following mode: behind a slower lead the driver settles at the lead's speed at the
//! IDM-style equilibrium gap, and behind a lead that brakes to a stop it never touches it.

use crate::common;

use common::{constant, road};
use edm::{EdmParamsRaw, Lead, Start, State, simulate_from, simulate_from_following};
use traces::AdvisoryBasis;

fn params() -> edm::EdmParams {
    EdmParamsRaw {
        a: 1.5,
        b: 2.0,
        delta: 4.0,
        theta0: 0.0,
        c1: 1.2,
        time_gap_s: 1.5,
        min_gap_m: 2.0,
        ..EdmParamsRaw::default()
    }
    .check()
    .unwrap()
}

#[test]
fn settles_at_lead_speed_and_equilibrium_gap() {
    let route = road(20_000.0, 25.0, &[], &[]);
    let adv = constant(AdvisoryBasis::Time, 20.0);
    let lead = Lead::constant_speed(0.0, 60.0, 10.0).unwrap();
    let start = Start::from(State {
        t_s: 0.0,
        x_m: 0.0,
        v_mps: 15.0,
    });
    let tr = simulate_from_following(&route, &adv, &params(), &start, 300.0, 0.1, &lead).unwrap();
    let k = tr.len() - 1;
    let gap = 60.0 + 10.0 * tr.t_s[k] - tr.x_m[k];
    // a[1 − (v/v_r)^δ] = a(s*/g)² at v = v_lead: g = (s0 + v·T)/sqrt(1 − (10/20)^4).
    let g_eq = (2.0 + 10.0 * 1.5) / (1.0 - 0.5f64.powi(4)).sqrt();
    assert!((tr.v_mps[k] - 10.0).abs() < 1e-3, "{}", tr.v_mps[k]);
    assert!((gap - g_eq).abs() < 0.05, "gap {gap}, expected {g_eq}");
    // Without the lead it would drive at 20 m/s.
    let free = simulate_from(&route, &adv, &params(), &start, 300.0, 0.1).unwrap();
    assert!((free.v_mps[k] - 20.0).abs() < 1e-3);
}

#[test]
fn lead_braking_to_a_stop_is_never_hit() {
    let route = road(5000.0, 25.0, &[], &[]);
    let adv = constant(AdvisoryBasis::Time, 15.0);
    // Lead at 15 m/s, rear 30 m ahead, brakes at 4 m/s² from t = 5 s to rest at 8.75 s.
    let (mut t, mut x, mut v) = (vec![], vec![], vec![]);
    for k in 0..=400 {
        let tk = k as f64 * 0.1;
        let (xk, vk) = if tk <= 5.0 {
            (30.0 + 15.0 * tk, 15.0)
        } else {
            let tb = (tk - 5.0).min(3.75);
            (30.0 + 75.0 + 15.0 * tb - 2.0 * tb * tb, 15.0 - 4.0 * tb)
        };
        t.push(tk);
        x.push(xk);
        v.push(vk.max(0.0));
    }
    let lead = Lead::new(t, x.clone(), v).unwrap();
    let start = Start::from(State {
        t_s: 0.0,
        x_m: 0.0,
        v_mps: 15.0,
    });
    let tr = simulate_from_following(&route, &adv, &params(), &start, 40.0, 0.1, &lead).unwrap();
    for k in 0..tr.len() {
        let gap = x[k + 1] - tr.x_m[k];
        assert!(gap > 1.0, "gap {gap} at t = {}", tr.t_s[k]);
        assert!(tr.v_mps[k] >= 0.0);
    }
    // At rest behind the stopped lead the gap tends to s0 = 2 m (s*/g = 1 at v = 0).
    let k = tr.len() - 1;
    let gap = x[k + 1] - tr.x_m[k];
    assert!(
        tr.v_mps[k] < 0.05 && (gap - 2.0).abs() < 0.5,
        "v {} gap {gap}",
        tr.v_mps[k]
    );
}
