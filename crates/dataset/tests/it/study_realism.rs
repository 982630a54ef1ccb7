//! Realism statistics: exact values on synthetic drives, the cruise definition, the table, and
//! the default study meeting the realism targets of issue 4.

use dataset::DatasetError;
use dataset::study::stats::{self, CruiseRulesRaw};
use dataset::study::{self, StudyConfig};
use traces::{Channels, Phase, RouteSpec, Run, RunRules};

/// A 10 Hz drive of `secs` seconds with speed `v(t)` and a constant advisory `v_ref`.
fn drive(id: &str, secs: f64, v_ref: f64, v: impl Fn(f64) -> f64) -> Run {
    let n = (secs * 10.0).round() as usize + 1;
    let mut c = Channels::with_capacity(n);
    let mut x = 0.0;
    for k in 0..n {
        let t = k as f64 * 0.1;
        let vk = v(t);
        if k > 0 {
            x += 0.5 * (vk + c.v_mps[k - 1]) * 0.1;
        }
        c.t_s.push(t);
        c.x_m.push(x);
        c.v_mps.push(vk);
        c.a_mps2.push(0.0);
        c.v_ref_mps.push(v_ref);
        c.v_limit_mps.push(25.0);
        c.d_tl_m.push(None);
        c.tl_phase.push(Phase::None);
        c.err_mps.push(vk - v_ref);
    }
    Run::new(id, "d1", c, &RunRules::default()).unwrap()
}

/// A sinusoid around a steady advisory: every figure has a closed form.
#[test]
fn sinusoid_has_the_expected_figures() {
    let (amp, period) = (1.5, 40.0);
    let w = 2.0 * std::f64::consts::PI / period;
    let run = drive("sin", 600.0, 15.0, |t| 15.0 + amp * (w * t).sin());
    let s = stats::realism(std::slice::from_ref(&run));
    let r = &s.runs[0];
    // Never slow, advisory steady: all of it is cruise.
    assert!((r.cruise_s - 601.0).abs() < 1e-9, "{}", r.cruise_s);
    // Central differences at 1 s scale the derivative by sin(w)/w.
    let a_std = amp * w * (w.sin() / w) / 2f64.sqrt();
    assert!(
        (r.accel_std_mps2.unwrap() - a_std).abs() < 0.003,
        "{:?}",
        r.accel_std_mps2
    );
    // Two sign changes per period: 3 per minute (the first half-period sets the sign).
    let changes = r.sign_changes_per_min.unwrap();
    assert!((changes - 2.0 * 60.0 / period).abs() < 0.12, "{changes}");
    assert!((r.tracking_rmse_mps - amp / 2f64.sqrt()).abs() < 0.01);
    assert!((r.cruise_rmse_mps.unwrap() - amp / 2f64.sqrt()).abs() < 0.01);
    assert!((r.mean_speed_mps - 15.0).abs() < 0.01);
    assert!((r.duration_s - 600.0).abs() < 1e-9);
    // One run: the cohort is that run.
    assert_eq!(s.cohort.n_runs, 1);
    assert!((s.cohort.accel_std_mps2.unwrap() - a_std).abs() < 0.003);
}

/// Wiggles inside the dead band are not sign changes.
#[test]
fn dead_band_ignores_small_wiggles() {
    let run = drive("flat", 300.0, 15.0, |t| 15.0 + 0.1 * (0.5 * t).sin());
    let r = &stats::realism(std::slice::from_ref(&run)).runs[0];
    // |a| ≤ 0.05 m/s² everywhere: no sign is ever taken.
    assert_eq!(r.sign_changes_per_min, Some(0.0));
}

/// A stop excludes ±20 s around the slow samples; a cruise stretch shorter than 20 s is
/// dropped; a drive that never cruises has no cruise figures.
#[test]
fn cruise_excludes_stops_and_short_stretches() {
    // Cruise 0–100 s, stop (v < 5) 100–120 s, cruise again to 300 s.
    let run = drive("stop", 300.0, 15.0, |t| {
        if (100.0..120.0).contains(&t) {
            2.0
        } else {
            15.0 + 0.5 * (0.2 * t).sin()
        }
    });
    let r = &stats::realism(std::slice::from_ref(&run)).runs[0];
    // Slow samples at 100..=119 s; kept: 0..=79 and 140..=300.
    assert!((r.cruise_s - (80.0 + 161.0)).abs() < 1e-9, "{}", r.cruise_s);

    let slow = drive("slow", 120.0, 15.0, |_| 3.0);
    let r = &stats::realism(std::slice::from_ref(&slow)).runs[0];
    assert_eq!(r.cruise_s, 0.0);
    assert_eq!(r.accel_std_mps2, None);
    assert_eq!(r.sign_changes_per_min, None);
    assert!((r.tracking_rmse_mps - 12.0).abs() < 1e-9);

    let raw = CruiseRulesRaw {
        min_segment_s: 500.0,
        ..CruiseRulesRaw::default()
    };
    let rules = raw.check().unwrap();
    assert_eq!(rules.raw(), &raw);
    assert_eq!(
        CruiseRulesRaw::default().check().unwrap(),
        stats::CruiseRules::default()
    );
    let s = stats::realism_with(std::slice::from_ref(&run), &rules);
    assert_eq!(s.runs[0].cruise_s, 0.0);
    assert_eq!(s.rules, rules);
    for (bad, field) in [
        (
            CruiseRulesRaw {
                step_s: 0.0,
                ..CruiseRulesRaw::default()
            },
            "cruise.step_s",
        ),
        (
            CruiseRulesRaw {
                dead_band_mps2: f64::NAN,
                ..CruiseRulesRaw::default()
            },
            "cruise.dead_band_mps2",
        ),
    ] {
        match bad.check() {
            Err(DatasetError::Config { field: f, .. }) => assert_eq!(f, field),
            other => panic!("expected a config error, got {other:?}"),
        }
    }
}

/// The table has a header, one row per run and the cohort block.
#[test]
fn table_lists_every_run_and_the_cohort() {
    let runs = [
        drive("p01-r1", 200.0, 15.0, |t| 15.0 + (0.1 * t).sin()),
        drive("p01-r2", 200.0, 15.0, |t| 14.0 + (0.2 * t).sin()),
    ];
    let text = stats::realism(&runs).to_string();
    assert!(text.lines().next().unwrap().starts_with("run"));
    assert!(text.contains("p01-r1") && text.contains("p01-r2"));
    assert!(text.contains("cohort: 2 runs"));
    assert!(text.contains("pooled sign changes per minute"));
    let empty = stats::realism(&[]).to_string();
    assert!(empty.contains("cohort: 0 runs"));
}

/// The default study (reference advisories, seed 7) meets the realism targets: cruise
/// acceleration std ≈ 0.2 m/s², 2–3 sign changes per minute, tracking RMSE 1–3 m/s.
#[test]
fn default_study_meets_the_realism_targets() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/route.toml");
    let text = std::fs::read_to_string(path).unwrap();
    let route = toml::from_str::<RouteSpec>(&text).unwrap().check().unwrap();
    let adv = study::reference_advisories(&route, 10).unwrap();
    let s = study::generate(&route, &adv, &StudyConfig::default(), 7).unwrap();
    let st = stats::realism(&s.runs);
    let c = &st.cohort;
    let a_std = c.accel_std_mps2.unwrap();
    let changes = c.sign_changes_per_min.unwrap();
    let rmse = c.tracking_rmse.unwrap();
    assert!((0.15..=0.25).contains(&a_std), "accel std {a_std}");
    assert!((2.0..=3.0).contains(&changes), "sign changes {changes}");
    assert!((1.0..=3.0).contains(&rmse.mean), "rmse {rmse:?}");
    assert!(rmse.min >= 0.5 && rmse.max <= 5.0, "rmse {rmse:?}");
    // A fair share of every drive is cruise, so the figures rest on enough data.
    assert!(c.cruise_s > 0.25 * c.duration.unwrap().mean * c.n_runs as f64);
    assert!(st.runs.iter().all(|r| r.cruise_s >= 60.0));
}
