//! `[simulation] tolerance`: the exponential integrator (the paper scenarios' default) and RK4
//! with their substeps chosen to meet a position accuracy.

use madrc::scenario::Scenario;
use madrc::solve::sim::Sample;

fn run(s: &Scenario) -> (Vec<Sample>, madrc::solve::integrate::Stats) {
    let m = s.build().expect("valid");
    let mut v = Vec::new();
    let o = m.run(|x| v.push(*x)).expect("runs");
    (v, o.integrator)
}

fn max_dy(a: &[Sample], b: &[Sample]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p.y - q.y).abs())
        .fold(0.0, f64::max)
}

/// The paper scenario at 1e-9 m: within 1e-9 m of RK4 x 10 everywhere, with far less work, and
/// an estimate that covers the error it reports.
#[test]
fn paper_scenario_meets_the_tolerance_against_rk4_x10() {
    let mut reference = Scenario::paper();
    reference.simulation.integrator = madrc::scenario::IntegratorName::Rk4;
    reference.simulation.tolerance = None;
    let (want, w) = run(&reference);
    let mut s = Scenario::paper();
    s.simulation.integrator = madrc::scenario::IntegratorName::Exponential;
    s.simulation.tolerance = Some(1e-9);
    // The position tolerance alone (the relative part, 1e-6 of e_rms = 2.2e-11 m, is tighter
    // here than 1e-9 m and looser than 1e-11 m).
    s.simulation.relative_tolerance = 0.0;
    let (got, st) = run(&s);
    assert_eq!(got.len(), want.len());
    let d = max_dy(&got, &want);
    assert!(d <= 1e-9, "max |y - y_rk4x10| = {d:e} m");
    assert!(st.error_estimate <= 1e-9, "{}", st.error_estimate);
    assert_eq!(st.kernel, "etd2rk");
    // The estimate covers the error (3.0e-11 m against 1.3e-11 m measured).
    assert!(st.error_estimate >= d, "{} < {d:e}", st.error_estimate);
    // Tighter: the substeps rise where needed, and the error and its estimate stay within.
    s.simulation.tolerance = Some(1e-11);
    let (tight, stt) = run(&s);
    let d = max_dy(&tight, &want);
    assert!(d <= 1e-11, "at 1e-11 m: max |y - y_rk4x10| = {d:e} m");
    assert!(
        stt.error_estimate >= d && stt.error_estimate <= 1e-11,
        "{stt:?}"
    );
    assert!(stt.substeps > 1 || stt.rejected > 0, "{stt:?}");
    assert!(
        st.rhs_evals * 3 < w.rhs_evals,
        "{} vs {}",
        st.rhs_evals,
        w.rhs_evals
    );
    assert_eq!(w.error_estimate, 0.0);
    assert_eq!((st.tolerance, st.tolerance_met()), (1e-9, Some(true)));
    assert_eq!(w.tolerance_met(), None);
}

/// A tolerance below what rounding allows is said to be missed, not met in silence, and does
/// not send the substeps to their cap. On 2 s of the paper scenario ETD2RK's error falls as h^2
/// up to 64 substeps (3.1e-15 m against RK4 x 64) and rises again with more (1.2e-14 m at
/// 1024): rounding. The rounding floor grows with the substeps, so 1e-14 m stops at a few
/// substeps (it took 4096, 4000 times the work, while the floor stayed fixed) and says it
/// missed.
#[test]
fn a_tolerance_below_rounding_is_reported_as_missed() {
    let mut s = Scenario::paper();
    s.simulation.integrator = madrc::scenario::IntegratorName::Exponential;
    s.simulation.duration = 2.0;
    s.simulation.tolerance = Some(1e-14);
    s.simulation.relative_tolerance = 0.0;
    let (_, st) = run(&s);
    assert_eq!(st.tolerance, 1e-14);
    assert!(st.error_estimate > 1e-14, "{st:?}");
    assert_eq!(st.tolerance_met(), Some(false));
    assert!(st.substeps <= 16 && st.steps < 20 * 2000, "{st:?}");
    // The same 2 s at the default tolerance: met.
    s.simulation.tolerance = Some(3e-11);
    assert_eq!(run(&s).1.tolerance_met(), Some(true));
}

/// While the substeps stay at their start (1), the result is RK4 x 1's, bit for bit: the check
/// intervals' finer results are discarded.
#[test]
fn a_loose_tolerance_is_rk4_x1_bit_for_bit() {
    let mut one = Scenario::paper();
    one.simulation.integrator = madrc::scenario::IntegratorName::Rk4;
    one.simulation.tolerance = None;
    one.simulation.substeps = 1;
    one.simulation.duration = 5.0;
    let (want, _) = run(&one);
    let mut s = one.clone();
    s.simulation.tolerance = Some(1e-3);
    let (got, st) = run(&s);
    assert_eq!(st.rejected, 0);
    assert_eq!(st.substeps, 1);
    assert!(got.iter().zip(&want).all(|(a, b)| a == b));
    // 5000 intervals of 1 step, plus the finer pair on each checked one: the first, then gaps
    // of 2, 4, .., 64 (the substeps never change), i.e. at 0, 2, 6, 14, 30, 62, 126, 190, ..,
    // and, between those, where the held input moved by more than a quarter of its largest
    // |v| since the last check (the command's first rise from rest, here).
    let (mut checks, mut k, mut gap) = (0u64, 0u64, 1u64);
    while k < 5000 {
        checks += 1;
        gap = (2 * gap).min(madrc::solve::integrate::CHECK_EVERY);
        k += gap;
    }
    assert_eq!(checks, 6 + (5000 - 126u64).div_ceil(64));
    assert!(st.checks >= checks && st.checks < checks + 20, "{st:?}");
    assert_eq!(st.rhs_evals, 4 * 5000 + 8 * st.checks);
}

/// A tight tolerance raises the substeps, and the run converges: halving the tolerance moves y
/// by less than the tolerance.
#[test]
fn tight_tolerances_raise_the_substeps_and_converge() {
    let mut s = Scenario::paper();
    s.simulation.integrator = madrc::scenario::IntegratorName::Exponential;
    s.simulation.duration = 5.0;
    s.simulation.tolerance = Some(1e-14);
    s.simulation.relative_tolerance = 0.0;
    let (a, sa) = run(&s);
    s.simulation.tolerance = Some(5e-15);
    let (b, _) = run(&s);
    assert!(sa.substeps >= 2 || sa.rejected > 0, "{sa:?}");
    let d = max_dy(&a, &b);
    assert!(d < 1e-14, "{d:e}");
}

#[test]
fn tolerance_is_validated() {
    for bad in [0.0, -1e-9, 1e-20, 2.0, f64::NAN] {
        let mut s = Scenario::paper();
        s.simulation.tolerance = Some(bad);
        let e = s.build().expect_err("refused");
        assert_eq!(e.field, "simulation.tolerance", "{bad}");
    }
    let mut s = Scenario::paper();
    s.simulation.integrator = madrc::scenario::IntegratorName::Dopri5;
    s.simulation.tolerance = Some(1e-9);
    assert_eq!(
        s.build().expect_err("refused").field,
        "simulation.tolerance"
    );
}

/// The built-in paper scenario's default tolerance keeps every digit `madrc simulate` prints
/// (six significant, `human::sig`) of every metric equal to RK4 x 10's, with RK4 to that
/// tolerance.
#[test]
fn the_default_keeps_every_printed_digit() {
    let s = Scenario::paper();
    assert_eq!(
        s.simulation.tolerance,
        Some(madrc::scenario::builtin::PAPER_TOLERANCE)
    );
    let mut r = s.clone();
    r.simulation.integrator = madrc::scenario::IntegratorName::Rk4;
    r.simulation.tolerance = None;
    let run = |s: &Scenario| s.build().unwrap().run(|_| {}).unwrap();
    let (got, want) = (run(&s), run(&r));
    assert_eq!(got.integrator.kernel, "rk4");
    for name in madrc::study::sweep::METRICS.split(", ") {
        let shown = |o: &madrc::solve::sim::Outcome| {
            madrc::base::text::sig(madrc::study::sweep::metric(&o.metrics, name).unwrap(), 6)
        };
        assert_eq!(shown(&got), shown(&want), "{name}");
    }
    // The comparison sees a digit: ETD2RK at 1e-9 m prints total_variation_u (9.69248504 V)
    // as 9.69248 against 9.69249.
    let mut loose = s.clone();
    loose.simulation.integrator = madrc::scenario::IntegratorName::Exponential;
    loose.simulation.tolerance = Some(1e-9);
    let l = run(&loose);
    assert_ne!(
        madrc::base::text::sig(l.metrics.total_variation_u, 6),
        madrc::base::text::sig(want.metrics.total_variation_u, 6),
        "ETD2RK at 1e-9 m keeps every digit: the comparison is blind"
    );
}

/// One of `madrc compare`'s b-sweep cells: the paper's design plant with the true b, the
/// comparison's candidate `c`, run for `duration` [s] by `integrator` (a tolerance, or fixed
/// substeps when `tolerance` is `None`). Returns the RMS error [m] and the work.
fn cell(
    b: f64,
    c: &madrc::study::compare::Candidate,
    duration: f64,
    integrator: madrc::scenario::IntegratorName,
    tolerance: Option<f64>,
    relative: f64,
    substeps: usize,
) -> (f64, madrc::solve::integrate::Stats) {
    let mut s = Scenario::paper();
    s.simulation.duration = duration;
    s.simulation.integrator = integrator;
    s.simulation.tolerance = tolerance;
    s.simulation.relative_tolerance = relative;
    s.simulation.substeps = substeps;
    let m = s.build().expect("valid");
    let ctrl = madrc::study::compare::candidate(&m, c).expect("built");
    let plant = m.plant.with_b(b);
    let o = madrc::solve::sim::simulate(&plant, &ctrl, &m.reference, &m.settings, &m.x0, |_| {})
        .expect("runs");
    (o.metrics.rms_error, o.integrator)
}

/// A loop in a limit cycle at the valve limit (the LADRC with b0 = b/4 on b = 1000, ten times
/// the design's, 6 s): its position drifts in phase by every error left, so 3e-11 m over the
/// run took every kernel to MAX_SUBSTEPS (45 M right-hand sides for ETD2RK, 190 times RK4 x
/// 10's, and still missed). The relative part asks 1e-6 of the RMS error instead: each
/// kernel's RMS is within 1e-5 of RK4 x 256's, with RK4 at 4.5 times RK4 x 10's work, ETD3RK
/// at 15 and ETD2RK at 146 (second order in the valve-flow root, which swings here within
/// each interval: its floor, docs/BENCHMARKS.md).
#[test]
fn a_limit_cycle_is_held_to_its_metrics_not_its_phase() {
    use madrc::scenario::IntegratorName as I;
    let c = madrc::study::compare::Candidate::Ladrc(0.25);
    let (want, _) = cell(1000.0, &c, 6.0, I::Rk4, None, 0.0, 256);
    let (_, rk4x10) = cell(1000.0, &c, 6.0, I::Rk4, None, 0.0, 10);
    for (integrator, most) in [(I::Exponential, 170), (I::Exponential3, 20), (I::Rk4, 20)] {
        let (got, st) = cell(1000.0, &c, 6.0, integrator, Some(3e-11), 1e-6, 10);
        let rel = (got - want).abs() / want;
        assert!(rel < 1e-5, "{integrator:?}: {got} against {want}");
        // Met, or overspent by the onset's burst and then held to the rate (RK4 here: 1.6e-9
        // m against 1.06e-9 m, and said so).
        assert!(
            st.error_estimate < 2.0 * st.tolerance,
            "{integrator:?}: {st:?}"
        );
        assert!(st.tolerance > 1e-10, "{st:?}");
        assert!(
            st.rhs_evals < most * rk4x10.rhs_evals,
            "{integrator:?}: {} against RK4 x 10's {}",
            st.rhs_evals,
            rk4x10.rhs_evals
        );
    }
}

/// A tolerance a burst has overspent (the same limit cycle, position alone, 1.2e-6 m): the
/// rest of the run keeps to the tolerance's rate. Every later check used to double the
/// substeps, up to MAX_SUBSTEPS for the remaining 5.7 s (45 M right-hand sides), which cannot
/// take back an error already made.
#[test]
fn an_overspent_budget_keeps_to_the_rate() {
    use madrc::scenario::IntegratorName as I;
    let c = madrc::study::compare::Candidate::Ladrc(0.25);
    let (_, st) = cell(1000.0, &c, 6.0, I::Exponential, Some(1.2e-6), 0.0, 10);
    assert!(st.rhs_evals < 1_000_000, "{st:?}");
    assert!(st.error_estimate < 2.0 * 1.2e-6, "{st:?}");
}

/// The onset of a limit cycle between two checks 64 intervals apart (the LADRC with b0 = b/4 on
/// b = 125.9, 60 s): checked where the held input moves by more than a quarter of its largest
/// |v|, every kernel's RMS error is within 1e-5 of RK4 x 256's. Checked on the schedule alone,
/// ETD3RK's was 1.1e-4 off, with an estimate that said it had met the tolerance.
#[test]
fn a_burst_between_checks_is_checked() {
    use madrc::scenario::IntegratorName as I;
    let c = madrc::study::compare::Candidate::Ladrc(0.25);
    let b = 125.892_541_179_416_75;
    let (want, _) = cell(b, &c, 60.0, I::Rk4, None, 0.0, 256);
    for integrator in [I::Exponential, I::Exponential3, I::Rk4] {
        let (got, st) = cell(b, &c, 60.0, integrator, Some(3e-11), 1e-6, 10);
        let rel = (got - want).abs() / want;
        assert!(rel < 1e-5, "{integrator:?}: {got} against {want}: {st:?}");
    }
}

/// A valve chattering between its limits: the fair comparison's tuned LADRC (w_c 605, w_o 231
/// rad/s, b0 568) amplifies the sensor's noise (2e-6 m rms, 1e-6 m steps) into +-10 V swings
/// every few samples. Each swing moved the input by its whole range, so every other interval
/// was checked (23 448 checks in 30 000 intervals, 1.9 times RK4 x 10's work); with the ends of
/// the swing remembered as checked, the periodic checks remain. The RMS keeps to RK4 x 40's.
#[test]
fn a_chattering_valve_is_not_checked_at_every_swing() {
    use madrc::scenario::IntegratorName as I;
    use madrc::study::tune::{Design, Family};
    let run = |integrator: I, tolerance: Option<f64>, substeps: usize| {
        let mut s = Scenario::paper();
        s.simulation.duration = 10.0;
        s.simulation.integrator = integrator;
        s.simulation.tolerance = tolerance;
        s.simulation.relative_tolerance = 0.0;
        s.simulation.substeps = substeps;
        s.measurement.noise_std = 2e-6;
        s.measurement.quantization = 1e-6;
        s.measurement.seed = 7;
        let m = s.build().expect("valid");
        let d = Design {
            family: Family::Ladrc,
            gains: vec![604.6, 230.5, 567.6],
        };
        let c = d.build(&m).expect("built");
        let o = madrc::solve::sim::simulate(&m.plant, &c, &m.reference, &m.settings, &m.x0, |_| {})
            .expect("runs");
        (o.metrics, o.integrator)
    };
    let (want, _) = run(I::Rk4, None, 40);
    let (_, x10) = run(I::Rk4, None, 10);
    let (got, st) = run(I::Rk4, Some(1e-9), 10);
    assert!(
        want.max_abs_u >= 9.99,
        "the valve does not reach its limit: {want:?}"
    );
    let rel = (got.rms_error - want.rms_error).abs() / want.rms_error;
    assert!(rel < 1e-6, "{} against {}", got.rms_error, want.rms_error);
    assert!(st.checks * 4 < 10_000, "{st:?}");
    assert!(
        st.rhs_evals < x10.rhs_evals * 3 / 2,
        "{} against {}",
        st.rhs_evals,
        x10.rhs_evals
    );
}
