//! Numbers as the outputs and messages show them.

use std::fmt::Write as _;

/// A float in the shortest form that reads back to the same bits.
pub fn num(out: &mut String, v: f64) {
    let a = v.abs();
    if v == 0.0 || (1e-4..1e15).contains(&a) || !v.is_finite() {
        let _ = write!(out, "{v}");
    } else {
        let _ = write!(out, "{v:e}");
    }
}

/// `t` to 12 significant digits, for messages: communication-point times `k h` carry
/// binary noise (`398.84000000000003`) that says nothing to a reader.
pub fn shown(t: f64) -> f64 {
    format!("{t:.11e}").parse().unwrap_or(t)
}

/// `v` with `digits` decimals, or `none` (a closed form that does not exist, such as
/// `s_switch` without strain feedback).
pub fn fixed_or_none(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "none".to_string(), |v| format!("{v:.digits$}"))
}

/// `v` in scientific notation with 6 decimals, or `none`.
pub fn sci_or_none(v: Option<f64>) -> String {
    v.map_or_else(|| "none".to_string(), |v| format!("{v:.6e}"))
}

#[cfg(test)]
mod shown_tests {
    use super::shown;

    #[test]
    fn shown_times_drop_the_binary_noise_only() {
        assert_eq!(shown(39884.0 * 0.01).to_string(), "398.84");
        assert_eq!(shown(0.0), 0.0);
        assert_eq!(shown(25.9484123456), 25.9484123456);
        assert_eq!(
            shown(25.948412345678),
            25.9484123457,
            "12 significant digits"
        );
        assert_eq!(shown(1e-300 * 3.0), 3e-300);
    }
}
