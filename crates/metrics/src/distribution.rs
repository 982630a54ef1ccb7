//! One-sample distributions: bins, histograms and summaries (mean, spread, median, mode).
//!
//! Non-finite values (NaN, ±∞) carry no position on the axis: histograms and summaries leave
//! them out and count them ([`Histogram::non_finite`], [`Summary::non_finite`]), so a caller can
//! report how many were dropped instead of getting a NaN mean.

use crate::MetricsError;

/// Bins as a caller writes them. Unchecked: [`BinSpec::check`] makes a [`Bins`].
#[derive(Debug, Clone, PartialEq)]
pub enum BinSpec {
    /// Explicit edges `e₀ < e₁ < … < e_k` (k ≥ 1 bins).
    Edges(Vec<f64>),
    /// `bins` equal-width bins spanning `[lo, hi]`.
    Uniform {
        /// Lower edge.
        lo: f64,
        /// Upper edge (> `lo`).
        hi: f64,
        /// Number of bins (≥ 1).
        bins: usize,
    },
}

impl BinSpec {
    /// Validates the spec: edges finite and strictly increasing, at least one bin.
    pub fn check(&self) -> Result<Bins, MetricsError> {
        let edges = match self {
            Self::Edges(e) => e.clone(),
            &Self::Uniform { lo, hi, bins } => {
                if bins == 0 {
                    return Err(MetricsError::Invalid {
                        field: "bins",
                        value: "0".into(),
                        reason: "must be ≥ 1",
                    });
                }
                if !(lo.is_finite() && hi.is_finite() && hi > lo) {
                    return Err(MetricsError::Invalid {
                        field: "lo, hi",
                        value: format!("{lo}, {hi}"),
                        reason: "must be finite with hi > lo",
                    });
                }
                let w = (hi - lo) / bins as f64;
                // Set the last edge to `hi` exactly so that `hi` itself is inside.
                (0..=bins)
                    .map(|i| if i == bins { hi } else { lo + w * i as f64 })
                    .collect()
            }
        };
        if edges.len() < 2 {
            return Err(MetricsError::Invalid {
                field: "edges",
                value: edges.len().to_string(),
                reason: "need at least two edges (one bin)",
            });
        }
        for (i, &e) in edges.iter().enumerate() {
            if !e.is_finite() || (i > 0 && e <= edges[i - 1]) {
                return Err(MetricsError::BadEdges { index: i, value: e });
            }
        }
        Ok(Bins { edges })
    }
}

/// Checked bin edges: finite, strictly increasing, at least one bin.
///
/// Bin `i` is `[eᵢ, eᵢ₊₁)`, except the last, which is closed `[e_{k−1}, e_k]` so that the upper
/// edge belongs to the histogram.
#[derive(Debug, Clone, PartialEq)]
pub struct Bins {
    edges: Vec<f64>,
}

impl Bins {
    /// `bins` equal-width bins over `[lo, hi]`.
    pub fn uniform(lo: f64, hi: f64, bins: usize) -> Result<Self, MetricsError> {
        BinSpec::Uniform { lo, hi, bins }.check()
    }

    /// Bins from explicit edges.
    pub fn from_edges(edges: Vec<f64>) -> Result<Self, MetricsError> {
        BinSpec::Edges(edges).check()
    }

    /// `bins` equal-width bins spanning every finite value of every sample: the shared bins
    /// that make histograms of several samples comparable. A range of zero width (all values
    /// equal) is widened to ±0.5 around the value.
    pub fn covering(samples: &[&[f64]], bins: usize) -> Result<Self, MetricsError> {
        let (lo, hi) = samples
            .iter()
            .flat_map(|s| s.iter())
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        if lo > hi {
            return Err(MetricsError::empty("finite values to bin"));
        }
        let (lo, hi) = if hi > lo {
            (lo, hi)
        } else {
            (lo - 0.5, hi + 0.5)
        };
        Self::uniform(lo, hi, bins)
    }

    /// The edges, `len() + 1` of them.
    pub fn edges(&self) -> &[f64] {
        &self.edges
    }

    /// Number of bins.
    pub fn len(&self) -> usize {
        self.edges.len() - 1
    }

    /// Always false: checked bins hold at least one bin.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Lowest edge.
    pub fn lo(&self) -> f64 {
        self.edges[0]
    }

    /// Highest edge.
    pub fn hi(&self) -> f64 {
        self.edges[self.edges.len() - 1]
    }

    /// The bin holding `v`, `None` outside `[lo, hi]` or for a non-finite `v`.
    pub fn index_of(&self, v: f64) -> Option<usize> {
        if !(v >= self.lo() && v <= self.hi()) {
            return None;
        }
        // Number of edges ≤ v, minus one; the upper edge falls into the last bin.
        let i = self.edges.partition_point(|&e| e <= v) - 1;
        Some(i.min(self.len() - 1))
    }
}

/// Counts of values per bin, with what fell outside.
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    bins: Bins,
    counts: Vec<usize>,
    below: usize,
    above: usize,
    non_finite: usize,
}

impl Histogram {
    /// Counts `values` into `bins`. Non-finite values and values outside the bins are left out
    /// and counted separately.
    pub fn new(values: &[f64], bins: &Bins) -> Self {
        let mut h = Self {
            counts: vec![0; bins.len()],
            bins: bins.clone(),
            below: 0,
            above: 0,
            non_finite: 0,
        };
        for &v in values {
            match bins.index_of(v) {
                Some(i) => h.counts[i] += 1,
                None if !v.is_finite() => h.non_finite += 1,
                None if v < bins.lo() => h.below += 1,
                None => h.above += 1,
            }
        }
        h
    }

    /// Counts `values` into `bins` equal-width bins over `[lo, hi]`.
    pub fn uniform(values: &[f64], lo: f64, hi: f64, bins: usize) -> Result<Self, MetricsError> {
        Ok(Self::new(values, &Bins::uniform(lo, hi, bins)?))
    }

    /// Counts `values` into bins with explicit `edges`.
    pub fn with_edges(values: &[f64], edges: Vec<f64>) -> Result<Self, MetricsError> {
        Ok(Self::new(values, &Bins::from_edges(edges)?))
    }

    /// The bins.
    pub fn bins(&self) -> &Bins {
        &self.bins
    }

    /// The edges.
    pub fn edges(&self) -> &[f64] {
        self.bins.edges()
    }

    /// Count per bin.
    pub fn counts(&self) -> &[usize] {
        &self.counts
    }

    /// Values inside the bins.
    pub fn in_range(&self) -> usize {
        self.counts.iter().sum()
    }

    /// Finite values below the lowest edge.
    pub fn below(&self) -> usize {
        self.below
    }

    /// Finite values above the highest edge.
    pub fn above(&self) -> usize {
        self.above
    }

    /// NaN and infinite values, left out.
    pub fn non_finite(&self) -> usize {
        self.non_finite
    }

    /// Centre of each bin.
    pub fn centres(&self) -> Vec<f64> {
        self.edges()
            .windows(2)
            .map(|w| 0.5 * (w[0] + w[1]))
            .collect()
    }

    /// Share of the in-range values in each bin (sums to 1; all 0 when the histogram is empty).
    pub fn fractions(&self) -> Vec<f64> {
        let n = self.in_range();
        self.counts
            .iter()
            .map(|&c| if n == 0 { 0.0 } else { c as f64 / n as f64 })
            .collect()
    }

    /// Probability density per bin, `countᵢ / (in_range · widthᵢ)`, in 1/unit of the values:
    /// it integrates to 1 over the bins, whatever their widths (all 0 when empty).
    pub fn densities(&self) -> Vec<f64> {
        self.fractions()
            .iter()
            .zip(self.edges().windows(2))
            .map(|(f, w)| f / (w[1] - w[0]))
            .collect()
    }

    /// Centre of the fullest bin (the lowest one on a tie); `None` when no value is in range.
    ///
    /// With unequal widths this is the bin with the most values, not the highest density.
    pub fn mode(&self) -> Option<f64> {
        let (i, &c) = self
            .counts
            .iter()
            .enumerate()
            .rev()
            .max_by_key(|&(_, c)| *c)?;
        (c > 0).then(|| 0.5 * (self.edges()[i] + self.edges()[i + 1]))
    }
}

/// Summary statistics of one sample's finite values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Finite values summarised.
    pub n: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// Population standard deviation `√(Σ (xᵢ − mean)² / n)` (divides by `n`, not `n − 1`;
    /// see [`Summary::sample_std`]).
    pub std: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// Median (mean of the two middle values when `n` is even).
    pub median: f64,
    /// Centre of the fullest histogram bin ([`Histogram::mode`]).
    pub mode_from_histogram: f64,
    /// NaN and infinite values left out.
    pub non_finite: usize,
}

impl Summary {
    /// Summarises `values`; the mode comes from `bins` equal-width bins over `[min, max]` of the
    /// finite values.
    pub fn of(values: &[f64], bins: usize) -> Result<Self, MetricsError> {
        let b = Bins::covering(&[values], bins)?;
        Self::with_bins(values, &b)
    }

    /// Summarises `values`; the mode comes from a histogram over the given bins (use the same
    /// bins for samples that are compared). Refuses when no finite value lies in the bins.
    pub fn with_bins(values: &[f64], bins: &Bins) -> Result<Self, MetricsError> {
        let mut x: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        let non_finite = values.len() - x.len();
        if x.is_empty() {
            return Err(MetricsError::empty("finite values to summarise"));
        }
        let mode = Histogram::new(&x, bins)
            .mode()
            .ok_or_else(|| MetricsError::empty("values inside the histogram bins"))?;
        x.sort_by(f64::total_cmp);
        let n = x.len();
        let nf = n as f64;
        // Two passes: the deviations from the mean avoid the cancellation of Σx² − n·mean².
        let mean = x.iter().sum::<f64>() / nf;
        let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / nf;
        let median = if n % 2 == 1 {
            x[n / 2]
        } else {
            0.5 * (x[n / 2 - 1] + x[n / 2])
        };
        Ok(Self {
            n,
            mean,
            std: var.sqrt(),
            min: x[0],
            max: x[n - 1],
            median,
            mode_from_histogram: mode,
            non_finite,
        })
    }

    /// Sample standard deviation `√(Σ (xᵢ − mean)² / (n − 1))`; `None` for a single value.
    pub fn sample_std(&self) -> Option<f64> {
        (self.n >= 2).then(|| self.std * (self.n as f64 / (self.n - 1) as f64).sqrt())
    }
}

#[cfg(test)]
mod tests {
    //! Hand-computed histograms and summaries, and the refusals.

    use super::*;

    const TOL: f64 = 1e-12;

    #[test]
    fn counts_edges_and_outsiders() {
        let v = [0.0, 0.5, 1.0, 1.5, 2.0, -1.0, 3.0, f64::NAN, f64::INFINITY];
        let h = Histogram::uniform(&v, 0.0, 2.0, 2).unwrap();
        // [0, 1): 0, 0.5; [1, 2]: 1, 1.5, 2 (upper edge closed).
        assert_eq!(h.counts(), &[2, 3]);
        assert_eq!((h.below(), h.above(), h.non_finite()), (1, 1, 2));
        assert_eq!(h.in_range(), 5);
        assert_eq!(h.centres(), vec![0.5, 1.5]);
        let d = h.densities();
        assert!((d[0] - 0.4).abs() < TOL && (d[1] - 0.6).abs() < TOL);
        assert_eq!(h.mode(), Some(1.5));
    }

    #[test]
    fn unequal_widths_integrate_to_one() {
        let h = Histogram::with_edges(&[0.1, 0.2, 0.3, 2.0, 3.5], vec![0.0, 1.0, 4.0]).unwrap();
        assert_eq!(h.counts(), &[3, 2]);
        let d = h.densities();
        let integral: f64 = d
            .iter()
            .zip(h.edges().windows(2))
            .map(|(d, w)| d * (w[1] - w[0]))
            .sum();
        assert!((integral - 1.0).abs() < TOL);
        assert!((d[1] - 2.0 / 5.0 / 3.0).abs() < TOL);
    }

    #[test]
    fn mode_ties_take_the_lowest_bin_and_empty_has_none() {
        let h = Histogram::uniform(&[0.2, 0.7, 2.5], 0.0, 3.0, 3).unwrap();
        assert_eq!(h.counts(), &[2, 0, 1]);
        assert_eq!(h.mode(), Some(0.5));
        let tie = Histogram::uniform(&[0.5, 2.5], 0.0, 3.0, 3).unwrap();
        assert_eq!(tie.mode(), Some(0.5));
        assert_eq!(Histogram::uniform(&[], 0.0, 1.0, 4).unwrap().mode(), None);
    }

    #[test]
    fn refuses_bad_bins() {
        assert!(matches!(
            Bins::uniform(0.0, 1.0, 0),
            Err(MetricsError::Invalid { field: "bins", .. })
        ));
        assert!(Bins::uniform(1.0, 1.0, 3).is_err());
        assert!(Bins::uniform(f64::NAN, 1.0, 3).is_err());
        assert_eq!(
            Bins::from_edges(vec![0.0, 1.0, 1.0]),
            Err(MetricsError::BadEdges {
                index: 2,
                value: 1.0
            })
        );
        assert!(Bins::from_edges(vec![0.0]).is_err());
        assert!(Bins::covering(&[&[f64::NAN]], 3).is_err());
        let b = Bins::covering(&[&[2.0, 2.0]], 2).unwrap();
        assert_eq!(b.edges(), &[1.5, 2.0, 2.5]);
    }

    #[test]
    fn summary_by_hand() {
        let v = [4.0, 1.0, 3.0, 2.0, f64::NAN, 2.0];
        let s = Summary::with_bins(&v, &Bins::uniform(0.5, 4.5, 4).unwrap()).unwrap();
        assert_eq!(s.n, 5);
        assert_eq!(s.non_finite, 1);
        assert!((s.mean - 2.4).abs() < TOL);
        // deviations: 1.6, −1.4, 0.6, −0.4, −0.4 → squares sum 5.2
        assert!((s.std - (5.2f64 / 5.0).sqrt()).abs() < TOL);
        assert!((s.sample_std().unwrap() - (5.2f64 / 4.0).sqrt()).abs() < TOL);
        assert_eq!((s.min, s.max, s.median), (1.0, 4.0, 2.0));
        assert_eq!(s.mode_from_histogram, 2.0);
        let even = Summary::of(&[1.0, 2.0, 3.0, 10.0], 3).unwrap();
        assert!((even.median - 2.5).abs() < TOL);
        assert_eq!(Summary::of(&[7.0], 5).unwrap().sample_std(), None);
        assert!(Summary::of(&[f64::NAN], 5).is_err());
        assert!(Summary::with_bins(&[9.0], &Bins::uniform(0.0, 1.0, 2).unwrap()).is_err());
    }
}
