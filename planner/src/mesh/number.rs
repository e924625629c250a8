//! Decimal numbers of the text readers. Plain decimals take a fast path (Clinger's): a
//! significand of at most 19 digits that is at most 2^53, and a power of ten up to 10^22,
//! are both exact in `f64`, so one multiplication or division gives the correctly rounded
//! value. A larger significand (the 17-digit coordinates many exporters print) over a power
//! of ten up to 10^19 is divided exactly in integers and rounded once. Anything else (more
//! digits, larger exponents, `inf`, `nan`, malformed text) goes to Rust's own parser, so
//! every result and every refusal is exactly `str::parse::<f64>`'s.

/// Powers of ten in a `u64`, 10^0 to 10^19 (all of them).
const POW10_U64: [u64; 20] = {
    let mut p = [1u64; 20];
    let mut k = 1;
    while k < 20 {
        p[k] = p[k - 1] * 10;
        k += 1;
    }
    p
};

/// Exact powers of ten in `f64`.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// `t.parse::<f64>()`, faster on plain decimals; `None` where that parse fails.
#[inline]
pub(crate) fn parse_f64(t: &str) -> Option<f64> {
    fast(t.as_bytes()).or_else(|| t.parse::<f64>().ok())
}

/// The fast path: `None` when the text is not a plain decimal it can do exactly.
#[inline]
fn fast(b: &[u8]) -> Option<f64> {
    match scan(b) {
        Scan::Exact(v, n) if n == b.len() => Some(v),
        _ => None,
    }
}

/// What [`scan`] found at the start of a text.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Scan {
    /// A plain decimal of this many bytes, and its value.
    Exact(f64, usize),
    /// A plain decimal of this many bytes that the fast paths cannot do exactly (more than
    /// 19 significant digits, a power of ten beyond 10^22, or a significand past 2^53 with
    /// no fraction or one of more than 19 digits): Rust's parser decides it.
    Long(usize),
    /// No plain decimal: no digit, or an exponent without one.
    Not,
}

/// The fast path on the longest plain decimal (sign, digits with one optional `.`,
/// optional exponent) at the start of `b`. A caller that finds the number followed by
/// anything but the end of its token must parse the token with [`parse_f64`] instead.
#[inline]
pub(crate) fn scan(b: &[u8]) -> Scan {
    let (negative, sign) = match b.first() {
        Some(b'-') => (true, 1),
        Some(b'+') => (false, 1),
        _ => (false, 0),
    };
    // With at most 19 digits in all, the significand cannot overflow and is simply
    // accumulated; a longer one is read again counting only its significant digits.
    let (mut i, mut m, int_digits) = digit_run(b, sign, 0);
    let mut frac_digits = 0;
    if b.get(i) == Some(&b'.') {
        (i, m, frac_digits) = digit_run(b, i + 1, m);
    }
    if int_digits + frac_digits == 0 {
        return Scan::Not;
    }
    // `None`: too many significant digits (the rest of the number is still read).
    let exact = if int_digits + frac_digits > 19 {
        long_significand(&b[sign..i])
    } else {
        Some((m, -(frac_digits as i32))) // at most 19 digits
    };
    let (m, mut exp) = exact.unwrap_or((0, 0));
    if let Some(b'e' | b'E') = b.get(i) {
        i += 1;
        let negative_exp = match b.get(i) {
            Some(b'-') => {
                i += 1;
                true
            }
            Some(b'+') => {
                i += 1;
                false
            }
            _ => false,
        };
        let mut e: i32 = 0;
        let mut exp_digit = false;
        while let Some(&c) = b.get(i).filter(|c| c.is_ascii_digit()) {
            exp_digit = true;
            e = (e * 10 + (c - b'0') as i32).min(100_000);
            i += 1;
        }
        if !exp_digit {
            return Scan::Not;
        }
        exp += if negative_exp { -e } else { e };
    }
    if exact.is_none() {
        return Scan::Long(i);
    }
    if m > 1 << 53 {
        // Too many bits for one exact operation; a fraction of at most 19 digits is still
        // exact in integers.
        return match u32::try_from(-exp) {
            Ok(k @ 1..=19) => {
                let r = divide_by_power_of_ten(m, k);
                Scan::Exact(if negative { -r } else { r }, i)
            }
            _ => Scan::Long(i),
        };
    }
    let v = m as f64; // exact: m <= 2^53
    let power = POW10.get(exp.unsigned_abs() as usize);
    let r = match (m, power) {
        (0, _) => 0.0,
        (_, Some(p)) if exp >= 0 => v * p,
        (_, Some(p)) => v / p,
        (_, None) => return Scan::Long(i),
    };
    Scan::Exact(if negative { -r } else { r }, i)
}

/// `m / 10^k` correctly rounded (to nearest, ties to even), for `2^53 < m` and `1 <= k <=
/// 19`: `m` is shifted up to fill 64 bits and divided, as 128 bits over 64, by `10^k`
/// (exact in a `u64`); the quotient has at least 63 bits, and it is rounded to 53 with the
/// remainder deciding the ties. The result is a normal number (at least `2^53 / 10^19`).
fn divide_by_power_of_ten(m: u64, k: u32) -> f64 {
    let shift = m.leading_zeros();
    let dividend = u128::from(m << shift) << 64;
    let divisor = u128::from(POW10_U64[k as usize]); // k <= 19
    let q = dividend / divisor;
    let inexact = q * divisor != dividend;
    let top = 127 - q.leading_zeros(); // >= 63: q > 2^127 / 10^19
    let dropped = top - 52;
    let mut mantissa = (q >> dropped) as u64; // 53 bits
    let rest = q & ((1u128 << dropped) - 1);
    let half = 1u128 << (dropped - 1);
    if rest > half || (rest == half && (inexact || mantissa & 1 == 1)) {
        mantissa += 1;
    }
    // value = mantissa * 2^exp2
    let mut exp2 = dropped as i64 - 64 - i64::from(shift);
    if mantissa == 1 << 53 {
        mantissa >>= 1;
        exp2 += 1;
    }
    let biased = (exp2 + 52 + 1023) as u64; // normal: see above
    f64::from_bits(biased << 52 | (mantissa & ((1 << 52) - 1)))
}

/// The digits from `b[i]` on, accumulated onto `m` (wrapping: the caller bounds the
/// count): the index after them, the new `m`, and how many there were.
#[inline]
fn digit_run(b: &[u8], mut i: usize, mut m: u64) -> (usize, u64, usize) {
    let from = i;
    while let Some(d) = b.get(i).map(|c| c.wrapping_sub(b'0')).filter(|&d| d < 10) {
        m = m.wrapping_mul(10).wrapping_add(d as u64);
        i += 1;
    }
    (i, m, i - from)
}

/// A significand of digits with one optional `.`, and its power of ten, with leading
/// zeros not counted; `None` past 19 significant digits.
fn long_significand(b: &[u8]) -> Option<(u64, i32)> {
    let (mut m, mut significant, mut exp, mut fraction) = (0u64, 0u32, 0i32, false);
    for &c in b {
        if c == b'.' {
            fraction = true;
            continue;
        }
        let d = (c - b'0') as u64; // the caller's digit runs: only digits and one '.'
        if m != 0 || d != 0 {
            significant += 1;
            if significant > 19 {
                return None;
            }
            m = m * 10 + d;
        }
        exp = exp.saturating_sub(fraction as i32);
    }
    Some((m, exp))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn same(t: &str) {
        let ours = parse_f64(t).map(f64::to_bits);
        let std = t.parse::<f64>().ok().map(f64::to_bits);
        assert_eq!(ours, std, "{t:?}");
    }

    #[test]
    fn agrees_with_std_on_edge_cases() {
        for t in [
            "0",
            "-0",
            "+0",
            "0.0",
            "-0.0",
            "1",
            "1.",
            ".5",
            ".",
            "-",
            "+",
            "",
            "e5",
            "1e",
            "1e+",
            "1e-",
            "1e22",
            "1e23",
            "9007199254740992",
            "9007199254740993",
            "9007199254740992e22",
            "1e-22",
            "1e-23",
            "0.1",
            "0.30000000000000004",
            "1234567890123456789",
            "12345678901234567890",
            "0.015719999999999998",
            "-0.015719999999999998",
            "9007199254740993.0",
            "9007199254740995.0",
            "4503599627370497.5",
            "18014398509481985.0",
            "18446744073709551615e-19",
            "18446744073709551615e-20",
            "1844674407370955161.5",
            "9007199254740993e-19",
            "9007199254740993e-20",
            "0.9999999999999999999",
            "0.00000000000000000001",
            "99999999999999999.99",
            "0.000000000000000000001",
            "0.0000000000000000000000000001",
            "00000000000000000000000000001.5",
            "1.5e0003",
            "1e100000000000",
            "1e-100000000000",
            "0e999999",
            "inf",
            "-inf",
            "NaN",
            "infinity",
            "1..2",
            "1.2.3",
            "1e2.5",
            "1_0",
            "0x10",
            " 1",
            "1 ",
            "--1",
            "+-1",
            "1e+-2",
            "٣",
        ] {
            same(t);
        }
    }

    proptest! {
        #[test]
        fn agrees_with_std_on_printed_floats(bits in any::<u64>()) {
            let v = f64::from_bits(bits);
            for t in [format!("{v}"), format!("{v:e}"), format!("{v:.3}"), format!("{v:.12e}")] {
                same(&t);
            }
        }

        /// The integer path: significands beyond 2^53 over powers of ten up to 10^19,
        /// written as fractions and with exponents.
        #[test]
        fn agrees_with_std_past_two_to_the_53(m in (1u64 << 53)..=u64::MAX, k in 1u32..=20) {
            let digits = m.to_string();
            let t = if (k as usize) < digits.len() {
                format!("{}.{}", &digits[..digits.len() - k as usize], &digits[digits.len() - k as usize..])
            } else {
                format!("0.{}{digits}", "0".repeat(k as usize - digits.len()))
            };
            same(&t);
            same(&format!("-{t}"));
            same(&format!("{m}e-{k}"));
        }

        #[test]
        fn agrees_with_std_on_decimal_strings(
            sign in "[-+]?",
            int in "[0-9]{0,12}",
            frac in proptest::option::of("[0-9]{0,12}"),
            exp in proptest::option::of(-30i32..30),
        ) {
            let mut t = format!("{sign}{int}");
            if let Some(f) = frac {
                t += &format!(".{f}");
            }
            if let Some(e) = exp {
                t += &format!("e{e}");
            }
            same(&t);
        }
    }
}
