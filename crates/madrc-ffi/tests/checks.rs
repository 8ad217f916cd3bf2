//! The C functions called from Rust: refused pointers, sizes and lengths, every status named,
//! the state round trip, and the same commands as the library's controller.

use madrc_ffi::*;
use std::ffi::CStr;
use std::ptr;

fn paper_config() -> MadrcConfig {
    let mut c = madrc_config_default();
    c.order = 3;
    c.gamma = 15.0;
    c.k0 = 2.7;
    c.observer_gains[..4].copy_from_slice(&[400.0, 6e4, 4e6, 1e8]);
    c.ts = 1e-3;
    c.u_min = -10.0;
    c.u_max = 10.0;
    c
}

fn field() -> String {
    // SAFETY: madrc_last_error_field returns a NUL-terminated thread-local buffer.
    unsafe { CStr::from_ptr(madrc_last_error_field()) }
        .to_string_lossy()
        .into_owned()
}

fn message() -> String {
    // SAFETY: as above.
    unsafe { CStr::from_ptr(madrc_last_error()) }
        .to_string_lossy()
        .into_owned()
}

fn new(cfg: &MadrcConfig) -> (MadrcStatus, *mut MadrcController) {
    let mut c = ptr::null_mut();
    // SAFETY: valid pointers.
    (unsafe { madrc_controller_new(cfg, &mut c) }, c)
}

#[test]
fn bad_configurations_name_their_field() {
    type Change = fn(&mut MadrcConfig);
    let cases: Vec<(Change, &str)> = vec![
        (|c| c.order = 0, "order"),
        (|c| c.order = 9, "order"),
        (|c| c.gamma = -1.0, "gamma"),
        (|c| c.k0 = f64::NAN, "k0"),
        (|c| c.b_sign = 0.5, "b_sign"),
        (|c| c.w0 = -3.0, "w0"),
        (|c| c.ts = 0.0, "ts"),
        (|c| c.u_min = 20.0, "u_max"),
        (|c| c.rate_max = 0.0, "rate_max"),
        (|c| c.discretization = 7, "discretization"),
        (|c| c.observer_gains[0] = f64::INFINITY, "observer_gains"),
    ];
    for (change, name) in cases {
        let mut cfg = paper_config();
        change(&mut cfg);
        let (s, c) = new(&cfg);
        assert_eq!(s, MadrcStatus::InvalidConfig, "{name}");
        assert!(c.is_null());
        assert_eq!(field(), name, "{}", message());
        assert!(message().contains(name), "{}", message());
    }
    let (s, c) = new(&paper_config());
    assert_eq!(s, MadrcStatus::Ok);
    assert_eq!(message(), "");
    // SAFETY: c is a live heap controller.
    assert_eq!(unsafe { madrc_controller_free(c) }, MadrcStatus::Ok);
}

#[test]
fn pointers_sizes_and_handles_are_checked() {
    let cfg = paper_config();
    let mut out = MadrcOutput::default();
    // SAFETY: every pointer below is null, valid, or deliberately foreign but readable.
    unsafe {
        assert_eq!(
            madrc_controller_new(ptr::null(), &mut ptr::null_mut()),
            MadrcStatus::NullPointer
        );
        assert_eq!(field(), "config");
        assert_eq!(
            madrc_controller_step(ptr::null_mut(), 0.0, 0.0, &mut out),
            MadrcStatus::NullPointer
        );
        // Foreign memory of the right size and alignment: refused by its tag.
        let mut junk = vec![0u64; madrc_controller_size() / 8 + 1];
        let p = junk.as_mut_ptr().cast::<MadrcController>();
        assert_eq!(
            madrc_controller_step(p, 0.0, 0.0, &mut out),
            MadrcStatus::BadHandle
        );
        // Caller memory: too small, misaligned, then right.
        let mut mem = vec![0u64; madrc_controller_size() / 8 + 2];
        let mut c = ptr::null_mut();
        let base = mem.as_mut_ptr().cast::<u8>();
        assert_eq!(
            madrc_controller_init(&cfg, base.cast(), 8, &mut c),
            MadrcStatus::BufferTooSmall
        );
        assert_eq!(field(), "size");
        assert_eq!(
            madrc_controller_init(&cfg, base.add(1).cast(), madrc_controller_size(), &mut c),
            MadrcStatus::Misaligned
        );
        assert_eq!(
            madrc_controller_init(&cfg, base.cast(), madrc_controller_size(), &mut c),
            MadrcStatus::Ok
        );
        assert_eq!(c.cast::<u8>(), base);
        assert_eq!(
            madrc_controller_step(c, 0.0, 1e-3, ptr::null_mut()),
            MadrcStatus::NullPointer
        );
        assert_eq!(
            madrc_controller_step(c, 0.0, 1e-3, &mut out),
            MadrcStatus::Ok
        );
        assert_eq!(madrc_controller_free(c), MadrcStatus::BadHandle);
        // Freeing NULL does nothing, as free(3).
        assert_eq!(madrc_controller_free(ptr::null_mut()), MadrcStatus::Ok);
    }
    assert_eq!(madrc_controller_align() % 8, 0);
    assert!(madrc_controller_size() >= 8);
}

#[test]
fn state_round_trip_and_lengths() {
    let (_, a) = new(&paper_config());
    let (_, b) = new(&paper_config());
    let mut out_a = MadrcOutput::default();
    let mut out_b = MadrcOutput::default();
    // SAFETY: a and b are live heap controllers; buffers have the lengths passed.
    unsafe {
        for k in 0..200 {
            madrc_controller_step(a, 1e-5 * k as f64, 1e-3, &mut out_a);
        }
        let mut len = 0usize;
        assert_eq!(madrc_controller_state_len(a, &mut len), MadrcStatus::Ok);
        assert_eq!(len, 8);
        let mut st = vec![0.0; len];
        assert_eq!(
            madrc_controller_get_state(a, st.as_mut_ptr(), 7),
            MadrcStatus::BadLength
        );
        assert_eq!(
            madrc_controller_get_state(a, st.as_mut_ptr(), len),
            MadrcStatus::Ok
        );
        assert_eq!(
            madrc_controller_set_state(b, st.as_ptr(), len),
            MadrcStatus::Ok
        );
        for k in 0..100 {
            madrc_controller_step(a, 2e-3 + 1e-6 * k as f64, 1e-3, &mut out_a);
            madrc_controller_step(b, 2e-3 + 1e-6 * k as f64, 1e-3, &mut out_b);
            assert_eq!(out_a, out_b);
        }
        st[3] = f64::NAN;
        assert_eq!(
            madrc_controller_set_state(b, st.as_ptr(), len),
            MadrcStatus::BadLength
        );
        assert_eq!(field(), "buf");
        let mut l = [0.0; 4];
        assert_eq!(
            madrc_controller_observer_gains(a, l.as_mut_ptr(), 4),
            MadrcStatus::Ok
        );
        assert_eq!(l, [400.0, 6e4, 4e6, 1e8]);
        assert_eq!(madrc_controller_reset(a), MadrcStatus::Ok);
        assert_eq!(
            madrc_controller_get_state(a, st.as_mut_ptr(), len),
            MadrcStatus::Ok
        );
        assert!(st.iter().all(|x| *x == 0.0));
        madrc_controller_free(a);
        madrc_controller_free(b);
    }
}

#[test]
fn every_status_has_its_name() {
    for (s, name) in [
        (MadrcStatus::Ok, "MADRC_STATUS_OK"),
        (MadrcStatus::NullPointer, "MADRC_STATUS_NULL_POINTER"),
        (MadrcStatus::InvalidConfig, "MADRC_STATUS_INVALID_CONFIG"),
        (MadrcStatus::BufferTooSmall, "MADRC_STATUS_BUFFER_TOO_SMALL"),
        (MadrcStatus::Misaligned, "MADRC_STATUS_MISALIGNED"),
        (MadrcStatus::BadLength, "MADRC_STATUS_BAD_LENGTH"),
        (MadrcStatus::BadHandle, "MADRC_STATUS_BAD_HANDLE"),
        (MadrcStatus::Panic, "MADRC_STATUS_PANIC"),
        (MadrcStatus::NonFinite, "MADRC_STATUS_NON_FINITE"),
    ] {
        // SAFETY: a static NUL-terminated string.
        let got = unsafe { CStr::from_ptr(madrc_status_name(s as i32)) };
        assert_eq!(got.to_str().unwrap(), name);
    }
    // SAFETY: as above.
    let unknown = unsafe { CStr::from_ptr(madrc_status_name(99)) };
    assert_eq!(unknown.to_str().unwrap(), "MADRC_STATUS_UNKNOWN");
}

#[test]
fn the_same_commands_as_the_librarys_controller() {
    let spec = madrc::scenario::Scenario::paper()
        .build()
        .expect("valid")
        .controller;
    let lib = madrc::control::controller::AnyMadrc::<f64>::build(&spec, 1e-3).expect("builds");
    let mut st = lib.new_state();
    let (_, c) = new(&paper_config());
    let mut out = MadrcOutput::default();
    for k in 0..2000 {
        let y = 1e-3 * (k as f64 * 0.01).sin();
        let r = lib.step(&mut st, y, 0.0);
        // SAFETY: c is a live controller.
        unsafe { madrc_controller_step(c, y, 0.0, &mut out) };
        assert_eq!(out.u.to_bits(), r.u.to_bits());
        assert_eq!(out.omega_hat.to_bits(), r.omega_hat.to_bits());
    }
    // SAFETY: c is a live controller not used afterwards.
    unsafe { madrc_controller_free(c) };
}

/// A freed controller is refused (BAD_HANDLE), a second free too, as long as its memory has not
/// been reused: the tag is cleared by a volatile write (a plain store was removed as dead).
#[test]
fn use_after_free_and_double_free_are_detected() {
    let (st, c) = new(&paper_config());
    assert_eq!(st, MadrcStatus::Ok);
    let mut out = MadrcOutput::default();
    // SAFETY: c is live.
    assert_eq!(unsafe { madrc_controller_free(c) }, MadrcStatus::Ok);
    // SAFETY: deliberately a freed pointer: what the header says is detected until reuse.
    assert_eq!(
        unsafe { madrc_controller_step(c, 0.0, 0.0, &mut out) },
        MadrcStatus::BadHandle
    );
    assert!(message().contains("not a live controller"), "{}", message());
    // SAFETY: as above; the second free must not reach the allocator.
    assert_eq!(unsafe { madrc_controller_free(c) }, MadrcStatus::BadHandle);
}

/// Designs whose coefficients or discrete matrices overflow are refused; a step that produces a
/// non-finite value says so (NON_FINITE), never OK with u = -inf.
#[test]
fn overflowing_designs_are_refused_and_non_finite_steps_reported() {
    let mut cfg = paper_config();
    cfg.k0 = 1e308;
    let (st, _) = new(&cfg);
    assert_eq!(st, MadrcStatus::InvalidConfig);
    assert_eq!(field(), "k0");
    // Explicit observer gains of 1e99: accepted as coefficients, but the loop blows up.
    let mut cfg = paper_config();
    cfg.w0 = 0.0;
    cfg.observer_gains = [1e99; 9];
    cfg.discretization = MADRC_DISCRETIZATION_EULER;
    cfg.u_min = f64::NEG_INFINITY;
    cfg.u_max = f64::INFINITY;
    let (st, c) = new(&cfg);
    assert_eq!(st, MadrcStatus::Ok, "{}", message());
    let mut out = MadrcOutput::default();
    let mut seen = None;
    for k in 0..1000 {
        // SAFETY: c is live; out is valid.
        let s = unsafe { madrc_controller_step(c, 1e-3 * k as f64, 0.0, &mut out) };
        if s != MadrcStatus::Ok {
            seen = Some((k, s));
            break;
        }
        assert!(
            out.u.is_finite() && out.z_hat.is_finite(),
            "OK with u = {}",
            out.u
        );
    }
    let (k, s) = seen.expect("the overflow is reported");
    assert_eq!(s, MadrcStatus::NonFinite, "at step {k}");
    assert!(
        message().contains("not finite") || message().contains("u = "),
        "{}",
        message()
    );
    // SAFETY: c is live.
    assert_eq!(unsafe { madrc_controller_reset(c) }, MadrcStatus::Ok);
    // SAFETY: c is live.
    assert_eq!(unsafe { madrc_controller_free(c) }, MadrcStatus::Ok);
}
