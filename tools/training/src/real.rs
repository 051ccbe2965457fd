//! The scalar type of training: f32 for speed, f64 for the gradient checks.

use std::fmt::Debug;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};
use tipguard_lstm_kernel::tanh_portable;

/// A floating-point type the training code is generic over.
///
/// `f32` is what trains: its activations are the supervisor kernel's own fast tanh (and the
/// sigmoid built from it, within [`tipguard_lstm_kernel::TANH_MAX_ABS_ERROR`]), so training
/// sees the non-linearity the deployed model runs, computed with the kernel's scalar
/// arithmetic ([`tanh_portable`]) so that it has the same bits on every CPU. `f64` uses exact
/// `tanh` and `exp` and is what the finite-difference and PyTorch gradient checks run in.
pub trait Real:
    Copy
    + Default
    + Debug
    + PartialOrd
    + Send
    + Sync
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
{
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// The nearest value of this type.
    fn from_f64(x: f64) -> Self;
    /// Widened to f64.
    fn to_f64(self) -> f64;
    /// Square root.
    fn sqrt(self) -> Self;
    /// `tanh` of every element, in place.
    fn tanh_all(xs: &mut [Self]);
    /// The LSTM gate activations on a `4H` pre-activation vector, in place: sigmoid on the
    /// i, f and o blocks, tanh on the g block (PyTorch's order i, f, g, o).
    fn activate_gates(z: &mut [Self], hidden: usize);
}

impl Real for f64 {
    const ZERO: f64 = 0.0;
    const ONE: f64 = 1.0;
    fn from_f64(x: f64) -> f64 {
        x
    }
    fn to_f64(self) -> f64 {
        self
    }
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    fn tanh_all(xs: &mut [f64]) {
        xs.iter_mut().for_each(|x| *x = x.tanh());
    }
    fn activate_gates(z: &mut [f64], hidden: usize) {
        for (k, x) in z.iter_mut().enumerate() {
            *x = if k / hidden == 2 {
                x.tanh()
            } else {
                1.0 / (1.0 + (-*x).exp())
            };
        }
    }
}

impl Real for f32 {
    const ZERO: f32 = 0.0;
    const ONE: f32 = 1.0;
    fn from_f64(x: f64) -> f32 {
        x as f32
    }
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn sqrt(self) -> f32 {
        f32::sqrt(self)
    }
    // Inlined, so that the AVX2 build of the training loops (`bptt`) runs them 8 wide.
    #[inline(always)]
    fn tanh_all(xs: &mut [f32]) {
        xs.iter_mut().for_each(|x| *x = tanh_portable(*x));
    }
    #[inline(always)]
    fn activate_gates(z: &mut [f32], hidden: usize) {
        // sigmoid(x) = (tanh(x / 2) + 1) / 2, as the kernel computes it.
        let sigmoid = |x: &mut f32| *x = 0.5 * tanh_portable(*x * 0.5) + 0.5;
        let (ifg, o) = z.split_at_mut(3 * hidden);
        let (i_f, g) = ifg.split_at_mut(2 * hidden);
        i_f.iter_mut().for_each(sigmoid);
        Self::tanh_all(g);
        o.iter_mut().for_each(sigmoid);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tipguard_lstm_kernel::KernelPath;

    /// Training's activations must have the same bits on every CPU, or a trained model, and
    /// a study resumed on another machine, would depend on the CPU it ran on: they are the
    /// kernel's tanh with its scalar path's arithmetic (no fused multiply-add, a true
    /// division), whichever path the kernel itself runs on this CPU. On a CPU whose kernel
    /// path is the scalar one this compares it with itself; on AVX2 or AVX-512 it is the
    /// check. (The AVX2 build of the training loops, where these are inlined, is compared
    /// with this build by `bptt`'s `avx2_and_portable_builds_give_the_same_bits`.)
    #[test]
    fn f32_activations_have_the_scalar_paths_bits_on_every_cpu() {
        let xs: Vec<f32> = (-90_000..90_000).map(|i| i as f32 * 1e-4).collect();
        let mut want = xs.clone();
        tipguard_lstm_kernel::tanh_in_place(KernelPath::Scalar, &mut want);
        let mut got = xs.clone();
        f32::tanh_all(&mut got);
        let differ = |a: &[f32], b: &[f32]| {
            a.iter()
                .zip(b)
                .zip(xs.iter().cycle())
                .filter(|((a, b), _)| a.to_bits() != b.to_bits())
                .map(|(_, x)| *x)
                .collect::<Vec<f32>>()
        };
        let bad = differ(&got, &want);
        assert!(
            bad.is_empty(),
            "tanh differs from the scalar path's at {} of {} values, first at x = {:?}",
            bad.len(),
            xs.len(),
            bad.first()
        );
        // The gates: the same values in each of the four (i, f, g, o), so the sigmoids see
        // the clamp too.
        let h = xs.len();
        let z: Vec<f32> = xs.iter().cycle().take(4 * h).copied().collect();
        let mut gates = z.clone();
        f32::activate_gates(&mut gates, h);
        let mut want = z.clone();
        for (k, x) in want.iter_mut().enumerate() {
            if k / h != 2 {
                *x *= 0.5;
            }
        }
        tipguard_lstm_kernel::tanh_in_place(KernelPath::Scalar, &mut want);
        for (k, x) in want.iter_mut().enumerate() {
            if k / h != 2 {
                *x = 0.5 * *x + 0.5;
            }
        }
        let bad = differ(&gates, &want);
        assert!(
            bad.is_empty(),
            "the gates differ from the scalar path's at {} values, first at x = {:?}",
            bad.len(),
            bad.first()
        );
    }

    #[test]
    fn f32_gates_match_the_exact_f64_gates() {
        let hidden = 5;
        let z64: Vec<f64> = (0..4 * hidden).map(|k| (k as f64 - 9.5) * 0.7).collect();
        let mut a = z64.clone();
        f64::activate_gates(&mut a, hidden);
        let mut b: Vec<f32> = z64.iter().map(|&x| x as f32).collect();
        f32::activate_gates(&mut b, hidden);
        for (k, (x, y)) in a.iter().zip(&b).enumerate() {
            assert!((x - f64::from(*y)).abs() < 1e-5, "gate {k}: {x} vs {y}");
            if k / hidden != 2 {
                assert!((0.0..=1.0).contains(y), "sigmoid out of [0, 1]: {y}");
            }
        }
    }
}
