//! `[controller]`: the family's design and the modified ADRC's spec, every field checked.

use super::validate::*;
use super::*;

impl ControllerSection {
    /// Validates the section for a plant of order `n` (the messages name `controller.FIELD`) and
    /// gives the run-time controller spec.
    pub fn spec(&self, n: usize) -> Result<ControllerSpec, FieldError> {
        self.spec_for(n, 1.0)
    }

    /// True when any of the modified ADRC's gains is given.
    pub fn has_madrc_gains(&self) -> bool {
        self.gamma.is_some()
            || self.k0.is_some()
            || self.b_sign.is_some()
            || self.w0.is_some()
            || self.observer_gains.is_some()
    }

    /// The family's gains as a [`Design`] (`None` for the modified ADRC), validated: each given
    /// gain of another family refused, each of this family's checked (`b_sign` [-] is the sign
    /// of the plant's b, which LADRC's b0 must share).
    pub fn design(&self, b_sign: f64) -> Result<Option<Design>, FieldError> {
        let c = self;
        let family = c.family;
        let named = |f: Family| -> Vec<(&'static str, Option<f64>)> {
            match f {
                Family::Madrc => vec![],
                Family::Pid => vec![("kp", c.kp), ("ki", c.ki), ("kd", c.kd), ("n", c.n)],
                Family::Ladrc => vec![("wc", c.wc), ("wo", c.wo), ("b0", c.b0)],
            }
        };
        for other in Family::ALL.into_iter().filter(|f| *f != family) {
            if let Some((name, _)) = named(other).into_iter().find(|(_, v)| v.is_some()) {
                return Err(invalid(
                    format!("controller.{name}"),
                    "(given)",
                    format!(
                        "absent with family = \"{}\" (a gain of family \"{}\")",
                        family.name(),
                        other.name()
                    ),
                ));
            }
        }
        let need = |name: &str, v: Option<f64>| -> Result<f64, FieldError> {
            v.ok_or_else(|| {
                invalid(
                    format!("controller.{name}"),
                    "(missing)",
                    format!("required with family = \"{}\"", family.name()),
                )
            })
        };
        let gains = match family {
            Family::Madrc => return Ok(None),
            Family::Pid => {
                let kp = need("kp", c.kp)?;
                positive("controller.kp", kp)?;
                let ki = need("ki", c.ki)?;
                let kd = need("kd", c.kd)?;
                for (name, v) in [("controller.ki", ki), ("controller.kd", kd)] {
                    if !(v.is_finite() && v >= 0.0) {
                        return Err(invalid(name, v, "finite and >= 0"));
                    }
                }
                let nf = c.n.unwrap_or(10.0);
                positive("controller.n", nf)?;
                vec![kp, ki, kd, nf]
            }
            Family::Ladrc => {
                let wc = need("wc", c.wc)?;
                positive("controller.wc", wc)?;
                let wo = need("wo", c.wo)?;
                positive("controller.wo", wo)?;
                let b0 = need("b0", c.b0)?;
                if !(b0.is_finite() && b0 != 0.0 && b0.signum() == b_sign.signum()) {
                    return Err(invalid(
                        "controller.b0",
                        b0,
                        format!("finite, nonzero and of the sign of the plant's b ({b_sign:+})"),
                    ));
                }
                vec![wc, wo, b0.abs()]
            }
        };
        Ok(Some(Design { family, gains }))
    }

    /// [`Self::spec`] with the sign of the plant's b [-], which a scenario of another family
    /// than the modified ADRC and without its gains takes for `b_sign` (its gamma, K0 and w0
    /// are then NaN: no modified ADRC can be built from that spec, and commands that need one
    /// say so).
    pub fn spec_for(&self, n: usize, plant_b_sign: f64) -> Result<ControllerSpec, FieldError> {
        let c = self;
        let madrc = c.family.is_madrc() || c.has_madrc_gains();
        let (gamma, k0, b_sign) = if madrc {
            let need = |name: &str, v: Option<f64>| -> Result<f64, FieldError> {
                v.ok_or_else(|| {
                    invalid(
                        format!("controller.{name}"),
                        "(missing)",
                        "required for the modified ADRC (family = \"madrc\", the default)",
                    )
                })
            };
            let (gamma, k0, b_sign) = (
                need("gamma", c.gamma)?,
                need("k0", c.k0)?,
                need("b_sign", c.b_sign)?,
            );
            positive("controller.gamma", gamma)?;
            positive("controller.k0", k0)?;
            if b_sign != 1.0 && b_sign != -1.0 {
                return Err(invalid("controller.b_sign", b_sign, "1 or -1"));
            }
            (gamma, k0, b_sign)
        } else {
            (f64::NAN, f64::NAN, plant_b_sign.signum())
        };
        let observer = match (&c.w0, &c.observer_gains) {
            _ if !madrc => Observer::Bandwidth(f64::NAN),
            (Some(w0), None) => {
                positive("controller.w0", *w0)?;
                Observer::Bandwidth(*w0)
            }
            (None, Some(l)) => {
                if l.len() != n + 1 {
                    return Err(invalid(
                        "controller.observer_gains",
                        format!("{l:?}"),
                        format!("exactly n + 1 = {} numbers", n + 1),
                    ));
                }
                if let Some(i) = l.iter().position(|v| !v.is_finite()) {
                    return Err(invalid(
                        format!("controller.observer_gains[{i}]"),
                        l[i],
                        "a finite number",
                    ));
                }
                Observer::Explicit(l.clone())
            }
            (Some(_), Some(_)) => {
                return Err(invalid(
                    "controller.w0",
                    "(given)",
                    "absent when controller.observer_gains is given",
                ))
            }
            (None, None) => {
                return Err(invalid(
                    "controller.w0",
                    "(missing)",
                    "w0 [rad/s] or observer_gains is required",
                ))
            }
        };
        let u_max = c.u_max.unwrap_or(f64::INFINITY);
        let u_min = c.u_min.unwrap_or(-u_max);
        if u_max.is_nan() || u_max <= 0.0 && c.u_min.is_none() {
            return Err(invalid("controller.u_max", u_max, "> 0 (inf allowed)"));
        }
        // u starts at 0 (eq. 21 integrates u_dot from rest): 0 must be a command the valve
        // may hold.
        if u_max < 0.0 {
            return Err(invalid(
                "controller.u_max",
                u_max,
                ">= 0 (u starts at 0, which must lie in [u_min, u_max])",
            ));
        }
        if u_min > 0.0 {
            return Err(invalid(
                "controller.u_min",
                u_min,
                "<= 0 (u starts at 0, which must lie in [u_min, u_max])",
            ));
        }
        if u_min.is_nan() || u_min >= u_max {
            return Err(invalid(
                "controller.u_min",
                u_min,
                format!("< controller.u_max = {u_max}"),
            ));
        }
        let rate_max = c.rate_max.unwrap_or(f64::INFINITY);
        if rate_max.is_nan() || rate_max <= 0.0 {
            return Err(invalid(
                "controller.rate_max",
                rate_max,
                "> 0 [V/s] (inf allowed)",
            ));
        }
        Ok(ControllerSpec {
            order: n,
            gamma,
            k0,
            b_sign,
            observer,
            limits: Limits {
                u_min,
                u_max,
                rate_max,
            },
            discretization: match c.discretization {
                DiscretizationName::Zoh => Discretization::ZeroOrderHold,
                DiscretizationName::Euler => Discretization::ForwardEuler,
            },
        })
    }
}
