//! Reference trajectories y*(t) [m] with analytic derivatives of every order.

use serde::{Deserialize, Serialize};

/// A reference trajectory. Each kind gives y* and its derivatives exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Reference {
    /// The paper's eq. (57): `amplitude sin(w1 t) cos(w2 t)`; paper values 0.005 m, 0.2 rad/s, 0.5 rad/s.
    Paper {
        /// Amplitude [m].
        amplitude: f64,
        /// Frequency of the sine factor [rad/s].
        w1: f64,
        /// Frequency of the cosine factor [rad/s].
        w2: f64,
    },
    /// `offset + amplitude sin(frequency t + phase)`.
    Sine {
        /// Amplitude [m].
        amplitude: f64,
        /// Angular frequency [rad/s].
        frequency: f64,
        /// Phase [rad].
        #[serde(default)]
        phase: f64,
        /// Offset [m].
        #[serde(default)]
        offset: f64,
    },
    /// A step from `offset` to `offset + height`, smoothed over `[start, start + duration]` by the
    /// polynomial smoothstep of degree 15, whose derivatives up to order 7 are continuous.
    SmoothStep {
        /// Start of the transition [s].
        start: f64,
        /// Length of the transition [s], > 0.
        duration: f64,
        /// Height [m].
        height: f64,
        /// Initial level [m].
        #[serde(default)]
        offset: f64,
    },
    /// An ideal step: `initial` before `time`, `final` from `time` on [m, m, s]. Its derivatives
    /// are taken as zero (the controller sees the jump in y* alone, as a set-point change).
    Step {
        /// Level before the step [m].
        initial: f64,
        /// Level from `time` on [m].
        #[serde(rename = "final")]
        final_value: f64,
        /// Time of the step [s].
        time: f64,
    },
    /// `c0 + c1 t + c2 t^2 + ..` with `coefficients = [c0, c1, ..]` [m/s^i].
    Polynomial {
        /// Coefficients in ascending powers of t.
        coefficients: Vec<f64>,
    },
}

/// Order m of the smoothstep: derivatives 0..=m continuous; degree 2m + 1.
const SMOOTH_M: usize = 7;

impl Reference {
    /// The paper's reference, eq. (57).
    pub fn paper() -> Self {
        Reference::Paper {
            amplitude: 0.005,
            w1: 0.2,
            w2: 0.5,
        }
    }

    /// Every number of the reference with its field name, for validation.
    pub fn fields(&self) -> Vec<(String, f64)> {
        match self {
            Reference::Paper { amplitude, w1, w2 } => {
                vec![
                    ("amplitude".into(), *amplitude),
                    ("w1".into(), *w1),
                    ("w2".into(), *w2),
                ]
            }
            Reference::Sine {
                amplitude,
                frequency,
                phase,
                offset,
            } => vec![
                ("amplitude".into(), *amplitude),
                ("frequency".into(), *frequency),
                ("phase".into(), *phase),
                ("offset".into(), *offset),
            ],
            Reference::SmoothStep {
                start,
                duration,
                height,
                offset,
            } => vec![
                ("start".into(), *start),
                ("duration".into(), *duration),
                ("height".into(), *height),
                ("offset".into(), *offset),
            ],
            Reference::Step {
                initial,
                final_value,
                time,
            } => vec![
                ("initial".into(), *initial),
                ("final".into(), *final_value),
                ("time".into(), *time),
            ],
            Reference::Polynomial { coefficients } => coefficients
                .iter()
                .enumerate()
                .map(|(i, c)| (format!("coefficients[{i}]"), *c))
                .collect(),
        }
    }

    /// y*(t) [m].
    pub fn value(&self, t: f64) -> f64 {
        let mut d = [0.0];
        self.derivatives(t, &mut d);
        d[0]
    }

    /// Fills `out[k] = d^k y*/dt^k (t)` for `k = 0..out.len()`.
    pub fn derivatives(&self, t: f64, out: &mut [f64]) {
        match self {
            Reference::Paper { amplitude, w1, w2 } => paper_from(
                *amplitude,
                *w1,
                *w2,
                (w1 * t).sin_cos(),
                (w2 * t).sin_cos(),
                out,
            ),
            Reference::Sine {
                amplitude,
                frequency,
                phase,
                offset,
            } => sine_from(
                *amplitude,
                *frequency,
                *offset,
                (frequency * t + phase).sin_cos(),
                out,
            ),
            Reference::SmoothStep {
                start,
                duration,
                height,
                offset,
            } => {
                out.iter_mut().for_each(|o| *o = 0.0);
                let x = (t - start) / duration;
                if x >= 1.0 {
                    if let Some(o) = out.first_mut() {
                        *o = offset + height;
                    }
                } else if x <= 0.0 {
                    if let Some(o) = out.first_mut() {
                        *o = *offset;
                    }
                } else {
                    let c = smoothstep_coefficients();
                    poly_derivatives(&c, x, out);
                    let mut scale = *height;
                    for o in out.iter_mut() {
                        *o *= scale;
                        scale /= duration;
                    }
                    out[0] += offset;
                }
            }
            Reference::Step {
                initial,
                final_value,
                time,
            } => {
                out.iter_mut().for_each(|o| *o = 0.0);
                if let Some(o) = out.first_mut() {
                    *o = if t >= *time { *final_value } else { *initial };
                }
            }
            Reference::Polynomial { coefficients } => poly_derivatives(coefficients, t, out),
        }
    }

    /// `sup_t |y*^(k)(t)|` for k = 0..=n, used by the bound of Theorem 1 (eq. 54). Exact for the
    /// sine; for the paper's product `amplitude (w1 + w2)^k` (from its two-sine form); sampled on a
    /// fine grid over `[0, horizon]` for the other kinds.
    pub fn derivative_bounds(&self, n: usize, horizon: f64) -> Vec<f64> {
        match self {
            Reference::Paper { amplitude, w1, w2 } => {
                // sin(a)cos(b) = (sin(a + b) + sin(a - b)) / 2
                (0..=n)
                    .map(|k| {
                        0.5 * amplitude.abs()
                            * ((w1 + w2).abs().powi(k as i32) + (w1 - w2).abs().powi(k as i32))
                    })
                    .collect()
            }
            Reference::Sine {
                amplitude,
                frequency,
                offset,
                ..
            } => (0..=n)
                .map(|k| {
                    amplitude.abs() * frequency.abs().powi(k as i32)
                        + if k == 0 { offset.abs() } else { 0.0 }
                })
                .collect(),
            // The jump has no bounded derivative.
            Reference::Step {
                initial,
                final_value,
                ..
            } => (0..=n)
                .map(|k| {
                    if k == 0 {
                        initial.abs().max(final_value.abs())
                    } else {
                        f64::INFINITY
                    }
                })
                .collect(),
            _ => {
                let mut best = vec![0.0; n + 1];
                let mut d = vec![0.0; n + 1];
                let samples = 20_000;
                for i in 0..=samples {
                    self.derivatives(horizon * i as f64 / samples as f64, &mut d);
                    for (b, v) in best.iter_mut().zip(&d) {
                        *b = f64::max(*b, v.abs());
                    }
                }
                best
            }
        }
    }
}

/// Eq. (57)'s derivatives from `(sin, cos)` of `w1 t` and of `w2 t`. Leibniz:
/// `(f g)^(k) = sum_j C(k, j) f^(j) g^(k-j)`, with `d^j sin(w t) = w^j sin(w t + j pi/2)` and
/// `d^j cos(w t) = w^j cos(w t + j pi/2)`; the shifted values cycle through `(s, c, -s, -c)`.
#[inline]
fn paper_from(amplitude: f64, w1: f64, w2: f64, sc1: (f64, f64), sc2: (f64, f64), out: &mut [f64]) {
    let ((s1, c1), (s2, c2)) = (sc1, sc2);
    if let [o] = out {
        // y* alone (what the modified ADRC reads): the k = 0 term below, in the same arithmetic.
        *o = amplitude * (0.0 + s1 * c2);
        return;
    }
    let sin_shift = [s1, c1, -s1, -c1];
    let cos_shift = [c2, -s2, -c2, s2];
    for (k, o) in out.iter_mut().enumerate() {
        let mut acc = 0.0;
        let mut binom = 1.0;
        for j in 0..=k {
            let f = w1.powi(j as i32) * sin_shift[j % 4];
            let g = w2.powi((k - j) as i32) * cos_shift[(k - j) % 4];
            acc += binom * f * g;
            binom = binom * (k - j) as f64 / (j + 1) as f64;
        }
        *o = amplitude * acc;
    }
}

/// `offset + amplitude sin(x)` and its derivatives from `(sin x, cos x)`, `x = frequency t + phase`:
/// `d^k sin(x) = frequency^k sin(x + k pi/2)`, cycling through `(s, c, -s, -c)`.
#[inline]
fn sine_from(amplitude: f64, frequency: f64, offset: f64, sc: (f64, f64), out: &mut [f64]) {
    let (s, c) = sc;
    let shift = [s, c, -s, -c];
    for (k, o) in out.iter_mut().enumerate() {
        *o = amplitude * frequency.powi(k as i32) * shift[k % 4];
    }
    if let Some(o) = out.first_mut() {
        *o += offset;
    }
}

/// Samples between two exact evaluations of a [`Sampler`]'s sines and cosines.
pub const ANCHOR_EVERY: u64 = 128;

/// `(sin, cos)` of `w t + phase` at `t = k ts`, advanced one sample by a rotation through
/// `w ts`; exact (`sin_cos`) on every [`ANCHOR_EVERY`]-th sample and whenever `k` is not the
/// next sample.
#[derive(Clone, Copy, Debug)]
struct Rotation {
    w: f64,
    phase: f64,
    /// `(sin, cos)` of `w ts`.
    step: (f64, f64),
    /// `(sin, cos)` at the last sample, and that sample's index.
    now: (f64, f64),
    k: u64,
}

impl Rotation {
    fn new(w: f64, phase: f64, ts: f64) -> Self {
        Rotation {
            w,
            phase,
            step: (w * ts).sin_cos(),
            now: (0.0, 1.0),
            k: u64::MAX,
        }
    }

    #[inline]
    fn at(&mut self, k: u64, t: f64) -> (f64, f64) {
        self.now = if k.is_multiple_of(ANCHOR_EVERY) || self.k.wrapping_add(1) != k {
            (self.w * t + self.phase).sin_cos()
        } else {
            let ((s, c), (ds, dc)) = (self.now, self.step);
            (s * dc + c * ds, c * dc - s * ds)
        };
        self.k = k;
        self.now
    }
}

/// A reference sampled at `t = k ts` for `k = 0, 1, 2, ..` in turn, as the simulation loop reads
/// it: the values of [`Reference::derivatives`] to within `1e-13` of their scale, at a fraction of
/// the cost for the periodic kinds, whose sines and cosines advance by a rotation through one
/// sample (each rotation adds a few rounding errors; an exact evaluation every
/// [`ANCHOR_EVERY`] samples keeps them from adding up). Any other order of `k` is evaluated
/// exactly.
///
/// ```
/// use madrc::model::reference::{Reference, Sampler};
/// let r = Reference::paper();
/// let mut s = Sampler::new(&r, 1e-3);
/// let (mut a, mut b) = ([0.0; 4], [0.0; 4]);
/// for k in 0..10_000 {
///     let t = k as f64 * 1e-3;
///     s.derivatives(k, t, &mut a);
///     r.derivatives(t, &mut b);
///     assert!((a[0] - b[0]).abs() < 1e-16, "y* [m]");
/// }
/// ```
#[derive(Clone, Debug)]
pub struct Sampler<'a> {
    reference: &'a Reference,
    rotations: [Rotation; 2],
}

impl<'a> Sampler<'a> {
    /// Samples of `reference` every `ts` [s].
    pub fn new(reference: &'a Reference, ts: f64) -> Self {
        let rotations = match reference {
            Reference::Paper { w1, w2, .. } => {
                [Rotation::new(*w1, 0.0, ts), Rotation::new(*w2, 0.0, ts)]
            }
            Reference::Sine {
                frequency, phase, ..
            } => [Rotation::new(*frequency, *phase, ts); 2],
            _ => [Rotation::new(0.0, 0.0, ts); 2],
        };
        Sampler {
            reference,
            rotations,
        }
    }

    /// Fills `out[j] = d^j y*/dt^j` at sample `k`, time `t = k ts` [s].
    #[inline(always)]
    pub fn derivatives(&mut self, k: u64, t: f64, out: &mut [f64]) {
        match self.reference {
            Reference::Paper { amplitude, w1, w2 } => {
                let sc1 = self.rotations[0].at(k, t);
                let sc2 = self.rotations[1].at(k, t);
                paper_from(*amplitude, *w1, *w2, sc1, sc2, out)
            }
            Reference::Sine {
                amplitude,
                frequency,
                offset,
                ..
            } => {
                let sc = self.rotations[0].at(k, t);
                sine_from(*amplitude, *frequency, *offset, sc, out)
            }
            r => r.derivatives(t, out),
        }
    }
}

/// Coefficients (ascending) of the smoothstep S(x) = sum_k C(m+k, k) C(2m+1, m-k) (-1)^k x^(m+k+1).
fn smoothstep_coefficients() -> [f64; 2 * SMOOTH_M + 2] {
    let m = SMOOTH_M;
    let mut c = [0.0; 2 * SMOOTH_M + 2];
    for k in 0..=m {
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        c[m + k + 1] = sign * binomial(m + k, k) * binomial(2 * m + 1, m - k);
    }
    c
}

fn binomial(n: usize, k: usize) -> f64 {
    (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
}

/// `out[k]` = k-th derivative at x of the polynomial with ascending coefficients `c`.
fn poly_derivatives(c: &[f64], x: f64, out: &mut [f64]) {
    for (k, o) in out.iter_mut().enumerate() {
        // sum_{i >= k} c_i i!/(i-k)! x^(i-k), by Horner
        let mut acc = 0.0;
        for i in (k..c.len()).rev() {
            let falling = ((i - k + 1)..=i).fold(1.0, |a, f| a * f as f64);
            acc = acc * x + c[i] * falling;
        }
        *o = acc;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One reference of each kind: the two periodic ones, the smoothstep, a polynomial.
    fn some_references() -> [Reference; 4] {
        [
            Reference::paper(),
            Reference::Sine {
                amplitude: 0.01,
                frequency: 3.0,
                phase: 0.2,
                offset: 0.1,
            },
            Reference::SmoothStep {
                start: 0.5,
                duration: 2.0,
                height: 0.02,
                offset: 0.0,
            },
            Reference::Polynomial {
                coefficients: vec![1.0, -2.0, 0.5, 0.25],
            },
        ]
    }

    /// Each analytic derivative agrees with a central difference of the one below it.
    #[test]
    fn derivatives_match_finite_differences() {
        let h = 1e-5;
        for r in &some_references() {
            for &t in &[0.7, 1.3, 2.1] {
                let mut d = [0.0; 5];
                let mut dp = [0.0; 5];
                let mut dm = [0.0; 5];
                r.derivatives(t, &mut d);
                r.derivatives(t + h, &mut dp);
                r.derivatives(t - h, &mut dm);
                for k in 0..4 {
                    let fd = (dp[k] - dm[k]) / (2.0 * h);
                    let scale = d[k + 1]
                        .abs()
                        .max(1e-3 * r.derivative_bounds(4, 4.0)[k + 1])
                        .max(1e-12);
                    assert!(
                        (fd - d[k + 1]).abs() <= 1e-5 * scale,
                        "{r:?} t={t} k={k}: fd {fd} vs {}",
                        d[k + 1]
                    );
                }
            }
        }
    }

    /// The sampler gives `derivatives`' values to 1e-13 of their scale over a long run (both
    /// periodic kinds, every derivative up to the fourth, across many re-anchorings), and the
    /// exact values when the samples come out of order.
    #[test]
    fn sampler_follows_the_exact_values() {
        let refs = &some_references()[..3];
        let ts = 1e-3;
        for r in refs {
            let scale = r.derivative_bounds(4, 10.0);
            let mut s = Sampler::new(r, ts);
            let (mut a, mut b) = ([0.0; 5], [0.0; 5]);
            let mut worst = 0.0f64;
            for k in 0..20_000u64 {
                let t = k as f64 * ts;
                s.derivatives(k, t, &mut a);
                r.derivatives(t, &mut b);
                for j in 0..5 {
                    worst = worst.max((a[j] - b[j]).abs() / scale[j].max(1e-300));
                }
            }
            assert!(worst <= 1e-13, "{r:?}: {worst:e}");
            // Out of order: exact.
            for k in [7u64, 3, 3, 1000, 999] {
                let t = k as f64 * ts;
                s.derivatives(k, t, &mut a);
                r.derivatives(t, &mut b);
                assert_eq!(a, b, "{r:?} k = {k}");
            }
        }
        // The rotation is what is used between anchors: without it (every sample exact) the
        // values would be bit-identical; with it they differ somewhere in the last bits.
        let r = Reference::paper();
        let mut s = Sampler::new(&r, ts);
        let mut differs = false;
        for k in 0..ANCHOR_EVERY {
            let (mut a, mut b) = ([0.0; 1], [0.0; 1]);
            s.derivatives(k, k as f64 * ts, &mut a);
            r.derivatives(k as f64 * ts, &mut b);
            differs |= a != b;
        }
        assert!(differs);
    }

    /// Eq. (57) at a hand-computed instant, and the smoothstep's end levels.
    #[test]
    fn values_at_known_points() {
        let r = Reference::paper();
        let t = 3.0;
        assert!((r.value(t) - 0.005 * (0.6f64).sin() * (1.5f64).cos()).abs() < 1e-18);
        let s = Reference::SmoothStep {
            start: 1.0,
            duration: 1.0,
            height: 2.0,
            offset: 1.0,
        };
        assert_eq!(s.value(0.0), 1.0);
        assert_eq!(s.value(5.0), 3.0);
        assert!((s.value(1.5) - 2.0).abs() < 1e-12);
    }

    /// The ideal step: its levels on either side of `time` (the step belongs to the later
    /// level), no derivative, and an unbounded derivative bound.
    #[test]
    fn ideal_step() {
        let r: Reference =
            toml::from_str("kind = \"step\"\ninitial = 0.2\nfinal = 0.7\ntime = 1.0")
                .expect("parses");
        let mut d = [9.0; 3];
        r.derivatives(0.999, &mut d);
        assert_eq!(d, [0.2, 0.0, 0.0]);
        r.derivatives(1.0, &mut d);
        assert_eq!(d, [0.7, 0.0, 0.0]);
        let b = r.derivative_bounds(2, 3.0);
        assert_eq!(b[0], 0.7);
        assert!(b[1].is_infinite());
    }
}
