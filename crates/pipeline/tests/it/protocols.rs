//! The protocol evaluators on a two-run toy whose RMSEs are computed by hand, and the
//! like-for-like condition they enforce.

use std::collections::BTreeMap;

use pipeline::ModelId;
use pipeline::eval::protocol3::RunClosedLoop;
use pipeline::eval::{
    CaseDrives, CaseForecasts, Drive, Origin, Paired, RunForecasts, protocol1, protocol2, protocol3,
};
use traces::sanity::DriveViolations;
use traces::{Channels, Phase, Run, RunRulesRaw};

const TOL: f64 = 1e-12;

fn close(a: f64, b: f64) {
    assert!((a - b).abs() <= TOL, "{a} vs {b}");
}

fn forecasts(
    run_id: &str,
    origins: &[usize],
    v: (&[f64], &[f64]),
    e: (&[f64], &[f64]),
) -> RunForecasts {
    RunForecasts {
        run_id: run_id.to_owned(),
        horizon: 2,
        origins: origins
            .iter()
            .map(|&i| Origin {
                index: i,
                t_s: i as f64,
            })
            .collect(),
        v: Paired {
            pred: v.0.to_vec(),
            actual: v.1.to_vec(),
        },
        err: Paired {
            pred: e.0.to_vec(),
            actual: e.1.to_vec(),
        },
    }
}

/// Run A: two forecasts of two steps, run B: one. The LSTM's speed errors are
/// A: [0, 1, 2, 3], B: [1, −1]; constant speed's A: [1, −1, 1, −1], B: [0, 2].
fn toy() -> Vec<CaseForecasts> {
    let a_actual = [10.0, 10.0, 10.0, 10.0];
    let b_actual = [5.0, 5.0];
    let case = |run: &str, lstm: RunForecasts, cs: RunForecasts| CaseForecasts {
        run_id: run.to_owned(),
        by_model: BTreeMap::from([(ModelId::LstmEd, lstm), (ModelId::ConstantSpeed, cs)]),
    };
    vec![
        case(
            "A",
            forecasts(
                "A",
                &[3, 4],
                (&[10.0, 11.0, 12.0, 13.0], &a_actual),
                (&[0.0, 0.0, 0.0, 0.0], &[0.5, 0.5, 0.5, 0.5]),
            ),
            forecasts(
                "A",
                &[3, 4],
                (&[11.0, 9.0, 11.0, 9.0], &a_actual),
                (&[1.0, 1.0, 1.0, 1.0], &[0.0, 0.0, 0.0, 0.0]),
            ),
        ),
        case(
            "B",
            forecasts(
                "B",
                &[7],
                (&[6.0, 4.0], &b_actual),
                (&[2.0, 0.0], &[0.0, 0.0]),
            ),
            forecasts(
                "B",
                &[7],
                (&[5.0, 7.0], &b_actual),
                (&[0.0, 0.0], &[0.0, 0.0]),
            ),
        ),
    ]
}

#[test]
fn protocol2_rmse_by_hand() {
    let p2 = protocol2::score(&toy(), 2).expect("scores");
    // Per run.
    let a = &p2.per_run[0];
    assert_eq!(a.run_id, "A");
    close(a.models[&ModelId::LstmEd].v_rmse, (14.0f64 / 4.0).sqrt());
    close(a.models[&ModelId::LstmEd].err_rmse, 0.5);
    close(a.models[&ModelId::ConstantSpeed].v_rmse, 1.0);
    close(a.models[&ModelId::ConstantSpeed].err_rmse, 1.0);
    let b = &p2.per_run[1];
    close(b.models[&ModelId::LstmEd].v_rmse, 1.0);
    close(b.models[&ModelId::LstmEd].err_rmse, 2.0f64.sqrt());
    close(b.models[&ModelId::ConstantSpeed].v_rmse, 2.0f64.sqrt());
    // Pooled over the six points: LSTM squared speed errors 0+1+4+9+1+1 = 16.
    let l = &p2.pooled[&ModelId::LstmEd];
    close(l.v_rmse, (16.0f64 / 6.0).sqrt());
    assert_eq!(l.n, 6);
    // Bias: (0+1+2+3+1−1)/6 = 1.
    close(l.v_bias, 1.0);
    // Per step: step 1 errors 0, 2, 1 → √(5/3); step 2 errors 1, 3, −1 → √(11/3).
    close(l.v_rmse_per_step[0], (5.0f64 / 3.0).sqrt());
    close(l.v_rmse_per_step[1], (11.0f64 / 3.0).sqrt());
    // Error pooled: 0.25·4 + 4 + 0 = 5 over 6.
    close(l.err_rmse, (5.0f64 / 6.0).sqrt());
    let c = &p2.pooled[&ModelId::ConstantSpeed];
    close(c.v_rmse, (8.0f64 / 6.0).sqrt());
}

#[test]
fn protocol2_refuses_models_forecasting_other_origins() {
    let mut cases = toy();
    let f = cases[1]
        .by_model
        .get_mut(&ModelId::ConstantSpeed)
        .expect("model");
    f.origins[0].index = 8;
    let err = protocol2::score(&cases, 2).expect_err("unlike origins");
    assert!(err.to_string().contains("run B"), "{err}");
    let err = protocol2::score(&toy(), 3).expect_err("wrong horizon");
    assert!(err.to_string().contains("not 3"), "{err}");
}

/// A toy run at step `dt` s with speeds `v` against a 10 m/s advisory (positions by the
/// trapezoid rule).
fn run_at(id: &str, dt: f64, v: &[f64]) -> Run {
    let n = v.len();
    let mut x = vec![0.0; n];
    for i in 1..n {
        x[i] = x[i - 1] + 0.5 * (v[i - 1] + v[i]) * dt;
    }
    let ch = Channels {
        t_s: (0..n).map(|i| dt * i as f64).collect(),
        x_m: x,
        v_mps: v.to_vec(),
        a_mps2: vec![0.0; n],
        v_ref_mps: vec![10.0; n],
        v_limit_mps: vec![20.0; n],
        d_tl_m: vec![None; n],
        tl_phase: vec![Phase::None; n],
        err_mps: v.iter().map(|v| v - 10.0).collect(),
    };
    Run::new(
        id,
        "d",
        ch,
        &RunRulesRaw {
            min_duration_s: 1.0,
            ..RunRulesRaw::default()
        }
        .check()
        .unwrap(),
    )
    .expect("valid toy run")
}

fn run(id: &str, v: &[f64]) -> Run {
    run_at(id, 1.0, v)
}

#[test]
fn drives_align_on_the_recorded_times_the_model_covers() {
    // The model drives 4 s at 0.5 s steps; the recording lasts 6 s at 1 s.
    let v: Vec<f64> = (0..9).map(|i| 10.0 + f64::from(i)).collect();
    let model = run_at("m", 0.5, &v);
    let rec = run("r", &[10.0; 7]);
    let d = Drive::align(&model, &rec, 6.0);
    assert_eq!(d.t_s, [0.0, 1.0, 2.0, 3.0, 4.0]);
    // At t = k s the model's sample index is 2k: speed 10 + 2k.
    assert_eq!(d.v, [10.0, 12.0, 14.0, 16.0, 18.0]);
    assert_eq!(d.err, [0.0, 2.0, 4.0, 6.0, 8.0]);
    assert_eq!(d.v_rec, [10.0; 5]);
    close(d.duration_s, 4.0);
    // In position: the model reaches 56 m, so the recorded samples at 0, 10, …, 50 m count.
    // At 10 m it is between 5.25 m (11 m/s) and 11 m (12 m/s); at 50 m between 47.25 m
    // (17 m/s) and 56 m (18 m/s).
    assert_eq!(d.v_pos.len(), 6);
    assert_eq!(d.v_rec_pos, [10.0; 6]);
    close(d.v_pos[0], 10.0);
    close(d.v_pos[1], 11.0 + 4.75 / 5.75);
    close(d.v_pos[5], 17.0 + 2.75 / 8.75);
}

/// A drive against an advisory of 10 m/s at its own position and 9 m/s recorded at the
/// same time.
fn drive(v: &[f64], v_rec: &[f64], duration: f64, recorded: f64) -> Drive {
    Drive {
        t_s: (0..v.len()).map(|i| i as f64).collect(),
        v: v.to_vec(),
        err: v.iter().map(|v| v - 10.0).collect(),
        err_time: v.iter().map(|v| v - 9.0).collect(),
        v_rec: v_rec.to_vec(),
        err_rec: v_rec.iter().map(|v| v - 10.0).collect(),
        a: vec![0.0; v.len()],
        a_rec: vec![0.0; v.len()],
        // In position the toy model is 1 m/s faster than in time.
        v_pos: v.iter().map(|v| v + 1.0).collect(),
        v_rec_pos: v_rec.to_vec(),
        duration_s: duration,
        recorded_duration_s: recorded,
    }
}

/// The advisory-fitted EDM of the toy: 1 m/s slower than the limit-fitted one throughout.
fn adv_fit(d: &Drive) -> Drive {
    let v: Vec<f64> = d.v.iter().map(|v| v - 1.0).collect();
    drive(&v, &d.v_rec, d.duration_s, d.recorded_duration_s)
}

fn toy_drives() -> Vec<CaseDrives> {
    let dummy = run("x", &[10.0; 3]);
    let case = |id: &str, edm: Drive, lstm: Drive| CaseDrives {
        run_id: id.to_owned(),
        by_model: BTreeMap::from([
            (ModelId::EdmLimitFit, (dummy.clone(), edm.clone())),
            (ModelId::EdmAdvisoryFit, (dummy.clone(), adv_fit(&edm))),
            (ModelId::LstmEd, (dummy.clone(), lstm)),
        ]),
        // The LSTM clamps once on each run; the recorded drive of B crosses a red.
        violations: BTreeMap::from([(
            ModelId::LstmEd,
            DriveViolations {
                clamped_steps: 1,
                ..DriveViolations::default()
            },
        )]),
        recorded_violations: DriveViolations {
            red_crossings: usize::from(id == "B"),
            ..DriveViolations::default()
        },
    };
    vec![
        // A: EDM speed errors [0, 2], arrives 10 s late; LSTM errors [1, 1], 4 s early.
        case(
            "A",
            drive(&[10.0, 12.0], &[10.0, 10.0], 110.0, 100.0),
            drive(&[11.0, 11.0], &[10.0, 10.0], 96.0, 100.0),
        ),
        // B: EDM errors [−2, 0], on time; LSTM [2, 2], 2 s late.
        case(
            "B",
            drive(&[8.0, 10.0], &[10.0, 10.0], 50.0, 50.0),
            drive(&[12.0, 12.0], &[10.0, 10.0], 52.0, 50.0),
        ),
    ]
}

#[test]
fn protocol3_rmse_and_arrival_by_hand() {
    let p3 = protocol3::score(&toy_drives()).expect("scores");
    let RunClosedLoop { run_id, models } = &p3.per_run[0];
    assert_eq!(run_id, "A");
    close(models[&ModelId::EdmLimitFit].v_rmse, 2.0f64.sqrt());
    close(models[&ModelId::EdmLimitFit].arrival_delta_s, 10.0);
    close(models[&ModelId::LstmEd].arrival_delta_s, -4.0);
    let e = &p3.pooled[&ModelId::EdmLimitFit];
    // Squared errors 0, 4, 4, 0 over 4.
    close(e.v_rmse, 2.0f64.sqrt());
    // Against the recorded error (v_rec − 10): the model's v − 9 is off by (v − v_rec) + 1,
    // i.e. 1, 3, −1, 1: squares 12 over 4.
    close(e.err_time_rmse, 3.0f64.sqrt());
    close(e.arrival_abs_s, 5.0);
    let l = &p3.pooled[&ModelId::LstmEd];
    close(l.v_rmse, (10.0f64 / 4.0).sqrt());
    close(l.arrival_abs_s, 3.0);
    // Distribution of the LSTM's speeds {11, 11, 12, 12} against the data's {10 ×4}: W1 = 1.5.
    close(l.distributions.v_w1, 1.5);
    close(l.distributions.v_ks, 1.0);
    close(l.distributions.err_mean, 1.5);
    close(l.distributions.err_std, 0.5);
    // In position every speed is 1 m/s higher: the EDM's errors 1, 3, −1, 1 → √3.
    close(e.v_rmse_position, 3.0f64.sqrt());
    assert_eq!(l.violations.clamped_steps, 2);
    assert_eq!(l.violations.total(), 2);
    assert_eq!(e.violations.total(), 0);
    assert_eq!(p3.recorded_violations.red_crossings, 1);
    assert_eq!(models[&ModelId::LstmEd].violations.clamped_steps, 1);
}

#[test]
fn protocol1_is_protocol2s_lstm_beside_protocol3s_edm() {
    let p2 = protocol2::score(&toy(), 2).expect("p2");
    let p3 = protocol3::score(&toy_drives()).expect("p3");
    let p1 = protocol1::table(&p2, &p3).expect("p1");
    assert_eq!(p1.runs.len(), 2);
    close(p1.runs[0].lstm_v, (14.0f64 / 4.0).sqrt());
    close(p1.runs[0].edm_v, 2.0f64.sqrt());
    // Run A, errors against the recorded advisory: 1, 3 → √5; at its own position: 0, 2 → √2.
    close(p1.runs[0].edm_err, 5.0f64.sqrt());
    close(p1.runs[0].edm_err_at_position, 2.0f64.sqrt());
    // Run B at its own position: −2, 0 → √2.
    close(p1.runs[1].edm_err_at_position, 2.0f64.sqrt());
    // The advisory-fitted EDM on A: speed errors −1, 1 → 1; time errors 0, 2 → √2.
    close(p1.runs[0].advisory_fit_v, 1.0);
    close(p1.runs[0].advisory_fit_err, 2.0f64.sqrt());
    close(p1.pooled.lstm_v, (16.0f64 / 6.0).sqrt());
    close(p1.pooled.edm_v, 2.0f64.sqrt());
    close(p1.pooled.edm_err, 3.0f64.sqrt());
    // A run protocol 3 did not drive is an error naming it.
    let mut p3 = p3;
    p3.per_run.retain(|r| r.run_id != "B");
    let err = protocol1::table(&p2, &p3).expect_err("missing run");
    assert!(err.to_string().contains("run B"), "{err}");
}
