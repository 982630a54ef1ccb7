//! The regression check: results against expected values, field by field, with stated
//! tolerances and a readable list of differences.
//!
//! Every field is compared in both directions (a field only one side has is a difference, so
//! a new result cannot escape the check), except the top-level `timings_s`. Strings, booleans,
//! nulls and integers compare exactly; floats within `ABS_TOL + REL_TOL·|expected|`; arrays
//! element by element after their lengths.

use std::fmt;

use serde_json::Value;

use crate::Result;
use crate::results::Results;

/// Absolute part of the float tolerance (m/s for RMSE values).
pub const ABS_TOL: f64 = 0.02;
/// Relative part of the float tolerance.
pub const REL_TOL: f64 = 0.05;
/// Top-level fields never compared.
pub const UNCHECKED: [&str; 1] = ["timings_s"];

/// One difference between actual and expected results.
#[derive(Debug, Clone, PartialEq)]
pub struct Difference {
    /// Where, as `a.b[2].c`.
    pub path: String,
    /// What.
    pub kind: DifferenceKind,
}

/// What differs.
#[derive(Debug, Clone, PartialEq)]
pub enum DifferenceKind {
    /// The expected field is absent from the results.
    Missing {
        /// The expected value.
        expected: String,
    },
    /// The results have a field the expected file does not.
    Unexpected {
        /// The actual value.
        actual: String,
    },
    /// Arrays of different lengths.
    Length {
        /// Actual length.
        actual: usize,
        /// Expected length.
        expected: usize,
    },
    /// Floats further apart than the tolerance (NaN is never within it).
    Float {
        /// Actual value.
        actual: f64,
        /// Expected value.
        expected: f64,
        /// The tolerance applied.
        tolerance: f64,
    },
    /// Any other unequal values (strings, integers, booleans, null, types).
    Value {
        /// Actual value.
        actual: String,
        /// Expected value.
        expected: String,
    },
}

impl fmt::Display for Difference {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let p = &self.path;
        match &self.kind {
            DifferenceKind::Missing { expected } => write!(f, "{p}: missing (expected {expected})"),
            DifferenceKind::Unexpected { actual } => {
                write!(f, "{p}: not in the expected file (actual {actual})")
            }
            DifferenceKind::Length { actual, expected } => {
                write!(f, "{p}: {actual} entries, expected {expected}")
            }
            DifferenceKind::Float {
                actual,
                expected,
                tolerance,
            } => write!(
                f,
                "{p}: {actual:.4}, expected {expected:.4} ± {tolerance:.4}"
            ),
            DifferenceKind::Value { actual, expected } => {
                write!(f, "{p}: {actual}, expected {expected}")
            }
        }
    }
}

/// Differences of `actual` from `expected` (empty: they match).
pub fn compare(actual: &Value, expected: &Value) -> Vec<Difference> {
    let mut out = Vec::new();
    walk("", actual, expected, &mut out);
    out
}

/// Differences of `results` from the expected file's text (`path` names it in errors).
pub fn against_expected(results: &Results, expected: &str, path: &str) -> Result<Vec<Difference>> {
    // Parsing first gives a clear error for a file of another schema version.
    Results::from_json(expected, path)?;
    let e: Value = serde_json::from_str(expected)?;
    Ok(compare(&serde_json::to_value(results)?, &e))
}

fn join(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_owned()
    } else {
        format!("{path}.{key}")
    }
}

fn walk(path: &str, a: &Value, e: &Value, out: &mut Vec<Difference>) {
    let diff = |kind| Difference {
        path: path.to_owned(),
        kind,
    };
    match (a, e) {
        (Value::Object(am), Value::Object(em)) => {
            let skip = |k: &str| path.is_empty() && UNCHECKED.contains(&k);
            for (k, ev) in em.iter().filter(|(k, _)| !skip(k)) {
                match am.get(k) {
                    Some(av) => walk(&join(path, k), av, ev, out),
                    None => out.push(Difference {
                        path: join(path, k),
                        kind: DifferenceKind::Missing {
                            expected: ev.to_string(),
                        },
                    }),
                }
            }
            for (k, av) in am.iter().filter(|(k, _)| !skip(k)) {
                if !em.contains_key(k) {
                    out.push(Difference {
                        path: join(path, k),
                        kind: DifferenceKind::Unexpected {
                            actual: av.to_string(),
                        },
                    });
                }
            }
        }
        (Value::Array(aa), Value::Array(ea)) => {
            if aa.len() != ea.len() {
                out.push(diff(DifferenceKind::Length {
                    actual: aa.len(),
                    expected: ea.len(),
                }));
                return;
            }
            for (i, (av, ev)) in aa.iter().zip(ea).enumerate() {
                walk(&format!("{path}[{i}]"), av, ev, out);
            }
        }
        (Value::Number(an), Value::Number(en)) if an.is_f64() || en.is_f64() => {
            let (x, y) = (
                an.as_f64().unwrap_or(f64::NAN),
                en.as_f64().unwrap_or(f64::NAN),
            );
            let tolerance = ABS_TOL + REL_TOL * y.abs();
            // Written so that NaN on either side is a difference.
            let within = (x - y).abs() <= tolerance;
            if !within {
                out.push(diff(DifferenceKind::Float {
                    actual: x,
                    expected: y,
                    tolerance,
                }));
            }
        }
        _ if a == e => {}
        _ => out.push(diff(DifferenceKind::Value {
            actual: a.to_string(),
            expected: e.to_string(),
        })),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn sample() -> Value {
        json!({
            "data": {"runs": 23, "test_runs": ["p01-r1", "p02-r2"]},
            "protocol2": {"pooled": {"LSTM-ED": {"v_rmse": 1.50, "v_rmse_per_step": [0.5, 1.0]}}},
            "training": {"best_val_loss": null},
            "timings_s": {"total": 3.0}
        })
    }

    #[test]
    fn identical_results_match() {
        assert!(compare(&sample(), &sample()).is_empty());
    }

    #[test]
    fn within_tolerance_matches_and_timings_are_ignored() {
        let mut a = sample();
        // 1.50 ± (0.02 + 0.075): 1.58 is inside.
        a["protocol2"]["pooled"]["LSTM-ED"]["v_rmse"] = json!(1.58);
        a["timings_s"]["total"] = json!(99.0);
        assert!(compare(&a, &sample()).is_empty());
        // Timings absent on one side only: still no difference.
        a.as_object_mut().expect("object").remove("timings_s");
        assert!(compare(&a, &sample()).is_empty());
    }

    #[test]
    fn a_planted_float_beyond_tolerance_is_reported_with_its_path() {
        let mut e = sample();
        e["protocol2"]["pooled"]["LSTM-ED"]["v_rmse"] = json!(1.70);
        let d = compare(&sample(), &e);
        assert_eq!(
            d,
            vec![Difference {
                path: "protocol2.pooled.LSTM-ED.v_rmse".into(),
                kind: DifferenceKind::Float {
                    actual: 1.5,
                    expected: 1.7,
                    tolerance: ABS_TOL + REL_TOL * 1.7,
                },
            }]
        );
        assert_eq!(
            d[0].to_string(),
            "protocol2.pooled.LSTM-ED.v_rmse: 1.5000, expected 1.7000 ± 0.1050"
        );
        let mut e = sample();
        e["protocol2"]["pooled"]["LSTM-ED"]["v_rmse_per_step"][1] = json!(1.2);
        assert_eq!(
            compare(&sample(), &e)[0].to_string(),
            "protocol2.pooled.LSTM-ED.v_rmse_per_step[1]: 1.0000, expected 1.2000 ± 0.0800"
        );
    }

    #[test]
    fn counts_strings_and_shapes_are_exact() {
        let mut e = sample();
        e["data"]["runs"] = json!(24);
        e["data"]["test_runs"][1] = json!("p03-r1");
        let d = compare(&sample(), &e);
        assert_eq!(
            d.iter().map(|x| x.path.as_str()).collect::<Vec<_>>(),
            ["data.runs", "data.test_runs[1]"]
        );
        let mut e = sample();
        e["protocol2"]["pooled"]["LSTM-ED"]["v_rmse_per_step"] = json!([0.5]);
        assert_eq!(
            compare(&sample(), &e)[0].kind,
            DifferenceKind::Length {
                actual: 2,
                expected: 1
            }
        );
    }

    #[test]
    fn fields_on_one_side_only_are_differences_both_ways() {
        let mut e = sample();
        e["extra"] = json!(1);
        assert_eq!(
            compare(&sample(), &e)[0].to_string(),
            "extra: missing (expected 1)"
        );
        let mut a = sample();
        a["protocol2"]["pooled"]["IDM"] = json!({"v_rmse": 2.0});
        let d = compare(&a, &sample());
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].path, "protocol2.pooled.IDM");
        assert!(matches!(d[0].kind, DifferenceKind::Unexpected { .. }));
    }

    #[test]
    fn nan_and_null_never_match_a_number() {
        let mut a = sample();
        a["protocol2"]["pooled"]["LSTM-ED"]["v_rmse"] = Value::Null;
        assert_eq!(compare(&a, &sample()).len(), 1);
        let mut a = sample();
        a["training"]["best_val_loss"] = json!(0.1);
        assert_eq!(compare(&a, &sample()).len(), 1);
    }
}
