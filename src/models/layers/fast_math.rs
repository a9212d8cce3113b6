//! Branch-free f32 `exp`, sigmoid and tanh for the fused kernels, written so that
//! the compiler vectorises loops over them (SSE2, which every x86-64 has). The tanh
//! is also the f32 tanh of the taped models (through [`super::activation`]).
//!
//! libm's `expf` is a call per element: in the fused GRU-D kernel its million
//! calls per batch (decays, gates, candidates) took about a fifth of the time.
//! Here exp(x) = 2^n e^r with n = round(x / ln 2) and |r| <= ln 2 / 2, e^r from its
//! degree-7 Taylor polynomial (truncation below 1e-8 relative); the error against
//! libm is a few ulps (`tests/fast_math.rs`). Inputs are clamped to the range where
//! 2^n is a normal f32, so the results never overflow to inf or flush to zero
//! there; NaN stays NaN, so a diverging loss is still caught.

const LOG2_E: f32 = std::f32::consts::LOG2_E;
/// ln 2 split in two so that n * LN2_HI is exact for |n| < 2^11 (Cody and Waite).
const LN2_HI: f32 = 0.693_145_75;
const LN2_LO: f32 = 1.428_606_8e-6;
/// Adding and subtracting 1.5 * 2^23 rounds an f32 of magnitude below 2^22 to an integer.
const ROUND_MAGIC: f32 = 12_582_912.0;
/// exp's argument is clamped to [MIN_ARG, MAX_ARG]: 2^n stays a normal number.
const MIN_ARG: f32 = -87.0;
const MAX_ARG: f32 = 88.0;

/// e^x in f32, within a few ulps of libm for x in [-87, 88]; e^-87 below, e^88 above.
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    let x = x.clamp(MIN_ARG, MAX_ARG);
    let shifted = x * LOG2_E + ROUND_MAGIC;
    let n = shifted - ROUND_MAGIC;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (1.0 / 2.0
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))))));
    // `shifted`'s low mantissa bits hold n: its bits are ROUND_MAGIC's plus n. Reading
    // them (instead of the saturating cast `n as i32`, a scalar compare-and-move per
    // element) keeps the loop vectorised; n is in [-126, 127], so 2^n is normal.
    let n_bits = shifted.to_bits().wrapping_sub(ROUND_MAGIC.to_bits());
    let scale = f32::from_bits(n_bits.wrapping_add(127) << 23);
    p * scale
}

/// 1 / (1 + e^-x).
#[inline(always)]
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp(-x))
}

/// Below this |x| [`tanh`] uses its series: 1 - exp(-2|x|) would cancel there.
const TANH_SERIES_BELOW: f32 = 0.0625;

/// tanh x = sign(x) (1 - e) / (1 + e) with e = exp(-2|x|); for |x| < 1/16 the series
/// x - x^3/3 + 2x^5/15 - 17x^7/315 (the next term is below 1e-11 relative). Within
/// 3.3 ulp of the exact value for every f32 (measured against f64 on a grid of one f32
/// in 37), so the same function serves the fused kernels and the candle op
/// [`super::activation::tanh`]. Both branches are computed and one is selected, which
/// keeps loops over it vectorisable; NaN stays NaN.
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    let ax = x.abs();
    let x2 = x * x;
    let series = x * (1.0 + x2 * (-1.0 / 3.0 + x2 * (2.0 / 15.0 + x2 * (-17.0 / 315.0))));
    let e = exp(-2.0 * ax);
    let closed = ((1.0 - e) / (1.0 + e)).copysign(x);
    if ax < TANH_SERIES_BELOW {
        series
    } else {
        closed
    }
}

/// exp(-relu(rate)): GRU-D's decay in (0, 1].
#[inline(always)]
pub fn decay(rate: f32) -> f32 {
    // Written out rather than `max(0.0)`, which would turn NaN into 0.
    exp(if rate < 0.0 { -0.0 } else { -rate })
}

/// d decay / d rate given the decay: -decay where the rate is non-negative (candle's
/// relu passes the gradient at 0), else 0.
#[inline(always)]
pub fn decay_slope(rate: f32, decay: f32) -> f32 {
    if rate >= 0.0 {
        -decay
    } else {
        0.0
    }
}

/// Applies `f` to every element (a separate function so the loop is vectorised).
#[inline(always)]
pub fn map_in_place(values: &mut [f32], f: impl Fn(f32) -> f32) {
    values.iter_mut().for_each(|v| *v = f(*v));
}

/// ln(1 + x) for x in [0, 1] (the softplus tail ln(1 + e^-|p|)), vectorisable: with
/// s = x / (2 + x) in [0, 1/3], ln(1 + x) = 2 atanh(s) = 2 s (1 + s^2/3 + ... + s^12/13);
/// the first omitted term is below 1.5e-8 relative.
#[inline(always)]
pub fn ln_1p_unit(x: f32) -> f32 {
    let s = x / (2.0 + x);
    let s2 = s * s;
    let series = 1.0
        + s2 * (1.0 / 3.0
            + s2 * (1.0 / 5.0 + s2 * (1.0 / 7.0 + s2 * (1.0 / 9.0 + s2 * (1.0 / 11.0 + s2 * (1.0 / 13.0))))));
    2.0 * s * series
}

/// softplus(p) = max(p, 0) + ln(1 + e^-|p|), without overflow.
#[inline(always)]
pub fn softplus(p: f32) -> f32 {
    p.max(0.0) + ln_1p_unit(exp(-p.abs()))
}
