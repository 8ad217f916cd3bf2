//! The valve-cylinder under a stiff integrator: diffsol's ESDIRK34 (an L-stable singly diagonally
//! implicit Runge-Kutta method of order 3 with an embedded error estimate, Jørgensen et al. 2018)
//! with per-state absolute tolerances, as a [`Stepper`] of the sampled-data loop.
//!
//! The chamber pressures make the right-hand side stiff (the laminar orifice region and the bulk
//! modulus put eigenvalues far beyond the loop's bandwidth), which an explicit method pays for with
//! tiny steps; an implicit method with error control steps over them. The held command enters the
//! spool equation additively, so the Jacobian does not change with it: at each sample only the
//! stored derivative (the first, explicit stage) is refreshed.

use crate::model::plant::{Plant, MAX_ORDER};
use crate::model::valve_cylinder::{ValveCylinder, DIM};
use crate::solve::integrate::Stats;
use crate::solve::sim::{SimError, Stepper};
use diffsol::{NalgebraLU, NalgebraMat, OdeBuilder, OdeSolverMethod, OdeSolverStopReason, Vector};
use std::cell::Cell;

type Mat = NalgebraMat<f64>;

/// Position accuracy of a valve-cylinder run when `[simulation] tolerance` is absent [m].
pub const DEFAULT_TOLERANCE: f64 = 1e-8;

/// Local (per-step) tolerance per unit of the asked global position accuracy. Measured on the
/// shipped scenario: the closed loop through stick-slip friction (the steep smooth sign at
/// v = 0) and the overlap carries the steps' errors into a global position error 200 to 400
/// times the local tolerance (without dry friction, 2 to 5 times); 1/1000 makes halving the
/// tolerance change y by less than the tolerance (`tests/madrc/valve_cylinder.rs`).
pub const LOCAL_PER_GLOBAL: f64 = 1e-3;

/// The integration accuracy asked of the valve-cylinder: a position tolerance [m] turned into an
/// absolute tolerance per state by the plant's own scales.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StiffSettings {
    /// Absolute tolerance of `[y, v, p1, p2, x_v, v_v, p_s]` in their units.
    pub atol: [f64; DIM],
    /// Relative tolerance [-].
    pub rtol: f64,
}

impl StiffSettings {
    /// Tolerances for a global position accuracy `tolerance` [m], as local tolerances
    /// [`LOCAL_PER_GLOBAL`] times smaller: for position that, a pressure error that the hydraulic
    /// stiffness turns into that displacement, a velocity error of `tolerance w_h`, and a spool
    /// error whose extra flow over `1/w_h` moves the piston by `tolerance`.
    pub fn for_position(plant: &ValveCylinder, tolerance: f64) -> Self {
        let tolerance = tolerance * LOCAL_PER_GLOBAL;
        let p = &plant.params;
        let wh = p.hydraulic_frequency();
        let (v1, v2) = p.volumes(p.operating_position);
        let pa = p.bulk_modulus * (p.piston_area.powi(2) / v1 + p.annulus_area.powi(2) / v2)
            / p.piston_area;
        let flow = p.orifice_coefficient() * (0.5 * (p.supply_pressure - p.tank_pressure)).sqrt();
        let xv = p.piston_area * wh / flow;
        StiffSettings {
            atol: [
                tolerance,
                tolerance * wh,
                tolerance * pa,
                tolerance * pa,
                tolerance * xv,
                tolerance * xv * p.spool_frequency,
                tolerance * pa,
            ],
            rtol: tolerance,
        }
    }
}

/// The stiff integrator's view of the plant during one run (see [`with_stepper`]): the state
/// at the last sample and the closure that advances the solver over one interval.
struct Run<'p, F> {
    plant: &'p ValveCylinder,
    y: [f64; DIM],
    /// Time [s] and held command [V] of the state `y`.
    t: f64,
    u: f64,
    step: F,
    stats: Stats,
}

/// A [`Stepper`] of the valve-cylinder that also gives its raw state, to start another run
/// where this one ended (the plant FMU builds one per communication step).
pub trait StiffRun: Stepper {
    /// The raw state `[y, v, p1~, p2~, x_v, v_v, p_s~]` (pressure states below the vapour
    /// pressure carry the void, [`ValveCylinder::pressure`]).
    fn raw(&self) -> [f64; DIM];
}

/// Runs `f` with a [`Stepper`] of `plant` from state `x0` at t = 0 under `settings`. The solver
/// borrows the problem it was built from, so both live in this call's frame.
pub fn with_stepper<R>(
    plant: &ValveCylinder,
    settings: StiffSettings,
    x0: [f64; DIM],
    f: impl FnOnce(&mut dyn Stepper) -> R,
) -> Result<R, SimError> {
    with_run(plant, settings, 0.0, x0, |run| f(run))
}

/// The reported state `[y, y', y'', p1, p2, x_v, v_v, p_s]` of the raw state `x` at time `t` [s]
/// under the command `u` [V]: the first three as for eq. (1) (y'' from the right-hand side), then
/// the acting chamber pressures [Pa], the spool [m, m/s] and the supply pressure [Pa].
pub fn reported_state(plant: &ValveCylinder, t: f64, x: &[f64; DIM], u: f64) -> [f64; MAX_ORDER] {
    let mut d = [0.0; DIM];
    plant.deriv(t, x, u, &mut d);
    let mut s = [0.0; MAX_ORDER];
    s[0] = x[0];
    s[1] = x[1];
    s[2] = d[1];
    s[3..DIM + 1].copy_from_slice(&x[2..]);
    for i in [3, 4, 7] {
        s[i] = plant.pressure(s[i]);
    }
    s
}

/// [`with_stepper`] from time `t0` [s], giving a [`StiffRun`].
pub fn with_run<R>(
    plant: &ValveCylinder,
    settings: StiffSettings,
    t0: f64,
    x0: [f64; DIM],
    f: impl FnOnce(&mut dyn StiffRun) -> R,
) -> Result<R, SimError> {
    let u = Cell::new(0.0);
    let evals = Cell::new(0u64);
    // Without a supply circuit the supply pressure is a constant: the solver integrates the
    // first six states only.
    let n = if plant.params.supply.is_some() {
        DIM
    } else {
        DIM - 1
    };
    let full = move |x: &[f64]| {
        let mut s = x0;
        s[..n].copy_from_slice(&x[..n]);
        s
    };
    let deriv = move |t: f64, x: &[f64], uval: f64, dx: &mut [f64]| {
        let mut d = [0.0; DIM];
        plant.deriv(t, &full(x), uval, &mut d);
        dx[..n].copy_from_slice(&d[..n]);
    };
    let rhs = |x: &[f64], _p: &[f64], t: f64, dx: &mut [f64]| {
        evals.set(evals.get() + 1);
        deriv(t, x, u.get(), dx);
    };
    // Jacobian-vector products by forward differences along v: the Newton iterations only need
    // an approximate Jacobian (the embedded error estimate, not the Jacobian, sets the accuracy).
    let jac = |x: &[f64], _p: &[f64], t: f64, v: &[f64], jv: &mut [f64]| {
        let norm: f64 = v.iter().map(|a| a.abs()).sum();
        if norm == 0.0 {
            jv.fill(0.0);
            return;
        }
        let scale: f64 = x.iter().zip(v).map(|(a, b)| a.abs() * b.abs()).sum::<f64>() / norm;
        let h = f64::EPSILON.sqrt() * (1.0 + scale) / norm;
        let mut xp = [0.0; DIM];
        for i in 0..n {
            xp[i] = x[i] + h * v[i];
        }
        let (mut f0, mut f1) = ([0.0; DIM], [0.0; DIM]);
        evals.set(evals.get() + 2);
        deriv(t, x, u.get(), &mut f0);
        deriv(t, &xp, u.get(), &mut f1);
        for i in 0..n {
            jv[i] = (f1[i] - f0[i]) / h;
        }
    };
    let problem = OdeBuilder::<Mat>::new()
        .rtol(settings.rtol)
        .atol(settings.atol[..n].to_vec())
        .h0(1e-6)
        .t0(t0)
        .rhs_implicit(rhs, jac)
        .init(move |_p, _t, y| y.copy_from_slice(&x0[..n]), n)
        .build()
        .map_err(|e| SimError::Plant(format!("the stiff integrator cannot be set up: {e}")))?;
    let mut solver = problem
        .esdirk34::<NalgebraLU<f64>>()
        .map_err(|e| SimError::Plant(format!("the stiff integrator cannot start: {e}")))?;
    // The run's length, not a step budget, bounds the work; a step size below 1e-14 s stops it.
    solver.config_mut().maximum_number_timesteps = usize::MAX;
    solver.config_mut().minimum_timestep = 1e-14;
    let (u_ref, evals_ref) = (&u, &evals);
    let step = move |t1: f64, uval: f64, y: &mut [f64; DIM]| -> Result<Stats, String> {
        u_ref.set(uval);
        // The command changed: the stored derivative (the first, explicit stage) with it.
        {
            let st = solver.state_mut();
            let mut x = [0.0; DIM];
            for (i, xi) in x.iter_mut().enumerate().take(n) {
                *xi = st.y.get_index(i);
            }
            let mut d = [0.0; DIM];
            deriv(*st.t, &x, uval, &mut d);
            for (i, di) in d.iter().enumerate().take(n) {
                st.dy.set_index(i, *di);
            }
        }
        solver.set_stop_time(t1).map_err(|e| e.to_string())?;
        loop {
            match solver.step().map_err(|e| e.to_string())? {
                OdeSolverStopReason::TstopReached => break,
                _ => continue,
            }
        }
        let st = solver.state();
        for (i, yi) in y.iter_mut().enumerate().take(n) {
            *yi = st.y.get_index(i);
        }
        let s = solver.get_statistics();
        Ok(Stats {
            steps: s.number_of_steps as u64,
            rejected: (s.number_of_error_test_failures + s.number_of_nonlinear_solver_fails) as u64,
            rhs_evals: evals_ref.get(),
            ..Stats::default()
        })
    };
    let mut run = Run {
        plant,
        y: x0,
        t: t0,
        u: 0.0,
        step,
        stats: Stats::default(),
    };
    Ok(f(&mut run))
}

impl<F> Stepper for Run<'_, F>
where
    F: FnMut(f64, f64, &mut [f64; DIM]) -> Result<Stats, String>,
{
    fn dim(&self) -> usize {
        DIM
    }
    fn output(&self) -> f64 {
        self.plant.output(&self.y)
    }
    /// `[y, y', y'', p1, p2, x_v, v_v, p_s]`: the first three as for eq. (1) (y'' from the
    /// right-hand side), then the acting chamber pressures [Pa], the spool [m, m/s] and the
    /// supply pressure [Pa].
    fn state(&self) -> [f64; MAX_ORDER] {
        reported_state(self.plant, self.t, &self.y, self.u)
    }
    fn advance(&mut self, t0: f64, t1: f64, u: f64) -> Result<(), SimError> {
        let before = self.y;
        match (self.step)(t1, u, &mut self.y) {
            Ok(stats) => {
                self.stats = stats;
                (self.t, self.u) = (t1, u);
                Ok(())
            }
            Err(e) => Err(SimError::Diverged {
                time: t0,
                reason: format!("the stiff integrator failed: {e}"),
                state: before.to_vec(),
            }),
        }
    }
    fn check(&self, t1: f64, bound: f64) -> Option<SimError> {
        crate::solve::sim::check_state(self.plant, &self.y, t1, bound)
    }
    fn stats(&self) -> Stats {
        self.stats
    }
}

impl<F> StiffRun for Run<'_, F>
where
    F: FnMut(f64, f64, &mut [f64; DIM]) -> Result<Stats, String>,
{
    fn raw(&self) -> [f64; DIM] {
        self.y
    }
}
