//! The transcendental functions of the solver, one implementation on every
//! target: the `libm` crate (pure Rust, a port of musl's libm).
//!
//! Why: `f64::sin`, `atan2`, `hypot` and the like call the platform's C
//! library natively (glibc for the command line) and compiler-builtins' port
//! of musl on wasm32 (the page). The two round differently in the last bit
//! for a few percent of arguments, and a tracker's iterations carry such a
//! bit into every later frame, so the command line's and the page's tracks
//! of the same pixels would differ. `+ − × ÷` and `sqrt` are IEEE-exact
//! everywhere (and Rust never fuses them into FMAs), so with these functions
//! every target gives the same bits. The solver calls these, never the std
//! methods, and nalgebra's routines that call std transcendentals inside
//! (its general SVD's `hypot`) are replaced where results depend on them
//! (the homography's SVD, `pnp/homography.rs`).
//!
//! Also [`max`] and [`min`] of `f64`: the std methods' values, without the
//! call they are in wasm32 (see [`max`]), for the per-pixel loops.

/// Sine (radians).
#[inline]
pub fn sin(x: f64) -> f64 {
    libm::sin(x)
}

/// Cosine (radians).
#[inline]
pub fn cos(x: f64) -> f64 {
    libm::cos(x)
}

/// `(sin x, cos x)`.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    libm::sincos(x)
}

/// Tangent (radians).
#[inline]
pub fn tan(x: f64) -> f64 {
    libm::tan(x)
}

/// Arcsine, radians in `[−π/2, π/2]`.
#[inline]
pub fn asin(x: f64) -> f64 {
    libm::asin(x)
}

/// Arccosine, radians in `[0, π]`.
#[inline]
pub fn acos(x: f64) -> f64 {
    libm::acos(x)
}

/// Arctangent, radians in `[−π/2, π/2]`.
#[inline]
pub fn atan(x: f64) -> f64 {
    libm::atan(x)
}

/// Four-quadrant arctangent of `y / x`, radians in `[−π, π]`.
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    libm::atan2(y, x)
}

/// `e^x`.
#[inline]
pub fn exp(x: f64) -> f64 {
    libm::exp(x)
}

/// Natural logarithm.
#[inline]
pub fn ln(x: f64) -> f64 {
    libm::log(x)
}

/// `ln(1 + x)`, accurate for small `x`.
#[inline]
pub fn ln_1p(x: f64) -> f64 {
    libm::log1p(x)
}

/// `x^y`.
#[inline]
pub fn powf(x: f64, y: f64) -> f64 {
    libm::pow(x, y)
}

/// `sqrt(x² + y²)` without undue overflow or underflow.
#[inline]
pub fn hypot(x: f64, y: f64) -> f64 {
    libm::hypot(x, y)
}

/// Cube root.
#[inline]
pub fn cbrt(x: f64) -> f64 {
    libm::cbrt(x)
}

/// The larger of `x` and `y`, the other where one is NaN: `f64::max`.
///
/// Written out in wasm32 for the per-scanline loops: wasm32 has no
/// instruction with these NaN rules, so there `f64::max` is a call into
/// compiler-builtins' `fmax`, and engines do not inline calls between wasm
/// functions by default. Natively `f64::max` is a few instructions, fewer
/// than the comparisons written out (17% more in refinement).
#[inline(always)]
pub fn max(x: f64, y: f64) -> f64 {
    if cfg!(target_arch = "wasm32") {
        max_by_comparison(x, y)
    } else {
        x.max(y)
    }
}

/// The smaller of `x` and `y`, the other where one is NaN: `f64::min`,
/// written out in wasm32 as [`max`] is.
#[inline(always)]
pub fn min(x: f64, y: f64) -> f64 {
    if cfg!(target_arch = "wasm32") {
        min_by_comparison(x, y)
    } else {
        x.min(y)
    }
}

/// [`max`] by comparisons, with x86-64's sign of zero.
#[inline(always)]
fn max_by_comparison(x: f64, y: f64) -> f64 {
    if x.is_nan() || x < y {
        y
    } else {
        x
    }
}

/// [`min`] by comparisons, with x86-64's sign of zero (compiler-builtins'
/// `fmin` gives `min(−0, +0) = +0`, x86-64 `−0`).
#[inline(always)]
fn min_by_comparison(x: f64, y: f64) -> f64 {
    if x.is_nan() || y < x {
        y
    } else {
        x
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    /// Bits, with every NaN as one (f64::max may return either NaN input).
    fn bits(x: f64) -> u64 {
        if x.is_nan() {
            u64::MAX
        } else {
            x.to_bits()
        }
    }

    const SPECIAL: [f64; 8] = [
        0.0,
        -0.0,
        1.0,
        -1.0,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NAN,
        f64::MIN_POSITIVE,
    ];

    #[test]
    fn max_and_min_by_comparison_are_the_std_ones_on_special_values() {
        for x in SPECIAL {
            for y in SPECIAL {
                let (max, min) = (
                    super::max_by_comparison(x, y),
                    super::min_by_comparison(x, y),
                );
                assert_eq!(bits(max), bits(x.max(y)), "max({x}, {y})");
                assert_eq!(bits(min), bits(x.min(y)), "min({x}, {y})");
            }
        }
    }

    proptest! {
        #[test]
        fn max_and_min_by_comparison_are_the_std_ones(x in any::<f64>(), y in any::<f64>()) {
            prop_assert_eq!(bits(super::max_by_comparison(x, y)), bits(x.max(y)));
            prop_assert_eq!(bits(super::min_by_comparison(x, y)), bits(x.min(y)));
        }
    }
}
