//! Sampled-data simulation: the controller runs every Ts, its command is held (zero-order hold),
//! and the plant is integrated between samples.

use crate::control::controller::{Controller, LaneController, StepReport};
use crate::model::plant::{Plant, MAX_ORDER};
use crate::model::reference::Reference;
use crate::solve::integrate::{IntegrationError, Integrator, Method, Stats};
use crate::solve::metrics::{Metrics, MetricsAccumulator, MetricsLanes};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;

/// Measurement imperfections of y.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Measurement {
    /// Standard deviation of white Gaussian noise added to y [m] (0 = none).
    pub noise_std: f64,
    /// Quantisation step of the sensor [m] (0 = none): `y_meas = q round(y / q)`.
    pub quantization: f64,
    /// Seed of the noise generator (ChaCha8).
    pub seed: u64,
}

/// Simulation settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// Controller sample time Ts [s].
    pub ts: f64,
    /// Length of the run [s]; `round(duration / ts)` samples are taken.
    pub duration: f64,
    /// Plant integration between samples.
    pub method: Method,
    /// The run stops as diverged when |y| exceeds this [m].
    pub divergence_bound: f64,
    /// Sensor model.
    pub measurement: Measurement,
    /// Faults injected into the loop.
    pub faults: Faults,
}

/// Noise and quantisation of y: one seeded generator per run.
struct Sensor {
    rng: ChaCha8Rng,
    noise: Option<Normal<f64>>,
    quantization: f64,
}

impl Sensor {
    fn new(seed: u64, noise_std: f64, quantization: f64) -> Self {
        Sensor {
            rng: ChaCha8Rng::seed_from_u64(seed),
            noise: (noise_std > 0.0)
                .then(|| Normal::new(0.0, noise_std).ok())
                .flatten(),
            quantization,
        }
    }

    #[inline]
    fn measure(&mut self, y: f64) -> f64 {
        let mut m = y;
        if let Some(d) = &self.noise {
            m += d.sample(&mut self.rng);
        }
        if self.quantization > 0.0 {
            m = self.quantization * (m / self.quantization).round();
        }
        m
    }
}

impl Sample {
    /// The ten recorded quantities in the order of `trajectory.csv`
    /// (`output::TRAJECTORY_COLUMNS`): t, y, y*, e, u, u_dot, z, z_hat, Omega_hat, y_meas.
    pub fn columns(&self) -> [f64; 10] {
        [
            self.t,
            self.y,
            self.y_ref,
            self.e,
            self.u,
            self.u_dot,
            self.z,
            self.z_hat,
            self.omega_hat,
            self.y_meas,
        ]
    }

    fn new(
        t: f64,
        y: f64,
        y_meas: f64,
        y_ref: f64,
        r: &StepReport<f64>,
        state: [f64; MAX_ORDER],
    ) -> Self {
        Sample {
            t,
            y,
            y_meas,
            y_ref,
            e: y - y_ref,
            u: r.u,
            u_dot: r.u_dot,
            z: r.z,
            z_hat: r.z_hat,
            omega_hat: r.omega_hat,
            state,
        }
    }
}

/// Longest measurement delay [samples].
pub const MAX_DELAY: usize = 1000;

/// Faults of the sensor and the valve (plant parameter jumps are a [`crate::model::plant::SwitchedPlant`]).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Faults {
    /// The controller sees y from this many samples earlier (0 ..= MAX_DELAY).
    pub delay_samples: usize,
    /// Each sample is lost with this probability (seeded); the last received value is held.
    pub drop_probability: f64,
    /// Every sample in `[start, end)` [s] is lost (the last received value is held).
    pub drop_interval: Option<(f64, f64)>,
    /// Constant sensor bias [m] added from `sensor_bias_time` [s] on.
    pub sensor_bias: f64,
    /// Start of the bias [s].
    pub sensor_bias_time: f64,
    /// In `[start, end)` [s] the valve holds the command it had at `start`.
    pub valve_stuck: Option<(f64, f64)>,
    /// In `[start, end)` [s] the valve is driven at `value` [V] whatever the command.
    pub valve_forced: Option<(f64, f64, f64)>,
}

impl Faults {
    /// True when no fault is configured.
    pub fn is_none(&self) -> bool {
        *self == Faults::default()
    }
}

/// The divergence test after each sample interval: a non-finite state, or |y| beyond the bound.
#[inline(always)]
pub fn check_state<P: Plant + ?Sized>(
    plant: &P,
    x: &[f64],
    t1: f64,
    bound: f64,
) -> Option<SimError> {
    // The usual case first, without a branch per component: v * 0 is 0 for every finite v and
    // NaN otherwise.
    if x.iter().fold(0.0, |a, v| a + v * 0.0) == 0.0 && plant.output(x).abs() <= bound {
        return None;
    }
    diverged_state(plant, x, t1, bound)
}

/// [`check_state`]'s error, when its usual case fails.
#[cold]
#[inline(never)]
fn diverged_state<P: Plant + ?Sized>(
    plant: &P,
    x: &[f64],
    t1: f64,
    bound: f64,
) -> Option<SimError> {
    let reason = if let Some(i) = x.iter().position(|v| !v.is_finite()) {
        format!("plant state x[{i}] is not finite")
    } else {
        let y = plant.output(x);
        if y.abs() <= bound {
            return None;
        }
        format!(
            "|y| = {:.6e} m exceeds divergence_bound = {bound:.6e} m",
            y.abs()
        )
    };
    Some(SimError::Diverged {
        time: t1,
        reason,
        state: x.to_vec(),
    })
}

fn within(i: Option<(f64, f64)>, t: f64) -> bool {
    i.is_some_and(|(a, b)| t >= a && t < b)
}

impl Settings {
    /// Number of controller samples.
    pub fn steps(&self) -> u64 {
        (self.duration / self.ts).round() as u64
    }
}

/// One controller sample, SI units.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Sample {
    /// Time [s].
    pub t: f64,
    /// Plant output y [m].
    pub y: f64,
    /// Measured output fed to the controller [m].
    pub y_meas: f64,
    /// Reference y* [m].
    pub y_ref: f64,
    /// Tracking error e = y - y* [m].
    pub e: f64,
    /// Valve command held until the next sample [V].
    pub u: f64,
    /// Applied command rate [V/s].
    pub u_dot: f64,
    /// New output z (eq. 7) [V].
    pub z: f64,
    /// ESO estimate of z [V].
    pub z_hat: f64,
    /// Estimated total disturbance Omega_hat (eq. 14) [V/s^n].
    pub omega_hat: f64,
    /// Plant state at t, `[y, y', .., y^(n-1)]` (unused entries zero); for the valve-cylinder
    /// under its stiff stepper `[y, y', y'', p1, p2, x_v, v_v]` [m, m/s, m/s^2, Pa, Pa, m, m/s].
    pub state: [f64; MAX_ORDER],
}

/// Why a run stopped early.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The plant state or the command left the allowed region.
    #[error("simulation diverged at t = {} s: {reason}; plant state {}", crate::base::text::sig(*.time, 10), crate::base::text::list(.state, 6))]
    Diverged {
        /// Time of detection [s].
        time: f64,
        /// What was seen.
        reason: String,
        /// Plant state at that time.
        state: Vec<f64>,
    },
    /// The controller cannot be built in the requested arithmetic.
    #[error("the controller cannot be built: {0}")]
    Design(String),
    /// The plant cannot be run (an FMU that does not load or initialise).
    #[error("the plant cannot be run: {0}")]
    Plant(String),
    /// A plant that steps itself (an FMU) failed a step: its status and log.
    #[error("the plant failed at t = {} s: {reason}", crate::base::text::sig(*.time, 10))]
    PlantFailed {
        /// Time of the step's start [s].
        time: f64,
        /// What the plant said.
        reason: String,
    },
    /// The run was stopped from outside (its caller set the stop flag of
    /// [`crate::scenario::Model::run_stoppable`]: a client that left, a wall-clock limit).
    #[error("the run was stopped at t = {} s by its caller", crate::base::text::sig(*.time, 10))]
    Stopped {
        /// Time of the sample at which the stop was seen [s].
        time: f64,
    },
    /// The adaptive integrator could not proceed.
    #[error("integration failed at t = {} s: step size below 1e-14 s; plant state {}", crate::base::text::sig(*.time, 10), crate::base::text::list(.state, 6))]
    StepSizeTooSmall {
        /// Time [s].
        time: f64,
        /// Plant state.
        state: Vec<f64>,
    },
}

/// What a finished run reports.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Outcome {
    /// Tracking metrics.
    pub metrics: Metrics,
    /// Integrator work.
    pub integrator: Stats,
}

/// A plant the loop advances one sample interval at a time with the command held: an ODE plant
/// under an [`Integrator`] ([`Integrated`]), or a plant that steps itself (an imported FMU).
pub trait Stepper {
    /// Number of meaningful entries of [`Stepper::state`].
    fn dim(&self) -> usize;
    /// Output y [m] now.
    fn output(&self) -> f64;
    /// The state now, `[y, y', ..]` where known (unused entries zero).
    fn state(&self) -> [f64; MAX_ORDER];
    /// Advances from `t0` to `t1` [s] with the command `u` [V] held.
    fn advance(&mut self, t0: f64, t1: f64, u: f64) -> Result<(), SimError>;
    /// The divergence test after an interval ending at `t1` [s].
    fn check(&self, t1: f64, bound: f64) -> Option<SimError>;
    /// Integrator work so far.
    fn stats(&self) -> Stats;
    /// Takes the sample's tracking error e = y - r [m], which the relative part of an
    /// integrator's tolerance scales with ([`Integrator::observe`]). Ignored by default.
    fn observe(&mut self, e: f64) {
        let _ = e;
    }
}

/// An ODE plant under an integrator: the [`Stepper`] of [`simulate`].
pub struct Integrated<'a, P: Plant + ?Sized> {
    plant: &'a P,
    form: crate::solve::integrate::PlantForm,
    integrator: Integrator,
    n: usize,
    x: [f64; MAX_ORDER],
}

impl<'a, P: Plant + ?Sized> Integrated<'a, P> {
    /// `plant` from state `x0` under `method`.
    pub fn new(plant: &'a P, method: crate::solve::integrate::Method, x0: &[f64]) -> Self {
        let n = plant.dim();
        let mut x = [0.0; MAX_ORDER];
        x[..n].copy_from_slice(&x0[..n]);
        Integrated {
            plant,
            form: crate::solve::integrate::PlantForm::of(plant),
            integrator: Integrator::new(method),
            n,
            x,
        }
    }
}

impl<P: Plant + ?Sized> Stepper for Integrated<'_, P> {
    fn dim(&self) -> usize {
        self.n
    }
    #[inline]
    fn output(&self) -> f64 {
        self.plant.output(&self.x[..self.n])
    }
    #[inline]
    fn state(&self) -> [f64; MAX_ORDER] {
        self.x
    }
    #[inline(always)]
    fn advance(&mut self, t0: f64, t1: f64, u: f64) -> Result<(), SimError> {
        let n = self.n;
        self.integrator
            .advance_as(self.plant, &self.form, t0, t1, &mut self.x[..n], u)
            .map_err(
                |IntegrationError::StepSizeTooSmall { time }| SimError::StepSizeTooSmall {
                    time,
                    state: self.x[..n].to_vec(),
                },
            )
    }
    #[inline(always)]
    fn check(&self, t1: f64, bound: f64) -> Option<SimError> {
        check_state(self.plant, &self.x[..self.n], t1, bound)
    }
    fn stats(&self) -> Stats {
        self.integrator.stats
    }
    #[inline(always)]
    fn observe(&mut self, e: f64) {
        self.integrator.observe(e);
    }
}

/// A [`Stepper`] that ends the run with [`SimError::Stopped`] at the first interval after `stop`
/// is set (one relaxed load an interval; the plant's results are otherwise those of `inner`).
pub struct Stoppable<'a, S: Stepper + ?Sized> {
    /// The plant stepped.
    pub inner: &'a mut S,
    /// Set by another thread to stop the run.
    pub stop: &'a std::sync::atomic::AtomicBool,
}

impl<S: Stepper + ?Sized> Stepper for Stoppable<'_, S> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn output(&self) -> f64 {
        self.inner.output()
    }
    fn state(&self) -> [f64; MAX_ORDER] {
        self.inner.state()
    }
    fn advance(&mut self, t0: f64, t1: f64, u: f64) -> Result<(), SimError> {
        if self.stop.load(std::sync::atomic::Ordering::Relaxed) {
            return Err(SimError::Stopped { time: t0 });
        }
        self.inner.advance(t0, t1, u)
    }
    fn check(&self, t1: f64, bound: f64) -> Option<SimError> {
        self.inner.check(t1, bound)
    }
    fn stats(&self) -> Stats {
        self.inner.stats()
    }
    fn observe(&mut self, e: f64) {
        self.inner.observe(e);
    }
}

/// Runs the closed loop from plant state `x0` and a zero controller state, calling `sink` with
/// every sample. Allocation-free inside the loop (the sink decides what to keep).
pub fn simulate<C: Controller, P: Plant + ?Sized>(
    plant: &P,
    controller: &C,
    reference: &Reference,
    settings: &Settings,
    x0: &[f64],
    sink: impl FnMut(&Sample),
) -> Result<Outcome, SimError> {
    let mut stepper = Integrated::new(plant, settings.method, x0);
    simulate_stepped(&mut stepper, controller, reference, settings, sink)
}

/// [`simulate`] with any [`Stepper`]: at each sample the measurement, faults, the controller,
/// the metrics, then the plant advanced over the interval with the command held.
pub fn simulate_stepped<C: Controller, S: Stepper + ?Sized>(
    plant: &mut S,
    controller: &C,
    reference: &Reference,
    settings: &Settings,
    mut sink: impl FnMut(&Sample),
) -> Result<Outcome, SimError> {
    let mut state = controller.new_state();
    let mut acc = MetricsAccumulator::new(settings.ts, settings.duration, 0.0);
    let meas = settings.measurement;
    let mut sensor = Sensor::new(meas.seed, meas.noise_std, meas.quantization);
    let ts = settings.ts;
    let order = controller.reference_order().min(MAX_ORDER);
    let mut rbuf = [0.0; MAX_ORDER + 1];
    let mut sampler = crate::model::reference::Sampler::new(reference, ts);
    let diverged = |time: f64, reason: String, x: &[f64]| SimError::Diverged {
        time,
        reason,
        state: x.to_vec(),
    };

    let f = settings.faults;
    let faulty = !f.is_none();
    let mut drop_rng = ChaCha8Rng::seed_from_u64(meas.seed);
    drop_rng.set_stream(1);
    let mut delay = [0.0; MAX_DELAY + 1];
    let d = f.delay_samples.min(MAX_DELAY);
    let mut held = plant.output();
    let mut stuck_u: Option<f64> = None;
    for k in 0..settings.steps() {
        let t = k as f64 * ts;
        let y = plant.output();
        let mut y_meas = sensor.measure(y);
        if faulty {
            if t >= f.sensor_bias_time {
                y_meas += f.sensor_bias;
            }
            if d > 0 {
                // Ring buffer of the last d + 1 measurements; until d samples exist, the first.
                let kk = k as usize;
                delay[kk % (d + 1)] = y_meas;
                y_meas = delay[kk.saturating_sub(d) % (d + 1)];
            }
            let lost = within(f.drop_interval, t)
                || (f.drop_probability > 0.0 && drop_rng.gen::<f64>() < f.drop_probability);
            if lost {
                y_meas = held;
            }
            held = y_meas;
        }
        sampler.derivatives(k, t, &mut rbuf[..=order]);
        let y_ref = rbuf[0];
        let r = controller.step(&mut state, y_meas, &rbuf[..=order]);
        let u = r.u;
        if !u.is_finite() {
            let x = plant.state();
            return Err(diverged(
                t,
                format!("controller output u = {u}"),
                &x[..plant.dim()],
            ));
        }
        acc.push(t, y - y_ref, u);
        plant.observe(y - y_ref);
        sink(&Sample::new(t, y, y_meas, y_ref, &r, plant.state()));
        let t1 = (k + 1) as f64 * ts;
        let mut u_valve = u;
        if faulty {
            if within(f.valve_stuck, t) {
                u_valve = *stuck_u.get_or_insert(u);
            } else {
                stuck_u = None;
            }
            if let Some((a, b, v)) = f.valve_forced {
                if t >= a && t < b {
                    u_valve = v;
                }
            }
        }
        plant.advance(t, t1, u_valve)?;
        if let Some(e) = plant.check(t1, settings.divergence_bound) {
            return Err(e);
        }
    }
    Ok(Outcome {
        metrics: acc.finish(),
        integrator: plant.stats(),
    })
}

/// Runs `L` plants under copies of one controller design in lock-step (RK4 or the exponential
/// integrator, fixed or to a tolerance), each with its own initial state and measurement seed,
/// calling `sink(lane, sample)`.
/// Results are bit-identical to `L` separate calls of [`simulate`] with the same arguments: the
/// lanes share no arithmetic, and at a tolerance each lane chooses its substeps as its scalar run
/// does (lanes that agree share one call).
///
/// The controllers run in lock-step as well ([`LaneController::step_lanes`], the lanes' states
/// held by component), and the whole loop is compiled also for AVX and chosen at run time (the
/// `multiversion` crate; no FMA in either version, so both give the same bits).
///
/// A lane that diverges stops being reported (its error is returned in its slot) and is frozen.
#[allow(clippy::too_many_arguments)]
#[multiversion::multiversion(targets("x86_64+avx+avx2"))]
pub fn simulate_lanes<
    C: LaneController,
    P: Plant,
    F: FnMut(usize, &Sample),
    const N: usize,
    const L: usize,
>(
    plants: [&P; L],
    controller: &C,
    reference: &Reference,
    settings: &Settings,
    x0: [[f64; N]; L],
    seeds: [u64; L],
    noise_std: [f64; L],
    mut sink: F,
) -> [Result<Outcome, SimError>; L] {
    // Fixed substeps, or per-lane substeps chosen to a tolerance exactly as the scalar integrator
    // chooses them (lanes with equal substeps share a lock-step call).
    let integrator = if settings.faults.is_none() {
        crate::solve::integrate::Lanes::new::<P, N>(settings.method, plants)
    } else {
        None
    };
    let Some(mut integrator) = integrator else {
        return std::array::from_fn(|l| {
            let mut s = *settings;
            s.measurement.seed = seeds[l];
            s.measurement.noise_std = noise_std[l];
            simulate(plants[l], controller, reference, &s, &x0[l], |x| sink(l, x))
        });
    };
    let mut x = x0;
    let mut lanes = controller.new_lanes::<L>();
    let mut acc = MetricsLanes::<L>::new(settings.ts, settings.duration, 0.0);
    let quantization = settings.measurement.quantization;
    let mut sensors: [_; L] =
        std::array::from_fn(|l| Sensor::new(seeds[l], noise_std[l], quantization));
    let mut done: [Option<SimError>; L] = std::array::from_fn(|_| None);
    let ts = settings.ts;
    let steps = settings.steps();
    let order = controller.reference_order().min(MAX_ORDER);
    let mut rbuf = [0.0; MAX_ORDER + 1];
    let mut sampler = crate::model::reference::Sampler::new(reference, ts);
    for k in 0..steps {
        let t = k as f64 * ts;
        sampler.derivatives(k, t, &mut rbuf[..=order]);
        let y_ref = rbuf[0];
        // Every lane's controller in one lock-step call; a stopped lane's results are unused
        // (its plant state is held at zero, so its numbers stay finite or stay its own).
        let y: [f64; L] = std::array::from_fn(|l| plants[l].output(&x[l]));
        let y_meas: [f64; L] = std::array::from_fn(|l| {
            if done[l].is_some() {
                y[l]
            } else {
                sensors[l].measure(y[l])
            }
        });
        let reports = controller.step_lanes(&mut lanes, &y_meas, &rbuf[..=order]);
        let mut v = [0.0; L];
        for l in 0..L {
            if done[l].is_some() {
                continue;
            }
            let (y, y_meas) = (y[l], y_meas[l]);
            let r = reports.lane(l);
            let u = r.u;
            if !u.is_finite() {
                done[l] = Some(SimError::Diverged {
                    time: t,
                    reason: format!("controller output u = {u}"),
                    state: x[l].to_vec(),
                });
                continue;
            }
            let mut state = [0.0; MAX_ORDER];
            state[..N].copy_from_slice(&x[l]);
            sink(l, &Sample::new(t, y, y_meas, y_ref, &r, state));
            v[l] = plants[l].actuator(u);
        }
        // Every lane's metrics in one call; a stopped lane's are never read.
        let e: [f64; L] = std::array::from_fn(|l| y[l] - y_ref);
        acc.push(t, &e, &reports.u);
        integrator.observe(&e);
        let t1 = (k + 1) as f64 * ts;
        integrator.advance(plants, k, t, t1, &mut x, v);
        for l in 0..L {
            if done[l].is_some() {
                x[l] = [0.0; N];
                continue;
            }
            if let Some(e) = check_state(plants[l], &x[l], t1, settings.divergence_bound) {
                done[l] = Some(e);
                x[l] = [0.0; N];
            }
        }
    }
    std::array::from_fn(|l| match done[l].take() {
        Some(e) => Err(e),
        None => Ok(Outcome {
            metrics: acc.finish(l),
            integrator: integrator.stats(l),
        }),
    })
}
