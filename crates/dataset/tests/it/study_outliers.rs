//! The outlier rule: it removes exactly the planted bad runs, never a clean one, and each of
//! its checks fires on the fault it is meant for.

use dataset::DatasetError;
use dataset::study::{
    self, Fault, OutlierRules, OutlierRulesRaw, RemovalReason, StudyConfig, StudyConfigRaw,
};
use proptest::prelude::*;
use traces::{Advisory, Channels, Phase, Route, RouteSpec, Run, RunRulesRaw};

fn route() -> Route {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/route.toml");
    let text = std::fs::read_to_string(path).unwrap();
    toml::from_str::<RouteSpec>(&text).unwrap().check().unwrap()
}

fn advisories(route: &Route) -> Vec<Advisory> {
    study::reference_advisories(route, 10).unwrap()
}

fn config(participants: usize, bad_runs: usize) -> StudyConfig {
    StudyConfigRaw {
        participants,
        bad_runs,
        ..StudyConfigRaw::default()
    }
    .check()
    .unwrap()
}

/// Whether a removal reason is the one the planted fault should trigger.
fn explains(fault: &Fault, reason: &RemovalReason) -> bool {
    match fault {
        Fault::Abandoned { .. } => matches!(reason, RemovalReason::IncompleteCoverage { .. }),
        Fault::SpeedFrozen { .. } | Fault::LoggerHang { .. } => {
            matches!(reason, RemovalReason::FrozenSpeed { .. })
        }
        Fault::SpeedDropout { .. } => matches!(
            reason,
            RemovalReason::SpeedPositionMismatch { .. }
                | RemovalReason::ImpossibleAcceleration { .. }
        ),
    }
}

/// For several seeds, the removed runs are exactly the planted ones, for the right reason.
#[test]
fn finds_exactly_the_planted_runs() {
    let route = route();
    let adv = advisories(&route);
    let cfg = config(12, 4);
    let mut kinds = std::collections::HashSet::new();
    for seed in 1..=6 {
        let s = study::generate(&route, &adv, &cfg, seed).unwrap();
        assert_eq!(s.planted.len(), 4);
        assert_eq!(s.runs.len(), 24 - 4);
        let mut planted: Vec<&str> = s.planted.iter().map(|p| p.run_id.as_str()).collect();
        let mut removed: Vec<&str> = s.removed.iter().map(|r| r.run_id.as_str()).collect();
        planted.sort_unstable();
        removed.sort_unstable();
        assert_eq!(removed, planted, "seed {seed}");
        for p in &s.planted {
            let r = s.removed.iter().find(|r| r.run_id == p.run_id).unwrap();
            assert!(
                explains(&p.fault, &r.reason),
                "{:?} removed as {}",
                p.fault,
                r.reason
            );
            kinds.insert(std::mem::discriminant(&p.fault));
        }
        assert!(s.runs.iter().all(|r| !planted.contains(&r.run_id())));
    }
    assert_eq!(
        kinds.len(),
        4,
        "every kind of fault was planted at least once"
    );
}

/// With nothing planted, the rule removes nothing from full default-size studies.
#[test]
fn clean_runs_are_never_flagged() {
    let route = route();
    let adv = advisories(&route);
    let cfg = config(36, 0);
    for seed in [2, 5, 9] {
        let s = study::generate(&route, &adv, &cfg, seed).unwrap();
        assert!(s.removed.is_empty(), "seed {seed}: {:?}", s.removed);
        assert_eq!(s.runs.len(), 72);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(10))]

    /// Whatever the seed, planted runs are removed and clean ones kept.
    #[test]
    fn planted_faults_are_always_found(seed in any::<u64>()) {
        let route = route();
        let adv = advisories(&route);
        let s = study::generate(&route, &adv, &config(2, 2), seed).unwrap();
        let mut planted: Vec<String> = s.planted.iter().map(|p| p.run_id.clone()).collect();
        let mut removed: Vec<String> = s.removed.iter().map(|r| r.run_id.clone()).collect();
        planted.sort();
        removed.sort();
        prop_assert_eq!(removed, planted);
        prop_assert_eq!(s.runs.len(), 2);
    }
}

/// A clean synthetic drive over a 1000 m road: speed 10 ± 0.5 m/s, position integrated exactly.
fn synthetic() -> Channels {
    let n = 1001;
    let mut c = Channels::with_capacity(n);
    let mut x = 0.0;
    for k in 0..n {
        let t = k as f64 * 0.1;
        let v = 10.0 + 0.5 * (0.1 * t).sin();
        if k > 0 {
            x += 0.5 * (v + c.v_mps[k - 1]) * 0.1;
        }
        c.t_s.push(t);
        c.x_m.push(x);
        c.v_mps.push(v);
        c.a_mps2.push(0.05 * (0.1 * t).cos());
        c.v_ref_mps.push(10.0);
        c.v_limit_mps.push(15.0);
        c.d_tl_m.push(None);
        c.tl_phase.push(Phase::None);
        c.err_mps.push(v - 10.0);
    }
    c
}

fn run(c: Channels) -> Run {
    let rules = RunRulesRaw {
        min_duration_s: 10.0,
        ..RunRulesRaw::default()
    }
    .check()
    .unwrap();
    Run::new("s", "d", c, &rules).unwrap()
}

fn fix_err(c: &mut Channels) {
    for k in 0..c.len() {
        c.err_mps[k] = c.v_mps[k] - c.v_ref_mps[k];
    }
}

/// Each check fires on its own fault, with the numbers in the reason.
#[test]
fn each_check_fires_on_its_fault() {
    let rules = OutlierRules::default();
    let clean = synthetic();
    let length = clean.x_m[clean.len() - 1];
    assert_eq!(rules.screen(&run(clean.clone()), length), None);

    // Abandoned: a route twice as long as the drive.
    match rules.screen(&run(clean.clone()), 2.0 * length) {
        Some(RemovalReason::IncompleteCoverage {
            covered_m, route_m, ..
        }) => {
            assert!((covered_m - length).abs() < 1e-9);
            assert!((route_m - 2.0 * length).abs() < 1e-9);
        }
        other => panic!("{other:?}"),
    }

    // Speed stuck for 6 s (position still advancing as before).
    let mut c = clean.clone();
    for k in 300..360 {
        c.v_mps[k] = c.v_mps[300];
    }
    fix_err(&mut c);
    match rules.screen(&run(c), length) {
        Some(RemovalReason::FrozenSpeed {
            t_s, duration_s, ..
        }) => {
            assert!((t_s - 30.0).abs() < 1e-9);
            assert!((duration_s - 5.9).abs() < 1e-9);
        }
        other => panic!("{other:?}"),
    }

    // Speed reading 0 for 4 s while the position advances 40 m.
    let mut c = clean.clone();
    for k in 300..340 {
        c.v_mps[k] = 0.0;
    }
    fix_err(&mut c);
    match rules.screen(&run(c), length) {
        Some(RemovalReason::SpeedPositionMismatch {
            dx_m, integral_m, ..
        }) => {
            assert!(dx_m - integral_m > 5.0);
        }
        other => panic!("{other:?}"),
    }

    // A 1.2 m/s jump in one step: 12 m/s², and nothing else wrong.
    let mut c = clean.clone();
    for k in 500..c.len() {
        c.v_mps[k] += 1.2;
        c.x_m[k] += 1.2 * 0.1 * (k - 500) as f64 + 0.06;
    }
    fix_err(&mut c);
    match rules.screen(&run(c), length) {
        Some(RemovalReason::ImpossibleAcceleration {
            t_s,
            a_mps2,
            limit_mps2,
        }) => {
            assert!((t_s - 49.9).abs() < 1e-9);
            assert!(a_mps2 > 11.0 && limit_mps2 == 8.0);
        }
        other => panic!("{other:?}"),
    }
}

/// Reasons print their numbers; invalid thresholds are rejected.
#[test]
fn reasons_print_and_rules_check() {
    let r = RemovalReason::IncompleteCoverage {
        covered_m: 2442.0,
        route_m: 8046.7,
        min_coverage: 0.95,
    };
    assert_eq!(
        r.to_string(),
        "incomplete route coverage: 2442 m of 8047 m (30 %, needs 95 %)"
    );
    let bad = OutlierRulesRaw {
        max_abs_accel_mps2: -1.0,
        ..OutlierRulesRaw::default()
    };
    match bad.check() {
        Err(DatasetError::Config { field, .. }) => assert_eq!(field, "outliers.max_abs_accel_mps2"),
        other => panic!("{other:?}"),
    }
    assert_eq!(
        OutlierRulesRaw::default().check().unwrap(),
        OutlierRules::default()
    );
}
