//! The envelope, its trace and the percentiles by hand.

use super::statistics::EnvelopeTrace;
use super::*;

/// The trace keeps sample k exactly when k is a multiple of the stride and k / stride is
/// below ENVELOPE_POINTS, at slot k / stride; the other slots stay NaN.
#[test]
fn envelope_trace_keeps_every_stride_th_sample() {
    for (stride, samples) in [(1, 10), (1, 700), (3, 100), (7, 5000), (100, 60_001)] {
        let mut tr = EnvelopeTrace::new(stride);
        for k in 0..samples {
            tr.push(k as f64);
        }
        for (slot, &e) in tr.es.iter().enumerate() {
            let k = slot * stride;
            if k < samples {
                assert_eq!(e, k as f64, "stride {stride}, slot {slot}");
            } else {
                assert!(e.is_nan(), "stride {stride}, slot {slot}: {e}");
            }
        }
    }
}

/// Percentiles by hand on 1..=101.
#[test]
fn percentiles_by_hand() {
    let v: Vec<f64> = (1..=101).map(|x| x as f64).collect();
    let p = percentiles(&v);
    assert_eq!((p.p5, p.p50, p.p95, p.max), (6.0, 51.0, 96.0, 101.0));
    // Between samples: numpy.percentile([0, 10, 20, 40], [5, 50, 95]) = 1.5, 15, 37.
    let p = percentiles(&[40.0, 0.0, 20.0, 10.0]);
    for (g, w) in [(p.p5, 1.5), (p.p50, 15.0), (p.p95, 37.0), (p.max, 40.0)] {
        assert!((g - w).abs() < 1e-12, "{g} vs {w}");
    }
}

/// The histogram envelope reproduces quantiles to within its bin ratio.
#[test]
fn envelope_quantiles_within_bin_ratio() {
    let mut env = Envelope::new(vec![0.0]);
    for i in 1..=1000 {
        env.add(&[i as f64 * 1e-6 - 2e-4]);
    }
    let q95 = env.quantile(0.95)[0];
    let want = 950.0 * 1e-6 - 2e-4;
    assert!((q95 / want - 1.0).abs() < 0.1, "{q95} vs {want}");
    let q5 = env.quantile(0.05)[0];
    let want = 50.0 * 1e-6 - 2e-4;
    assert!((q5 / want - 1.0).abs() < 0.1, "{q5} vs {want}");
}
