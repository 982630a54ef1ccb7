//! EDM parameters: the raw form read from parameter files, the validated form the simulator
//! accepts, the table of meanings and ranges, and the genome used by calibration.

use serde::{Deserialize, Serialize};

use crate::EdmError;

/// Meaning, unit, typical value and allowed range of one parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamInfo {
    /// Field name in [`EdmParamsRaw`] and in parameter files.
    pub name: &'static str,
    /// What it does.
    pub meaning: &'static str,
    /// SI unit (`-` when dimensionless).
    pub unit: &'static str,
    /// A typical value (also the default of the optional fields).
    pub typical: f64,
    /// Lowest allowed value (inclusive).
    pub min: f64,
    /// Highest allowed value (inclusive).
    pub max: f64,
}

/// Number of parameters.
pub const N_PARAMS: usize = 10;

/// Every parameter, in the field order of [`EdmParamsRaw`]. `docs/edm.md` reproduces it and the
/// genetic-algorithm bounds come from it, so there is one source for the ranges.
pub const PARAM_TABLE: [ParamInfo; N_PARAMS] = [
    ParamInfo {
        name: "a",
        meaning: "maximum acceleration",
        unit: "m/s²",
        typical: 1.5,
        min: 0.3,
        max: 4.0,
    },
    ParamInfo {
        name: "b",
        meaning: "maximum (comfortable) deceleration",
        unit: "m/s²",
        typical: 2.0,
        min: 0.5,
        max: 4.0,
    },
    ParamInfo {
        name: "delta",
        meaning: "aggressiveness exponent δ (higher: keeps accelerating hard closer to the target)",
        unit: "-",
        typical: 4.0,
        min: 1.0,
        max: 10.0,
    },
    ParamInfo {
        name: "theta0",
        meaning: "offset θ0 below the reference (the driver settles at v_r − θ0; negative: faster)",
        unit: "m/s",
        typical: 0.5,
        min: -3.0,
        max: 3.0,
    },
    ParamInfo {
        name: "c1",
        meaning: "braking-distance factor C1: stop mode starts at s_brake = C1·v²/(2b)",
        unit: "-",
        typical: 1.0,
        min: 0.5,
        max: 3.0,
    },
    ParamInfo {
        name: "dwell_s",
        meaning: "time at rest at a stop sign before leaving",
        unit: "s",
        typical: 2.0,
        min: 0.0,
        max: 10.0,
    },
    ParamInfo {
        name: "time_gap_s",
        meaning: "desired time gap T to a lead vehicle (car following)",
        unit: "s",
        typical: 1.5,
        min: 0.5,
        max: 3.0,
    },
    ParamInfo {
        name: "min_gap_m",
        meaning: "minimum bumper-to-bumper gap s0 to a lead vehicle at rest",
        unit: "m",
        typical: 2.0,
        min: 0.5,
        max: 10.0,
    },
    ParamInfo {
        name: "stop_margin_m",
        meaning: "distance before a stop line at which the driver aims to be at rest",
        unit: "m",
        typical: 2.0,
        min: 0.5,
        max: 4.0,
    },
    ParamInfo {
        name: "launch_mps",
        meaning: "lowest target speed when pulling away from rest under a position advisory",
        unit: "m/s",
        typical: 2.0,
        min: 0.5,
        max: 5.0,
    },
];

/// Names of the calibrated genes, in genome order.
pub const GENES: [&str; 5] = ["a", "b", "delta", "theta0", "c1"];

/// `(lo, hi)` of each gene, from [`PARAM_TABLE`].
pub fn gene_bounds() -> [(f64, f64); 5] {
    // The genes are the first five rows of the table, in the same order.
    std::array::from_fn(|i| (PARAM_TABLE[i].min, PARAM_TABLE[i].max))
}

fn typical(i: usize) -> f64 {
    PARAM_TABLE[i].typical
}
fn default_dwell() -> f64 {
    typical(5)
}
fn default_time_gap() -> f64 {
    typical(6)
}
fn default_min_gap() -> f64 {
    typical(7)
}
fn default_margin() -> f64 {
    typical(8)
}
fn default_launch() -> f64 {
    typical(9)
}

/// EDM parameters as written in a parameter file (TOML or JSON). Unchecked.
///
/// The five calibrated parameters are required; the others default to their typical value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EdmParamsRaw {
    /// Maximum acceleration, m/s².
    pub a: f64,
    /// Maximum deceleration, m/s².
    pub b: f64,
    /// Aggressiveness exponent δ.
    pub delta: f64,
    /// Offset from the reference θ0, m/s.
    pub theta0: f64,
    /// Braking-distance factor C1.
    pub c1: f64,
    /// Dwell at a stop sign, s.
    #[serde(default = "default_dwell")]
    pub dwell_s: f64,
    /// Car-following time gap T, s.
    #[serde(default = "default_time_gap")]
    pub time_gap_s: f64,
    /// Car-following minimum gap s0, m.
    #[serde(default = "default_min_gap")]
    pub min_gap_m: f64,
    /// Rest point before a stop line, m.
    #[serde(default = "default_margin")]
    pub stop_margin_m: f64,
    /// Lowest target when pulling away under a position advisory, m/s.
    #[serde(default = "default_launch")]
    pub launch_mps: f64,
}

impl Default for EdmParamsRaw {
    /// The typical value of every parameter.
    fn default() -> Self {
        Self::from_values(std::array::from_fn(typical))
    }
}

impl EdmParamsRaw {
    /// The values in [`PARAM_TABLE`] order.
    pub fn values(&self) -> [f64; N_PARAMS] {
        [
            self.a,
            self.b,
            self.delta,
            self.theta0,
            self.c1,
            self.dwell_s,
            self.time_gap_s,
            self.min_gap_m,
            self.stop_margin_m,
            self.launch_mps,
        ]
    }

    /// Parameters from values in [`PARAM_TABLE`] order (unchecked, like every raw form).
    pub const fn from_values(v: [f64; N_PARAMS]) -> Self {
        Self {
            a: v[0],
            b: v[1],
            delta: v[2],
            theta0: v[3],
            c1: v[4],
            dwell_s: v[5],
            time_gap_s: v[6],
            min_gap_m: v[7],
            stop_margin_m: v[8],
            launch_mps: v[9],
        }
    }

    /// Checks every value against [`PARAM_TABLE`] (finite, within `[min, max]`).
    pub fn check(&self) -> Result<EdmParams, EdmError> {
        for (info, value) in PARAM_TABLE.iter().zip(self.values()) {
            if !(value.is_finite() && value >= info.min && value <= info.max) {
                return Err(EdmError::Param {
                    name: info.name,
                    value,
                    min: info.min,
                    max: info.max,
                });
            }
        }
        Ok(EdmParams { raw: *self })
    }
}

/// Validated EDM parameters: every value finite and inside its documented range. The only form
/// the simulator accepts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdmParams {
    raw: EdmParamsRaw,
}

impl Default for EdmParams {
    /// Every parameter at its typical value.
    fn default() -> Self {
        Self {
            raw: EdmParamsRaw::default(),
        }
    }
}

impl EdmParams {
    /// Builds parameters from trusted literals; only for the crate's own tables, which a test
    /// checks against [`EdmParamsRaw::check`].
    pub(crate) const fn from_trusted(raw: EdmParamsRaw) -> Self {
        Self { raw }
    }

    /// Maximum acceleration a, m/s².
    pub fn a(&self) -> f64 {
        self.raw.a
    }
    /// Maximum deceleration b, m/s².
    pub fn b(&self) -> f64 {
        self.raw.b
    }
    /// Aggressiveness exponent δ.
    pub fn delta(&self) -> f64 {
        self.raw.delta
    }
    /// Offset θ0, m/s.
    pub fn theta0(&self) -> f64 {
        self.raw.theta0
    }
    /// Braking-distance factor C1.
    pub fn c1(&self) -> f64 {
        self.raw.c1
    }
    /// Dwell at a stop sign, s.
    pub fn dwell_s(&self) -> f64 {
        self.raw.dwell_s
    }
    /// Car-following time gap T, s.
    pub fn time_gap_s(&self) -> f64 {
        self.raw.time_gap_s
    }
    /// Car-following minimum gap s0, m.
    pub fn min_gap_m(&self) -> f64 {
        self.raw.min_gap_m
    }
    /// Rest point before a stop line, m.
    pub fn stop_margin_m(&self) -> f64 {
        self.raw.stop_margin_m
    }
    /// Lowest target when pulling away under a position advisory, m/s.
    pub fn launch_mps(&self) -> f64 {
        self.raw.launch_mps
    }

    /// Critical braking distance `s_brake = C1·v²/(2b)`, m, measured to the rest point.
    pub fn s_brake(&self, v: f64) -> f64 {
        self.raw.c1 * v * v / (2.0 * self.raw.b)
    }

    /// The raw form, for writing a parameter file.
    pub fn to_raw(&self) -> EdmParamsRaw {
        self.raw
    }

    /// The calibrated genes `[a, b, delta, theta0, c1]` (see [`GENES`]).
    pub fn to_genome(&self) -> [f64; 5] {
        [
            self.raw.a,
            self.raw.b,
            self.raw.delta,
            self.raw.theta0,
            self.raw.c1,
        ]
    }

    /// Parameters with the genes from `genome` (order [`GENES`]) and every other value from
    /// `base`; checked like a parameter file.
    pub fn from_genome(genome: &[f64], base: &EdmParams) -> Result<EdmParams, EdmError> {
        let &[a, b, delta, theta0, c1] = genome else {
            return Err(EdmError::Genome {
                expected: GENES.len(),
                got: genome.len(),
                names: GENES.join(", "),
            });
        };
        EdmParamsRaw {
            a,
            b,
            delta,
            theta0,
            c1,
            ..base.raw
        }
        .check()
    }
}
