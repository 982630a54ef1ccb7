//! What `Lstmed::load` refuses: one test per way a saved model's `config.json` or weights
//! header can disagree with this build or with itself, each asserting the error variant, the
//! file and the field the message names; and an untouched model that loads and predicts as
//! saved.

use crate::common;

use std::path::{Path, PathBuf};

use common::{
    edit_config, load_err, random_model, raw_windows, rewrite_weights_and_metadata, saved, tiny_raw,
};
use lstmed::io::{CONFIG_FILE, LOG_FILE, WEIGHTS_FILE};
use lstmed::{Lstmed, LstmedConfigRaw, LstmedError};
use serde_json::json;
use tempfile::TempDir;
use traces::learn::{AccelInput, INPUT_NAMES, MinMaxScaler};

/// A freshly saved tiny model in its own temporary directory.
fn fresh() -> TempDir {
    let d = tempfile::tempdir().unwrap();
    saved(d.path(), tiny_raw(), 5);
    d
}

/// Asserts that loading `dir` fails with `BadModelFile` for `field` of `file`, and that the
/// message names both; returns the reason.
fn assert_bad(dir: &Path, file: &str, field: &str) -> String {
    let e = load_err(dir);
    let msg = e.to_string();
    match e {
        LstmedError::BadModelFile {
            path,
            field: f,
            reason,
        } => {
            assert_eq!(f, field, "{msg}");
            assert_eq!(path, dir.join(file), "{msg}");
            assert!(msg.contains(&format!("`{field}`")), "{msg}");
            assert!(msg.contains(&dir.join(file).display().to_string()), "{msg}");
            reason
        }
        e => panic!("expected BadModelFile for {field}, got {e:?}"),
    }
}

fn cfg_path(d: &TempDir) -> PathBuf {
    d.path().join(CONFIG_FILE)
}

#[test]
fn an_untouched_saved_model_loads_and_predicts_identically() {
    for raw in [
        tiny_raw(),
        LstmedConfigRaw {
            n_e: 12,
            n_d: 7,
            layers: 2,
            decoder_known: true,
            ..tiny_raw()
        },
    ] {
        let d = tempfile::tempdir().unwrap();
        let m = saved(d.path(), raw, 11);
        let l = Lstmed::load(d.path()).unwrap();
        assert_eq!(l.config(), m.config());
        assert_eq!(l.scaler(), m.scaler());
        assert_eq!(l.spec(), m.spec());
        let (x, known) = raw_windows(m.config(), 3, 2);
        let bits = |v: Vec<f32>| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(l.predict_batch(&x, &known, 3).unwrap()),
            bits(m.predict_batch(&x, &known, 3).unwrap())
        );
        let h = m.config().history() * 6;
        let k = m.config().horizon() * 2;
        let known1 = if m.config().decoder_known() {
            &known[..k]
        } else {
            &[]
        };
        assert_eq!(
            l.predict(&x[..h], known1).unwrap(),
            m.predict(&x[..h], known1).unwrap()
        );
        // Saving the loaded model writes the same bytes: nothing was reinterpreted on the way.
        let again = tempfile::tempdir().unwrap();
        l.save(again.path(), &[]).unwrap();
        for f in [WEIGHTS_FILE, CONFIG_FILE, LOG_FILE] {
            assert_eq!(
                std::fs::read(d.path().join(f)).unwrap(),
                std::fs::read(again.path().join(f)).unwrap(),
                "{f}"
            );
        }
    }
}

#[test]
fn reordered_inputs_are_refused() {
    let d = fresh();
    edit_config(d.path(), |v| {
        v["inputs"].as_array_mut().unwrap().swap(2, 3);
    });
    let reason = assert_bad(d.path(), CONFIG_FILE, "inputs[2]");
    assert!(
        reason.contains("`v_ref_mps`") && reason.contains("`d_tl_m`"),
        "{reason}"
    );
}

#[test]
fn a_renamed_input_is_refused() {
    let d = fresh();
    edit_config(d.path(), |v| v["inputs"][5] = json!("tracking_error"));
    let reason = assert_bad(d.path(), CONFIG_FILE, "inputs[5]");
    assert!(reason.contains("`tracking_error`") && reason.contains("`err_mps`"));
}

#[test]
fn a_missing_input_is_refused() {
    let d = fresh();
    edit_config(d.path(), |v| {
        v["inputs"].as_array_mut().unwrap().pop();
    });
    let reason = assert_bad(d.path(), CONFIG_FILE, "inputs");
    assert!(reason.starts_with("5 names"), "{reason}");
}

#[test]
fn reordered_outputs_are_refused() {
    let d = fresh();
    edit_config(d.path(), |v| v["outputs"] = json!(["err_mps", "v_mps"]));
    assert_bad(d.path(), CONFIG_FILE, "outputs[0]");
}

#[test]
fn a_renamed_output_is_refused() {
    let d = fresh();
    edit_config(d.path(), |v| v["outputs"][1] = json!("a_mps2"));
    assert_bad(d.path(), CONFIG_FILE, "outputs[1]");
}

#[test]
fn another_model_kind_is_refused() {
    let d = fresh();
    edit_config(d.path(), |v| v["model"] = json!("gru"));
    let reason = assert_bad(d.path(), CONFIG_FILE, "model");
    assert_eq!(reason, r#""gru", this build reads "lstmed""#);
}

#[test]
fn a_reversed_scaler_range_is_refused() {
    let d = fresh();
    // The fixture's speed range is [0, 20]: stored reversed, it would scale every speed the
    // wrong way round.
    edit_config(d.path(), |v| {
        v["scaler"]["min"][0] = json!(20.0);
        v["scaler"]["max"][0] = json!(0.0);
    });
    let reason = assert_bad(d.path(), CONFIG_FILE, "scaler.min[0]");
    assert_eq!(reason, "v_mps: min 20 is above max 0 (reversed range)");
}

#[test]
fn a_null_scaler_bound_is_refused() {
    let d = fresh();
    // serde_json writes NaN and infinities as null.
    edit_config(d.path(), |v| {
        v["scaler"]["max"][3] = serde_json::Value::Null
    });
    let reason = assert_bad(d.path(), CONFIG_FILE, "scaler.max[3]");
    assert_eq!(reason, "v_ref_mps: null is not a finite number");
}

#[test]
fn a_scaler_with_too_few_features_is_refused() {
    let d = fresh();
    edit_config(d.path(), |v| {
        v["scaler"]["min"].as_array_mut().unwrap().pop();
    });
    let reason = assert_bad(d.path(), CONFIG_FILE, "scaler.min");
    assert!(
        reason.starts_with("5 values, the window reads 6 features"),
        "{reason}"
    );
}

#[test]
fn a_scaler_with_too_many_features_is_refused() {
    let d = fresh();
    edit_config(d.path(), |v| {
        v["scaler"]["max"].as_array_mut().unwrap().push(json!(1.0));
    });
    let reason = assert_bad(d.path(), CONFIG_FILE, "scaler.max");
    assert!(
        reason.starts_with("7 values, the window reads 6 features"),
        "{reason}"
    );
}

#[test]
fn another_config_format_version_is_refused() {
    let d = fresh();
    edit_config(d.path(), |v| v["format_version"] = json!(2));
    let e = load_err(d.path());
    let msg = e.to_string();
    match e {
        LstmedError::FormatVersion {
            path,
            field,
            found,
            supported,
        } => {
            assert_eq!(
                (path, field, found, supported),
                (cfg_path(&d), "format_version", 2, 1)
            );
        }
        e => panic!("{e:?}"),
    }
    assert!(msg.contains("`format_version`"), "{msg}");
}

#[test]
fn another_weights_header_format_version_is_refused() {
    let d = fresh();
    rewrite_weights_and_metadata(
        d.path(),
        |m| {
            m.insert("lstmed_format_version".into(), "2".into());
        },
        |_| {},
    );
    let e = load_err(d.path());
    let msg = e.to_string();
    match e {
        LstmedError::FormatVersion {
            path,
            field,
            found,
            supported,
        } => assert_eq!(
            (path, field, found, supported),
            (
                d.path().join(WEIGHTS_FILE),
                "__metadata__.lstmed_format_version",
                2,
                1
            )
        ),
        e => panic!("{e:?}"),
    }
    assert!(
        msg.contains("`__metadata__.lstmed_format_version`"),
        "{msg}"
    );
}

#[test]
fn a_weights_header_without_format_version_is_refused() {
    let d = fresh();
    // As `safetensors.torch.save_file` would write it: `format` only.
    rewrite_weights_and_metadata(
        d.path(),
        |m| {
            m.remove("lstmed_format_version");
        },
        |_| {},
    );
    let reason = assert_bad(d.path(), WEIGHTS_FILE, "__metadata__.lstmed_format_version");
    assert!(reason.starts_with("missing"), "{reason}");
}

#[test]
fn a_weights_header_without_any_metadata_is_refused() {
    let d = fresh();
    rewrite_weights_and_metadata(d.path(), |m| m.clear(), |_| {});
    assert_bad(d.path(), WEIGHTS_FILE, "__metadata__.lstmed_format_version");
}

#[test]
fn a_weights_header_format_version_that_is_not_a_number_is_refused() {
    let d = fresh();
    rewrite_weights_and_metadata(
        d.path(),
        |m| {
            m.insert("lstmed_format_version".into(), "one".into());
        },
        |_| {},
    );
    let reason = assert_bad(d.path(), WEIGHTS_FILE, "__metadata__.lstmed_format_version");
    assert!(
        reason.starts_with(r#""one" is not a version number"#),
        "{reason}"
    );
}

#[test]
fn every_missing_config_field_the_model_depends_on_is_refused() {
    // Defaults would silently stand in for the values the weights and scaler were made with.
    for field in [
        "n_e",
        "n_d",
        "layers",
        "history",
        "horizon",
        "decoder_known",
        "sample_step_s",
    ] {
        let d = fresh();
        edit_config(d.path(), |v| {
            v["config"].as_object_mut().unwrap().remove(field).unwrap();
        });
        let reason = assert_bad(d.path(), CONFIG_FILE, &format!("config.{field}"));
        assert!(reason.starts_with("missing"), "{field}: {reason}");
    }
}

#[test]
fn a_missing_training_only_config_field_takes_its_default() {
    // Training hyperparameters do not change what the model computes: loading still works.
    let d = fresh();
    edit_config(d.path(), |v| {
        v["config"].as_object_mut().unwrap().remove("lr").unwrap();
    });
    let l = Lstmed::load(d.path()).unwrap();
    assert_eq!(l.config().raw().lr, LstmedConfigRaw::default().lr);
}

#[test]
fn an_out_of_range_config_field_is_refused_with_the_file() {
    let d = fresh();
    edit_config(d.path(), |v| v["config"]["sample_step_s"] = json!(-1.0));
    let reason = assert_bad(d.path(), CONFIG_FILE, "config.sample_step_s");
    assert_eq!(reason, "-1 must be finite and > 0");
}

#[test]
fn a_window_history_other_than_the_configuration_is_refused() {
    let d = fresh();
    edit_config(d.path(), |v| v["window"]["history"] = json!(12));
    let reason = assert_bad(d.path(), CONFIG_FILE, "window.history");
    assert_eq!(reason, "12, the configuration's is 10");
}

#[test]
fn a_window_horizon_other_than_the_configuration_is_refused() {
    let d = fresh();
    edit_config(d.path(), |v| v["window"]["horizon"] = json!(4));
    let reason = assert_bad(d.path(), CONFIG_FILE, "window.horizon");
    assert_eq!(reason, "4, the configuration's is 3");
}

#[test]
fn a_zero_window_stride_is_refused() {
    let d = fresh();
    edit_config(d.path(), |v| v["window"]["stride"] = json!(0));
    assert_bad(d.path(), CONFIG_FILE, "window.stride");
}

#[test]
fn a_non_positive_distance_cap_is_refused() {
    let d = fresh();
    edit_config(d.path(), |v| v["window"]["d_tl_cap_m"] = json!(0.0));
    let reason = assert_bad(d.path(), CONFIG_FILE, "window.d_tl_cap_m");
    assert_eq!(reason, "0 must be finite and > 0");
}

#[test]
fn a_distance_cap_below_the_scalers_distance_range_is_refused() {
    let d = fresh();
    // The fixture scaler's distance range ends at 500 m; a 100 m cap would read every light
    // beyond 100 m, and "no light", as 0.2 of the trained range.
    edit_config(d.path(), |v| v["window"]["d_tl_cap_m"] = json!(100.0));
    let reason = assert_bad(d.path(), CONFIG_FILE, "window.d_tl_cap_m");
    assert!(reason.starts_with("100 m is below the scaler's d_tl_m max 500 m"));
}

#[test]
fn a_model_file_without_window_accel_loads_as_recorded() {
    // Model files written before the acceleration choice existed have no `window.accel`; all
    // of them were trained on the recorded channel.
    let d = tempfile::tempdir().unwrap();
    let m = saved(d.path(), tiny_raw(), 5);
    assert_eq!(
        std::fs::read_to_string(cfg_path(&d))
            .unwrap()
            .matches("\"accel\": \"recorded\"")
            .count(),
        1
    );
    edit_config(d.path(), |v| {
        let w = v["window"].as_object_mut().unwrap();
        assert!(w.remove("accel").is_some());
        let mut keys: Vec<&String> = w.keys().collect();
        keys.sort();
        assert_eq!(keys, ["d_tl_cap_m", "history", "horizon", "stride"]);
    });
    let l = Lstmed::load(d.path()).unwrap();
    assert_eq!(l.spec().accel, AccelInput::Recorded);
    assert_eq!(l.spec(), m.spec());
    let (x, known) = raw_windows(m.config(), 2, 4);
    assert_eq!(
        l.predict_batch(&x, &known, 2).unwrap(),
        m.predict_batch(&x, &known, 2).unwrap()
    );
    // Saving it again records the choice explicitly.
    let again = tempfile::tempdir().unwrap();
    l.save(again.path(), &[]).unwrap();
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cfg_path(&again)).unwrap()).unwrap();
    assert_eq!(v["window"]["accel"], json!("recorded"));
}

#[test]
fn a_window_accel_of_each_kind_is_read_back() {
    for (name, want) in [
        ("recorded", AccelInput::Recorded),
        ("backward_difference", AccelInput::BackwardDifference),
    ] {
        let d = fresh();
        edit_config(d.path(), |v| v["window"]["accel"] = json!(name));
        assert_eq!(Lstmed::load(d.path()).unwrap().spec().accel, want);
    }
}

#[test]
fn an_unknown_window_accel_is_refused() {
    for bad in [
        json!("forward_difference"),
        json!("Recorded"),
        json!(1),
        json!(null),
    ] {
        let d = fresh();
        edit_config(d.path(), |v| v["window"]["accel"] = bad.clone());
        let reason = assert_bad(d.path(), CONFIG_FILE, "window.accel");
        assert!(
            reason.starts_with(&format!("{bad}, "))
                && reason.contains("[\"recorded\", \"backward_difference\"]"),
            "{reason}"
        );
    }
}

#[test]
fn an_unknown_window_field_is_a_json_error() {
    // A misspelt `accel` must not load silently as the recorded acceleration.
    let d = fresh();
    edit_config(d.path(), |v| {
        let w = v["window"].as_object_mut().unwrap();
        w.remove("accel");
        w.insert("acel".into(), json!("backward_difference"));
    });
    match load_err(d.path()) {
        LstmedError::Json { path, source } => {
            assert_eq!(path, cfg_path(&d));
            assert!(
                source.to_string().contains("unknown field `acel`"),
                "{source}"
            );
        }
        e => panic!("expected Json, got {e:?}"),
    }
}

#[test]
fn a_flipped_decoder_known_is_a_shape_error_naming_the_tensor() {
    let d = fresh();
    edit_config(d.path(), |v| v["config"]["decoder_known"] = json!(true));
    let e = load_err(d.path());
    let msg = e.to_string();
    match e {
        LstmedError::TensorShape {
            path,
            name,
            expected,
            found,
        } => {
            assert_eq!(path, d.path().join(WEIGHTS_FILE));
            assert_eq!(name, "decoder.weight_ih_l0");
            assert_eq!((expected, found), (vec![32, 4], vec![32, 2]));
        }
        e => panic!("{e:?}"),
    }
    assert!(msg.contains("`decoder.weight_ih_l0`"), "{msg}");
}

#[test]
fn more_layers_than_the_weights_is_a_missing_tensor() {
    let d = fresh();
    edit_config(d.path(), |v| v["config"]["layers"] = json!(2));
    match load_err(d.path()) {
        LstmedError::MissingTensor { path, name } => {
            assert_eq!(path, d.path().join(WEIGHTS_FILE));
            assert_eq!(name, "encoder.weight_ih_l1");
        }
        e => panic!("{e:?}"),
    }
}

#[test]
fn other_decoder_units_without_a_bridge_is_a_missing_bridge() {
    let d = fresh();
    // n_e = 8, n_d = 6 needs a bridge the file does not have; tensors are read in slot order
    // (encoder, bridge, decoder, head) and the encoder fits, so the bridge is missed first.
    edit_config(d.path(), |v| v["config"]["n_d"] = json!(6));
    match load_err(d.path()) {
        LstmedError::MissingTensor { name, .. } => assert_eq!(name, "bridge_h.0.weight"),
        e => panic!("{e:?}"),
    }
}

#[test]
fn new_refuses_a_reversed_scaler() {
    let cfg = tiny_raw().check().unwrap();
    let m = random_model(&cfg, 1);
    let mut min = m.scaler().min.clone();
    let mut max = m.scaler().max.clone();
    std::mem::swap(&mut min[2], &mut max[2]);
    let scaler = MinMaxScaler { min, max };
    match Lstmed::new(cfg, *m.spec(), scaler, m.weights().clone()) {
        Err(LstmedError::Data(reason)) => {
            assert_eq!(
                reason,
                format!("scaler range of {}: min 500 > max 0", INPUT_NAMES[2])
            )
        }
        other => panic!("{other:?}"),
    }
}
