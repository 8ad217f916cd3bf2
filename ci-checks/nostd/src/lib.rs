//! Freestanding use of madrc-core: a `staticlib` is a final artifact, so it must supply the panic
//! handler itself and fails to build (duplicate `panic_impl`) if anything pulled in std.
#![no_std]

use madrc_core::{Discretization, Limits, MadrcConfig, MadrcState, ObserverGains};

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    loop {}
}

/// Builds the paper's design in f32 (as a microcontroller would) and returns u after `n` samples
/// at y = 1 mm, y* = 0; NaN if the design is refused.
#[no_mangle]
pub extern "C" fn madrc_demo(n: u32) -> f32 {
    let design = MadrcConfig::<3, 4> {
        gamma: 15.0,
        k0: 2.7,
        b_sign: 1.0,
        observer: ObserverGains::Bandwidth { w0: 100.0 },
        limits: Limits::symmetric(10.0),
        discretization: Discretization::ZeroOrderHold,
    }
    .try_build::<f32>(1e-3);
    match design {
        Ok(d) => {
            let mut s = MadrcState::default();
            let mut u = 0.0;
            for _ in 0..n {
                u = d.step(&mut s, 0.001, 0.0).u;
            }
            u
        }
        Err(_) => f32::NAN,
    }
}
