//! The built-in scenarios: the paper's experiment and the same with its uncertainty box.

use super::*;

/// The built-in paper scenario's position accuracy [m] (`[simulation] tolerance`).
pub const PAPER_TOLERANCE: f64 = 3e-11;

impl Scenario {
    /// The paper scenario: the EHA with the default physical set and the +-0.05 V dead-zone, the
    /// paper's gains (gamma = 15, K0 = 2.7, published L), Ts = 1 ms with ZOH, the plant integrated
    /// by RK4 with its substeps chosen to [`PAPER_TOLERANCE`] (RK4 x 10 without the tolerance),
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
                gamma: Some(15.0),
                k0: Some(2.7),
                b_sign: Some(1.0),
                observer_gains: Some(vec![400.0, 6.0e4, 4.0e6, 1.0e8]),
                discretization: DiscretizationName::Zoh,
                u_max: Some(10.0),
                u_min: Some(-10.0),
                ..Default::default()
            },
            reference: Reference::paper(),
            simulation: SimulationSection {
                ts: 1e-3,
                duration: 60.0,
                // RK4 at 3e-11 m keeps every printed digit of the metrics. The exponential
                // integrator (ETD2RK) runs this scenario alone faster (2.2 ms against 6 ms), but
                // `madrc compare`'s unstable cells, limit cycles at the valve limit, cost it 15
                // times RK4's work: 34 s against 2.2 s for the whole comparison
                // (docs/BENCHMARKS.md).
                integrator: IntegratorName::Rk4,
                substeps: 10,
                tolerance: Some(PAPER_TOLERANCE),
                relative_tolerance: default_relative_tolerance(),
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
        // A Monte Carlo's metrics are compared to 1e-6 relative, not printed to seven digits:
        // 1e-9 m, by ETD3RK, whose one step a sample is within about 1e-12 m. The total
        // variation of u sees the position's error about 1e7 times over (docs/BENCHMARKS.md);
        // ETD2RK would need four substeps for it.
        s.simulation.integrator = IntegratorName::Exponential3;
        s.simulation.tolerance = Some(1e-9);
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
