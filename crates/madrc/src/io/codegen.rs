//! `madrc codegen`: the scenario's controller (the modified ADRC, LADRC or PID) as standalone
//! C99 for firmware. Two files,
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

use crate::control::controller::{AnyMadrc, Observer};
use crate::control::family::Family;
use crate::scenario::Model;
use madrc_core::any::DesignVisitor;
use madrc_core::baseline::{Ladrc, LadrcConfig, PidCoefficients};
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

/// The C files of `model`'s controller (any family) in `real` arithmetic, named `prefix`;
/// `scenario` names the scenario in the comment block. Refused with a message for a bad prefix
/// or a design that does not build.
pub fn generate(model: &Model, real: Real, prefix: &str, scenario: &str) -> Result<Code, String> {
    check_prefix(prefix)?;
    // The scenario's name goes into a C comment: it must not end it.
    let scenario = scenario.replace("*/", "* /");
    let ts = model.settings.ts;
    let version = env!("CARGO_PKG_VERSION");
    let limits = &model.controller.limits;
    let limits_text = format!(
        "u in [{}, {}] V, |u_dot| <= {} V/s",
        limits.u_min, limits.u_max, limits.rate_max
    );
    let design = model.design.as_ref();
    match model.family() {
        Family::Madrc => {
            let spec = model.madrc("codegen")?;
            let comment = comment(
                prefix,
                "the modified ADRC",
                &scenario,
                &format!(
                    "order n = {n}, gamma = {gamma} rad/s, K0 = {k0}, b_sign = {bs}, observer {obs},\n\
                     * Ts = {ts} s, {disc} discretisation, {limits_text}",
                    n = spec.order,
                    gamma = spec.gamma,
                    k0 = spec.k0,
                    bs = spec.b_sign,
                    obs = match &spec.observer {
                        Observer::Bandwidth(w) => format!("w0 = {w} rad/s"),
                        Observer::Explicit(l) => format!("gains L = {l:?}"),
                    },
                    disc = match spec.discretization {
                        madrc_core::Discretization::ZeroOrderHold => "exact zero-order-hold",
                        madrc_core::Discretization::ForwardEuler => "forward-Euler",
                    },
                ),
                real,
                version,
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
            let n = spec.order;
            let fields = format!(
                "/* The controller's state: the filter Q0's sigma (n, eq. 11), the ESO's estimate\n\
                 * zeta_hat (n + 1, eq. 16: z, its derivatives, Omega) and the held command u [V]. */\n\
                 typedef struct {{\n\
                 \x20   {t} sigma[{n}];\n\
                 \x20   {t} zeta_hat[{m}];\n\
                 \x20   {t} u;\n\
                 }} {prefix}_state_t;\n",
                t = real.c_type(),
                m = n + 1,
            );
            let header = Header {
                real,
                prefix,
                comment: &comment,
                order: n,
                fields: &fields,
                init: "The paper's initial condition: every state zero.",
                step: "A\n* non-finite y is ignored (the observer coasts on its prediction).",
                extra: "",
                set_output: "the command held now is u [V] (the next step integrates from it).",
            };
            Ok(Code {
                header: header.render(),
                source,
            })
        }
        Family::Ladrc => {
            let d = design.ok_or("a LADRC scenario without its design")?;
            let cfg = d.ladrc_config_for(model.plant.b_nominal(), *limits);
            let n = model.controller.order;
            let comment = comment(
                prefix,
                "the linear ADRC",
                &scenario,
                &format!(
                    "order n = {n}, w_c = {} rad/s, w_o = {} rad/s, b0 = {},\n\
                     * reference feed-forward {}, Ts = {ts} s, exact zero-order-hold current observer,\n\
                     * {limits_text}",
                    cfg.w_c,
                    cfg.w_o,
                    cfg.b0,
                    if cfg.feedforward { "on" } else { "off" },
                ),
                real,
                version,
            );
            let source = match real {
                Real::F64 => ladrc_at_order::<f64>(&cfg, n, ts, real, prefix, &comment),
                Real::F32 => ladrc_at_order::<f32>(&cfg, n, ts, real, prefix, &comment),
            }?;
            let t = real.c_type();
            let fields = format!(
                "/* The controller's state: the observer's estimate xhat = [y, y', .., y^(n-1), f]\n\
                 * (n + 1) and the command u(k-1) [V] it takes in. */\n\
                 typedef struct {{\n\
                 \x20   {t} xhat[{m}];\n\
                 \x20   {t} u;\n\
                 }} {prefix}_state_t;\n",
                m = n + 1,
            );
            let extra = format!(
                "/* One sample with the reference and its derivatives r = [y*, y*', .., y*^(n)] (n + 1\n\
                 * values; madrc simulate feeds them forward); returns u [V]. */\n\
                 {t} {prefix}_step_ref({prefix}_state_t *s, {t} y, const {t} r[{m}]);\n",
                m = n + 1,
            );
            let header = Header {
                real,
                prefix,
                comment: &comment,
                order: n,
                fields: &fields,
                init: "At rest: every state zero.",
                step:
                    "The\n* reference's derivatives are taken as zero (a set-point); see step_ref.",
                extra: &extra,
                set_output: "the command held now is u [V] (the observer takes it in next).",
            };
            Ok(Code {
                header: header.render(),
                source,
            })
        }
        Family::Pid => {
            let d = design.ok_or("a PID scenario without its design")?;
            let cfg = d.pid_config_for(*limits);
            let comment = comment(
                prefix,
                "the PID",
                &scenario,
                &format!(
                    "Kp = {} V/m, Ki = {} V/(m s), Kd = {} V s/m, derivative filter Tf = {} s on\n\
                     * the measurement, back-calculation Kb = {} 1/s, Ts = {ts} s, u in [{}, {}] V",
                    cfg.kp, cfg.ki, cfg.kd, cfg.tf, cfg.kb, limits.u_min, limits.u_max,
                ),
                real,
                version,
            );
            let source = match real {
                Real::F64 => cfg
                    .try_build::<f64>(ts)
                    .map(|p| pid_source(&p.coefficients(), real, prefix, &comment)),
                Real::F32 => cfg
                    .try_build::<f32>(ts)
                    .map(|p| pid_source(&p.coefficients(), real, prefix, &comment)),
            }
            .map_err(|e| e.to_string())?;
            let t = real.c_type();
            let fields = format!(
                "/* The controller's state: the integral term i [V], the filtered derivative term d\n\
                 * [V] and the previous measurement y_prev [m] (NaN before the first sample). */\n\
                 typedef struct {{\n\
                 \x20   {t} i;\n\
                 \x20   {t} d;\n\
                 \x20   {t} y_prev;\n\
                 }} {prefix}_state_t;\n"
            );
            let header = Header {
                real,
                prefix,
                comment: &comment,
                order: model.controller.order,
                fields: &fields,
                init: "At rest: no integral, no derivative, no previous measurement.",
                step: "The\n* derivative acts on the measurement (no kick on a reference step).",
                extra: "",
                set_output: "the integral term takes u [V] less the derivative term, so the next\n* command continues from u when the error is zero at the switch.",
            };
            Ok(Code {
                header: header.render(),
                source,
            })
        }
    }
}

fn comment(
    prefix: &str,
    what: &str,
    scenario: &str,
    design: &str,
    real: Real,
    version: &str,
) -> String {
    format!(
        "/* {prefix}: {what} of scenario `{scenario}`, generated by madrc {version}\n\
         * (`madrc codegen`). Plain C99: no heap, no stdio, no recursion.\n\
         * Design: {design};\n\
         * arithmetic: {ty}. Every coefficient is the value madrc runs, as a hexadecimal literal.\n\
         * Call {prefix}_step once per sample; hold the returned u [V] until the next. */\n",
        ty = real.c_type(),
    )
}

/// The header's parts.
struct Header<'a> {
    real: Real,
    prefix: &'a str,
    comment: &'a str,
    order: usize,
    /// The state type, with its comment.
    fields: &'a str,
    /// What init sets.
    init: &'a str,
    /// The step's note.
    step: &'a str,
    /// Further declarations.
    extra: &'a str,
    /// What set_output does.
    set_output: &'a str,
}

impl Header<'_> {
    fn render(&self) -> String {
        let (t, prefix, n) = (self.real.c_type(), self.prefix, self.order);
        let guard = prefix.to_ascii_uppercase();
        format!(
            "{comment}#ifndef {guard}_H\n\
             #define {guard}_H\n\
             \n\
             /* Plant order n. */\n\
             #define {guard}_ORDER {n}\n\
             \n\
             {fields}\
             \n\
             /* {init} */\n\
             void {prefix}_init({prefix}_state_t *s);\n\
             /* The same as init: back to rest. */\n\
             void {prefix}_reset({prefix}_state_t *s);\n\
             /* One sample: the measured position y [m] and the reference y_ref [m]; returns u [V]. {step} */\n\
             {t} {prefix}_step({prefix}_state_t *s, {t} y, {t} y_ref);\n\
             {extra}\
             /* Bumpless transfer: {set_output} */\n\
             void {prefix}_set_output({prefix}_state_t *s, {t} u);\n\
             \n\
             #endif\n",
            comment = self.comment,
            fields = self.fields,
            init = self.init,
            step = self.step,
            extra = self.extra,
            set_output = self.set_output,
        )
    }
}

/// The comment block, the includes and the contraction guard: every generated source's head.
fn preamble(prefix: &str, comment: &str) -> String {
    format!(
        "{comment}#include \"{prefix}.h\"\n\
         #include <float.h>\n\
         #include <math.h>\n\
         \n\
         /* madrc-core's order of operations, and no fused multiply-add: clang honours this;\n\
         * GCC in ISO C mode (-std=c99) does not contract (docs/EMBEDDED.md). */\n\
         #if defined(__clang__)\n\
         #pragma STDC FP_CONTRACT OFF\n\
         #endif\n\
         \n",
    )
}

/// `fabs`, `fmax`, `fmin` and the smallest normal number of the precision.
fn math(real: Real) -> (&'static str, &'static str, &'static str, &'static str) {
    match real {
        Real::F32 => ("fabsf", "fmaxf", "fminf", "FLT_MIN"),
        Real::F64 => ("fabs", "fmax", "fmin", "DBL_MIN"),
    }
}

/// `x` (f32 or f64, both convert to f64 exactly) as a literal of `real`.
fn lit_of<T: num_traits::Float>(x: T, real: Real) -> String {
    hex_literal(x.to_f64().unwrap_or(f64::NAN), real)
}

/// `PREFIX_init` (with `init`, its body), `PREFIX_reset` (init again) and `PREFIX_set_output`
/// (with `set_output`, its body): the same three functions for every family.
fn lifecycle(p: &str, t: &str, init: &str, set_output: &str) -> String {
    format!(
        "void {p}_init({p}_state_t *s)\n\
         {{\n\
         {init}\
         }}\n\
         \n\
         void {p}_reset({p}_state_t *s)\n\
         {{\n\
         \x20   {p}_init(s);\n\
         }}\n\
         \n\
         void {p}_set_output({p}_state_t *s, {t} u)\n\
         {{\n\
         {set_output}\
         }}\n\
         \n"
    )
}

/// The LADRC at run-time order `n` (1 ..= 8, as [`AnyLadrc`](crate::control::controller::AnyLadrc)).
fn ladrc_at_order<T: num_traits::Float>(
    cfg: &LadrcConfig,
    n: usize,
    ts: f64,
    real: Real,
    prefix: &str,
    comment: &str,
) -> Result<String, String> {
    macro_rules! at {
        ($($n:literal $m:literal),*) => {
            match n {
                $($n => cfg
                    .try_build::<T, $n, $m>(ts)
                    .map(|d| ladrc_source(&d, real, prefix, comment))
                    .map_err(|e| e.to_string()),)*
                n => Err(format!("`order` = {n}: allowed 1 ..= 8 for LADRC")),
            }
        };
    }
    at!(1 2, 2 3, 3 4, 4 5, 5 6, 6 7, 7 8, 8 9)
}

/// The LADRC's source, in madrc-core's `Ladrc::step` order.
fn ladrc_source<T: num_traits::Float, const N: usize, const M: usize>(
    d: &Ladrc<T, N, M>,
    real: Real,
    prefix: &str,
    comment: &str,
) -> String {
    let (t, p) = (real.c_type(), prefix);
    let lit = |x: T| lit_of(x, real);
    let lits = |v: &[T]| v.iter().map(|x| lit(*x)).collect::<Vec<_>>();
    let (oa, ob, l) = d.observer();
    let (k, inv_b0) = d.law();
    let (u_min, u_max, du_max) = d.limits();
    let (_, fmax, fmin, _) = math(real);
    let mut s = preamble(p, comment);
    let ff = d.feedforward();
    let ri = if ff { "r[i]" } else { "0" };
    let _ = write!(
        s,
        "#define N {N}\n\
         #define M {M}\n\
         \n\
         /* The current observer, exact zero-order hold of the integrator chain with f:\n\
         * xhat(k) = OA xhat(k-1) + OB u(k-1) + L y(k). */\n\
         static const {t} OA[M][M] = {{\n{}\n}};\n\
         static const {t} OB[M] = {{{}}};\n\
         static const {t} L[M] = {{{}}};\n\
         /* The law u = (K (r - xhat){} - f) / b0: K from (s + w_c)^n. */\n\
         static const {t} K[N] = {{{}}};\n\
         static const {t} INV_B0 = {};\n\
         /* The limits: [V], and [V per sample] on the change of u. */\n\
         static const {t} U_MIN = {};\n\
         static const {t} U_MAX = {};\n\
         static const {t} DU_MAX = {};\n\
         \n\
         {life}\
         {t} {p}_step_ref({p}_state_t *s, {t} y, const {t} r[M])\n\
         {{\n\
         \x20   {t} old[M], acc, v, u_law, du, u;\n\
         \x20   int i, j;\n\
         \x20   for (i = 0; i < M; i++) old[i] = s->xhat[i];\n\
         \x20   for (i = 0; i < M; i++) {{\n\
         \x20       acc = OB[i] * s->u + L[i] * y;\n\
         \x20       for (j = 0; j < M; j++) acc = acc + OA[i][j] * old[j];\n\
         \x20       s->xhat[i] = acc;\n\
         \x20   }}\n\
         \x20   v = K[0] * (r[0] - s->xhat[0]);\n\
         \x20   for (i = 1; i < N; i++) v = v + K[i] * (({t}){ri} - s->xhat[i]);\n\
         {ffline}\
         \x20   u_law = (v - s->xhat[N]) * INV_B0;\n\
         \x20   /* The rate limit on the change, then the magnitude limit. */\n\
         \x20   du = {fmin}({fmax}(u_law - s->u, -DU_MAX), DU_MAX);\n\
         \x20   u = {fmin}({fmax}(s->u + du, U_MIN), U_MAX);\n\
         \x20   s->u = u;\n\
         \x20   return u;\n\
         }}\n\
         \n\
         {t} {p}_step({p}_state_t *s, {t} y, {t} y_ref)\n\
         {{\n\
         \x20   {t} r[M];\n\
         \x20   int i;\n\
         \x20   r[0] = y_ref;\n\
         \x20   for (i = 1; i < M; i++) r[i] = ({t})0;\n\
         \x20   return {p}_step_ref(s, y, r);\n\
         }}\n",
        c_rows(oa.iter().map(|r| lits(r))),
        lits(ob).join(", "),
        lits(l).join(", "),
        if ff { " + y*^(n)" } else { "" },
        lits(k).join(", "),
        lit(inv_b0),
        lit(u_min),
        lit(u_max),
        lit(du_max),
        ffline = if ff { "    v = v + r[N];\n" } else { "" },
        life = lifecycle(
            p,
            t,
            &format!(
                "    int i;\n    for (i = 0; i < M; i++) s->xhat[i] = ({t})0;\n    s->u = ({t})0;\n"
            ),
            "    s->u = u;\n"
        ),
    );
    s
}

/// The PID's source, in madrc-core's `Pid::step` order.
fn pid_source<T: num_traits::Float>(
    c: &PidCoefficients<T>,
    real: Real,
    prefix: &str,
    comment: &str,
) -> String {
    let (t, p) = (real.c_type(), prefix);
    let lit = |x: T| lit_of(x, real);
    let (_, fmax, fmin, _) = math(real);
    let mut s = preamble(p, comment);
    let _ = write!(
        s,
        "/* Kp [V/m], Ki Ts [V/m], Kb Ts [1]; the derivative filter (backward Euler)\n\
         * d(k) = D_A d(k-1) - D_B (y(k) - y(k-1)); the limits [V]. */\n\
         static const {t} KP = {};\n\
         static const {t} KI_TS = {};\n\
         static const {t} KB_TS = {};\n\
         static const {t} D_A = {};\n\
         static const {t} D_B = {};\n\
         static const {t} U_MIN = {};\n\
         static const {t} U_MAX = {};\n\
         \n\
         {life}\
         {t} {p}_step({p}_state_t *s, {t} y, {t} y_ref)\n\
         {{\n\
         \x20   const {t} e = y_ref - y;\n\
         \x20   const {t} dy = isnan(s->y_prev) ? ({t})0 : y - s->y_prev;\n\
         \x20   {t} v, u;\n\
         \x20   s->y_prev = y;\n\
         \x20   s->d = D_A * s->d - D_B * dy;\n\
         \x20   v = KP * e + s->i + s->d;\n\
         \x20   u = {fmin}({fmax}(v, U_MIN), U_MAX);\n\
         \x20   /* Integrate the error; bleed the integrator by the saturation excess. */\n\
         \x20   s->i = s->i + KI_TS * e + KB_TS * (u - v);\n\
         \x20   return u;\n\
         }}\n",
        lit(c.kp),
        lit(c.ki_ts),
        lit(c.kb_ts),
        lit(c.d_a),
        lit(c.d_b),
        lit(c.u_min),
        lit(c.u_max),
        life = lifecycle(
            p,
            t,
            &format!("    s->i = ({t})0;\n    s->d = ({t})0;\n    s->y_prev = ({t})NAN;\n"),
            "    s->i = u - s->d;\n"
        ),
    );
    s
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
        let lit = |x: T| lit_of(x, self.real);
        let lits = |v: &[T]| v.iter().map(|x| lit(*x)).collect::<Vec<_>>();
        let row = |v: &[T]| lits(v).join(", ");
        let (u_min, u_max, rate_max) = d.limits();
        let (fabs, fmax, fmin, tiny) = math(self.real);
        let mut s = preamble(p, self.comment);
        let _ = write!(
            s,
            "#define N {N}\n\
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
             {life}\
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
             }}\n",
            life = lifecycle(
                p,
                t,
                &format!(
                    "    int i;\n    for (i = 0; i < N; i++) s->sigma[i] = ({t})0;\n    for (i = 0; i < M; i++) s->zeta_hat[i] = ({t})0;\n    s->u = ({t})0;\n"
                ),
                "    s->u = u;\n"
            ),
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
