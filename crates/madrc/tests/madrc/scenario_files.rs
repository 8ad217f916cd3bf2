//! Scenario files: properties of validation and round trips, reference validation.

mod properties {
    use madrc::scenario::{DiscretizationName, IntegratorName, Scenario};
    use proptest::prelude::*;

    fn any_number() -> impl Strategy<Value = f64> {
        prop_oneof![
            4 => -1e3..1e3f64,
            1 => Just(0.0),
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
            1 => Just(-1e-12),
            1 => 1e-6..1e6f64,
        ]
    }

    /// A scenario perturbed in many fields at once, some values wild.
    fn scenario() -> impl Strategy<Value = Scenario> {
        (
            (
                any_number(),
                any_number(),
                prop::option::of(1e-3..2e3f64),
                1usize..4,
            ),
            (1e-4..5e-3f64, 1usize..30, any::<bool>(), any::<bool>()),
            (any_number(), any_number(), 0.0..1e-4f64, any::<u64>()),
            (prop::collection::vec(-2e4..2e4f64, 1..4), -50.0..400.0f64),
        )
            .prop_map(
                |(
                    (gamma, k0, w0, _),
                    (ts, substeps, euler, dopri),
                    (dl, dr, noise, seed),
                    (a, b),
                )| {
                    let mut s = Scenario::paper();
                    s.controller.gamma = Some(gamma);
                    s.controller.k0 = Some(k0);
                    if let Some(w) = w0 {
                        s.controller.w0 = Some(w);
                        s.controller.observer_gains = None;
                    }
                    if euler {
                        s.controller.discretization = DiscretizationName::Euler;
                    }
                    s.simulation.ts = ts;
                    s.simulation.duration = 200.0 * ts;
                    s.simulation.substeps = substeps;
                    if dopri {
                        s.simulation.integrator = IntegratorName::Dopri5;
                        s.simulation.rtol = 1e-6;
                        s.simulation.atol = 1e-9;
                    }
                    if let Some(dz) = s.plant.dead_zone.as_mut() {
                        dz.left = dl.clamp(-1.0, 1.0);
                        dz.right = dr.clamp(-1.0, 1.0);
                    }
                    s.measurement.noise_std = noise;
                    s.measurement.seed = seed;
                    if a.len() != 3 {
                        // a plant of another order, given by a and b
                        s.plant.order = a.len();
                        s.plant.a = Some(a.clone());
                        s.plant.b = Some(b);
                        s.plant.eha = None;
                        s.plant.b_law = None;
                        s.plant.initial_state = None;
                        s.controller.observer_gains = None;
                        s.controller.w0 = Some(w0.unwrap_or(100.0));
                    }
                    s
                },
            )
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

        /// Any scenario the validator accepts simulates without panicking (it may diverge, with
        /// a typed error); any it refuses names a field of a known section.
        #[test]
        fn accepted_scenarios_simulate_refused_ones_name_a_field(s in scenario()) {
            match s.build() {
                Ok(m) => {
                    let _ = m.run(|_| {});
                    // and the accepted scenario round-trips through TOML
                    let back = Scenario::from_toml(&s.to_toml(), "round trip").unwrap();
                    prop_assert!(back.build().is_ok());
                }
                Err(e) => {
                    let sections = ["plant", "controller", "reference", "simulation", "measurement", "uncertainty", "faults"];
                    prop_assert!(sections.iter().any(|p| e.field.starts_with(p)), "field {:?}", e.field);
                    prop_assert!(!e.allowed.is_empty());
                }
            }
        }

        /// Each invalidating mutation of the paper scenario is refused naming exactly that field.
        #[test]
        fn each_invalid_mutation_names_its_field(which in 0usize..8, v in prop_oneof![Just(f64::NAN), Just(-1.0), Just(0.0), Just(f64::NEG_INFINITY)]) {
            let mut s = Scenario::paper();
            let field = match which {
                0 => { s.controller.gamma = Some(v); "controller.gamma" }
                1 => { s.controller.k0 = Some(v); "controller.k0" }
                2 => { s.simulation.ts = v; "simulation.ts" }
                3 => { s.simulation.duration = v; "simulation.duration" }
                4 => { s.simulation.divergence_bound = v; "simulation.divergence_bound" }
                5 => { s.plant.eha.as_mut().unwrap().mass = v; "plant.eha.mass" }
                6 => { s.controller.observer_gains = None; s.controller.w0 = Some(v); "controller.w0" }
                _ => { s.plant.dead_zone.as_mut().unwrap().slope_left = v; "plant.dead_zone.slope_left" }
            };
            let e = s.build().unwrap_err();
            prop_assert_eq!(e.field, field);
        }
    }
}

mod reference_validation {
    use madrc::model::reference::Reference;
    use madrc::scenario::Scenario;

    /// A bad reference is refused naming its field.
    #[test]
    fn bad_references_name_their_field() {
        let cases = [
            (
                Reference::Paper {
                    amplitude: f64::NAN,
                    w1: 0.2,
                    w2: 0.5,
                },
                "reference.amplitude",
            ),
            (
                Reference::SmoothStep {
                    start: 0.0,
                    duration: 0.0,
                    height: 1.0,
                    offset: 0.0,
                },
                "reference.duration",
            ),
            (
                Reference::Polynomial {
                    coefficients: vec![],
                },
                "reference.coefficients",
            ),
            (
                Reference::Polynomial {
                    coefficients: vec![1.0, f64::INFINITY],
                },
                "reference.coefficients[1]",
            ),
        ];
        for (r, field) in cases {
            let mut s = Scenario::paper();
            s.reference = r;
            assert_eq!(s.build().unwrap_err().field, field);
        }
    }
}
