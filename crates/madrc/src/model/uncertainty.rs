//! Uncertainty: intervals with their sampling distributions, the box of a linearised plant's
//! parameters and a plant point in it. Used alike by scenario files (`[uncertainty]`), Monte Carlo
//! sampling and the robust analysis, so it sits below all three.

use serde::{Deserialize, Serialize};

/// A closed interval `[lo, hi]`, with a sampling distribution for Monte Carlo use.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Interval {
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
    /// How Monte Carlo samples it (analysis uses only the ends).
    #[serde(default)]
    pub distribution: Distribution,
}

/// Sampling distribution of an uncertain quantity.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Distribution {
    /// Uniform on [lo, hi].
    #[default]
    Uniform,
    /// log(x) uniform on [log lo, log hi] (lo > 0).
    LogUniform,
    /// Normal with mean (lo + hi)/2 and standard deviation (hi - lo)/4, truncated to [lo, hi].
    Normal,
}

impl Interval {
    /// A point interval.
    pub fn point(x: f64) -> Self {
        Interval {
            lo: x,
            hi: x,
            distribution: Distribution::Uniform,
        }
    }

    /// One draw of its distribution (a uniform draw u mapped by [`Interval::at`], or a normal draw
    /// truncated to [lo, hi] by rejection, at most 64 tries, else the mean). Consumes the same
    /// random numbers in the same order for the same interval, so runs are reproducible.
    pub fn sample(&self, rng: &mut impl rand::Rng) -> f64 {
        let u: f64 = rng.gen();
        match self.distribution {
            Distribution::Uniform | Distribution::LogUniform => self.at(u),
            Distribution::Normal => {
                let (m, sd) = (0.5 * (self.lo + self.hi), 0.25 * (self.hi - self.lo));
                // Box-Muller, rejected outside [lo, hi] (accepts 95 % of draws); bounded tries.
                let mut u1 = u;
                for _ in 0..64 {
                    let u2: f64 = rng.gen();
                    let z = (-2.0 * (1.0 - u1).ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                    let x = m + sd * z;
                    if (self.lo..=self.hi).contains(&x) {
                        return x;
                    }
                    u1 = rng.gen();
                }
                m
            }
        }
    }

    /// `lo + f (hi - lo)`, geometric for log-uniform intervals.
    pub fn at(&self, f: f64) -> f64 {
        match self.distribution {
            Distribution::LogUniform if self.lo * self.hi > 0.0 => {
                self.lo * (self.hi / self.lo).powf(f)
            }
            _ => self.lo + f * (self.hi - self.lo),
        }
    }
}

/// The uncertain plant parameters of the linearised loop.
#[derive(Clone, Debug, PartialEq)]
pub struct ParameterBox {
    /// Intervals of a0 .. a(n-1) (eq. 1 convention).
    pub a: Vec<Interval>,
    /// Interval of b, signed (for b < 0 the mirror of the scenario's `[uncertainty] b`, an
    /// interval of |b|).
    pub b: Interval,
}

/// A plant in the box.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlantPoint {
    /// a0 .. a(n-1).
    pub a: Vec<f64>,
    /// b.
    pub b: f64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// `normal` on [10, 30]: mean 20, sd (hi - lo)/4 = 5 truncated at +-2 sd, whose standard
    /// deviation is 5 sqrt(1 - 4 phi(2) / (2 Phi(2) - 1)) = 4.398; 40 000 draws give both to
    /// within 1 %. Uniform and log-uniform map u to the interval and its logarithm.
    #[test]
    fn normal_draws_have_the_stated_moments() {
        let iv = Interval {
            lo: 10.0,
            hi: 30.0,
            distribution: Distribution::Normal,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let x: Vec<f64> = (0..40_000).map(|_| iv.sample(&mut rng)).collect();
        let mean = x.iter().sum::<f64>() / x.len() as f64;
        let sd = (x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / x.len() as f64).sqrt();
        assert!((mean - 20.0).abs() < 0.1, "{mean}");
        assert!((sd / 4.398 - 1.0).abs() < 0.01, "{sd}");
        assert!(x.iter().all(|v| (10.0..=30.0).contains(v)));
        let lu = Interval {
            lo: 1.0,
            hi: 100.0,
            distribution: Distribution::LogUniform,
        };
        assert!((lu.at(0.5) - 10.0).abs() < 1e-12);
        assert_eq!(
            Interval {
                distribution: Distribution::Uniform,
                ..lu
            }
            .at(0.25),
            25.75
        );
    }
}
