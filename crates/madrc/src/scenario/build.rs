//! Validation and building of a whole scenario: every field checked, then the plant, controller,
//! settings and faults built.

use super::validate::*;
use super::*;

impl Scenario {
    /// Validates every field and builds the plant, controller and settings.
    pub fn build(&self) -> Result<Model, FieldError> {
        let p = &self.plant;
        let n = p.order;
        if !(1..=MAX_ORDER).contains(&n) {
            return Err(invalid(
                "plant.order",
                n,
                format!("an integer in 1 ..= {MAX_ORDER}"),
            ));
        }
        let valve_params = match &p.valve_cylinder {
            None => None,
            Some(vc) => Some(build_valve(p, vc)?),
        };
        let plant = if let Some(r) = &valve_params {
            let red = crate::model::valve_cylinder::ValveCylinder::new(*r).reduce(0.0);
            NthOrderPlant::eha(red.eha).with_dead_zone(red.dead_zone)
        } else if let Some(eha) = &p.eha {
            if n != 3 {
                return Err(invalid("plant.order", n, "3 when [plant.eha] is given"));
            }
            if p.a.is_some() {
                return Err(invalid(
                    "plant.a",
                    "[..]",
                    "absent when [plant.eha] is given (a follows from it)",
                ));
            }
            if let Some(b) = p.b {
                return Err(invalid(
                    "plant.b",
                    b,
                    "absent when [plant.eha] is given (b follows from it)",
                ));
            }
            for ((name, _), v) in EhaPhysical::FIELDS.iter().zip(eha.values()) {
                // A free mass (no spring), no leakage or no damper is a plant too (the spring-free
                // case is the valve-cylinder's reduction); the rest must be positive.
                let may_be_zero = matches!(*name, "spring" | "leakage" | "damper");
                if !(v.is_finite() && (v > 0.0 || (may_be_zero && v == 0.0))) {
                    let allowed = if may_be_zero {
                        "finite and >= 0"
                    } else {
                        "finite and > 0"
                    };
                    return Err(invalid(format!("plant.eha.{name}"), v, allowed));
                }
            }
            match p.b_law.unwrap_or(GainLawName::ValveFlow) {
                GainLawName::ValveFlow => NthOrderPlant::eha(*eha),
                GainLawName::Constant => {
                    NthOrderPlant::new(&eha.coefficients(), GainLaw::Constant(eha.gain_at_rest()))
                }
            }
        } else {
            let a = p.a.as_ref().ok_or_else(|| {
                invalid(
                    "plant.a",
                    "(missing)",
                    "a list of n numbers, or a [plant.eha] table",
                )
            })?;
            if a.len() != n {
                return Err(invalid(
                    "plant.a",
                    format!("{a:?}"),
                    format!("exactly plant.order = {n} numbers"),
                ));
            }
            if let Some(i) = a.iter().position(|v| !v.is_finite()) {
                return Err(invalid(format!("plant.a[{i}]"), a[i], "a finite number"));
            }
            let b = p.b.ok_or_else(|| {
                invalid(
                    "plant.b",
                    "(missing)",
                    "a finite non-zero number, or a [plant.eha] table",
                )
            })?;
            if !b.is_finite() || b == 0.0 {
                return Err(invalid("plant.b", b, "a finite non-zero number"));
            }
            if p.b_law == Some(GainLawName::ValveFlow) {
                return Err(invalid(
                    "plant.b_law",
                    "valve_flow",
                    "\"constant\" unless [plant.eha] is given",
                ));
            }
            NthOrderPlant::new(a, GainLaw::Constant(b))
        };
        let mut plant = plant;
        if let (Some(dz), None) = (p.dead_zone, &valve_params) {
            for (name, v) in [("left", dz.left), ("right", dz.right)] {
                if !v.is_finite() {
                    return Err(invalid(
                        format!("plant.dead_zone.{name}"),
                        v,
                        "a finite number [V]",
                    ));
                }
            }
            if dz.left > dz.right {
                return Err(invalid(
                    "plant.dead_zone.left",
                    dz.left,
                    format!("<= plant.dead_zone.right = {}", dz.right),
                ));
            }
            for (name, v) in [
                ("slope_left", dz.slope_left),
                ("slope_right", dz.slope_right),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(invalid(
                        format!("plant.dead_zone.{name}"),
                        v,
                        "finite and > 0",
                    ));
                }
            }
            plant = plant.with_dead_zone(dz);
        }
        for (i, term) in p.disturbance.iter().enumerate() {
            for (name, v) in term.fields() {
                if !v.is_finite() {
                    return Err(invalid(
                        format!("plant.disturbance[{i}].{name}"),
                        v,
                        "a finite number",
                    ));
                }
            }
        }
        plant = plant.with_disturbance(p.disturbance.clone());
        let x0 = match &p.initial_state {
            None => vec![0.0; n],
            Some(x) if x.len() != n => {
                return Err(invalid(
                    "plant.initial_state",
                    format!("{x:?}"),
                    format!("exactly plant.order = {n} numbers"),
                ))
            }
            Some(x) => {
                if let Some(i) = x.iter().position(|v| !v.is_finite()) {
                    return Err(invalid(
                        format!("plant.initial_state[{i}]"),
                        x[i],
                        "a finite number",
                    ));
                }
                x.clone()
            }
        };

        let spec = self.controller.spec_for(n, plant.b_nominal())?;
        let design = self.controller.design(plant.b_nominal())?;

        validate_reference(&self.reference)?;

        let s = &self.simulation;
        positive("simulation.ts", s.ts)?;
        positive("simulation.duration", s.duration)?;
        if s.duration < s.ts {
            return Err(invalid(
                "simulation.duration",
                s.duration,
                format!(">= simulation.ts = {}", s.ts),
            ));
        }
        if s.duration / s.ts > 1.0e9 {
            // Blame the field that is out of its usual range: a sample time below 1 us, or else
            // the duration.
            if s.ts < 1e-6 {
                return Err(invalid(
                    "simulation.ts",
                    s.ts,
                    format!(
                        "at least simulation.duration / 1e9 = {:e} s (at most 1e9 samples)",
                        s.duration / 1e9
                    ),
                ));
            }
            return Err(invalid(
                "simulation.duration",
                s.duration,
                "at most 1e9 samples (duration / ts)",
            ));
        }
        positive("simulation.divergence_bound", s.divergence_bound)?;
        let method = match s.integrator {
            IntegratorName::Rk4 | IntegratorName::Exponential | IntegratorName::Exponential3 => {
                if !(1..=10_000).contains(&s.substeps) {
                    return Err(invalid(
                        "simulation.substeps",
                        s.substeps,
                        "an integer in 1 ..= 10000",
                    ));
                }
                let name = s.integrator;
                match s.tolerance {
                    None if name == IntegratorName::Exponential => Method::Etd2 {
                        substeps: s.substeps,
                    },
                    None if name == IntegratorName::Exponential3 => Method::Etd3 {
                        substeps: s.substeps,
                    },
                    None => Method::Rk4 {
                        substeps: s.substeps,
                    },
                    Some(tol) => {
                        if !(tol.is_finite() && (1e-15..1.0).contains(&tol)) {
                            return Err(invalid(
                                "simulation.tolerance",
                                tol,
                                "a position accuracy in [1e-15, 1) [m] (below, rounding dominates)",
                            ));
                        }
                        let intervals = (s.duration / s.ts).round() as u64;
                        match name {
                            IntegratorName::Exponential => Method::Etd2Tolerance {
                                tolerance: tol,
                                intervals,
                            },
                            IntegratorName::Exponential3 => Method::Etd3Tolerance {
                                tolerance: tol,
                                intervals,
                            },
                            _ => Method::Rk4Tolerance {
                                tolerance: tol,
                                intervals,
                            },
                        }
                    }
                }
            }
            IntegratorName::Esdirk34 => {
                if valve_params.is_none() {
                    return Err(invalid(
                        "simulation.integrator",
                        "\"esdirk34\"",
                        "\"rk4\" or \"dopri5\" unless [plant.valve_cylinder] is given",
                    ));
                }
                // The valve-cylinder's stepper integrates it; this is for its eq. (1) reduction
                // (the tuner's and the b sweep's plant), to the same position accuracy.
                Method::Rk4Tolerance {
                    tolerance: s
                        .tolerance
                        .unwrap_or(crate::solve::stiff::DEFAULT_TOLERANCE)
                        .clamp(1e-15, 0.5),
                    intervals: (s.duration / s.ts).round() as u64,
                }
            }
            IntegratorName::Dopri5 => {
                if let Some(tol) = s.tolerance {
                    return Err(invalid(
                        "simulation.tolerance",
                        tol,
                        "absent with integrator = \"dopri5\" (its accuracy is rtol and atol)",
                    ));
                }
                if !(s.rtol.is_finite() && s.rtol >= 1e-14 && s.rtol < 1.0) {
                    return Err(invalid("simulation.rtol", s.rtol, "in [1e-14, 1)"));
                }
                positive("simulation.atol", s.atol)?;
                Method::Dopri5 {
                    rtol: s.rtol,
                    atol: s.atol,
                }
            }
        };
        if valve_params.is_some() && s.integrator != IntegratorName::Esdirk34 {
            return Err(invalid(
                "simulation.integrator",
                format!("{:?}", s.integrator).to_lowercase(),
                "\"esdirk34\" with [plant.valve_cylinder] (its pressure dynamics are stiff)",
            ));
        }
        let valve_tolerance = s
            .tolerance
            .unwrap_or(crate::solve::stiff::DEFAULT_TOLERANCE);
        if valve_params.is_some()
            && !(valve_tolerance.is_finite() && (1e-12..1e-3).contains(&valve_tolerance))
        {
            return Err(invalid(
                "simulation.tolerance",
                valve_tolerance,
                "a position accuracy in [1e-12, 1e-3) [m] with [plant.valve_cylinder]",
            ));
        }
        let m = &self.measurement;
        if !(m.noise_std.is_finite() && m.noise_std >= 0.0) {
            return Err(invalid(
                "measurement.noise_std",
                m.noise_std,
                "finite and >= 0 [m]",
            ));
        }
        if m.seed > i64::MAX as u64 {
            return Err(invalid(
                "measurement.seed",
                m.seed,
                "0 ..= 9223372036854775807 (a TOML integer)",
            ));
        }
        if !(m.quantization.is_finite() && m.quantization >= 0.0) {
            return Err(invalid(
                "measurement.quantization",
                m.quantization,
                "finite and >= 0 [m]",
            ));
        }
        let (faults, plant_after) = match &self.faults {
            None => (Faults::default(), None),
            Some(f) => build_faults(f, &plant)?,
        };
        let settings = Settings {
            ts: s.ts,
            duration: s.duration,
            method,
            divergence_bound: s.divergence_bound,
            measurement: Measurement {
                noise_std: m.noise_std,
                quantization: m.quantization,
                seed: m.seed,
            },
            faults,
        };
        if let Some(u) = &self.uncertainty {
            validate_uncertainty(u, n, self.plant.eha.is_some())?;
        }
        // Any remaining design failure (e.g. a discretisation overflowing, or coefficients beyond
        // the range of f32 when that is the precision) names its parameter.
        let refused = |e: SpecError| match e {
            SpecError::Design(d) => invalid(
                format!("controller.{}", d.param()),
                madrc_core::error::Shown(d.value()),
                d.allowed(),
            ),
            other => invalid("controller", other, "a buildable design"),
        };
        let has_madrc = self.controller.family.is_madrc() || self.controller.has_madrc_gains();
        if has_madrc {
            AnyMadrc::<f64>::build(&spec, s.ts).map_err(refused)?;
        }
        if design.is_some() && s.precision == Precision::F32 {
            return Err(invalid(
                "simulation.precision",
                "\"f32\"",
                format!(
                    "\"f64\" with controller.family = \"{}\" (f32 is the modified ADRC's)",
                    self.controller.family.name()
                ),
            ));
        }
        if has_madrc && s.precision == Precision::F32 {
            AnyMadrc::<f32>::build(&spec, s.ts).map_err(|e| {
                let mut f = refused(e);
                // The design as a whole does not fit f32: no single field is at fault.
                f.field = "controller".into();
                f.allowed = "a design whose discrete coefficients fit in f32 (simulation.precision = \"f32\")".into();
                f
            })?;
        }
        let plant_fmu = match &self.plant.fmu {
            None => None,
            Some(f) => {
                if plant_after.is_some() {
                    return Err(invalid(
                        "faults.parameter_step",
                        "(given)",
                        "absent with [plant.fmu] (the FMU's parameters are its own)",
                    ));
                }
                let spec = crate::solve::fmu_plant::FmuPlantSpec {
                    path: f.path.clone().into(),
                    input: f.input.clone(),
                    output: f.output.clone(),
                    state: f.state.clone(),
                    start: f.start.iter().map(|(k, v)| (k.clone(), *v)).collect(),
                    step_timeout: f.step_timeout,
                };
                if !(f.step_timeout.is_finite() && (1e-3..=86_400.0).contains(&f.step_timeout)) {
                    return Err(invalid(
                        "plant.fmu.step_timeout",
                        f.step_timeout,
                        "0.001 to 86400 s",
                    ));
                }
                if let Some((k, v)) = spec.start.iter().find(|(_, v)| !v.is_finite()) {
                    return Err(invalid(
                        format!("plant.fmu.start.{k}"),
                        v,
                        "a finite number",
                    ));
                }
                spec.check().map_err(|e| {
                    invalid(
                        "plant.fmu",
                        format!("\"{}\"", f.path),
                        format!("an FMI 2.0 co-simulation plant FMU: {}", e.message),
                    )
                })?;
                Some(spec)
            }
        };
        if let Some(u) = &self.uncertainty {
            if !u.fmu.is_empty() {
                let Some(spec) = &plant_fmu else {
                    return Err(invalid(
                        "uncertainty.fmu",
                        "(given)",
                        "only with [plant.fmu] (parameters of the plant FMU)",
                    ));
                };
                let mut starts = Vec::new();
                for (name, iv) in &u.fmu {
                    validate_interval(&format!("uncertainty.fmu.{name}"), iv)?;
                    starts.push((name.clone(), iv.lo));
                }
                spec.with_starts(&starts).check().map_err(|e| {
                    invalid(
                        "uncertainty.fmu",
                        "(the names given)",
                        format!("parameters of the plant FMU: {}", e.message),
                    )
                })?;
            }
        }
        let valve = match valve_params {
            None => None,
            Some(params) => {
                if plant_after.is_some() {
                    return Err(invalid(
                        "faults.parameter_step",
                        "(given)",
                        "absent with [plant.valve_cylinder] (sweep or sample its parameters instead)",
                    ));
                }
                if x0[1..].iter().any(|v| *v != 0.0) {
                    return Err(invalid(
                        "plant.initial_state",
                        format!("{x0:?}"),
                        "[y0, 0, 0] with [plant.valve_cylinder] (it starts at rest at y0)",
                    ));
                }
                let (lo, hi) = (
                    -params.operating_position,
                    params.stroke - params.operating_position,
                );
                if !(lo..=hi).contains(&x0[0]) {
                    return Err(invalid(
                        "plant.initial_state[0]",
                        x0[0],
                        format!("in [{lo}, {hi}] m (the stroke, about the operating position)"),
                    ));
                }
                Some(ValveModel::new(params, x0[0], valve_tolerance))
            }
        };
        if let Some(u) = &self.uncertainty {
            if !u.valve_cylinder.is_empty() {
                let Some(vm) = &valve else {
                    return Err(invalid(
                        "uncertainty.valve_cylinder",
                        "(given)",
                        "only with [plant.valve_cylinder]",
                    ));
                };
                for (name, iv) in &u.valve_cylinder {
                    let field = format!("uncertainty.valve_cylinder.{name}");
                    validate_interval(&field, iv)?;
                    for end in [iv.lo, iv.hi] {
                        let mut q = vm.plant.params;
                        let Some(f) = q.field_mut(name) else {
                            return Err(invalid(
                                field,
                                "(given)",
                                format!(
                                    "a field of [plant.valve_cylinder]: {}",
                                    crate::model::valve_cylinder::ValveCylinderParams::FIELDS
                                        .iter()
                                        .map(|f| f.0)
                                        .collect::<Vec<_>>()
                                        .join(", ")
                                ),
                            ));
                        };
                        *f = end;
                        if let Some((what, v, allowed)) = q.check() {
                            return Err(invalid(
                                field,
                                end,
                                format!("an interval whose ends keep plant.valve_cylinder valid (there, {what} = {v}: {allowed})"),
                            ));
                        }
                    }
                }
            }
        }
        let model = Model {
            valve,
            plant_fmu,
            plant,
            controller: spec,
            design,
            reference: self.reference.clone(),
            settings,
            x0,
            precision: s.precision,
            plant_after,
            physical: self.plant.eha,
        };
        if let Some(d) = &model.design {
            d.build_with(
                &model.controller,
                model.plant.b_nominal(),
                model.settings.ts,
            )
            .map_err(|e| invalid("controller", e, "a buildable design"))?;
        }
        Ok(model)
    }
}

fn time_window(field: &str, w: [f64; 2]) -> Result<(f64, f64), FieldError> {
    if !(w[0].is_finite() && w[1].is_finite() && w[0] >= 0.0 && w[0] <= w[1]) {
        return Err(invalid(
            field,
            format!("{w:?}"),
            "[start, end] [s] with 0 <= start <= end, finite",
        ));
    }
    Ok((w[0], w[1]))
}

fn build_faults(
    f: &FaultsSection,
    plant: &NthOrderPlant,
) -> Result<(Faults, Option<(NthOrderPlant, f64)>), FieldError> {
    if f.delay_samples > crate::solve::sim::MAX_DELAY {
        return Err(invalid(
            "faults.delay_samples",
            f.delay_samples,
            format!("0 ..= {}", crate::solve::sim::MAX_DELAY),
        ));
    }
    if !(0.0..1.0).contains(&f.drop_probability) {
        return Err(invalid(
            "faults.drop_probability",
            f.drop_probability,
            "in [0, 1)",
        ));
    }
    if !f.sensor_bias.is_finite() {
        return Err(invalid(
            "faults.sensor_bias",
            f.sensor_bias,
            "a finite number [m]",
        ));
    }
    if !(f.sensor_bias_time.is_finite() && f.sensor_bias_time >= 0.0) {
        return Err(invalid(
            "faults.sensor_bias_time",
            f.sensor_bias_time,
            "finite and >= 0 [s]",
        ));
    }
    let drop_interval = f
        .drop_interval
        .map(|w| time_window("faults.drop_interval", w))
        .transpose()?;
    let valve_stuck = f
        .valve_stuck
        .map(|w| time_window("faults.valve_stuck", w))
        .transpose()?;
    let valve_forced = match f.valve_forced {
        None => None,
        Some(v) => {
            let (a, b) = time_window("faults.valve_forced.start", [v.start, v.end])?;
            if !v.value.is_finite() {
                return Err(invalid(
                    "faults.valve_forced.value",
                    v.value,
                    "a finite number [V]",
                ));
            }
            Some((a, b, v.value))
        }
    };
    let after = match &f.parameter_step {
        None => None,
        Some(p) => {
            if !(p.time.is_finite() && p.time >= 0.0) {
                return Err(invalid(
                    "faults.parameter_step.time",
                    p.time,
                    "finite and >= 0 [s]",
                ));
            }
            if !(p.b_factor.is_finite() && p.b_factor > 0.0) {
                return Err(invalid(
                    "faults.parameter_step.b_factor",
                    p.b_factor,
                    "finite and > 0",
                ));
            }
            let mut a = plant.a().to_vec();
            if let Some(fa) = &p.a_factor {
                if fa.len() != a.len() {
                    return Err(invalid(
                        "faults.parameter_step.a_factor",
                        format!("{fa:?}"),
                        format!("exactly plant.order = {} numbers", a.len()),
                    ));
                }
                for (i, (ai, fi)) in a.iter_mut().zip(fa).enumerate() {
                    if !fi.is_finite() {
                        return Err(invalid(
                            format!("faults.parameter_step.a_factor[{i}]"),
                            fi,
                            "a finite number",
                        ));
                    }
                    *ai *= fi;
                }
            }
            let b = plant.b_nominal() * p.b_factor;
            Some((plant.with_a(&a).with_b(b), p.time))
        }
    };
    Ok((
        Faults {
            delay_samples: f.delay_samples,
            drop_probability: f.drop_probability,
            drop_interval,
            sensor_bias: f.sensor_bias,
            sensor_bias_time: f.sensor_bias_time,
            valve_stuck,
            valve_forced,
        },
        after,
    ))
}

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

/// Checks `[plant.valve_cylinder]` and what may not come with it.
fn build_valve(
    p: &PlantSection,
    vc: &crate::model::valve_cylinder::ValveCylinderParams,
) -> Result<crate::model::valve_cylinder::ValveCylinderParams, FieldError> {
    if p.order != 3 {
        return Err(invalid(
            "plant.order",
            p.order,
            "3 when [plant.valve_cylinder] is given (its reduction is eq. 1)",
        ));
    }
    let absent = [
        ("plant.a", p.a.is_some()),
        ("plant.b", p.b.is_some()),
        ("plant.b_law", p.b_law.is_some()),
        ("plant.eha", p.eha.is_some()),
        ("plant.dead_zone", p.dead_zone.is_some()),
        ("plant.disturbance", !p.disturbance.is_empty()),
        ("plant.fmu", p.fmu.is_some()),
    ];
    if let Some((name, _)) = absent.iter().find(|(_, given)| *given) {
        return Err(invalid(
            *name,
            "(given)",
            "absent when [plant.valve_cylinder] is given (the valve-cylinder's own parameters, and its reduction, take its place)",
        ));
    }
    if let Some((name, v, allowed)) = vc.check() {
        return Err(invalid(format!("plant.valve_cylinder.{name}"), v, allowed));
    }
    Ok(*vc)
}
