//! Short forms for user-facing messages: numbers written compactly whatever their
//! magnitude (`1e300`, not 301 digits) and bounded excerpts of echoed input.

use std::fmt;

/// An `f64` for a message: plain between 1e-4 and 1e7 (`0.05`, `2000`), in exponent form
/// outside (`1e300`, `2.5e-9`), so it is never longer than about 24 characters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Num(pub f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let x = self.0;
        let a = x.abs();
        if x.is_finite() && x != 0.0 && !(1e-4..1e7).contains(&a) {
            write!(f, "{x:e}")
        } else {
            write!(f, "{x}")
        }
    }
}

/// At most `max` characters of `text` for a message, `...` appended when cut.
pub fn excerpt(text: &str, max: usize) -> String {
    let mut out: String = text.chars().take(max).collect();
    if text.chars().nth(max).is_some() {
        out.push_str("...");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_stay_short() {
        assert_eq!(Num(1e300).to_string(), "1e300");
        assert_eq!(Num(-1e-300).to_string(), "-1e-300");
        assert_eq!(Num(0.05).to_string(), "0.05");
        assert_eq!(Num(2000.0).to_string(), "2000");
        assert_eq!(Num(0.0).to_string(), "0");
        assert_eq!(Num(f64::NAN).to_string(), "NaN");
        assert_eq!(Num(f64::NEG_INFINITY).to_string(), "-inf");
        assert_eq!(Num(1.0 / 3.0 * 1e9).to_string(), "3.333333333333333e8");
        for k in -320..=308 {
            let x = 1.2345678901234567 * 10f64.powi(k);
            assert!(Num(x).to_string().len() <= 24, "{x:e}: {}", Num(x));
        }
    }

    #[test]
    fn excerpts_are_bounded() {
        assert_eq!(excerpt("abc", 5), "abc");
        assert_eq!(excerpt("abcdef", 3), "abc...");
        assert_eq!(excerpt("ééé", 2), "éé...");
    }
}
