//! The envelope of e(t) over runs as per-instant histograms, and percentiles of per-run scalars.

use serde::Serialize;

/// Instants at which e(t) enters the envelope.
pub const ENVELOPE_POINTS: usize = 600;
/// Smallest |e| resolved by the envelope histogram [m]; smaller values fall in the centre bin.
const E_MIN: f64 = 1e-12;
const RATIO: f64 = 1.1;
/// Bins per sign: E_MIN * RATIO^k up to about 10 m.
const HALF_BINS: usize = 300;
const BINS: usize = 2 * HALF_BINS + 1;

/// Per-instant histograms of e(t) over runs.
#[derive(Clone, Debug, PartialEq)]
pub struct Envelope {
    /// Instants [s].
    pub times: Vec<f64>,
    counts: Vec<u32>,
}

impl Envelope {
    pub(super) fn new(times: Vec<f64>) -> Self {
        let n = times.len();
        Envelope {
            times,
            counts: vec![0; n * BINS],
        }
    }

    pub(super) fn bin(e: f64) -> usize {
        let a = e.abs();
        if !a.is_finite() {
            return if e > 0.0 { BINS - 1 } else { 0 };
        }
        if a < E_MIN {
            return HALF_BINS;
        }
        let k = ((a / E_MIN).ln() / RATIO.ln()).floor() as usize + 1;
        let k = k.min(HALF_BINS);
        if e > 0.0 {
            HALF_BINS + k
        } else {
            HALF_BINS - k
        }
    }

    pub(super) fn value(bin: usize) -> f64 {
        if bin == HALF_BINS {
            return 0.0;
        }
        let (k, s) = if bin > HALF_BINS {
            (bin - HALF_BINS, 1.0)
        } else {
            (HALF_BINS - bin, -1.0)
        };
        // geometric centre of [E_MIN RATIO^(k-1), E_MIN RATIO^k)
        s * E_MIN * RATIO.powf(k as f64 - 0.5)
    }

    /// An empty envelope over the given instants (for custom drivers; none to keep no envelope).
    pub fn over(times: Vec<f64>) -> Self {
        Self::new(times)
    }

    pub(super) fn add(&mut self, es: &[f64]) {
        for (i, &e) in es.iter().enumerate() {
            self.counts[i * BINS + Self::bin(e)] += 1;
        }
    }

    pub(super) fn merge(&mut self, o: &Envelope) {
        for (a, b) in self.counts.iter_mut().zip(&o.counts) {
            *a += b;
        }
    }

    /// The `q` quantile (0..1) of e at every instant [m].
    pub fn quantile(&self, q: f64) -> Vec<f64> {
        (0..self.times.len())
            .map(|i| {
                let c = &self.counts[i * BINS..(i + 1) * BINS];
                let total: u64 = c.iter().map(|&x| x as u64).sum();
                if total == 0 {
                    return f64::NAN;
                }
                let target = (q * total as f64).ceil().max(1.0) as u64;
                let mut acc = 0u64;
                for (b, &x) in c.iter().enumerate() {
                    acc += x as u64;
                    if acc >= target {
                        return Self::value(b);
                    }
                }
                Self::value(BINS - 1)
            })
            .collect()
    }
}

/// Percentiles of a metric over the completed runs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Percentiles {
    /// 5th percentile.
    pub p5: f64,
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Maximum.
    pub max: f64,
}

/// Linear-interpolation percentiles (the usual "type 7") of `v`, NaN when empty.
pub fn percentiles(v: &[f64]) -> Percentiles {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    s.sort_by(f64::total_cmp);
    let q = |p: f64| {
        if s.is_empty() {
            return f64::NAN;
        }
        let h = p * (s.len() - 1) as f64;
        let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
        s[lo] + (h - lo as f64) * (s[hi] - s[lo])
    };
    Percentiles {
        p5: q(0.05),
        p50: q(0.5),
        p95: q(0.95),
        max: s.last().copied().unwrap_or(f64::NAN),
    }
}

/// e(t) of one run at the envelope instants: every `stride`-th sample from the first, up to
/// [`ENVELOPE_POINTS`] of them (NaN where the run did not reach).
pub(super) struct EnvelopeTrace {
    pub(super) es: [f64; ENVELOPE_POINTS],
    stride: usize,
    /// Samples until the next instant; a count down rather than a division every sample.
    until: usize,
    point: usize,
}

impl EnvelopeTrace {
    pub(super) fn new(stride: usize) -> Self {
        EnvelopeTrace {
            es: [f64::NAN; ENVELOPE_POINTS],
            stride: stride.max(1),
            until: 0,
            point: 0,
        }
    }

    /// The next sample's tracking error e [m].
    #[inline(always)]
    pub(super) fn push(&mut self, e: f64) {
        if self.until == 0 {
            if let Some(slot) = self.es.get_mut(self.point) {
                *slot = e;
            }
            self.point += 1;
            self.until = self.stride;
        }
        self.until -= 1;
    }
}
