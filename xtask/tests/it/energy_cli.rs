//! `cargo xtask energy` end to end on the fixtures: the table, the CSV's values, the vehicle
//! list and the unknown-vehicle error.

use std::path::Path;

use crate::common;
use common::{fixture, xtask};

/// The CSV as (header, rows of cells).
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_owned)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect();
    (header, rows)
}

#[test]
fn energy_scores_every_run_with_both_backends() {
    let dir = tempfile::tempdir().unwrap();
    let out = xtask()
        .arg("energy")
        .arg("--data")
        .arg(fixture("traces-small.parquet"))
        .arg("--route")
        .arg(fixture("route.toml"))
        .args([
            "--vehicle",
            "2022_Renault_Zoe_ZE50_R135",
            "--backend",
            "both",
        ])
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{text}\n{err}");
    assert!(
        text.contains("2 runs, 4 rows; 0 not followed, 0 failed"),
        "{text}"
    );
    let (header, rows) = read_csv(&dir.path().join("energy.csv"));
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    let value = |run: &str, backend: &str, column: &str| -> f64 {
        let r = rows
            .iter()
            .find(|r| r[col("run_id")] == run && r[col("backend")] == backend)
            .unwrap();
        r[col(column)].parse().unwrap()
    };
    assert_eq!(rows.len(), 4);
    assert!(rows.iter().all(|r| r[col("status")] == "ok"));
    assert!(
        rows.iter()
            .all(|r| r[col("vehicle")] == "2022-renault-zoe-ze50-r135")
    );
    // FASTSim on the 1 Hz samples of demo-r1 (60.9 s, 638 m by its right-hand rule):
    // 0.0646 kWh, 10.1 kWh/100 km. The road-load preset on the 10 Hz trace is within 8 % of it
    // (+5.8 %: a one-minute piece with a sub-second ripple, docs/energy.md); no fuel.
    let fs = value("demo-r1", "fastsim", "battery_kwh");
    assert!((fs - 0.0646).abs() < 5e-4, "{fs}");
    assert!((value("demo-r1", "fastsim", "distance_m") - 638.4).abs() < 0.5);
    let rl = value("demo-r1", "road-load", "battery_kwh");
    assert!((rl / fs - 1.0).abs() < 0.08, "{rl} vs {fs}");
    assert!(
        (value("demo-r1", "fastsim", "wheel_positive_kwh")
            - value("demo-r1", "road-load", "wheel_positive_kwh"))
        .abs()
            < 0.005
    );
    assert_eq!(value("demo-r2", "fastsim", "fuel_l"), 0.0);
    let per100 = value("demo-r2", "fastsim", "battery_kwh_per_100km");
    assert!(
        (per100
            - value("demo-r2", "fastsim", "battery_kwh")
                / value("demo-r2", "fastsim", "distance_m")
                * 1e5)
            .abs()
            < 1e-9
    );
    // The table shows both, with the road-load difference.
    assert!(
        text.contains("demo-r1") && text.contains("road-load") && text.contains(" %"),
        "{text}"
    );
}

#[test]
fn energy_conventional_car_reports_fuel() {
    let dir = tempfile::tempdir().unwrap();
    let out = xtask()
        .arg("energy")
        .arg("--data")
        .arg(fixture("traces-small.csv"))
        .arg("--route")
        .arg(fixture("route.toml"))
        .args(["--vehicle", "2012-ford-fusion"])
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (header, rows) = read_csv(&dir.path().join("energy.csv"));
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    assert_eq!(rows.len(), 2);
    for r in &rows {
        let fuel: f64 = r[col("fuel_l")].parse().unwrap();
        let per100: f64 = r[col("fuel_l_per_100km")].parse().unwrap();
        let batt: f64 = r[col("battery_kwh")].parse().unwrap();
        // 0.44 kWh of fuel over ~0.62 km: about 0.05 L, 8 L/100 km.
        assert!(
            fuel > 0.04 && fuel < 0.06 && per100 > 6.0 && per100 < 9.5,
            "{fuel} {per100}"
        );
        assert_eq!(batt, 0.0);
    }
}

#[test]
fn energy_unknown_vehicle_lists_the_available_ones() {
    let out = xtask()
        .arg("energy")
        .arg("--data")
        .arg(fixture("traces-small.parquet"))
        .args(["--vehicle", "1908-ford-model-t"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("unknown vehicle \"1908-ford-model-t\""),
        "{err}"
    );
    assert!(
        err.contains("2012-ford-fusion") && err.contains("2020-chevrolet-bolt-ev-thrml"),
        "{err}"
    );
    let out = xtask()
        .arg("energy")
        .arg("--data")
        .arg(fixture("traces-small.parquet"))
        .args([
            "--vehicle",
            "2016-nissan-leaf-30-kwh-thrml",
            "--backend",
            "road-load",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("road-load backend") && err.contains("2022-renault-zoe-ze50-r135"),
        "{err}"
    );
}

#[test]
fn energy_lists_the_vehicles() {
    let out = xtask()
        .args(["energy", "--list-vehicles"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for (name, kind) in [
        ("2012-ford-fusion", "conventional"),
        ("2016-toyota-prius-two", "hybrid"),
        ("2020-chevrolet-bolt-ev-thrml", "electric"),
        ("2022-renault-zoe-ze50-r135", "electric"),
        ("2016-nissan-leaf-30-kwh-thrml", "electric"),
    ] {
        let line = text
            .lines()
            .find(|l| l.contains(name))
            .unwrap_or_else(|| panic!("{name}:\n{text}"));
        assert!(line.contains(kind), "{line}");
    }
    assert!(text.contains("road-load presets"), "{text}");
}
