//! Forward pass with stored activations and backpropagation through time, for one window.
//!
//! The network is the kernel's: encoder LSTM over the `input_len` normalised samples, its
//! last hidden state (after dropout, if any) repeated as the decoder's input at each of the
//! `output_len` steps, a decoder LSTM, and one dense layer applied to every decoder step
//! (after dropout, if any). Equations as in PyTorch's `nn.LSTM`:
//!
//! ```text
//! z = W_x x + b_ih + W_h h + b_hh;   i, f, o = sigmoid(z_i, z_f, z_o);   g = tanh(z_g)
//! c' = f c + i g;   h' = o tanh(c')
//! ```
//!
//! and the backward pass, from `dh` (and `dc` carried from the step after):
//!
//! ```text
//! dc  = dh o (1 - tanh(c')^2) + dc_next      dc_next(step before) = dc f
//! dz_i = dc g i (1 - i)    dz_f = dc c f (1 - f)    dz_g = dc i (1 - g^2)
//! dz_o = dh tanh(c') o (1 - o)
//! dW_x += dz x^T   dW_h += dz h^T   db_ih = db_hh += dz   dh(step before) = W_h^T dz
//! ```
//!
//! The decoder's input is the same vector at every step, so its input projection is
//! computed once and its gradient is `(sum of dz over steps) r^T`.

use crate::params::Layout;
use crate::real::Real;
use crate::rng::SplitMix64;

/// Dropout masks of one window: `0` for a dropped unit, `1 / (1 - p)` for a kept one
/// (inverted dropout, as PyTorch's `nn.Dropout` in training mode).
#[derive(Debug, Clone, PartialEq)]
pub struct Masks<T> {
    /// On the repeated vector (the encoder's last hidden state), `H`: one mask for all
    /// decoder steps, since it is one vector.
    pub latent: Vec<T>,
    /// On each decoder output before the dense layer, `output_len x H`.
    pub decoder: Vec<T>,
}

impl<T: Real> Masks<T> {
    /// Masks that keep every unit (sized for `layout`).
    pub fn new(layout: &Layout) -> Masks<T> {
        let h = layout.arch.hidden;
        Masks {
            latent: vec![T::ONE; h],
            decoder: vec![T::ONE; layout.arch.output_len * h],
        }
    }

    /// Redraws the masks with drop probability `p` in `[0, 1)`, latent vector first.
    pub fn redraw(&mut self, p: f64, rng: &mut SplitMix64) {
        let keep = T::from_f64(1.0 / (1.0 - p));
        for m in self.latent.iter_mut().chain(self.decoder.iter_mut()) {
            *m = if rng.next_f64() < p { T::ZERO } else { keep };
        }
    }
}

/// Every buffer one window's forward and backward pass needs, sized once.
#[derive(Debug, Clone)]
pub struct Workspace<T> {
    x: Vec<T>,
    enc_gates: Vec<T>,
    enc_c: Vec<T>,
    enc_tc: Vec<T>,
    enc_h: Vec<T>,
    latent: Vec<T>,
    dec_proj: Vec<T>,
    dec_gates: Vec<T>,
    dec_c: Vec<T>,
    dec_tc: Vec<T>,
    dec_h: Vec<T>,
    dec_hd: Vec<T>,
    out: Vec<T>,
    dz: Vec<T>,
    dz_sum: Vec<T>,
    dh: Vec<T>,
    dh_next: Vec<T>,
    dc_next: Vec<T>,
}

impl<T: Real> Workspace<T> {
    /// Buffers for a layout.
    pub fn new(layout: &Layout) -> Workspace<T> {
        let a = layout.arch;
        let (f, h, l, o) = (a.features, a.hidden, a.input_len, a.output_len);
        let g = 4 * h;
        let z = |n: usize| vec![T::ZERO; n];
        Workspace {
            x: z(l * f),
            enc_gates: z(l * g),
            enc_c: z((l + 1) * h),
            enc_tc: z(l * h),
            enc_h: z((l + 1) * h),
            latent: z(h),
            dec_proj: z(g),
            dec_gates: z(o * g),
            dec_c: z((o + 1) * h),
            dec_tc: z(o * h),
            dec_h: z((o + 1) * h),
            dec_hd: z(o * h),
            out: z(o * f),
            dz: z(g),
            dz_sum: z(g),
            dh: z(h),
            dh_next: z(h),
            dc_next: z(h),
        }
    }

    /// The forecast of the last [`forward`] call, `output_len x F`, normalised units.
    pub fn output(&self) -> &[T] {
        &self.out
    }
}

#[inline]
fn axpy<T: Real>(y: &mut [T], a: T, x: &[T]) {
    for (y, &x) in y.iter_mut().zip(x) {
        *y += a * x;
    }
}

#[inline]
fn dot<T: Real>(a: &[T], b: &[T]) -> T {
    // Four partial sums: the order is fixed (so the result is), and the loop vectorises.
    let mut s = [T::ZERO; 4];
    let mut ca = a.chunks_exact(4);
    let mut cb = b.chunks_exact(4);
    for (x, y) in (&mut ca).zip(&mut cb) {
        for k in 0..4 {
            s[k] += x[k] * y[k];
        }
    }
    let mut t = (s[0] + s[1]) + (s[2] + s[3]);
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        t += *x * *y;
    }
    t
}

/// One LSTM step from pre-activations already in `z` (bias and input projection added):
/// adds the recurrent term, activates, and writes `c`, `tanh(c)` and `h`.
#[inline]
#[allow(clippy::too_many_arguments)] // the step's state, spelt out; a struct would only rename it
fn cell_step<T: Real>(
    z: &mut [T],
    w_h: &[T],
    h_prev: &[T],
    c_prev: &[T],
    c: &mut [T],
    tc: &mut [T],
    h: &mut [T],
    hidden: usize,
) {
    let g = 4 * hidden;
    for (j, &hp) in h_prev.iter().enumerate() {
        axpy(z, hp, &w_h[j * g..(j + 1) * g]);
    }
    T::activate_gates(z, hidden);
    let (i, rest) = z.split_at(hidden);
    let (f, rest) = rest.split_at(hidden);
    let (gg, _) = rest.split_at(hidden);
    for u in 0..hidden {
        c[u] = f[u] * c_prev[u] + i[u] * gg[u];
    }
    tc.copy_from_slice(c);
    T::tanh_all(tc);
    let o = &z[3 * hidden..];
    for u in 0..hidden {
        h[u] = o[u] * tc[u];
    }
}

/// Runs the forecaster on one normalised input window (`input_len x F`, row-major),
/// keeping every activation for [`backward`]. The forecast is [`Workspace::output`].
pub fn forward<T: Real>(
    layout: &Layout,
    params: &[T],
    input: &[f32],
    masks: Option<&Masks<T>>,
    ws: &mut Workspace<T>,
) {
    let a = layout.arch;
    let (f, h, l, o) = (a.features, a.hidden, a.input_len, a.output_len);
    let g = 4 * h;
    for (d, s) in ws.x.iter_mut().zip(input) {
        *d = T::from_f64(f64::from(*s));
    }

    // Encoder.
    let enc_w = &params[layout.enc_w.clone()];
    let (enc_wx, enc_wh) = enc_w.split_at(f * g);
    let (enc_bi, enc_bh) = (
        &params[layout.enc_bi.clone()],
        &params[layout.enc_bh.clone()],
    );
    ws.enc_c[..h].fill(T::ZERO);
    ws.enc_h[..h].fill(T::ZERO);
    for t in 0..l {
        let z = &mut ws.enc_gates[t * g..(t + 1) * g];
        for k in 0..g {
            z[k] = enc_bi[k] + enc_bh[k];
        }
        for k in 0..f {
            axpy(z, ws.x[t * f + k], &enc_wx[k * g..(k + 1) * g]);
        }
        let (c_prev, c) = ws.enc_c[t * h..(t + 2) * h].split_at_mut(h);
        let (h_prev, h_new) = ws.enc_h[t * h..(t + 2) * h].split_at_mut(h);
        cell_step(
            z,
            enc_wh,
            h_prev,
            c_prev,
            c,
            &mut ws.enc_tc[t * h..(t + 1) * h],
            h_new,
            h,
        );
    }

    // The repeated vector, and the decoder's constant input projection.
    ws.latent.copy_from_slice(&ws.enc_h[l * h..(l + 1) * h]);
    if let Some(m) = masks {
        for (x, k) in ws.latent.iter_mut().zip(&m.latent) {
            *x *= *k;
        }
    }
    let dec_w = &params[layout.dec_w.clone()];
    let (dec_wx, dec_wh) = dec_w.split_at(h * g);
    let (dec_bi, dec_bh) = (
        &params[layout.dec_bi.clone()],
        &params[layout.dec_bh.clone()],
    );
    for k in 0..g {
        ws.dec_proj[k] = dec_bi[k] + dec_bh[k];
    }
    for k in 0..h {
        axpy(&mut ws.dec_proj, ws.latent[k], &dec_wx[k * g..(k + 1) * g]);
    }

    // Decoder and dense layer.
    let dense_w = &params[layout.dense_w.clone()];
    let dense_b = &params[layout.dense_b.clone()];
    ws.dec_c[..h].fill(T::ZERO);
    ws.dec_h[..h].fill(T::ZERO);
    for t in 0..o {
        let z = &mut ws.dec_gates[t * g..(t + 1) * g];
        z.copy_from_slice(&ws.dec_proj);
        let (c_prev, c) = ws.dec_c[t * h..(t + 2) * h].split_at_mut(h);
        let (h_prev, h_new) = ws.dec_h[t * h..(t + 2) * h].split_at_mut(h);
        cell_step(
            z,
            dec_wh,
            h_prev,
            c_prev,
            c,
            &mut ws.dec_tc[t * h..(t + 1) * h],
            h_new,
            h,
        );
        let hd = &mut ws.dec_hd[t * h..(t + 1) * h];
        hd.copy_from_slice(h_new);
        if let Some(m) = masks {
            for (x, k) in hd.iter_mut().zip(&m.decoder[t * h..(t + 1) * h]) {
                *x *= *k;
            }
        }
        let y = &mut ws.out[t * f..(t + 1) * f];
        y.copy_from_slice(dense_b);
        for j in 0..h {
            axpy(y, hd[j], &dense_w[j * f..(j + 1) * f]);
        }
    }
}

/// The sum of squared errors of the last forward pass against `target` (`output_len x F`).
pub fn sum_squared_error<T: Real>(ws: &Workspace<T>, target: &[f32]) -> f64 {
    ws.out
        .iter()
        .zip(target)
        .map(|(y, t)| {
            let e = y.to_f64() - f64::from(*t);
            e * e
        })
        .sum()
}

/// Backpropagates `scale * sum((y - target)^2)` through the last [`forward`] call on this
/// workspace and adds the gradient into `grad` (the parameter layout). `masks` must be the
/// ones the forward pass used. Returns the sum of squared errors (f64).
pub fn backward<T: Real>(
    layout: &Layout,
    params: &[T],
    target: &[f32],
    scale: T,
    masks: Option<&Masks<T>>,
    ws: &mut Workspace<T>,
    grad: &mut [T],
) -> f64 {
    let a = layout.arch;
    let (f, h, l, o) = (a.features, a.hidden, a.input_len, a.output_len);
    let g = 4 * h;
    let sse = sum_squared_error(ws, target);
    let two_scale = scale + scale;

    let dense_w = &params[layout.dense_w.clone()];
    let dec_w = &params[layout.dec_w.clone()];
    let (dec_wx, dec_wh) = dec_w.split_at(h * g);
    let enc_w = &params[layout.enc_w.clone()];
    let (_, enc_wh) = enc_w.split_at(f * g);

    // Decoder, last step first.
    ws.dh_next.fill(T::ZERO);
    ws.dc_next.fill(T::ZERO);
    ws.dz_sum.fill(T::ZERO);
    let mut dy = [T::ZERO; 64];
    let dy = &mut dy[..f]; // features <= 32 (lstm_kernel::limits)
    for t in (0..o).rev() {
        for (k, d) in dy.iter_mut().enumerate() {
            *d = two_scale * (ws.out[t * f + k] - T::from_f64(f64::from(target[t * f + k])));
        }
        {
            let gb = &mut grad[layout.dense_b.clone()];
            for (gb, d) in gb.iter_mut().zip(dy.iter()) {
                *gb += *d;
            }
        }
        let hd = &ws.dec_hd[t * h..(t + 1) * h];
        {
            let gw = &mut grad[layout.dense_w.clone()];
            for j in 0..h {
                axpy(&mut gw[j * f..(j + 1) * f], hd[j], dy);
            }
        }
        for j in 0..h {
            let mut d = dot(&dense_w[j * f..(j + 1) * f], dy);
            if let Some(m) = masks {
                d *= m.decoder[t * h + j];
            }
            ws.dh[j] = d + ws.dh_next[j];
        }
        gate_grads(
            &ws.dec_gates[t * g..(t + 1) * g],
            &ws.dec_c[t * h..(t + 1) * h],
            &ws.dec_tc[t * h..(t + 1) * h],
            &ws.dh,
            &mut ws.dc_next,
            &mut ws.dz,
            h,
        );
        for (s, d) in ws.dz_sum.iter_mut().zip(&ws.dz) {
            *s += *d;
        }
        let h_prev = &ws.dec_h[t * h..(t + 1) * h];
        let gw = &mut grad[layout.dec_w.clone()];
        let (_, gwh) = gw.split_at_mut(h * g);
        for j in 0..h {
            axpy(&mut gwh[j * g..(j + 1) * g], h_prev[j], &ws.dz);
            ws.dh_next[j] = dot(&dec_wh[j * g..(j + 1) * g], &ws.dz);
        }
    }
    for r in [layout.dec_bi.clone(), layout.dec_bh.clone()] {
        for (gb, d) in grad[r].iter_mut().zip(&ws.dz_sum) {
            *gb += *d;
        }
    }
    {
        let gw = &mut grad[layout.dec_w.clone()];
        for k in 0..h {
            axpy(&mut gw[k * g..(k + 1) * g], ws.latent[k], &ws.dz_sum);
            let mut d = dot(&dec_wx[k * g..(k + 1) * g], &ws.dz_sum);
            if let Some(m) = masks {
                d *= m.latent[k];
            }
            ws.dh[k] = d;
        }
    }

    // Encoder, last step first; only the last hidden state feeds forward.
    ws.dc_next.fill(T::ZERO);
    ws.dz_sum.fill(T::ZERO);
    for t in (0..l).rev() {
        if t + 1 < l {
            ws.dh.copy_from_slice(&ws.dh_next);
        }
        gate_grads(
            &ws.enc_gates[t * g..(t + 1) * g],
            &ws.enc_c[t * h..(t + 1) * h],
            &ws.enc_tc[t * h..(t + 1) * h],
            &ws.dh,
            &mut ws.dc_next,
            &mut ws.dz,
            h,
        );
        for (s, d) in ws.dz_sum.iter_mut().zip(&ws.dz) {
            *s += *d;
        }
        let gw = &mut grad[layout.enc_w.clone()];
        let (gwx, gwh) = gw.split_at_mut(f * g);
        for k in 0..f {
            axpy(&mut gwx[k * g..(k + 1) * g], ws.x[t * f + k], &ws.dz);
        }
        let h_prev = &ws.enc_h[t * h..(t + 1) * h];
        for j in 0..h {
            axpy(&mut gwh[j * g..(j + 1) * g], h_prev[j], &ws.dz);
        }
        if t > 0 {
            for j in 0..h {
                ws.dh_next[j] = dot(&enc_wh[j * g..(j + 1) * g], &ws.dz);
            }
        }
    }
    for r in [layout.enc_bi.clone(), layout.enc_bh.clone()] {
        for (gb, d) in grad[r].iter_mut().zip(&ws.dz_sum) {
            *gb += *d;
        }
    }
    sse
}

/// Gate pre-activation gradients of one step. `gates` are the activated i, f, g, o;
/// `c_prev` the cell state before the step; `tc` = tanh of the cell state after it; `dh`
/// the gradient on the step's hidden output. Replaces `dc_next` by the gradient on
/// `c_prev` and writes `dz`.
#[inline]
fn gate_grads<T: Real>(
    gates: &[T],
    c_prev: &[T],
    tc: &[T],
    dh: &[T],
    dc_next: &mut [T],
    dz: &mut [T],
    h: usize,
) {
    let one = T::ONE;
    for u in 0..h {
        let (i, f, gg, o) = (gates[u], gates[h + u], gates[2 * h + u], gates[3 * h + u]);
        let dc = dh[u] * o * (one - tc[u] * tc[u]) + dc_next[u];
        dz[u] = dc * gg * i * (one - i);
        dz[h + u] = dc * c_prev[u] * f * (one - f);
        dz[2 * h + u] = dc * i * (one - gg * gg);
        dz[3 * h + u] = dh[u] * tc[u] * o * (one - o);
        dc_next[u] = dc * f;
    }
}
