//! How `madrc certify`'s cost grows with the plant order (1 to 4) and the box's width: for each
//! order a modified ADRC designed for the nominal plant (the practical search of `madrc design`),
//! then its proof over boxes of a_i and b +-w about the nominal plant. Prints a table (the figures
//! of docs/BENCHMARKS.md, "certify").
//!
//!     cargo run --release -p madrc --example certify_scaling

use madrc::analysis::robust::{
    practical_design, Interval, ParameterBox, PlantPoint, PracticalOptions,
};
use madrc::certify::{certify, ControllerMatrices, Options, Params};
use madrc::control::controller::AnyMadrc;
use madrc::control::family::Built;
use madrc::scenario::Scenario;
use std::time::Instant;

fn main() {
    let ts = 1e-3;
    let paper = Scenario::paper().build().expect("the built-in scenario");
    println!("order  width  verdict         rho          sub-boxes  time [s]");
    for n in 1..=4usize {
        // Nominal plant: poles at -10, -30, -60, -100 (the first n), b = 100.
        let poles = [10.0, 30.0, 60.0, 100.0];
        let mut c = vec![1.0];
        for p in &poles[..n] {
            let mut next = vec![0.0; c.len() + 1];
            for (i, ci) in c.iter().enumerate() {
                next[i] += ci * p;
                next[i + 1] += ci;
            }
            c = next;
        }
        let a: Vec<f64> = c[..n].to_vec();
        let nominal = PlantPoint {
            a: a.clone(),
            b: 100.0,
        };
        let bx = |w: f64| ParameterBox {
            a: a.iter()
                .map(|&x| Interval {
                    lo: x * (1.0 - w),
                    hi: x * (1.0 + w),
                    distribution: Default::default(),
                })
                .collect(),
            b: Interval {
                lo: 100.0 * (1.0 - w),
                hi: 100.0 * (1.0 + w),
                distribution: Default::default(),
            },
        };
        let mut base = paper.controller.clone();
        base.order = n;
        base.limits = Default::default();
        let design = practical_design(
            &nominal,
            &bx(0.2),
            &base,
            &paper.reference,
            5.0,
            &PracticalOptions {
                ts,
                sigma: 1.0,
                grid: 3,
            },
            &[],
        );
        let Some(d) = design else {
            println!("{n}      -      no practical design found");
            continue;
        };
        let mut spec = base.clone();
        spec.gamma = d.gamma;
        spec.k0 = d.k0;
        spec.observer = madrc::control::controller::Observer::Bandwidth(d.w0);
        let ctrl = ControllerMatrices::of(&Built::Madrc(
            AnyMadrc::<f64>::build(&spec, ts).expect("a design"),
        ));
        for w in [0.05, 0.1, 0.2] {
            let b = bx(w);
            let mut bounds: Vec<[f64; 2]> = b.a.iter().map(|i| [i.lo, i.hi]).collect();
            bounds.push([b.b.lo, b.b.hi]);
            let t = Instant::now();
            let o = certify(
                &ctrl,
                &Params::Plant { order: n },
                &bounds,
                ts,
                &Options::default(),
            )
            .expect("a valid problem");
            println!(
                "{n}      {:<5}  {:<14}  {:<11.8}  {:>9}  {:>8.3}",
                format!("{:.0}%", 100.0 * w),
                o.verdict.name(),
                o.rho,
                o.boxes,
                t.elapsed().as_secs_f64()
            );
        }
    }
}
