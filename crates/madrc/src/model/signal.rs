//! Time signals for the disturbance g(t) = d(t) + h(t) of eq. (3): constants, sines and steps,
//! summed when several are given. Values in the units of y^(n) (m/s^3 for the EHA).

use serde::{Deserialize, Serialize};

/// One term of a disturbance; a list of terms is summed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Signal {
    /// `value` for all t.
    Constant {
        /// Level [units of y^(n)].
        value: f64,
    },
    /// `amplitude sin(frequency t + phase)`.
    Sine {
        /// Amplitude [units of y^(n)].
        amplitude: f64,
        /// Angular frequency [rad/s].
        frequency: f64,
        /// Phase [rad].
        #[serde(default)]
        phase: f64,
    },
    /// 0 before `time`, `value` from `time` on.
    Step {
        /// Switching instant [s].
        time: f64,
        /// Level after the step [units of y^(n)].
        value: f64,
    },
}

impl Signal {
    /// Value at time `t` [s].
    pub fn eval(&self, t: f64) -> f64 {
        match *self {
            Signal::Constant { value } => value,
            Signal::Sine {
                amplitude,
                frequency,
                phase,
            } => amplitude * (frequency * t + phase).sin(),
            Signal::Step { time, value } => {
                if t >= time {
                    value
                } else {
                    0.0
                }
            }
        }
    }

    /// Bounds `(sup |g|, sup |g'|)` of Assumption 1 (eq. 4); a step has an unbounded derivative,
    /// reported as infinity.
    pub fn bounds(&self) -> (f64, f64) {
        match *self {
            Signal::Constant { value } => (value.abs(), 0.0),
            Signal::Sine {
                amplitude,
                frequency,
                ..
            } => (amplitude.abs(), (amplitude * frequency).abs()),
            Signal::Step { value, .. } => {
                (value.abs(), if value == 0.0 { 0.0 } else { f64::INFINITY })
            }
        }
    }

    /// The term with its level (or amplitude) multiplied by `k`.
    pub fn scaled(&self, k: f64) -> Signal {
        match *self {
            Signal::Constant { value } => Signal::Constant { value: k * value },
            Signal::Sine {
                amplitude,
                frequency,
                phase,
            } => Signal::Sine {
                amplitude: k * amplitude,
                frequency,
                phase,
            },
            Signal::Step { time, value } => Signal::Step {
                time,
                value: k * value,
            },
        }
    }

    /// Every number in the term, with its field name, for validation.
    pub fn fields(&self) -> Vec<(&'static str, f64)> {
        match *self {
            Signal::Constant { value } => vec![("value", value)],
            Signal::Sine {
                amplitude,
                frequency,
                phase,
            } => vec![
                ("amplitude", amplitude),
                ("frequency", frequency),
                ("phase", phase),
            ],
            Signal::Step { time, value } => vec![("time", time), ("value", value)],
        }
    }
}

/// Sum of the terms at time `t`.
pub fn sum(terms: &[Signal], t: f64) -> f64 {
    terms.iter().map(|s| s.eval(t)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sum of a constant, a sine and a step evaluates term by term.
    #[test]
    fn terms_add_up() {
        let g = [
            Signal::Constant { value: 1.0 },
            Signal::Sine {
                amplitude: 2.0,
                frequency: 3.0,
                phase: 0.5,
            },
            Signal::Step {
                time: 1.0,
                value: -4.0,
            },
        ];
        let t = 1.25;
        let want = 1.0 + 2.0 * (3.0 * t + 0.5f64).sin() - 4.0;
        assert!((sum(&g, t) - want).abs() < 1e-15);
        assert!((sum(&g, 0.5) - (1.0 + 2.0 * (1.5f64 + 0.5).sin())).abs() < 1e-15);
    }
}
