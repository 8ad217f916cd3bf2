//! Nelder-Mead that tells each evaluation the cost above which its value no longer matters.
//!
//! Written here rather than taken from argmin (whose `NelderMead` the tuner used before): the
//! algorithm is argmin 0.10's step for step (coefficients 1, 2, 1/2, 1/2; the same centroid,
//! order of evaluations, stable sort and standard-deviation stop), so a run gives the same
//! iterates bit for bit, but argmin's cost function cannot be told a bound. Here it is: a
//! reflection only needs its cost when it is below the simplex's worst, an expansion or an outside
//! contraction only when below the reflection's, an inside contraction only when below the worst.
//! A costly evaluation (the tuner's: 17 simulations of 30 s) may stop as soon as it knows it is
//! above that bound and return any value above it; the simplex takes the same step as with
//! the exact value, since a point above the bound is never kept.

/// Minimises `cost` from the simplex `points` (dimension + 1 points) for at most `iterations`
/// steps, stopping earlier once the standard deviation of the simplex's costs is below
/// `sd_tolerance`. `cost(x, bound)` returns the cost at `x`, or any value above `bound` once it
/// knows the cost exceeds it (`bound` is infinite where the exact value is needed).
/// Returns the best point and its cost.
#[cfg(test)]
pub(super) fn minimise<E>(
    points: Vec<Vec<f64>>,
    iterations: u64,
    sd_tolerance: f64,
    mut cost: impl FnMut(&[f64], f64) -> Result<f64, E>,
) -> Result<(Vec<f64>, f64), E> {
    let mut s = Simplex::new(points, &mut cost)?;
    s.run(iterations, sd_tolerance, &mut cost)?;
    Ok(s.s.swap_remove(0))
}

/// A simplex between runs of [`minimise`]'s loop: it can be run on, and re-evaluated when the
/// cost function changes (the tuner's active set of plants grew), keeping its shape.
pub(super) struct Simplex {
    s: Vec<(Vec<f64>, f64)>,
}

impl Simplex {
    /// `points` (dimension + 1 of them) evaluated exactly, in order.
    pub(super) fn new<E>(
        points: Vec<Vec<f64>>,
        cost: &mut impl FnMut(&[f64], f64) -> Result<f64, E>,
    ) -> Result<Simplex, E> {
        let mut s = Simplex {
            s: points.into_iter().map(|x| (x, f64::NAN)).collect(),
        };
        s.reevaluate(cost)?;
        Ok(s)
    }

    /// Every point evaluated again exactly, in order, and sorted.
    pub(super) fn reevaluate<E>(
        &mut self,
        cost: &mut impl FnMut(&[f64], f64) -> Result<f64, E>,
    ) -> Result<(), E> {
        for p in &mut self.s {
            p.1 = cost(&p.0, f64::INFINITY)?;
        }
        sort(&mut self.s);
        Ok(())
    }

    /// At most `iterations` steps, fewer once the standard deviation of the costs is below
    /// `sd_tolerance`; returns the steps taken.
    pub(super) fn run<E>(
        &mut self,
        iterations: u64,
        sd_tolerance: f64,
        cost: &mut impl FnMut(&[f64], f64) -> Result<f64, E>,
    ) -> Result<u64, E> {
        let mut done = 0;
        while done < iterations && spread(&self.s) >= sd_tolerance {
            step(&mut self.s, cost)?;
            done += 1;
        }
        Ok(done)
    }
}

/// Stable, by cost (incomparable costs count as equal, as argmin sorts).
fn sort(s: &mut [(Vec<f64>, f64)]) {
    s.sort_by(|a, b| a.1.partial_cmp(&b.1).unwrap_or(std::cmp::Ordering::Equal));
}

/// The sample standard deviation of the simplex's costs.
fn spread(s: &[(Vec<f64>, f64)]) -> f64 {
    let n = s.len() as f64;
    let mean = s.iter().map(|p| p.1).sum::<f64>() / n;
    (1.0 / (n - 1.0) * s.iter().map(|p| (p.1 - mean).powi(2)).sum::<f64>()).sqrt()
}

/// `a + (b - c) * k`, element by element.
fn along(a: &[f64], b: &[f64], c: &[f64], k: f64) -> Vec<f64> {
    a.iter()
        .zip(b.iter().zip(c))
        .map(|(a, (b, c))| a + (b - c) * k)
        .collect()
}

/// One Nelder-Mead step on the sorted simplex `s`, which it leaves sorted.
fn step<E>(
    s: &mut [(Vec<f64>, f64)],
    cost: &mut impl FnMut(&[f64], f64) -> Result<f64, E>,
) -> Result<(), E> {
    let m = s.len();
    // The centroid of all but the worst: summed from the best on, then scaled.
    let mut x0 = s[0].0.clone();
    for p in &s[1..m - 1] {
        for (a, b) in x0.iter_mut().zip(&p.0) {
            *a += b;
        }
    }
    let scale = 1.0 / (m - 1) as f64;
    x0.iter_mut().for_each(|a| *a *= scale);
    let (best, second_worst, worst) = (s[0].1, s[m - 2].1, s[m - 1].1);
    let xr = along(&x0, &x0, &s[m - 1].0, 1.0);
    let fr = cost(&xr, worst)?;
    let keep = if fr < second_worst && fr >= best {
        Some((xr, fr))
    } else if fr < best {
        let xe = along(&x0, &xr, &x0, 2.0);
        let fe = cost(&xe, fr)?;
        Some(if fe < fr { (xe, fe) } else { (xr, fr) })
    } else if fr < worst {
        let xc = along(&x0, &xr, &x0, 0.5);
        let fc = cost(&xc, fr)?;
        (fc <= fr).then_some((xc, fc))
    } else {
        // At or above the worst (or not comparable): inside.
        let xc = along(&x0, &s[m - 1].0, &x0, 0.5);
        let fc = cost(&xc, worst)?;
        (fc < worst).then_some((xc, fc))
    };
    match keep {
        Some(p) => s[m - 1] = p,
        None => {
            // Shrink towards the best, every other point evaluated in order.
            let b = s[0].0.clone();
            for p in s.iter_mut().skip(1) {
                p.0 = along(&b, &p.0, &b, 0.5);
                p.1 = cost(&p.0, f64::INFINITY)?;
            }
        }
    }
    sort(s);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use argmin::core::{CostFunction, Error, Executor, State};
    use argmin::solver::neldermead::NelderMead;
    use std::cell::Cell;

    fn rosenbrock(x: &[f64]) -> f64 {
        x.windows(2)
            .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
            .sum()
    }

    struct Rosen;
    impl CostFunction for Rosen {
        type Param = Vec<f64>;
        type Output = f64;
        fn cost(&self, x: &Vec<f64>) -> Result<f64, Error> {
            Ok(rosenbrock(x))
        }
    }

    fn start() -> Vec<Vec<f64>> {
        let c = vec![-1.2, 1.0, 0.7];
        let mut s = vec![c.clone()];
        for i in 0..3 {
            let mut v = c.clone();
            v[i] += 0.477;
            s.push(v);
        }
        s
    }

    #[test]
    fn each_iterate_is_argmins_and_a_bound_changes_none_of_them() {
        for (iters, tol) in [(1u64, 1e-12), (7, 1e-12), (60, 1e-12), (400, 1e-4)] {
            let solver = NelderMead::new(start()).with_sd_tolerance(tol).unwrap();
            let res = Executor::new(Rosen, solver)
                .configure(|s| s.max_iters(iters))
                .run()
                .unwrap();
            let st = res.state();
            let theirs = (st.get_best_param().unwrap().clone(), st.get_best_cost());
            let calls = Cell::new(0usize);
            let exact = minimise(start(), iters, tol, |x, _| {
                calls.set(calls.get() + 1);
                Ok::<f64, ()>(rosenbrock(x))
            })
            .unwrap();
            assert_eq!(exact, theirs, "{iters} iterations");
            assert_eq!(
                calls.get() as u64,
                st.get_func_counts()["cost_count"],
                "{iters}"
            );
            // A cost that gives up above its bound (returning infinity, as a cut-off run does)
            // leads the simplex along the same points.
            let cut = Cell::new(0usize);
            let bounded = minimise(start(), iters, tol, |x, bound| {
                let f = rosenbrock(x);
                Ok::<f64, ()>(if f > bound {
                    cut.set(cut.get() + 1);
                    f64::INFINITY
                } else {
                    f
                })
            })
            .unwrap();
            assert_eq!(bounded, theirs, "{iters} iterations, bounded");
            if iters >= 60 {
                assert!(
                    cut.get() > 10,
                    "{} evaluations above their bound",
                    cut.get()
                );
            }
        }
    }

    #[test]
    fn an_error_of_the_cost_ends_the_search_with_it() {
        let n = Cell::new(0);
        let r = minimise(start(), 50, 0.0, |x, _| {
            n.set(n.get() + 1);
            if n.get() == 9 {
                Err("stopped")
            } else {
                Ok(rosenbrock(x))
            }
        });
        assert_eq!(r, Err("stopped"));
        assert_eq!(n.get(), 9);
    }
}
