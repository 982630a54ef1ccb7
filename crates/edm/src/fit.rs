//! Fitting the EDM to one recorded run: the cost the genetic algorithm in `calibrate`
//! minimises.
//!
//! Objective: with genes `[a, b, delta, theta0, c1]` (other parameters from the base), the EDM
//! is simulated from the run's first sample `(t_0, x_0, v_0)` at the run's step `dt` for
//! `n − 1` steps, tracking the given advisory (normally the run's own); the cost is
//! `sqrt( Σ_{k=1}^{n−1} (v_sim(t_0 + k·dt) − v_rec[k])² / (n − 1) )`, m/s. Genomes outside
//! the bounds or otherwise invalid cost `+∞`.

use traces::{Advisory, Route, Run};

use crate::engine::{Engine, Sink, Start};
use crate::law::EdmLaw;
use crate::reference::{AdvisoryRef, slopes};
use crate::simulate::State;
use crate::{EdmError, EdmParams, gene_bounds};

/// The fitting problem for one run.
#[derive(Debug, Clone)]
pub struct EdmFit<'a> {
    route: &'a Route,
    advisory: &'a Advisory,
    run: &'a Run,
    base: EdmParams,
    bounds: [(f64, f64); 5],
    /// The advisory's segment slopes, computed once for every cost evaluation.
    slopes: Vec<f64>,
}

impl<'a> EdmFit<'a> {
    /// The problem of fitting `run` (driven on `route` with `advisory`), genes bounded by
    /// [`crate::PARAM_TABLE`], every non-calibrated parameter from `base`.
    pub fn new(route: &'a Route, advisory: &'a Advisory, run: &'a Run, base: EdmParams) -> Self {
        Self {
            route,
            advisory,
            run,
            base,
            bounds: gene_bounds(),
            slopes: slopes(advisory),
        }
    }

    /// Narrower gene bounds (each must lie inside the table's range to be useful; genes
    /// outside the table's range still cost `+∞`).
    #[must_use]
    pub fn with_bounds(mut self, bounds: [(f64, f64); 5]) -> Self {
        self.bounds = bounds;
        self
    }

    /// The parameters a genome stands for.
    pub fn params(&self, genome: &[f64]) -> Result<EdmParams, EdmError> {
        EdmParams::from_genome(genome, &self.base)
    }

    /// RMSE between the simulated and the recorded speed for validated parameters, m/s.
    pub fn rmse(&self, params: &EdmParams) -> f64 {
        let c = self.run.channels();
        let start = Start::from(State {
            t_s: c.t_s[0],
            x_m: c.x_m[0],
            v_mps: c.v_mps[0],
        });
        let (mut eng, v0) = Engine::new(
            self.route,
            EdmLaw::new(params),
            AdvisoryRef::with_slopes(self.advisory, &self.slopes),
            None,
            &start,
        );
        let mut sink = SqErr {
            rec: &c.v_mps,
            sum: 0.0,
        };
        eng.run(
            start.state.t_s,
            start.state.x_m,
            v0,
            self.run.dt_s(),
            &mut sink,
        );
        let n = c.v_mps.len().saturating_sub(1).max(1);
        (sink.sum / n as f64).sqrt()
    }
}

/// Accumulates squared speed errors against the recording, without storing the simulation.
struct SqErr<'r> {
    rec: &'r [f64],
    sum: f64,
}

impl Sink for SqErr<'_> {
    #[inline]
    fn sample(&mut self, k: usize, _t: f64, _x: f64, v: f64, _a: f64, _v_ref: f64) -> bool {
        if k > 0 {
            let e = v - self.rec[k];
            self.sum += e * e;
        }
        k + 1 < self.rec.len()
    }
}

impl calibrate::Problem for EdmFit<'_> {
    fn bounds(&self) -> &[(f64, f64)] {
        &self.bounds
    }

    fn cost(&self, genome: &[f64]) -> f64 {
        match self.params(genome) {
            Ok(p) => self.rmse(&p),
            Err(_) => f64::INFINITY,
        }
    }
}
