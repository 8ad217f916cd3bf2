//! `madrc codegen`: the scenario's modified ADRC as standalone C99 for firmware. Two files,
//! `PREFIX.h` and `PREFIX.c`: no heap, no stdio, no recursion, fixed-size arrays, every
//! coefficient of the discrete design baked in as a hexadecimal floating literal (exactly the
//! value madrc runs), and the step written in madrc-core's order of operations, so that the C
//! controller gives madrc's u bit for bit wherever the compiler does not contract a multiply and an
//! add into a fused multiply-add (ISO C mode, `-std=c99`, does not; see docs/EMBEDDED.md).
//!
//! ```
//! use madrc::io::codegen::{generate, Real};
//! use madrc::scenario::Scenario;
//!
//! let model = Scenario::paper().build().unwrap();
//! let code = generate(&model, Real::F64, "madrc_ctrl", "paper").unwrap();
//! assert!(code.header.contains("double madrc_ctrl_step(madrc_ctrl_state_t *s, double y, double y_ref);"));
//! assert!(code.source.contains("static const double BETA = 0x1.599999999999ap+1;")); // 2.7
//! ```

use crate::control::controller::AnyMadrc;
use crate::scenario::Model;
use madrc_core::any::DesignVisitor;
use madrc_core::Madrc;
use std::fmt::Write;

/// The arithmetic of the generated controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Real {
    /// `float`: madrc-core's f32 step (Cortex-M4F and other single-precision FPUs).
    F32,
    /// `double`: madrc-core's f64 step, as `madrc simulate` runs it.
    F64,
}

impl Real {
    fn c_type(self) -> &'static str {
        match self {
            Real::F32 => "float",
            Real::F64 => "double",
        }
    }
}

/// The two generated files.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Code {
    /// `PREFIX.h`: the state type and the four functions.
    pub header: String,
    /// `PREFIX.c`: the coefficients and the step.
    pub source: String,
}

/// A C identifier that is not reserved (`[A-Za-z][A-Za-z0-9_]*`, at most 40 characters).
pub fn check_prefix(prefix: &str) -> Result<(), String> {
    let ok = prefix.len() <= 40
        && prefix
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphabetic())
        && prefix
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_');
    if ok {
        Ok(())
    } else {
        Err(format!(
            "--prefix `{prefix}`: allowed a C identifier of at most 40 characters: a letter, then letters, digits or `_`"
        ))
    }
}

/// `x` as a C99 hexadecimal floating literal that reads back to exactly `x` (f64), or to exactly
/// `x as f32` with the `f` suffix. Infinite values are written with `HUGE_VAL`/`HUGE_VALF`.
///
/// Written here because Rust's formatting has no `%a`; the digits are the IEEE 754 fields.
pub fn hex_literal(x: f64, real: Real) -> String {
    let (neg, body) = match real {
        Real::F64 => {
            if x.is_infinite() {
                return if x > 0.0 { "HUGE_VAL" } else { "(-HUGE_VAL)" }.into();
            }
            let bits = x.to_bits();
            let exp = ((bits >> 52) & 0x7ff) as i32;
            let mant = bits & ((1u64 << 52) - 1);
            (bits >> 63 == 1, hex_body(exp, mant, 52, 1023))
        }
        Real::F32 => {
            let v = x as f32;
            if v.is_infinite() {
                return if v > 0.0 { "HUGE_VALF" } else { "(-HUGE_VALF)" }.into();
            }
            let bits = v.to_bits();
            let exp = ((bits >> 23) & 0xff) as i32;
            let mant = u64::from(bits & ((1u32 << 23) - 1)) << 1;
            (bits >> 31 == 1, hex_body(exp, mant, 24, 127) + "f")
        }
    };
    if neg {
        format!("-{body}")
    } else {
        body
    }
}

/// `0x1.MMMMp+E` (or `0x0.MMMMp-E` for a subnormal, `0x0p+0` for zero) from the biased exponent
/// and a mantissa of `bits` bits (a multiple of 4).
fn hex_body(exp: i32, mant: u64, bits: u32, bias: i32) -> String {
    if exp == 0 && mant == 0 {
        return "0x0p+0".into();
    }
    let digits = (bits / 4) as usize;
    let mut m = format!("{mant:0digits$x}");
    while m.ends_with('0') {
        m.pop();
    }
    let (lead, e) = if exp == 0 {
        (0, 1 - bias)
    } else {
        (1, exp - bias)
    };
    let frac = if m.is_empty() {
        String::new()
    } else {
        format!(".{m}")
    };
    format!("0x{lead}{frac}p{e:+}")
}

/// The C files of `model`'s modified ADRC in `real` arithmetic, named `prefix`; `scenario` names
/// the scenario in the comment block. Refused with a message for a family other than the
/// modified ADRC and for a bad prefix.
pub fn generate(model: &Model, real: Real, prefix: &str, scenario: &str) -> Result<Code, String> {
    check_prefix(prefix)?;
    // The scenario's name goes into a C comment: it must not end it.
    let scenario = scenario.replace("*/", "* /");
    if model.family() != crate::control::family::Family::Madrc {
        return Err(format!(
            "controller.family = \"{}\": allowed \"madrc\" (codegen writes the modified ADRC; LADRC and PID are not generated)",
            model.family().name()
        ));
    }
    let spec = model.madrc("codegen")?;
    let ts = model.settings.ts;
    let comment = format!(
        "/* {prefix}: the modified ADRC of scenario `{scenario}`, generated by madrc {version}\n\
         * (`madrc codegen`). Plain C99: no heap, no stdio, no recursion.\n\
         * Design: order n = {n}, gamma = {gamma} rad/s, K0 = {k0}, b_sign = {bs}, observer {obs},\n\
         * Ts = {ts} s, {disc} discretisation, u in [{umin}, {umax}] V, |u_dot| <= {rate} V/s;\n\
         * arithmetic: {ty}. Every coefficient is the value madrc runs, as a hexadecimal literal.\n\
         * Call {prefix}_step once per sample; hold the returned u [V] until the next. */\n",
        version = env!("CARGO_PKG_VERSION"),
        n = spec.order,
        gamma = spec.gamma,
        k0 = spec.k0,
        bs = spec.b_sign,
        obs = match &spec.observer {
            crate::control::controller::Observer::Bandwidth(w) => format!("w0 = {w} rad/s"),
            crate::control::controller::Observer::Explicit(l) => format!("gains L = {l:?}"),
        },
        disc = match spec.discretization {
            madrc_core::Discretization::ZeroOrderHold => "exact zero-order-hold",
            madrc_core::Discretization::ForwardEuler => "forward-Euler",
        },
        umin = spec.limits.u_min,
        umax = spec.limits.u_max,
        rate = spec.limits.rate_max,
        ty = real.c_type(),
    );
    let emit = Emit {
        real,
        prefix,
        comment: &comment,
    };
    let source = match real {
        Real::F64 => AnyMadrc::<f64>::build(spec, ts).map(|c| c.visit(emit)),
        Real::F32 => AnyMadrc::<f32>::build(spec, ts).map(|c| c.visit(emit)),
    }
    .map_err(|e| e.to_string())?;
    Ok(Code {
        header: header(real, prefix, spec.order, &comment),
        source,
    })
}

fn header(real: Real, prefix: &str, n: usize, comment: &str) -> String {
    let t = real.c_type();
    let guard = prefix.to_ascii_uppercase();
    format!(
        "{comment}#ifndef {guard}_H\n\
         #define {guard}_H\n\
         \n\
         /* Plant order n. */\n\
         #define {guard}_ORDER {n}\n\
         \n\
         /* The controller's state: the filter Q0's sigma (n, eq. 11), the ESO's estimate\n\
         * zeta_hat (n + 1, eq. 16: z, its derivatives, Omega) and the held command u [V]. */\n\
         typedef struct {{\n\
         \x20   {t} sigma[{n}];\n\
         \x20   {t} zeta_hat[{m}];\n\
         \x20   {t} u;\n\
         }} {prefix}_state_t;\n\
         \n\
         /* The paper's initial condition: every state zero. */\n\
         void {prefix}_init({prefix}_state_t *s);\n\
         /* The same as init: back to rest. */\n\
         void {prefix}_reset({prefix}_state_t *s);\n\
         /* One sample: the measured position y [m] and the reference y_ref [m]; returns u [V]. A\n\
         * non-finite y is ignored (the observer coasts on its prediction). */\n\
         {t} {prefix}_step({prefix}_state_t *s, {t} y, {t} y_ref);\n\
         /* Bumpless transfer: the command held now is u [V] (the next step integrates from it). */\n\
         void {prefix}_set_output({prefix}_state_t *s, {t} u);\n\
         \n\
         #endif\n",
        m = n + 1,
    )
}

/// Emits the source for a design at its order.
struct Emit<'a> {
    real: Real,
    prefix: &'a str,
    comment: &'a str,
}

/// The rows of a matrix, a brace each, as C initialisers.
fn c_rows<R: AsRef<[String]>>(rows: impl Iterator<Item = R>) -> String {
    rows.map(|r| format!("    {{{}}}", r.as_ref().join(", ")))
        .collect::<Vec<_>>()
        .join(",\n")
}

impl<T: num_traits::Float> DesignVisitor<T> for Emit<'_> {
    type Output = String;
    fn visit<const N: usize, const M: usize>(self, d: &Madrc<T, N, M>) -> String {
        let (t, p) = (self.real.c_type(), self.prefix);
        // f32 and f64 both convert to f64 exactly.
        let lit = |x: T| hex_literal(x.to_f64().unwrap_or(f64::NAN), self.real);
        let lits = |v: &[T]| v.iter().map(|x| lit(*x)).collect::<Vec<_>>();
        let row = |v: &[T]| lits(v).join(", ");
        let (u_min, u_max, rate_max) = d.limits();
        let (fabs, fmax, fmin, tiny) = match self.real {
            Real::F32 => ("fabsf", "fmaxf", "fminf", "FLT_MIN"),
            Real::F64 => ("fabs", "fmax", "fmin", "DBL_MIN"),
        };
        let mut s = String::new();
        s += self.comment;
        let _ = write!(
            s,
            "#include \"{p}.h\"\n\
             #include <float.h>\n\
             #include <math.h>\n\
             \n\
             /* madrc-core's order of operations, and no fused multiply-add: clang honours this;\n\
             * GCC in ISO C mode (-std=c99) does not contract (docs/EMBEDDED.md). */\n\
             #if defined(__clang__)\n\
             #pragma STDC FP_CONTRACT OFF\n\
             #endif\n\
             \n\
             #define N {N}\n\
             #define M {M}\n\
             \n\
             /* The filter Q0 of eq. (9), discretised: sigma(k+1) = PHI_F sigma(k) + GAM_F u_dot(k). */\n\
             static const {t} PHI_F[N][N] = {{\n{}\n}};\n\
             static const {t} GAM_F[N] = {{{}}};\n\
             /* The ESO of eq. (18), discretised:\n\
             * zeta_hat(k+1) = PHI_O zeta_hat(k) + GAM_Z z(k) + GAM_U u_dot(k). */\n\
             static const {t} PHI_O[M][M] = {{\n{}\n}};\n\
             static const {t} GAM_Z[M] = {{{}}};\n\
             static const {t} GAM_U[M] = {{{}}};\n\
             /* beta = K0 sign(b) (eq. 31) [V/m]; Ts [s]; the limits [V], [V/s]. */\n\
             static const {t} BETA = {};\n\
             static const {t} TS = {};\n\
             static const {t} U_MIN = {};\n\
             static const {t} U_MAX = {};\n\
             \n",
            c_rows(d.filter().phi().iter().map(|r| lits(r))),
            row(d.filter().gamma()),
            c_rows(d.eso().phi().iter().map(|r| lits(r))),
            row(d.eso().gamma_z()),
            row(d.eso().gamma_u()),
            lit(d.beta()),
            lit(d.ts()),
            lit(u_min),
            lit(u_max),
        );
        let rate = if rate_max.is_finite() {
            format!(
                "{fmin}({fmax}(u_dot_law, -{}), {})",
                lit(rate_max),
                lit(rate_max)
            )
        } else {
            "u_dot_law".into()
        };
        let _ = write!(
            s,
            "/* Values below the smallest normal number are set to zero (subnormals are slow). */\n\
             static {t} flush({t} x)\n\
             {{\n\
             \x20   return {fabs}(x) < {tiny} ? ({t})0 : x;\n\
             }}\n\
             \n\
             void {p}_init({p}_state_t *s)\n\
             {{\n\
             \x20   int i;\n\
             \x20   for (i = 0; i < N; i++) s->sigma[i] = ({t})0;\n\
             \x20   for (i = 0; i < M; i++) s->zeta_hat[i] = ({t})0;\n\
             \x20   s->u = ({t})0;\n\
             }}\n\
             \n\
             void {p}_reset({p}_state_t *s)\n\
             {{\n\
             \x20   {p}_init(s);\n\
             }}\n\
             \n\
             void {p}_set_output({p}_state_t *s, {t} u)\n\
             {{\n\
             \x20   s->u = u;\n\
             }}\n\
             \n\
             {t} {p}_step({p}_state_t *s, {t} y, {t} y_ref)\n\
             {{\n\
             \x20   {t} old_sigma[N], old_zeta[M], acc;\n\
             \x20   int i, j;\n\
             \x20   const {t} e = y - y_ref;\n\
             \x20   /* z = beta e + u_f (eq. 7); a non-finite measurement: the observer's own z. */\n\
             \x20   const {t} z = isfinite(e) ? BETA * e + s->sigma[0] : s->zeta_hat[0];\n\
             \x20   /* Law (21), then the rate and magnitude limits. */\n\
             \x20   const {t} u_dot_law = -s->zeta_hat[M - 1];\n\
             \x20   const {t} u_dot_rated = {rate};\n\
             \x20   const {t} u_free = s->u + TS * u_dot_rated;\n\
             \x20   const {t} u = {fmin}({fmax}(u_free, U_MIN), U_MAX);\n\
             \x20   /* The rate actually applied feeds the filter and the ESO (anti-windup). */\n\
             \x20   const {t} u_dot = u == u_free ? u_dot_rated : (u - s->u) / TS;\n\
             \x20   for (i = 0; i < N; i++) old_sigma[i] = s->sigma[i];\n\
             \x20   for (i = 0; i < M; i++) old_zeta[i] = s->zeta_hat[i];\n\
             \x20   for (i = 0; i < N; i++) {{\n\
             \x20       acc = PHI_F[i][0] * old_sigma[0];\n\
             \x20       for (j = 1; j < N; j++) acc = acc + PHI_F[i][j] * old_sigma[j];\n\
             \x20       s->sigma[i] = flush(acc + GAM_F[i] * u_dot);\n\
             \x20   }}\n\
             \x20   for (i = 0; i < M; i++) {{\n\
             \x20       acc = GAM_Z[i] * z;\n\
             \x20       for (j = 0; j < M; j++) acc = acc + PHI_O[i][j] * old_zeta[j];\n\
             \x20       s->zeta_hat[i] = flush(acc + GAM_U[i] * u_dot);\n\
             \x20   }}\n\
             \x20   s->u = u;\n\
             \x20   return u;\n\
             }}\n"
        );
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hexadecimal literals by hand, and each read back (by Rust's own parse of the same
    /// fields) to the exact value.
    #[test]
    fn hex_literals_are_exact() {
        assert_eq!(hex_literal(1.0, Real::F64), "0x1p+0");
        assert_eq!(hex_literal(-2.5, Real::F64), "-0x1.4p+1");
        assert_eq!(hex_literal(0.1, Real::F64), "0x1.999999999999ap-4");
        assert_eq!(hex_literal(0.0, Real::F64), "0x0p+0");
        assert_eq!(
            hex_literal(f64::MIN_POSITIVE / 4.0, Real::F64),
            "0x0.4p-1022"
        );
        assert_eq!(hex_literal(0.1, Real::F32), "0x1.99999ap-4f");
        assert_eq!(hex_literal(-1.5, Real::F32), "-0x1.8p+0f");
        assert_eq!(hex_literal(f64::INFINITY, Real::F64), "HUGE_VAL");
        assert_eq!(hex_literal(f64::NEG_INFINITY, Real::F32), "(-HUGE_VALF)");
        // Read back: mantissa digits and exponent give the value again.
        for x in [0.1, 1e-300, 123456.789, -7.25e10, 2f64.powi(-1070)] {
            let lit = hex_literal(x, Real::F64);
            assert_eq!(parse_hex(&lit), x, "{lit}");
        }
    }

    fn parse_hex(s: &str) -> f64 {
        let (neg, s) = match s.strip_prefix('-') {
            Some(r) => (true, r),
            None => (false, s),
        };
        let s = s.strip_prefix("0x").unwrap();
        let (mant, exp) = s.split_once('p').unwrap();
        let (int, frac) = mant.split_once('.').unwrap_or((mant, ""));
        let mut v = i64::from_str_radix(int, 16).unwrap() as f64;
        for (k, c) in frac.chars().enumerate() {
            v += c.to_digit(16).unwrap() as f64 * 16f64.powi(-(k as i32) - 1);
        }
        let e: i32 = exp.parse().unwrap();
        let r = v * 2f64.powi(e.max(-1000)) * 2f64.powi((e - e.max(-1000)).min(0));
        if neg {
            -r
        } else {
            r
        }
    }

    #[test]
    fn prefixes_are_c_identifiers() {
        assert!(check_prefix("madrc_ctrl").is_ok());
        for bad in ["", "1x", "a-b", "a b", &"x".repeat(41)] {
            assert!(check_prefix(bad).is_err(), "{bad}");
        }
    }
}
