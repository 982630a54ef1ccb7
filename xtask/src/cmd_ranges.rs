//! The ranges of the command line's numeric flags, checked by clap before any work starts
//! (issue 13): parsers for counts and reals, and the memory estimate a size is refused with
//! when it would not fit [`MEMORY_BUDGET`]. Each flag's range is in its `--help` text and on the
//! docs page of its command.

use std::fmt::Display;

/// Most memory a size flag may ask for, by the command's own estimate: 4 GiB, a sixth of the
/// 24-GiB machine the toolkit is measured on, so that the estimate's error, the data and other
/// processes still fit.
pub const MEMORY_BUDGET: u64 = 4 << 30;

/// Bytes of one sample of a run in memory: seven `f64` channels, the `Option<f64>` distance to
/// the next light and the one-byte phase.
pub const RUN_SAMPLE_BYTES: f64 = 7.0 * 8.0 + 16.0 + 1.0;

/// Bytes as a short human figure (GiB above 1 GiB, else MiB).
pub fn human_bytes(bytes: f64) -> String {
    const GIB: f64 = (1u64 << 30) as f64;
    if bytes >= 1024.0 * GIB {
        format!("{:.1} TiB", bytes / (1024.0 * GIB))
    } else if bytes >= GIB {
        format!("{:.1} GiB", bytes / GIB)
    } else {
        format!("{:.1} MiB", bytes / (1u64 << 20) as f64)
    }
}

/// Refuses `flag value` when `bytes` exceeds [`MEMORY_BUDGET`], saying what it would hold and
/// the most that fits (`most`, computed by the caller from the same estimate).
pub fn within_budget(
    flag: &str,
    value: impl Display,
    bytes: f64,
    what: &str,
    most: impl Display,
) -> anyhow::Result<()> {
    if bytes > MEMORY_BUDGET as f64 {
        anyhow::bail!(
            "{flag} {value} would hold ≈ {} of {what}; at most {most} fit in {}",
            human_bytes(bytes),
            human_bytes(MEMORY_BUDGET as f64)
        );
    }
    Ok(())
}

fn integer(s: &str) -> Result<u64, String> {
    s.trim()
        .parse::<u64>()
        .map_err(|e| format!("{s:?} is not a whole number ≥ 0: {e}"))
}

/// A whole number in `LO..=HI`.
pub fn count<const LO: usize, const HI: usize>(s: &str) -> Result<usize, String> {
    let v = integer(s)?;
    if (LO as u64..=HI as u64).contains(&v) {
        Ok(v as usize)
    } else {
        Err(format!("{v} is out of range: must be in {LO}..={HI}"))
    }
}

/// A finite number.
pub fn real(s: &str) -> Result<f64, String> {
    let x: f64 = s
        .trim()
        .parse()
        .map_err(|e| format!("{s:?} is not a number: {e}"))?;
    if x.is_finite() {
        Ok(x)
    } else {
        Err(format!("{s} is out of range: must be finite"))
    }
}

/// A finite number in `[lo, hi]` (`lo_open`: `(lo, hi]`).
pub fn real_in(s: &str, lo: f64, lo_open: bool, hi: f64) -> Result<f64, String> {
    let x = real(s)?;
    let above = if lo_open { x > lo } else { x >= lo };
    if above && x <= hi {
        Ok(x)
    } else {
        let open = if lo_open { "(" } else { "[" };
        Err(format!("{s} is out of range: must be in {open}{lo}, {hi}]"))
    }
}

/// A fraction in [0, 1] (noise levels).
pub fn unit_interval(s: &str) -> Result<f64, String> {
    real_in(s, 0.0, false, 1.0)
}

/// A SPaT cap in (0, `traces::learn::MAX_SPAT_CAP_S`] s.
pub fn spat_cap(s: &str) -> Result<f64, String> {
    real_in(s, 0.0, true, traces::learn::MAX_SPAT_CAP_S)
}

/// A fine-tuning rate of `lstmed adapt` in (0, 0.1].
pub fn adapt_lr(s: &str) -> Result<f64, String> {
    real_in(s, 0.0, true, 0.1)
}

/// The held-back share of `lstmed adapt` in [0.05, 0.5].
pub fn holdout(s: &str) -> Result<f64, String> {
    real_in(s, 0.05, false, 0.5)
}

/// Shortest simulation step of `edm advisory` / `edm simulate`, s.
pub const MIN_DT_S: f64 = 1e-3;
/// Longest simulation step, s (the EDM's own bound).
pub const MAX_DT_S: f64 = 10.0;
/// Longest drive the EDM simulates (`edm::SimOptions::default().max_duration_s`), s: with the
/// step it bounds the samples a simulation can hold.
const SIM_MAX_DURATION_S: f64 = 3600.0;

/// An EDM step in [[`MIN_DT_S`], [`MAX_DT_S`]] s. A finer step is refused with what a drive of
/// the longest duration would hold at it.
pub fn sim_step(s: &str) -> Result<f64, String> {
    let x = real(s)?;
    if x > 0.0 && x < MIN_DT_S {
        let samples = SIM_MAX_DURATION_S / x;
        return Err(format!(
            "{s} is out of range: must be in [{MIN_DT_S}, {MAX_DT_S}] s; a drive of up to \
             {SIM_MAX_DURATION_S} s at it would hold ≈ {samples:.2e} samples (≈ {})",
            human_bytes(samples * RUN_SAMPLE_BYTES)
        ));
    }
    real_in(s, MIN_DT_S, false, MAX_DT_S)
}

/// Longest closed-loop drive of `lstmed rollout`, s (a day).
pub const MAX_ROLLOUT_S: f64 = 86_400.0;

/// A rollout duration in (0, [`MAX_ROLLOUT_S`]] s.
pub fn rollout_duration(s: &str) -> Result<f64, String> {
    real_in(s, 0.0, true, MAX_ROLLOUT_S)
}
