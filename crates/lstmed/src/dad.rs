//! Training windows whose history holds the model's own outputs: "data as demonstrator"
//! (Venkatraman, Hebert and Bagnell, AAAI 2015), the aggregation scheme for sequence models
//! that must run on their own predictions.
//!
//! From recorded states along each training run, the model drives on its own for a while
//! ([`crate::rollout`], the same loop as in closed loop); every window cut from that drive has
//! a history that ends in the model's outputs, and is paired with the *recorded* targets at the
//! same times. Trained on these beside the recorded windows, the model learns to return to the
//! data from where its own errors take it, which plain teacher-forced windows never show it.

use serde::{Deserialize, Serialize};
use traces::learn::WindowSet;
use traces::{Advisory, Channels, Route, Run, RunRules};

use crate::{Lstmed, LstmedError, Result, SeedHistory, rollout};

/// How the model's own drives are cut, unchecked; [`DadConfigRaw::check`] gives
/// [`DadConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DadConfigRaw {
    /// A drive starts every this many model steps along each run.
    pub every_steps: usize,
    /// Steps the model drives on its own from each start (the windows kept end at step 1 … this).
    pub steps: usize,
}

impl Default for DadConfigRaw {
    fn default() -> Self {
        Self {
            every_steps: 10,
            steps: 10,
        }
    }
}

/// Largest `steps` and `every_steps` accepted (an hour at 1 Hz).
pub const DAD_MAX_STEPS: usize = 3600;

impl DadConfigRaw {
    /// Both fields 1 … [`DAD_MAX_STEPS`].
    pub fn check(&self) -> Result<DadConfig> {
        for (field, v) in [
            ("dad.every_steps", self.every_steps),
            ("dad.steps", self.steps),
        ] {
            if v == 0 || v > DAD_MAX_STEPS {
                return Err(LstmedError::Config {
                    field,
                    reason: format!("{v} must be 1–{DAD_MAX_STEPS}"),
                });
            }
        }
        Ok(DadConfig(*self))
    }
}

/// Checked [`DadConfigRaw`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DadConfig(DadConfigRaw);

impl DadConfig {
    /// The fields.
    pub fn raw(&self) -> &DadConfigRaw {
        &self.0
    }
}

/// One training run as the recorded windows know it.
#[derive(Debug, Clone, Copy)]
pub struct DadRun<'a> {
    /// The run at the model's rate (the one its windows were cut from).
    pub run: &'a Run,
    /// Its advisory.
    pub advisory: &'a Advisory,
    /// Its index in `recorded`'s `origin.run`.
    pub index: usize,
}

/// Samples `from..to` of `run` as a run of their own.
fn slice(run: &Run, from: usize, to: usize) -> Result<Run> {
    let c = run.channels();
    let ch = Channels {
        t_s: c.t_s[from..to].to_vec(),
        x_m: c.x_m[from..to].to_vec(),
        v_mps: c.v_mps[from..to].to_vec(),
        a_mps2: c.a_mps2[from..to].to_vec(),
        v_ref_mps: c.v_ref_mps[from..to].to_vec(),
        v_limit_mps: c.v_limit_mps[from..to].to_vec(),
        d_tl_m: c.d_tl_m[from..to].to_vec(),
        tl_phase: c.tl_phase[from..to].to_vec(),
        err_mps: c.err_mps[from..to].to_vec(),
    };
    let rules = RunRules::DEFAULT.without_min_duration();
    Ok(Run::new(run.run_id(), run.driver_id(), ch, &rules)?)
}

/// Windows whose history ends in `model`'s own outputs, from drives started along each of
/// `runs` on `route`, paired with the targets (and known channels) of the recorded window of
/// `recorded` that has the same start (scaled like `recorded`, by the model's scaler). A
/// window whose recorded twin is not in `recorded` (the tail of a run held out for validation,
/// say) is skipped. Deterministic: no randomness is involved.
pub fn dad_windows(
    model: &Lstmed,
    route: &Route,
    runs: &[DadRun<'_>],
    recorded: &WindowSet,
    cfg: &DadConfig,
) -> Result<WindowSet> {
    let spec = *model.spec();
    if let Some(what) = crate::data::feature_mismatch(&recorded.spec, &spec) {
        return Err(LstmedError::Data(format!(
            "recorded windows read other features than the model ({what})"
        )));
    }
    if recorded.spec.history != spec.history || recorded.spec.horizon != spec.horizon {
        return Err(LstmedError::Data(format!(
            "recorded windows are {}/{} samples, the model's {}/{}",
            recorded.spec.history, recorded.spec.horizon, spec.history, spec.horizon
        )));
    }
    let (h, p) = (spec.history, spec.horizon);
    let ni = spec.n_inputs();
    let (no, nk) = (recorded.y.len() / recorded.origin.len().max(1) / p, {
        recorded.known.len() / recorded.origin.len().max(1) / p
    });
    let twin: std::collections::HashMap<(usize, usize), usize> = recorded
        .origin
        .iter()
        .enumerate()
        .map(|(i, o)| ((o.run, o.start), i))
        .collect();
    let mut out = WindowSet {
        spec: recorded.spec,
        x: Vec::new(),
        y: Vec::new(),
        known: Vec::new(),
        origin: Vec::new(),
    };
    let c = cfg.raw();
    let dt = model.config().sample_step_s();
    for r in runs {
        let n = r.run.len();
        let mut s = h;
        while s + 1 < n {
            let seed = slice(r.run, s - h, s)?;
            let rolled = rollout(
                model,
                route,
                r.advisory,
                SeedHistory::Recorded(&seed),
                dt,
                c.steps as f64 * dt,
            )?;
            let mut set = WindowSet {
                spec: recorded.spec,
                x: Vec::new(),
                y: Vec::new(),
                known: Vec::new(),
                origin: Vec::new(),
            };
            // The rolled run's features, windowed and scaled as training does.
            let feats = spec.features(&rolled, Some(route))?;
            for k in 1..=c.steps {
                if k + h > feats.len() {
                    break;
                }
                let Some(&j) = twin.get(&(r.index, s - h + k)) else {
                    continue;
                };
                for row in &feats[k..k + h] {
                    set.x.extend(row[..ni].iter().map(|&v| v as f32));
                }
                set.y
                    .extend_from_slice(&recorded.y[j * p * no..(j + 1) * p * no]);
                set.known
                    .extend_from_slice(&recorded.known[j * p * nk..(j + 1) * p * nk]);
                set.origin.push(recorded.origin[j]);
            }
            // Only the inputs are raw here: targets and known channels came scaled with the
            // recorded windows.
            let (y, known) = (std::mem::take(&mut set.y), std::mem::take(&mut set.known));
            model.scaler().scale_set(&mut set);
            out.x.extend_from_slice(&set.x);
            out.y.extend_from_slice(&y);
            out.known.extend_from_slice(&known);
            out.origin.extend_from_slice(&set.origin);
            s += c.every_steps;
        }
    }
    debug_assert_eq!(out.x.len(), out.origin.len() * h * ni);
    Ok(out)
}
