//! Golden run: calibration `moderate` following its own advisory on `fixtures/route.toml`,
//! compared with `fixtures/edm/golden_moderate.csv` at 1 Hz within an absolute tolerance.
//! `EDM_BLESS=1` rewrites the file instead (see `fixtures/edm/README.md`).

use crate::common;

use edm::{SimOptions, advisory_for_route, calibration, simulate_run};

/// Allowed absolute difference in every column (s, m, m/s, m/s²). The file holds 9 decimals;
/// the arithmetic is deterministic, so only a change of the model should exceed this.
const TOL: f64 = 1e-6;

/// Every tenth 10 Hz sample (1 Hz), plus the last one.
const EVERY: usize = 10;

const HEADER: &str = "t_s,x_m,v_mps,a_mps2,v_ref_mps";

fn path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/edm/golden_moderate.csv")
}

fn rows() -> Vec<[f64; 5]> {
    let route = common::fixture_route();
    let p = calibration("moderate").unwrap().params;
    let adv = advisory_for_route(&route, &p, 0.1).unwrap();
    let run = simulate_run(&route, &adv, &p, &SimOptions::default()).unwrap();
    let c = run.channels();
    let n = run.len();
    (0..n)
        .filter(|i| i % EVERY == 0 || *i == n - 1)
        .map(|i| [c.t_s[i], c.x_m[i], c.v_mps[i], c.a_mps2[i], c.v_ref_mps[i]])
        .collect()
}

#[test]
fn golden_moderate_run() {
    let got = rows();
    if std::env::var_os("EDM_BLESS").is_some_and(|v| v == "1") {
        let mut text = format!("{HEADER}\n");
        for r in &got {
            let cells: Vec<String> = r.iter().map(|v| format!("{v:.9}")).collect();
            text.push_str(&cells.join(","));
            text.push('\n');
        }
        std::fs::write(path(), text).unwrap();
        return;
    }
    let text =
        std::fs::read_to_string(path()).expect("golden file (run with EDM_BLESS=1 to create)");
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(HEADER));
    let want: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    assert_eq!(want.len(), got.len(), "row count");
    for (i, (w, g)) in want.iter().zip(&got).enumerate() {
        for (j, (a, b)) in w.iter().zip(g).enumerate() {
            assert!(
                (a - b).abs() <= TOL,
                "row {} column {}: golden {a}, now {b}",
                i + 2,
                HEADER.split(',').nth(j).unwrap()
            );
        }
    }
}
