//! The stage's result types: the rows per advisory and per light, the held-out points, the
//! design chosen, the prediction check and the LSTM's closed loop, per vehicle and in all.

use serde::{Deserialize, Serialize};
use traces::Advisory;

use super::LossSplit;

/// One advisory for one vehicle: perfect following, the designers' prediction and the
/// held-out drives.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdviceRow {
    /// `limit`, `edm:NAME`, `eco` or `human-aware`.
    pub advisory: String,
    /// Perfect following, kWh/100 km.
    pub perfect_kwh_per_100km: f64,
    /// Perfect following, s.
    pub perfect_time_s: f64,
    /// The designers' mean (EDMs of the training participants), kWh/100 km.
    pub designers_kwh_per_100km: f64,
    /// The designers' mean time, s.
    pub designers_time_s: f64,
    /// Held-out drives' mean, kWh/100 km.
    pub held_out_kwh_per_100km: f64,
    /// Held-out drives' mean time, s.
    pub held_out_time_s: f64,
    /// Held-out stops per drive (coming to rest anywhere).
    pub stops: f64,
    /// Held-out stops before a light's line per drive.
    pub light_stops: f64,
    /// Held-out red-light crossings, all drives together.
    pub red_crossings: usize,
    /// Held-out drives that did not reach the end.
    pub unfinished: usize,
    /// Held-out RMS tracking error `v − v_ref`, mean over drives, m/s.
    pub err_rms_mps: f64,
    /// Held-out energy above perfect following, % of perfect following.
    pub gap_pct: f64,
    /// The designers' stops before a light's line per drive (their prediction of
    /// `light_stops`).
    pub designers_light_stops: f64,
}

/// How the designers and the held-out drivers pass one light under one advisory: does the
/// designers' prediction of the timing hold?
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LightRow {
    /// The advisory.
    pub advisory: String,
    /// Index of the light in the route's signals.
    pub signal: usize,
    /// Perfect following's crossing time, s.
    pub perfect_t_s: f64,
    /// The designers' mean crossing time, s.
    pub designers_t_s: f64,
    /// Their standard deviation, s.
    pub designers_sd_s: f64,
    /// Share of the designers' drives that stop at the light.
    pub designers_stop_share: f64,
    /// The held-out drives' mean crossing time, s.
    pub held_out_t_s: f64,
    /// Their standard deviation, s.
    pub held_out_sd_s: f64,
    /// Share of the held-out drives that stop at the light.
    pub held_out_stop_share: f64,
}

/// One held-out participant's mean over the seeds, for the scatter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeldOutPoint {
    /// The advisory.
    pub advisory: String,
    /// The participant (or the test run, for recorded data).
    pub driver_id: String,
    /// Mean energy, kWh/100 km.
    pub kwh_per_100km: f64,
    /// Mean travel time, s.
    pub time_s: f64,
}

/// The design chosen for one vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DesignSummary {
    /// Budget on the designers' mean time, s.
    pub budget_s: f64,
    /// Comfort acceleration chosen, m/s².
    pub accel_mps2: f64,
    /// Comfort deceleration chosen, m/s².
    pub decel_mps2: f64,
    /// Green-window margin chosen, s.
    pub green_margin_s: f64,
    /// Time price chosen, J/s.
    pub time_price_j_per_s: f64,
    /// Points of the design grid tried.
    pub candidates: usize,
    /// Of which admissible.
    pub admissible: usize,
    /// Predicted delays at the lights the chosen plan was planned with, s (0: from the grid).
    pub shift_s: Vec<f64>,
    /// Search round of the chosen point (0: the grid, `r`: the `r`-th timing round, one more
    /// than the timing rounds: the knot refinement).
    pub round: usize,
    /// The sections' speed scales of the knot refinement, when it was chosen.
    pub scales: Vec<f64>,
}

/// Every advisory for one vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleAdvice {
    /// The road-load preset.
    pub vehicle: String,
    /// Budget of the eco profile (perfect-following time of the paper advisory), s.
    pub eco_budget_s: f64,
    /// The human-aware design at the designers' mean time under the eco profile (row
    /// `human-aware`).
    pub design: DesignSummary,
    /// The human-aware design at the designers' mean time under the paper advisory (row
    /// `human-aware:paper`).
    pub design_paper: DesignSummary,
    /// One row per advisory: limit, the paper advisories, eco, human-aware.
    pub rows: Vec<AdviceRow>,
    /// Held-out energy the human-aware advisory recovers of the human loss under the eco
    /// profile: `(E_h(eco) − E_h(ha)) / (E_h(eco) − E_perfect(eco))`, %.
    pub recovered_pct: f64,
    /// Standard error of `recovered_pct` from the paired held-out drives (same participant
    /// and seed under both advisories), %.
    pub recovered_se_pct: f64,
    /// Per held-out participant and advisory.
    pub points: Vec<HeldOutPoint>,
    /// Per light, for the eco and the human-aware advisories.
    pub lights: Vec<LightRow>,
    /// Do the designers predict the held-out drivers' response? Over the advisories.
    pub prediction: PredictionCheck,
}

/// How well the designers' prediction tracks the held-out drives across the advisories
/// (Pearson correlations over the rows; 0 when undefined).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictionCheck {
    /// Of the energies (kWh/100 km), designers vs held-out.
    pub energy_corr: f64,
    /// Of perfect following's energy vs held-out (the baseline a model must beat).
    pub perfect_energy_corr: f64,
    /// Of the human loss (energy above perfect following), designers vs held-out.
    pub gap_corr: f64,
    /// Of the travel times, designers vs held-out.
    pub time_corr: f64,
    /// Mean absolute error of the designers' energy against the held-out one, kWh/100 km.
    pub energy_mae: f64,
    /// Mean absolute error of the designers' time against the held-out one, s.
    pub time_mae_s: f64,
}

/// The learned model's closed loop from rest on the advisories of the plan's vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LstmCheck {
    /// The advisory.
    pub advisory: String,
    /// Whether it reached the end of the route.
    pub finished: bool,
    /// Distance driven, m.
    pub distance_m: f64,
    /// Its time (to the end, or of the whole drive), s.
    pub time_s: f64,
    /// Its energy per distance, kWh/100 km.
    pub kwh_per_100km: f64,
    /// Red crossings.
    pub red_crossings: usize,
}

/// The stage's results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdviseResults {
    /// Held-out participants (or test runs, for recorded data).
    pub held_out: Vec<String>,
    /// Runs whose EDM fits design the advisory.
    pub designers: Vec<String>,
    /// Seeds per held-out participant.
    pub seeds: u64,
    /// By vehicle: the plan's first.
    pub vehicles: Vec<VehicleAdvice>,
    /// The learned model driving the plan's vehicle's advisories from rest (empty when the
    /// stage was run without it).
    pub lstm: Vec<LstmCheck>,
}

/// The stage's output: results and, for the figures, every vehicle's profiles.
#[derive(Debug, Clone)]
pub struct Advise {
    /// Every number.
    pub results: AdviseResults,
    /// By vehicle (results order): limit, the paper advisory, eco, human-aware.
    pub profiles: Vec<Vec<(String, Advisory)>>,
    /// The diagnostic loss split under eco and human-aware, per vehicle (empty unless
    /// [`StageOptions::loss_split`](super::StageOptions::loss_split)).
    pub loss_split: Vec<LossSplit>,
}
