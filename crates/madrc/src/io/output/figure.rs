//! The paper's Figure 6 for any scenario's run.

use crate::io::plot::{self, Figure, Panel, Series, PALETTE};
use crate::solve::sim::Sample;

/// The paper's Figure 6 (y and y* against t) with panels for e(t), u(t) and z - z_hat: the
/// modified ADRC on the paper's reference ([`tracking_figure_of`] for any scenario).
pub fn tracking_figure(samples: &[Sample], title: &str) -> Figure {
    tracking_view(
        samples,
        title,
        "y* (eq. 57)",
        crate::control::family::Family::Madrc,
    )
}

/// [`tracking_figure`] for `model`'s run: the reference named by its kind (eq. 57 only for the
/// paper's), and the last panel the observer's error of the scenario's family: z - z_hat [V]
/// for the modified ADRC, y - y_hat [m] for LADRC, none for PID (no observer).
pub fn tracking_figure_of(
    samples: &[Sample],
    title: &str,
    model: &crate::scenario::Model,
) -> Figure {
    let reference = match model.reference {
        crate::model::reference::Reference::Paper { .. } => "y* (eq. 57)",
        _ => "y*",
    };
    tracking_view(samples, title, reference, model.family())
}

fn tracking_view(
    samples: &[Sample],
    title: &str,
    reference: &str,
    family: crate::control::family::Family,
) -> Figure {
    let col = |f: fn(&Sample) -> f64| -> Vec<(f64, f64)> {
        let pts: Vec<(f64, f64)> = samples.iter().map(|s| (s.t, f(s))).collect();
        plot::decimate(&pts, 1500)
    };
    let series = |label: &str, points, k: usize| Series {
        label: label.into(),
        points,
        color: PALETTE[k],
    };
    // The observer error's start (the ESO converging from rest) can be orders of magnitude
    // above the rest of the run: then the axis is fitted to the samples after the first 2 % of
    // the run and the start is clipped, as the label says.
    let obs = |s: &Sample| s.z - s.z_hat;
    let skip = samples.len() / 50;
    let (lo_all, hi_all) =
        crate::solve::metrics::extent(samples.iter().map(obs).filter(|v| v.is_finite()));
    let (lo, hi) =
        crate::solve::metrics::extent(samples[skip..].iter().map(obs).filter(|v| v.is_finite()));
    let clipped = skip > 0 && hi > lo && (hi_all - lo_all) > 3.0 * (hi - lo);
    let (what, legend) = match family {
        crate::control::family::Family::Ladrc => ("y - y_hat [m]", "observer error y - y_hat"),
        _ => ("z - z_hat [V]", "observer error z - z_hat"),
    };
    let (obs_label, obs_range) = if clipped {
        let t = samples[skip].t;
        (
            format!(
                "{what} (clipped for t < {} s)",
                crate::base::text::sig(t, 3)
            ),
            Some((lo, hi)),
        )
    } else {
        (what.to_string(), None)
    };
    let mut panels = vec![
        Panel {
            y_label: "position [m]".into(),
            y_range: None,
            series: vec![
                series("y", col(|s| s.y), 0),
                series(reference, col(|s| s.y_ref), 1),
            ],
        },
        Panel {
            y_label: "e = y - y* [m]".into(),
            y_range: None,
            series: vec![series("e", col(|s| s.e), 3)],
        },
        Panel {
            y_label: "u [V]".into(),
            y_range: None,
            series: vec![series("u", col(|s| s.u), 2)],
        },
    ];
    if family != crate::control::family::Family::Pid {
        panels.push(Panel {
            y_label: obs_label,
            y_range: obs_range,
            series: vec![series(legend, col(|s| s.z - s.z_hat), 4)],
        });
    }
    Figure {
        title: title.into(),
        x_label: "t [s]".into(),
        panels,
    }
}
