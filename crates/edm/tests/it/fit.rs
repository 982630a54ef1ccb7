//! The fitting problem: zero cost at the generating parameters on noise-free EDM data, `+∞`
//! for invalid genomes, and recovery of known parameters from a noisy EDM run by a small
//! self-written random search and Nelder–Mead over the `calibrate::Problem` implementation.

use crate::common;

use calibrate::Problem;
use edm::{
    EdmFit, EdmParams, EdmParamsRaw, SimOptions, advisory_for_route, advisory_from_run,
    calibration, simulate_run,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use traces::{AdvisoryBasis, Run, RunRules};

fn truth() -> EdmParams {
    EdmParamsRaw {
        a: 1.9,
        b: 2.6,
        delta: 5.0,
        theta0: 0.8,
        c1: 1.15,
        ..calibration("moderate").unwrap().params.to_raw()
    }
    .check()
    .unwrap()
}

/// Nelder–Mead on the box (points clamped into the bounds), from `x` with an initial simplex
/// of 10 % of each range; `evals` cost evaluations at most.
fn nelder_mead(p: &dyn Problem, x: Vec<f64>, evals: usize) -> (Vec<f64>, f64) {
    let b = p.bounds().to_vec();
    let n = x.len();
    let clamp = |y: Vec<f64>| -> Vec<f64> {
        y.iter()
            .zip(&b)
            .map(|(v, (lo, hi))| v.clamp(*lo, *hi))
            .collect()
    };
    let mut pts: Vec<(f64, Vec<f64>)> = vec![(p.cost(&x), x.clone())];
    for i in 0..n {
        let mut y = x.clone();
        let d = 0.1 * (b[i].1 - b[i].0);
        y[i] = if y[i] + d <= b[i].1 {
            y[i] + d
        } else {
            y[i] - d
        };
        pts.push((p.cost(&y), y));
    }
    let mut used = n + 1;
    while used < evals {
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let worst = pts[n].clone();
        let centroid: Vec<f64> = (0..n)
            .map(|j| pts[..n].iter().map(|q| q.1[j]).sum::<f64>() / n as f64)
            .collect();
        let toward = |t: f64| -> Vec<f64> {
            clamp(
                (0..n)
                    .map(|j| centroid[j] + t * (worst.1[j] - centroid[j]))
                    .collect(),
            )
        };
        let r = toward(-1.0);
        let fr = p.cost(&r);
        used += 1;
        if fr < pts[0].0 {
            let e = toward(-2.0);
            let fe = p.cost(&e);
            used += 1;
            pts[n] = if fe < fr { (fe, e) } else { (fr, r) };
        } else if fr < pts[n - 1].0 {
            pts[n] = (fr, r);
        } else {
            let c = toward(0.5);
            let fc = p.cost(&c);
            used += 1;
            if fc < worst.0 {
                pts[n] = (fc, c);
            } else {
                // Shrink towards the best point.
                let best = pts[0].1.clone();
                for q in pts.iter_mut().skip(1) {
                    let y: Vec<f64> = (0..n).map(|j| best[j] + 0.5 * (q.1[j] - best[j])).collect();
                    *q = (p.cost(&y), y);
                    used += 1;
                }
            }
        }
    }
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (c, x) = pts.swap_remove(0);
    (x, c)
}

#[test]
fn zero_cost_at_the_generating_parameters() {
    let route = common::fixture_route();
    let adv = advisory_for_route(&route, &calibration("calm").unwrap().params, 0.1).unwrap();
    let p = truth();
    let run = simulate_run(&route, &adv, &p, &SimOptions::default()).unwrap();
    let fit = EdmFit::new(&route, &adv, &run, p);
    assert_eq!(fit.bounds().len(), 5);
    assert!(fit.cost(&p.to_genome()) < 1e-9);
    // The run's own displayed advisory (rebuilt by position) reproduces it as well.
    let shown = advisory_from_run(&run, AdvisoryBasis::Position).unwrap();
    let fit2 = EdmFit::new(&route, &shown, &run, p);
    assert!(
        fit2.cost(&p.to_genome()) < 0.05,
        "{}",
        fit2.cost(&p.to_genome())
    );
    // Other parameters cost more; invalid genomes cost +∞.
    assert!(fit.cost(&[1.0, 2.6, 5.0, 0.8, 1.15]) > 0.1);
    assert_eq!(fit.cost(&[1.9, 2.6, 5.0, 0.8]), f64::INFINITY);
    assert_eq!(fit.cost(&[99.0, 2.6, 5.0, 0.8, 1.15]), f64::INFINITY);
    assert_eq!(fit.cost(&[f64::NAN, 2.6, 5.0, 0.8, 1.15]), f64::INFINITY);
}

#[test]
fn recovers_known_parameters_from_a_noisy_run() {
    let route = common::fixture_route();
    // The posted limits as advisory: every stop is then the driver's own (an EDM advisory
    // already brakes for the stops, which leaves b and C1 nearly unobservable).
    let adv = common::limit_advisory(&route);
    let p = truth();
    let clean = simulate_run(&route, &adv, &p, &SimOptions::default()).unwrap();
    // Speed noise σ = 0.1 m/s (seeded), error channel kept consistent.
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let noise = Normal::new(0.0, 0.1).unwrap();
    let mut ch = clean.clone().into_channels();
    for i in 0..ch.len() {
        ch.v_mps[i] = (ch.v_mps[i] + noise.sample(&mut rng)).max(0.0);
        ch.err_mps[i] = ch.v_mps[i] - ch.v_ref_mps[i];
    }
    let noisy = Run::new("noisy", "test", ch, &RunRules::default()).unwrap();
    // Non-calibrated parameters from the truth; the genes start from the typical values.
    let fit = EdmFit::new(&route, &adv, &noisy, p);
    // A tiny global stage (seeded uniform samples over the bounds; the cost is multimodal
    // since arrival times decide which lights are red), then local refinement.
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let bounds = fit.bounds().to_vec();
    let mut samples: Vec<(f64, Vec<f64>)> = (0..200)
        .map(|_| {
            let g: Vec<f64> = bounds
                .iter()
                .map(|&(lo, hi)| rng.random_range(lo..hi))
                .collect();
            (fit.cost(&g), g)
        })
        .collect();
    samples.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (g, cost) = samples[..2]
        .iter()
        .map(|(_, g)| nelder_mead(&fit, g.clone(), 500))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    // The residual is the noise itself.
    assert!(cost < 0.15, "cost {cost}");
    let want = p.to_genome();
    let tol = [0.1, 0.1, 0.3, 0.02, 0.05];
    for i in 0..5 {
        assert!(
            (g[i] - want[i]).abs() <= tol[i],
            "gene {} = {} (true {}), genome {g:?}",
            edm::GENES[i],
            g[i],
            want[i]
        );
    }
}
