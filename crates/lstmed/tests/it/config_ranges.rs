//! Issue 13: every field of `LstmedConfigRaw::check` has a range, each bound tested on both
//! sides, and a model whose `config.json` holds a value out of range (the `sample_step_s = 1e-6`
//! that aborted `predict`) is refused on load, before anything is allocated.

use crate::common;

use common::{edit_config, load_err, saved, tiny_raw};
use lstmed::{LrSchedule, LstmedConfigRaw, LstmedError, TeacherForcing};
use serde_json::json;

/// Asserts `raw` is refused as `Config` naming `field`; returns the reason.
fn refused(raw: &LstmedConfigRaw, field: &str) -> String {
    match raw.check() {
        Err(LstmedError::Config { field: f, reason }) => {
            assert_eq!(f, field, "{reason}");
            reason
        }
        other => panic!("{field}: expected Config, got {other:?}"),
    }
}

fn accepted(raw: &LstmedConfigRaw) {
    if let Err(e) = raw.check() {
        panic!("{e}");
    }
}

/// For a count field set by `set`: `lo` and `hi` accepted, `lo - 1` (when there is one) and
/// `hi + 1` refused.
fn count_field(field: &str, lo: usize, hi: usize, set: impl Fn(&mut LstmedConfigRaw, usize)) {
    // Small sizes elsewhere, so that no bound of one field trips the memory estimate.
    let base = LstmedConfigRaw {
        n_e: 4,
        n_d: 4,
        history: 4,
        horizon: 2,
        batch: 4,
        ..LstmedConfigRaw::default()
    };
    for (v, ok) in [(lo, true), (hi, true), (hi + 1, false)]
        .into_iter()
        .chain(lo.checked_sub(1).map(|v| (v, false)))
    {
        let mut raw = base.clone();
        set(&mut raw, v);
        if ok {
            accepted(&raw);
        } else {
            refused(&raw, field);
        }
    }
}

/// For a real field: each of `good` accepted, each of `bad` (NaN and infinities always among
/// them) refused.
fn real_field(field: &str, good: &[f64], bad: &[f64], set: impl Fn(&mut LstmedConfigRaw, f64)) {
    for &v in good {
        let mut raw = LstmedConfigRaw::default();
        set(&mut raw, v);
        accepted(&raw);
    }
    for &v in bad
        .iter()
        .chain(&[f64::NAN, f64::INFINITY, f64::NEG_INFINITY])
    {
        let mut raw = LstmedConfigRaw::default();
        set(&mut raw, v);
        refused(&raw, field);
    }
}

#[test]
fn n_e_is_1_to_1024() {
    count_field("n_e", 1, 1024, |r, v| r.n_e = v);
}

#[test]
fn n_d_is_1_to_1024() {
    count_field("n_d", 1, 1024, |r, v| r.n_d = v);
}

#[test]
fn layers_is_1_to_4() {
    count_field("layers", 1, 4, |r, v| r.layers = v);
}

#[test]
fn history_is_1_to_600() {
    count_field("history", 1, 600, |r, v| r.history = v);
}

#[test]
fn horizon_is_1_to_120() {
    count_field("horizon", 1, 120, |r, v| r.horizon = v);
}

#[test]
fn epochs_is_1_to_100000() {
    count_field("epochs", 1, 100_000, |r, v| r.epochs = v);
}

#[test]
fn batch_is_1_to_65536() {
    count_field("batch", 1, 65_536, |r, v| r.batch = v);
}

#[test]
fn patience_is_0_to_100000() {
    count_field("patience", 0, 100_000, |r, v| r.patience = v);
}

#[test]
fn threads_is_1_to_256() {
    count_field("threads", 1, 256, |r, v| r.threads = v);
}

#[test]
fn lr_schedule_every_is_1_to_100000() {
    count_field("lr_schedule.every", 1, 100_000, |r, v| {
        r.lr_schedule = LrSchedule::Step {
            every: v,
            gamma: 0.5,
        };
    });
}

#[test]
fn dropout_is_in_0_1_open() {
    real_field("dropout", &[0.0, 0.5, 0.999], &[-1e-9, 1.0], |r, v| {
        r.dropout = v;
    });
}

#[test]
fn input_noise_is_in_0_1() {
    real_field("input_noise", &[0.0, 1.0], &[-1e-9, 1.0 + 1e-9], |r, v| {
        r.input_noise = v;
    });
}

#[test]
fn lr_is_in_0_1_open_below() {
    real_field("lr", &[1e-12, 1.0], &[0.0, -1.0, 1.5], |r, v| {
        r.lr = v;
        r.lr_schedule = LrSchedule::Constant;
    });
}

#[test]
fn weight_decay_is_in_0_1() {
    real_field("weight_decay", &[0.0, 1.0], &[-1e-9, 2.0], |r, v| {
        r.weight_decay = v;
    });
}

#[test]
fn min_lr_is_in_0_lr() {
    real_field(
        "lr_schedule.min_lr",
        &[0.0, 1e-3],
        &[-1e-9, 2e-3],
        |r, v| {
            r.lr_schedule = LrSchedule::Cosine { min_lr: v };
        },
    );
}

#[test]
fn gamma_is_in_0_1_open_below() {
    real_field("lr_schedule.gamma", &[1e-9, 1.0], &[0.0, 1.5], |r, v| {
        r.lr_schedule = LrSchedule::Step { every: 1, gamma: v };
    });
}

#[test]
fn clip_norm_is_finite_and_positive() {
    real_field("clip_norm", &[1e-9, 1e6], &[0.0, -1.0], |r, v| {
        r.clip_norm = Some(v);
    });
    accepted(&LstmedConfigRaw {
        clip_norm: None,
        ..LstmedConfigRaw::default()
    });
}

#[test]
fn val_fraction_is_in_0_half() {
    real_field("val_fraction", &[0.0, 0.5], &[-1e-9, 0.51], |r, v| {
        r.val_fraction = v;
    });
}

#[test]
fn teacher_forcing_is_in_0_1() {
    real_field(
        "teacher_forcing.initial",
        &[0.0, 1.0],
        &[-0.1, 1.1],
        |r, v| {
            r.teacher_forcing = TeacherForcing {
                initial: v,
                decay: 0.9,
            };
        },
    );
    real_field(
        "teacher_forcing.decay",
        &[0.0, 1.0],
        &[-0.1, 1.1],
        |r, v| {
            r.teacher_forcing = TeacherForcing {
                initial: 0.5,
                decay: v,
            };
        },
    );
}

#[test]
fn sample_step_s_is_in_10_ms_to_10_s() {
    real_field(
        "sample_step_s",
        &[
            LstmedConfigRaw::MIN_SAMPLE_STEP_S,
            0.1,
            1.0,
            LstmedConfigRaw::MAX_SAMPLE_STEP_S,
        ],
        &[0.0, -1.0, 1e-6, 0.0099, 10.01, 1e9],
        |r, v| r.sample_step_s = v,
    );
    let reason = refused(
        &LstmedConfigRaw {
            sample_step_s: 1e-6,
            ..LstmedConfigRaw::default()
        },
        "sample_step_s",
    );
    assert_eq!(reason, "0.000001 is outside [0.01, 10]");
}

#[test]
fn sizes_that_would_exhaust_memory_are_refused_with_the_estimate() {
    // Every field in its own range, together ≈ 3.8 TB of activations.
    let raw = LstmedConfigRaw {
        n_e: 1024,
        n_d: 1024,
        layers: 4,
        history: 600,
        horizon: 120,
        batch: 65_536,
        ..LstmedConfigRaw::default()
    };
    assert!(raw.training_bytes() > 1e12);
    let reason = refused(&raw, "batch");
    assert!(reason.contains("GiB of activations"), "{reason}");
    assert!(reason.contains("at most 4.00 GiB fit"), "{reason}");
    // The largest batch named in the message fits; one more does not.
    let most: usize = reason
        .split('(')
        .next_back()
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{reason}"));
    assert!(most >= 1, "{reason}");
    accepted(&LstmedConfigRaw {
        batch: most,
        ..raw.clone()
    });
    refused(
        &LstmedConfigRaw {
            batch: most + 1,
            ..raw
        },
        "batch",
    );
    // The paper's sizes are far below the cap.
    assert!(LstmedConfigRaw::default().training_bytes() < 16e6);
}

#[test]
fn a_saved_model_with_a_microsecond_step_is_refused_on_load() {
    let d = tempfile::tempdir().unwrap();
    saved(d.path(), tiny_raw(), 5);
    edit_config(d.path(), |v| v["config"]["sample_step_s"] = json!(1e-6));
    match load_err(d.path()) {
        LstmedError::BadModelFile { field, reason, .. } => {
            assert_eq!(field, "config.sample_step_s");
            assert!(reason.contains("outside [0.01, 10]"), "{reason}");
        }
        e => panic!("{e:?}"),
    }
}

#[test]
fn a_saved_model_too_big_to_train_is_refused_on_load() {
    let d = tempfile::tempdir().unwrap();
    saved(d.path(), tiny_raw(), 5);
    edit_config(d.path(), |v| v["config"]["batch"] = json!(65_536 * 1024));
    match load_err(d.path()) {
        LstmedError::BadModelFile { field, .. } => assert_eq!(field, "config.batch"),
        e => panic!("{e:?}"),
    }
}
