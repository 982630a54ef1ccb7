//! The windows of one group of runs (the calibration or the test participants'), grouped per
//! run: the actual speed and tracking error, the baselines' point forecasts from the same
//! origins, and the LSTM's distributions of the windows.

use std::collections::BTreeMap;

use dataset::learning::LearningData;
use lstmed::{Dist, Lstmed, ProbHead};
use traces::learn::{N_KNOWN, WindowSet};

use crate::data::StudyData;
use crate::eval::TestCase;
use crate::eval::forecasts::{Origin, physical};
use crate::progress::Stage;
use crate::{ModelId, PipelineError, Result};

/// Forecasts of one group of runs (the calibration or the test runs), per run in split order,
/// flattened `[window, step]` per channel.
#[derive(Debug, Clone, Default)]
pub(super) struct Group {
    /// Actual speed and error.
    pub(super) actual: [Vec<f64>; 2],
    /// Baseline point forecasts by model.
    pub(super) baselines: BTreeMap<ModelId, [Vec<f64>; 2]>,
    /// The LSTM's windows (indices into the group's window set), in the same order.
    pub(super) windows: Vec<usize>,
    /// Per run: id and number of windows.
    pub(super) runs: Vec<(String, usize)>,
    /// Time each window's forecast is made (the end of its history), s.
    pub(super) origin_s: Vec<f64>,
}

/// Per run of `idx` (indices into `ld.runs`) in order, its windows in `set` and the
/// baselines' forecasts from the same origins.
pub(super) fn group(
    data: &StudyData,
    ld: &LearningData,
    set: &WindowSet,
    idx: &[usize],
    edm: Option<edm::EdmParams>,
) -> Result<Group> {
    let spec = set.spec;
    let (h, p) = (spec.history, spec.horizon);
    let mut g = Group::default();
    for (k, &ri) in idx.iter().enumerate() {
        let run_1hz = &ld.runs[ri];
        let id = run_1hz.run_id();
        let sr = data.run(id).ok_or_else(|| PipelineError::Missing {
            stage: Stage::Uncertainty,
            run_id: id.to_owned(),
            what: "recorded run",
        })?;
        let windows: Vec<usize> = (0..set.len()).filter(|&w| set.origin[w].run == k).collect();
        let c = run_1hz.channels();
        let origins: Vec<Origin> = windows
            .iter()
            .map(|&w| {
                let i = set.origin[w].start + h - 1;
                Origin {
                    index: i,
                    t_s: c.t_s[i],
                }
            })
            .collect();
        let case = TestCase {
            id,
            run: &sr.run,
            run_1hz,
            advisory: &sr.advisory,
            edm: BTreeMap::new(),
            set,
            windows: windows.clone(),
            accel: spec.accel,
        };
        for model in [ModelId::EdmPopulation, ModelId::ConstantSpeed] {
            let params = if model.is_edm() { edm } else { None };
            let Some(pred) = model.predictor(params) else {
                continue;
            };
            let f = physical(model, pred.as_ref(), &data.route, &case, &origins, p)?;
            let e = g.baselines.entry(model).or_default();
            e[0].extend_from_slice(&f.v.pred);
            e[1].extend_from_slice(&f.err.pred);
            if model == ModelId::ConstantSpeed {
                g.actual[0].extend_from_slice(&f.v.actual);
                g.actual[1].extend_from_slice(&f.err.actual);
            }
        }
        g.runs.push((id.to_owned(), windows.len()));
        g.origin_s.extend(origins.iter().map(|o| o.t_s));
        g.windows.extend(windows);
    }
    Ok(g)
}

/// Scaled inputs of `windows` of `set`.
fn inputs(set: &WindowSet, windows: &[usize]) -> (Vec<f32>, Vec<f32>) {
    let mut x = Vec::with_capacity(windows.len() * set.spec.history * set.spec.n_inputs());
    let mut k = Vec::with_capacity(windows.len() * set.spec.horizon * N_KNOWN);
    for &w in windows {
        x.extend_from_slice(set.x_of(w));
        k.extend_from_slice(set.known_of(w));
    }
    (x, k)
}

/// The LSTM's distributions of `windows` of `set`.
pub(super) fn lstm_dist(
    model: &Lstmed,
    head: &ProbHead,
    set: &WindowSet,
    windows: &[usize],
) -> Result<Dist> {
    let (x, k) = inputs(set, windows);
    let known: &[f32] = if model.config().decoder_known() {
        &k
    } else {
        &[]
    };
    let f = lstmed::features(model, &x, known, windows.len())?;
    Ok(head.dist(model, &f)?)
}
