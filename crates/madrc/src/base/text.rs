//! Numbers for people: what the text reports print. CSV and JSON keep full precision (shortest
//! round-trip formatting); these helpers never feed a file that is read back.

/// `x` with at most `sig` significant digits, trailing zeros dropped, in plain notation for
/// magnitudes from 1e-4 to 1e6 and in exponent notation (`1.5e-7`) outside; `-0` prints as `0`.
///
/// ```
/// use madrc::base::text::sig;
/// assert_eq!(sig(22.400000000000002, 6), "22.4");
/// assert_eq!(sig(37400.00000000001, 6), "37400");
/// assert_eq!(sig(-0.0, 4), "0");
/// assert_eq!(sig(1.23456e-7, 3), "1.23e-7");
/// assert_eq!(sig(f64::INFINITY, 3), "inf");
/// ```
pub fn sig(x: f64, sig: usize) -> String {
    let sig = sig.max(1);
    if x == 0.0 {
        return "0".into();
    }
    if !x.is_finite() {
        return if x.is_nan() {
            "NaN".into()
        } else if x > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        };
    }
    let mag = x.abs();
    if (1e-4..1e6).contains(&mag) {
        // Round to `sig` significant digits first, then print in plain notation.
        let rounded: f64 = format!("{:.*e}", sig - 1, x).parse().unwrap_or(x);
        let exp = rounded.abs().log10().floor() as i32;
        let decimals = (sig as i32 - 1 - exp).max(0) as usize;
        trim(format!("{rounded:.decimals$}"))
    } else {
        let s = format!("{:.*e}", sig - 1, x);
        match s.split_once('e') {
            Some((m, e)) => format!("{}e{e}", trim(m.to_string())),
            None => s,
        }
    }
}

/// Four significant digits: the default of the text reports.
pub fn num(x: f64) -> String {
    sig(x, 4)
}

/// `[x0, x1, ..]` with `sig` significant digits each.
pub fn list(xs: &[f64], digits: usize) -> String {
    let v: Vec<String> = xs.iter().map(|x| sig(*x, digits)).collect();
    format!("[{}]", v.join(", "))
}

fn trim(s: String) -> String {
    if s.contains('.') {
        let t = s.trim_end_matches('0').trim_end_matches('.');
        if t == "-0" {
            "0".into()
        } else {
            t.to_string()
        }
    } else if s == "-0" {
        "0".into()
    } else {
        s
    }
}

/// At most `n` characters of an outside text (an FMU's log, a parser's quote of a file), control
/// characters escaped, `...` where it was cut: what may go into a message or a terminal.
///
/// ```
/// assert_eq!(madrc::base::text::clip_to("ab\u{1b}[2Jcdef", 6), "ab\\u{1b}[2J...");
/// ```
pub fn clip_to(s: &str, n: usize) -> String {
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i == n {
            out.push_str("...");
            break;
        }
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rounding carries into the next decade; negative numbers keep their sign.
    #[test]
    fn rounding_and_signs() {
        assert_eq!(sig(9.99996, 4), "10");
        assert_eq!(sig(-0.00012345, 3), "-0.000123");
        assert_eq!(sig(189.4347, 4), "189.4");
        assert_eq!(sig(19.801000000000002, 6), "19.801");
        assert_eq!(sig(2.5e6, 3), "2.5e6");
        assert_eq!(sig(-1e-300, 2), "-1e-300");
        assert_eq!(sig(-0.00001, 1), "-1e-5");
    }
}
