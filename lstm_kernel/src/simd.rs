//! SIMD back ends for the fast kernel, and the fast activation functions.
//!
//! The kernel is written once, generic over [`Simd`], and instantiated three times: AVX-512,
//! AVX2 with FMA, and a scalar fallback. A back end is a zero-sized token that can only be
//! made after the CPU was checked for its instruction set, so holding one proves its
//! intrinsics are safe to run. [`KernelPath::detect`] picks the widest one, once, when a
//! [`crate::Forecaster`] is built.
//!
//! # Activations
//! `tanh` is a rational approximation (`x P(x^2) / Q(x^2)`, both of degree 3, a minimax fit
//! made by `scripts/fit_tanh.py`) on inputs clamped to +-7: 15 vector operations, the
//! division replaced by a refined reciprocal estimate. `sigmoid(x) = 0.5 * tanh(x / 2) + 0.5`; the
//! kernel folds the `x / 2` into the gate weights at construction, so every gate costs one
//! tanh and one fused multiply-add. The maximum absolute errors, measured against f64 by
//! the tests in this module, are below [`TANH_MAX_ABS_ERROR`] for tanh and half of it for
//! sigmoid, on every back end.
//!
//! NaN in gives NaN out (the clamps take NaN from the data operand); +-inf give +-1.

use std::ops::{Deref, DerefMut};

/// Upper bound on `|tanh_fast(x) - tanh(x)|` over all f32 inputs, on every back end
/// (asserted by this module's tests; measured maxima are 1.16e-6 with AVX-512, 1.19e-6 on
/// the AVX2 and scalar paths).
pub const TANH_MAX_ABS_ERROR: f32 = 1.5e-6;

/// Widest vector any back end uses, in f32 lanes. Every buffer of the kernel is padded to a
/// multiple of it, whatever path runs, so the buffers do not depend on the path.
pub const MAX_LANES: usize = 16;

/// Which implementation of the kernel runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum KernelPath {
    /// Plain Rust, one lane, no fused multiply-add: the fallback on any CPU.
    Scalar,
    /// x86-64 AVX2 with FMA, 8 lanes.
    Avx2Fma,
    /// x86-64 AVX-512F, 16 lanes.
    Avx512,
}

impl KernelPath {
    /// Every path, widest first.
    pub const ALL: [KernelPath; 3] = [KernelPath::Avx512, KernelPath::Avx2Fma, KernelPath::Scalar];

    /// The widest path this CPU runs.
    pub fn detect() -> KernelPath {
        KernelPath::ALL
            .into_iter()
            .find(|p| p.is_supported())
            .unwrap_or(KernelPath::Scalar)
    }

    /// Whether this CPU can run the path.
    pub fn is_supported(self) -> bool {
        match self {
            KernelPath::Scalar => true,
            KernelPath::Avx2Fma => Avx2Fma::new().is_some(),
            KernelPath::Avx512 => Avx512::new().is_some(),
        }
    }

    /// Short name, as printed in logs and benchmark tables.
    pub fn name(self) -> &'static str {
        match self {
            KernelPath::Scalar => "scalar",
            KernelPath::Avx2Fma => "avx2+fma",
            KernelPath::Avx512 => "avx512",
        }
    }
}

impl std::fmt::Display for KernelPath {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The operations the kernel needs from a vector unit. Loads and stores read or write the
/// first [`Simd::LANES`] elements of the slice (bounds-checked).
pub(crate) trait Simd: Copy {
    const LANES: usize;
    type V: Copy;
    fn load(self, s: &[f32]) -> Self::V;
    fn store(self, s: &mut [f32], v: Self::V);
    fn splat(self, x: f32) -> Self::V;
    fn add(self, a: Self::V, b: Self::V) -> Self::V;
    fn mul(self, a: Self::V, b: Self::V) -> Self::V;
    /// `a * b + c`, fused where the back end has FMA.
    fn mul_add(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// `1 / x` to about an ulp: the hardware estimate refined by one Newton step where the
    /// back end has one (a true division costs 4 to 8 times as much on AVX-512).
    fn recip(self, x: Self::V) -> Self::V;
    /// `min(hi, max(lo, x))`, returning NaN where `x` is NaN.
    fn clamp(self, x: Self::V, lo: Self::V, hi: Self::V) -> Self::V;
}

/// The scalar fallback.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Scalar;

impl Simd for Scalar {
    const LANES: usize = 1;
    type V = f32;
    #[inline(always)]
    fn load(self, s: &[f32]) -> f32 {
        s[0]
    }
    #[inline(always)]
    fn store(self, s: &mut [f32], v: f32) {
        s[0] = v;
    }
    #[inline(always)]
    fn splat(self, x: f32) -> f32 {
        x
    }
    #[inline(always)]
    fn add(self, a: f32, b: f32) -> f32 {
        a + b
    }
    #[inline(always)]
    fn mul(self, a: f32, b: f32) -> f32 {
        a * b
    }
    #[inline(always)]
    fn mul_add(self, a: f32, b: f32, c: f32) -> f32 {
        // Not f32::mul_add: without hardware FMA that is a slow libm call.
        a * b + c
    }
    #[inline(always)]
    fn recip(self, x: f32) -> f32 {
        1.0 / x
    }
    #[inline(always)]
    fn clamp(self, x: f32, lo: f32, hi: f32) -> f32 {
        // Written out so NaN falls through both comparisons (f32::clamp would too, but
        // f32::max/min would drop it).
        if x < lo {
            lo
        } else if x > hi {
            hi
        } else {
            x
        }
    }
}

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// What a back-end token holds: nothing on x86-64, where the token is made after a CPU
/// check; an uninhabited type elsewhere, where no such token can exist.
#[cfg(target_arch = "x86_64")]
type Proof = ();
#[cfg(not(target_arch = "x86_64"))]
type Proof = std::convert::Infallible;

/// Proof that the CPU runs AVX2 and FMA.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Avx2Fma {
    _proof: Proof,
}

/// Proof that the CPU runs AVX-512F.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Avx512 {
    _proof: Proof,
}

impl Avx2Fma {
    pub(crate) fn new() -> Option<Self> {
        #[cfg(target_arch = "x86_64")]
        if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            return Some(Avx2Fma { _proof: () });
        }
        None
    }
}

impl Avx512 {
    pub(crate) fn new() -> Option<Self> {
        #[cfg(target_arch = "x86_64")]
        if is_x86_feature_detected!("avx512f") {
            return Some(Avx512 { _proof: () });
        }
        None
    }
}

/// A computation generic over the back end; [`Backend::run`] instantiates it inside a
/// function compiled for the back end's instruction set. Implementations mark `run`
/// `#[inline(always)]` so that their whole body is compiled there.
pub(crate) trait Kernel {
    fn run<S: Simd>(self, s: S);
}

/// The back end a forecaster chose at construction, holding its proof token.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Backend {
    Scalar,
    Avx2Fma(Avx2Fma),
    Avx512(Avx512),
}

impl Backend {
    /// The back end for `path`, if this CPU runs it.
    pub(crate) fn new(path: KernelPath) -> Option<Backend> {
        match path {
            KernelPath::Scalar => Some(Backend::Scalar),
            KernelPath::Avx2Fma => Avx2Fma::new().map(Backend::Avx2Fma),
            KernelPath::Avx512 => Avx512::new().map(Backend::Avx512),
        }
    }

    pub(crate) fn path(self) -> KernelPath {
        match self {
            Backend::Scalar => KernelPath::Scalar,
            Backend::Avx2Fma(_) => KernelPath::Avx2Fma,
            Backend::Avx512(_) => KernelPath::Avx512,
        }
    }

    /// Runs `k` on this back end.
    #[inline]
    pub(crate) fn run<K: Kernel>(self, k: K) {
        match self {
            Backend::Scalar => k.run(Scalar),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the token was made after the CPU reported AVX2 and FMA.
            Backend::Avx2Fma(t) => unsafe { run_avx2(t, k) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the token was made after the CPU reported AVX-512F.
            Backend::Avx512(t) => unsafe { run_avx512(t, k) },
            #[cfg(not(target_arch = "x86_64"))]
            Backend::Avx2Fma(t) => match t._proof {},
            #[cfg(not(target_arch = "x86_64"))]
            Backend::Avx512(t) => match t._proof {},
        }
    }
}

/// # Safety
/// The CPU must support AVX2 and FMA (the token's existence proves it).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_avx2<K: Kernel>(t: Avx2Fma, k: K) {
    k.run(t)
}

/// # Safety
/// The CPU must support AVX-512F (the token's existence proves it).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn run_avx512<K: Kernel>(t: Avx512, k: K) {
    k.run(t)
}

/// Implements [`Simd`] for an x86 token; every intrinsic is sound because the token exists
/// only after the CPU reported the features (see `new`).
#[cfg(target_arch = "x86_64")]
macro_rules! x86_simd {
    ($token:ty, $lanes:expr, $v:ty, $loadu:ident, $storeu:ident, $set1:ident, $addf:ident,
     $mulf:ident, $fmadd:ident, $fnmadd:ident, $rcp:ident, $maxf:ident, $minf:ident) => {
        impl Simd for $token {
            const LANES: usize = $lanes;
            type V = $v;
            #[inline(always)]
            fn load(self, s: &[f32]) -> $v {
                let s = &s[..$lanes];
                // SAFETY: the token proves the CPU feature; `s` holds LANES floats.
                unsafe { $loadu(s.as_ptr()) }
            }
            #[inline(always)]
            fn store(self, s: &mut [f32], v: $v) {
                let s = &mut s[..$lanes];
                // SAFETY: the token proves the CPU feature; `s` holds LANES floats.
                unsafe { $storeu(s.as_mut_ptr(), v) }
            }
            #[inline(always)]
            fn splat(self, x: f32) -> $v {
                // SAFETY: the token proves the CPU feature.
                unsafe { $set1(x) }
            }
            #[inline(always)]
            fn add(self, a: $v, b: $v) -> $v {
                // SAFETY: the token proves the CPU feature.
                unsafe { $addf(a, b) }
            }
            #[inline(always)]
            fn mul(self, a: $v, b: $v) -> $v {
                // SAFETY: the token proves the CPU feature.
                unsafe { $mulf(a, b) }
            }
            #[inline(always)]
            fn mul_add(self, a: $v, b: $v, c: $v) -> $v {
                // SAFETY: the token proves the CPU feature.
                unsafe { $fmadd(a, b, c) }
            }
            #[inline(always)]
            fn recip(self, x: $v) -> $v {
                // SAFETY: the token proves the CPU feature.
                unsafe {
                    // r' = r (2 - x r): one Newton step squares the estimate's relative
                    // error (2^-12 or 2^-14) below f32's 2^-24.
                    let r = $rcp(x);
                    let e = $fnmadd(x, r, $set1(2.0));
                    $mulf(r, e)
                }
            }
            #[inline(always)]
            fn clamp(self, x: $v, lo: $v, hi: $v) -> $v {
                // max/min return their second operand when either is NaN: passing `x`
                // second keeps a NaN.
                // SAFETY: the token proves the CPU feature.
                unsafe { $minf(hi, $maxf(lo, x)) }
            }
        }
    };
}

#[cfg(target_arch = "x86_64")]
x86_simd!(
    Avx2Fma,
    8,
    __m256,
    _mm256_loadu_ps,
    _mm256_storeu_ps,
    _mm256_set1_ps,
    _mm256_add_ps,
    _mm256_mul_ps,
    _mm256_fmadd_ps,
    _mm256_fnmadd_ps,
    _mm256_rcp_ps,
    _mm256_max_ps,
    _mm256_min_ps
);

#[cfg(target_arch = "x86_64")]
x86_simd!(
    Avx512,
    16,
    __m512,
    _mm512_loadu_ps,
    _mm512_storeu_ps,
    _mm512_set1_ps,
    _mm512_add_ps,
    _mm512_mul_ps,
    _mm512_fmadd_ps,
    _mm512_fnmadd_ps,
    _mm512_rcp14_ps,
    _mm512_max_ps,
    _mm512_min_ps
);

// tanh(x) ~ x P(x^2) / Q(x^2) on [-TANH_CLAMP, TANH_CLAMP], a degree 3 over 3 minimax fit
// made by scripts/fit_tanh.py (which explains the choice of degree).
const TANH_CLAMP: f32 = 7.0;
const P0: f32 = 0.999_995_7;
const P1: f32 = 0.123_022_15;
const P2: f32 = 2.277_017e-3;
const P3: f32 = 3.930_146e-6;
const Q1: f32 = 0.456_340_63;
const Q2: f32 = 2.107_231_1e-2;
const Q3: f32 = 1.423_539_2e-4;

/// Fast tanh of every lane (see the module docs for its error and special values).
#[inline(always)]
pub(crate) fn tanh<S: Simd>(s: S, x: S::V) -> S::V {
    let c = |v: f32| s.splat(v);
    let x = s.clamp(x, c(-TANH_CLAMP), c(TANH_CLAMP));
    // Estrin's scheme rather than Horner's: the recurrence waits on every activation, so the
    // dependency chain (3 operations per polynomial instead of 3 in a row after y^2) counts.
    let y = s.mul(x, x);
    let y2 = s.mul(y, y);
    let p = s.mul_add(s.mul_add(c(P3), y, c(P2)), y2, s.mul_add(c(P1), y, c(P0)));
    let q = s.mul_add(s.mul_add(c(Q3), y, c(Q2)), y2, s.mul_add(c(Q1), y, c(1.0)));
    // q >= 1 for every x: the reciprocal is always defined. No clamp of the result: on
    // [-7, 7] |tanh| <= tanh(7) = 1 - 1.66e-6 and the error is below 1.2e-6, so the result
    // stays inside (-1, 1) (the range test checks the whole f32 line).
    s.mul(s.mul(p, x), s.recip(q))
}

/// The fast tanh of one value with the scalar path's arithmetic: no fused multiply-add, and
/// a true division where the vector paths refine a reciprocal estimate. Multiplies, adds and
/// divides round the same at every vector width, so a loop of it gives these bits on every
/// CPU however the compiler vectorises it. Training uses it, so that a model does not depend
/// on the CPU that trained it; the vector paths differ from it by a few ulps, within
/// [`TANH_MAX_ABS_ERROR`] of the true tanh like it.
#[inline(always)]
pub fn tanh_portable(x: f32) -> f32 {
    tanh(Scalar, x)
}

/// Applies the fast tanh in place with the given path, lane-wise; a tail shorter than the
/// path's vector is done by the scalar code. For tests and for callers that want the
/// kernel's exact activation.
///
/// # Panics
/// If `path` is not supported by this CPU ([`KernelPath::is_supported`]).
pub fn tanh_in_place(path: KernelPath, xs: &mut [f32]) {
    struct TanhAll<'a>(&'a mut [f32]);
    impl Kernel for TanhAll<'_> {
        #[inline(always)]
        fn run<S: Simd>(self, s: S) {
            let mut chunks = self.0.chunks_exact_mut(S::LANES);
            for c in &mut chunks {
                s.store(c, tanh(s, s.load(c)));
            }
            for x in chunks.into_remainder() {
                *x = tanh(Scalar, *x);
            }
        }
    }
    let backend = Backend::new(path)
        .unwrap_or_else(|| panic!("kernel path {path} is not supported by this CPU"));
    backend.run(TanhAll(xs));
}

/// `sigmoid(x) = 0.5 * tanh(x / 2) + 0.5` in place with the kernel's tanh; see
/// [`tanh_in_place`].
pub fn sigmoid_in_place(path: KernelPath, xs: &mut [f32]) {
    xs.iter_mut().for_each(|x| *x *= 0.5);
    tanh_in_place(path, xs);
    xs.iter_mut().for_each(|x| *x = 0.5 * *x + 0.5);
}

/// One cache line of floats: the unit of [`AlignedBuf`].
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Line([f32; MAX_LANES]);

/// A heap buffer of f32 aligned to 64 bytes, so that no vector load of the kernel splits a
/// cache line, zero-initialised and padded to whole lines.
#[derive(Clone)]
pub(crate) struct AlignedBuf {
    lines: Vec<Line>,
    len: usize,
}

impl AlignedBuf {
    /// `len` zeros (the allocation is rounded up to whole lines, also zero).
    pub(crate) fn zeroed(len: usize) -> AlignedBuf {
        AlignedBuf {
            lines: vec![Line([0.0; MAX_LANES]); len.div_ceil(MAX_LANES)],
            len,
        }
    }
}

impl Deref for AlignedBuf {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        // SAFETY: `Line` is `repr(C)` around `[f32; MAX_LANES]` with an alignment equal to
        // its size, so the lines are contiguous floats without padding, and `len` is at
        // most `lines.len() * MAX_LANES` by construction.
        unsafe { std::slice::from_raw_parts(self.lines.as_ptr().cast::<f32>(), self.len) }
    }
}

impl DerefMut for AlignedBuf {
    fn deref_mut(&mut self) -> &mut [f32] {
        // SAFETY: as in `deref`, and `&mut self` gives exclusive access to the lines.
        unsafe { std::slice::from_raw_parts_mut(self.lines.as_mut_ptr().cast::<f32>(), self.len) }
    }
}

/// Rounds `n` up to a multiple of `m`.
pub(crate) const fn round_up(n: usize, m: usize) -> usize {
    n.div_ceil(m) * m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paths() -> impl Iterator<Item = KernelPath> {
        KernelPath::ALL.into_iter().filter(|p| p.is_supported())
    }

    /// Every 16th f32 from 0 to past the clamp point, both signs, plus the tails.
    fn grid() -> Vec<f32> {
        let end = 9.0f32.to_bits();
        let mut xs: Vec<f32> = (0..end).step_by(16).map(f32::from_bits).collect();
        xs.extend([1e10, f32::MAX, 1e-30, f32::MIN_POSITIVE, 1e-45]);
        let negatives: Vec<f32> = xs.iter().map(|x| -x).collect();
        xs.extend(negatives);
        xs
    }

    #[test]
    fn tanh_error_is_within_the_stated_bound_on_every_path() {
        let xs = grid();
        for path in paths() {
            let mut ys = xs.clone();
            tanh_in_place(path, &mut ys);
            let worst = xs
                .iter()
                .zip(&ys)
                .map(|(&x, &y)| ((y as f64) - (x as f64).tanh()).abs())
                .fold(0.0f64, f64::max);
            eprintln!("tanh max abs error on {path}: {worst:e}");
            assert!(
                worst <= TANH_MAX_ABS_ERROR as f64,
                "{path}: max error {worst:e}"
            );
        }
    }

    #[test]
    fn sigmoid_error_is_within_half_the_tanh_bound_on_every_path() {
        let xs: Vec<f32> = (-200_000..200_000).map(|i| i as f32 * 1e-4).collect();
        for path in paths() {
            let mut ys = xs.clone();
            sigmoid_in_place(path, &mut ys);
            for (&x, &y) in xs.iter().zip(&ys) {
                let exact = 1.0 / (1.0 + (-(x as f64)).exp());
                let err = (y as f64 - exact).abs();
                // Half the tanh bound, plus the rounding of the two scalings.
                assert!(
                    err <= TANH_MAX_ABS_ERROR as f64 / 2.0 + 1.2e-7,
                    "{path}: sigmoid({x}) err {err:e}"
                );
            }
        }
    }

    #[test]
    fn activations_stay_in_range_over_the_whole_f32_line() {
        // Every 4096th bit pattern covers every exponent of both signs, NaNs included.
        let xs: Vec<f32> = (0..=u32::MAX).step_by(4096).map(f32::from_bits).collect();
        for path in paths() {
            let mut t = xs.clone();
            tanh_in_place(path, &mut t);
            let mut s = xs.clone();
            sigmoid_in_place(path, &mut s);
            for ((&x, &t), &s) in xs.iter().zip(&t).zip(&s) {
                if x.is_nan() {
                    assert!(t.is_nan() && s.is_nan(), "{path}: NaN must stay NaN");
                } else {
                    assert!((-1.0..=1.0).contains(&t), "{path}: tanh({x}) = {t}");
                    assert!((0.0..=1.0).contains(&s), "{path}: sigmoid({x}) = {s}");
                }
            }
        }
    }

    #[test]
    fn infinities_saturate_and_nan_propagates() {
        for path in paths() {
            let mut v = [0.5f32; MAX_LANES];
            v[..5].copy_from_slice(&[f32::INFINITY, f32::NEG_INFINITY, f32::NAN, 0.0, -0.0]);
            tanh_in_place(path, &mut v);
            // Saturated: the value of the approximation at the clamp point.
            assert!(
                (1.0 - v[0]) <= TANH_MAX_ABS_ERROR && v[1] == -v[0],
                "{path}: {v:?}"
            );
            assert!(v[2].is_nan(), "{path}");
            assert_eq!(v[3], 0.0, "{path}");
            let mut s = [0.0f32; MAX_LANES];
            s[..3].copy_from_slice(&[f32::INFINITY, f32::NEG_INFINITY, f32::NAN]);
            sigmoid_in_place(path, &mut s);
            assert!(
                1.0 - s[0] <= TANH_MAX_ABS_ERROR && s[1] <= TANH_MAX_ABS_ERROR,
                "{path}: {s:?}"
            );
            assert!(s[2].is_nan(), "{path}");
            assert_eq!(s[3], 0.5, "{path}");
        }
    }

    #[test]
    fn tanh_is_odd_on_a_fine_grid() {
        let xs: Vec<f32> = (0..100_000).map(|i| i as f32 * 1e-4).collect();
        for path in paths() {
            let mut pos = xs.clone();
            tanh_in_place(path, &mut pos);
            let mut neg: Vec<f32> = xs.iter().map(|x| -x).collect();
            tanh_in_place(path, &mut neg);
            // (Not monotone to the last bit: the rational's rounding wiggles by an ulp.)
            for i in 0..xs.len() {
                assert_eq!(pos[i], -neg[i], "{path}: odd at {}", xs[i]);
            }
        }
    }

    #[test]
    fn aligned_buffers_are_aligned_zeroed_and_padded() {
        let b = AlignedBuf::zeroed(37);
        assert_eq!(b.len(), 37);
        assert_eq!(b.as_ptr() as usize % 64, 0);
        assert!(b.iter().all(|&x| x == 0.0));
    }
}
