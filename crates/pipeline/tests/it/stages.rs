//! Every stage on a tiny plan (three virtual participants, one test run, a GA of ten for one
//! generation, one epoch): what each stage hands the next, the progress it reports, and the
//! results' schema, determinism and check.

use std::sync::OnceLock;

use pipeline::eval::forecasts::{self, Origin};
use pipeline::{DataSource, ModelId, Outcome, PlanRaw, Recorder, Stage, StudyData};

fn tiny() -> PlanRaw {
    PlanRaw {
        name: "tiny".to_owned(),
        source: DataSource::VirtualStudy { participants: 3 },
        split: pipeline::SplitSpec::RunTail {
            n_test: 1,
            val_fraction: 0.1,
        },
        population: 10,
        generations: 1,
        epochs: 1,
        uncertainty: Some(pipeline::UncertaintyPlan {
            test_participants: 1,
            val_participants: 1,
            epochs: 1,
        }),
        ..PlanRaw::quick()
    }
}

/// The tiny plan's first two stages, run again (they are deterministic and fast).
fn stages_1_2() -> (pipeline::Plan, StudyData, pipeline::Learning) {
    let plan = tiny().check().expect("plan");
    let data = pipeline::data::load(&plan).expect("data");
    let learning = pipeline::learning::prepare(&plan, &data).expect("learning");
    (plan, data, learning)
}

/// One tiny reproduction shared by the tests, with the progress it reported.
fn outcome() -> &'static (Outcome, Recorder) {
    static ONCE: OnceLock<(Outcome, Recorder)> = OnceLock::new();
    ONCE.get_or_init(|| {
        let plan = tiny().check().expect("valid plan");
        let mut rec = Recorder::default();
        let o = pipeline::run(&plan, &mut rec).expect("tiny reproduction");
        (o, rec)
    })
}

#[test]
fn progress_reports_every_stage_in_order_with_its_units() {
    let (o, rec) = outcome();
    let starts: Vec<Stage> = rec
        .events
        .iter()
        .filter(|(_, e)| e.starts_with("start"))
        .map(|(s, _)| *s)
        .collect();
    assert_eq!(starts, Stage::ALL);
    for stage in Stage::ALL {
        let mine: Vec<&String> = rec
            .events
            .iter()
            .filter(|(s, _)| *s == stage)
            .map(|(_, e)| e)
            .collect();
        assert!(mine[0].starts_with("start"), "{stage}: {mine:?}");
        assert_eq!(mine.last().map(|s| s.as_str()), Some("finish"), "{stage}");
        let total: u64 = mine[0]["start ".len()..].parse().expect("units");
        let done: u64 = mine
            .iter()
            .filter_map(|e| e.strip_prefix("advance "))
            .map(|n| n.parse::<u64>().expect("units"))
            .sum();
        assert_eq!(done, total, "{stage}: advanced {done} of {total}");
    }
    // Calibration: (generations + 1) units per run and reference; training: one per epoch.
    let runs = o.results.data.runs as u64;
    assert!(
        rec.events
            .contains(&(Stage::Calibration, format!("start {}", runs * 2 * 2)))
    );
    assert!(
        rec.events
            .contains(&(Stage::Training, "start 1".to_owned()))
    );
}

#[test]
fn stages_hand_forward_what_the_next_needs() {
    let (o, _) = outcome();
    let r = &o.results;
    // 6 raw runs, one planted fault removed.
    assert_eq!(r.data.runs, 5);
    assert_eq!(r.data.removed.len(), 1);
    assert_eq!(r.data.test_runs.len(), 1);
    // The paper's split: every other run trains, and each gives validation windows from its
    // last tenth.
    assert_eq!(r.data.train_runs, 4);
    assert_eq!(r.data.val_runs.len(), 4);
    assert!(r.data.val_windows > 0);
    assert!(!r.data.val_runs.contains(&r.data.test_runs[0]));
    for reference in pipeline::calibration::FitReference::ALL {
        let fits = o.calibration.fits(reference);
        assert_eq!(fits.all().len(), 5);
        // Every test run has a fit, found by id.
        for id in &r.data.test_runs {
            assert!(fits.of(id).is_some(), "{id}");
        }
    }
    assert_eq!(r.calibration.speed_limit.runs.len(), 5);
    assert_eq!(r.calibration.advisory.runs.len(), 5);
    assert_eq!(r.training.epochs, 1);
    // Epochs count from 0.
    assert_eq!(r.training.best_epoch, Some(0));
    assert!(r.training.final_train_loss.is_some());
    // Every model of the comparison forecast the same test windows (the hybrids are off).
    assert_eq!(
        r.protocol2.pooled.len(),
        ModelId::ALL.len() - ModelId::HYBRID.len() - ModelId::HYBRID_TRAINED.len() - 1
    );
    let n = r.protocol2.pooled[&ModelId::LstmEd].n;
    assert_eq!(n, r.data.test_windows * 5);
    for (m, s) in &r.protocol2.pooled {
        assert_eq!(s.n, n, "{m}");
        assert_eq!(s.v_rmse_per_step.len(), 5, "{m}");
        assert!(s.v_rmse.is_finite() && s.v_rmse >= 0.0, "{m}");
    }
    // Closed loop: the LSTM and every EDM variant.
    assert_eq!(r.protocol3.pooled.len(), 1 + ModelId::EDM.len());
    // The report's fixed figures and the uncertainty stage's band figure.
    assert_eq!(o.figures.len(), pipeline::report::FIGURES.len() + 1);
    for (f, (name, _)) in o.figures.iter().zip(pipeline::report::FIGURES) {
        assert_eq!(f.name, name);
        assert!(f.figure.png.starts_with(b"\x89PNG"), "{name}");
        assert!(f.figure.svg.contains("<svg"), "{name}");
    }
}

#[test]
fn protocol1_is_built_from_protocols_2_and_3() {
    let (o, _) = outcome();
    let r = &o.results;
    let p1 = r.protocol1().expect("table 1");
    assert_eq!(p1.runs.len(), 1);
    let id = &r.data.test_runs[0];
    assert_eq!(&p1.runs[0].run_id, id);
    let l = &r.protocol2.per_run[0].models[&ModelId::LstmEd];
    let e = &r.protocol3.per_run[0].models[&ModelId::EdmLimitFit];
    assert_eq!(p1.runs[0].lstm_v, l.v_rmse);
    assert_eq!(p1.runs[0].edm_v, e.v_rmse);
    // The paper's identity: the EDM's error RMSE (against the recorded advisory at the same
    // time) equals its speed RMSE, the virtual study's error channel being exactly v − v_ref.
    for row in p1.runs.iter().chain([&p1.pooled]) {
        assert!((row.edm_err - row.edm_v).abs() < 1e-9, "{row:?}");
        assert!(
            (row.advisory_fit_err - row.advisory_fit_v).abs() < 1e-9,
            "{row:?}"
        );
    }
    assert_eq!(
        p1.pooled.lstm_v,
        r.protocol2.pooled[&ModelId::LstmEd].v_rmse
    );
}

#[test]
fn results_round_trip_and_pass_their_own_check() {
    let (o, _) = outcome();
    let r = &o.results;
    let json = r.to_json().expect("json");
    let back = pipeline::Results::from_json(&json, "results.json").expect("parse");
    // serde_json reads a float back to within an ulp; everything else exactly.
    assert_eq!(back.data, r.data);
    assert_eq!(back.plan, r.plan);
    assert_eq!(back.protocol2.per_run.len(), r.protocol2.per_run.len());
    let ulp = |a: f64, b: f64| (a - b).abs() <= 4.0 * f64::EPSILON * a.abs().max(b.abs());
    for (m, s) in &r.protocol2.pooled {
        let b = &back.protocol2.pooled[m];
        assert!(
            ulp(b.v_rmse, s.v_rmse) && ulp(b.err_rmse, s.err_rmse),
            "{m}"
        );
        assert_eq!(b.n, s.n);
    }
    let expected = r.expected_json().expect("expected");
    assert!(!expected.contains("timings_s"));
    assert!(
        pipeline::check::against_expected(r, &expected, "e.json")
            .expect("check")
            .is_empty()
    );
    // A planted difference in a nested value is found and named.
    let planted = expected.replacen("\"epochs\": 1", "\"epochs\": 2", 1);
    let d = pipeline::check::against_expected(r, &planted, "e.json").expect("check");
    assert_eq!(d.len(), 1, "{d:?}");
    assert!(d[0].path.ends_with("epochs"), "{}", d[0]);
    // A file of another schema version is refused with a clear error.
    let old = expected.replacen(
        &format!("\"schema_version\": {}", pipeline::SCHEMA_VERSION),
        "\"schema_version\": 1",
        1,
    );
    let err = pipeline::check::against_expected(r, &old, "old.json").expect_err("version");
    assert!(err.to_string().contains("old.json"), "{err}");
    assert!(err.to_string().contains("schema_version 1"), "{err}");
}

#[test]
fn the_same_plan_gives_the_same_results() {
    let (o, _) = outcome();
    let plan = tiny().check().expect("plan");
    let again = pipeline::run(&plan, &mut pipeline::Silent).expect("run");
    assert_eq!(
        again.results.expected_json().expect("json"),
        o.results.expected_json().expect("json")
    );
    assert_eq!(again.report.lines().count(), o.report.lines().count());
}

#[test]
fn the_virtual_study_carries_each_runs_own_advisory() {
    let plan = tiny().check().expect("plan");
    let data = pipeline::data::load(&plan).expect("data");
    let profiles = pipeline::data::study_advisories(&data.route).expect("profiles");
    for r in &data.runs {
        assert_eq!(r.origin, pipeline::data::AdvisoryOrigin::Shown);
        assert!(
            profiles.iter().any(|(_, a)| *a == r.advisory),
            "{}: not one of the study's profiles",
            r.id()
        );
        // The recorded advisory channel is the carried profile at the recorded positions.
        let c = r.run.channels();
        for i in (0..r.run.len()).step_by(97) {
            let want = r.advisory.at(c.t_s[i], c.x_m[i]);
            assert!((c.v_ref_mps[i] - want).abs() < 1e-9, "{} at {i}", r.id());
        }
    }
}

#[test]
fn recorded_runs_get_a_rebuilt_advisory_and_unique_ids() {
    let plan = tiny().check().expect("plan");
    let data = pipeline::data::load(&plan).expect("data");
    let runs: Vec<traces::Run> = data.bare_runs().cloned().collect();
    let rec = StudyData::from_recorded(data.route.clone(), runs.clone(), "file").expect("recorded");
    assert_eq!(rec.runs.len(), runs.len());
    // Only the virtual study can be replayed: recorded runs have no oracle.
    assert!(data.truth.is_some() && rec.truth.is_none());
    assert!(
        rec.runs
            .iter()
            .all(|r| r.origin == pipeline::data::AdvisoryOrigin::Rebuilt)
    );
    let mut twice = runs.clone();
    twice.push(runs[0].clone());
    let err = StudyData::from_recorded(data.route.clone(), twice, "file").expect_err("duplicate");
    assert!(err.to_string().contains(runs[0].run_id()), "{err}");
    let err = StudyData::from_recorded(data.route, Vec::new(), "file").expect_err("empty");
    assert!(err.to_string().contains("no runs"), "{err}");
}

#[test]
fn a_physical_forecast_from_a_cruise_is_exact_for_constant_speed() {
    let (o, _) = outcome();
    let (plan, data, learning) = stages_1_2();
    let cases = pipeline::eval::test_cases(&data, &learning, &o.calibration, plan.base_params())
        .expect("cases");
    let case = &cases[0];
    let c = case.run_1hz.channels();
    // Origins where the recorded speed holds still for the next 5 s.
    let origins: Vec<Origin> = (30..c.v_mps.len() - 5)
        .filter(|&i| (1..=5).all(|k| c.v_mps[i + k] == c.v_mps[i]))
        .map(|i| Origin {
            index: i,
            t_s: c.t_s[i],
        })
        .collect();
    assert!(origins.len() >= 5, "{} still origins", origins.len());
    let p = ModelId::ConstantSpeed.predictor(None).expect("physical");
    let f = forecasts::physical(
        ModelId::ConstantSpeed,
        p.as_ref(),
        &data.route,
        case,
        &origins,
        5,
    )
    .expect("forecasts");
    assert_eq!(f.v.pred.len(), origins.len() * 5);
    for (p, a) in f.v.pred.iter().zip(&f.v.actual) {
        assert_eq!(p, a);
    }
}

/// With `PIPELINE_BLESS=1`, rewrites `fixtures/pipeline/results-small.json` (the report
/// golden's input) from the tiny plan; otherwise checks the committed file still parses as
/// this schema version, so a schema change cannot leave it stale.
#[test]
fn the_report_fixture_is_of_this_schema() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/pipeline/results-small.json");
    if std::env::var_os("PIPELINE_BLESS").is_some() {
        let (o, _) = outcome();
        std::fs::create_dir_all(path.parent().expect("parent")).expect("dir");
        std::fs::write(&path, o.results.expected_json().expect("json")).expect("write");
    }
    let text = std::fs::read_to_string(&path).expect("fixture");
    let r = pipeline::Results::from_json(&text, "results-small.json").expect("schema");
    assert_eq!(r.plan.name, "tiny");
}

#[test]
fn each_test_run_gets_every_edm_variant_it_can_have() {
    let (o, _) = outcome();
    let (plan, data, learning) = stages_1_2();
    let cases = pipeline::eval::test_cases(&data, &learning, &o.calibration, plan.base_params())
        .expect("cases");
    for case in &cases {
        let own = o.calibration.speed_limit.of(case.id).expect("fit");
        assert_eq!(case.edm[&ModelId::EdmLimitFit], own.params);
        assert_eq!(
            case.edm[&ModelId::EdmAdvisoryFit],
            o.calibration.advisory.of(case.id).expect("fit").params
        );
        // The other run is the same driver's other drive, when it was kept.
        let other = data
            .runs
            .iter()
            .find(|r| r.id() != case.id && r.run.driver_id() == case.run.driver_id());
        match other {
            Some(r) => assert_eq!(
                case.edm[&ModelId::EdmOtherRun],
                o.calibration.speed_limit.of(r.id()).expect("fit").params
            ),
            None => assert!(!case.edm.contains_key(&ModelId::EdmOtherRun)),
        }
        // The population EDM's genes are the training fits' medians.
        let train = learning.train_ids();
        let pop = case.edm[&ModelId::EdmPopulation].to_genome();
        for (g, &value) in pop.iter().enumerate() {
            let mut v: Vec<f64> = train
                .iter()
                .map(|id| {
                    o.calibration
                        .speed_limit
                        .of(id)
                        .expect("fit")
                        .params
                        .to_genome()[g]
                })
                .collect();
            v.sort_by(f64::total_cmp);
            let n = v.len();
            let median = if n % 2 == 1 {
                v[n / 2]
            } else {
                0.5 * (v[n / 2 - 1] + v[n / 2])
            };
            assert_eq!(value, median, "gene {g}");
        }
    }
}

/// The energy stage: every run scored, the lost energy is recorded minus advisory, the
/// participants add up their runs, the recorded energy is the vehicle's own figure for the run,
/// and every closed-loop model of every test run has an energy error.
#[test]
fn energy_stage_scores_every_run_and_model() {
    use energy::EnergyModel;
    let (o, _) = outcome();
    let e = &o.results.energy;
    assert_eq!(e.vehicle, pipeline::energy::DEFAULT_VEHICLE);
    assert_eq!(e.runs.len(), o.results.data.runs);
    let model = energy::RoadLoadModel::preset(&e.vehicle).unwrap();
    let (_, data, _) = stages_1_2();
    for (r, sr) in e.runs.iter().zip(&data.runs) {
        assert_eq!(r.run_id, sr.id());
        let own = model.run_energy(&sr.run, &data.route).unwrap().total_kwh();
        assert!((r.recorded_kwh - own).abs() < 1e-12, "{}", r.run_id);
        assert!((r.lost_kwh - (r.recorded_kwh - r.advisory_kwh)).abs() < 1e-12);
        assert!((r.lost_pct - 100.0 * r.lost_kwh / r.advisory_kwh).abs() < 1e-9);
        // The advisory is driven over the same road: from the run's start to the route's end.
        let c = sr.run.channels();
        let to_end = data.route.length_m() - c.x_m[0];
        assert!(
            (r.advisory_distance_m - to_end).abs() < 1e-6,
            "{}",
            r.run_id
        );
        assert!(r.recorded_kwh > 0.0 && r.advisory_kwh > 0.0 && r.edm_kwh > 0.0);
    }
    let runs: usize = e.participants.iter().map(|p| p.runs).sum();
    assert_eq!(runs, e.runs.len());
    for p in &e.participants {
        let mine = e.runs.iter().filter(|r| r.driver_id == p.driver_id);
        let rec: f64 = mine.clone().map(|r| r.recorded_kwh).sum();
        let adv: f64 = mine.map(|r| r.advisory_kwh).sum();
        assert!((p.recorded_kwh - rec).abs() < 1e-12 && (p.advisory_kwh - adv).abs() < 1e-12);
    }
    assert_eq!(e.test_runs.len(), o.results.data.test_runs.len());
    for (t, id) in e.test_runs.iter().zip(&o.results.data.test_runs) {
        assert_eq!(&t.run_id, id);
        let p3 = o
            .results
            .protocol3
            .per_run
            .iter()
            .find(|r| &r.run_id == id)
            .unwrap();
        let models: Vec<_> = t.models.keys().collect();
        assert_eq!(models, p3.models.keys().collect::<Vec<_>>());
        for m in t.models.values() {
            assert!((m.error_pct - 100.0 * (m.kwh - m.recorded_kwh) / m.recorded_kwh).abs() < 1e-9);
        }
    }
    assert!(e.models.contains_key(&ModelId::LstmEd));
}

#[test]
fn the_uncertainty_stage_scores_online_intervals_and_the_adaptation_ceiling() {
    let (o, _) = outcome();
    let u = o.results.uncertainty.as_ref().expect("uncertainty results");
    let models = u.lstm.values().chain(u.baselines.values());
    for m in models {
        for ch in [&m.v, &m.err] {
            let levels: Vec<f64> = ch.online.iter().map(|r| r.level).collect();
            assert_eq!(levels, pipeline::uncertainty::LEVELS);
            let dt_levels: Vec<f64> = ch.dtaci.iter().map(|r| r.level).collect();
            assert_eq!(dt_levels, pipeline::uncertainty::LEVELS);
            for r in &ch.dtaci {
                // A weighted mean of the grid's step sizes.
                let g = metrics::DtAciConfigRaw::DEFAULT_GAMMAS;
                assert!(r.gamma >= g[0] && r.gamma <= g[g.len() - 1], "{r:?}");
                assert!(r.coverage.iter().all(|c| (0.0..=1.0).contains(c)), "{r:?}");
                assert_eq!((r.width.len(), r.saturated.len()), (5, 5));
            }
            for r in &ch.online {
                // One calibration participant: no two folds to choose γ on, the default.
                assert_eq!(r.gamma, pipeline::uncertainty::ACI_GAMMA);
                assert_eq!(r.coverage.len(), 5);
                assert_eq!(r.width.len(), 5);
                assert_eq!(r.saturated.len(), 5);
                assert!(r.coverage.iter().all(|c| (0.0..=1.0).contains(c)), "{r:?}");
                assert!(r.saturated.iter().all(|c| (0.0..=1.0).contains(c)), "{r:?}");
                assert!(r.width.iter().all(|w| w.is_finite() && *w >= 0.0), "{r:?}");
            }
        }
    }
    // Per channel: split-conformal, ACI and DtACI at 50 % and 90 %; then CRPS per channel.
    assert_eq!(u.targets.len(), 2 * 6 + 2);
    let online = |what: &str| {
        u.targets
            .iter()
            .filter(|t| t.name.contains("online") && t.name.contains(what))
            .count()
    };
    assert_eq!((online("ACI,"), online("DtACI")), (4, 4));
    let a = o.results.adaptation.as_ref().expect("adaptation results");
    assert!(!a.participants.is_empty());
    let mean: f64 = a
        .participants
        .iter()
        .map(|r| {
            assert!(r.ceiling_rmse.is_finite() && r.ceiling_rmse > 0.0, "{r:?}");
            r.ceiling_rmse / r.population_rmse - 1.0
        })
        .sum::<f64>()
        / a.participants.len() as f64;
    assert!((a.ceiling_mean_change - mean).abs() < 1e-12);
    // The virtual study's own driver knows its hidden state: on this small study's weak model
    // it forecasts every participant's other run far better than the population model.
    let oracle: f64 = a
        .participants
        .iter()
        .map(|r| {
            let o = r.oracle.expect("a virtual study has an oracle");
            assert!(o.run > 0.0 && o.run < 0.9 * r.population_rmse, "{r:?}");
            assert!(o.run < o.participant && o.run < o.population, "{r:?}");
            o.run / r.population_rmse - 1.0
        })
        .sum::<f64>()
        / a.participants.len() as f64;
    assert!((a.oracle_mean_change.unwrap() - oracle).abs() < 1e-12);
    let habits = a
        .participants
        .iter()
        .map(|r| {
            r.oracle
                .map_or(f64::NAN, |o| o.participant / o.population - 1.0)
        })
        .sum::<f64>()
        / a.participants.len() as f64;
    assert!((a.habits_mean_change.unwrap() - habits).abs() < 1e-12);
}

#[test]
fn hybrids_with_a_zero_bound_score_exactly_as_their_backbones() {
    let (o, _) = outcome();
    let (plan, data, learning) = stages_1_2();
    let cases = pipeline::eval::test_cases(&data, &learning, &o.calibration, plan.base_params())
        .expect("cases");
    let model = &o.training.trained.model;
    let zero = pipeline::plan::HybridConfigRaw {
        bound_mps2: 0.0,
        horizon_bound_mps2: None,
        residual: None,
        joint: None,
    }
    .check()
    .expect("R = 0");
    let ev = pipeline::eval::evaluate(
        &data.route,
        model,
        &cases,
        Some(&zero),
        &mut pipeline::Silent,
    )
    .expect("evaluation");
    for (h, backbone) in ModelId::HYBRID {
        assert_eq!(
            ev.protocol2.pooled[&h], ev.protocol2.pooled[&backbone],
            "{h}"
        );
        let (a, b) = (&ev.protocol3.pooled[&h], &ev.protocol3.pooled[&backbone]);
        assert_eq!(a, b, "{h}");
    }
    // Off by default: the plain evaluation has no hybrid at all, and the other models' scores
    // are the same with the hybrids on.
    assert!(plan.hybrid().is_none());
    let r = &o.results;
    for (h, _) in ModelId::HYBRID {
        assert!(!r.protocol2.pooled.contains_key(&h));
        assert!(!r.protocol3.pooled.contains_key(&h));
    }
    for (id, s) in &r.protocol2.pooled {
        assert_eq!(&ev.protocol2.pooled[id], s, "{id}");
    }
    for (id, s) in &r.protocol3.pooled {
        assert_eq!(&ev.protocol3.pooled[id], s, "{id}");
    }
    // With a bound, the residual acts and breaks no stop rule the backbone keeps.
    let cfg = pipeline::plan::HybridConfigRaw {
        bound_mps2: 0.5,
        horizon_bound_mps2: None,
        residual: None,
        joint: None,
    }
    .check()
    .expect("R = 0.5");
    let ev = pipeline::eval::evaluate(
        &data.route,
        model,
        &cases,
        Some(&cfg),
        &mut pipeline::Silent,
    )
    .expect("evaluation");
    for (h, backbone) in ModelId::HYBRID {
        let (a, b) = (&ev.protocol3.pooled[&h], &ev.protocol3.pooled[&backbone]);
        assert_ne!(a.v_rmse, b.v_rmse, "{h}");
        assert!(
            a.violations.red_crossings <= b.violations.red_crossings,
            "{h}"
        );
        assert_eq!(a.violations.clamped_steps, 0, "{h}");
        assert_ne!(
            ev.protocol2.pooled[&h].v_rmse,
            ev.protocol2.pooled[&backbone].v_rmse
        );
    }
}

#[test]
fn trained_residual_hybrids_are_scored_and_keep_the_stop_rules() {
    let (o, _) = outcome();
    let (plan, data, learning) = stages_1_2();
    let cases = pipeline::eval::test_cases(&data, &learning, &o.calibration, plan.base_params())
        .expect("cases");
    let model = &o.training.trained.model;
    let cfg = pipeline::plan::HybridConfigRaw::default()
        .check()
        .expect("default");
    let trained =
        pipeline::eval::residual::train(&data, &learning, &o.calibration, plan.base_params(), &cfg)
            .expect("training");
    let ev = pipeline::eval::evaluate_with(
        &data.route,
        model,
        &cases,
        Some(&cfg),
        Some(&trained),
        &mut pipeline::Silent,
    )
    .expect("evaluation");
    for (h, backbone) in ModelId::HYBRID_TRAINED {
        let (net, log) = &trained.by_model[&h];
        assert_eq!(net.bound_mps2(), 0.5);
        // The kept fit drives the training runs no worse than the backbone alone (fit 0).
        let best = log
            .shrink
            .iter()
            .map(|s| s[1])
            .chain(log.train_rmse_position.iter().copied());
        let best = best.fold(f64::INFINITY, f64::min);
        assert!(best <= log.train_rmse_position[0], "{h}: {log:?}");
        assert_eq!(
            log.train_rmse_position.len(),
            1 + 1 + cfg.residual().raw().rounds
        );
        let (a, b) = (&ev.protocol3.pooled[&h], &ev.protocol3.pooled[&backbone]);
        assert!(
            a.violations.red_crossings <= b.violations.red_crossings,
            "{h}"
        );
        assert_eq!(a.violations.signs_not_served, 0, "{h}");
        assert_eq!(a.violations.clamped_steps, 0, "{h}");
        assert_eq!(
            ev.protocol2.pooled[&h].n,
            ev.protocol2.pooled[&ModelId::LstmEd].n,
            "{h}"
        );
    }
    // The other models score as without the trained variants.
    for (id, s) in &o.results.protocol3.pooled {
        assert_eq!(&ev.protocol3.pooled[id], s, "{id}");
    }
}

#[test]
fn a_bad_hybrid_bound_is_refused_by_its_field() {
    let refused_as = |h: pipeline::plan::HybridConfigRaw, want: &str| {
        let raw = PlanRaw {
            hybrid: Some(h),
            ..tiny()
        };
        match raw.check() {
            Err(pipeline::PipelineError::Plan { field, .. }) => assert_eq!(field, want),
            other => panic!("{h:?}: {other:?}"),
        }
    };
    for b in [-1.0, 4.0, f64::NAN] {
        let d = pipeline::plan::HybridConfigRaw::default();
        refused_as(
            pipeline::plan::HybridConfigRaw { bound_mps2: b, ..d },
            "hybrid.bound_mps2",
        );
        refused_as(
            pipeline::plan::HybridConfigRaw {
                horizon_bound_mps2: Some(b),
                ..d
            },
            "hybrid.horizon_bound_mps2",
        );
    }
    // The horizon bound and the selection's target survive the plan's JSON; left out, they
    // read as unset and `bound`.
    let raw = PlanRaw {
        hybrid: Some(pipeline::plan::HybridConfigRaw {
            horizon_bound_mps2: Some(2.0),
            ..pipeline::plan::HybridConfigRaw::default()
        }),
        hybrid_select: Some(pipeline::eval::select::SelectRaw {
            target: pipeline::eval::select::Target::Horizon,
            ..pipeline::eval::select::SelectRaw::default()
        }),
        ..tiny()
    };
    let json = serde_json::to_string(&raw).expect("json");
    let back: PlanRaw = serde_json::from_str(&json).expect("parse");
    assert_eq!(back, raw);
    let plan = back.check().expect("plan");
    assert_eq!(plan.hybrid().map(|h| h.horizon_bound_mps2()), Some(2.0));
    let h: pipeline::plan::HybridConfigRaw =
        serde_json::from_str(r#"{"bound_mps2": 1.5}"#).expect("parse");
    assert_eq!(h.horizon_bound_mps2, None);
    assert_eq!(h.check().expect("h").horizon_bound_mps2(), 1.5);
    // A bad joint setting is named by its own field.
    refused_as(
        pipeline::plan::HybridConfigRaw {
            joint: Some(pipeline::plan::JointFitRaw {
                population: 3,
                ..pipeline::plan::JointFitRaw::default()
            }),
            ..pipeline::plan::HybridConfigRaw::default()
        },
        "joint.population",
    );
}

/// The advise stage's guarantees on the tiny plan, for both vehicles: under perfect following
/// the eco profile is no slower than the paper's advisory and cheaper; the eco plan is a
/// candidate of both designs, so each design is no dearer for its designers than eco whenever
/// eco meets that design's budget (the designers' time under eco, or under the paper's
/// advisory); no drive of any advisory crosses a red.
#[test]
fn the_designs_never_lose_to_the_eco_profile_for_their_designers() {
    let (o, _) = outcome();
    let advise = o.results.advise.as_ref().expect("the default stage");
    assert_eq!(advise.vehicles.len(), 2);
    for v in &advise.vehicles {
        let row = |name: &str| {
            v.rows
                .iter()
                .find(|r| r.advisory == name)
                .unwrap_or_else(|| panic!("{name}"))
        };
        let (eco, paper) = (
            row("eco"),
            row(&format!("edm:{}", pipeline::advise::PAPER_ADVISORY)),
        );
        let (ha, ha_paper) = (row("human-aware"), row("human-aware:paper"));
        let who = &v.vehicle;
        assert!(eco.perfect_time_s <= paper.perfect_time_s, "{who}");
        assert!(
            eco.perfect_kwh_per_100km < paper.perfect_kwh_per_100km,
            "{who}: eco {} against {}",
            eco.perfect_kwh_per_100km,
            paper.perfect_kwh_per_100km
        );
        assert!(ha.designers_time_s <= eco.designers_time_s, "{who}");
        assert!(
            ha.designers_kwh_per_100km <= eco.designers_kwh_per_100km,
            "{who}"
        );
        assert!(ha_paper.designers_time_s <= paper.designers_time_s, "{who}");
        if eco.designers_time_s <= paper.designers_time_s {
            assert!(
                ha_paper.designers_kwh_per_100km <= eco.designers_kwh_per_100km,
                "{who}"
            );
        }
        assert!(v.rows.iter().all(|r| r.red_crossings == 0), "{who}");
    }
}

/// `Designers::TrainingTruth`: the designers (listed once each, however many seeds) are the
/// study drivers of exactly the participants whose EDMs design by default (every participant
/// with a run outside the test set), never a held-out one; the held-out evaluation is the
/// default stage's.
#[test]
fn truth_designers_are_the_training_participants_own_drivers() {
    use pipeline::advise::{Designers, ORACLE_PREFIX, StageOptions};
    let (o, _) = outcome();
    let (plan, data, learning) = stages_1_2();
    let opts = StageOptions {
        designers: Designers::TrainingTruth { seeds: 2 },
        loss_split: false,
    };
    let design = advisory::Design::default();
    let truth = pipeline::advise::run_opts(
        &plan,
        &data,
        &learning,
        &o.calibration,
        None,
        &design,
        &opts,
    )
    .expect("truth designers");
    let default = o.results.advise.as_ref().expect("the default stage");
    let r = &truth.results;
    assert_eq!(r.held_out, default.held_out);
    let mut training: Vec<String> = default
        .designers
        .iter()
        .map(|run| run.split('-').next().expect("driver").to_owned())
        .collect();
    training.dedup();
    let expected: Vec<String> = training
        .iter()
        .map(|d| format!("{ORACLE_PREFIX}{d}"))
        .collect();
    assert_eq!(r.designers, expected);
    assert!(r.designers.iter().all(|d| {
        let id = d.strip_prefix(ORACLE_PREFIX).expect("prefix");
        !r.held_out.iter().any(|h| h == id)
    }));
    // The evaluation does not depend on the designers: eco's held-out drives are the same.
    for (t, d) in r.vehicles.iter().zip(&default.vehicles) {
        let eco = |v: &pipeline::advise::VehicleAdvice| {
            v.rows
                .iter()
                .find(|x| x.advisory == "eco")
                .expect("eco")
                .held_out_kwh_per_100km
        };
        assert_eq!(eco(t), eco(d));
    }
}

/// The SPaT input through every stage: the tiny plan with `spat_cap_s` runs, its LSTM reads
/// seven inputs, the report and the results say so, and the EDM side (calibration, the EDMs'
/// forecasts and drives) is exactly the default plan's: the input touches the LSTM only. A bad
/// cap is refused by its field.
#[test]
fn the_spat_input_reaches_the_lstm_only() {
    let (base, _) = outcome();
    let plan = PlanRaw {
        spat_cap_s: Some(45.0),
        ..tiny()
    }
    .check()
    .expect("plan");
    assert_eq!(plan.learning().windows().spat_cap_s, Some(45.0));
    let o = pipeline::run(&plan, &mut pipeline::Silent).expect("tiny reproduction with SPaT");
    let model = &o.training.trained.model;
    assert_eq!(model.spec().spat_cap_s, Some(45.0));
    assert_eq!(model.architecture().inputs(), traces::learn::MAX_INPUTS);
    assert_eq!(o.results.plan.spat_cap_s, Some(45.0));
    assert!(
        o.report.contains(
            "SPaT input: the model also reads the time until the light ahead changes phase"
        ) && o.report.contains("capped at 45 s"),
        "{}",
        o.report
    );
    assert!(!base.report.contains("SPaT input"));
    assert_eq!(base.results.plan.spat_cap_s, None);
    // The EDM side is the default plan's, bit for bit.
    assert_eq!(o.calibration.table(), base.calibration.table());
    for id in [
        ModelId::EdmLimitFit,
        ModelId::EdmAdvisoryFit,
        ModelId::EdmPopulation,
        ModelId::ConstantSpeed,
    ] {
        assert_eq!(
            o.results.protocol2.pooled[&id], base.results.protocol2.pooled[&id],
            "{id}"
        );
        assert_eq!(
            o.results.protocol3.pooled.get(&id),
            base.results.protocol3.pooled.get(&id),
            "{id}"
        );
    }
    // The LSTM's forecasts are another model's.
    assert_ne!(
        o.results.protocol2.pooled[&ModelId::LstmEd].v_rmse,
        base.results.protocol2.pooled[&ModelId::LstmEd].v_rmse
    );
    for bad in [0.0, -5.0, 4000.0, f64::NAN] {
        let raw = PlanRaw {
            spat_cap_s: Some(bad),
            ..tiny()
        };
        match raw.check() {
            Err(pipeline::PipelineError::Dataset(dataset::DatasetError::Config {
                field, ..
            })) => {
                assert_eq!(field, "learning.spat_cap_s", "{bad}")
            }
            other => panic!("{bad}: {:?}", other.map(|_| ())),
        }
    }
}

/// The known horizon inputs through every stage: the tiny plan with `decoder_known` runs, its
/// LSTM's decoder reads them, the report and the results say so, and the EDM side is exactly
/// the default plan's.
#[test]
fn the_known_horizon_inputs_reach_the_lstm_only() {
    let (base, _) = outcome();
    let plan = PlanRaw {
        decoder_known: true,
        ..tiny()
    }
    .check()
    .expect("plan");
    let o = pipeline::run(&plan, &mut pipeline::Silent).expect("tiny reproduction, known inputs");
    assert!(o.training.trained.model.config().decoder_known());
    assert!(o.results.plan.decoder_known);
    assert!(
        o.report
            .contains("Known horizon inputs: the decoder also reads the advisory"),
        "{}",
        o.report
    );
    assert!(!base.report.contains("Known horizon inputs"));
    assert!(!base.results.plan.decoder_known);
    assert_eq!(o.calibration.table(), base.calibration.table());
    for id in [
        ModelId::EdmLimitFit,
        ModelId::EdmAdvisoryFit,
        ModelId::EdmPopulation,
    ] {
        assert_eq!(
            o.results.protocol2.pooled[&id], base.results.protocol2.pooled[&id],
            "{id}"
        );
    }
    assert_ne!(
        o.results.protocol2.pooled[&ModelId::LstmEd].v_rmse,
        base.results.protocol2.pooled[&ModelId::LstmEd].v_rmse
    );
}

#[test]
fn the_joint_hybrid_starts_from_the_advisory_fit_and_never_loses_to_it() {
    let (o, _) = outcome();
    let (plan, data, learning) = stages_1_2();
    let cases = pipeline::eval::test_cases(&data, &learning, &o.calibration, plan.base_params())
        .expect("cases");
    let model = &o.training.trained.model;
    let cfg = pipeline::plan::HybridConfigRaw {
        bound_mps2: 0.5,
        horizon_bound_mps2: None,
        residual: None,
        joint: Some(pipeline::plan::JointFitRaw {
            population: 6,
            generations: 3,
            ..pipeline::plan::JointFitRaw::default()
        }),
    }
    .check()
    .expect("joint");
    let ev = pipeline::eval::evaluate(
        &data.route,
        model,
        &cases,
        Some(&cfg),
        &mut pipeline::Silent,
    )
    .expect("evaluation");
    let summary = ev.joint.as_ref().expect("asked for");
    assert_eq!(summary.settings, *cfg.joint().expect("joint").raw());
    assert_eq!(summary.runs.len(), cases.len());
    let (joint, start) = ModelId::HYBRID_JOINT;
    let rmse = |d: &pipeline::eval::protocol3::Drive| {
        (d.v.iter()
            .zip(&d.v_rec)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            / d.v.len() as f64)
            .sqrt()
    };
    for ((r, d), f) in summary.runs.iter().zip(&ev.drives).zip(&ev.forecasts) {
        assert_eq!(r.run_id, d.run_id);
        assert!(r.cost <= r.start_cost, "{r:?}");
        // The objective is protocol 3's speed RMSE of the run: at the start, that of the hybrid
        // on the advisory fit; fitted, that of the joint variant's drive.
        let tol = 1e-12 * r.start_cost.max(1.0);
        assert!((rmse(&d.by_model[&ModelId::HybridAdvisoryFit].1) - r.start_cost).abs() <= tol);
        assert!((rmse(&d.by_model[&joint].1) - r.cost).abs() <= tol, "{r:?}");
        assert!(
            (rmse(&d.by_model[&start].1) - r.edm_cost).abs() <= tol,
            "{r:?}"
        );
        assert!(d.violations.contains_key(&joint));
        assert!(f.by_model.contains_key(&joint));
        assert!(d.by_model.contains_key(&start));
    }
    assert!(ev.protocol2.pooled.contains_key(&joint));
    assert!(ev.protocol3.pooled.contains_key(&joint));
    // The report's section: one row per run, every column filled, the three objectives in
    // order.
    let mut section = String::new();
    pipeline::eval::joint::report_section(&mut section, Some(summary));
    for r in &summary.runs {
        let row = section
            .lines()
            .find(|l| l.starts_with(&format!("| {} |", r.run_id)))
            .expect("a row per run");
        let cells: Vec<&str> = row.trim_matches('|').split('|').map(str::trim).collect();
        assert_eq!(cells.len(), 10, "{row}");
        let want = [r.edm_cost, r.start_cost, r.cost].map(|c| format!("{c:.3}"));
        assert_eq!(&cells[1..4], &want.each_ref().map(String::as_str), "{row}");
        assert_eq!(cells[4], r.evaluations.to_string(), "{row}");
    }
    // Without the setting there is no such variant.
    assert!(o.results.hybrid_joint.is_none());
    assert!(!o.results.protocol3.pooled.contains_key(&joint));
}

/// `Designers::Hybrid`: with a zero bound the hybrid designers drive as their EDMs bit for bit,
/// so the whole advise stage equals the default one but for the designers' ids; with a bound
/// the designers' drives change and the held-out evaluation does not; without the LSTM, and
/// with a bound out of range, it is refused.
#[test]
fn hybrid_designers_are_the_edms_with_the_lstms_residual() {
    use pipeline::advise::{Designers, HYBRID_PREFIX, StageOptions};
    let (o, _) = outcome();
    let (plan, data, learning) = stages_1_2();
    let model = &o.training.trained.model;
    let design = advisory::Design::default();
    let with = |bound: f64, lstm: Option<&lstmed::Lstmed>| {
        let opts = StageOptions {
            designers: Designers::Hybrid { bound_mps2: bound },
            loss_split: false,
        };
        pipeline::advise::run_opts(
            &plan,
            &data,
            &learning,
            &o.calibration,
            lstm,
            &design,
            &opts,
        )
        // The error's kind, to keep the closure's type small.
        .map_err(|e| matches!(e, pipeline::PipelineError::Empty { .. }))
    };
    let default = o.results.advise.as_ref().expect("the default stage");
    let zero = with(0.0, Some(model)).expect("R = 0").results;
    let ids: Vec<String> = default
        .designers
        .iter()
        .map(|d| format!("{HYBRID_PREFIX}{d}"))
        .collect();
    assert_eq!(zero.designers, ids);
    assert_eq!(zero.vehicles, default.vehicles);
    let half = with(0.5, Some(model)).expect("R = 0.5").results;
    for (h, d) in half.vehicles.iter().zip(&default.vehicles) {
        let row = |v: &pipeline::advise::VehicleAdvice, name: &str| {
            v.rows
                .iter()
                .find(|x| x.advisory == name)
                .expect("row")
                .clone()
        };
        // The held-out drivers drive eco as before; the designers' prediction of it moves.
        let (he, de) = (row(h, "eco"), row(d, "eco"));
        assert_eq!(he.held_out_kwh_per_100km, de.held_out_kwh_per_100km);
        assert_ne!(he.designers_kwh_per_100km, de.designers_kwh_per_100km);
    }
    assert_eq!(
        with(0.5, None).map(|_| ()),
        Err(true),
        "refused as nothing to design with"
    );
    for r in [-0.1, 3.5, f64::NAN] {
        let raw = PlanRaw {
            hybrid_designers: Some(r),
            ..tiny()
        };
        match raw.check() {
            Err(pipeline::PipelineError::Plan { field, .. }) => {
                assert_eq!(field, "hybrid_designers")
            }
            other => panic!("{r}: {other:?}"),
        }
    }
    let plan = PlanRaw {
        hybrid_designers: Some(0.5),
        ..tiny()
    }
    .check()
    .expect("plan");
    assert!(matches!(plan.designers(), Designers::Hybrid { .. }));
    assert!(!plan.is_reference());
}

/// The hybrid's bound chosen before the test (`eval::select`): the selection runs are the
/// validation runs (here the training runs' tails) or evenly spaced training runs; every
/// candidate's row is the variant's own pooled scores there; the rule picks the smallest bound
/// within the ratio and scores no bound after it, or the best forecast when none is within it;
/// and a reproduction with the selection scores the test runs exactly as one given that bound.
#[test]
fn the_hybrids_bound_is_chosen_before_the_test_by_the_forecast_rule() {
    use pipeline::eval::select::{self, SelectRaw, SelectedOn};
    let (o, _) = outcome();
    let (plan, data, learning) = stages_1_2();
    let base = plan.base_params();
    let val = pipeline::eval::validation_cases(&data, &learning, &o.calibration, base, 1000)
        .expect("val");
    let two =
        pipeline::eval::validation_cases(&data, &learning, &o.calibration, base, 2).expect("two");
    let all_val = learning.val_ids();
    let picked: Vec<&str> = two.iter().map(|c| c.id).collect();
    assert_eq!(picked, [all_val[0], all_val[all_val.len() / 2]]);
    assert_eq!(
        val.iter().map(|c| c.id).collect::<Vec<_>>(),
        learning.val_ids()
    );
    for c in &val {
        assert!(!c.windows.is_empty(), "{}", c.id);
        assert!(std::ptr::eq(c.set, &learning.data.val));
        assert!(!o.results.data.test_runs.iter().any(|t| t == c.id));
    }
    // A run left without windows is passed over.
    let mut short = learning.clone();
    let set = &learning.data.val;
    let n = set.len();
    let (xs, ys, ks) = (set.x.len() / n, set.y.len() / n, set.known.len() / n);
    let v = &mut short.data.val;
    v.x.clear();
    v.y.clear();
    v.known.clear();
    v.origin.clear();
    for w in (0..n).filter(|&w| set.origin[w].run != 0) {
        v.x.extend_from_slice(&set.x[w * xs..(w + 1) * xs]);
        v.y.extend_from_slice(&set.y[w * ys..(w + 1) * ys]);
        v.known.extend_from_slice(&set.known[w * ks..(w + 1) * ks]);
        v.origin.push(set.origin[w]);
    }
    let rest = pipeline::eval::validation_cases(&data, &short, &o.calibration, base, 1000)
        .expect("the others");
    let ids: Vec<&str> = rest.iter().map(|c| c.id).collect();
    assert_eq!(ids, learning.val_ids()[1..]);
    // ... before the others are spaced: two of the three left, not two of four then one less.
    let rest = pipeline::eval::validation_cases(&data, &short, &o.calibration, base, 2)
        .expect("two of the others");
    let ids: Vec<&str> = rest.iter().map(|c| c.id).collect();
    assert_eq!(ids, learning.val_ids()[1..3]);
    let train = pipeline::eval::training_cases(&data, &learning, &o.calibration, base, 2)
        .expect("training runs");
    let all = learning.train_ids();
    let picked: Vec<&str> = train.iter().map(|c| c.id).collect();
    assert_eq!(picked, [all[0], all[all.len() / 2]]);
    for c in &train {
        assert!(std::ptr::eq(c.set, &learning.data.train) && !c.windows.is_empty());
    }

    let model = &o.training.trained.model;
    let cfg = pipeline::plan::HybridConfigRaw {
        bound_mps2: 0.5,
        horizon_bound_mps2: None,
        residual: None,
        joint: None,
    }
    .check()
    .expect("cfg");
    let bounds = vec![0.0, 0.5, 2.0];
    let choose = |q: f64| {
        let sel = SelectRaw {
            target: select::Target::Bound,
            bounds: bounds.clone(),
            forecast_ratio: q,
            runs: 6,
        }
        .check()
        .expect("selection");
        select::choose(
            &data.route,
            model,
            &val,
            SelectedOn::ValidationTail,
            &cfg,
            &sel,
            &mut pipeline::Silent,
        )
        .expect("choose")
    };
    // No bound is within a tiny ratio: each is scored and the best forecast chosen.
    let none = choose(1e-3);
    assert_eq!(none.variant, ModelId::HybridAdvisoryFit);
    assert_eq!(none.rows.len(), bounds.len());
    assert!(none.rows.iter().all(|r| !r.meets));
    let best = none
        .rows
        .iter()
        .min_by(|a, b| a.p2_v_rmse.total_cmp(&b.p2_v_rmse))
        .expect("rows");
    assert_eq!(none.chosen_mps2, best.bound_mps2);
    for row in &none.rows {
        let at = select::with_bound(&cfg, row.bound_mps2).expect("bound");
        let ev =
            pipeline::eval::evaluate(&data.route, model, &val, Some(&at), &mut pipeline::Silent)
                .expect("evaluation");
        let (p2, p3) = (&ev.protocol2.pooled, &ev.protocol3.pooled);
        assert_eq!(row.p2_v_rmse, p2[&ModelId::HybridAdvisoryFit].v_rmse);
        assert_eq!(row.p3_v_rmse, p3[&ModelId::HybridAdvisoryFit].v_rmse);
        let (h, e) = (
            &p3[&ModelId::HybridAdvisoryFit],
            &p3[&ModelId::EdmAdvisoryFit],
        );
        assert_eq!(row.p3_v_rmse_position, h.v_rmse_position);
        assert_eq!(row.p3_arrival_abs_s, h.arrival_abs_s);
        let r = &none.reference;
        assert_eq!(r.edm_p2_v_rmse, p2[&ModelId::EdmLimitFit].v_rmse);
        assert_eq!(r.lstm_p2_v_rmse, p2[&ModelId::LstmEd].v_rmse);
        assert_eq!(
            (
                r.edm_p3_v_rmse,
                r.edm_p3_v_rmse_position,
                r.edm_p3_arrival_abs_s
            ),
            (e.v_rmse, e.v_rmse_position, e.arrival_abs_s)
        );
    }
    // With the joint fit the rule reads its variant, scored as an evaluation scores it.
    let joint = pipeline::plan::HybridConfigRaw {
        bound_mps2: 0.5,
        horizon_bound_mps2: None,
        residual: None,
        joint: Some(pipeline::plan::JointFitRaw {
            population: 4,
            generations: 1,
            ..pipeline::plan::JointFitRaw::default()
        }),
    }
    .check()
    .expect("joint");
    let one = SelectRaw {
        target: select::Target::Bound,
        bounds: vec![1.0],
        forecast_ratio: 10.0,
        runs: 6,
    }
    .check()
    .expect("selection");
    let two_runs = &val[..2];
    let js = select::choose(
        &data.route,
        model,
        two_runs,
        SelectedOn::ValidationTail,
        &joint,
        &one,
        &mut pipeline::Silent,
    )
    .expect("joint selection");
    assert_eq!(js.variant, ModelId::HybridJointFit);
    // A row's scores are those of an evaluation with `at` on the same runs.
    let is_evaluation = |row: &select::BoundRow, at: &hybrid::HybridConfig, id: ModelId| {
        let ev = pipeline::eval::evaluate(
            &data.route,
            model,
            two_runs,
            Some(at),
            &mut pipeline::Silent,
        )
        .expect("evaluation");
        let (f, d) = (&ev.protocol2.pooled[&id], &ev.protocol3.pooled[&id]);
        assert_eq!(
            (
                row.p2_v_rmse,
                row.p3_v_rmse,
                row.p3_v_rmse_position,
                row.p3_arrival_abs_s
            ),
            (f.v_rmse, d.v_rmse, d.v_rmse_position, d.arrival_abs_s)
        );
    };
    let joint_id = ModelId::HybridJointFit;
    is_evaluation(
        &js.rows[0],
        &select::with_bound(&joint, 1.0).expect("bound"),
        joint_id,
    );
    // The horizon bound chosen: R is kept, so every row has the same drive (the joint fit is
    // made once), and each row's forecasts are an evaluation's at that horizon bound.
    let horizon = SelectRaw {
        target: select::Target::Horizon,
        bounds: vec![0.5, 2.0],
        forecast_ratio: 1e-3,
        runs: 6,
    }
    .check()
    .expect("selection");
    let hs = select::choose(
        &data.route,
        model,
        two_runs,
        SelectedOn::ValidationTail,
        &joint,
        &horizon,
        &mut pipeline::Silent,
    )
    .expect("horizon selection");
    assert_eq!((hs.rows.len(), hs.kept_bound_mps2), (2, 0.5));
    assert_ne!(hs.rows[0].p2_v_rmse, hs.rows[1].p2_v_rmse);
    let closed = |r: &select::BoundRow| (r.p3_v_rmse, r.p3_v_rmse_position, r.p3_arrival_abs_s);
    assert_eq!(closed(&hs.rows[0]), closed(&hs.rows[1]));
    for row in &hs.rows {
        let at =
            select::with_target(&joint, select::Target::Horizon, row.bound_mps2).expect("horizon");
        assert_eq!(
            (at.bound_mps2(), at.horizon_bound_mps2()),
            (0.5, row.bound_mps2)
        );
        is_evaluation(row, &at, joint_id);
        // At R_h = R it is the uniform bound's row.
        if row.bound_mps2 == 0.5 {
            is_evaluation(row, &joint, joint_id);
        }
    }
    let chosen = select::apply(&joint, &hs).expect("apply");
    assert_eq!(
        (chosen.bound_mps2(), chosen.horizon_bound_mps2()),
        (0.5, hs.chosen_mps2)
    );
    // Without the joint fit: the hybrid on the advisory fit, its drive made once likewise.
    let plain = select::choose(
        &data.route,
        model,
        two_runs,
        SelectedOn::ValidationTail,
        &cfg,
        &horizon,
        &mut pipeline::Silent,
    )
    .expect("horizon selection without the joint fit");
    assert_eq!(plain.variant, ModelId::HybridAdvisoryFit);
    assert_eq!(closed(&plain.rows[0]), closed(&plain.rows[1]));
    for row in &plain.rows {
        let at =
            select::with_target(&cfg, select::Target::Horizon, row.bound_mps2).expect("horizon");
        is_evaluation(row, &at, ModelId::HybridAdvisoryFit);
    }
    let mut text = String::new();
    select::report_section(&mut text, Some(&hs));
    assert!(
        text.contains("**Chosen: R_h = ")
            && text.contains("the trained residuals have no horizon bound) then use")
            && text.contains("| R_h, m/s² |"),
        "{text}"
    );
    let edm = none.reference.edm_p2_v_rmse;
    // A ratio just at each row's own: the first bound within it wins, nothing after it runs.
    for row in &none.rows {
        let q = row.p2_v_rmse / edm * (1.0 + 1e-9);
        let sel = choose(q);
        let first = none
            .rows
            .iter()
            .position(|r| r.p2_v_rmse <= q * edm)
            .expect("this row at least");
        assert_eq!(sel.chosen_mps2, none.rows[first].bound_mps2);
        assert_eq!(sel.rows.len(), first + 1);
        assert!(sel.rows[first].meets && sel.rows[..first].iter().all(|r| !r.meets));
        assert_eq!(sel.rows[first].p2_v_rmse, none.rows[first].p2_v_rmse);
    }

    // Stopping at the first bound still reports every unit announced.
    let sel = SelectRaw {
        target: select::Target::Bound,
        bounds: bounds.clone(),
        forecast_ratio: 10.0,
        runs: 6,
    }
    .check()
    .expect("selection");
    let mut rec = Recorder::default();
    let early = select::choose(
        &data.route,
        model,
        &val,
        SelectedOn::ValidationTail,
        &cfg,
        &sel,
        &mut rec,
    )
    .expect("choose");
    assert_eq!((early.rows.len(), early.chosen_mps2), (1, 0.0));
    let advanced: u64 = rec
        .events
        .iter()
        .filter_map(|(_, e)| e.strip_prefix("advance "))
        .map(|u| u.parse::<u64>().expect("units"))
        .sum();
    assert_eq!(advanced, select::progress_units(&sel, val.len()));
    assert_eq!(advanced, (bounds.len() * val.len()) as u64);
    assert!(matches!(
        select::choose(
            &data.route,
            model,
            &[],
            SelectedOn::Training,
            &cfg,
            &sel,
            &mut pipeline::Silent
        ),
        Err(pipeline::PipelineError::Empty { .. })
    ));

    // Through the plan: only the candidate bound is used, whatever the hybrid's own says.
    let hybrid_at = |r: f64| pipeline::plan::HybridConfigRaw {
        bound_mps2: r,
        horizon_bound_mps2: None,
        residual: None,
        joint: None,
    };
    let selecting = PlanRaw {
        hybrid: Some(hybrid_at(0.5)),
        hybrid_select: Some(SelectRaw {
            target: select::Target::Bound,
            bounds: vec![2.0],
            forecast_ratio: 10.0,
            runs: 6,
        }),
        ..tiny()
    }
    .check()
    .expect("plan");
    let mut rec = Recorder::default();
    let chosen = pipeline::run(&selecting, &mut rec).expect("with the selection");
    let given = pipeline::run(
        &PlanRaw {
            hybrid: Some(hybrid_at(2.0)),
            ..tiny()
        }
        .check()
        .expect("plan"),
        &mut pipeline::Silent,
    )
    .expect("with the bound given");
    let sel = chosen.results.hybrid_select.as_ref().expect("recorded");
    // The tiny plan's split (`RunTail`) has validation windows from the training runs' tails.
    assert_eq!((sel.chosen_mps2, sel.on), (2.0, SelectedOn::ValidationTail));
    assert_eq!(sel.runs, learning.val_ids());
    assert_eq!(chosen.results.protocol2, given.results.protocol2);
    assert_eq!(chosen.results.protocol3, given.results.protocol3);
    assert!(given.results.hybrid_select.is_none());
    // The evaluation stage reports as many units as it announced.
    let ev: Vec<&String> = rec
        .events
        .iter()
        .filter(|(s, _)| *s == Stage::Evaluation)
        .map(|(_, e)| e)
        .collect();
    let total: u64 = ev[0]["start ".len()..].parse().expect("units");
    assert_eq!(total, (val.len() + o.results.data.test_runs.len()) as u64);
    let done: u64 = ev
        .iter()
        .filter_map(|e| e.strip_prefix("advance "))
        .map(|u| u.parse::<u64>().expect("units"))
        .sum();
    assert_eq!(done, total);
    // The report's section names the choice and has a row per bound.
    assert!(
        chosen.report.contains(
            "**Chosen: R = 2 m/s²**, which every hybrid variant of protocols 2 and 3 then uses"
        ),
        "{}",
        chosen.report
    );
    assert!(chosen.report.contains("\n| 2 | "));
    // A split with validation runs held out whole selects on them; one without any, on
    // evenly spaced training runs (at most `runs`).
    for (n_val, on) in [(1, SelectedOn::Validation), (0, SelectedOn::Training)] {
        let raw = PlanRaw {
            split: pipeline::SplitSpec::Run { n_test: 1, n_val },
            uncertainty: None,
            hybrid: Some(hybrid_at(0.5)),
            hybrid_select: Some(SelectRaw {
                target: select::Target::Bound,
                bounds: vec![2.0],
                forecast_ratio: 10.0,
                runs: 3,
            }),
            ..tiny()
        };
        let o = pipeline::run(&raw.check().expect("plan"), &mut pipeline::Silent)
            .expect("reproduction");
        let sel = o.results.hybrid_select.as_ref().expect("recorded");
        assert_eq!(sel.on, on);
        let want = if n_val == 0 {
            o.results.data.train_runs.min(3)
        } else {
            n_val
        };
        assert_eq!(sel.runs.len(), want, "{sel:?}");
        assert!(
            sel.runs
                .iter()
                .all(|r| !o.results.data.test_runs.contains(r))
        );
        if n_val > 0 {
            assert_eq!(sel.runs, o.results.data.val_runs);
        }
    }
    // Without the hybrid there is nothing to choose.
    let lone = PlanRaw {
        hybrid_select: Some(SelectRaw::default()),
        ..tiny()
    };
    match lone.check() {
        Err(pipeline::PipelineError::Plan { field, .. }) => assert_eq!(field, "hybrid_select"),
        other => panic!("{other:?}"),
    }
}
