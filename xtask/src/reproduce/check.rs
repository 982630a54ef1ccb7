//! The regression check: `results.json` against expected values committed in
//! `fixtures/reproduce/`, with stated tolerances, and a readable list of differences.
//!
//! Every value of the expected file is compared (timings are left out of it when blessing):
//! strings, booleans and counts (integers) exactly; floats within
//! `ABS_TOL + REL_TOL·|expected|`; arrays element by element, and their lengths exactly.

use std::path::PathBuf;

use serde_json::Value;

use super::Results;

/// Absolute part of the float tolerance (m/s for RMSE values).
pub const ABS_TOL: f64 = 0.02;
/// Relative part of the float tolerance.
pub const REL_TOL: f64 = 0.05;

/// The expected-values file of a configuration.
pub fn expected_path(quick: bool) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../fixtures/reproduce")
        .join(if quick {
            "expected-quick.json"
        } else {
            "expected-full.json"
        })
}

/// The expected-values file for `results`: everything but the timings.
pub fn expected_of(results: &Results) -> anyhow::Result<String> {
    let mut v = serde_json::to_value(results)?;
    if let Value::Object(m) = &mut v {
        m.remove("timings_s");
    }
    Ok(serde_json::to_string_pretty(&v)? + "\n")
}

/// Differences of `actual` from `expected`, one line each (empty: they match).
pub fn compare(actual: &Value, expected: &Value) -> Vec<String> {
    let mut out = Vec::new();
    walk("", actual, expected, &mut out);
    out
}

fn walk(path: &str, a: &Value, e: &Value, out: &mut Vec<String>) {
    match (a, e) {
        (Value::Object(am), Value::Object(em)) => {
            for (k, ev) in em {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                match am.get(k) {
                    Some(av) => walk(&p, av, ev, out),
                    None => out.push(format!("{p}: missing (expected {ev})")),
                }
            }
        }
        (Value::Array(aa), Value::Array(ea)) => {
            if aa.len() != ea.len() {
                out.push(format!(
                    "{path}: {} entries, expected {}",
                    aa.len(),
                    ea.len()
                ));
                return;
            }
            for (i, (av, ev)) in aa.iter().zip(ea).enumerate() {
                walk(&format!("{path}[{i}]"), av, ev, out);
            }
        }
        (Value::Number(an), Value::Number(en)) => {
            if en.is_f64() || an.is_f64() {
                let (x, y) = (
                    an.as_f64().unwrap_or(f64::NAN),
                    en.as_f64().unwrap_or(f64::NAN),
                );
                let tol = ABS_TOL + REL_TOL * y.abs();
                // NaN (an RMSE that could not be computed) never matches.
                let within = (x - y).abs() <= tol;
                if !within {
                    out.push(format!("{path}: {x:.4}, expected {y:.4} ± {tol:.4}"));
                }
            } else if an != en {
                out.push(format!("{path}: {an}, expected {en}"));
            }
        }
        _ if a == e => {}
        _ => out.push(format!("{path}: {a}, expected {e}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn sample() -> Value {
        json!({
            "data": {"runs": 23, "test_runs": ["p01-r1", "p02-r2"]},
            "protocol1": {"lstm": {"v_rmse": 1.50, "v_rmse_per_step": [0.5, 1.0]}},
            "training": {"best_val_loss": null}
        })
    }

    #[test]
    fn identical_results_match() {
        assert!(compare(&sample(), &sample()).is_empty());
    }

    #[test]
    fn within_tolerance_matches() {
        let mut a = sample();
        // 1.50 ± (0.02 + 0.075): 1.58 is inside.
        a["protocol1"]["lstm"]["v_rmse"] = json!(1.58);
        assert!(compare(&a, &sample()).is_empty());
    }

    #[test]
    fn perturbed_value_beyond_tolerance_fails_readably() {
        let mut e = sample();
        e["protocol1"]["lstm"]["v_rmse"] = json!(1.70);
        let d = compare(&sample(), &e);
        assert_eq!(d.len(), 1, "{d:?}");
        assert!(
            d[0].starts_with("protocol1.lstm.v_rmse: 1.5000, expected 1.7000"),
            "{}",
            d[0]
        );
        let mut e = sample();
        e["protocol1"]["lstm"]["v_rmse_per_step"][1] = json!(1.2);
        assert_eq!(
            compare(&sample(), &e),
            vec!["protocol1.lstm.v_rmse_per_step[1]: 1.0000, expected 1.2000 ± 0.0800".to_owned()]
        );
    }

    #[test]
    fn counts_strings_and_shapes_are_exact() {
        let mut e = sample();
        e["data"]["runs"] = json!(24);
        e["data"]["test_runs"][1] = json!("p03-r1");
        let d = compare(&sample(), &e);
        assert_eq!(d.len(), 2, "{d:?}");
        let mut e = sample();
        e["protocol1"]["lstm"]["v_rmse_per_step"] = json!([0.5]);
        assert_eq!(compare(&sample(), &e).len(), 1);
        let mut e = sample();
        e["extra"] = json!(1);
        assert_eq!(
            compare(&sample(), &e),
            vec!["extra: missing (expected 1)".to_owned()]
        );
    }

    #[test]
    fn nan_never_matches() {
        let mut a = sample();
        a["protocol1"]["lstm"]["v_rmse"] = Value::Null;
        assert_eq!(compare(&a, &sample()).len(), 1);
    }
}
