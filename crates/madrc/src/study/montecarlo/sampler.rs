//! Run i of a Monte Carlo: its draw from ChaCha8 on stream i, its plant, its simulation, and the
//! fold of its result into the envelope.

use super::statistics::{Envelope, EnvelopeTrace, ENVELOPE_POINTS};
use super::{Draw, Run, Status, LANES};
use crate::control::controller::AnyMadrc;
use crate::model::plant::{DeadZone, NthOrderPlant};
use crate::model::signal::Signal;
use crate::model::uncertainty::Interval;
use crate::scenario::{Model, Scenario, UncertaintySection};
use crate::solve::sim::{self, SimError};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The sampler: the scenario's nominal model and its uncertainty.
#[derive(Clone, Debug)]
pub struct Sampler {
    model: Model,
    u: UncertaintySection,
    seed: u64,
}

impl Sampler {
    /// For a built scenario; absent `[uncertainty]` means every run is the nominal plant.
    pub fn new(scenario: &Scenario, model: &Model, seed: u64) -> Self {
        Sampler {
            model: model.clone(),
            u: scenario.uncertainty.clone().unwrap_or_default(),
            seed,
        }
    }

    /// The draw of run `i` (a pure function of the seed and i).
    pub fn draw(&self, i: usize) -> Draw {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(i as u64);
        let p = &self.model.plant;
        // Each quantity draws only when it is uncertain, in a fixed order.
        let eha = match (&self.u.eha, &self.model.physical) {
            (Some(e), Some(nominal)) => Some(e.apply(nominal, |_, iv| iv.sample(&mut rng))),
            _ => None,
        };
        let mut pick = |iv: Option<&Interval>, nominal: f64| match iv {
            Some(iv) => iv.sample(&mut rng),
            None => nominal,
        };
        let (a, b) = match &eha {
            Some(e) => (e.coefficients().to_vec(), e.gain_at_rest()),
            None => (
                p.a()
                    .iter()
                    .enumerate()
                    .map(|(k, &x)| pick(self.u.a.as_ref().map(|v| &v[k]), x))
                    .collect(),
                pick(self.u.b.as_ref(), p.b_nominal().abs()) * p.b_nominal().signum(),
            ),
        };
        let dead_zone = p.dead_zone().map(|dz| {
            // One draw for both slopes, or one per side, or the nominal ones.
            let both = self
                .u
                .dead_zone_slope
                .as_ref()
                .map(|iv| pick(Some(iv), 0.0));
            let left = pick(self.u.dead_zone_left.as_ref(), dz.left);
            let right = pick(self.u.dead_zone_right.as_ref(), dz.right).max(left);
            DeadZone {
                left,
                right,
                slope_left: pick(
                    self.u.dead_zone_slope_left.as_ref(),
                    both.unwrap_or(dz.slope_left),
                ),
                slope_right: pick(
                    self.u.dead_zone_slope_right.as_ref(),
                    both.unwrap_or(dz.slope_right),
                ),
            }
        });
        let disturbance_scale = pick(self.u.disturbance_scale.as_ref(), 1.0);
        let noise_std = pick(
            self.u.noise_std.as_ref(),
            self.model.settings.measurement.noise_std,
        );
        let mut x0 = self.model.x0.clone();
        x0[0] = pick(self.u.initial_position.as_ref(), x0[0]);
        if let Some(ivs) = &self.u.initial_state {
            for (x, iv) in x0.iter_mut().zip(ivs) {
                *x = pick(Some(iv), *x);
            }
        }
        // Drawn last, in name order: the draws of the other quantities do not change.
        let fmu = self
            .u
            .fmu
            .iter()
            .map(|(name, iv)| (name.clone(), iv.sample(&mut rng)))
            .collect();
        let valve_cylinder = self
            .u
            .valve_cylinder
            .iter()
            .map(|(name, iv)| (name.clone(), iv.sample(&mut rng)))
            .collect();
        Draw {
            valve_cylinder,
            eha,
            a,
            b,
            dead_zone,
            disturbance_scale,
            noise_std,
            x0,
            fmu,
        }
    }

    /// Simulates run `i` on the scenario's plant FMU with the run's `[uncertainty.fmu]` draws
    /// as start values (runs of one FMU take turns).
    pub fn run_fmu<C: crate::control::controller::Controller>(
        &self,
        i: usize,
        fmu: &crate::solve::fmu_plant::FmuPlantSpec,
        ctrl: &C,
        env: &mut Envelope,
        stride: usize,
    ) -> Run {
        self.run_stepped(i, env, stride, |draw, settings, sink| {
            fmu.with_starts(&draw.fmu)
                .with_instance(|inst| {
                    sim::simulate_stepped(inst, ctrl, &self.model.reference, settings, sink)
                })
                .unwrap_or_else(|e| Err(SimError::Plant(e.to_string())))
        })
    }

    /// Run `i` on a plant that `simulate` steps itself, given the run's draw, its settings (the
    /// run's noise seed and level) and the sink that records e(t) for the envelope.
    fn run_stepped(
        &self,
        i: usize,
        env: &mut Envelope,
        stride: usize,
        simulate: impl FnOnce(
            &Draw,
            &crate::solve::sim::Settings,
            &mut dyn FnMut(&crate::solve::sim::Sample),
        ) -> Result<crate::solve::sim::Outcome, SimError>,
    ) -> Run {
        let draw = self.draw(i);
        let mut settings = self.model.settings;
        settings.measurement.seed = self.noise_seed(i);
        settings.measurement.noise_std = draw.noise_std;
        let mut trace = EnvelopeTrace::new(stride);
        let res = simulate(&draw, &settings, &mut |s| trace.push(s.e));
        finish(i, draw, res, &mut trace.es, env)
    }

    /// Simulates run `i` on its eq. (1) plant under any controller, alone (what
    /// [`Sampler::run_group`] does in lanes for the modified ADRC).
    pub fn run_plain<C: crate::control::controller::Controller>(
        &self,
        i: usize,
        ctrl: &C,
        env: &mut Envelope,
        stride: usize,
    ) -> Run {
        self.run_stepped(i, env, stride, |draw, settings, sink| {
            let plant = self.plant(draw);
            sim::simulate(
                &plant,
                ctrl,
                &self.model.reference,
                settings,
                &draw.x0,
                sink,
            )
        })
    }

    /// Simulates run `i` on the scenario's valve-cylinder with the run's
    /// `[uncertainty.valve_cylinder]` draws, initial position and noise.
    pub fn run_valve<C: crate::control::controller::Controller>(
        &self,
        i: usize,
        valve: &crate::scenario::ValveModel,
        ctrl: &C,
        env: &mut Envelope,
        stride: usize,
    ) -> Run {
        self.run_stepped(i, env, stride, |draw, settings, sink| {
            let mut params = valve.plant.params;
            for (name, v) in &draw.valve_cylinder {
                if let Some(f) = params.field_mut(name) {
                    *f = *v;
                }
            }
            let vm = crate::scenario::ValveModel::new(params, draw.x0[0], valve.tolerance);
            crate::solve::stiff::with_stepper(&vm.plant, vm.stiff, vm.x0, |st| {
                sim::simulate_stepped(st, ctrl, &self.model.reference, settings, sink)
            })
            .unwrap_or_else(Err)
        })
    }

    /// The plant of a draw: for a valve-flow EHA the valve gain is scaled so that b(0, v) = b.
    pub fn plant(&self, d: &Draw) -> NthOrderPlant {
        let base = &self.model.plant;
        let scaled: Vec<Signal> = base
            .disturbance()
            .iter()
            .map(|s| s.scaled(d.disturbance_scale))
            .collect();
        let plant = match &d.eha {
            Some(p) => base.with_physical(*p),
            None => base.with_a(&d.a).with_b(d.b),
        };
        plant
            .with_disturbance(scaled)
            .with_dead_zone_opt(d.dead_zone)
    }

    /// Simulates run `i` under `ctrl`, adding e(t) at the envelope instants to `env`.
    ///
    /// One run through the scalar simulator ([`sim::simulate`]), independent of the lane kernel.
    pub fn run<C: crate::control::controller::Controller>(
        &self,
        i: usize,
        ctrl: &C,
        env: &mut Envelope,
        stride: usize,
    ) -> Run {
        let draw = self.draw(i);
        let plant = self.plant(&draw);
        let mut settings = self.model.settings;
        settings.measurement.seed = self.noise_seed(i);
        settings.measurement.noise_std = draw.noise_std;
        let x0 = draw.x0.clone();
        let mut trace = EnvelopeTrace::new(stride);
        let res = sim::simulate(&plant, ctrl, &self.model.reference, &settings, &x0, |s| {
            trace.push(s.e)
        });
        finish(i, draw, res, &mut trace.es, env)
    }

    /// Measurement-noise seed of run `i`.
    fn noise_seed(&self, i: usize) -> u64 {
        self.model.settings.measurement.seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
    }

    /// Simulates runs `idx` (at most [`LANES`]) under `ctrl`; with RK4 they share one lock-step
    /// lane integration (bit-identical to running them one by one, and faster).
    pub fn run_group(
        &self,
        idx: &[usize],
        ctrl: &AnyMadrc<f64>,
        env: &mut Envelope,
        stride: usize,
    ) -> Vec<Run> {
        let draws: Vec<Draw> = idx.iter().map(|&i| self.draw(i)).collect();
        let plants: Vec<NthOrderPlant> = draws.iter().map(|d| self.plant(d)).collect();
        let n = plants[0].a().len();
        let seed_of = |i: usize| self.noise_seed(i);
        let mut traces: Vec<EnvelopeTrace> =
            idx.iter().map(|_| EnvelopeTrace::new(stride)).collect();
        let mut record = |lane: usize, s: &crate::solve::sim::Sample| traces[lane].push(s.e);
        let results: Vec<Result<crate::solve::sim::Outcome, SimError>> = {
            macro_rules! lanes {
                ($($n:literal)*) => {
                    match n {
                        $($n => {
                            let l = idx.len();
                            // Pad to LANES with copies of the last run; extra lanes are dropped.
                            let pick = |j: usize| j.min(l - 1);
                            let ps: [&NthOrderPlant; LANES] = std::array::from_fn(|j| &plants[pick(j)]);
                            let x0: [[f64; $n]; LANES] = std::array::from_fn(|j| {
                                let mut x = [0.0; $n];
                                x.copy_from_slice(&draws[pick(j)].x0[..$n]);
                                x
                            });
                            let seeds: [u64; LANES] = std::array::from_fn(|j| seed_of(idx[pick(j)]));
                            let noise: [f64; LANES] = std::array::from_fn(|j| draws[pick(j)].noise_std);
                            let out = sim::simulate_lanes::<AnyMadrc<f64>, NthOrderPlant, _, $n, LANES>(
                                ps, ctrl, &self.model.reference, &self.model.settings, x0, seeds, noise,
                                |lane, s| if lane < l { record(lane, s) },
                            );
                            out.into_iter().take(l).collect()
                        })*
                        _ => unreachable!("plant order is validated to 1 ..= 8"),
                    }
                };
            }
            lanes!(1 2 3 4 5 6 7 8)
        };
        idx.iter()
            .zip(draws)
            .zip(results)
            .zip(traces.iter_mut())
            .map(|(((&i, draw), res), tr)| finish(i, draw, res, &mut tr.es, env))
            .collect()
    }
}

/// Folds one finished simulation into its [`Run`] and the envelope. A diverged run enters the
/// envelope with +inf after it stopped: it counts as outside every band.
fn finish(
    index: usize,
    draw: Draw,
    res: Result<crate::solve::sim::Outcome, SimError>,
    es: &mut [f64; ENVELOPE_POINTS],
    env: &mut Envelope,
) -> Run {
    let (error_estimate, tolerance_met) = res.as_ref().map_or((0.0, None), |o| {
        (o.integrator.error_estimate, o.integrator.tolerance_met())
    });
    let (metrics, status) = match res {
        Ok(o) => (Some(o.metrics), Status::Ok),
        Err(SimError::Diverged { time, reason, .. }) => (None, Status::Diverged { time, reason }),
        Err(SimError::StepSizeTooSmall { time, .. }) => (
            None,
            Status::Diverged {
                time,
                reason: "integrator step size too small".into(),
            },
        ),
        Err(SimError::Design(reason) | SimError::Plant(reason)) => {
            (None, Status::Diverged { time: 0.0, reason })
        }
        Err(e @ (SimError::Stopped { time } | SimError::PlantFailed { time, .. })) => (
            None,
            Status::Diverged {
                time,
                reason: e.to_string(),
            },
        ),
    };
    let used = env.times.len();
    for e in es[..used].iter_mut() {
        if e.is_nan() {
            *e = f64::INFINITY;
        }
    }
    env.add(&es[..used]);
    Run {
        index,
        draw,
        metrics,
        error_estimate,
        tolerance_met,
        status,
    }
}
