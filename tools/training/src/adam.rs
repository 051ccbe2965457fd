//! Adam (Kingma and Ba 2015) exactly as `torch.optim.Adam` applies it (no weight decay,
//! no amsgrad): bias corrections folded into the step size and the denominator.

use serde::{Deserialize, Serialize};

use crate::real::Real;

/// Adam's state and hyperparameters.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Adam<T> {
    /// Learning rate (PyTorch and Keras default 1e-3).
    pub lr: f64,
    /// First-moment decay (0.9).
    pub beta1: f64,
    /// Second-moment decay (0.999).
    pub beta2: f64,
    /// Denominator guard (PyTorch 1e-8; Keras 1e-7).
    pub eps: f64,
    /// First moments (a stored state is checked against the network).
    pub(crate) m: Vec<T>,
    /// Second moments.
    pub(crate) v: Vec<T>,
    t: u32,
}

impl<T: Real> Adam<T> {
    /// Adam for `n` parameters with PyTorch's defaults and learning rate `lr`.
    pub fn new(n: usize, lr: f64) -> Adam<T> {
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            m: vec![T::ZERO; n],
            v: vec![T::ZERO; n],
            t: 0,
        }
    }

    /// Steps taken.
    pub fn steps(&self) -> u32 {
        self.t
    }

    /// One update of `params` with `grad`:
    /// `m = b1 m + (1 - b1) g; v = b2 v + (1 - b2) g^2;`
    /// `p -= lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)`.
    pub fn step(&mut self, params: &mut [T], grad: &[T]) {
        self.t += 1;
        let t = i32::try_from(self.t).unwrap_or(i32::MAX);
        let bc1 = 1.0 - self.beta1.powi(t);
        let bc2 = 1.0 - self.beta2.powi(t);
        let step = T::from_f64(self.lr / bc1);
        let inv_sqrt_bc2 = T::from_f64(1.0 / bc2.sqrt());
        let (b1, b2) = (T::from_f64(self.beta1), T::from_f64(self.beta2));
        let (c1, c2) = (T::from_f64(1.0 - self.beta1), T::from_f64(1.0 - self.beta2));
        let eps = T::from_f64(self.eps);
        for (((p, g), m), v) in params
            .iter_mut()
            .zip(grad)
            .zip(&mut self.m)
            .zip(&mut self.v)
        {
            *m = b1 * *m + c1 * *g;
            *v = b2 * *v + c2 * *g * *g;
            *p -= step * *m / (v.sqrt() * inv_sqrt_bc2 + eps);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_step_moves_each_parameter_by_the_learning_rate() {
        // With bias correction the first step is lr * g / (|g| + eps) ~ lr * sign(g).
        let mut a = Adam::<f64>::new(3, 0.01);
        let mut p = vec![1.0, 1.0, 1.0];
        a.step(&mut p, &[2.0, -0.5, 0.0]);
        assert!((p[0] - 0.99).abs() < 1e-9);
        assert!((p[1] - 1.01).abs() < 1e-9);
        assert_eq!(p[2], 1.0);
    }

    #[test]
    fn minimises_a_quadratic() {
        let mut a = Adam::<f64>::new(1, 0.1);
        let mut p = vec![5.0];
        for _ in 0..500 {
            let g = [2.0 * (p[0] - 2.0)];
            a.step(&mut p, &g);
        }
        assert!((p[0] - 2.0).abs() < 1e-3, "{}", p[0]);
    }
}
