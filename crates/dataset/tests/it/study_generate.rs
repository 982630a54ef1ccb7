//! Generation of the virtual study: size and ids, advisory assignments, determinism, channel
//! consistency, the red-light guarantee, persistent habits, rolling stops, configuration checks.

use dataset::DatasetError;
use dataset::study::{self, Study, StudyConfig, StudyConfigRaw};
use proptest::prelude::*;
use traces::{Advisory, Phase, Route, RouteSpec, StopKind};

fn route_spec() -> RouteSpec {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/route.toml");
    let text = std::fs::read_to_string(path).unwrap();
    toml::from_str(&text).unwrap()
}

fn route() -> Route {
    route_spec().check().unwrap()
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

fn default_study(route: &Route) -> Study {
    study::generate(route, &advisories(route), &StudyConfig::default(), 7).unwrap()
}

/// Crossings of every light's stop line, as (light x, phase before, phase after).
fn crossings(route: &Route, run: &traces::Run) -> Vec<(f64, Phase, Phase)> {
    let c = run.channels();
    let mut out = Vec::new();
    for sig in route.signals() {
        for k in 0..run.len() - 1 {
            if c.x_m[k] < sig.x_m && c.x_m[k + 1] >= sig.x_m {
                out.push((sig.x_m, sig.phase_at(c.t_s[k]), sig.phase_at(c.t_s[k + 1])));
            }
        }
    }
    out
}

/// 36 participants × 2 runs, one planted bad run removed: 71 kept, and a log naming it.
#[test]
fn default_study_keeps_71_of_72_runs() {
    let route = route();
    let s = default_study(&route);
    assert_eq!(s.participants.len(), 36);
    assert_eq!(s.assignments.len(), 72);
    assert_eq!(s.runs.len(), 71);
    assert_eq!(s.removed.len(), 1);
    assert_eq!(s.planted.len(), 1);
    assert_eq!(s.removed[0].run_id, s.planted[0].run_id);
    for (p, part) in s.participants.iter().enumerate() {
        assert_eq!(part.driver_id, format!("p{:02}", p + 1));
        let mine: Vec<_> = s
            .assignments
            .iter()
            .filter(|a| a.participant == p)
            .collect();
        assert_eq!(mine.len(), 2);
        assert_eq!(mine[0].run_id, format!("p{:02}-r1", p + 1));
        assert_eq!(mine[1].run_id, format!("p{:02}-r2", p + 1));
        assert_ne!(
            mine[0].advisory, mine[1].advisory,
            "two different advisories"
        );
        assert!(mine.iter().all(|a| a.advisory < 10));
    }
    for run in &s.runs {
        let a = s.assignment(run.run_id()).unwrap();
        assert_eq!(run.driver_id(), a.driver_id);
        assert!(run.run_id().starts_with(run.driver_id()));
        assert!((run.dt_s() - 0.1).abs() < 1e-9);
    }
    // Every advisory is used, and no single one dominates.
    let mut uses = [0usize; 10];
    for a in &s.assignments {
        uses[a.advisory] += 1;
    }
    assert!(uses.iter().all(|&u| (1..=20).contains(&u)), "{uses:?}");
}

/// Same seed: the same study bit for bit; another seed: different runs.
#[test]
fn same_seed_same_bits() {
    let route = route();
    let adv = advisories(&route);
    let cfg = config(4, 1);
    let a = study::generate(&route, &adv, &cfg, 11).unwrap();
    let b = study::generate(&route, &adv, &cfg, 11).unwrap();
    let c = study::generate(&route, &adv, &cfg, 12).unwrap();
    assert_eq!(a.runs.len(), b.runs.len());
    assert_eq!(a.removed, b.removed);
    assert_eq!(a.assignments, b.assignments);
    for (ra, rb) in a.runs.iter().zip(&b.runs) {
        let (ca, cb) = (ra.channels(), rb.channels());
        for (xa, xb) in [
            (&ca.t_s, &cb.t_s),
            (&ca.x_m, &cb.x_m),
            (&ca.v_mps, &cb.v_mps),
            (&ca.a_mps2, &cb.a_mps2),
            (&ca.v_ref_mps, &cb.v_ref_mps),
            (&ca.err_mps, &cb.err_mps),
        ] {
            let bits_a: Vec<u64> = xa.iter().map(|v| v.to_bits()).collect();
            let bits_b: Vec<u64> = xb.iter().map(|v| v.to_bits()).collect();
            assert_eq!(bits_a, bits_b);
        }
        assert_eq!(ca.tl_phase, cb.tl_phase);
        assert_eq!(ca.d_tl_m, cb.d_tl_m);
    }
    assert!(a.runs.iter().zip(&c.runs).any(|(x, y)| x != y));
}

/// Every channel is what the route and the advisory say at the driver's position and time.
#[test]
fn channels_follow_route_and_advisory() {
    let route = route();
    let adv = advisories(&route);
    let s = study::generate(&route, &adv, &config(3, 0), 3).unwrap();
    assert_eq!(s.runs.len(), 6);
    for run in &s.runs {
        let a = s.assignment(run.run_id()).unwrap();
        let c = run.channels();
        assert_eq!(c.x_m[0], 0.0);
        assert_eq!(c.v_mps[0], 0.0);
        assert!(c.x_m[run.len() - 1] >= route.length_m());
        assert!(c.x_m[run.len() - 2] < route.length_m());
        for k in 0..run.len() {
            assert!((c.t_s[k] - k as f64 * 0.1).abs() < 1e-9);
            assert!(c.v_mps[k] >= 0.0);
            assert!(c.a_mps2[k].abs() <= 7.0 + 1e-9, "{} at {k}", c.a_mps2[k]);
            assert_eq!(c.v_ref_mps[k], adv[a.advisory].at(c.t_s[k], c.x_m[k]));
            assert_eq!(c.v_limit_mps[k], route.speed_limit_at(c.x_m[k]));
            assert_eq!(
                (c.d_tl_m[k], c.tl_phase[k]),
                route.light_ahead(c.x_m[k], c.t_s[k])
            );
            assert_eq!(c.err_mps[k], c.v_mps[k] - c.v_ref_mps[k]);
            if k + 1 < run.len() {
                assert!(c.x_m[k + 1] >= c.x_m[k]);
                let dv = (c.v_mps[k + 1] - c.v_mps[k]) / 0.1;
                assert!((c.a_mps2[k] - dv).abs() < 1e-6, "a is dv/dt");
            }
        }
        // Eight kilometres in five to fifteen minutes.
        assert!(
            (300.0..900.0).contains(&run.duration_s()),
            "{}",
            run.duration_s()
        );
    }
}

/// No run of the default study crosses a stop line while its light is red.
#[test]
fn default_study_never_runs_a_red_light() {
    let route = route();
    let s = default_study(&route);
    let mut n = 0;
    for run in &s.runs {
        for (x, before, after) in crossings(&route, run) {
            assert!(
                before != Phase::Red && after != Phase::Red,
                "{} crosses the light at {x} m on red",
                run.run_id()
            );
            n += 1;
        }
    }
    assert_eq!(n, 71 * 3, "every kept run crosses every light once");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    /// With the lights' programs shifted at random, drivers still never cross on red.
    #[test]
    fn never_runs_a_red_light_whatever_the_programs(
        seed in any::<u64>(),
        shifts in proptest::collection::vec(0.0f64..60.0, 3),
    ) {
        let mut spec = route_spec();
        for (sig, shift) in spec.signals.iter_mut().zip(&shifts) {
            sig.offset_s += shift;
        }
        let route = spec.check().unwrap();
        let adv = advisories(&route);
        let s = study::generate(&route, &adv, &config(2, 0), seed).unwrap();
        prop_assert_eq!(s.runs.len(), 4);
        for run in &s.runs {
            for (x, before, after) in crossings(&route, run) {
                prop_assert!(
                    before != Phase::Red && after != Phase::Red,
                    "{} crosses the light at {} m on red", run.run_id(), x
                );
            }
        }
    }
}

/// Mean tracking error of a run where the advisory is above 8 m/s, m/s.
fn mean_error(run: &traces::Run) -> f64 {
    let c = run.channels();
    let (mut s, mut n) = (0.0, 0usize);
    for k in 0..run.len() {
        if c.v_ref_mps[k] > 8.0 {
            s += c.err_mps[k];
            n += 1;
        }
    }
    s / n as f64
}

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

/// A participant's habits carry over: the run-level traits stay near the participant's, and
/// the mean over/under-speeding of a participant's two runs is strongly correlated.
#[test]
fn habits_persist_across_a_participants_runs() {
    let route = route();
    let s = default_study(&route);
    let spec = StudyConfig::default().population().raw().offset_mps;
    for a in &s.assignments {
        let p = &s.participants[a.participant].traits;
        assert!((a.traits.offset_mps - p.offset_mps).abs() <= 5.0 * spec.run_sd);
        assert!((a.traits.reaction_s - p.reaction_s).abs() <= 0.3);
        assert_eq!(a.traits.full_stop, p.full_stop);
    }
    let (mut r1, mut r2) = (Vec::new(), Vec::new());
    for p in &s.participants {
        let runs: Vec<_> = s
            .runs
            .iter()
            .filter(|r| r.driver_id() == p.driver_id)
            .collect();
        if runs.len() == 2 {
            r1.push(mean_error(runs[0]));
            r2.push(mean_error(runs[1]));
        }
    }
    assert_eq!(r1.len(), 35);
    let rho = correlation(&r1, &r2);
    assert!(rho > 0.4, "correlation of a participant's runs {rho}");
}

/// The stiff brake: rolling stoppers pass stop signs with residual speed, full stoppers stop,
/// and most stops are incomplete (as the paper reports).
#[test]
fn most_drivers_roll_through_stop_signs() {
    let route = route();
    let s = default_study(&route);
    let signs: Vec<f64> = route
        .stops()
        .iter()
        .filter(|s| s.kind == StopKind::Sign)
        .map(|s| s.x_m)
        .collect();
    let (mut rolled, mut full_ok, mut full_n, mut roll_ok, mut roll_n) = (0, 0, 0, 0, 0);
    for run in &s.runs {
        let full = s.assignment(run.run_id()).unwrap().traits.full_stop;
        let c = run.channels();
        for &xs in &signs {
            let v_min = (0..run.len())
                .filter(|&k| c.x_m[k] >= xs - 15.0 && c.x_m[k] <= xs + 2.0)
                .map(|k| c.v_mps[k])
                .fold(f64::INFINITY, f64::min);
            if v_min > 0.1 {
                rolled += 1;
            }
            if full {
                full_n += 1;
                full_ok += usize::from(v_min < 0.05);
            } else {
                roll_n += 1;
                roll_ok += usize::from(v_min > 0.2);
            }
        }
    }
    let total = s.runs.len() * signs.len();
    assert!(
        rolled * 2 > total,
        "only {rolled} of {total} stops incomplete"
    );
    assert!(full_n > 0 && roll_n > 0);
    assert!(full_ok * 10 >= full_n * 9, "{full_ok}/{full_n} full stops");
    // Rolling stoppers sometimes stop after all: the stiff, lagged brake overshoots.
    assert!(
        roll_ok * 4 >= roll_n * 3,
        "{roll_ok}/{roll_n} rolling stops"
    );
}

/// Invalid configurations are rejected with the field named.
#[test]
fn config_check_rejects_bad_values() {
    let field = |raw: StudyConfigRaw| match raw.check() {
        Err(DatasetError::Config { field, .. }) => field,
        other => panic!("expected a config error, got {other:?}"),
    };
    let d = StudyConfigRaw::default;
    assert_eq!(field(StudyConfigRaw { dt_s: 0.0, ..d() }), "dt_s");
    assert_eq!(
        field(StudyConfigRaw {
            participants: 0,
            ..d()
        }),
        "participants"
    );
    assert_eq!(
        field(StudyConfigRaw {
            bad_runs: 73,
            ..d()
        }),
        "bad_runs"
    );
    assert_eq!(
        field(StudyConfigRaw {
            max_duration_s: 10.0,
            ..d()
        }),
        "max_duration_s"
    );
    let mut raw = d();
    raw.population.reaction_s.min = 2.0;
    raw.population.reaction_s.max = 1.0;
    assert_eq!(field(raw), "population.reaction_s.max");
    let mut raw = d();
    raw.population.offset_mps.participant = study::Dist::Normal {
        mean: 0.0,
        sd: -1.0,
    };
    assert_eq!(field(raw), "population.offset_mps.participant.sd");
    let mut raw = d();
    raw.population.pedal_lag_s.min = 0.0;
    assert_eq!(field(raw), "population.pedal_lag_s.min");
    let mut raw = d();
    raw.population.full_stop_prob = 1.5;
    assert_eq!(field(raw), "population.full_stop_prob");
    let mut raw = d();
    raw.outliers.min_coverage = 0.0;
    assert_eq!(field(raw), "outliers.min_coverage");
}

/// The raw configuration is a file format: it round-trips through TOML, and a partial file
/// keeps the defaults for what it leaves out.
#[test]
fn config_reads_from_toml() {
    let raw = StudyConfigRaw::default();
    let text = toml::to_string(&raw).unwrap();
    assert_eq!(toml::from_str::<StudyConfigRaw>(&text).unwrap(), raw);
    let partial: StudyConfigRaw = toml::from_str(
        "participants = 5\n[population.offset_mps]\nparticipant = { dist = \"uniform\", low = -1.0, high = 1.0 }\nmin = -1.0\nmax = 1.0\n",
    )
    .unwrap();
    assert_eq!(partial.participants, 5);
    assert_eq!(partial.runs_per_participant, 2);
    assert_eq!(partial.population.reaction_s, raw.population.reaction_s);
    assert_eq!(partial.population.offset_mps.run_sd, 0.0);
    assert!(partial.check().is_ok());
    assert!(toml::from_str::<StudyConfigRaw>("participant = 5").is_err());
    assert_eq!(raw.check().unwrap(), StudyConfig::default());
    assert_eq!(StudyConfig::default().to_raw(), raw);
}

/// Each participant needs distinct advisories for their runs.
#[test]
fn too_few_advisories_is_an_error() {
    let route = route();
    let adv = advisories(&route);
    let cfg = StudyConfigRaw {
        participants: 2,
        runs_per_participant: 3,
        bad_runs: 0,
        ..StudyConfigRaw::default()
    }
    .check()
    .unwrap();
    match study::generate(&route, &adv[..2], &cfg, 1) {
        Err(DatasetError::TooFewAdvisories { needed: 3, got: 2 }) => {}
        other => panic!("expected TooFewAdvisories, got {other:?}"),
    }
    // Three runs each with three advisories works, each participant using all three.
    let s = study::generate(&route, &adv[..3], &cfg, 1).unwrap();
    assert_eq!(s.runs.len(), 6);
    for p in 0..2 {
        let mut used: Vec<usize> = s
            .assignments
            .iter()
            .filter(|a| a.participant == p)
            .map(|a| a.advisory)
            .collect();
        used.sort_unstable();
        assert_eq!(used, vec![0, 1, 2]);
    }
}
