//! From a route to learning windows: generates a small virtual study on the committed route,
//! writes its runs to a CSV trace file, reads them back strictly, and cuts the 1 Hz learning
//! windows (30 s history, 5 s horizon) the learned model trains on:
//! `cargo run --release -p dataset --example study_windows -- [PARTICIPANTS] [SEED]`.

use dataset::learning::{LearningConfigRaw, LearningData, SplitSpec};
use dataset::study::{self, StudyConfigRaw};
use dataset::{ReadOptions, read_runs, write_runs};
use traces::RouteSpec;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let participants: usize = args.next().map_or(Ok(4), |a| a.parse())?;
    let seed: u64 = args.next().map_or(Ok(1), |a| a.parse())?;

    let route_path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/route.toml");
    let route = toml::from_str::<RouteSpec>(&std::fs::read_to_string(route_path)?)?.check()?;
    // One advisory per published EDM calibration: each participant drives each of them once.
    let advisories = edm::calibrations()
        .iter()
        .map(|c| edm::advisory_for_route(&route, &c.params, 0.1))
        .collect::<Result<Vec<_>, _>>()?;
    let config = StudyConfigRaw {
        participants,
        ..StudyConfigRaw::default()
    }
    .check()?;
    let s = study::generate(&route, &advisories, &config, seed)?;
    println!(
        "study: {} runs kept, {} removed by the outlier rule",
        s.runs.len(),
        s.removed.len()
    );

    let dir = tempfile::tempdir()?;
    let path = dir.path().join("study.csv");
    write_runs(&path, &s.runs)?;
    let runs = read_runs(&path, &ReadOptions::default())?;
    assert_eq!(runs.len(), s.runs.len(), "every written run reads back");
    for run in &runs {
        println!(
            "  {}: {:.0} s, {:.0} m, tracking RMSE {:.2} m/s",
            run.run_id(),
            run.duration_s(),
            run.distance_m(),
            run.tracking_rmse()
        );
    }

    let learning = LearningConfigRaw {
        split: SplitSpec::Run {
            n_test: 1,
            n_val: 1,
        },
        ..LearningConfigRaw::default()
    }
    .check()?;
    let data = LearningData::prepare(&runs, None, &learning, seed)?;
    println!(
        "windows: {} train ({} runs), {} validation ({} run), {} test ({} run)",
        data.train.len(),
        data.split.train.len(),
        data.val.len(),
        data.split.val.len(),
        data.test.len(),
        data.split.test.len()
    );
    Ok(())
}
