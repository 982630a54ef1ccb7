//! The study's own driver as a forecaster: the replay is the recording, a noise-free driver's
//! oracle is its own future, the next step is known exactly, the Monte Carlo correction, the
//! seeds, and every refused input.

use dataset::DatasetError;
use dataset::study::{
    self, Dist, GroundTruth, Knowledge, OracleConfig, OracleConfigRaw, OracleForecasts, Study,
    StudyConfig, StudyConfigRaw, TraitSpec,
};
use traces::{Advisory, Route, RouteSpec};

fn route() -> Route {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/route.toml");
    let text = std::fs::read_to_string(path).unwrap();
    toml::from_str::<RouteSpec>(&text).unwrap().check().unwrap()
}

fn config(quiet: bool) -> StudyConfig {
    let mut raw = StudyConfigRaw {
        participants: 2,
        bad_runs: 0,
        ..StudyConfigRaw::default()
    };
    if quiet {
        raw.population.attention_sd_mps = TraitSpec {
            participant: Dist::Normal { mean: 0.0, sd: 0.0 },
            min: 0.0,
            max: 1.0,
            run_sd: 0.0,
        };
    }
    raw.check().unwrap()
}

struct Fixture {
    route: Route,
    advisories: Vec<Advisory>,
    study: Study,
    truth: GroundTruth,
}

fn fixture(quiet: bool, seed: u64) -> Fixture {
    let route = route();
    let advisories = study::reference_advisories(&route, 4).unwrap();
    let cfg = config(quiet);
    let study = study::generate(&route, &advisories, &cfg, seed).unwrap();
    let truth = study.ground_truth(&cfg);
    Fixture {
        route,
        advisories,
        study,
        truth,
    }
}

impl Fixture {
    fn forecast(
        &self,
        run: usize,
        origins: &[usize],
        horizons: &[usize],
        cfg: &OracleConfig,
    ) -> Result<OracleForecasts, DatasetError> {
        self.truth.forecast(
            &self.route,
            self.advisory_of(run),
            &self.study.runs[run],
            origins,
            horizons,
            cfg,
        )
    }

    fn advisory_of(&self, run: usize) -> &Advisory {
        let a = self
            .study
            .assignment(self.study.runs[run].run_id())
            .unwrap();
        &self.advisories[a.advisory]
    }
}

fn paths(n: usize, seed: u64) -> OracleConfig {
    knowing(n, seed, Knowledge::Run)
}

fn knowing(paths: usize, seed: u64, knowledge: Knowledge) -> OracleConfig {
    OracleConfigRaw {
        paths,
        seed,
        knowledge,
    }
    .check()
    .unwrap()
}

/// Without attention noise the driver is deterministic: every future is the recording's, bit for
/// bit, with zero spread.
#[test]
fn a_noise_free_driver_s_oracle_is_its_own_recording() {
    let f = fixture(true, 5);
    let run = &f.study.runs[1];
    let origins: Vec<usize> = (0..run.len() - 60).step_by(97).collect();
    let horizons = [1, 10, 25, 50];
    let o = f.forecast(1, &origins, &horizons, &paths(3, 9)).unwrap();
    assert_eq!((o.horizons, o.paths), (4, 3));
    let v = &run.channels().v_mps;
    let actual: Vec<f64> = origins
        .iter()
        .flat_map(|&k| horizons.iter().map(move |&h| v[k + h]))
        .collect();
    assert_eq!(o.mean_mps, actual);
    assert!(o.var.iter().all(|&s| s == 0.0));
    assert_eq!(o.limit_mse(&actual), Some(0.0));
}

/// With noise, the next step is already decided (the attention draw of a step acts on the
/// next one only through the state), so at one step every future is the recording; five
/// seconds on the futures spread, and the oracle beats holding the speed.
#[test]
fn the_next_step_is_known_and_later_ones_spread() {
    let f = fixture(false, 5);
    let run = &f.study.runs[0];
    let v = &run.channels().v_mps;
    let origins: Vec<usize> = (300..run.len() - 60).step_by(50).collect();
    let o = f.forecast(0, &origins, &[1, 50], &paths(32, 1)).unwrap();
    let mut spread = 0;
    let (mut se_oracle, mut se_hold) = (0.0, 0.0);
    for (i, &k) in origins.iter().enumerate() {
        assert_eq!(o.mean_mps[2 * i], v[k + 1], "origin {k}");
        assert_eq!(o.var[2 * i], 0.0);
        spread += usize::from(o.var[2 * i + 1] > 1e-6);
        se_oracle += (o.mean_mps[2 * i + 1] - v[k + 50]).powi(2);
        se_hold += (v[k] - v[k + 50]).powi(2);
    }
    assert!(
        spread * 10 >= origins.len() * 9,
        "{spread} of {}",
        origins.len()
    );
    assert!(se_oracle < 0.5 * se_hold, "{se_oracle} vs {se_hold}");
}

/// Same seed, same bytes; another seed, other futures; an origin's futures do not depend on
/// the other origins asked for.
#[test]
fn seeds_and_origins_are_independent() {
    let f = fixture(false, 5);
    let cfg = paths(8, 3);
    let a = f.forecast(2, &[400, 900], &[20, 50], &cfg).unwrap();
    let b = f.forecast(2, &[400, 900], &[20, 50], &cfg).unwrap();
    let bits =
        |o: &OracleForecasts| -> Vec<u64> { o.mean_mps.iter().map(|v| v.to_bits()).collect() };
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(a.var, b.var);
    let c = f.forecast(2, &[400, 900], &[20, 50], &paths(8, 4)).unwrap();
    assert_ne!(a.mean_mps, c.mean_mps);
    let alone = f.forecast(2, &[900], &[20, 50], &cfg).unwrap();
    assert_eq!(bits(&alone), bits(&a)[2..].to_vec());
}

/// Knowing less of the driver costs accuracy: over a run, the futures of drivers drawn around
/// the participant's habits, or from the whole population, spread wider and miss the recording
/// by more than those of the run's own driver; each is deterministic in its seed.
#[test]
fn knowing_less_of_the_driver_forecasts_worse() {
    let f = fixture(false, 5);
    let run = &f.study.runs[3];
    let v = &run.channels().v_mps;
    let origins: Vec<usize> = (300..run.len() - 60).step_by(40).collect();
    let actual: Vec<f64> = origins.iter().map(|&k| v[k + 50]).collect();
    let score = |k: Knowledge| {
        let o = f.forecast(3, &origins, &[50], &knowing(16, 2, k)).unwrap();
        let spread = o.var.iter().sum::<f64>() / o.var.len() as f64;
        (o.limit_mse(&actual).unwrap(), spread, o)
    };
    let (run_mse, run_spread, _) = score(Knowledge::Run);
    let (part_mse, part_spread, part) = score(Knowledge::Participant);
    let (pop_mse, pop_spread, _) = score(Knowledge::Population);
    assert!(
        run_mse < part_mse && run_mse < pop_mse,
        "{run_mse} {part_mse} {pop_mse}"
    );
    assert!(
        run_spread < part_spread && part_spread < pop_spread,
        "{run_spread} {part_spread} {pop_spread}"
    );
    let again = f
        .forecast(3, &origins, &[50], &knowing(16, 2, Knowledge::Participant))
        .unwrap();
    assert_eq!(again, part);
}

/// The limit takes the Monte Carlo variance off the squared error: by hand.
#[test]
fn limit_mse_removes_the_monte_carlo_part() {
    let o = OracleForecasts {
        horizons: 2,
        paths: 4,
        mean_mps: vec![10.0, 11.0, 12.0, 13.0],
        var: vec![0.4, 0.8, 1.2, 1.6],
    };
    // Squared errors 1, 0, 4, 1 → 1.5; variances' mean 1.0 over 4 paths → 0.25.
    let mse = o.limit_mse(&[11.0, 11.0, 10.0, 14.0]).unwrap();
    assert!((mse - 1.25).abs() < 1e-12, "{mse}");
    // Never negative, and None on a length mismatch or nothing.
    let close = o.limit_mse(&[10.0, 11.0, 12.0, 13.0]).unwrap();
    assert_eq!(close, 0.0);
    assert_eq!(o.limit_mse(&[1.0]), None);
    assert_eq!(o.limit_mse(&[]), None);
}

fn config_field(e: DatasetError) -> String {
    match e {
        DatasetError::Config { field, .. } => field,
        other => panic!("expected a config error, got {other:?}"),
    }
}

/// Every refused input names what is wrong; the replay refuses a wrong advisory, another
/// study's run and an unknown run, naming the run and the step.
#[test]
fn bad_inputs_are_errors() {
    for n in [0, 1, 4097] {
        let e = OracleConfigRaw {
            paths: n,
            ..OracleConfigRaw::default()
        }
        .check()
        .unwrap_err();
        assert_eq!(config_field(e), "oracle.paths");
    }
    let f = fixture(false, 5);
    let cfg = paths(2, 0);
    let n = f.study.runs[0].len();
    for (origins, horizons, field) in [
        (vec![10, 10], vec![1], "oracle.origins"),
        (vec![20, 10], vec![1], "oracle.origins"),
        (vec![n - 1], vec![1], "oracle.origins"),
        (vec![10], vec![], "oracle.horizons"),
        (vec![10], vec![0, 1], "oracle.horizons"),
        (vec![10], vec![5, 5], "oracle.horizons"),
    ] {
        let e = f.forecast(0, &origins, &horizons, &cfg).unwrap_err();
        assert_eq!(config_field(e), field, "{origins:?} {horizons:?}");
    }
    let run = &f.study.runs[0];
    let a = f.study.assignment(run.run_id()).unwrap();
    let wrong = &f.advisories[(a.advisory + 1) % f.advisories.len()];
    match f
        .truth
        .forecast(&f.route, wrong, run, &[600], &[1], &cfg)
        .unwrap_err()
    {
        DatasetError::ReplayMismatch { run_id, step, .. } => {
            assert_eq!((run_id.as_str(), step), (run.run_id(), 600));
        }
        other => panic!("expected a replay mismatch, got {other:?}"),
    }
    let other = fixture(false, 6);
    let theirs = &other.study.runs[0];
    let adv = &other.advisories[other.study.assignment(theirs.run_id()).unwrap().advisory];
    match f
        .truth
        .forecast(&f.route, adv, theirs, &[600], &[1], &cfg)
        .unwrap_err()
    {
        DatasetError::ReplayMismatch { step, .. } => assert_eq!(step, 600),
        other => panic!("expected a replay mismatch, got {other:?}"),
    }
    let renamed = traces::Run::new(
        "p99-r1",
        "p99",
        run.channels().clone(),
        &traces::RunRules::default(),
    )
    .unwrap();
    match f
        .truth
        .forecast(&f.route, wrong, &renamed, &[600], &[1], &cfg)
        .unwrap_err()
    {
        DatasetError::ReplayMismatch { run_id, .. } => assert_eq!(run_id, "p99-r1"),
        other => panic!("expected a replay mismatch, got {other:?}"),
    }
}
