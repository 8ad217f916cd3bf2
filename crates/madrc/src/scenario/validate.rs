//! Checks shared by several sections: intervals, the uncertainty section, positive numbers and
//! references.

use super::*;

pub(super) fn validate_interval(field: &str, i: &Interval) -> Result<(), FieldError> {
    for (end, v) in [("lo", i.lo), ("hi", i.hi)] {
        if !v.is_finite() {
            return Err(invalid(format!("{field}.{end}"), v, "a finite number"));
        }
    }
    if i.lo > i.hi {
        return Err(invalid(
            format!("{field}.lo"),
            i.lo,
            format!("<= {field}.hi = {}", i.hi),
        ));
    }
    if i.distribution == Distribution::LogUniform && i.lo <= 0.0 {
        return Err(invalid(
            format!("{field}.lo"),
            i.lo,
            "> 0 for a log_uniform distribution",
        ));
    }
    Ok(())
}

pub(super) fn validate_uncertainty(
    u: &UncertaintySection,
    n: usize,
    physical: bool,
) -> Result<(), FieldError> {
    let one_of = |a: (&str, bool), b: (&str, bool)| {
        if a.1 && b.1 {
            Err(invalid(
                a.0,
                format!("given with {}", b.0),
                format!("one of {} and {}", a.0, b.0),
            ))
        } else {
            Ok(())
        }
    };
    one_of(
        ("uncertainty.dead_zone_slope", u.dead_zone_slope.is_some()),
        (
            "uncertainty.dead_zone_slope_left/right",
            u.dead_zone_slope_left.is_some() || u.dead_zone_slope_right.is_some(),
        ),
    )?;
    one_of(
        ("uncertainty.initial_position", u.initial_position.is_some()),
        ("uncertainty.initial_state", u.initial_state.is_some()),
    )?;
    // One interval per plant coefficient or state component.
    let per_component = |field: &str, ivs: &Option<Vec<Interval>>| {
        let Some(ivs) = ivs else { return Ok(()) };
        if ivs.len() != n {
            return Err(invalid(
                field,
                format!("{} intervals", ivs.len()),
                format!("exactly plant.order = {n}"),
            ));
        }
        for (i, iv) in ivs.iter().enumerate() {
            validate_interval(&format!("{field}[{i}]"), iv)?;
        }
        Ok(())
    };
    per_component("uncertainty.initial_state", &u.initial_state)?;
    per_component("uncertainty.a", &u.a)?;
    if let Some(e) = &u.eha {
        if !physical {
            return Err(invalid(
                "uncertainty.eha",
                "given",
                "only with a [plant.eha] table of physical parameters",
            ));
        }
        one_of(
            ("uncertainty.eha", true),
            (
                "uncertainty.a or uncertainty.b",
                u.a.is_some() || u.b.is_some(),
            ),
        )?;
        for (name, iv) in e.fields() {
            let Some(iv) = iv else { continue };
            let field = format!("uncertainty.eha.{name}");
            validate_interval(&field, iv)?;
            // As for [plant.eha]: every parameter is positive.
            if iv.lo <= 0.0 {
                return Err(invalid(format!("{field}.lo"), iv.lo, "> 0"));
            }
        }
    }
    let named = [
        ("uncertainty.b", &u.b),
        ("uncertainty.dead_zone_left", &u.dead_zone_left),
        ("uncertainty.dead_zone_right", &u.dead_zone_right),
        ("uncertainty.dead_zone_slope", &u.dead_zone_slope),
        ("uncertainty.dead_zone_slope_left", &u.dead_zone_slope_left),
        (
            "uncertainty.dead_zone_slope_right",
            &u.dead_zone_slope_right,
        ),
        ("uncertainty.disturbance_scale", &u.disturbance_scale),
        ("uncertainty.noise_std", &u.noise_std),
        ("uncertainty.initial_position", &u.initial_position),
    ];
    for (f, iv) in named {
        if let Some(iv) = iv {
            validate_interval(f, iv)?;
        }
    }
    if let Some(b) = &u.b {
        if b.lo <= 0.0 {
            return Err(invalid(
                "uncertainty.b.lo",
                b.lo,
                "> 0 (the sign of b is known: give |b|)",
            ));
        }
    }
    for (f, iv) in [
        ("uncertainty.dead_zone_slope", &u.dead_zone_slope),
        ("uncertainty.dead_zone_slope_left", &u.dead_zone_slope_left),
        (
            "uncertainty.dead_zone_slope_right",
            &u.dead_zone_slope_right,
        ),
        ("uncertainty.noise_std", &u.noise_std),
    ] {
        if let Some(iv) = iv {
            let slope = f.contains("slope");
            if iv.lo < 0.0 || (slope && iv.lo == 0.0) {
                return Err(invalid(
                    format!("{f}.lo"),
                    iv.lo,
                    if slope { "> 0" } else { ">= 0" },
                ));
            }
        }
    }
    Ok(())
}

pub(super) fn positive(field: &str, v: f64) -> Result<(), FieldError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, v, "finite and > 0"))
    }
}

pub(super) fn validate_reference(r: &Reference) -> Result<(), FieldError> {
    if let Reference::Polynomial { coefficients } = r {
        if coefficients.is_empty() {
            return Err(invalid(
                "reference.coefficients",
                "[]",
                "at least one number",
            ));
        }
    }
    if let Reference::SmoothStep { duration, .. } = r {
        positive("reference.duration", *duration)?;
    }
    if let Reference::Step { time, .. } = r {
        if !(time.is_finite() && *time >= 0.0) {
            return Err(invalid("reference.time", *time, "finite and >= 0 [s]"));
        }
    }
    for (name, v) in r.fields() {
        if !v.is_finite() {
            return Err(invalid(format!("reference.{name}"), v, "a finite number"));
        }
    }
    Ok(())
}
