//! The default study with the real advisories: the ten EDM calibrations' profiles on the
//! fixture route. It keeps 71 of 72 runs, never crosses on red, and meets the realism targets
//! of issue 4 (figures for seed 7 in docs/virtual-study.md).

use dataset::study::{self, StudyConfig};
use traces::{Advisory, Phase, Route, RouteSpec};

fn route() -> Route {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/route.toml");
    let text = std::fs::read_to_string(path).unwrap();
    toml::from_str::<RouteSpec>(&text).unwrap().check().unwrap()
}

fn edm_advisories(route: &Route) -> Vec<Advisory> {
    edm::calibrations()
        .iter()
        .map(|c| edm::advisory_for_route(route, &c.params, 0.1).unwrap())
        .collect()
}

#[test]
fn default_study_with_edm_advisories_meets_the_targets() {
    let route = route();
    let adv = edm_advisories(&route);
    assert_eq!(adv.len(), 10);
    let s = study::generate(&route, &adv, &StudyConfig::default(), 7).unwrap();
    assert_eq!(s.runs.len(), 71);
    assert_eq!(s.removed.len(), 1);
    assert_eq!(s.removed[0].run_id, s.planted[0].run_id);
    for run in &s.runs {
        let c = run.channels();
        for sig in route.signals() {
            for k in 0..run.len() - 1 {
                if c.x_m[k] < sig.x_m && c.x_m[k + 1] >= sig.x_m {
                    assert_ne!(sig.phase_at(c.t_s[k]), Phase::Red, "{}", run.run_id());
                    assert_ne!(sig.phase_at(c.t_s[k + 1]), Phase::Red, "{}", run.run_id());
                }
            }
        }
    }
    let st = study::stats::realism(&s.runs);
    let c = &st.cohort;
    let a_std = c.accel_std_mps2.unwrap();
    let changes = c.sign_changes_per_min.unwrap();
    let rmse = c.tracking_rmse.unwrap();
    assert!((0.15..=0.25).contains(&a_std), "accel std {a_std}");
    assert!((2.0..=3.0).contains(&changes), "sign changes {changes}");
    assert!((1.0..=3.0).contains(&rmse.mean), "rmse {rmse:?}");
    assert!(rmse.min >= 0.5 && rmse.max <= 7.0, "rmse {rmse:?}");
    // Eight kilometres in about eight to twelve minutes on average.
    let dur = c.duration.unwrap().mean;
    assert!((450.0..=720.0).contains(&dur), "mean duration {dur}");
}
