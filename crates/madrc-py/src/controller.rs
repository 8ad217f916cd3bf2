//! `madrc.Controller`: the modified ADRC of `madrc-core`, stepped from Python.

use crate::errors::{guard, scenario_error};
use crate::scenario::raw_of;
use madrc::control::controller::{AnyMadrc, AnyMadrcState, Controller as _, ControllerSpec};
use madrc::scenario::{ControllerSection, DiscretizationName, Precision};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

// One per Controller object: boxing the larger variant would add an indirection to every step.
#[allow(clippy::large_enum_variant)]
enum Inner {
    F64(AnyMadrc<f64>, AnyMadrcState<f64>),
    F32(AnyMadrc<f32>, AnyMadrcState<f32>),
}

/// The modified ADRC (eq. 7-21 of the paper), discretised at sample time `ts`, for a loop
/// written in Python.
///
/// Arguments (SI units):
///   order (int): plant order n, 1 to 8.
///   gamma (float): filter pole gamma [rad/s] > 0; Q0's poles at -gamma (eq. 10).
///   k0 (float): output gain magnitude K0 > 0; beta = K0 * b_sign (eq. 31).
///   b_sign (float): sign of the control gain b, 1 or -1 (Assumption 3).
///   w0 (float | None): ESO bandwidth [rad/s] > 0: the n + 1 observer poles at -w0 (eq. 18).
///   observer_gains (sequence | None): ESO gains [L1, .., L(n+1)] used verbatim, instead of w0.
///   ts (float, keyword): sample time Ts [s] > 0.
///   u_min, u_max (float | None, keyword): command limits [V]; absent: none (u_min = -u_max).
///   rate_max (float | None, keyword): limit on |u_dot| [V/s]; absent: none.
///   discretization (str, keyword): "zoh" (exact zero-order hold, default) or "euler".
///   precision (str, keyword): controller arithmetic, "f64" (default) or "f32".
///
/// Invalid arguments raise madrc.ScenarioError (a ValueError) naming the field.
///
/// Timing: step(y, y_ref) at sample k computes u(k) from y(k) and y*(k); the caller holds u(k)
/// over [t_k, t_k + Ts), as `madrc simulate` does.
///
/// State (`state`): [sigma_u (n), zeta_hat (n + 1), u (1)]: the filter state of eq. (9), the
/// ESO estimate of eq. (18) and the held command [V]; settable for bumpless transfer.
#[pyclass(module = "madrc._madrc", name = "Controller")]
pub struct Controller {
    inner: Inner,
    ts: f64,
    spec: ControllerSpec,
}

fn back32(x: f32) -> f64 {
    f64::from(x)
}

impl Controller {
    fn build(spec: ControllerSpec, ts: f64, precision: Precision) -> PyResult<Self> {
        if !(ts.is_finite() && ts > 0.0) {
            return Err(scenario_error(format!(
                "field `ts` = {ts}: a finite number > 0 [s]"
            )));
        }
        let inner = match precision {
            Precision::F64 => {
                let c = AnyMadrc::<f64>::build(&spec, ts).map_err(scenario_error)?;
                let s = c.new_state();
                Inner::F64(c, s)
            }
            Precision::F32 => {
                let c = AnyMadrc::<f32>::build(&spec, ts).map_err(scenario_error)?;
                let s = c.new_state();
                Inner::F32(c, s)
            }
        };
        Ok(Controller { inner, ts, spec })
    }

    #[inline]
    fn step_report(&mut self, y: f64, y_ref: f64) -> madrc::control::controller::StepReport<f64> {
        match &mut self.inner {
            Inner::F64(c, s) => c.step(s, y, y_ref),
            Inner::F32(c, s) => {
                let o = c.step(s, y as f32, y_ref as f32);
                madrc::control::controller::StepReport {
                    u: back32(o.u),
                    u_dot: back32(o.u_dot),
                    u_dot_law: back32(o.u_dot_law),
                    e: back32(o.e),
                    z: back32(o.z),
                    z_hat: back32(o.z_hat),
                    omega_hat: back32(o.omega_hat),
                    limited: o.limited,
                    measurement_ok: o.measurement_ok,
                }
            }
        }
    }

    fn state_len(&self) -> usize {
        2 * self.spec.order + 2
    }
}

/// Names of the per-sample outputs of `step_full` and `run(full=True)`, with units.
const OUTPUTS: [(&str, &str); 7] = [
    ("u", "V"),
    ("u_dot", "V/s"),
    ("u_dot_law", "V/s"),
    ("e", "m"),
    ("z", "V"),
    ("z_hat", "V"),
    ("omega_hat", "V/s^n"),
];

fn report_values(o: &madrc::control::controller::StepReport<f64>) -> [f64; 7] {
    [o.u, o.u_dot, o.u_dot_law, o.e, o.z, o.z_hat, o.omega_hat]
}

#[pymethods]
impl Controller {
    #[new]
    #[pyo3(signature = (order, gamma, k0, b_sign = 1.0, w0 = None, observer_gains = None, *, ts,
        u_min = None, u_max = None, rate_max = None, discretization = "zoh", precision = "f64"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        order: i64,
        gamma: f64,
        k0: f64,
        b_sign: f64,
        w0: Option<f64>,
        observer_gains: Option<Vec<f64>>,
        ts: f64,
        u_min: Option<f64>,
        u_max: Option<f64>,
        rate_max: Option<f64>,
        discretization: &str,
        precision: &str,
    ) -> PyResult<Self> {
        guard(|| {
            if !(1..=madrc::model::plant::MAX_ORDER as i64).contains(&order) {
                return Err(scenario_error(format!(
                    "field `order` = {order}: allowed 1 ..= {}",
                    madrc::model::plant::MAX_ORDER
                )));
            }
            let discretization = match discretization {
                "zoh" => DiscretizationName::Zoh,
                "euler" => DiscretizationName::Euler,
                other => {
                    return Err(scenario_error(format!(
                        "field `discretization` = \"{other}\": allowed \"zoh\" or \"euler\""
                    )))
                }
            };
            let precision = match precision {
                "f64" => Precision::F64,
                "f32" => Precision::F32,
                other => {
                    return Err(scenario_error(format!(
                        "field `precision` = \"{other}\": allowed \"f64\" or \"f32\""
                    )))
                }
            };
            let section = ControllerSection {
                gamma: Some(gamma),
                k0: Some(k0),
                b_sign: Some(b_sign),
                w0,
                observer_gains,
                discretization,
                u_max,
                u_min,
                rate_max,
                ..Default::default()
            };
            let spec = section.spec(order as usize).map_err(scenario_error)?;
            Self::build(spec, ts, precision)
        })
    }

    /// The controller of a scenario's `[controller]` section, at its Ts and precision.
    #[staticmethod]
    fn from_scenario(scenario: &Bound<'_, PyAny>) -> PyResult<Self> {
        let scenario = raw_of(scenario)?;
        guard(|| {
            let m = scenario.model.clone();
            let spec = m
                .madrc("madrc.Controller (the modified ADRC)")
                .map_err(scenario_error)?
                .clone();
            Self::build(spec, m.settings.ts, m.precision)
        })
    }

    /// One sample: measured y [m] and reference y* [m] at t_k in, the command u(k) [V] out.
    fn step(&mut self, y: f64, y_ref: f64) -> f64 {
        self.step_report(y, y_ref).u
    }

    /// One sample with every output: a dict of u [V], u_dot [V/s], u_dot_law [V/s] (law 21
    /// before limits), e [m], z [V], z_hat [V], omega_hat [V/s^n], limited, measurement_ok.
    fn step_full<'py>(
        &mut self,
        py: Python<'py>,
        y: f64,
        y_ref: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let o = self.step_report(y, y_ref);
        let d = PyDict::new(py);
        for ((name, _), v) in OUTPUTS.iter().zip(report_values(&o)) {
            d.set_item(*name, v)?;
        }
        d.set_item("limited", o.limited)?;
        d.set_item("measurement_ok", o.measurement_ok)?;
        Ok(d)
    }

    /// Steps through whole arrays y [m] and y_ref [m] (one entry per sample, equal lengths),
    /// from the current state: the commands u [V], or with `full=True` a dict of arrays (the
    /// outputs of `step_full`).
    #[pyo3(signature = (y, y_ref, full = false))]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        y: PyReadonlyArray1<'py, f64>,
        y_ref: PyReadonlyArray1<'py, f64>,
        full: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (ys, rs) = (y.as_array(), y_ref.as_array());
        if ys.len() != rs.len() {
            return Err(PyValueError::new_err(format!(
                "y has {} samples and y_ref {}: they must be equal",
                ys.len(),
                rs.len()
            )));
        }
        if !full {
            let mut u = Vec::with_capacity(ys.len());
            for (&yk, &rk) in ys.iter().zip(rs.iter()) {
                u.push(self.step_report(yk, rk).u);
            }
            return Ok(PyArray1::from_vec(py, u).into_any());
        }
        let mut cols: [Vec<f64>; 7] = std::array::from_fn(|_| Vec::with_capacity(ys.len()));
        let mut limited = Vec::with_capacity(ys.len());
        for (&yk, &rk) in ys.iter().zip(rs.iter()) {
            let o = self.step_report(yk, rk);
            for (c, v) in cols.iter_mut().zip(report_values(&o)) {
                c.push(v);
            }
            limited.push(o.limited);
        }
        let d = PyDict::new(py);
        for ((name, _), c) in OUTPUTS.iter().zip(cols) {
            d.set_item(*name, PyArray1::from_vec(py, c))?;
        }
        d.set_item("limited", PyArray1::from_vec(py, limited))?;
        Ok(d.into_any())
    }

    /// Back to the zero state (the paper's initial condition).
    fn reset(&mut self) {
        match &mut self.inner {
            Inner::F64(c, s) => *s = c.new_state(),
            Inner::F32(c, s) => *s = c.new_state(),
        }
    }

    /// The state [sigma_u (n), zeta_hat (n + 1), u (1)] as a numpy array (a copy).
    #[getter]
    fn get_state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let v = match &self.inner {
            Inner::F64(c, s) => c.state_vector(s),
            Inner::F32(c, s) => c.state_vector(s),
        };
        PyArray1::from_vec(py, v)
    }

    /// Sets the state from an array of 2 n + 2 values in `state`'s layout.
    #[setter]
    fn set_state(&mut self, v: Vec<f64>) -> PyResult<()> {
        if v.len() != self.state_len() {
            return Err(PyValueError::new_err(format!(
                "state has {} values: order {} needs 2 n + 2 = {} ([sigma_u (n), zeta_hat (n + 1), u])",
                v.len(),
                self.spec.order,
                self.state_len()
            )));
        }
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "state[{i}] = {}: a finite number",
                v[i]
            )));
        }
        match &mut self.inner {
            Inner::F64(c, s) => c.set_state_vector(s, &v),
            Inner::F32(c, s) => c.set_state_vector(s, &v),
        }
        Ok(())
    }

    /// The linear controller at sample time (below its limits) as discrete state-space
    /// matrices `(A, B, C, D)`: `x(k+1) = A x(k) + B [y(k), y*(k)]`, `u(k) = C x(k) + D [y(k),
    /// y*(k)]`, state in `state`'s layout, sample time `ts`. For python-control:
    /// `control.ss(A, B, C, D, ts)`.
    fn state_space<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyTuple>> {
        let (a, b, c, d) = match &self.inner {
            Inner::F64(ctl, _) => madrc::control::linear::identify_with_reference(ctl),
            Inner::F32(ctl, _) => madrc::control::linear::identify_with_reference(ctl),
        };
        let rows = |m: &nalgebra::DMatrix<f64>| -> Vec<Vec<f64>> {
            (0..m.nrows())
                .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
                .collect()
        };
        let dim = c.len();
        let arr = |v: Vec<Vec<f64>>| {
            PyArray2::from_vec2(py, &v).map_err(|e| PyValueError::new_err(e.to_string()))
        };
        let a = arr(rows(&a))?;
        let b = arr(rows(&b))?;
        let c = PyArray1::from_vec(py, c.iter().copied().collect()).reshape([1, dim])?;
        let d = PyArray1::from_vec(py, d.to_vec()).reshape([1, 2])?;
        pyo3::types::PyTuple::new(py, [a.into_any(), b.into_any(), c.into_any(), d.into_any()])
    }

    /// ESO gains in use [L1, .., L(n+1)] (eq. 18).
    #[getter]
    fn observer_gains<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let v = match &self.inner {
            Inner::F64(c, _) => c.observer_gains().to_vec(),
            Inner::F32(c, _) => c.observer_gains().to_vec(),
        };
        PyArray1::from_vec(py, v)
    }

    /// Filter coefficients alpha (eq. 10).
    #[getter]
    fn alpha<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let v = match &self.inner {
            Inner::F64(c, _) => c.alpha().to_vec(),
            Inner::F32(c, _) => c.alpha().to_vec(),
        };
        PyArray1::from_vec(py, v)
    }

    /// Sample time Ts [s].
    #[getter]
    fn ts(&self) -> f64 {
        self.ts
    }

    /// Plant order n.
    #[getter]
    fn order(&self) -> usize {
        self.spec.order
    }

    /// "f64" or "f32".
    #[getter]
    fn precision(&self) -> &'static str {
        match self.inner {
            Inner::F64(..) => "f64",
            Inner::F32(..) => "f32",
        }
    }

    fn __repr__(&self) -> String {
        format!(
            "madrc.Controller(order={}, gamma={}, k0={}, b_sign={}, ts={}, precision=\"{}\")",
            self.spec.order,
            self.spec.gamma,
            self.spec.k0,
            self.spec.b_sign,
            self.ts,
            self.precision()
        )
    }
}
