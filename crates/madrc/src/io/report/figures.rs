//! The figures of `madrc analyze`: the observer's M(s) and G(s), eq. (56) against the simulation,
//! the stability maps, and the loop's Bode, Nyquist and sensitivity plots.

use super::bode;
use crate::analysis::paper::{self, FreqPoint};
use crate::analysis::robust::StabilityMap;
use crate::io::plot::{decimate, Figure, Panel, Series, PALETTE};

/// Plots of the analysis.
pub struct Figures {
    /// |M|, |G| and phases against frequency.
    pub bode: crate::io::plot::Figure,
    /// Stability map over b x K0.
    pub map_b_k0: StabilityMap,
    /// Stability map over b x w0 (gains placed for each w0).
    pub map_b_w0: StabilityMap,
    /// u simulated against eq. (56).
    pub eq56: Option<crate::io::plot::Figure>,
    /// Bode plot of the sampled loop gain with the crossovers marked.
    pub loop_bode: crate::io::plot::Figure,
    /// Nyquist plot with the unit circle and the disk of the disk margin.
    pub nyquist: crate::io::plot::Figure,
    /// |S| and |T| of the sampled loop.
    pub sensitivity: crate::io::plot::Figure,
}

/// The margin figures of the sampled loop: Bode of L with the crossovers marked, Nyquist with the
/// unit circle and the disk margin's disk, |S| and |T|.
pub fn margin_figures(
    a: &[f64],
    b: f64,
    spec: &crate::control::controller::ControllerSpec,
    ts: f64,
    m: &crate::analysis::margins::Margins,
) -> [crate::io::plot::Figure; 3] {
    use crate::io::plot::{Figure, Panel, Series, PALETTE};
    let ws = paper::logspace(m.frequency_range[0], m.frequency_range[1], 1500);
    let l = crate::analysis::margins::sampled_loop_gain(a, b, spec, ts, &ws);
    let one = nalgebra::Complex::new(1.0, 0.0);
    let series = |label: &str, points: Vec<(f64, f64)>, k: usize| Series {
        label: label.into(),
        points,
        color: PALETTE[k],
    };
    let lw: Vec<f64> = ws.iter().map(|w| w.log10()).collect();
    let db = |v: f64| 20.0 * v.log10();
    let mut phase = Vec::with_capacity(l.len());
    let (mut offset, mut last) = (0.0, None::<f64>);
    for z in &l {
        let p = z.arg().to_degrees();
        if let Some(q) = last {
            offset -= 360.0 * ((p + offset - q) / 360.0).round();
        }
        last = Some(p + offset);
        phase.push(p + offset);
    }
    let mag: Vec<(f64, f64)> = lw.iter().zip(&l).map(|(x, z)| (*x, db(z.norm()))).collect();
    let (mlo, mhi) = crate::base::grid::extent(mag.iter().map(|p| p.1).filter(|v| v.is_finite()));
    let (plo, phi) = crate::base::grid::extent(phase.iter().copied());
    let mut mag_series = vec![
        series("|L|", mag, 0),
        series("0 dB", vec![(lw[0], 0.0), (lw[lw.len() - 1], 0.0)], 7),
    ];
    let mut ph_series = vec![series(
        "arg L",
        lw.iter().copied().zip(phase.iter().copied()).collect(),
        0,
    )];
    if let Some([pm, wc]) = m.phase_margin_deg {
        mag_series.push(series(
            &format!("gain crossover {} rad/s", crate::base::text::sig(wc, 4)),
            vec![(wc.log10(), mlo), (wc.log10(), mhi)],
            2,
        ));
        ph_series.push(series(
            &format!("phase margin {} deg", crate::base::text::sig(pm, 4)),
            vec![(wc.log10(), plo), (wc.log10(), phi)],
            2,
        ));
    }
    if let Some([gm, wp]) = m.gain_margin {
        mag_series.push(series(
            &format!(
                "gain margin x{} ({} dB)",
                crate::base::text::sig(gm, 4),
                crate::base::text::sig(db(gm), 3)
            ),
            vec![(wp.log10(), mlo), (wp.log10(), mhi)],
            3,
        ));
        ph_series.push(series(
            &format!("phase crossover {} rad/s", crate::base::text::sig(wp, 4)),
            vec![(wp.log10(), plo), (wp.log10(), phi)],
            3,
        ));
    }
    let bode = Figure {
        title: format!(
            "loop gain L broken at the plant input, sampled at Ts = {} s (up to Nyquist)",
            crate::base::text::sig(ts, 4)
        ),
        x_label: "log10(w) [w in rad/s]".into(),
        panels: vec![
            Panel {
                y_label: "|L| [dB]".into(),
                y_range: None,
                series: mag_series,
            },
            Panel {
                y_label: "arg L [deg]".into(),
                y_range: None,
                series: ph_series,
            },
        ],
    };
    // Nyquist, clipped to |L| <= 4 around the critical point.
    let circle = |c: f64, r: f64| -> Vec<(f64, f64)> {
        (0..=200)
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / 200.0;
                (c + r * t.cos(), r * t.sin())
            })
            .collect()
    };
    let keep = |z: &nalgebra::Complex<f64>| z.norm() <= 4.0;
    let pos: Vec<(f64, f64)> = l.iter().filter(|z| keep(z)).map(|z| (z.re, z.im)).collect();
    let neg: Vec<(f64, f64)> = l
        .iter()
        .rev()
        .filter(|z| keep(z))
        .map(|z| (z.re, -z.im))
        .collect();
    let [glo, ghi] = m.disk_gain_range;
    let (x0, x1) = (-1.0 / glo, if ghi.is_finite() { -1.0 / ghi } else { 0.0 });
    let nyquist = Figure {
        title: format!(
            "Nyquist of L (|L| <= 4 shown); disk margin {} : the curve stays outside the disk",
            crate::base::text::sig(m.disk_margin[0], 4)
        ),
        x_label: "Re L [-]".into(),
        panels: vec![Panel {
            y_label: "Im L [-]".into(),
            y_range: Some((-3.0, 3.0)),
            series: vec![
                series("L(e^(jwTs)), w > 0", pos, 0),
                series("w < 0 (mirror)", neg, 7),
                series("unit circle", circle(0.0, 1.0), 2),
                series(
                    "disk-margin disk",
                    circle(0.5 * (x0 + x1), 0.5 * (x0 - x1).abs()),
                    3,
                ),
                series("-1", vec![(-1.05, 0.0), (-0.95, 0.0)], 1),
            ],
        }],
    };
    let s_db: Vec<(f64, f64)> = lw
        .iter()
        .zip(&l)
        .map(|(x, z)| (*x, db(1.0 / (one + z).norm())))
        .collect();
    let t_db: Vec<(f64, f64)> = lw
        .iter()
        .zip(&l)
        .map(|(x, z)| (*x, db((z / (one + z)).norm())))
        .collect();
    let sensitivity = Figure {
        title: format!(
            "|S| = 1/|1 + L| (Ms = {} at {} rad/s) and |T| = |L/(1 + L)| (Mt = {})",
            crate::base::text::sig(m.ms[0], 4),
            crate::base::text::sig(m.ms[1], 4),
            crate::base::text::sig(m.mt[0], 4)
        ),
        x_label: "log10(w) [w in rad/s]".into(),
        panels: vec![Panel {
            y_label: "magnitude [dB]".into(),
            y_range: None,
            series: vec![series("|S|", s_db, 0), series("|T|", t_db, 1)],
        }],
    };
    [bode, nyquist, sensitivity]
}

/// A series of `pts` in the palette's colour `k`.
fn series(label: &str, pts: Vec<(f64, f64)>, k: usize) -> Series {
    Series {
        label: label.into(),
        points: pts,
        color: PALETTE[k],
    }
}

/// Figure: M(s) and G(s) by the paper's formula (eq. 24, 25) beside the real observer's, for the
/// observer bandwidth `w0_axis` [rad/s], `alpha` and the ESO gains `l`; `max_diff` is their
/// largest difference.
pub fn observer_bode(w0_axis: f64, alpha: &[f64], l: &[f64], max_diff: f64) -> Figure {
    let [m, g, m_real, g_real] = bode(w0_axis, alpha, l);
    // Phases unwrapped (continuous across +-180 deg) for the plot.
    let curve = |pts: &[FreqPoint], db: bool| -> Vec<(f64, f64)> {
        let (mut offset, mut last) = (0.0, None::<f64>);
        pts.iter()
            .map(|p| {
                if db {
                    return (p.w.log10(), p.magnitude_db);
                }
                if let Some(l) = last {
                    let d = p.phase_deg + offset - l;
                    offset -= 360.0 * (d / 360.0).round();
                }
                let ph = p.phase_deg + offset;
                last = Some(ph);
                (p.w.log10(), ph)
            })
            .collect()
    };
    let panel = |db: bool| Panel {
        y_label: if db { "magnitude [dB]" } else { "phase [deg]" }.into(),
        y_range: None,
        series: vec![
            series("M, formula (eq. 25)", curve(&m, db), 0),
            series("M, real ESO (A_m - L C)", curve(&m_real, db), 2),
            series("G, formula (eq. 24)", curve(&g, db), 1),
            series("G, real ESO (A_m - L C)", curve(&g_real, db), 3),
        ],
    };
    Figure {
        title: format!(
            "M(s), G(s): formula with w0 = {} rad/s beside the real observer (max |diff| {:.3})",
            crate::base::text::num(w0_axis),
            max_diff
        ),
        x_label: "log10(w) [w in rad/s]".into(),
        panels: vec![panel(true), panel(false)],
    }
}

/// Figure: the simulated u beside eq. (56)'s prediction `u_eq56` [V], both sampled every `ts` [s].
pub fn eq56_figure(ts: f64, us: &[f64], u_eq56: &[f64]) -> Figure {
    let pts = |v: &[f64]| -> Vec<(f64, f64)> {
        let p: Vec<(f64, f64)> = v
            .iter()
            .enumerate()
            .map(|(k, &u)| (k as f64 * ts, u))
            .collect();
        decimate(&p, 1500)
    };
    Figure {
        title: "u: simulation against eq. (56), corrected (scale -1/b, sign of g)".into(),
        x_label: "t [s]".into(),
        panels: vec![Panel {
            y_label: "u [V]".into(),
            y_range: None,
            series: vec![
                series("simulated u", pts(us), 2),
                series(
                    "-(1/b) p/(s + p) (g - A(s) y*), p = c0 beta b",
                    pts(u_eq56),
                    1,
                ),
            ],
        }],
    }
}
