//! A recorded command played open loop: `madrc simulate --play plan.csv` runs the scenario's
//! plant (eq. (1), the valve-cylinder, a plant FMU) under a `madrc experiment` plan instead of
//! its controller, which is how a plan is tried on a model before the machine, and how a record
//! for `madrc identify` is made from a simulated plant.

use crate::control::controller::Controller;
use madrc_core::any::StepReport;

/// Commands `u[k]` [V], one per sample of `ts` [s], each held over its sample; after the last the
/// last is held.
///
/// ```
/// use madrc::control::controller::Controller;
/// use madrc::control::played::Played;
/// let p = Played::new(vec![1.0, -1.0], 1e-3).unwrap();
/// let mut s = p.new_state();
/// let r = [0.0];
/// assert_eq!(p.step(&mut s, 0.0, &r).u, 1.0);
/// assert_eq!(p.step(&mut s, 0.0, &r).u_dot, -2000.0); // [V/s]: -2 V over 1 ms
/// assert_eq!(p.step(&mut s, 0.0, &r).u, -1.0);
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Played {
    commands: Vec<f64>,
    ts: f64,
}

/// The sample index and the last command [V].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlayedState {
    k: usize,
    last: f64,
}

impl Played {
    /// `commands` [V] at `ts` [s]; refused when empty, not finite, or `ts` is not positive.
    pub fn new(commands: Vec<f64>, ts: f64) -> Result<Played, String> {
        if commands.is_empty() {
            return Err("no commands: allowed at least one".into());
        }
        if let Some(k) = commands.iter().position(|u| !u.is_finite()) {
            return Err(format!(
                "command {k} is {}: allowed a finite number",
                commands[k]
            ));
        }
        if !(ts.is_finite() && ts > 0.0) {
            return Err(format!("ts = {ts}: allowed a finite number > 0"));
        }
        Ok(Played { commands, ts })
    }

    /// Samples played.
    pub fn len(&self) -> usize {
        self.commands.len()
    }

    /// Always false (a plan holds at least one command).
    pub fn is_empty(&self) -> bool {
        self.commands.is_empty()
    }
}

impl Controller for Played {
    type State = PlayedState;
    fn new_state(&self) -> PlayedState {
        PlayedState::default()
    }
    fn step(&self, s: &mut PlayedState, y: f64, r: &[f64]) -> StepReport<f64> {
        let u = self.commands[s.k.min(self.commands.len() - 1)];
        let u_dot = (u - s.last) / self.ts;
        s.k += 1;
        s.last = u;
        StepReport {
            u,
            u_dot,
            u_dot_law: u_dot,
            e: y - r.first().copied().unwrap_or(0.0),
            z: 0.0,
            z_hat: 0.0,
            omega_hat: 0.0,
            limited: false,
            measurement_ok: y.is_finite(),
        }
    }
    fn state_vector(&self, s: &PlayedState) -> Vec<f64> {
        vec![s.k as f64, s.last]
    }
    fn set_state_vector(&self, s: &mut PlayedState, v: &[f64]) {
        s.k = v.first().map_or(0, |k| *k as usize);
        s.last = v.get(1).copied().unwrap_or(0.0);
    }
}
