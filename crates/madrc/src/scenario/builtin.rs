//! The built-in scenarios: the paper's experiment and the same with its uncertainty box.

use super::*;

impl Scenario {
    /// The paper scenario: the EHA with the default physical set and the +-0.05 V dead-zone, the
    /// paper's gains (gamma = 15, K0 = 2.7, published L), Ts = 1 ms with ZOH, RK4 with 10 substeps,
    /// eq. (57) for 60 s from rest. The +-10 V valve limit is set; it is never reached.
    pub fn paper() -> Self {
        Scenario {
            plant: PlantSection {
                order: 3,
                a: None,
                b: None,
                b_law: Some(GainLawName::ValveFlow),
                initial_state: Some(vec![0.0; 3]),
                dead_zone: Some(DeadZone::paper()),
                eha: Some(EhaPhysical::default()),
                disturbance: Vec::new(),
                fmu: None,
                valve_cylinder: None,
            },
            controller: ControllerSection {
                gamma: 15.0,
                k0: 2.7,
                b_sign: 1.0,
                w0: None,
                observer_gains: Some(vec![400.0, 6.0e4, 4.0e6, 1.0e8]),
                discretization: DiscretizationName::Zoh,
                u_max: Some(10.0),
                u_min: Some(-10.0),
                rate_max: None,
            },
            reference: Reference::paper(),
            simulation: SimulationSection {
                ts: 1e-3,
                duration: 60.0,
                integrator: IntegratorName::Rk4,
                substeps: 10,
                tolerance: Some(1e-9),
                rtol: default_rtol(),
                atol: default_atol(),
                divergence_bound: default_bound(),
                precision: Precision::F64,
            },
            measurement: MeasurementSection::default(),
            uncertainty: None,
            faults: None,
        }
    }

    /// The paper scenario with `[uncertainty]`: each a_i within +-20 % and b in [50, 200]
    /// (log-uniform), as used for robust analysis and Monte Carlo.
    pub fn paper_uncertain() -> Self {
        let mut s = Self::paper();
        let a = EhaPhysical::default().coefficients();
        s.uncertainty = Some(UncertaintySection {
            a: Some(
                a.iter()
                    .map(|&x| Interval {
                        lo: 0.8 * x,
                        hi: 1.2 * x,
                        distribution: Distribution::Uniform,
                    })
                    .collect(),
            ),
            b: Some(Interval {
                lo: 50.0,
                hi: 200.0,
                distribution: Distribution::LogUniform,
            }),
            ..UncertaintySection::default()
        });
        s
    }
}
