//! Issue 13 on the command line: every numeric flag's range is checked before any work starts
//! (files that do not exist prove nothing was read), sizes that would not fit in memory are
//! refused with the estimate, an error is printed once, a huge cell is cut in the message, and a
//! route shorter than its runs is refused by `traces check` and `calibrate`.

use std::path::{Path, PathBuf};
use std::process::Output;

use crate::common;
use common::{fixture, xtask};

fn run(args: &[&str]) -> Output {
    xtask().args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Asserts `args` + `flag=value` is refused by the argument parser (exit 2), naming the flag
/// and saying it is out of range.
fn refused_by_parser(args: &[&str], flag: &str, value: &str) -> String {
    let mut all: Vec<String> = args.iter().map(|s| (*s).to_owned()).collect();
    all.push(format!("{flag}={value}"));
    let out = xtask().args(&all).output().unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{all:?}: {err}");
    assert!(err.contains(flag), "{all:?}: {err}");
    assert!(
        err.contains("out of range") || err.contains("not a"),
        "{all:?}: {err}"
    );
    err
}

/// Runs `reproduce` with `args` (after `--out absent-out`) and checks that it fails with exit
/// code 1 and a message containing `says`, before any output is written; returns the message.
fn refused_before_work(args: &[&str], says: &str) -> String {
    let mut all = vec!["reproduce", "--out", "absent-out"];
    all.extend_from_slice(args);
    let out = run(&all);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{all:?}: {err}");
    assert!(err.contains(says), "{all:?}: {err}");
    assert!(!Path::new("absent-out").exists());
    err
}

const CALIBRATE: &[&str] = &[
    "calibrate",
    "--data",
    "absent.csv",
    "--route",
    "absent.toml",
    "--out",
    "absent-out.csv",
];

#[test]
fn calibrate_population_and_generations_have_ranges() {
    let err = refused_by_parser(CALIBRATE, "--population", "1000000000");
    assert!(err.contains("TiB of genomes"), "{err}");
    for v in ["5", "0", "-3", "1e9", "100001"] {
        refused_by_parser(CALIBRATE, "--population", v);
    }
    for v in ["0", "100001", "NaN"] {
        refused_by_parser(CALIBRATE, "--generations", v);
    }
    // Each in range, together beyond the evaluation budget: refused before reading.
    let out = run(&[
        CALIBRATE,
        &["--population", "100000", "--generations", "1000"],
    ]
    .concat());
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("evaluations per run"), "{err}");
    assert!(!err.contains("absent"), "{err}");
}

#[test]
fn the_ga_budget_flags_have_ranges() {
    for v in ["-1", "100001", "x"] {
        refused_by_parser(CALIBRATE, "--stall-generations", v);
    }
    let reproduce: &[&str] = &["reproduce", "--out", "absent-out"];
    for v in ["9", "0", "100001", "x"] {
        refused_by_parser(reproduce, "--ga-population", v);
    }
    for v in ["-1", "100001"] {
        refused_by_parser(reproduce, "--ga-generations", v);
    }
    let out = run(&["reproduce", "--out", "absent-out", "--ga-precision", "f16"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("--ga-precision"), "{}", stderr(&out));
    // A budget other than the reference plan's is a plan of its own: `--check` says to drop it.
    for (flags, drop) in [
        (&["--ga-precision", "f32"][..], "drop --ga-precision"),
        (&["--ga-population", "50"][..], "drop --ga-population 50"),
        (&["--ga-generations", "32"][..], "drop --ga-generations 32"),
    ] {
        let out = run(&[
            &["reproduce", "--quick", "--check", "--out", "absent-out"],
            flags,
        ]
        .concat());
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{flags:?}: {err}");
        assert!(err.contains(drop), "{flags:?}: {err}");
    }
    // The reference plan's own budget, given explicitly, is still the reference plan: only the
    // seed is named.
    let out = run(&[
        "reproduce",
        "--quick",
        "--check",
        "--ga-population",
        "24",
        "--ga-generations",
        "20",
        "--seed",
        "2",
        "--out",
        "absent-out",
    ]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("drop --seed 2") && !err.contains("--ga-"),
        "{err}"
    );
    // Each flag in range, together beyond the evaluation budget: refused before any work.
    let out = run(&[
        "reproduce",
        "--quick",
        "--ga-population",
        "100000",
        "--ga-generations",
        "1000",
        "--out",
        "absent-out",
    ]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("generations") && err.contains("evaluations per run"),
        "{err}"
    );
    // The stall rule is the GA's: refused with CMA-ES, before any file is read.
    let out = run(&[
        CALIBRATE,
        &["--optimizer", "cma-es", "--stall-generations", "5"],
    ]
    .concat());
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("--stall-generations") && !err.contains("absent"),
        "{err}"
    );
    assert!(!Path::new("absent-out").exists());
}

#[test]
fn calibrate_early_abort_is_checked_before_reading() {
    for (flags, says) in [
        (
            &["--early-abort", "50"][..],
            "must be below the population, 50",
        ),
        (
            &["--population", "20", "--early-abort", "20"][..],
            "population, 20",
        ),
        (
            &["--optimizer", "cma-es", "--early-abort", "0"][..],
            "the GA's",
        ),
    ] {
        let out = run(&[CALIBRATE, flags].concat());
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{flags:?}: {err}");
        assert!(
            err.contains(says) && !err.contains("absent"),
            "{flags:?}: {err}"
        );
    }
    refused_by_parser(CALIBRATE, "--early-abort", "-1");
}

#[test]
fn study_participants_beyond_memory_are_refused_with_the_estimate() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("st");
    let out = xtask()
        .args(["study", "generate", "--participants", "1000000", "--out"])
        .arg(&out_dir)
        .output()
        .unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("--participants 1000000 would hold ≈")
            && err.contains("TiB of runs; at most")
            && err.contains("fit in 4.0 GiB"),
        "{err}"
    );
    assert!(!out_dir.exists(), "nothing may be written");
    for v in ["0", "-1", "1000001", "NaN"] {
        refused_by_parser(&["study", "generate", "--out", "x"], "--participants", v);
    }
}

#[test]
fn edm_steps_have_ranges_and_a_fine_step_gives_its_estimate() {
    let simulate = [
        "edm",
        "simulate",
        "--route",
        "absent.toml",
        "--advisory",
        "absent.csv",
        "--calibration",
        "moderate",
        "--out",
        "absent.parquet",
    ];
    let err = refused_by_parser(&simulate, "--dt", "1e-7");
    assert!(
        err.contains("3.60e10 samples") && err.contains("TiB"),
        "{err}"
    );
    let advisory = [
        "edm",
        "advisory",
        "--route",
        "absent.toml",
        "--calibration",
        "moderate",
        "--out",
        "absent.csv",
    ];
    for v in ["NaN", "inf", "-0.1", "0", "10.5", "0.0009"] {
        refused_by_parser(&simulate, "--dt", v);
        refused_by_parser(&advisory, "--dt", v);
    }
    let profile = ["edm", "profile", "--data", "a.csv", "--route", "a.toml"];
    for v in ["0", "1", "10001"] {
        refused_by_parser(&profile, "--points", v);
    }
    refused_by_parser(&profile, "--at", "1,NaN");
}

#[test]
fn lstmed_flags_have_ranges() {
    let train = ["lstmed", "train", "--data", "absent.csv", "--out", "m"];
    for v in ["0", "100001"] {
        refused_by_parser(&train, "--epochs", v);
    }
    for v in ["NaN", "-0.1", "1.5"] {
        refused_by_parser(&train, "--input-noise", v);
    }
    for v in ["-1", "100001"] {
        refused_by_parser(&train, "--n-test", v);
        refused_by_parser(&train, "--n-val", v);
    }
    let rollout = [
        "lstmed",
        "rollout",
        "--model",
        "m",
        "--route",
        "r.toml",
        "--advisory",
        "a.csv",
        "--out",
        "o.csv",
    ];
    for v in ["0", "-1", "NaN", "1e9"] {
        refused_by_parser(&rollout, "--max-duration", v);
    }
    let sweep = ["lstmed", "sweep", "--data", "absent.csv"];
    for v in ["0", "1025", "16,0"] {
        refused_by_parser(&sweep, "--n-e", v);
        refused_by_parser(&sweep, "--n-d", v);
    }
    refused_by_parser(&sweep, "--history", "601");
    refused_by_parser(&sweep, "--jobs", "0");
    refused_by_parser(&sweep, "--jobs", "65");
}

#[test]
fn lstmed_sweep_refuses_a_grid_that_does_not_fit_before_reading() {
    // Two grid points of ≈ 2.3 GiB each trained at once: beyond the 4-GiB budget.
    let out = run(&[
        "lstmed",
        "sweep",
        "--data",
        "absent.csv",
        "--n-e",
        "1024,1000",
        "--n-d",
        "1024",
        "--history",
        "600",
        "--jobs",
        "2",
    ]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("--jobs 2 would hold ≈ 4.6 GiB"), "{err}");
    assert!(err.contains("at most 1 jobs"), "{err}");
    // More grid points than a sweep trains.
    let many: Vec<String> = (1..=11).map(|i| i.to_string()).collect();
    let list = many.join(",");
    let out = run(&[
        "lstmed",
        "sweep",
        "--data",
        "absent.csv",
        "--n-e",
        &list,
        "--n-d",
        &list,
        "--history",
        &list,
    ]);
    let err = stderr(&out);
    assert!(err.contains("1331 grid points; at most 1000"), "{err}");
}

#[test]
fn help_texts_give_the_ranges() {
    for (cmd, needle) in [
        (&["calibrate", "--help"][..], "10–100000"),
        (&["study", "generate", "--help"][..], "1–1000000"),
        (&["edm", "simulate", "--help"][..], "[0.001, 10]"),
        (&["lstmed", "rollout", "--help"][..], "(0, 86400]"),
        (&["lstmed", "sweep", "--help"][..], "1–1024"),
    ] {
        let out = run(cmd);
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success() && text.contains(needle),
            "{cmd:?}: {text}"
        );
    }
}

#[test]
fn a_context_and_its_cause_are_each_printed_once() {
    // `edm simulate --params` wraps the EDM's refusal in a context naming the file: the chain
    // has two links, and the top-level handler must print each once, on one line.
    let dir = tempfile::tempdir().unwrap();
    let params = dir.path().join("p.toml");
    // Every calibrated parameter given, one out of range: a context ("checking FILE") over
    // the EDM's own error.
    std::fs::write(
        &params,
        "a = -1.0\nb = 2.0\ndelta = 4.0\ntheta0 = 1.0\nc1 = 0.5\n",
    )
    .unwrap();
    let adv = dir.path().join("adv.csv");
    let made = xtask()
        .args(["edm", "advisory", "--calibration", "moderate", "--route"])
        .arg(fixture("route.toml"))
        .arg("--out")
        .arg(&adv)
        .output()
        .unwrap();
    assert!(made.status.success(), "{}", stderr(&made));
    let out = xtask()
        .args(["edm", "simulate", "--route"])
        .arg(fixture("route.toml"))
        .arg("--advisory")
        .arg(&adv)
        .arg("--out")
        .arg(dir.path().join("o.parquet"))
        .arg("--params")
        .arg(&params)
        .output()
        .unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    let name = params.display().to_string();
    assert_eq!(err.matches(&name).count(), 1, "{err}");
    // The cause (the parameter's refusal) is there, once.
    let cause = err
        .split(&name)
        .nth(1)
        .unwrap_or("")
        .trim_start_matches(':');
    assert!(cause.trim().len() > 3, "{err}");
    assert_eq!(err.matches(cause.trim()).count(), 1, "{err}");
}

#[test]
fn a_huge_cell_is_cut_in_the_message() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.csv");
    let text = std::fs::read_to_string(fixture("traces-small.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let v = lines[0].split(',').position(|c| c == "v_mps").unwrap();
    let mut cells: Vec<String> = lines[7].split(',').map(str::to_owned).collect();
    cells[v] = "7".repeat(200_000) + "x";
    lines[7] = cells.join(",");
    std::fs::write(&bad, lines.join("\n")).unwrap();
    let out = xtask()
        .args(["traces", "check"])
        .arg(&bad)
        .output()
        .unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1));
    assert!(err.len() < 600, "{} bytes", err.len());
    assert!(err.contains("… (200001 characters)"), "{err}");
    assert!(err.contains("row 7, column v_mps"), "{err}");
}

/// A straight 600-m route: shorter than both fixture runs.
fn short_route(dir: &Path) -> PathBuf {
    let p = dir.join("short.toml");
    std::fs::write(
        &p,
        "name = \"short\"\nlength_m = 600.0\n\n[[zones]]\nstart_m = 0.0\nend_m = 600.0\nlimit_mph = 30.0\n",
    )
    .unwrap();
    p
}

#[test]
fn traces_check_refuses_a_route_shorter_than_the_runs() {
    let dir = tempfile::tempdir().unwrap();
    let route = short_route(dir.path());
    let out = xtask()
        .args(["traces", "check"])
        .arg(fixture("traces-small.csv"))
        .arg("--route")
        .arg(&route)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{text}{err}");
    assert!(text.contains("2 runs, 0 valid, 2 invalid"), "{text}");
    assert_eq!(err.matches("shorter than the run").count(), 2, "{err}");
}

#[test]
fn calibrate_refuses_a_route_shorter_than_the_runs() {
    let dir = tempfile::tempdir().unwrap();
    let route = short_route(dir.path());
    let fits = dir.path().join("fits.csv");
    let out = xtask()
        .arg("calibrate")
        .arg("--data")
        .arg(fixture("traces-small.csv"))
        .arg("--route")
        .arg(&route)
        .arg("--out")
        .arg(&fits)
        .output()
        .unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("run demo-r1") && err.contains("shorter than the run"),
        "{err}"
    );
    assert!(!fits.exists());
}

#[test]
fn the_spat_cap_has_a_range_and_needs_a_route() {
    let reproduce: &[&str] = &["reproduce", "--out", "absent-out"];
    for v in ["0", "-1", "3600.5", "NaN", "inf"] {
        refused_by_parser(reproduce, "--spat", v);
    }
    let train: &[&str] = &[
        "lstmed",
        "train",
        "--data",
        "absent.csv",
        "--out",
        "absent-out",
    ];
    for v in ["0", "4000"] {
        refused_by_parser(train, "--spat", v);
    }
    // In range but without a route file: refused before any file is read.
    let out = run(&[train, &["--spat"]].concat());
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("--spat") && err.contains("--route"), "{err}");
    assert!(!err.contains("absent.csv"), "nothing read: {err}");
    // A recorded file whose lights are not the route's (the small fixture's synthetic phases):
    // refused, naming the file, the run, the row at the model's step and the column.
    let data = fixture("traces-small.csv");
    let route = fixture("route.toml");
    let out = run(&[
        "lstmed",
        "train",
        "--data",
        data.to_str().unwrap(),
        "--route",
        route.to_str().unwrap(),
        "--spat",
        "--n-test",
        "1",
        "--n-val",
        "0",
        "--epochs",
        "1",
        "--out",
        "absent-out",
    ]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("traces-small.csv: learning windows")
            && err.contains("run demo-r1, row 5, column tl_phase")
            && err.contains("the route or its clock is not this run's"),
        "{err}"
    );
    assert!(!Path::new("absent-out").exists());
    // The bare flag is a plan of its own (not a reference plan): `--check` says to drop it.
    let out = run(&[
        "reproduce",
        "--quick",
        "--check",
        "--spat",
        "--out",
        "absent-out",
    ]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("drop --spat"), "{err}");
}

#[test]
fn the_joint_hybrid_flags_have_ranges_and_need_the_hybrid() {
    let joint: &[&str] = &[
        "reproduce",
        "--out",
        "absent-out",
        "--hybrid",
        "--hybrid-joint",
    ];
    for v in ["3", "1001", "x"] {
        refused_by_parser(joint, "--hybrid-joint-population", v);
    }
    for v in ["-1", "1001"] {
        refused_by_parser(joint, "--hybrid-joint-generations", v);
    }
    // An unknown objective, and the joint fit without the hybrid, are usage errors.
    for args in [
        &[
            "reproduce",
            "--out",
            "absent-out",
            "--hybrid",
            "--hybrid-joint",
            "speed",
        ][..],
        &["reproduce", "--out", "absent-out", "--hybrid-joint"][..],
        &[
            "reproduce",
            "--out",
            "absent-out",
            "--hybrid",
            "--hybrid-joint-population",
            "8",
        ][..],
    ] {
        let out = run(args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("--hybrid-joint"), "{args:?}: {err}");
    }
}

#[test]
fn the_hybrid_designers_bound_is_checked_before_any_work() {
    for v in ["3.5", "-1", "NaN"] {
        refused_before_work(&[&format!("--hybrid-designers={v}")], "hybrid_designers");
    }
    let out = run(&[
        "reproduce",
        "--out",
        "absent-out",
        "--hybrid-designers",
        "x",
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
}

#[test]
fn the_bound_selection_is_checked_before_any_work() {
    let select: &[&str] = &[
        "reproduce",
        "--out",
        "absent-out",
        "--hybrid",
        "--hybrid-select",
    ];
    for v in ["0", "-1", "10.5", "NaN", "x"] {
        refused_by_parser(select, "--hybrid-select-ratio", v);
    }
    for v in ["0", "1001"] {
        refused_by_parser(select, "--hybrid-select-runs", v);
    }
    // An explicit bound beside the selection would be silently unused: refused before any work.
    refused_before_work(
        &["--hybrid", "1", "--hybrid-select"],
        "give --hybrid without a value",
    );
    // Likewise a horizon bound beside the selection of the horizon bound; R itself is then
    // allowed (the selection keeps it).
    refused_before_work(
        &[
            "--hybrid",
            "--hybrid-horizon",
            "2",
            "--hybrid-select",
            "--hybrid-select-target",
            "horizon",
        ],
        "leave --hybrid-horizon out",
    );
    // R given beside the horizon target passes that check: here the plan's check of the
    // bounds is what refuses.
    let err = refused_before_work(
        &[
            "--hybrid",
            "1",
            "--hybrid-select=3.5",
            "--hybrid-select-target",
            "horizon",
        ],
        "hybrid_select.bounds",
    );
    assert!(!err.contains("without a value"), "{err}");
    // A horizon bound out of range is the plan's error, named by its field.
    for v in ["3.5", "-1", "NaN"] {
        let flag = format!("--hybrid-horizon={v}");
        refused_before_work(&["--hybrid", &flag], "hybrid.horizon_bound_mps2");
    }
    // Bounds out of range, or not ascending, are the plan's error, named by its field.
    for v in ["0.5,3.5", "1,0.5", "1,1"] {
        let flag = format!("--hybrid-select={v}");
        refused_before_work(&["--hybrid", &flag], "hybrid_select.bounds");
    }
    // The selection without the hybrid, its settings without the selection, and a bound that
    // is not a number are usage errors.
    for (args, says) in [
        (
            &["reproduce", "--out", "absent-out", "--hybrid-select"][..],
            "required arguments were not provided",
        ),
        (
            &[
                "reproduce",
                "--out",
                "absent-out",
                "--hybrid",
                "--hybrid-select-ratio",
                "0.5",
            ][..],
            "required arguments were not provided",
        ),
        (
            &[
                "reproduce",
                "--out",
                "absent-out",
                "--hybrid",
                "--hybrid-select",
                "0.5,x",
            ][..],
            "invalid value 'x'",
        ),
        (
            &["reproduce", "--out", "absent-out", "--hybrid-horizon", "2"][..],
            "required arguments were not provided",
        ),
        (
            &[
                "reproduce",
                "--out",
                "absent-out",
                "--hybrid",
                "--hybrid-select-target",
                "horizon",
            ][..],
            "required arguments were not provided",
        ),
        (
            &[
                "reproduce",
                "--out",
                "absent-out",
                "--hybrid",
                "--hybrid-select",
                "--hybrid-select-target",
                "later",
            ][..],
            "invalid value 'later'",
        ),
    ] {
        let out = run(args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
}

#[test]
fn the_advise_design_flags_are_checked_before_any_work() {
    for (flag, value, field) in [
        ("--bisection-steps", "31", "design.bisection_steps"),
        ("--timing-rounds", "11", "design.timing_rounds"),
        ("--refine-evaluations", "10001", "design.refine_evaluations"),
    ] {
        let args = [
            "advise",
            "evaluate",
            "--quick",
            flag,
            value,
            "--out",
            "absent-advise-out",
        ];
        let out = run(&args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains(field), "{args:?}: {err}");
        assert!(!String::from_utf8_lossy(&out.stdout).contains("calibration"));
        assert!(!Path::new("absent-advise-out").exists());
    }
}
