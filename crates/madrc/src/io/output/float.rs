//! Numbers as text, as `format!("{x:e}")` writes them, without allocating.

/// `src` (at most 24 bytes) into the zero-padded `dst`, by two overlapping fixed-size copies of
/// the size class of `src.len()` rather than a call to `memmove` for a few bytes; `dst` past
/// `src.len()` stays as it was.
#[inline(always)]
fn copy_short(dst: &mut [u8; 64], src: &[u8]) {
    let n = src.len();
    if n >= 16 {
        dst[..16].copy_from_slice(&src[..16]);
        dst[n - 16..n].copy_from_slice(&src[n - 16..]);
    } else if n >= 8 {
        dst[..8].copy_from_slice(&src[..8]);
        dst[n - 8..n].copy_from_slice(&src[n - 8..]);
    } else {
        for (d, c) in dst.iter_mut().zip(src) {
            *d = *c;
        }
    }
}

/// `x` exactly as Rust's `format!("{x:e}")` writes it (shortest round-trip digits, one before the
/// point, exponent without sign for positive or zero powers), without allocating: the digits come
/// from `zmij` (the shortest representation, as the standard library's, and the fastest
/// conversion on crates.io), rearranged into `out`. Written by hand because the standard
/// formatter was half the time of `madrc simulate` and zmij writes another layout (`0.001`,
/// `1e16`); `format_tests` compare the two on a million values.
pub fn lower_exp<'a>(x: f64, num: &mut zmij::Buffer, out: &'a mut [u8; 64]) -> &'a [u8] {
    let len = lower_exp_into(x, num, out, 0);
    &out[..len]
}

/// [`lower_exp`] written at `out[at..]`, which has at least 64 bytes of room (some past the
/// text are overwritten); returns the text's length.
#[inline]
fn lower_exp_into(x: f64, num: &mut zmij::Buffer, out: &mut [u8], at: usize) -> usize {
    let mut text = Text::default();
    text.take(x, num);
    text.lay_out(out, at)
}

/// zmij's text of a number, sign apart, in a zero-padded buffer: the first half of
/// [`lower_exp_into`]. A row takes all its numbers' texts before it lays any of them out
/// ([`format_row`]), so that the layout's word loads do not read the buffer straight after the
/// overlapping stores that filled it (a failed store forward stalls each load; docs/BENCHMARKS.md,
/// "Why the kernels are written as they are").
#[derive(Clone, Copy)]
pub(super) struct Text {
    buf: [u8; 64],
    /// Length of the text in `buf`; 0 for a number that is not finite.
    n: usize,
    neg: bool,
    /// The number, for the text of one that is not finite.
    x: f64,
}

impl Default for Text {
    fn default() -> Self {
        Text {
            buf: [0; 64],
            n: 0,
            neg: false,
            x: 0.0,
        }
    }
}

impl Text {
    /// Takes the text of `x` from zmij (nothing for a number that is not finite).
    #[inline(always)]
    pub(super) fn take(&mut self, x: f64, num: &mut zmij::Buffer) {
        self.x = x;
        if !x.is_finite() {
            self.n = 0;
            return;
        }
        let t = num.format_finite(x).as_bytes();
        let (neg, t) = match t.split_first() {
            Some((b'-', rest)) => (true, rest),
            _ => (false, t),
        };
        self.neg = neg;
        self.n = t.len();
        // The padding past the text is zero: the longest text (23 bytes) was written over the
        // first 32 only.
        self.buf[..32].fill(0);
        copy_short(&mut self.buf, t);
    }

    /// Writes `{:e}`'s text at `out[at..]` (64 bytes of room); returns its length.
    #[inline(always)]
    pub(super) fn lay_out(&self, out: &mut [u8], at: usize) -> usize {
        let out = &mut out[at..at + 64];
        let x = self.x;
        if self.n == 0 {
            let t: &[u8] = if x.is_nan() {
                b"NaN"
            } else if x > 0.0 {
                b"inf"
            } else {
                b"-inf"
            };
            out[..t.len()].copy_from_slice(t);
            return t.len();
        }
        // zmij writes `[-]I.F` (`60.0` for integers), `[-]0.00F` or `[-]M[.M]e[+-]X`. The
        // places of its point and its first significant digit are found a word at a time, and
        // the digits move with fixed-size copies: loops whose length depends on the number
        // mispredict their exit, which was most of the time.
        let (buf, n, neg) = (&self.buf, self.n, self.neg);
        let cell = out;
        let at = neg as usize;
        cell[0] = b'-';
        if buf[0] == b'0' && buf[1] == b'.' {
            // `0.00F` (zmij's fixed layout below 1, never with an exponent), the most common
            // form in a trajectory: the point and the exponent need no search.
            let z = leading_zeros(buf, 2, n);
            if 2 + z == n {
                cell[at..at + 3].copy_from_slice(b"0e0");
                return at + 3;
            }
            let first = 2 + z;
            cell[at] = buf[first];
            cell[at + 2..at + 26].copy_from_slice(&buf[first + 1..first + 25]);
            return write_exponent(cell, at, n - first, -(z as i32) - 1);
        }
        let (mant_len, exp) = match find_byte(buf, n, b'e') {
            Some(e) => (e, parse_exp(&buf[e + 1..n])),
            None => (n, 0),
        };
        let dot = find_byte(buf, mant_len, b'.').unwrap_or(mant_len);
        // `I.F`, `I` or `M[.M]eX`: the first significant digit as `cell[at]`, the others from
        // `cell[at + 2]` (the integer part's, then the fraction's); their count; the power of
        // ten of the first.
        cell[at] = buf[0];
        cell[at + 2..at + 26].copy_from_slice(&buf[1..25]);
        let frac = (dot + 1).min(mant_len);
        cell[at + 1 + dot..at + 25 + dot].copy_from_slice(&buf[frac..frac + 24]);
        let mut count = dot + (mant_len - frac);
        // Trailing zeros go (`60.0`, `1200.0`, `1e+16`): only integers have them.
        while count > 1 && cell[at + count] == b'0' {
            count -= 1;
        }
        let power = exp + dot as i32 - 1;
        write_exponent(cell, at, count, power)
    }
}

/// Ends the layout of [`Text::lay_out`]: `count` significant digits are at `cell[at]` and from
/// `cell[at + 2]`; writes the point (if more than one digit), `e` and `power`; returns the length.
#[inline(always)]
fn write_exponent(cell: &mut [u8], at: usize, count: usize, power: i32) -> usize {
    let mut len = if count > 1 {
        cell[at + 1] = b'.';
        at + 1 + count
    } else {
        at + 1
    };
    cell[len] = b'e';
    len += 1;
    let mut p = power;
    if p < 0 {
        cell[len] = b'-';
        len += 1;
        p = -p;
    }
    if p >= 100 {
        cell[len] = b'0' + (p / 100) as u8;
        len += 1;
    }
    if p >= 10 {
        cell[len] = b'0' + (p / 10 % 10) as u8;
        len += 1;
    }
    cell[len] = b'0' + (p % 10) as u8;
    len + 1
}

/// The bytes `buf[8 i .. 8 i + 8]` as one little-endian word.
#[inline(always)]
fn word(buf: &[u8; 64], i: usize) -> u64 {
    let mut w = [0u8; 8];
    w.copy_from_slice(&buf[8 * i..8 * i + 8]);
    u64::from_le_bytes(w)
}

/// Index of the first byte of `w` that is zero, 8 if none (the classic `(w - 0x01..) & !w & 0x80..`
/// test, exact for the lowest zero byte).
#[inline(always)]
fn first_zero_byte(w: u64) -> usize {
    const LO: u64 = 0x0101_0101_0101_0101;
    const HI: u64 = 0x8080_8080_8080_8080;
    ((w.wrapping_sub(LO) & !w & HI).trailing_zeros() / 8) as usize
}

/// Index of the first `c` in `buf[..end]` (zmij's text, at most 24 bytes, zero-padded), a word
/// at a time.
#[inline(always)]
fn find_byte(buf: &[u8; 64], end: usize, c: u8) -> Option<usize> {
    let pattern = u64::from_le_bytes([c; 8]);
    for k in 0..3 {
        let z = first_zero_byte(word(buf, k) ^ pattern);
        if z < 8 {
            let i = 8 * k + z;
            return (i < end).then_some(i);
        }
    }
    None
}

/// Number of `b'0'` bytes in `buf[from..end]` before the first other byte, a word at a time (the
/// zero padding ends every run).
#[inline(always)]
fn leading_zeros(buf: &[u8; 64], from: usize, end: usize) -> usize {
    let zeros = u64::from_le_bytes([b'0'; 8]);
    let mut i = from;
    while i + 8 <= buf.len() {
        let mut w = [0u8; 8];
        w.copy_from_slice(&buf[i..i + 8]);
        let x = u64::from_le_bytes(w) ^ zeros;
        if x != 0 {
            i += (x.trailing_zeros() / 8) as usize;
            break;
        }
        i += 8;
    }
    i.min(end) - from
}

fn parse_exp(s: &[u8]) -> i32 {
    let (neg, d) = match s.first() {
        Some(b'-') => (true, &s[1..]),
        Some(b'+') => (false, &s[1..]),
        _ => (false, s),
    };
    let v = d.iter().fold(0i32, |a, &c| a * 10 + (c - b'0') as i32);
    if neg {
        -v
    } else {
        v
    }
}

#[cfg(test)]
mod format_tests {
    use super::lower_exp;
    use rand::{Rng, SeedableRng};

    /// Parses back to `x` bit for bit, has `{:e}`'s layout and exponent and as many digits (the
    /// shortest); the last digit may differ from the standard library's where two 17-digit
    /// strings both round-trip (zmij and the standard library may break that tie differently).
    fn same(x: f64) -> bool {
        let mut num = zmij::Buffer::new();
        let mut out = [0u8; 64];
        let got = std::str::from_utf8(lower_exp(x, &mut num, &mut out))
            .unwrap()
            .to_string();
        let want = format!("{x:e}");
        if !x.is_finite() {
            assert_eq!(got, want);
            return true;
        }
        assert_eq!(
            got.parse::<f64>().unwrap().to_bits(),
            x.to_bits(),
            "{got} for {x:?}"
        );
        let (gm, ge) = got.split_once('e').unwrap();
        let (wm, we) = want.split_once('e').unwrap();
        assert_eq!((gm.len(), ge), (wm.len(), we), "{got} vs {want}");
        got == want
    }

    /// The hand-made layout is the standard library's `{:e}` on special values, on every power
    /// of ten and its neighbours, and on a million random bit patterns and magnitudes (equal text
    /// in all but a few ties of the 17th digit).
    #[test]
    fn equals_the_standard_formatter() {
        for x in [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.5,
            1e-3,
            123.0,
            1e16,
            1e-300,
            5e-324,
            f64::MAX,
            f64::MIN_POSITIVE,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.1 + 0.2,
            60.0,
            0.001,
            2.2473812e-5,
        ] {
            same(x);
        }
        for e in -320..=308 {
            let p = 10f64.powi(e);
            if p == 0.0 {
                continue;
            }
            same(p);
            same(-p);
            same(f64::from_bits(p.to_bits() + 1));
            same(f64::from_bits(p.to_bits() - 1));
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut differ = 0;
        for _ in 0..500_000 {
            differ += usize::from(!same(f64::from_bits(rng.gen::<u64>())));
            let m: f64 = rng.gen_range(-1.0..1.0);
            differ += usize::from(!same(m * 10f64.powi(rng.gen_range(-12..6))));
        }
        assert!(differ < 1000, "{differ} of 1e6 differ in the last digit");
    }
}
