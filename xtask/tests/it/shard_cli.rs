//! `--shard K/N` and `merge` end to end: over a directory of trace files, the merged parts of
//! `traces check --report`, `calibrate`, `edm evaluate` and `energy` are byte for byte the
//! unsharded outputs;
//! a bad `--shard` and a missing part are refused.

use crate::common;

use std::path::{Path, PathBuf};

use common::{fixture, xtask};

fn ok(cmd: &mut std::process::Command) -> String {
    let out = cmd.output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{cmd:?}\n{text}");
    text
}

/// Four trace files of 1, 3, 2 and 5 runs (the fixture's runs repeated), Parquet and CSV.
fn dataset(dir: &Path) -> PathBuf {
    let data = dir.join("data");
    std::fs::create_dir_all(&data).unwrap();
    for (i, (rows, ext)) in [
        (1, "parquet"),
        (1500, "csv"),
        (700, "parquet"),
        (2500, "parquet"),
    ]
    .into_iter()
    .enumerate()
    {
        ok(xtask()
            .args(["traces", "synth", "--from"])
            .arg(fixture("traces-small.parquet"))
            .args([
                "--rows",
                &rows.to_string(),
                "--id-prefix",
                &format!("f{i}-"),
                "--out",
            ])
            .arg(data.join(format!("part{i}.{ext}"))));
    }
    data
}

/// Runs `args` (with `{out}` standing for the output) unsharded and in `n` shards merged.
fn same_merged(dir: &Path, name: &str, n: usize, run: impl Fn(&Path, Option<&str>)) {
    let whole = dir.join(format!("whole-{name}"));
    run(&whole, None);
    let merged = dir.join(format!("merged-{name}"));
    for k in 1..=n {
        run(&merged, Some(&format!("{k}/{n}")));
    }
    ok(xtask().arg("merge").arg(&merged));
    assert_eq!(
        std::fs::read(&whole).unwrap(),
        std::fs::read(&merged).unwrap(),
        "{name} in {n} shards"
    );
}

#[test]
fn merged_shards_are_the_unsharded_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset(dir.path());
    for n in [1, 3, 5] {
        same_merged(dir.path(), &format!("check{n}.csv"), n, |out, shard| {
            let mut c = xtask();
            c.args(["traces", "check"])
                .arg(&data)
                .arg("--report")
                .arg(out);
            if let Some(s) = shard {
                c.args(["--shard", s]);
            }
            ok(&mut c);
        });
    }
    for name in ["fits.csv", "fits.parquet"] {
        same_merged(dir.path(), name, 3, |out, shard| {
            let mut c = xtask();
            c.args(["calibrate", "--data"])
                .arg(&data)
                .arg("--route")
                .arg(fixture("route.toml"))
                .arg("--out")
                .arg(out)
                .args(["--population", "10", "--generations", "2"]);
            if let Some(s) = shard {
                c.args(["--shard", s]);
            }
            ok(&mut c);
        });
    }
    // Closed-loop evaluation with the fits just made, and with one calibration for all.
    let fits = dir.path().join("whole-fits.csv");
    for (name, source) in [
        ("eval-fits.csv", ["--fits".as_ref(), fits.as_os_str()]),
        (
            "eval-moderate.parquet",
            ["--calibration".as_ref(), "moderate".as_ref()],
        ),
    ] {
        same_merged(dir.path(), name, 3, |out, shard| {
            let mut c = xtask();
            c.args(["edm", "evaluate", "--data"])
                .arg(&data)
                .arg("--route")
                .arg(fixture("route.toml"))
                .arg("--out")
                .arg(out)
                .args(source);
            if let Some(s) = shard {
                c.args(["--shard", s]);
            }
            ok(&mut c);
        });
    }
    // energy writes OUT/energy.csv: the folder stands for the output.
    let (whole, merged) = (dir.path().join("e-whole"), dir.path().join("e-merged"));
    let energy = |out: &Path, shard: Option<&str>| {
        let mut c = xtask();
        c.args(["energy", "--data"])
            .arg(&data)
            .args([
                "--vehicle",
                "2022-renault-zoe-ze50-r135",
                "--backend",
                "road-load",
            ])
            .arg("--out")
            .arg(out);
        if let Some(s) = shard {
            c.args(["--shard", s]);
        }
        ok(&mut c);
    };
    energy(&whole, None);
    for k in 1..=2 {
        energy(&merged, Some(&format!("{k}/2")));
    }
    ok(xtask().arg("merge").arg(merged.join("energy.csv")));
    assert_eq!(
        std::fs::read(whole.join("energy.csv")).unwrap(),
        std::fs::read(merged.join("energy.csv")).unwrap()
    );
    let rows = std::fs::read_to_string(whole.join("energy.csv")).unwrap();
    assert_eq!(rows.lines().count(), 1 + 1 + 3 + 2 + 5, "{rows}");
}

#[test]
fn a_bad_shard_and_a_missing_part_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    for bad in ["0/3", "4/3", "1/0", "2"] {
        let out = xtask()
            .args(["traces", "check"])
            .arg(fixture("traces-small.csv"))
            .args(["--shard", bad])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(bad), "{bad}: {err}");
    }
    let out_csv = dir.path().join("r.csv");
    ok(xtask()
        .args(["traces", "check"])
        .arg(fixture("traces-small.csv"))
        .args(["--shard", "2/3", "--report"])
        .arg(&out_csv));
    let out = xtask().arg("merge").arg(&out_csv).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("shard 1, 3 is missing"),
        "{err}"
    );
}
