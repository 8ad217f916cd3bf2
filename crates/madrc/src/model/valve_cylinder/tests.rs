//! The valve-cylinder against its own equilibria, flow laws and reduction.

use super::*;

/// The default set passes its own check; each field's unit is listed.
#[test]
fn default_is_valid() {
    let p = ValveCylinderParams::default();
    assert_eq!(p.check(), None);
    assert_eq!(p.values().len(), ValveCylinderParams::FIELDS.len());
    assert_eq!(ValveCylinderParams::unit("mass"), Some("kg"));
}

/// At rest the pressures balance the load: v' = 0, and with the spool centred no flow.
#[test]
fn rest_state_is_an_equilibrium() {
    let p = ValveCylinderParams {
        load_force: 5000.0,
        spring: 1.0e5,
        internal_leakage: 0.0,
        ..Default::default()
    };
    let plant = ValveCylinder::new(p);
    let s = plant.rest_state(2e-3);
    let mut ds = [0.0; DIM];
    plant.deriv(0.0, &s, 0.0, &mut ds);
    for (i, d) in ds.iter().enumerate() {
        assert!(d.abs() < 1e-9, "ds[{i}] = {d}");
    }
    assert!((s[2] + s[3] - p.supply_pressure).abs() < 1e-6);
}

/// The orifice flow is the square-root law above the laminar pressure and continuous at it.
#[test]
fn orifice_flow_law() {
    let plant = ValveCylinder::new(ValveCylinderParams::default());
    let p = &plant.params;
    let mut p0 = *p;
    p0.overlap_positive = 0.0;
    let plant = ValveCylinder::new(p0);
    let (q1, q2) = plant.flows(1e-3, 0.5e7, 0.5e7, p.supply_pressure);
    let want = p.orifice_coefficient() * 1e-3 * (1.5e7f64).sqrt();
    assert!(
        (q1 / want - 1.0).abs() < 1e-12
            && (q2 + p.orifice_coefficient() * 1e-3 * (0.5e7f64).sqrt()).abs() < 1e-15
    );
    let tr = p.laminar_pressure;
    assert!((sg(tr * (1.0 + 1e-12), tr) - sg(tr * (1.0 - 1e-12), tr)).abs() < 1e-6);
    // Rated flow of the default valve: 38 L/min at 35 bar per land, full stroke.
    let rated = p.orifice_coefficient() * p.spool_stroke * (3.5e6f64).sqrt() * 60_000.0;
    assert!((rated - 38.0).abs() < 0.1, "{rated} L/min");
}

/// The overlap is a dead-zone of the spool position with separate widths.
#[test]
fn overlap_dead_zone() {
    let p = ValveCylinderParams {
        overlap_positive: 1e-4,
        overlap_negative: 3e-4,
        ..Default::default()
    };
    let plant = ValveCylinder::new(p);
    assert_eq!(plant.openings(0.5e-4), (0.0, 0.0));
    assert_eq!(plant.openings(-2.5e-4), (0.0, 0.0));
    assert!((plant.openings(5e-4).0 - 4e-4).abs() < 1e-15 && plant.openings(5e-4).1 == 0.0);
    assert!((plant.openings(-5e-4).1 - 2e-4).abs() < 1e-15 && plant.openings(-5e-4).0 == 0.0);
    assert!((plant.openings(1.0).0 - (p.spool_stroke - 1e-4)).abs() < 1e-15);
    // An underlap opens both edge pairs about the centre.
    let under = ValveCylinder::new(ValveCylinderParams {
        overlap_positive: -1e-4,
        overlap_negative: -1e-4,
        ..Default::default()
    });
    let (a, b) = under.openings(0.0);
    assert!((a - 1e-4).abs() < 1e-18 && (b - 1e-4).abs() < 1e-18);
}

/// Symmetric, at mid-stroke: the reduction keeps w_h and gives Merritt's flow gain.
#[test]
fn reduction_of_a_symmetric_cylinder() {
    let mut p = ValveCylinderParams::default();
    p.annulus_area = p.piston_area;
    let plant = ValveCylinder::new(p);
    let r = plant.reduce(5e-3);
    let (v1, v2) = p.volumes(p.operating_position);
    assert!((v1 - v2).abs() < 1e-15);
    assert!((r.eha.volume / (v1 + v2) - 1.0).abs() < 1e-12);
    let wh = (4.0 * r.eha.bulk_modulus * r.eha.area.powi(2) / (r.eha.volume * r.eha.mass)).sqrt();
    assert!((wh / p.hydraulic_frequency() - 1.0).abs() < 1e-12);
    assert!(r.assumptions[0].holds && !r.assumptions[2].holds);
}

/// The operating point is a steady state of the full plant: at its spool position and
/// pressures, with u holding the spool there, every derivative vanishes; for the default
/// plant the leakage across the piston puts it at -0.37 V, outside the 0.2 V overlap, where
/// b is 4.4 % below the null point's.
#[test]
fn operating_point_is_a_steady_state() {
    let plant = ValveCylinder::new(ValveCylinderParams::default());
    let r = plant.reduce(5e-3);
    let o = r.operating_point.expect("found");
    let mut s = plant.rest_state(0.0);
    (s[2], s[3], s[4]) = (o.p1, o.p2, o.x_v);
    let mut d = [0.0; DIM];
    plant.deriv(0.0, &s, o.u, &mut d);
    // Scales: 1 Pa/s of a 1e7 Pa pressure, 1e-9 m/s^2.
    assert!(
        d[1].abs() < 1e-9 && d[2].abs() < 1.0 && d[3].abs() < 1.0,
        "{d:?}"
    );
    assert!(d[4] == 0.0 && d[5].abs() < 1e-6, "{d:?}");
    assert!((o.u + 0.370).abs() < 0.001, "u = {} V", o.u);
    assert!((o.b / o.b_null_point - 1.0 + 0.044).abs() < 0.002);
    // Without leakage the null point is the operating point.
    let tight = ValveCylinder::new(ValveCylinderParams {
        internal_leakage: 0.0,
        ..Default::default()
    });
    assert!(tight.reduce(5e-3).operating_point.is_none());
}
