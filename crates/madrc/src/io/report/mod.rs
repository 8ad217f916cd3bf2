//! `madrc analyze`: everything the paper states about a scenario, beside what the real loop does.

use crate::analysis::paper::{self, FreqPoint, Lemma1};
use crate::analysis::robust::{self, Kharitonov, LoopPoles, Robust};
use crate::scenario::{Model, Scenario};
use crate::solve::sim::SimError;
use serde::Serialize;

pub mod figures;
pub use figures::{margin_figures, Figures};

/// The analysis of one scenario. Poles are [re, im] pairs; SI units throughout.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// Sample time [s].
    pub ts: f64,
    /// Plant coefficients a0 .. a(n-1) (eq. 1) and nominal b used by the linear analysis.
    pub plant_a: Vec<f64>,
    /// Nominal b [m/(s^3 V)].
    pub plant_b: f64,
    /// What the linear analysis's plant is when the scenario simulates another one: with
    /// `[plant.valve_cylinder]`, its eq. (1) reduction (the simulated figures are of the
    /// valve-cylinder itself); with `[plant.fmu]`, the nominal eq. (1) model. `None` otherwise.
    pub analysed_plant: Option<String>,
    /// Filter coefficients alpha (eq. 10).
    pub alpha: Vec<f64>,
    /// ESO gains in use.
    pub observer_gains: Vec<f64>,
    /// beta = K0 sign(b).
    pub beta: f64,
    /// Poles of A_m - L C (eq. 20) [rad/s].
    pub observer_poles: Vec<[f64; 2]>,
    /// Continuous-time closed-loop poles [rad/s].
    pub closed_loop_poles_continuous: Vec<[f64; 2]>,
    /// Estimated absolute error of each continuous pole [rad/s]: the largest change under random
    /// perturbations of the balanced loop matrix of the size of the eigensolver's backward error,
    /// times ten (large for multiple and clustered poles, such as the filter's n-fold -gamma).
    pub closed_loop_poles_continuous_uncertainty: Vec<f64>,
    /// Sampled-data closed-loop poles (z-plane), by decreasing |z|.
    pub closed_loop_poles_sampled: Vec<[f64; 2]>,
    /// Estimated absolute error of each sampled pole.
    pub closed_loop_poles_sampled_uncertainty: Vec<f64>,
    /// The continuous stability verdict cannot flip within the poles' estimated errors.
    pub continuous_verdict_trusted: bool,
    /// The sampled stability verdict cannot flip within the poles' estimated errors.
    pub sampled_verdict_trusted: bool,
    /// All continuous poles in the open left half-plane.
    pub stable_continuous: bool,
    /// All sampled poles inside the unit circle.
    pub stable_sampled: bool,
    /// Largest real part of the continuous poles [rad/s].
    pub max_real_continuous: f64,
    /// Largest |z| of the sampled poles.
    pub max_abs_sampled: f64,
    /// Connected stable range of b around the nominal, continuous loop (bisection to 1e-6) [m/(s^3 V)].
    pub stable_b_range_continuous: Option<[f64; 2]>,
    /// The same for the sampled-data loop.
    pub stable_b_range_sampled: Option<[f64; 2]>,
    /// c0 used for the paper's polynomial (Remark 3).
    pub c0: f64,
    /// P(s) of eq. (29)-(30), ascending coefficients.
    pub paper_polynomial: Vec<f64>,
    /// Roots of P(s) [rad/s].
    pub paper_polynomial_roots: Vec<[f64; 2]>,
    /// Roots of the approximation (36): -c0 beta b and -gamma (n times) [rad/s].
    pub paper_approximation_roots: Vec<[f64; 2]>,
    /// Lemma 1 with d0 = gamma, B0 = c0 K0 b.
    pub lemma1: Lemma1,
    /// Theorem 1 (ii) / eq. (54) against the simulation.
    pub theorem1: Option<Theorem1>,
    /// Eq. (55)-(56) against the simulated u.
    pub eq56: Option<Eq56>,
    /// Robust stability over the scenario's `[uncertainty]` box.
    pub robust: Option<RobustReport>,
    /// The real observer's G(s) and M(s) (from A_m - L C) beside the formula of eq. (24)-(25).
    pub observer_response: ObserverResponse,
    /// Gain, phase, delay and disk margins, Ms, Mt and bandwidth of the loop broken at the plant
    /// input (= at the measured output for this single-loop system), nominal plant.
    pub margins: LoopMargins,
}

/// Margins of the sampled-data loop (as simulated) and of the continuous loop, and the worst
/// over the uncertainty box's vertices.
#[derive(Clone, Debug, Serialize)]
pub struct LoopMargins {
    /// The sampled-data loop at Ts (controller's discrete state space, plant by exact ZOH; the
    /// valve-flow EHA linearised at rest, b = b(0)).
    pub sampled: crate::analysis::margins::Margins,
    /// The continuous-time loop.
    pub continuous: crate::analysis::margins::Margins,
    /// Worst sampled-loop margins over the vertices of the `[uncertainty]` box (or the corners of
    /// the physical set), each with the plant where it occurs.
    pub worst_over_box: Option<WorstMargins>,
}

/// The smallest of each sampled-loop margin over a set of plants, and where.
#[derive(Clone, Debug, Serialize)]
pub struct WorstMargins {
    /// Smallest upper gain margin and its plant (`None`: no plant has a phase crossover).
    pub gain_margin: Option<(f64, robust::PlantPoint)>,
    /// Smallest phase margin [deg] and its plant.
    pub phase_margin_deg: Option<(f64, robust::PlantPoint)>,
    /// Smallest delay margin [s] and its plant.
    pub delay_margin_s: Option<(f64, robust::PlantPoint)>,
    /// Smallest disk margin and its plant.
    pub disk_margin: Option<(f64, robust::PlantPoint)>,
    /// Largest Ms and its plant.
    pub ms: Option<(f64, robust::PlantPoint)>,
    /// Plants checked.
    pub points_checked: usize,
    /// Plants whose closed loop is unstable (their margins are left out: a margin is a distance
    /// to instability from a stable loop).
    pub unstable: Vec<robust::PlantPoint>,
}

/// The worst sampled-loop margins over `points`.
pub fn worst_margins(
    points: &[robust::PlantPoint],
    spec: &crate::control::controller::ControllerSpec,
    ts: f64,
) -> WorstMargins {
    let mut w = WorstMargins {
        gain_margin: None,
        phase_margin_deg: None,
        delay_margin_s: None,
        disk_margin: None,
        ms: None,
        points_checked: points.len(),
        unstable: Vec::new(),
    };
    let keep = |slot: &mut Option<(f64, robust::PlantPoint)>,
                v: Option<f64>,
                p: &robust::PlantPoint,
                smaller: bool| {
        if let Some(v) = v {
            let better = match slot {
                Some((x, _)) => (smaller && v < *x) || (!smaller && v > *x),
                None => true,
            };
            if better {
                *slot = Some((v, p.clone()));
            }
        }
    };
    for p in points {
        if robust::sampled_margin(&p.a, p.b, spec, ts) >= 1.0 {
            w.unstable.push(p.clone());
            continue;
        }
        let m = crate::analysis::margins::sampled_margins(&p.a, p.b, spec, ts);
        keep(&mut w.gain_margin, m.gain_margin.map(|g| g[0]), p, true);
        keep(
            &mut w.phase_margin_deg,
            m.phase_margin_deg.map(|g| g[0]),
            p,
            true,
        );
        keep(
            &mut w.delay_margin_s,
            m.delay_margin_s.map(|g| g[0]),
            p,
            true,
        );
        keep(&mut w.disk_margin, Some(m.disk_margin[0]), p, true);
        keep(&mut w.ms, Some(m.ms[0]), p, false);
    }
    w
}

/// The real observer's transfer functions beside eq. (24)-(25)'s formula.
#[derive(Clone, Debug, Serialize)]
pub struct ObserverResponse {
    /// w0 of the formula `M = (w0/(s + w0))^(n+1)` [rad/s]: the scenario's w0, or L1/(n+1) for
    /// explicit gains (what the formula would need for the first gain).
    pub w0_formula: f64,
    /// Largest |G_real(jw) - G_formula(jw)| (= |M_real - M_formula|) over 400 log-spaced
    /// frequencies from w0/1000 to 100 w0.
    pub max_abs_difference: f64,
    /// Where it occurs [rad/s].
    pub frequency_of_max_difference: f64,
    /// Largest ||G_real(jw)| - |G_formula(jw)|| over the same frequencies.
    pub max_magnitude_difference_g: f64,
    /// The formula describes the real observer (largest difference below 1e-6).
    pub formula_holds: bool,
}

/// Theorem 1's bound beside the simulated errors.
#[derive(Clone, Debug, Serialize)]
pub struct Theorem1 {
    /// H + D used: sup |g| of the disturbance terms plus b |dead-zone breakpoint| [m/s^n].
    pub h_plus_d: f64,
    /// Bound on lim sup |e^(k)| for k = 1..n (|1 - c0_bar| -> 1) [m/s^k].
    pub bound: Vec<f64>,
    /// max |e^(k)| over the second half of the simulation, k = 1..n [m/s^k].
    pub simulated: Vec<f64>,
    /// Each simulated value within its bound.
    pub holds: Vec<bool>,
    /// The simulation stopped early (diverged); then `simulated` is empty.
    pub simulation_error: Option<String>,
}

/// Eq. (56) beside the simulated command.
#[derive(Clone, Debug, Serialize)]
pub struct Eq56 {
    /// RMS of the simulated u [V].
    pub rms_u: f64,
    /// RMS of u minus eq. (56) as printed, `-p/(s + p) v`, `p = c0 beta b`, `v = g + A(s) y*` [V].
    pub rms_diff_as_written: f64,
    /// RMS of u minus the corrected form `-(1/b) p/(s + p) (g - A(s) y*)` (scale -1/b, and g
    /// entering with the sign the loop's steady state needs) [V].
    pub rms_diff_rescaled: f64,
}

/// Robust stability over the box, two ways.
#[derive(Clone, Debug, Serialize)]
pub struct RobustReport {
    /// The full loops on vertices and a dense grid.
    pub full_loop: Robust,
    /// Kharitonov's theorem on the paper's interval polynomial P(s) with c0 in [0.25, 1).
    pub kharitonov: Kharitonov,
    /// "the paper's approximation says X, the full loop says Y".
    pub verdict: String,
}

/// Frequency responses of M(s) (eq. 25) and G(s) (eq. 24) as the formula with `w0`, order `n`,
/// and of the real observer with filter coefficients `alpha` and gains `l`:
/// `(formula M, formula G, real M, real G)`.
pub fn bode(w0: f64, alpha: &[f64], l: &[f64]) -> [Vec<FreqPoint>; 4] {
    let n = alpha.len();
    let ws = paper::logspace(w0 * 1e-3, w0 * 1e2, 400);
    [
        paper::m_response(w0, n, &ws),
        paper::g_response(w0, n, &ws),
        paper::observer_m_response(alpha, l, &ws),
        paper::observer_g_response(alpha, l, &ws),
    ]
}

/// Compares the real observer's G with the formula of eq. (24).
pub fn observer_response(w0: f64, alpha: &[f64], l: &[f64]) -> ObserverResponse {
    let n = alpha.len();
    let ws = paper::logspace(w0 * 1e-3, w0 * 1e2, 400);
    let (mut worst, mut at, mut worst_mag) = (0.0f64, ws[0], 0.0f64);
    for &w in &ws {
        let formula = nalgebra::Complex::new(1.0, 0.0)
            - (nalgebra::Complex::new(w0, 0.0) / nalgebra::Complex::new(w0, w)).powi(n as i32 + 1);
        let real = paper::observer_g(alpha, l, w);
        let d = (formula - real).norm();
        worst_mag = worst_mag.max((formula.norm() - real.norm()).abs());
        if d > worst || d.is_nan() {
            (worst, at) = (d, w);
        }
    }
    ObserverResponse {
        w0_formula: w0,
        max_abs_difference: worst,
        frequency_of_max_difference: at,
        max_magnitude_difference_g: worst_mag,
        formula_holds: worst < 1e-6,
    }
}

/// Analyses a scenario; runs its simulation once for Theorem 1 and eq. (56).
pub fn analyze(scenario: &Scenario, model: &Model) -> (Report, Figures) {
    analyze_with_progress(scenario, model, &|_, _| {})
}

/// The loop at a glance (what the tuning page shows beside a simulation): the poles and the
/// stable range of b, without the robust grid, the maps or the figures of [`analyze`].
#[derive(Clone, Debug, Serialize)]
pub struct LoopView {
    /// The plant's nominal b [m/(s^n V)] (the valve-flow b at rest).
    pub b: f64,
    /// Observer poles [rad/s], as [re, im].
    pub observer_poles: Vec<[f64; 2]>,
    /// Closed-loop poles of the sampled loop (z-plane), as [re, im].
    pub closed_loop_poles_sampled: Vec<[f64; 2]>,
    /// Largest |z| of the sampled loop.
    pub max_abs_sampled: f64,
    /// The sampled loop is stable.
    pub stable_sampled: bool,
    /// The range of b over which the sampled loop is stable (bisection to 1e-6).
    pub stable_b_range_sampled: Option<[f64; 2]>,
}

/// [`LoopView`] of a built scenario (the linearised loop, as [`analyze`] says).
pub fn loop_view(model: &Model) -> LoopView {
    let spec = &model.controller;
    let ts = model.settings.ts;
    let a = model.plant.a().to_vec();
    let b = model.plant.b_nominal();
    let poles = robust::loop_poles(&a, b, spec, ts);
    LoopView {
        b,
        observer_poles: robust::observer_poles(spec),
        closed_loop_poles_sampled: poles.sampled.clone(),
        max_abs_sampled: poles.max_abs_sampled,
        stable_sampled: poles.max_abs_sampled < 1.0,
        stable_b_range_sampled: robust::stable_range_signed(b, 1e-6, |bb| {
            robust::sampled_margin(&a, bb, spec, ts) < 1.0
        }),
    }
}

/// [`analyze`], calling `progress(done, total)` while the robust check walks its points.
pub fn analyze_with_progress(
    scenario: &Scenario,
    model: &Model,
    progress: &dyn Fn(usize, usize),
) -> (Report, Figures) {
    let spec = &model.controller;
    let ts = model.settings.ts;
    let a = model.plant.a().to_vec();
    // b keeps its sign: with b_sign = sign(b), beta b = K0 |b| and every quantity below is the
    // mirror of the b > 0 case.
    let b = model.plant.b_nominal();
    let n = a.len();
    let (alpha, l) = crate::control::linear::coefficients(spec);
    let beta = spec.k0 * spec.b_sign;
    let poles: LoopPoles = robust::loop_poles(&a, b, spec, ts);
    let range = |sampled: bool| {
        robust::stable_range_signed(b, 1e-6, |bb| {
            if sampled {
                robust::sampled_margin(&a, bb, spec, ts) < 1.0
            } else {
                robust::continuous_margin(&a, bb, spec) < 0.0
            }
        })
    };
    let c0 = 0.5;
    let p = paper::paper_polynomial(&a, b, beta, spec.gamma, c0);
    let proots = crate::analysis::poly::roots(&p);
    let mut approx = vec![[-c0 * beta * b, 0.0]];
    approx.extend(std::iter::repeat_n([-spec.gamma, 0.0], n));
    let lemma1 = paper::lemma1(spec.gamma, n, c0 * beta * b);

    // One simulation for Theorem 1 and eq. (56).
    let mut states: Vec<[f64; crate::model::plant::MAX_ORDER]> = Vec::new();
    let mut us = Vec::new();
    let sim = model.run(|s| {
        states.push(s.state);
        us.push(s.u);
    });
    let dz = model
        .plant
        .dead_zone()
        .map(|d| b.abs() * d.left.abs().max(d.right.abs()))
        .unwrap_or(0.0);
    let g_sup: f64 = model.plant.disturbance().iter().map(|s| s.bounds().0).sum();
    let h_plus_d = g_sup + dz;
    let ref_bounds = model
        .reference
        .derivative_bounds(n, model.settings.duration);
    let bound = paper::theorem1_bound(spec.gamma, n, h_plus_d, &ref_bounds);
    let u_eq56 = if sim.is_ok() {
        eq56_rescaled(model, &a, b, c0 * beta * b, us.len())
    } else {
        Vec::new()
    };
    let (theorem1, eq56) = match &sim {
        Ok(_) => {
            let half = states.len() / 2;
            let mut d = vec![0.0; n + 1];
            let mut simulated = vec![0.0f64; n];
            for k in half.max(1)..states.len().saturating_sub(1) {
                let t = k as f64 * ts;
                model.reference.derivatives(t, &mut d);
                for (j, s) in simulated.iter_mut().enumerate().take(n) {
                    let order = j + 1;
                    let yk = if order < n {
                        states[k][order]
                    } else {
                        (states[k + 1][n - 1] - states[k - 1][n - 1]) / (2.0 * ts)
                    };
                    *s = s.max((yk - d[order]).abs());
                }
            }
            let holds = simulated.iter().zip(&bound).map(|(s, b)| s <= b).collect();
            let (mut s_u, mut s_w, mut s_r) = (0.0, 0.0, 0.0);
            for (&u, &ua) in us.iter().zip(&u_eq56) {
                s_u += u * u;
                // as printed: -p/(s + p) v, v = g + A(s) y*
                let up = ua.1;
                s_w += (u - up) * (u - up);
                s_r += (u - ua.0) * (u - ua.0);
            }
            let m = us.len().max(1) as f64;
            (
                Some(Theorem1 {
                    h_plus_d,
                    bound: bound.clone(),
                    simulated,
                    holds,
                    simulation_error: None,
                }),
                Some(Eq56 {
                    rms_u: (s_u / m).sqrt(),
                    rms_diff_as_written: (s_w / m).sqrt(),
                    rms_diff_rescaled: (s_r / m).sqrt(),
                }),
            )
        }
        Err(e) => (
            Some(Theorem1 {
                h_plus_d,
                bound: bound.clone(),
                simulated: Vec::new(),
                holds: Vec::new(),
                simulation_error: Some(sim_error(e)),
            }),
            None,
        ),
    };

    let robust = scenario
        .uncertainty
        .as_ref()
        .map(|u| robust_report(model, u, poles.max_abs_sampled < 1.0, progress));

    let w0_axis = match &spec.observer {
        crate::control::controller::Observer::Bandwidth(w) => *w,
        crate::control::controller::Observer::Explicit(l) => l[0] / (n + 1) as f64,
    };
    let map_b_k0 = robust::stability_map(
        &a,
        b,
        spec,
        ts,
        robust::MapParam::B,
        (b.abs() / 100.0, b.abs() * 100.0),
        robust::MapParam::K0,
        (spec.k0 / 100.0, spec.k0 * 100.0),
        40,
    );
    let map_b_w0 = robust::stability_map(
        &a,
        b,
        spec,
        ts,
        robust::MapParam::B,
        (b.abs() / 100.0, b.abs() * 100.0),
        robust::MapParam::W0,
        (w0_axis / 20.0, (w0_axis * 20.0).min(3.0 / ts)),
        40,
    );
    let obs_response = observer_response(w0_axis, &alpha, &l);
    let bode_fig = figures::observer_bode(w0_axis, &alpha, &l, obs_response.max_abs_difference);
    let eq56_fig = eq56
        .as_ref()
        .map(|_| figures::eq56_figure(ts, &us, &u_eq56.iter().map(|x| x.0).collect::<Vec<_>>()));

    let worst_over_box = scenario.uncertainty.as_ref().map(|u| {
        let points = model
            .physical_points(Some(u), 2)
            .unwrap_or_else(|| robust::box_points(&model.parameter_box(Some(u)), 0));
        worst_margins(&points, spec, ts)
    });
    let sampled_margins = crate::analysis::margins::sampled_margins(&a, b, spec, ts);
    let [loop_bode, nyquist, sensitivity] = margin_figures(&a, b, spec, ts, &sampled_margins);
    let margins = LoopMargins {
        sampled: sampled_margins,
        continuous: crate::analysis::margins::continuous_margins(&a, b, spec),
        worst_over_box,
    };
    let report = Report {
        ts,
        plant_a: a.clone(),
        plant_b: b,
        analysed_plant: if model.valve.is_some() {
            Some("the eq. (1) reduction of [plant.valve_cylinder] at its operating point (its assumptions: `madrc scenario reduce`); simulated figures are of the valve-cylinder itself".into())
        } else if model.plant_fmu.is_some() {
            Some(
                "the nominal eq. (1) model of the scenario; simulated figures are of the plant FMU"
                    .into(),
            )
        } else {
            None
        },
        alpha,
        observer_gains: l,
        beta,
        observer_poles: robust::observer_poles(spec),
        stable_continuous: poles.max_real_continuous < 0.0,
        stable_sampled: poles.max_abs_sampled < 1.0,
        max_real_continuous: poles.max_real_continuous,
        max_abs_sampled: poles.max_abs_sampled,
        closed_loop_poles_continuous: poles.continuous,
        closed_loop_poles_continuous_uncertainty: poles.continuous_uncertainty,
        closed_loop_poles_sampled: poles.sampled,
        closed_loop_poles_sampled_uncertainty: poles.sampled_uncertainty,
        continuous_verdict_trusted: poles.continuous_verdict_trusted,
        sampled_verdict_trusted: poles.sampled_verdict_trusted,
        stable_b_range_continuous: range(false),
        stable_b_range_sampled: range(true),
        c0,
        paper_polynomial: p,
        paper_polynomial_roots: proots.iter().map(|z| [z.re, z.im]).collect(),
        paper_approximation_roots: approx,
        lemma1,
        theorem1,
        eq56,
        robust,
        observer_response: obs_response,
        margins,
    };
    (
        report,
        Figures {
            bode: bode_fig,
            map_b_k0,
            map_b_w0,
            eq56: eq56_fig,
            loop_bode,
            nyquist,
            sensitivity,
        },
    )
}

/// The robust check over the scenario's `[uncertainty]` box `u`: the full loop at its points
/// (physical sets when the box is physical), and Kharitonov on the paper's interval polynomial.
fn robust_report(
    model: &Model,
    u: &crate::scenario::UncertaintySection,
    nominal_stable: bool,
    progress: &dyn Fn(usize, usize),
) -> RobustReport {
    let spec = &model.controller;
    let ts = model.settings.ts;
    let bx = model.parameter_box(Some(u));
    // Physical uncertainty is checked at physical sets (a and b are correlated through
    // them); the box of a and b, their hull, serves Kharitonov only.
    let (full, over) = match model.physical_points(Some(u), 20_000) {
        Some(points) => (
            robust::robust_check_points_progress(&points, spec, ts, &|d| progress(d, points.len())),
            "physical parameter sets (corners and grid of [uncertainty.eha]) mapped to a and b",
        ),
        None => {
            let g = grid_per_axis(bx.a.len() as u32 + 1);
            let what = if g == 7 {
                "the box of a and b (vertices and a 7-point grid per axis)"
            } else {
                "the box of a and b (vertices and a coarser grid per axis, at most 20 000 points)"
            };
            // The nominal plant lies in the box: when its loop is unstable, so is the box's,
            // and the vertices alone say where it is worst.
            let grid = if nominal_stable { g } else { 0 };
            let points = robust::box_points(&bx, grid);
            let r = robust::robust_check_points_progress(&points, spec, ts, &|d| {
                progress(d, points.len())
            });
            (r, what)
        }
    };
    let (lo, hi) = robust::paper_interval_polynomial(&bx, spec.k0, spec.gamma, (0.25, 1.0));
    let kh = robust::kharitonov(&lo, &hi);
    let say = |ok: bool| if ok { "stable" } else { "not proven stable" };
    let verdict = format!(
        "over {over}: the paper's interval polynomial P(s) (Kharitonov, c0 in [0.25, 1)) says {}; the full continuous loop says {} (worst max Re = {:.4e} rad/s); the sampled-data loop at Ts = {ts} s says {} (worst max |z| = {:.6})",
        say(kh.robustly_stable),
        if full.stable_continuous { "stable" } else { "UNSTABLE somewhere in the box" },
        full.worst_continuous,
        if full.stable_sampled { "stable" } else { "UNSTABLE somewhere in the box" },
        full.worst_sampled,
    );
    RobustReport {
        full_loop: full,
        kharitonov: kh,
        verdict,
    }
}

/// Grid points per axis of the robust check over a box of `dims` parameters: 7, fewer for high
/// orders so that the grid has at most 20 000 points (2 at the least).
pub fn grid_per_axis(dims: u32) -> usize {
    let mut g = 7usize;
    while g > 2 && g.pow(dims) > 20_000 {
        g -= 1;
    }
    g
}

/// Eq. (56) at the samples, two ways, filtered exactly (ZOH) with `p = c0 beta b` (> 0 when
/// b_sign = sign(b)):
/// - `.0`, the form the loop's steady state needs (at DC the loop gives `u = (A(0) y* - g) / b`):
///   `u ~ -(1/b) p/(s + p) (g - A(s) y*)`, with `A(s) y* = y*^(n) + a(n-1) y*^(n-1) + .. + a0 y*`;
/// - `.1`, eq. (56) as printed: `u ~ -p/(s + p) v`, `v = g + A(s) y*` (eq. 55), off by a factor
///   -b in scale and in the sign of g.
fn eq56_rescaled(model: &Model, a: &[f64], b: f64, pole: f64, samples: usize) -> Vec<(f64, f64)> {
    let n = a.len();
    let ts = model.settings.ts;
    let f = (-pole * ts).exp();
    let mut d = vec![0.0; n + 1];
    let (mut x, mut xp) = (0.0, 0.0);
    let mut out = Vec::with_capacity(samples);
    for k in 0..samples {
        let t = k as f64 * ts;
        out.push((-x / b, -xp));
        model.reference.derivatives(t, &mut d);
        let g = crate::model::signal::sum(model.plant.disturbance(), t);
        let mut ay = d[n];
        for i in 0..n {
            ay += a[i] * d[i];
        }
        x = f * x + (1.0 - f) * (g - ay);
        xp = f * xp + (1.0 - f) * (g + ay);
    }
    out
}

fn sim_error(e: &SimError) -> String {
    e.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 7^4 = 2401 for the paper's order 3; order 6 (7 parameters) drops to 4 (4^7 = 16 384,
    /// 5^7 = 78 125); order 8 to 3 (3^9 = 19 683); never below 2.
    #[test]
    fn robust_grid_is_bounded() {
        assert_eq!(grid_per_axis(4), 7);
        assert_eq!(grid_per_axis(7), 4);
        assert_eq!(grid_per_axis(9), 3);
        assert_eq!(grid_per_axis(20), 2);
        for d in 1..=9 {
            let g = grid_per_axis(d);
            assert!(g.pow(d) <= 20_000 || g == 2, "dims {d}: {g}");
        }
    }
}
