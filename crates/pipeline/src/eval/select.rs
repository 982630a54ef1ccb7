//! The hybrid's bound `R` chosen before the test runs are seen: the hybrid variant the rule
//! reads runs in protocols 2 and 3 on the validation runs (or, when the split holds none, on
//! training runs) at each candidate bound, in ascending order, and the first bound whose 5-s
//! speed forecasts are within `forecast_ratio` × the EDM's is the one the test runs get
//! (docs/hybrid.md, "The bound chosen before the test"). With [`Target::Horizon`] the
//! candidates are the bound of a forecast's later steps instead, and `R`, which is all a drive
//! uses, stays as the plan gives it.
//!
//! Why the smallest such bound: the bound is the learned residual's authority over the
//! physics. The closed loop is stable because the backbone is; the residual is there for the
//! human detail the forecasts need. So the rule asks for the least authority that delivers
//! the forecast, and the closed-loop scores at each bound are reported beside it.

use std::fmt::Write as _;

use lstmed::Lstmed;
use serde::{Deserialize, Serialize};
use traces::Route;

use std::collections::BTreeMap;

use traces::sanity::{DriveRules, drive_violations};

use super::forecasts::{self, CaseForecasts};
use super::protocol3::{self, CaseDrives, Drive, recorded_start_named};
use super::{TestCase, joint, protocol2};
use crate::progress::{Progress, Stage};
use crate::{ModelId, PipelineError, Result};

/// The candidate bounds of [`SelectRaw::default`], m/s² (doubling from the hybrid's default,
/// up to its largest bound).
pub const DEFAULT_BOUNDS: [f64; 4] = [0.5, 1.0, 2.0, 3.0];
/// The forecast rule's ratio of [`SelectRaw::default`]: issue #14's protocol-2 target.
pub const DEFAULT_FORECAST_RATIO: f64 = 0.6;
/// Most runs selected on.
pub const DEFAULT_RUNS: usize = 6;

/// Which of the hybrid's bounds the selection chooses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Target {
    /// `R` (`hybrid.bound_mps2`), of every step of a drive and of a forecast.
    #[default]
    Bound,
    /// The bound of a forecast's steps after its first (`hybrid.horizon_bound_mps2`); `R` is
    /// kept, so the drives are the same at every candidate.
    Horizon,
}

impl Target {
    /// The symbol the report and the progress lines use.
    pub fn symbol(self) -> &'static str {
        match self {
            Target::Bound => "R",
            Target::Horizon => "R_h",
        }
    }
}

/// How the bound is chosen, as written in the plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SelectRaw {
    /// Which bound is chosen.
    pub target: Target,
    /// Candidate bounds, m/s², strictly ascending, each within the hybrid's range.
    pub bounds: Vec<f64>,
    /// A bound meets the rule when the variant's pooled 5-s speed RMSE is at most this many
    /// times the EDM's fitted to the speed limit, on the same windows.
    pub forecast_ratio: f64,
    /// Most runs to select on, evenly spaced over the validation runs (over the training runs
    /// when the split has none) that have at least one window.
    pub runs: usize,
}

impl Default for SelectRaw {
    fn default() -> Self {
        Self {
            target: Target::Bound,
            bounds: DEFAULT_BOUNDS.to_vec(),
            forecast_ratio: DEFAULT_FORECAST_RATIO,
            runs: DEFAULT_RUNS,
        }
    }
}

/// Largest forecast ratio accepted.
pub const MAX_FORECAST_RATIO: f64 = 10.0;
/// Largest accepted [`SelectRaw::runs`].
pub const MAX_RUNS: usize = 1000;

impl SelectRaw {
    /// Checks every field; errors name it as `hybrid_select.<field>`.
    pub fn check(&self) -> Result<Select> {
        let bad = |field: &'static str, value: String, reason: String| PipelineError::Plan {
            field,
            value,
            reason,
        };
        let b = &self.bounds;
        if b.is_empty() {
            return Err(bad(
                "hybrid_select.bounds",
                "[]".to_owned(),
                "at least one bound".to_owned(),
            ));
        }
        for &r in b {
            hybrid::HybridConfigRaw {
                bound_mps2: r,
                horizon_bound_mps2: None,
                residual: None,
                joint: None,
            }
            .check()
            .map_err(|e| bad("hybrid_select.bounds", r.to_string(), e.to_string()))?;
        }
        if let Some(w) = b.windows(2).find(|w| w[1] <= w[0]) {
            return Err(bad(
                "hybrid_select.bounds",
                format!("{b:?}"),
                format!("strictly ascending ({} then {})", w[0], w[1]),
            ));
        }
        let q = self.forecast_ratio;
        if !(q.is_finite() && q > 0.0 && q <= MAX_FORECAST_RATIO) {
            return Err(bad(
                "hybrid_select.forecast_ratio",
                q.to_string(),
                format!("a ratio in (0, {MAX_FORECAST_RATIO}]"),
            ));
        }
        if !(1..=MAX_RUNS).contains(&self.runs) {
            return Err(bad(
                "hybrid_select.runs",
                self.runs.to_string(),
                format!("1–{MAX_RUNS}"),
            ));
        }
        Ok(Select(self.clone()))
    }
}

/// Checked [`SelectRaw`].
#[derive(Debug, Clone, PartialEq)]
pub struct Select(SelectRaw);

impl Select {
    /// The settings as given.
    pub fn raw(&self) -> &SelectRaw {
        &self.0
    }
}

/// Which runs the bound was chosen on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SelectedOn {
    /// Runs held out whole from the LSTM's training (their validation windows).
    Validation,
    /// Training runs whose last part gave the validation windows (`SplitSpec::RunTail`): the
    /// forecasts are scored on windows the LSTM has not trained on, but the closed loop drives
    /// the whole run, most of which it has.
    ValidationTail,
    /// Training runs: the LSTM has trained on their windows, so its forecasts there are in
    /// sample (the split holds no validation runs).
    Training,
}

/// One candidate bound's scores on the selection runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoundRow {
    /// The bound, m/s².
    pub bound_mps2: f64,
    /// The variant's pooled 5-s speed RMSE, m/s.
    pub p2_v_rmse: f64,
    /// The variant's closed-loop speed RMSE in time, m/s.
    pub p3_v_rmse: f64,
    /// The variant's closed-loop speed RMSE in position, m/s.
    pub p3_v_rmse_position: f64,
    /// The variant's mean absolute arrival-time error, s.
    pub p3_arrival_abs_s: f64,
    /// Whether the forecast rule holds.
    pub meets: bool,
}

/// The models' scores on the selection runs that do not depend on the bound.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    /// The LSTM's pooled 5-s speed RMSE, m/s.
    pub lstm_p2_v_rmse: f64,
    /// The EDM fitted to the speed limit: pooled 5-s speed RMSE, m/s (the rule's reference).
    pub edm_p2_v_rmse: f64,
    /// The EDM fitted to the advisory: closed-loop speed RMSE in time, m/s.
    pub edm_p3_v_rmse: f64,
    /// The same in position, m/s.
    pub edm_p3_v_rmse_position: f64,
    /// Its mean absolute arrival-time error, s.
    pub edm_p3_arrival_abs_s: f64,
}

/// What the selection measured and chose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Selection {
    /// The settings.
    pub settings: SelectRaw,
    /// The runs it ran on, and which part of the split they are.
    pub on: SelectedOn,
    /// Their ids.
    pub runs: Vec<String>,
    /// The variant the rule reads: the joint fit's when it is made, else the hybrid on the
    /// EDM fitted to the advisory.
    pub variant: ModelId,
    /// The bound-independent scores.
    pub reference: Reference,
    /// The bounds evaluated, ascending (the selection stops at the first that meets the rule).
    pub rows: Vec<BoundRow>,
    /// The bound chosen: the first that meets the rule, or, if none does, the one with the
    /// lowest 5-s speed RMSE (the smaller on a tie).
    pub chosen_mps2: f64,
    /// The plan's `R`, m/s², which the horizon target keeps (with the bound target, the
    /// plan's `R` the choice replaces).
    #[serde(default)]
    pub kept_bound_mps2: f64,
}

/// The runs the bound is chosen on, and which part of the split they are: never the test
/// runs, which would then no longer test it. The validation runs if the split has them; under
/// the paper's split, which has none, training runs (the report says their forecasts are in
/// sample). At most `select`'s `runs` of them.
pub fn cases<'a>(
    data: &'a crate::StudyData,
    learning: &'a crate::Learning,
    calibration: &'a crate::Calibration,
    base: &edm::EdmParams,
    select: &Select,
) -> Result<(SelectedOn, Vec<TestCase<'a>>)> {
    let n = select.raw().runs;
    let val = super::validation_cases(data, learning, calibration, base, n)?;
    Ok(if val.is_empty() {
        let train = super::training_cases(data, learning, calibration, base, n)?;
        (SelectedOn::Training, train)
    } else if learning.data.split.val_tail.is_empty() {
        (SelectedOn::Validation, val)
    } else {
        (SelectedOn::ValidationTail, val)
    })
}

/// Progress units [`choose`] reports: one per case and candidate bound.
pub fn progress_units(select: &Select, cases: usize) -> u64 {
    (select.raw().bounds.len() * cases) as u64
}

/// Runs the hybrid variant the rule reads on `cases` at each candidate bound of `select` in
/// ascending order and chooses one (see [`Selection::chosen_mps2`]); reports one progress
/// unit per case and bound, the skipped bounds' units when it stops early.
///
/// What does not depend on the bound (the LSTM's and the EDMs' forecasts, the EDM's drive) is
/// computed once; at each bound only the variant is run, exactly as [`super::evaluate`] runs
/// it, so its scores are those of an evaluation at that bound.
pub fn choose(
    route: &Route,
    model: &Lstmed,
    cases: &[TestCase<'_>],
    on: SelectedOn,
    cfg: &hybrid::HybridConfig,
    select: &Select,
    progress: &mut impl Progress,
) -> Result<Selection> {
    let s = select.raw();
    if cases.is_empty() {
        return Err(PipelineError::Empty {
            stage: Stage::Evaluation,
            what: "no run to choose the hybrid's bound on".to_owned(),
        });
    }
    let variant = if cfg.joint().is_some() {
        ModelId::HybridJointFit
    } else {
        ModelId::HybridAdvisoryFit
    };
    let horizon = model.spec().horizon;
    let bases = cases
        .iter()
        .map(|c| bound_free(route, model, c))
        .collect::<Result<Vec<_>>>()?;
    let (p2, p3) = (
        protocol2::score(
            &bases.iter().map(|b| b.0.clone()).collect::<Vec<_>>(),
            horizon,
        )?,
        protocol3::score(&bases.iter().map(|b| b.1.clone()).collect::<Vec<_>>())?,
    );
    let pooled_missing = |what| PipelineError::Empty {
        stage: Stage::Evaluation,
        what: format!("choosing the hybrid's bound: no pooled score of {what}"),
    };
    let (lstm, edm) = (
        &p2.pooled[&ModelId::LstmEd],
        &p2.pooled[&ModelId::EdmLimitFit],
    );
    let closed = &p3.pooled[&ModelId::EdmAdvisoryFit];
    let reference = Reference {
        lstm_p2_v_rmse: lstm.v_rmse,
        edm_p2_v_rmse: edm.v_rmse,
        edm_p3_v_rmse: closed.v_rmse,
        edm_p3_v_rmse_position: closed.v_rmse_position,
        edm_p3_arrival_abs_s: closed.arrival_abs_s,
    };
    // With the horizon bound chosen, the variant's backbone and drive do not depend on the
    // candidate: made once, at the first.
    let mut fixed: Vec<Option<(edm::EdmParams, CaseDrives)>> = vec![None; cases.len()];
    let symbol = s.target.symbol();
    let mut rows: Vec<BoundRow> = Vec::with_capacity(s.bounds.len());
    for &bound in &s.bounds {
        let at = with_target(cfg, s.target, bound)?;
        let mut fs = Vec::with_capacity(cases.len());
        let mut ds = Vec::with_capacity(cases.len());
        for ((case, (f, d)), fixed) in cases.iter().zip(&bases).zip(&mut fixed) {
            let mut f = f.clone();
            let d = match (s.target, fixed.as_ref()) {
                (Target::Horizon, Some((params, d))) => {
                    add_forecasts(route, case, params, &at, &mut f)?;
                    d.clone()
                }
                _ => {
                    let mut d = d.clone();
                    let params = add_variant(route, model, case, &at, &mut f, &mut d)?;
                    if s.target == Target::Horizon {
                        *fixed = params.map(|p| (p, d.clone()));
                    }
                    d
                }
            };
            fs.push(f);
            ds.push(d);
            // Named by bound, so that a plain progress line says what is being chosen.
            let at_bound = format!("choosing {symbol}: {bound} m/s² on {}", case.id);
            progress.advance(Stage::Evaluation, 1, &at_bound);
        }
        let (p2, p3) = (protocol2::score(&fs, horizon)?, protocol3::score(&ds)?);
        let (Some(f), Some(d)) = (p2.pooled.get(&variant), p3.pooled.get(&variant)) else {
            return Err(pooled_missing(
                "the hybrid (no selection run has the backbone)",
            ));
        };
        let meets = f.v_rmse <= s.forecast_ratio * reference.edm_p2_v_rmse;
        rows.push(BoundRow {
            bound_mps2: bound,
            p2_v_rmse: f.v_rmse,
            p3_v_rmse: d.v_rmse,
            p3_v_rmse_position: d.v_rmse_position,
            p3_arrival_abs_s: d.arrival_abs_s,
            meets,
        });
        if meets {
            break;
        }
    }
    let chosen = rows.iter().find(|r| r.meets).copied().unwrap_or_else(|| {
        // No bound meets the rule: the best forecast (rows are ascending, so `min_by` keeps
        // the smaller bound on a tie).
        *rows
            .iter()
            .min_by(|a, b| a.p2_v_rmse.total_cmp(&b.p2_v_rmse))
            .expect("at least one bound (checked)")
    });
    // The bounds not scored still count as done; the line names the choice either way.
    let skipped = (s.bounds.len() - rows.len()) * cases.len();
    let line = format!("{symbol} = {} m/s² chosen", chosen.bound_mps2);
    progress.advance(Stage::Evaluation, skipped as u64, &line);
    Ok(Selection {
        settings: s.clone(),
        on,
        runs: cases.iter().map(|c| c.id.to_owned()).collect(),
        variant,
        reference,
        rows,
        chosen_mps2: chosen.bound_mps2,
        kept_bound_mps2: cfg.bound_mps2(),
    })
}

/// One case's scores that do not depend on the bound: the LSTM's and the EDM fitted to the
/// speed limit's forecasts, and the drive of the EDM fitted to the advisory.
fn bound_free(
    route: &Route,
    model: &Lstmed,
    case: &TestCase<'_>,
) -> Result<(CaseForecasts, CaseDrives)> {
    let missing = |what| PipelineError::Missing {
        stage: Stage::Evaluation,
        run_id: case.id.to_owned(),
        what,
    };
    let lstm = forecasts::lstm(model, case)?;
    let limit = ModelId::EdmLimitFit;
    let p = limit
        .predictor(case.edm.get(&limit).copied())
        .ok_or_else(|| missing("the EDM fitted to the speed limit"))?;
    let edm = forecasts::physical(limit, p.as_ref(), route, case, &lstm.origins, lstm.horizon)?;
    let f = CaseForecasts {
        run_id: case.id.to_owned(),
        by_model: BTreeMap::from([(ModelId::LstmEd, lstm), (limit, edm)]),
    };
    let adv = ModelId::EdmAdvisoryFit;
    let params = case
        .edm
        .get(&adv)
        .ok_or_else(|| missing("the EDM fitted to the advisory"))?;
    let sim = protocol3::edm_drive(route, case.run, case.id, case.advisory, params)?;
    Ok((f, one_drive(route, case, adv, sim)))
}

/// `d` with `sim`, the drive of `id`, aligned and checked as [`protocol3::drives`] does.
fn one_drive(route: &Route, case: &TestCase<'_>, id: ModelId, sim: traces::Run) -> CaseDrives {
    let rules = DriveRules::default();
    let aligned = Drive::align(&sim, case.run_1hz, case.run.duration_s());
    CaseDrives {
        run_id: case.id.to_owned(),
        violations: BTreeMap::from([(id, drive_violations(&sim, route, &rules))]),
        by_model: BTreeMap::from([(id, (sim, aligned))]),
        recorded_violations: drive_violations(case.run, route, &rules),
    }
}

/// Adds the variant of `at` on the EDM fitted to the advisory to `f` and `d`: the joint fit
/// ([`joint::add`]) when `at` asks for it, else the hybrid's forecasts and its drive from the
/// recorded start, as [`super::evaluate`] makes them. Returns the variant's backbone (`None`
/// when the run has no advisory fit to start a joint fit from).
fn add_variant(
    route: &Route,
    model: &Lstmed,
    case: &TestCase<'_>,
    at: &hybrid::HybridConfig,
    f: &mut CaseForecasts,
    d: &mut CaseDrives,
) -> Result<Option<edm::EdmParams>> {
    if let Some(j) = at.joint() {
        let Some(run) = joint::add(route, model, case, at, j, f, d)? else {
            return Ok(None);
        };
        return Ok(Some(run.params.check()?));
    }
    let params = advisory_fit(case)?;
    add_forecasts(route, case, params, at, f)?;
    let opts = recorded_start_named(case.run, format!("{}-hybrid", case.id));
    let sim = hybrid::drive(model, route, case.advisory, params, &opts, at)?.run;
    let one = one_drive(route, case, ModelId::HybridAdvisoryFit, sim);
    d.violations.extend(one.violations);
    d.by_model.extend(one.by_model);
    Ok(Some(*params))
}

/// The EDM fitted to the advisory of `case` (`bound_free` needed it; an error, not a silent
/// skip, if that ever changes).
fn advisory_fit<'c>(case: &'c TestCase<'_>) -> Result<&'c edm::EdmParams> {
    case.edm
        .get(&ModelId::EdmAdvisoryFit)
        .ok_or_else(|| PipelineError::Missing {
            stage: Stage::Evaluation,
            run_id: case.id.to_owned(),
            what: "the EDM fitted to the advisory",
        })
}

/// Adds (or replaces) the forecasts of the variant of `at` on the backbone `params` to `f`,
/// as [`super::evaluate`] makes them.
fn add_forecasts(
    route: &Route,
    case: &TestCase<'_>,
    params: &edm::EdmParams,
    at: &hybrid::HybridConfig,
    f: &mut CaseForecasts,
) -> Result<()> {
    let lstm = f
        .by_model
        .get(&ModelId::LstmEd)
        .ok_or_else(|| PipelineError::Missing {
            stage: Stage::Evaluation,
            run_id: case.id.to_owned(),
            what: "the LSTM's forecasts",
        })?;
    let id = if at.joint().is_some() {
        ModelId::HybridJointFit
    } else {
        ModelId::HybridAdvisoryFit
    };
    let fc = forecasts::hybrid(params, route, case, lstm, at)?;
    f.by_model.insert(id, fc);
    Ok(())
}

/// `cfg` with its bound replaced by `bound` (the horizon bound, the residual's and the joint
/// fit's settings kept).
pub fn with_bound(cfg: &hybrid::HybridConfig, bound: f64) -> Result<hybrid::HybridConfig> {
    with_target(cfg, Target::Bound, bound)
}

/// `cfg` with the bound `target` names set to `bound`, every other setting kept.
pub fn with_target(
    cfg: &hybrid::HybridConfig,
    target: Target,
    bound: f64,
) -> Result<hybrid::HybridConfig> {
    let raw = match target {
        Target::Bound => hybrid::HybridConfigRaw {
            bound_mps2: bound,
            ..*cfg.raw()
        },
        Target::Horizon => hybrid::HybridConfigRaw {
            horizon_bound_mps2: Some(bound),
            ..*cfg.raw()
        },
    };
    raw.check().map_err(|e| PipelineError::Plan {
        field: "hybrid_select.bounds",
        value: bound.to_string(),
        reason: e.to_string(),
    })
}

/// `cfg` with the selection's choice applied.
pub fn apply(cfg: &hybrid::HybridConfig, sel: &Selection) -> Result<hybrid::HybridConfig> {
    with_target(cfg, sel.settings.target, sel.chosen_mps2)
}

/// The report's section on the selection (nothing without it).
pub fn report_section(s: &mut String, sel: Option<&Selection>) {
    let Some(sel) = sel else {
        return;
    };
    let r = &sel.reference;
    let symbol = sel.settings.target.symbol();
    let _ = writeln!(s, "## Hybrid: the bound chosen before the test\n");
    let on = match sel.on {
        SelectedOn::Validation => "validation runs, held out whole from the LSTM's training",
        SelectedOn::ValidationTail => {
            "training runs whose last part gave the validation windows (the forecasts are \
             scored there, on windows the LSTM has not trained on; the closed loop drives the \
             whole run)"
        }
        SelectedOn::Training => {
            "training runs (the split holds no validation runs; the LSTM has trained on these \
             windows, so its forecasts there are in sample)"
        }
    };
    let what = match sel.settings.target {
        Target::Bound => "the bound R of the residual".to_owned(),
        Target::Horizon => format!(
            "the bound R_h of the residual on a forecast's steps after its first (R = {} m/s², \
             the bound of every step of a drive and of a forecast's first, is kept, so the \
             closed-loop columns are the same in every row)",
            sel.kept_bound_mps2
        ),
    };
    let users = match sel.settings.target {
        Target::Bound => "every hybrid variant of protocols 2 and 3 then uses",
        Target::Horizon => {
            "the forecasts of the hybrids on the LSTM (the trained residuals have no horizon \
             bound) then use"
        }
    };
    let _ = writeln!(
        s,
        "The selection chooses {what}. The variant `{}` run at each candidate on {} {on}: {}. \
         Rule: the smallest candidate whose 5-s speed RMSE is at most {} × the EDM's fitted to \
         the speed limit ({:.3} m/s, so at most {:.3}); the LSTM's own is {:.3}. **Chosen: \
         {symbol} = {} m/s²**, which {users} on the test runs (docs/hybrid.md).\n",
        sel.variant,
        sel.runs.len(),
        sel.runs.join(", "),
        sel.settings.forecast_ratio,
        r.edm_p2_v_rmse,
        sel.settings.forecast_ratio * r.edm_p2_v_rmse,
        r.lstm_p2_v_rmse,
        sel.chosen_mps2,
        on = on,
    );
    let _ = writeln!(
        s,
        "| {symbol}, m/s² | 5-s speed RMSE, m/s | meets the rule | closed loop in time, m/s | in position, m/s | \\|Δ arrival\\|, s |"
    );
    let _ = writeln!(s, "|---:|---:|---|---:|---:|---:|");
    let _ = writeln!(
        s,
        "| EDM | {:.3} (fitted to the limit) | | {:.3} (fitted to the advisory) | {:.3} | {:.1} |",
        r.edm_p2_v_rmse, r.edm_p3_v_rmse, r.edm_p3_v_rmse_position, r.edm_p3_arrival_abs_s
    );
    for row in &sel.rows {
        let _ = writeln!(
            s,
            "| {} | {:.3} | {} | {:.3} | {:.3} | {:.1} |",
            row.bound_mps2,
            row.p2_v_rmse,
            if row.meets { "yes" } else { "no" },
            row.p3_v_rmse,
            row.p3_v_rmse_position,
            row.p3_arrival_abs_s
        );
    }
    let _ = writeln!(s);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field_of(raw: SelectRaw) -> &'static str {
        match raw.check() {
            Err(PipelineError::Plan { field, .. }) => field,
            other => panic!("{raw:?}: {other:?}"),
        }
    }

    #[test]
    fn the_defaults_pass_and_every_bad_field_is_named() {
        let ok = SelectRaw::default().check().expect("defaults");
        assert_eq!(ok.raw().bounds, DEFAULT_BOUNDS);
        let with = |bounds: Vec<f64>| SelectRaw {
            target: Target::Bound,
            bounds,
            ..SelectRaw::default()
        };
        for b in [
            vec![],
            vec![0.5, 3.5],
            vec![-0.1],
            vec![f64::NAN],
            vec![1.0, 0.5],
            vec![0.5, 0.5],
        ] {
            assert_eq!(field_of(with(b)), "hybrid_select.bounds");
        }
        for q in [0.0, -1.0, 10.5, f64::NAN, f64::INFINITY] {
            let raw = SelectRaw {
                forecast_ratio: q,
                ..SelectRaw::default()
            };
            assert_eq!(field_of(raw), "hybrid_select.forecast_ratio");
        }
        for n in [0, MAX_RUNS + 1] {
            let raw = SelectRaw {
                runs: n,
                ..SelectRaw::default()
            };
            assert_eq!(field_of(raw), "hybrid_select.runs");
        }
        // The edges are accepted.
        let edges = SelectRaw {
            target: Target::Bound,
            bounds: vec![0.0, hybrid::MAX_BOUND_MPS2],
            forecast_ratio: MAX_FORECAST_RATIO,
            runs: 1,
        };
        assert!(edges.check().is_ok());
    }

    #[test]
    fn missing_fields_take_the_defaults_and_unknown_ones_are_refused() {
        let raw: SelectRaw = serde_json::from_str(r#"{"bounds": [1.0]}"#).expect("parse");
        assert_eq!(raw.bounds, [1.0]);
        assert_eq!(raw.forecast_ratio, DEFAULT_FORECAST_RATIO);
        assert_eq!(raw.runs, DEFAULT_RUNS);
        assert_eq!(raw.target, Target::Bound);
        let raw: SelectRaw = serde_json::from_str(r#"{"target": "horizon"}"#).expect("parse");
        assert_eq!(
            (raw.target, raw.bounds),
            (Target::Horizon, DEFAULT_BOUNDS.to_vec())
        );
        assert!(serde_json::from_str::<SelectRaw>(r#"{"target": "later"}"#).is_err());
        let err = serde_json::from_str::<SelectRaw>(r#"{"bound": [1.0]}"#).expect_err("unknown");
        assert!(err.to_string().contains("bound"), "{err}");
    }

    #[test]
    fn with_bound_keeps_the_other_settings() {
        let cfg = hybrid::HybridConfigRaw {
            bound_mps2: 0.5,
            horizon_bound_mps2: None,
            residual: None,
            joint: Some(hybrid::JointFitRaw::default()),
        }
        .check()
        .expect("cfg");
        let at = with_bound(&cfg, 2.0).expect("2");
        assert_eq!(at.bound_mps2(), 2.0);
        assert_eq!(at.raw().joint, cfg.raw().joint);
        assert!(matches!(
            with_bound(&cfg, 4.0),
            Err(PipelineError::Plan {
                field: "hybrid_select.bounds",
                ..
            })
        ));
    }
}
