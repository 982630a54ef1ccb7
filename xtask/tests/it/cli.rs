//! The command line end to end on the fixtures: exit codes and what it prints.

use crate::common;
use common::{fixture, xtask};
use std::collections::BTreeMap;
use std::path::Path;

#[test]
fn help_lists_every_subcommand() {
    let out = xtask().arg("--help").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for sub in ["traces", "edm", "calibrate", "study", "lstmed", "reproduce"] {
        assert!(text.contains(sub), "{sub} missing from:\n{text}");
    }
}

#[test]
fn traces_check_accepts_the_fixtures() {
    let out = xtask()
        .args(["traces", "check"])
        .arg(fixture("traces-small.csv"))
        .arg(fixture("traces-small.parquet"))
        .arg("--route")
        .arg(fixture("route.toml"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(text.contains("5 stops (3 lights): ok"), "{text}");
    assert_eq!(
        text.matches("2 runs, 2 valid, 0 invalid").count(),
        2,
        "{text}"
    );
    // Samples, duration, distance, speed range of the first run.
    assert!(
        text.contains("demo-r1               610     60.9 s     609.0 m"),
        "{text}"
    );
}

#[test]
fn traces_check_fails_on_a_bad_cell_and_names_it() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.csv");
    let text = std::fs::read_to_string(fixture("traces-small.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let v = lines[0].split(',').position(|c| c == "v_mps").unwrap();
    let mut cells: Vec<String> = lines[7].split(',').map(str::to_owned).collect();
    cells[v] = "NaN".into();
    lines[7] = cells.join(",");
    std::fs::write(&bad, lines.join("\n")).unwrap();
    let out = xtask()
        .args(["traces", "check"])
        .arg(&bad)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("run demo-r1, row 7, column v_mps"), "{err}");
}

#[test]
fn edm_calibrations_lists_ten_names_first() {
    let out = xtask().args(["edm", "calibrations"]).output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    let names: Vec<&str> = text
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    assert_eq!(names.len(), 10, "{text}");
    assert_eq!(names[0], "gentle");
    assert_eq!(names[9], "aggressive");
}

#[test]
fn edm_advisory_then_simulate_gives_a_checkable_trace() {
    let dir = tempfile::tempdir().unwrap();
    let adv = dir.path().join("adv.csv");
    let out = xtask()
        .args(["edm", "advisory", "--calibration", "moderate", "--route"])
        .arg(fixture("route.toml"))
        .arg("--out")
        .arg(&adv)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let trace = dir.path().join("sim.parquet");
    let out = xtask()
        .args(["edm", "simulate", "--calibration", "brisk", "--route"])
        .arg(fixture("route.toml"))
        .arg("--advisory")
        .arg(&adv)
        .arg("--out")
        .arg(&trace)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = xtask()
        .args(["traces", "check"])
        .arg(&trace)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.contains("1 runs, 1 valid"),
        "{text}"
    );
    // The whole route is driven: about 8 km.
    assert!(text.contains("8046") || text.contains("8047"), "{text}");
}

/// `reproduce --quick --check` with `flags` fails, asks to drop `drop`, and writes nothing:
/// the refusal comes before the data stage.
fn check_refuses(flags: &[&str], drop: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = xtask()
        .args(["reproduce", "--quick", "--check"])
        .args(flags)
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(text.contains(&format!("drop {drop}")), "{text}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn reproduce_check_refuses_the_known_horizon_inputs_before_any_work() {
    check_refuses(&["--decoder-known"], "--decoder-known");
}

#[test]
fn reproduce_check_refuses_a_non_default_input_noise_before_any_work() {
    check_refuses(&["--input-noise", "0.01"], "--input-noise 0.01");
}

#[test]
fn reproduce_failing_in_a_stage_leaves_the_previous_output_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("out");
    std::fs::create_dir_all(&out_dir).unwrap();
    std::fs::write(out_dir.join("report.md"), "previous").unwrap();
    let out = xtask()
        .args(["reproduce", "--quick", "--data"])
        .arg(dir.path().join("missing.csv"))
        .arg("--route")
        .arg(fixture("route.toml"))
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(text.contains("missing.csv"), "{text}");
    // Each cause once, although the library error embeds its source.
    assert_eq!(
        text.matches("No such file or directory").count(),
        1,
        "{text}"
    );
    assert_eq!(
        std::fs::read_to_string(out_dir.join("report.md")).unwrap(),
        "previous"
    );
    // No staging folder is left beside it.
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["out"], "{names:?}");
}

/// `calibrate` on the small fixture with `flags`, written to `dir/NAME.csv`: its rows, each a
/// map from column to cell.
fn calibrate_small(dir: &Path, name: &str, flags: &[&str]) -> Vec<BTreeMap<String, String>> {
    let out_csv = dir.join(format!("{name}.csv"));
    let out = xtask()
        .args(["calibrate", "--data"])
        .arg(fixture("traces-small.parquet"))
        .arg("--route")
        .arg(fixture("route.toml"))
        .arg("--out")
        .arg(&out_csv)
        .args(flags)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{name}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&out_csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|l| {
            header
                .iter()
                .zip(l.split(','))
                .map(|(h, c)| ((*h).to_owned(), c.to_owned()))
                .collect()
        })
        .collect()
}

/// Cell `col` of `row`, parsed.
fn cell<T: std::str::FromStr>(row: &BTreeMap<String, String>, col: &str) -> T
where
    T::Err: std::fmt::Debug,
{
    row[col].parse().unwrap()
}

#[test]
fn calibrate_with_cma_es_keeps_to_the_ga_budget() {
    let dir = tempfile::tempdir().unwrap();
    let mut rows = Vec::new();
    for optimizer in ["ga", "cma-es"] {
        let flags = [
            "--population",
            "10",
            "--generations",
            "3",
            "--optimizer",
            optimizer,
        ];
        for row in calibrate_small(dir.path(), optimizer, &flags) {
            let e: usize = cell(&row, "evaluations");
            let r: f64 = cell(&row, "rmse_mps");
            // The budget is population × (generations + 1) = 40 evaluations.
            assert!(e <= 40, "{optimizer}: {e} evaluations");
            assert!(r.is_finite() && r > 0.0 && r < 5.0, "{optimizer}: rmse {r}");
            rows.push((optimizer, r));
        }
    }
    assert_eq!(rows.len(), 4);
}

#[test]
fn calibrate_defaults_to_the_default_budget_and_keeps_the_reference_one() {
    let dir = tempfile::tempdir().unwrap();
    let budget = |name: &str, flags: &[&str]| -> Vec<(usize, usize)> {
        calibrate_small(dir.path(), name, flags)
            .iter()
            .map(|row| (cell(row, "generations"), cell(row, "evaluations")))
            .collect()
    };
    let default = budget("default", &[]);
    let reference = budget(
        "reference",
        &[
            "--precision",
            "f64",
            "--population",
            "40",
            "--generations",
            "80",
        ],
    );
    assert_eq!(default.len(), reference.len());
    for (&(g, e), &(gr, er)) in default.iter().zip(&reference) {
        // edm::default_ga: population 50 (48 offspring a generation), at most 32 generations.
        assert!(
            g <= 32 && e <= 50 + 48 * g,
            "default: {g} generations, {e} evaluations"
        );
        // edm::reference_ga: population 40 (38 offspring), at most 80 generations.
        assert!(
            gr <= 80 && er <= 40 + 38 * gr,
            "reference: {gr} generations, {er} evaluations"
        );
    }
    // The fixture's runs need more than the default budget's generations to stall.
    assert!(default.iter().any(|&(g, _)| g == 32), "{default:?}");
    assert!(reference.iter().any(|&(g, _)| g > 32), "{reference:?}");
}

#[test]
fn a_closed_stdout_ends_quietly_with_the_sigpipe_status() {
    use std::process::Stdio;
    // The pipe's only reading end is closed before the child starts, so its first line meets a
    // closed pipe whatever the timing (closing it after the spawn raced the child's writes).
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = xtask()
        .args(["edm", "calibrations"])
        .stdout(writer)
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(141), "stderr: {err}");
    assert!(err.is_empty(), "nothing on stderr, got: {err}");
}

#[test]
fn traces_check_refuses_nan_and_negative_tolerances_before_reading() {
    for (flag, value) in [
        ("--step-tolerance", "NaN"),
        ("--step-tolerance", "-0.1"),
        ("--step-tolerance", "1.5"),
        ("--err-tolerance", "inf"),
        ("--min-duration", "-1"),
    ] {
        let out = xtask()
            .args(["traces", "check"])
            .arg(fixture("traces-small.csv"))
            .arg(format!("{flag}={value}"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}: {err}");
        assert!(
            err.contains(flag) && err.contains("out of range"),
            "{flag} {value}: {err}"
        );
    }
}
