//! Attention noise on the speed a driver aims at: an Ornstein–Uhlenbeck process passed through
//! three first-order smoothing stages, in exact discrete time.
//!
//! The OU process alone is rough (its derivative is white), so it would make the pedal jitter;
//! drifting attention is smooth, and the cascade gives it a spectrum that peaks at periods of
//! tens of seconds, as in real speed keeping. The output is scaled to a chosen stationary
//! standard deviation, computed exactly for the discrete system (Lyapunov equation by
//! doubling), and the state starts from its stationary distribution (by a burn-in).

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// Number of states: the OU process and three smoothing stages.
const N: usize = 4;
/// Doubling steps of the Lyapunov sum: covers 2^40 samples, far beyond any time constant.
const DOUBLINGS: usize = 40;
/// Burn-in, in multiples of the slowest time scale.
const BURN_IN: f64 = 8.0;

type Mat = [[f64; N]; N];

fn mul(a: &Mat, b: &Mat) -> Mat {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..N).map(|k| a[i][k] * b[k][j]).sum()))
}

fn transpose(a: &Mat) -> Mat {
    std::array::from_fn(|i| std::array::from_fn(|j| a[j][i]))
}

/// The attention process of one drive.
#[derive(Debug, Clone)]
pub(crate) struct Attention {
    rho: f64,
    innovation: f64,
    smooth: f64,
    state: [f64; N],
    gain: f64,
}

impl Attention {
    /// Stationary standard deviation `sd`, OU correlation time `tau_s` (> 0), smoothing time
    /// `smooth_s` (≥ 0; 0: no smoothing), step `dt_s`.
    pub(crate) fn new(sd: f64, tau_s: f64, smooth_s: f64, dt_s: f64, rng: &mut impl Rng) -> Self {
        let mut a = Self::settings(sd, tau_s, smooth_s, dt_s);
        let z: f64 = StandardNormal.sample(rng);
        a.state = [z; N];
        let burn = (BURN_IN * tau_s.max(3.0 * smooth_s) / dt_s).ceil() as usize;
        for _ in 0..burn {
            a.step(rng);
        }
        a
    }

    /// The process's settings with a zero state.
    fn settings(sd: f64, tau_s: f64, smooth_s: f64, dt_s: f64) -> Self {
        let rho = (-dt_s / tau_s).exp();
        let smooth = if smooth_s > 0.0 {
            1.0 - (-dt_s / smooth_s).exp()
        } else {
            1.0
        };
        let mut a = Self {
            rho,
            innovation: (1.0 - rho * rho).sqrt(),
            smooth,
            state: [0.0; N],
            gain: 1.0,
        };
        let ratio = a.output_sd();
        a.gain = if ratio > 0.0 { sd / ratio } else { 0.0 };
        a
    }

    /// This state under other settings: the attention of a driver of other habits who is,
    /// in units of their own spread, where this one is now.
    pub(crate) fn retuned(&self, sd: f64, tau_s: f64, smooth_s: f64, dt_s: f64) -> Self {
        let mut a = Self::settings(sd, tau_s, smooth_s, dt_s);
        a.state = self.state;
        a
    }

    /// The linear system `s' = A s + B z` of one step (unit OU variance).
    fn system(&self) -> (Mat, [f64; N]) {
        let (r, q, c) = (self.rho, self.innovation, self.smooth);
        let mut a = [[0.0; N]; N];
        let mut b = [0.0; N];
        a[0][0] = r;
        b[0] = q;
        // Each stage moves towards the *updated* previous stage.
        for i in 1..N {
            let prev = a[i - 1];
            for (aij, pj) in a[i].iter_mut().zip(prev) {
                *aij = c * pj;
            }
            a[i][i] += 1.0 - c;
            b[i] = c * b[i - 1];
        }
        (a, b)
    }

    /// Stationary standard deviation of the last stage for a unit-variance OU input:
    /// `P = Σ A^k B Bᵀ (A^k)ᵀ`, summed by doubling.
    fn output_sd(&self) -> f64 {
        let (mut a, b) = self.system();
        let mut p: Mat = std::array::from_fn(|i| std::array::from_fn(|j| b[i] * b[j]));
        for _ in 0..DOUBLINGS {
            let apa = mul(&mul(&a, &p), &transpose(&a));
            for (pr, ar) in p.iter_mut().zip(&apa) {
                for (x, y) in pr.iter_mut().zip(ar) {
                    *x += y;
                }
            }
            a = mul(&a, &a);
        }
        p[N - 1][N - 1].max(0.0).sqrt()
    }

    /// Advances one step.
    pub(crate) fn step(&mut self, rng: &mut impl Rng) {
        let z: f64 = StandardNormal.sample(rng);
        self.state[0] = self.rho * self.state[0] + self.innovation * z;
        for i in 1..N {
            self.state[i] += self.smooth * (self.state[i - 1] - self.state[i]);
        }
    }

    /// Current value, m/s.
    pub(crate) fn value(&self) -> f64 {
        self.gain * self.state[N - 1]
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;

    /// Without smoothing the output is the OU process itself: unit ratio.
    #[test]
    fn no_smoothing_keeps_the_ou_variance() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let a = Attention::new(1.0, 5.0, 0.0, 0.1, &mut rng);
        assert!((a.output_sd() - 1.0).abs() < 1e-9);
    }

    /// The empirical standard deviation of a long realisation matches the requested one.
    #[test]
    fn empirical_sd_matches_the_request() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut a = Attention::new(1.5, 6.0, 5.0, 0.1, &mut rng);
        let n = 2_000_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            a.step(&mut rng);
            let v = a.value();
            s += v;
            s2 += v * v;
        }
        let mean = s / n as f64;
        let sd = (s2 / n as f64 - mean * mean).sqrt();
        assert!((sd - 1.5).abs() < 0.1, "sd {sd}");
    }
}
