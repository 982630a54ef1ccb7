//! The tables built from the drives: an advisory's row and held-out points, its per-light
//! rows, the design summary and the prediction check over the rows.

use advisory::HumanAware;
use advisory::human::{DriveScore, passages, score, statistic};
use energy::RoadLoad;
use traces::{Route, Run};

use super::{AdviceRow, DesignSummary, HeldOutPoint, LightRow, PredictionCheck, per_km};

/// Pearson correlation of `a` and `b`; 0 when either is constant or they are shorter than 2.
fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    if n < 2 {
        return 0.0;
    }
    let (ma, mb) = (
        a[..n].iter().sum::<f64>() / n as f64,
        b[..n].iter().sum::<f64>() / n as f64,
    );
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (da, db) = (a[i] - ma, b[i] - mb);
        sab += da * db;
        saa += da * da;
        sbb += db * db;
    }
    if saa <= 0.0 || sbb <= 0.0 {
        0.0
    } else {
        sab / (saa * sbb).sqrt()
    }
}

/// The prediction check over `rows`.
pub(super) fn prediction_check(rows: &[AdviceRow]) -> PredictionCheck {
    let col = |f: &dyn Fn(&AdviceRow) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    let d = col(&|r| r.designers_kwh_per_100km);
    let h = col(&|r| r.held_out_kwh_per_100km);
    let p = col(&|r| r.perfect_kwh_per_100km);
    let dg = col(&|r| r.designers_kwh_per_100km - r.perfect_kwh_per_100km);
    let hg = col(&|r| r.held_out_kwh_per_100km - r.perfect_kwh_per_100km);
    let dt = col(&|r| r.designers_time_s);
    let ht = col(&|r| r.held_out_time_s);
    let mae = |a: &[f64], b: &[f64]| {
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f64>() / a.len().max(1) as f64
    };
    PredictionCheck {
        energy_corr: pearson(&d, &h),
        perfect_energy_corr: pearson(&p, &h),
        gap_corr: pearson(&dg, &hg),
        time_corr: pearson(&dt, &ht),
        energy_mae: mae(&d, &h),
        time_mae_s: mae(&dt, &ht),
    }
}

pub(super) fn summary(ha: &HumanAware, budget_s: f64) -> DesignSummary {
    DesignSummary {
        budget_s,
        accel_mps2: ha.params.accel_mps2(),
        decel_mps2: ha.params.decel_mps2(),
        green_margin_s: ha.params.green_margin_s(),
        time_price_j_per_s: ha.plan.time_price_j_per_s.unwrap_or(0.0),
        candidates: ha.candidates.len(),
        admissible: ha.candidates.iter().filter(|c| c.admissible).count(),
        shift_s: ha.shift_s.clone(),
        scales: ha.scales.clone(),
        round: ha
            .candidates
            .iter()
            .filter(|c| c.admissible)
            .min_by(|a, b| a.energy_j.total_cmp(&b.energy_j))
            .map_or(0, |c| c.round),
    }
}

/// One advisory's row for one vehicle, and its held-out points (mean over each driver's seeds).
pub(super) fn row(
    name: &str,
    runs: &(Run, Vec<Run>, Vec<Run>),
    route: &Route,
    rl: &RoadLoad,
    ids: &[String],
    points: &mut Vec<HeldOutPoint>,
) -> AdviceRow {
    let (p, d, h) = runs;
    let p = score(p, route, rl);
    let d: Vec<DriveScore> = d.iter().map(|r| score(r, route, rl)).collect();
    let h: Vec<DriveScore> = h.iter().map(|r| score(r, route, rl)).collect();
    let mean = |v: &[DriveScore], f: &dyn Fn(&DriveScore) -> f64| {
        statistic(&v.iter().map(f).collect::<Vec<_>>(), None)
    };
    let held_kwh = mean(&h, &per_km);
    let perfect_kwh = per_km(&p);
    let mut seen: Vec<&str> = ids.iter().map(String::as_str).collect();
    seen.dedup();
    for id in seen {
        let mine: Vec<DriveScore> = ids
            .iter()
            .zip(&h)
            .filter(|(i, _)| *i == id)
            .map(|(_, s)| *s)
            .collect();
        points.push(HeldOutPoint {
            advisory: name.to_owned(),
            driver_id: id.to_owned(),
            kwh_per_100km: mean(&mine, &per_km),
            time_s: mean(&mine, &|s| s.time_s),
        });
    }
    AdviceRow {
        advisory: name.to_owned(),
        perfect_kwh_per_100km: perfect_kwh,
        perfect_time_s: p.time_s,
        designers_kwh_per_100km: mean(&d, &per_km),
        designers_time_s: mean(&d, &|s| s.time_s),
        held_out_kwh_per_100km: held_kwh,
        held_out_time_s: mean(&h, &|s| s.time_s),
        stops: mean(&h, &|s| s.stops as f64),
        light_stops: mean(&h, &|s| s.light_stops as f64),
        red_crossings: h.iter().map(|s| s.red_crossings).sum(),
        unfinished: h.iter().filter(|s| !s.finished).count(),
        err_rms_mps: mean(&h, &|s| s.err_rms_mps),
        gap_pct: if perfect_kwh > 0.0 {
            100.0 * (held_kwh - perfect_kwh) / perfect_kwh
        } else {
            0.0
        },
        designers_light_stops: mean(&d, &|s| s.light_stops as f64),
    }
}

/// Mean and standard deviation (population) of `v`; zeros if empty.
pub(super) fn mean_sd(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0);
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64;
    (m, var.sqrt())
}

/// One advisory's per-light rows: perfect following, the designers and the held-out drives.
pub(super) fn light_rows(
    name: &str,
    runs: &(Run, Vec<Run>, Vec<Run>),
    route: &Route,
) -> Vec<LightRow> {
    let (p, d, h) = runs;
    let pp = passages(p, route);
    let dp: Vec<_> = d.iter().map(|r| passages(r, route)).collect();
    let hp: Vec<_> = h.iter().map(|r| passages(r, route)).collect();
    let stats = |ps: &[Vec<advisory::human::Passage>], i: usize| {
        let t: Vec<f64> = ps.iter().filter_map(|p| p[i].t_s).collect();
        let stops = ps.iter().filter(|p| p[i].stopped).count();
        let (m, sd) = mean_sd(&t);
        (m, sd, stops as f64 / ps.len().max(1) as f64)
    };
    (0..route.signals().len())
        .map(|i| {
            let (dm, dsd, ds) = stats(&dp, i);
            let (hm, hsd, hs) = stats(&hp, i);
            LightRow {
                advisory: name.to_owned(),
                signal: i,
                perfect_t_s: pp[i].t_s.unwrap_or(f64::NAN),
                designers_t_s: dm,
                designers_sd_s: dsd,
                designers_stop_share: ds,
                held_out_t_s: hm,
                held_out_sd_s: hsd,
                held_out_stop_share: hs,
            }
        })
        .collect()
}
