//! The model outside training: configuration checks, the plain-Rust path against the candle
//! graph, raw-unit scaling, and model directories (round trip and every kind of bad file).

use crate::common;

use std::path::Path;

use common::{edit_config, load_err, random_model, raw_windows, rewrite_weights, saved, tiny_raw};
use lstmed::io::{CONFIG_FILE, LOG_FILE, WEIGHTS_FILE};
use lstmed::{Lstmed, LstmedConfigRaw, LstmedError};
use proptest::prelude::*;
use safetensors::tensor::Dtype;

fn variants() -> Vec<LstmedConfigRaw> {
    let base = tiny_raw();
    vec![
        base.clone(),
        LstmedConfigRaw {
            decoder_known: true,
            ..base.clone()
        },
        LstmedConfigRaw {
            n_e: 12,
            n_d: 7,
            ..base.clone()
        },
        LstmedConfigRaw {
            layers: 2,
            decoder_known: true,
            n_e: 9,
            n_d: 6,
            ..base.clone()
        },
        LstmedConfigRaw {
            n_e: 32,
            n_d: 32,
            layers: 3,
            ..base
        },
    ]
}

#[test]
fn default_config_is_valid_and_round_trips_through_json() {
    let raw = LstmedConfigRaw::default();
    let cfg = raw.check().unwrap();
    assert_eq!(
        (cfg.n_e(), cfg.n_d(), cfg.history(), cfg.horizon()),
        (64, 64, 30, 5)
    );
    assert!((cfg.raw().dropout - 0.2).abs() < 1e-12);
    let back: LstmedConfigRaw =
        serde_json::from_str(&serde_json::to_string(&raw).unwrap()).unwrap();
    assert_eq!(back, raw);
    // Missing fields take the defaults; unknown ones are rejected.
    let partial: LstmedConfigRaw = serde_json::from_str(r#"{"n_e": 16}"#).unwrap();
    assert_eq!(partial.n_e, 16);
    assert_eq!(partial.n_d, 64);
    assert!(serde_json::from_str::<LstmedConfigRaw>(r#"{"n_x": 16}"#).is_err());
}

#[test]
fn bad_config_fields_are_named() {
    let base = LstmedConfigRaw::default();
    let cases: Vec<(&str, LstmedConfigRaw)> = vec![
        (
            "n_e",
            LstmedConfigRaw {
                n_e: 0,
                ..base.clone()
            },
        ),
        (
            "layers",
            LstmedConfigRaw {
                layers: 5,
                ..base.clone()
            },
        ),
        (
            "dropout",
            LstmedConfigRaw {
                dropout: 1.0,
                ..base.clone()
            },
        ),
        (
            "input_noise",
            LstmedConfigRaw {
                input_noise: -0.01,
                ..base.clone()
            },
        ),
        (
            "input_noise",
            LstmedConfigRaw {
                input_noise: f64::NAN,
                ..base.clone()
            },
        ),
        (
            "lr",
            LstmedConfigRaw {
                lr: f64::NAN,
                ..base.clone()
            },
        ),
        (
            "clip_norm",
            LstmedConfigRaw {
                clip_norm: Some(-1.0),
                ..base.clone()
            },
        ),
        (
            "val_fraction",
            LstmedConfigRaw {
                val_fraction: 0.9,
                ..base.clone()
            },
        ),
        (
            "threads",
            LstmedConfigRaw {
                threads: 0,
                ..base.clone()
            },
        ),
        (
            "lr_schedule.min_lr",
            LstmedConfigRaw {
                lr_schedule: lstmed::LrSchedule::Cosine { min_lr: 1.0 },
                ..base.clone()
            },
        ),
        (
            "teacher_forcing.initial",
            LstmedConfigRaw {
                teacher_forcing: lstmed::TeacherForcing {
                    initial: 1.5,
                    decay: 0.9,
                },
                ..base
            },
        ),
    ];
    for (field, raw) in cases {
        match raw.check() {
            Err(LstmedError::Config { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: expected a config error, got {other:?}"),
        }
    }
}

#[test]
fn lr_schedules_follow_their_formulas() {
    use lstmed::LrSchedule;
    let c = LrSchedule::Cosine { min_lr: 1e-4 };
    assert!((c.rate(1e-2, 0, 11) - 1e-2).abs() < 1e-15);
    assert!((c.rate(1e-2, 10, 11) - 1e-4).abs() < 1e-15);
    assert!((c.rate(1e-2, 5, 11) - (1e-4 + 0.5 * (1e-2 - 1e-4))).abs() < 1e-15);
    let s = LrSchedule::Step {
        every: 3,
        gamma: 0.5,
    };
    assert!((s.rate(1.0, 2, 10) - 1.0).abs() < 1e-15);
    assert!((s.rate(1.0, 7, 10) - 0.25).abs() < 1e-15);
}

#[test]
fn plain_rust_path_matches_candle_path() {
    for (i, raw) in variants().into_iter().enumerate() {
        let cfg = raw.check().unwrap();
        let model = random_model(&cfg, 10 + i as u64);
        let (x, known) = raw_windows(&cfg, 9, i as u64);
        let a = model.predict_batch(&x, &known, 9).unwrap();
        let b: Vec<f32> = (0..9)
            .flat_map(|w| {
                let xw = &x[w * cfg.history() * 6..(w + 1) * cfg.history() * 6];
                let kw = &known[w * cfg.horizon() * 2..(w + 1) * cfg.horizon() * 2];
                model.predict(xw, kw).unwrap().into_iter().flatten()
            })
            .collect();
        assert_eq!(a.len(), 9 * cfg.horizon() * 2);
        for (u, v) in a.iter().zip(&b) {
            // Raw units (m/s, up to ~20): 1e-5 relative to the output range.
            assert!(
                (u - v).abs() <= 2e-4,
                "variant {i}: candle {u} vs plain {v}"
            );
        }
        // Same comparison in scaled units, tighter.
        let xs: Vec<f32> = x
            .iter()
            .enumerate()
            .map(|(j, &v)| model.scaler().scale(j % 6, f64::from(v)) as f32)
            .collect();
        let ks: Vec<f32> = known
            .iter()
            .enumerate()
            .map(|(j, &v)| {
                model
                    .scaler()
                    .scale(traces::learn::KNOWN_FEATURES[j % 2], f64::from(v))
                    as f32
            })
            .collect();
        let sa = model.predict_scaled_batch(&xs, &ks, 9).unwrap();
        let sb = model.predict_scaled_batch_plain(&xs, &ks, 9).unwrap();
        for (u, v) in sa.iter().zip(&sb) {
            assert!(
                (u - v).abs() <= 1e-5,
                "variant {i}: scaled candle {u} vs plain {v}"
            );
        }
    }
}

#[test]
fn raw_predictions_are_scaled_predictions_unscaled() {
    let cfg = LstmedConfigRaw {
        decoder_known: true,
        ..tiny_raw()
    }
    .check()
    .unwrap();
    let model = random_model(&cfg, 3);
    let (x, known) = raw_windows(&cfg, 1, 4);
    let raw = model.predict(&x, &known).unwrap();
    let s = model.scaler();
    let xs: Vec<f32> = x
        .iter()
        .enumerate()
        .map(|(j, &v)| s.scale(j % 6, f64::from(v)) as f32)
        .collect();
    let ks: Vec<f32> = known
        .iter()
        .enumerate()
        .map(|(j, &v)| s.scale(traces::learn::KNOWN_FEATURES[j % 2], f64::from(v)) as f32)
        .collect();
    let mut y = model.predict_scaled(&xs, &ks).unwrap();
    s.unscale_outputs(&mut y);
    for (r, u) in raw.iter().flatten().zip(&y) {
        assert!((r - u).abs() < 1e-5, "{r} vs {u}");
    }
    // Without decoder_known the known channels may be left out, and are ignored if given.
    let cfg2 = tiny_raw().check().unwrap();
    let m2 = random_model(&cfg2, 3);
    let (x2, k2) = raw_windows(&cfg2, 1, 4);
    assert_eq!(m2.predict(&x2, &[]).unwrap(), m2.predict(&x2, &k2).unwrap());
    // Wrong lengths and non-finite inputs are errors.
    assert!(matches!(
        m2.predict(&x2[1..], &[]),
        Err(LstmedError::Data(_))
    ));
    let mut bad = x2.clone();
    bad[3] = f32::NAN;
    assert!(matches!(m2.predict(&bad, &[]), Err(LstmedError::Data(_))));
}

#[test]
fn save_load_round_trip_is_bit_exact() {
    for (i, raw) in variants().into_iter().enumerate() {
        let dir = tempfile::tempdir().unwrap();
        let m = saved(dir.path(), raw, 30 + i as u64);
        let l = Lstmed::load(dir.path()).unwrap();
        assert_eq!(l.weights(), m.weights());
        assert_eq!(l.config(), m.config());
        assert_eq!(l.scaler(), m.scaler());
        assert_eq!(l.spec(), m.spec());
        let (x, known) = raw_windows(m.config(), 4, 1);
        let a = m.predict_batch(&x, &known, 4).unwrap();
        let b = l.predict_batch(&x, &known, 4).unwrap();
        assert_eq!(
            a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            b.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        for f in [WEIGHTS_FILE, CONFIG_FILE, LOG_FILE] {
            assert!(dir.path().join(f).is_file(), "{f} missing");
        }
        // No temporary files left behind.
        let names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names.len(), 3, "{names:?}");
    }
}

/// Names of the entries of `dir`, sorted.
fn entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

fn weight_bits(m: &Lstmed) -> Vec<Vec<u32>> {
    m.weights()
        .vectors()
        .iter()
        .map(|v| v.iter().map(|x| x.to_bits()).collect())
        .collect()
}

#[test]
fn save_over_an_existing_model_replaces_it_whole_and_keeps_other_entries() {
    let parent = tempfile::tempdir().unwrap();
    let dir = parent.path().join("model");
    let old = saved(&dir, tiny_raw(), 1);
    // Entries that are not model files (a checkpoint beside the model, notes) survive.
    std::fs::create_dir(dir.join("checkpoint")).unwrap();
    std::fs::write(dir.join("checkpoint").join("checkpoint.json"), b"{}").unwrap();
    std::fs::write(dir.join("notes.txt"), b"kept").unwrap();
    let other = LstmedConfigRaw {
        n_e: 12,
        decoder_known: true,
        ..tiny_raw()
    };
    let new = random_model(&other.check().unwrap(), 2);
    let log = [lstmed::EpochStats {
        epoch: 0,
        train_loss: 0.5,
        val_loss: None,
        seconds: 1.0,
        lr: 1e-3,
    }];
    new.save(&dir, &log).unwrap();
    let l = Lstmed::load(&dir).unwrap();
    assert_eq!(weight_bits(&l), weight_bits(&new));
    assert_ne!(weight_bits(&l), weight_bits(&old));
    assert_eq!(l.config(), new.config());
    assert_eq!(
        std::fs::read_to_string(dir.join(LOG_FILE)).unwrap(),
        lstmed::io::log_csv(&log)
    );
    assert_eq!(
        entries(&dir),
        [
            "checkpoint",
            CONFIG_FILE,
            WEIGHTS_FILE,
            "notes.txt",
            LOG_FILE
        ]
    );
    assert_eq!(std::fs::read(dir.join("notes.txt")).unwrap(), b"kept");
    assert_eq!(
        std::fs::read(dir.join("checkpoint").join("checkpoint.json")).unwrap(),
        b"{}"
    );
    // No temporary or old copy left beside it.
    assert_eq!(entries(parent.path()), ["model"]);
}

#[test]
fn a_failed_save_returns_an_error_and_keeps_the_previous_model() {
    let parent = tempfile::tempdir().unwrap();
    let m = random_model(&tiny_raw().check().unwrap(), 3);
    // The parent is a file.
    let file = parent.path().join("file");
    std::fs::write(&file, b"x").unwrap();
    assert!(matches!(
        m.save(&file.join("model"), &[]),
        Err(LstmedError::Io { .. })
    ));
    // The target is a file.
    assert!(matches!(m.save(&file, &[]), Err(LstmedError::Io { .. })));
    assert_eq!(std::fs::read(&file).unwrap(), b"x");
    // An existing model whose temporary sibling cannot be created (the name `.<name>.tmp-…`
    // exceeds the 255-byte limit of a file name): the save fails before touching the model.
    let long = parent.path().join("m".repeat(250));
    let old = saved(&parent.path().join("short"), tiny_raw(), 4);
    std::fs::rename(parent.path().join("short"), &long).unwrap();
    let before: Vec<Vec<u8>> = [WEIGHTS_FILE, CONFIG_FILE, LOG_FILE]
        .iter()
        .map(|f| std::fs::read(long.join(f)).unwrap())
        .collect();
    assert!(matches!(m.save(&long, &[]), Err(LstmedError::Io { .. })));
    let after: Vec<Vec<u8>> = [WEIGHTS_FILE, CONFIG_FILE, LOG_FILE]
        .iter()
        .map(|f| std::fs::read(long.join(f)).unwrap())
        .collect();
    assert_eq!(before, after);
    assert_eq!(
        weight_bits(&Lstmed::load(&long).unwrap()),
        weight_bits(&old)
    );
    assert_eq!(entries(&long), [CONFIG_FILE, WEIGHTS_FILE, LOG_FILE]);
    assert_eq!(entries(parent.path()), ["file".to_owned(), "m".repeat(250)]);
}

#[test]
fn safetensors_use_pytorch_names_and_shapes() {
    let dir = tempfile::tempdir().unwrap();
    saved(
        dir.path(),
        LstmedConfigRaw {
            n_e: 12,
            n_d: 7,
            layers: 2,
            decoder_known: true,
            ..tiny_raw()
        },
        1,
    );
    let bytes = std::fs::read(dir.path().join(WEIGHTS_FILE)).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let shape = |n: &str| st.tensor(n).unwrap().shape().to_vec();
    assert_eq!(shape("encoder.weight_ih_l0"), vec![48, 6]);
    assert_eq!(shape("encoder.weight_hh_l1"), vec![48, 12]);
    assert_eq!(shape("encoder.bias_ih_l1"), vec![48]);
    assert_eq!(shape("decoder.weight_ih_l0"), vec![28, 4]);
    assert_eq!(shape("decoder.weight_ih_l1"), vec![28, 7]);
    assert_eq!(shape("decoder.bias_hh_l0"), vec![28]);
    assert_eq!(shape("bridge_h.1.weight"), vec![7, 12]);
    assert_eq!(shape("bridge_c.0.bias"), vec![7]);
    assert_eq!(shape("head.weight"), vec![2, 7]);
    assert_eq!(shape("head.bias"), vec![2]);
    assert_eq!(st.names().len(), 8 + 8 + 8 + 2);
}

#[test]
fn every_bad_model_directory_gives_a_typed_error() {
    let fresh = || {
        let d = tempfile::tempdir().unwrap();
        saved(d.path(), tiny_raw(), 5);
        d
    };
    // Missing files.
    let d = fresh();
    std::fs::remove_file(d.path().join(CONFIG_FILE)).unwrap();
    assert!(matches!(load_err(d.path()), LstmedError::Io { .. }));
    let d = fresh();
    std::fs::remove_file(d.path().join(WEIGHTS_FILE)).unwrap();
    assert!(matches!(load_err(d.path()), LstmedError::Io { .. }));
    // Malformed JSON and unknown fields.
    let d = fresh();
    std::fs::write(d.path().join(CONFIG_FILE), b"{ not json").unwrap();
    assert!(matches!(load_err(d.path()), LstmedError::Json { .. }));
    let d = fresh();
    edit_config(d.path(), |v| v["extra"] = serde_json::Value::Bool(true));
    assert!(matches!(load_err(d.path()), LstmedError::Json { .. }));
    // Another format version.
    let d = fresh();
    edit_config(d.path(), |v| v["format_version"] = serde_json::json!(2));
    match load_err(d.path()) {
        LstmedError::FormatVersion {
            found, supported, ..
        } => assert_eq!((found, supported), (2, 1)),
        e => panic!("{e:?}"),
    }
    // An invalid configuration: named with the file.
    let d = fresh();
    edit_config(d.path(), |v| v["config"]["layers"] = serde_json::json!(0));
    match load_err(d.path()) {
        LstmedError::BadModelFile { path, field, .. } => {
            assert_eq!(field, "config.layers");
            assert_eq!(path, d.path().join(CONFIG_FILE));
        }
        e => panic!("{e:?}"),
    }
    // A configuration the weights do not fit: shapes.
    let d = fresh();
    edit_config(d.path(), |v| v["config"]["n_e"] = serde_json::json!(9));
    match load_err(d.path()) {
        LstmedError::TensorShape {
            name,
            expected,
            found,
            ..
        } => {
            assert_eq!(name, "encoder.weight_ih_l0");
            assert_eq!((expected, found), (vec![36, 6], vec![32, 6]));
        }
        e => panic!("{e:?}"),
    }
    // Missing and unexpected tensors.
    let d = fresh();
    rewrite_weights(d.path(), |ts| ts.retain(|t| t.0 != "head.bias"));
    match load_err(d.path()) {
        LstmedError::MissingTensor { name, .. } => assert_eq!(name, "head.bias"),
        e => panic!("{e:?}"),
    }
    let d = fresh();
    rewrite_weights(d.path(), |ts| {
        ts.push(("extra.weight".into(), Dtype::F32, vec![1], vec![0; 4]))
    });
    match load_err(d.path()) {
        LstmedError::UnexpectedTensor { name, .. } => assert_eq!(name, "extra.weight"),
        e => panic!("{e:?}"),
    }
    // Wrong dtype.
    let d = fresh();
    rewrite_weights(d.path(), |ts| {
        let t = ts.iter_mut().find(|t| t.0 == "head.bias").unwrap();
        t.1 = Dtype::F64;
        t.3 = vec![0; 16];
    });
    assert!(matches!(
        load_err(d.path()),
        LstmedError::TensorDtype { .. }
    ));
    // A non-finite weight.
    let d = fresh();
    rewrite_weights(d.path(), |ts| {
        let t = ts.iter_mut().find(|t| t.0 == "head.bias").unwrap();
        t.3[4..8].copy_from_slice(&f32::NAN.to_le_bytes());
    });
    match load_err(d.path()) {
        LstmedError::NonFiniteWeight { name, index, .. } => {
            assert_eq!((name.as_str(), index), ("head.bias", 1))
        }
        e => panic!("{e:?}"),
    }
    // Truncated files: inside the data and inside the header.
    for keep in [0.9, 0.5, 0.01] {
        let d = fresh();
        let p = d.path().join(WEIGHTS_FILE);
        let b = std::fs::read(&p).unwrap();
        std::fs::write(&p, &b[..(b.len() as f64 * keep) as usize]).unwrap();
        assert!(
            matches!(load_err(d.path()), LstmedError::Safetensors { .. }),
            "keep {keep}"
        );
    }
    // A corrupted byte in the data: caught by the digest.
    let d = fresh();
    let p = d.path().join(WEIGHTS_FILE);
    let mut b = std::fs::read(&p).unwrap();
    let last = b.len() - 3;
    b[last] ^= 0x10;
    std::fs::write(&p, &b).unwrap();
    assert!(matches!(load_err(d.path()), LstmedError::Checksum { .. }));
}

#[test]
fn new_rejects_inconsistent_parts() {
    let cfg = tiny_raw().check().unwrap();
    let m = random_model(&cfg, 1);
    let mut w = m.weights().clone();
    w.encoder.pop();
    assert!(matches!(
        Lstmed::new(cfg.clone(), *m.spec(), m.scaler().clone(), w),
        Err(LstmedError::Data(_))
    ));
    let spec = traces::learn::WindowSpec {
        horizon: 4,
        ..*m.spec()
    };
    assert!(matches!(
        Lstmed::new(cfg, spec, m.scaler().clone(), m.weights().clone()),
        Err(LstmedError::WindowMismatch {
            what: "horizon",
            ..
        })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, .. ProptestConfig::default() })]

    /// Any window gives finite forecasts that agree between the two paths.
    #[test]
    fn forecasts_are_finite_and_paths_agree(seed in 0u64..1000, known in any::<bool>()) {
        let cfg = LstmedConfigRaw { decoder_known: known, ..tiny_raw() }.check().unwrap();
        let model = random_model(&cfg, seed);
        let (x, k) = raw_windows(&cfg, 2, seed);
        let a = model.predict_batch(&x, &k, 2).unwrap();
        let b = model.predict_scaled_batch_plain(
            &x.iter().enumerate().map(|(j, &v)| model.scaler().scale(j % 6, f64::from(v)) as f32).collect::<Vec<_>>(),
            &k.iter().enumerate().map(|(j, &v)| model.scaler().scale(traces::learn::KNOWN_FEATURES[j % 2], f64::from(v)) as f32).collect::<Vec<_>>(),
            2,
        ).unwrap();
        let mut b = b;
        model.scaler().unscale_outputs(&mut b);
        for (u, v) in a.iter().zip(&b) {
            prop_assert!(u.is_finite());
            prop_assert!((u - v).abs() <= 2e-4);
        }
    }

    /// `check` never panics, and what it accepts is in range.
    #[test]
    fn check_accepts_only_in_range(n_e in 0usize..2000, layers in 0usize..6, dropout in -0.5f64..1.5, lr in -1.0f64..2.0) {
        let raw = LstmedConfigRaw { n_e, layers, dropout, lr, ..LstmedConfigRaw::default() };
        if let Ok(c) = raw.check() {
            prop_assert!((1..=1024).contains(&c.n_e()));
            prop_assert!((1..=4).contains(&c.layers()));
            prop_assert!((0.0..1.0).contains(&c.raw().dropout));
            prop_assert!(c.raw().lr > 0.0 && c.raw().lr <= 1.0);
        }
    }
}
