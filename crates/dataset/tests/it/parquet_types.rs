//! Every Arrow type a Parquet trace file may hold, one test per fixture of
//! `fixtures/parquet-types/` (made by its `make.py`): an accepted type reads the values the
//! fixture's formulas give, within the tolerance the conversion rule allows; a refused one is the
//! exact error variant, naming the file, the column and the type (`docs/trace-format.md`,
//! "Accepted Arrow types").

use std::path::{Path, PathBuf};

use dataset::{DatasetError, ReadOptions, read_runs};
use traces::{Phase, Run};

/// Samples per run in every fixture, 60 s at 0.25 s.
const N: usize = 241;
/// The origin of the timestamp fixtures, 2024-05-01T08:00:00Z, s since 1970.
const EPOCH_S: f64 = 1_714_550_400.0;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/parquet-types")
        .join(format!("{name}.parquet"))
}

fn read(name: &str) -> Result<Vec<Run>, DatasetError> {
    read_runs(fixture(name), &ReadOptions::default())
}

// The base trace, as `make.py` writes it: run k (0, 1), sample i (0..N).

fn base_t(k: usize, i: usize) -> f64 {
    100.0 * k as f64 + i as f64 * 0.25
}

/// Multiples of 1/64 m/s.
fn base_v(k: usize, i: usize) -> f64 {
    (64.0 * (10.0 + 3.0 * (0.05 * i as f64 + k as f64).sin())).round() / 64.0
}

fn base_d(_k: usize, i: usize) -> Option<f64> {
    (i < 120).then_some(250.5 - i as f64 * 0.5)
}

fn base_phase(i: usize) -> Phase {
    match i {
        0..80 => Phase::Green,
        80..120 => Phase::Red,
        _ => Phase::None,
    }
}

/// What a fixture is expected to read as; the defaults are the base trace, exactly.
struct Expect {
    run_ids: [&'static str; 2],
    t: fn(usize, usize) -> f64,
    t_tol: f64,
    v: fn(usize, usize) -> f64,
    v_tol: f64,
    d: fn(usize, usize) -> Option<f64>,
    phase: fn(usize) -> Phase,
}

const BASE: Expect = Expect {
    run_ids: ["r1", "r2"],
    t: base_t,
    t_tol: 0.0,
    v: base_v,
    v_tol: 0.0,
    d: base_d,
    phase: base_phase,
};

fn close(what: &str, k: usize, i: usize, got: f64, want: f64, tol: f64) {
    assert!(
        (got - want).abs() <= tol,
        "{what}, run {k}, sample {i}: read {got}, expected {want} ± {tol}"
    );
}

/// Reads `name` and checks every channel of both runs against `e`.
fn assert_reads(name: &str, e: Expect) {
    let runs = read(name).unwrap_or_else(|err| panic!("{name}: {err}"));
    assert_eq!(runs.len(), 2, "{name}");
    for (k, run) in runs.iter().enumerate() {
        assert_eq!(run.run_id(), e.run_ids[k], "{name}");
        assert_eq!(run.driver_id(), ["d1", "d2"][k], "{name}");
        assert_eq!(run.len(), N, "{name}");
        let c = run.channels();
        let v_ref = 11.0 + 0.5 * k as f64;
        for i in 0..N {
            close("t_s", k, i, c.t_s[i], (e.t)(k, i), e.t_tol);
            close("v_mps", k, i, c.v_mps[i], (e.v)(k, i), e.v_tol);
            close("v_ref_mps", k, i, c.v_ref_mps[i], v_ref, 0.0);
            close("v_limit_mps", k, i, c.v_limit_mps[i], 13.4112, 0.0);
            assert_eq!(
                c.d_tl_m[i],
                (e.d)(k, i),
                "{name}: d_tl_m, run {k}, sample {i}"
            );
            assert_eq!(
                c.tl_phase[i],
                (e.phase)(i),
                "{name}: tl_phase, run {k}, sample {i}"
            );
            close("err_mps", k, i, c.err_mps[i], c.v_mps[i] - v_ref, 0.0);
        }
    }
}

/// Reads `name` and checks it is refused as `WrongType` for `column` of type `found`, with a
/// message naming the file, the column, the type and, when given, the advice.
fn assert_refused(name: &str, column: &str, found: &str, hint: &str) {
    let err = read(name).expect_err(name);
    let msg = err.to_string();
    match &err {
        DatasetError::WrongType {
            file,
            column: c,
            found: f,
            ..
        } => {
            assert_eq!(file, &fixture(name), "{msg}");
            assert_eq!(*c, column, "{msg}");
            assert_eq!(f, found, "{msg}");
        }
        other => panic!("{name}: expected WrongType, got {other:?}"),
    }
    let file = fixture(name).display().to_string();
    for part in [
        file.as_str(),
        &format!("column {column} has type {found}"),
        hint,
    ] {
        assert!(msg.contains(part), "{msg:?} lacks {part:?}");
    }
}

#[test]
fn base_float64_and_strings() {
    assert_reads("base", BASE);
}

// --- Float channels from other numeric types: exact when the type holds the value. ---

fn floor_v(k: usize, i: usize) -> f64 {
    base_v(k, i).floor()
}

macro_rules! integer_speed {
    ($($test:ident => $file:literal),* $(,)?) => {$(
        #[test]
        fn $test() {
            assert_reads($file, Expect { v: floor_v, ..BASE });
        }
    )*};
}

integer_speed! {
    v_mps_int8 => "v_mps-int8",
    v_mps_int16 => "v_mps-int16",
    v_mps_int32 => "v_mps-int32",
    v_mps_int64 => "v_mps-int64",
    v_mps_uint8 => "v_mps-uint8",
    v_mps_uint16 => "v_mps-uint16",
    v_mps_uint32 => "v_mps-uint32",
    v_mps_uint64 => "v_mps-uint64",
    v_mps_uint64_without_arrow_schema => "v_mps-uint64-noschema",
}

#[test]
fn v_mps_float32() {
    // The speeds are multiples of 1/64: float32 holds them exactly.
    assert_reads("v_mps-float32", BASE);
}

#[test]
fn v_mps_decimals() {
    // Six decimal places hold multiples of 1/64 exactly; unscaled / 10^6 is then exact too.
    for name in ["v_mps-decimal32", "v_mps-decimal64", "v_mps-decimal128"] {
        assert_reads(
            name,
            Expect {
                v_tol: 1e-12,
                ..BASE
            },
        );
    }
}

#[test]
fn d_tl_m_decimal_keeps_nulls() {
    assert_reads("d_tl_m-decimal128", BASE);
}

#[test]
fn d_tl_m_int16_keeps_nulls() {
    assert_reads(
        "d_tl_m-int16",
        Expect {
            d: |k, i| base_d(k, i).map(f64::floor),
            ..BASE
        },
    );
}

#[test]
fn d_tl_m_of_type_null_is_no_light_ahead() {
    assert_reads(
        "d_tl_m-null",
        Expect {
            d: |_, _| None,
            phase: |_| Phase::None,
            ..BASE
        },
    );
}

#[test]
fn v_mps_of_type_null_is_a_missing_value() {
    let err = read("v_mps-null").unwrap_err();
    match &err {
        DatasetError::MissingValue {
            run, row, column, ..
        } => assert_eq!((run.as_str(), *row, *column), ("r1", 1, "v_mps")),
        other => panic!("expected MissingValue, got {other:?}"),
    }
}

#[test]
fn integer_beyond_2_pow_53_is_refused_in_a_float_channel() {
    let err = read("v_mps-int64-huge").unwrap_err();
    match &err {
        DatasetError::BadValue {
            run,
            row,
            column,
            value,
            ..
        } => assert_eq!(
            (run.as_str(), *row, *column, value.as_str()),
            ("r1", 5, "v_mps", "9007199254740993")
        ),
        other => panic!("expected BadValue, got {other:?}"),
    }
    assert!(err.to_string().contains("v_mps-int64-huge.parquet"));
}

#[test]
fn v_mps_float16_is_refused() {
    assert_refused("v_mps-float16", "v_mps", "float16", "store float32");
}

#[test]
fn v_mps_decimal256_beyond_38_digits_is_refused() {
    assert_refused(
        "v_mps-decimal256",
        "v_mps",
        "decimal256(40, 6)",
        "more than 38 digits",
    );
}

#[test]
fn v_mps_bool_is_refused() {
    assert_refused("v_mps-bool", "v_mps", "bool", "");
}

#[test]
fn v_mps_string_is_refused() {
    assert_refused("v_mps-string", "v_mps", "string", "");
}

#[test]
fn v_mps_list_is_refused() {
    assert_refused("v_mps-list", "v_mps", "list<float64>", "");
}

#[test]
fn v_mps_duration_is_refused() {
    assert_refused("v_mps-duration-ms", "v_mps", "duration[ms]", "");
}

#[test]
fn v_mps_timestamp_is_refused() {
    assert_refused("v_mps-timestamp-ms", "v_mps", "timestamp[ms]", "");
}

// --- Time. ---

#[test]
fn t_s_float32() {
    // Multiples of 0.25 s below 2^24: exact in float32.
    assert_reads("t_s-float32", BASE);
}

#[test]
fn t_s_decimal_is_seconds() {
    assert_reads(
        "t_s-decimal128",
        Expect {
            t_tol: 1e-12,
            ..BASE
        },
    );
}

#[test]
fn t_s_durations_carry_their_unit() {
    for name in ["t_s-duration-ms", "t_s-duration-us", "t_s-duration-ns"] {
        assert_reads(
            name,
            Expect {
                t_tol: 1e-12,
                ..BASE
            },
        );
    }
}

#[test]
fn t_s_duration_in_seconds() {
    // A step of 1 s: duration[s] holds no fraction.
    assert_reads(
        "t_s-duration-s",
        Expect {
            t: |k, i| 100.0 * k as f64 + i as f64,
            ..BASE
        },
    );
}

fn stamp_t(k: usize, i: usize) -> f64 {
    EPOCH_S + base_t(k, i)
}

#[test]
fn t_s_timestamps_are_seconds_since_1970() {
    // A float near 1.7e9 s is good to 2.4e-7 s; these quarter seconds are exact.
    for name in [
        "t_s-timestamp-ms",
        "t_s-timestamp-us",
        "t_s-timestamp-ns",
        "t_s-timestamp-ms-utc",
        "t_s-timestamp-us-utc",
        "t_s-timestamp-ns-utc",
    ] {
        assert_reads(
            name,
            Expect {
                t: stamp_t,
                t_tol: 1e-6,
                ..BASE
            },
        );
    }
}

#[test]
fn t_s_timestamp_time_zone_does_not_move_the_instant() {
    assert_reads(
        "t_s-timestamp-us-tz",
        Expect {
            t: stamp_t,
            t_tol: 1e-6,
            ..BASE
        },
    );
}

#[test]
fn t_s_timestamp_without_arrow_schema() {
    // Parquet's own TIMESTAMP(isAdjustedToUTC, MICROS), as writers other than pyarrow store it.
    assert_reads(
        "t_s-timestamp-us-noschema",
        Expect {
            t: stamp_t,
            t_tol: 1e-6,
            ..BASE
        },
    );
}

const NO_UNIT: &str = "an integer has no unit";

#[test]
fn t_s_int64_is_refused() {
    assert_refused("t_s-int64", "t_s", "int64", NO_UNIT);
}

#[test]
fn t_s_int32_is_refused() {
    assert_refused("t_s-int32", "t_s", "int32", NO_UNIT);
}

#[test]
fn t_s_uint16_is_refused() {
    assert_refused("t_s-uint16", "t_s", "uint16", NO_UNIT);
}

#[test]
fn t_s_float16_is_refused() {
    assert_refused("t_s-float16", "t_s", "float16", "too few for time stamps");
}

#[test]
fn t_s_date_is_refused() {
    assert_refused("t_s-date32", "t_s", "date32", "no time of day");
}

#[test]
fn t_s_time_of_day_is_refused() {
    assert_refused("t_s-time64-us", "t_s", "time64[us]", "wraps at midnight");
}

// --- Ids and the phase. ---

#[test]
fn run_id_dictionary() {
    assert_reads("run_id-dictionary", BASE);
}

#[test]
fn run_id_dictionary_without_arrow_schema() {
    assert_reads("run_id-dictionary-noschema", BASE);
}

#[test]
fn run_id_dictionary_of_large_strings() {
    assert_reads("run_id-dictionary-large_string", BASE);
}

#[test]
fn run_id_large_string() {
    assert_reads("run_id-large_string", BASE);
}

#[test]
fn run_id_string_view() {
    assert_reads("run_id-string_view", BASE);
}

#[test]
fn run_id_int64_reads_as_text() {
    assert_reads(
        "run_id-int64",
        Expect {
            run_ids: ["1", "2"],
            ..BASE
        },
    );
}

#[test]
fn driver_id_dictionary() {
    assert_reads("driver_id-dictionary", BASE);
}

#[test]
fn driver_id_large_string() {
    assert_reads("driver_id-large_string", BASE);
}

#[test]
fn run_id_float64_is_refused() {
    assert_refused("run_id-float64", "run_id", "float64", "");
}

#[test]
fn run_id_binary_is_refused() {
    assert_refused("run_id-binary", "run_id", "binary", "");
}

#[test]
fn run_id_bool_is_refused() {
    assert_refused("run_id-bool", "run_id", "bool", "");
}

#[test]
fn tl_phase_int8() {
    assert_reads("tl_phase-int8", BASE);
}

#[test]
fn tl_phase_uint64() {
    assert_reads("tl_phase-uint64", BASE);
}

#[test]
fn tl_phase_float64_is_refused() {
    assert_refused("tl_phase-float64", "tl_phase", "float64", "");
}

#[test]
fn tl_phase_decimal_is_refused() {
    assert_refused("tl_phase-decimal128", "tl_phase", "decimal128(1, 0)", "");
}

#[test]
fn tl_phase_string_is_refused() {
    assert_refused("tl_phase-string", "tl_phase", "string", "");
}

#[test]
fn duplicate_column_is_refused() {
    let err = read("duplicate-v_mps").unwrap_err();
    match &err {
        DatasetError::DuplicateColumn { column, count, .. } => {
            assert_eq!((column.as_str(), *count), ("v_mps", 2));
        }
        other => panic!("expected DuplicateColumn, got {other:?}"),
    }
    assert!(err.to_string().contains("duplicate-v_mps.parquet"));
}

// --- Extra columns: never decoded, whatever their type (some polars cannot hold at all). ---

macro_rules! extra_ignored {
    ($($test:ident => $file:literal),* $(,)?) => {$(
        #[test]
        fn $test() {
            assert_reads($file, BASE);
        }
    )*};
}

extra_ignored! {
    extra_decimal128 => "extra-decimal128",
    extra_decimal256 => "extra-decimal256",
    extra_decimal32 => "extra-decimal32",
    extra_float16 => "extra-float16",
    extra_int8 => "extra-int8",
    extra_uint64 => "extra-uint64",
    extra_bool => "extra-bool",
    extra_timestamp_ns_tz => "extra-timestamp-ns-tz",
    extra_date32 => "extra-date32",
    extra_time64 => "extra-time64",
    extra_duration_s => "extra-duration-s",
    extra_dictionary => "extra-dictionary",
    extra_large_string => "extra-large_string",
    extra_binary => "extra-binary",
    extra_fixed_size_binary => "extra-fixed_size_binary",
    extra_list => "extra-list",
    extra_large_list => "extra-large_list",
    extra_fixed_size_list => "extra-fixed_size_list",
    extra_struct => "extra-struct",
    extra_map => "extra-map",
    extra_null => "extra-null",
    extra_all_at_once => "extra-all",
}
