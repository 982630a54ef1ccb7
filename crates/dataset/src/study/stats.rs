//! Realism statistics of a set of runs, to compare generated and real drives the same way.
//!
//! Everything is computed on the runs resampled to 1 Hz (the rate of public GPS traces such as
//! NREL's TSDC), with the acceleration taken as the central difference of that speed, as it
//! would be from GPS.
//!
//! **Cruise** samples are those where the driver is simply following a steady advisory:
//! - speed and advisory are both at least `min_speed_mps` (5 m/s);
//! - the advisory changes by at most `steady_ref_mps2` (0.1 m/s per s) at every step within
//!   `steady_window_s` (±5 s);
//! - no sample within `stop_clearance_s` (±20 s) is slower than `min_speed_mps` (away from
//!   stops and standstills);
//! - contiguous stretches shorter than `min_segment_s` (20 s) are dropped.
//!
//! **Sign changes** of the acceleration are counted with hysteresis inside each cruise stretch:
//! the sign is only taken to be positive above `+dead_band_mps2` and negative below
//! `−dead_band_mps2` (0.05 m/s²), so sensor-level wiggle around zero does not count.

use std::fmt;

use traces::Run;

use crate::DatasetError;

/// Thresholds defining cruise stretches and sign changes. Raw form: [`CruiseRulesRaw::check`]
/// gives the [`CruiseRules`] that [`realism_with`] accepts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CruiseRulesRaw {
    /// Resampling step, s (1 Hz: 1.0).
    pub step_s: f64,
    /// Least speed and advisory of a cruise sample, m/s.
    pub min_speed_mps: f64,
    /// Largest advisory change per second around a cruise sample, m/s².
    pub steady_ref_mps2: f64,
    /// Half-width of the window in which the advisory must be steady, s.
    pub steady_window_s: f64,
    /// Half-width of the window that must contain no slow sample, s.
    pub stop_clearance_s: f64,
    /// Shortest cruise stretch kept, s.
    pub min_segment_s: f64,
    /// Dead band of the sign-change count, m/s².
    pub dead_band_mps2: f64,
}

impl Default for CruiseRulesRaw {
    fn default() -> Self {
        Self {
            step_s: 1.0,
            min_speed_mps: 5.0,
            steady_ref_mps2: 0.1,
            steady_window_s: 5.0,
            stop_clearance_s: 20.0,
            min_segment_s: 20.0,
            dead_band_mps2: 0.05,
        }
    }
}

impl CruiseRulesRaw {
    /// Checks the thresholds: every one finite and ≥ 0, the step > 0.
    pub fn check(&self) -> Result<CruiseRules, DatasetError> {
        let fields = [
            ("step_s", self.step_s, self.step_s > 0.0),
            (
                "min_speed_mps",
                self.min_speed_mps,
                self.min_speed_mps >= 0.0,
            ),
            (
                "steady_ref_mps2",
                self.steady_ref_mps2,
                self.steady_ref_mps2 >= 0.0,
            ),
            (
                "steady_window_s",
                self.steady_window_s,
                self.steady_window_s >= 0.0,
            ),
            (
                "stop_clearance_s",
                self.stop_clearance_s,
                self.stop_clearance_s >= 0.0,
            ),
            (
                "min_segment_s",
                self.min_segment_s,
                self.min_segment_s >= 0.0,
            ),
            (
                "dead_band_mps2",
                self.dead_band_mps2,
                self.dead_band_mps2 >= 0.0,
            ),
        ];
        for (name, value, ok) in fields {
            if !(value.is_finite() && ok) {
                return Err(DatasetError::Config {
                    field: format!("cruise.{name}"),
                    value,
                    reason: "must be finite and ≥ 0 (the step > 0)",
                });
            }
        }
        Ok(CruiseRules { raw: *self })
    }
}

/// Checked cruise thresholds (the default is the checked default raw form).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CruiseRules {
    raw: CruiseRulesRaw,
}

impl CruiseRules {
    /// The thresholds.
    pub fn raw(&self) -> &CruiseRulesRaw {
        &self.raw
    }
}

/// Realism figures of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRealism {
    /// Run id.
    pub run_id: String,
    /// Driver id.
    pub driver_id: String,
    /// Duration, s.
    pub duration_s: f64,
    /// Mean speed (distance over duration), m/s.
    pub mean_speed_mps: f64,
    /// Time spent in cruise stretches, s.
    pub cruise_s: f64,
    /// Standard deviation of the acceleration on cruise, m/s² (`None`: no cruise).
    pub accel_std_mps2: Option<f64>,
    /// Acceleration sign changes per minute of cruise (`None`: no cruise).
    pub sign_changes_per_min: Option<f64>,
    /// RMSE of `v − v_ref` over the whole run, m/s.
    pub tracking_rmse_mps: f64,
    /// RMSE of `v − v_ref` on cruise, m/s (`None`: no cruise).
    pub cruise_rmse_mps: Option<f64>,
}

/// Mean, least and greatest of a per-run figure over the runs that have it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    /// Mean.
    pub mean: f64,
    /// Least.
    pub min: f64,
    /// Greatest.
    pub max: f64,
    /// Number of runs with a value.
    pub n: usize,
}

impl Spread {
    fn of(values: impl Iterator<Item = f64>) -> Option<Self> {
        let (mut s, mut lo, mut hi, mut n) = (0.0, f64::INFINITY, f64::NEG_INFINITY, 0usize);
        for v in values {
            s += v;
            lo = lo.min(v);
            hi = hi.max(v);
            n += 1;
        }
        (n > 0).then(|| Self {
            mean: s / n as f64,
            min: lo,
            max: hi,
            n,
        })
    }
}

/// Figures of the whole cohort.
#[derive(Debug, Clone, PartialEq)]
pub struct CohortRealism {
    /// Number of runs.
    pub n_runs: usize,
    /// Total cruise time, s.
    pub cruise_s: f64,
    /// Acceleration standard deviation pooled over every cruise sample, m/s².
    pub accel_std_mps2: Option<f64>,
    /// Sign changes per minute pooled over all cruise time.
    pub sign_changes_per_min: Option<f64>,
    /// Per-run acceleration standard deviation.
    pub accel_std: Option<Spread>,
    /// Per-run sign changes per minute.
    pub sign_changes: Option<Spread>,
    /// Per-run tracking RMSE over the whole run, m/s.
    pub tracking_rmse: Option<Spread>,
    /// Per-run tracking RMSE on cruise, m/s.
    pub cruise_rmse: Option<Spread>,
    /// Per-run mean speed, m/s.
    pub mean_speed: Option<Spread>,
    /// Per-run duration, s.
    pub duration: Option<Spread>,
}

/// Per-run and cohort realism figures; `Display` prints a table.
#[derive(Debug, Clone, PartialEq)]
pub struct RealismStats {
    /// The thresholds used.
    pub rules: CruiseRules,
    /// One entry per run, in input order.
    pub runs: Vec<RunRealism>,
    /// The cohort.
    pub cohort: CohortRealism,
}

/// Realism figures with the default cruise definition.
pub fn realism(runs: &[Run]) -> RealismStats {
    compute(runs, CruiseRules::default())
}

/// Realism figures with a custom cruise definition.
pub fn realism_with(runs: &[Run], rules: &CruiseRules) -> RealismStats {
    compute(runs, *rules)
}

/// Per-run intermediate: figures plus the raw sums needed for pooling.
#[derive(Debug)]
struct RunPart {
    fig: RunRealism,
    accel: Vec<f64>,
    changes: usize,
}

/// Realism figures gathered run by run (a trace file read as it goes): each run is reduced to
/// its figures and its cruise accelerations when pushed, so memory is those, not the runs.
/// [`RealismBuilder::finish`] gives exactly what [`realism_with`] gives on the same runs.
#[derive(Debug)]
pub struct RealismBuilder {
    rules: CruiseRules,
    parts: Vec<RunPart>,
}

impl RealismBuilder {
    /// An empty cohort with these cruise rules.
    pub fn new(rules: &CruiseRules) -> Self {
        Self {
            rules: *rules,
            parts: Vec::new(),
        }
    }

    /// Adds a run.
    pub fn push(&mut self, run: &Run) {
        self.parts.push(one_run(run, self.rules.raw()));
    }

    /// The figures of the runs pushed, in push order.
    pub fn finish(self) -> RealismStats {
        pooled(self.parts, self.rules)
    }
}

fn compute(runs: &[Run], rules: CruiseRules) -> RealismStats {
    let parts: Vec<RunPart> = runs.iter().map(|r| one_run(r, rules.raw())).collect();
    pooled(parts, rules)
}

fn pooled(parts: Vec<RunPart>, rules: CruiseRules) -> RealismStats {
    let all_accel: Vec<f64> = parts.iter().flat_map(|p| p.accel.iter().copied()).collect();
    let cruise_s: f64 = parts.iter().map(|p| p.fig.cruise_s).sum();
    let changes: usize = parts.iter().map(|p| p.changes).sum();
    let figs: Vec<RunRealism> = parts.into_iter().map(|p| p.fig).collect();
    let cohort = CohortRealism {
        n_runs: figs.len(),
        cruise_s,
        accel_std_mps2: std_dev(&all_accel),
        sign_changes_per_min: (cruise_s > 0.0).then(|| changes as f64 / (cruise_s / 60.0)),
        accel_std: Spread::of(figs.iter().filter_map(|f| f.accel_std_mps2)),
        sign_changes: Spread::of(figs.iter().filter_map(|f| f.sign_changes_per_min)),
        tracking_rmse: Spread::of(figs.iter().map(|f| f.tracking_rmse_mps)),
        cruise_rmse: Spread::of(figs.iter().filter_map(|f| f.cruise_rmse_mps)),
        mean_speed: Spread::of(figs.iter().map(|f| f.mean_speed_mps)),
        duration: Spread::of(figs.iter().map(|f| f.duration_s)),
    };
    RealismStats {
        rules,
        runs: figs,
        cohort,
    }
}

fn std_dev(a: &[f64]) -> Option<f64> {
    if a.len() < 2 {
        return None;
    }
    let m = a.iter().sum::<f64>() / a.len() as f64;
    Some((a.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / a.len() as f64).sqrt())
}

/// Speed and advisory of `run` at `t0 + k·step`, linearly interpolated.
fn resample(run: &Run, step: f64) -> (Vec<f64>, Vec<f64>) {
    let c = run.channels();
    let n = run.len();
    let t0 = c.t_s[0];
    let m = ((run.duration_s() / step) + 1e-9).floor() as usize + 1;
    let (mut v, mut r) = (Vec::with_capacity(m), Vec::with_capacity(m));
    let mut j = 0;
    for k in 0..m {
        let t = t0 + k as f64 * step;
        while j + 2 < n && c.t_s[j + 1] <= t {
            j += 1;
        }
        let w = ((t - c.t_s[j]) / (c.t_s[j + 1] - c.t_s[j])).clamp(0.0, 1.0);
        v.push(c.v_mps[j] + w * (c.v_mps[j + 1] - c.v_mps[j]));
        r.push(c.v_ref_mps[j] + w * (c.v_ref_mps[j + 1] - c.v_ref_mps[j]));
    }
    (v, r)
}

fn one_run(run: &Run, rules: &CruiseRulesRaw) -> RunPart {
    let step = rules.step_s;
    let (v, r) = resample(run, step);
    let m = v.len();
    let accel: Vec<f64> = (0..m)
        .map(|k| match (k, m) {
            (_, 1) => 0.0,
            (0, _) => (v[1] - v[0]) / step,
            (k, m) if k == m - 1 => (v[k] - v[k - 1]) / step,
            (k, _) => (v[k + 1] - v[k - 1]) / (2.0 * step),
        })
        .collect();
    let steady_w = (rules.steady_window_s / step).round() as usize;
    let clear_w = (rules.stop_clearance_s / step).round() as usize;
    // Steps whose advisory change is too fast, and slow samples, as prefix counts so that each
    // window test is O(1).
    let mut fast = vec![0usize; m + 1];
    let mut slow = vec![0usize; m + 1];
    for k in 0..m {
        let jump = k + 1 < m && (r[k + 1] - r[k]).abs() > rules.steady_ref_mps2 * step;
        fast[k + 1] = fast[k] + usize::from(jump);
        slow[k + 1] = slow[k] + usize::from(v[k] < rules.min_speed_mps);
    }
    let count = |p: &[usize], lo: usize, hi: usize| p[hi.min(m)] - p[lo];
    let cruise: Vec<bool> = (0..m)
        .map(|k| {
            v[k] >= rules.min_speed_mps
                && r[k] >= rules.min_speed_mps
                && count(&fast, k.saturating_sub(steady_w), k + steady_w) == 0
                && count(&slow, k.saturating_sub(clear_w), k + clear_w + 1) == 0
        })
        .collect();
    let min_len = (rules.min_segment_s / step).ceil() as usize;
    let (mut acc_c, mut err2, mut changes, mut cruise_n) = (Vec::new(), 0.0, 0usize, 0usize);
    let mut k = 0;
    while k < m {
        if !cruise[k] {
            k += 1;
            continue;
        }
        let mut e = k;
        while e < m && cruise[e] {
            e += 1;
        }
        if e - k >= min_len.max(1) {
            let mut sign = 0i8;
            for i in k..e {
                acc_c.push(accel[i]);
                err2 += (v[i] - r[i]).powi(2);
                let s = if accel[i] > rules.dead_band_mps2 {
                    1
                } else if accel[i] < -rules.dead_band_mps2 {
                    -1
                } else {
                    0
                };
                if s != 0 {
                    if sign != 0 && s != sign {
                        changes += 1;
                    }
                    sign = s;
                }
            }
            cruise_n += e - k;
        }
        k = e;
    }
    let cruise_s = cruise_n as f64 * step;
    let rmse = (v.iter().zip(&r).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / m as f64).sqrt();
    let duration_s = run.duration_s();
    RunPart {
        fig: RunRealism {
            run_id: run.run_id().to_owned(),
            driver_id: run.driver_id().to_owned(),
            duration_s,
            mean_speed_mps: run.distance_m() / duration_s,
            cruise_s,
            accel_std_mps2: std_dev(&acc_c),
            sign_changes_per_min: (cruise_n > 0).then(|| changes as f64 / (cruise_s / 60.0)),
            tracking_rmse_mps: rmse,
            cruise_rmse_mps: (cruise_n > 0).then(|| (err2 / cruise_n as f64).sqrt()),
        },
        accel: acc_c,
        changes,
    }
}

fn opt(v: Option<f64>, prec: usize) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.prec$}"))
}

impl fmt::Display for RealismStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:<12} {:<8} {:>8} {:>7} {:>8} {:>9} {:>9} {:>9} {:>9}",
            "run", "driver", "dur s", "v m/s", "cruise s", "a std", "sgn/min", "rmse", "rmse cr"
        )?;
        for r in &self.runs {
            writeln!(
                f,
                "{:<12} {:<8} {:>8.1} {:>7.2} {:>8.0} {:>9} {:>9} {:>9.2} {:>9}",
                r.run_id,
                r.driver_id,
                r.duration_s,
                r.mean_speed_mps,
                r.cruise_s,
                opt(r.accel_std_mps2, 3),
                opt(r.sign_changes_per_min, 2),
                r.tracking_rmse_mps,
                opt(r.cruise_rmse_mps, 2),
            )?;
        }
        let c = &self.cohort;
        writeln!(f)?;
        writeln!(
            f,
            "cohort: {} runs, {:.0} s of cruise ({} Hz resampling)",
            c.n_runs,
            c.cruise_s,
            1.0 / self.rules.raw().step_s
        )?;
        writeln!(
            f,
            "  pooled cruise acceleration std   {:>7} m/s²   (target ≈ 0.2)",
            opt(c.accel_std_mps2, 3)
        )?;
        writeln!(
            f,
            "  pooled sign changes per minute   {:>7}        (target ≈ 2–3, dead band ±{} m/s²)",
            opt(c.sign_changes_per_min, 2),
            self.rules.raw().dead_band_mps2
        )?;
        let row = |f: &mut fmt::Formatter<'_>, name: &str, s: &Option<Spread>, unit: &str| match s {
            Some(s) => writeln!(
                f,
                "  {name:<32} mean {:>7.3}  min {:>7.3}  max {:>7.3} {unit}",
                s.mean, s.min, s.max
            ),
            None => writeln!(f, "  {name:<32} -"),
        };
        row(f, "per-run acceleration std", &c.accel_std, "m/s²")?;
        row(f, "per-run sign changes per minute", &c.sign_changes, "")?;
        row(
            f,
            "tracking RMSE (whole run)",
            &c.tracking_rmse,
            "m/s (target 1–3)",
        )?;
        row(f, "tracking RMSE (cruise)", &c.cruise_rmse, "m/s")?;
        row(f, "mean speed", &c.mean_speed, "m/s")?;
        row(f, "duration", &c.duration, "s")
    }
}
