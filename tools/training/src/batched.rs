//! The forward and backward passes of [`crate::bptt`] over up to [`LANES`] windows at once,
//! with the same bits.
//!
//! Every activation is stored lane-minor (`row * LANES + lane`, one window a lane), so each
//! gate product becomes a matrix-matrix product (`4H x n` weights times `n x LANES`
//! activations) held in registers as blocks of 8 gate rows by the 8 lanes: eight independent
//! chains of adds in every block (the window-at-a-time pass's narrow column blocks have one or
//! two), and each weight loaded once for eight windows.
//!
//! **The same bits as [`crate::bptt`], window by window.** Every value of a lane is computed
//! with the same operations in the same order as the window-at-a-time pass computes it for
//! that window (each sum over its inputs in ascending order, the same activations, no fused
//! multiply-add), and the gradient is added in window order, each window's terms in the
//! order the reference adds them (the weight gradients by the reference's own
//! `outer_acc`, on each window's contiguous copy). So a batch trained either way gives the
//! same parameters to the bit; `tests` check it on every part of the gradient, with and
//! without dropout. The products whose terms the reference adds window after window (the
//! weight gradients) run at the reference's speed; the rest is what batching speeds up.

use crate::bptt::{Masks, Transposed, outer_acc, padded, use_avx2};
use crate::params::Layout;
use crate::real::Real;

/// Windows a batched pass carries (one AVX2 register of f32 per activation).
pub const LANES: usize = 8;
const L: usize = LANES;

/// Every buffer a batched forward and backward pass needs, sized once for a layout.
#[derive(Debug, Clone)]
pub struct BatchWorkspace<T> {
    /// Windows in the last forward pass, 1 to [`LANES`].
    n: usize,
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
    dy: Vec<T>,
    dense_wt: Vec<T>,
    dz: Vec<T>,
    enc_dz: Vec<T>,
    dec_dz: Vec<T>,
    dz_sum: Vec<T>,
    dh: Vec<T>,
    dh_next: Vec<T>,
    dc_next: Vec<T>,
    /// Every window's copies, contiguous per window (window `b` at `b * rows`), as the
    /// reference's weight-gradient products read them: inputs, hidden states, gate
    /// gradients, and the decoder's small ones.
    win_x: Vec<T>,
    win_h: Vec<T>,
    win_dz: Vec<T>,
    win_small: Vec<T>,
}

impl<T: Real> BatchWorkspace<T> {
    /// Buffers for a layout.
    pub fn new(layout: &Layout) -> BatchWorkspace<T> {
        let a = layout.arch;
        let (f, h, l, o) = (a.features, a.hidden, a.input_len, a.output_len);
        let g = 4 * h;
        let z = |n: usize| vec![T::ZERO; n * L];
        BatchWorkspace {
            n: 0,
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
            dy: z(o * f),
            dense_wt: vec![T::ZERO; f * h],
            dz: z(g),
            enc_dz: z(l * g),
            dec_dz: z(o * g),
            dz_sum: z(g),
            // Padded like the transposed weights, so `W^T dz` runs in whole blocks of rows.
            dh: z(padded(h)),
            dh_next: z(padded(h)),
            dc_next: z(h),
            win_x: z((l * f).max(h)),
            win_h: z((l.max(o) + 1) * h),
            win_dz: z(l.max(o) * g),
            win_small: z(o * f + o * h + g),
        }
    }

    /// Copies the forecast of window `lane` of the last forward pass (`output_len x F`,
    /// normalised units) into `dst`.
    pub fn output_into(&self, lane: usize, dst: &mut [T]) {
        for (k, d) in dst.iter_mut().enumerate() {
            *d = self.out[k * L + lane];
        }
    }
}

/// `z[c * L + b] += sum_j a[j * L + b] * w[j * ld + c0 + c]` for `c < R`, every lane, the sum
/// over `j < n` in ascending order, the block in registers.
#[inline(always)]
fn gemm_rows<T: Real, const R: usize>(
    z: &mut [T],
    a: &[T],
    n: usize,
    w: &[T],
    ld: usize,
    c0: usize,
) {
    let mut acc = [[T::ZERO; L]; R];
    for (r, acc) in acc.iter_mut().enumerate() {
        acc.copy_from_slice(&z[(c0 + r) * L..(c0 + r + 1) * L]);
    }
    for j in 0..n {
        let aj: &[T; L] = a[j * L..(j + 1) * L].try_into().expect("L values");
        let wr: &[T; R] = w[j * ld + c0..j * ld + c0 + R]
            .try_into()
            .expect("R values");
        for r in 0..R {
            let wv = wr[r];
            for b in 0..L {
                acc[r][b] += aj[b] * wv;
            }
        }
    }
    for (r, acc) in acc.iter().enumerate() {
        z[(c0 + r) * L..(c0 + r + 1) * L].copy_from_slice(acc);
    }
}

/// `z[c * L + b] += sum_j a[j * L + b] * w[j * ld + c]` for every `c < cols` and lane, the sum
/// over `j < n` ascending: each lane's `gemv_acc` of the reference, in blocks of 8 rows.
#[inline(always)]
fn gemm_acc<T: Real>(z: &mut [T], a: &[T], n: usize, w: &[T], ld: usize, cols: usize) {
    let mut c0 = 0;
    while c0 + 8 <= cols {
        gemm_rows::<T, 8>(z, a, n, w, ld, c0);
        c0 += 8;
    }
    if c0 + 4 <= cols {
        gemm_rows::<T, 4>(z, a, n, w, ld, c0);
        c0 += 4;
    }
    if c0 + 2 <= cols {
        gemm_rows::<T, 2>(z, a, n, w, ld, c0);
        c0 += 2;
    }
    if c0 < cols {
        gemm_rows::<T, 1>(z, a, n, w, ld, c0);
    }
}

/// `z[c * L + b] = bias_a[c] + bias_b[c]` for every row `c` and lane.
#[inline(always)]
fn biases<T: Real>(z: &mut [T], bias_a: &[T], bias_b: &[T]) {
    for (c, row) in z.chunks_exact_mut(L).enumerate() {
        row.fill(bias_a[c] + bias_b[c]);
    }
}

/// One LSTM step of every lane from pre-activations in `z` (biases and input projection
/// added), as the reference's `cell_step`.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // the step's state, spelt out as the reference's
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
    gemm_acc(z, h_prev, hidden, w_h, g, g);
    T::activate_gates(z, hidden * L);
    let n = hidden * L;
    let (i, rest) = z.split_at(n);
    let (f, rest) = rest.split_at(n);
    let (gg, o) = rest.split_at(n);
    for k in 0..n {
        c[k] = f[k] * c_prev[k] + i[k] * gg[k];
    }
    tc.copy_from_slice(c);
    T::tanh_all(tc);
    for k in 0..n {
        h[k] = o[k] * tc[k];
    }
}

/// Runs the forecaster on `inputs` (1 to [`LANES`] normalised windows, `input_len x F`
/// each), keeping every activation for [`backward`]; `masks`, when given, holds one set per
/// window. Lane `k`'s forecast ([`BatchWorkspace::output_into`]) has the bits
/// `bptt::forward` gives for `inputs[k]`. Compiled for the baseline x86-64 and for AVX2 like
/// the reference, with the same bits.
///
/// # Panics
/// If `inputs` is empty or longer than [`LANES`], or `masks` has another length.
pub fn forward<T: Real>(
    layout: &Layout,
    params: &[T],
    inputs: &[&[f32]],
    masks: Option<&[Masks<T>]>,
    ws: &mut BatchWorkspace<T>,
) {
    assert!(
        (1..=L).contains(&inputs.len()) && masks.is_none_or(|m| m.len() == inputs.len()),
        "a batched pass takes 1 to {L} windows and one set of masks each"
    );
    #[cfg(target_arch = "x86_64")]
    if use_avx2() {
        // SAFETY: the CPU supports AVX2 (detected at run time by `use_avx2`).
        unsafe { forward_avx2(layout, params, inputs, masks, ws) };
        return;
    }
    forward_impl(layout, params, inputs, masks, ws);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn forward_avx2<T: Real>(
    layout: &Layout,
    params: &[T],
    inputs: &[&[f32]],
    masks: Option<&[Masks<T>]>,
    ws: &mut BatchWorkspace<T>,
) {
    forward_impl(layout, params, inputs, masks, ws);
}

#[inline(always)]
fn forward_impl<T: Real>(
    layout: &Layout,
    params: &[T],
    inputs: &[&[f32]],
    masks: Option<&[Masks<T>]>,
    ws: &mut BatchWorkspace<T>,
) {
    let a = layout.arch;
    let (f, h, l, o) = (a.features, a.hidden, a.input_len, a.output_len);
    let g = 4 * h;
    ws.n = inputs.len();
    // Lanes past the last window compute on zeros and are never read.
    ws.x.fill(T::ZERO);
    for (b, input) in inputs.iter().enumerate() {
        for (k, s) in input.iter().enumerate() {
            ws.x[k * L + b] = T::from_f64(f64::from(*s));
        }
    }
    let lane_mask = |pick: &dyn Fn(&Masks<T>) -> &[T], dst: &mut [T]| {
        if let Some(m) = masks {
            for (b, m) in m.iter().enumerate() {
                for (u, k) in pick(m).iter().enumerate() {
                    dst[u * L + b] *= *k;
                }
            }
        }
    };

    // Encoder.
    let enc_w = &params[layout.enc_w.clone()];
    let (enc_wx, enc_wh) = enc_w.split_at(f * g);
    let (enc_bi, enc_bh) = (
        &params[layout.enc_bi.clone()],
        &params[layout.enc_bh.clone()],
    );
    let (hl, gl) = (h * L, g * L);
    ws.enc_c[..hl].fill(T::ZERO);
    ws.enc_h[..hl].fill(T::ZERO);
    for t in 0..l {
        let z = &mut ws.enc_gates[t * gl..(t + 1) * gl];
        biases(z, enc_bi, enc_bh);
        gemm_acc(z, &ws.x[t * f * L..(t + 1) * f * L], f, enc_wx, g, g);
        let (c_prev, c) = ws.enc_c[t * hl..(t + 2) * hl].split_at_mut(hl);
        let (h_prev, h_new) = ws.enc_h[t * hl..(t + 2) * hl].split_at_mut(hl);
        cell_step(
            z,
            enc_wh,
            h_prev,
            c_prev,
            c,
            &mut ws.enc_tc[t * hl..(t + 1) * hl],
            h_new,
            h,
        );
    }

    // The repeated vector, and the decoder's constant input projection.
    ws.latent.copy_from_slice(&ws.enc_h[l * hl..(l + 1) * hl]);
    lane_mask(&|m| &m.latent, &mut ws.latent);
    let dec_w = &params[layout.dec_w.clone()];
    let (dec_wx, dec_wh) = dec_w.split_at(h * g);
    let (dec_bi, dec_bh) = (
        &params[layout.dec_bi.clone()],
        &params[layout.dec_bh.clone()],
    );
    biases(&mut ws.dec_proj, dec_bi, dec_bh);
    gemm_acc(&mut ws.dec_proj, &ws.latent, h, dec_wx, g, g);

    // Decoder and dense layer.
    let dense_w = &params[layout.dense_w.clone()];
    let dense_b = &params[layout.dense_b.clone()];
    ws.dec_c[..hl].fill(T::ZERO);
    ws.dec_h[..hl].fill(T::ZERO);
    for t in 0..o {
        let z = &mut ws.dec_gates[t * gl..(t + 1) * gl];
        z.copy_from_slice(&ws.dec_proj);
        let (c_prev, c) = ws.dec_c[t * hl..(t + 2) * hl].split_at_mut(hl);
        let (h_prev, h_new) = ws.dec_h[t * hl..(t + 2) * hl].split_at_mut(hl);
        cell_step(
            z,
            dec_wh,
            h_prev,
            c_prev,
            c,
            &mut ws.dec_tc[t * hl..(t + 1) * hl],
            h_new,
            h,
        );
        let hd = &mut ws.dec_hd[t * hl..(t + 1) * hl];
        hd.copy_from_slice(h_new);
        lane_mask(&|m| &m.decoder[t * h..(t + 1) * h], hd);
        let y = &mut ws.out[t * f * L..(t + 1) * f * L];
        for (k, row) in y.chunks_exact_mut(L).enumerate() {
            row.fill(dense_b[k]);
        }
        gemm_acc(y, hd, h, dense_w, f, f);
    }
}

/// Backpropagates `scale * sum((y - target)^2)` through the last [`forward`] call (one
/// target a window, `output_len x F`) and adds the gradient into `grad` window by window,
/// in lane order; adds each window's sum of squared errors to `sse` in that order. `masks`
/// must be the forward pass's. `grad` and `sse` end with the bits that `bptt::backward`,
/// called on each window in turn, leaves.
///
/// # Panics
/// If `targets` or `masks` does not hold one entry per window of the forward pass.
#[allow(clippy::too_many_arguments)] // the pass's inputs, outputs and scratch, as the reference's
pub fn backward<T: Real>(
    layout: &Layout,
    params: &[T],
    targets: &[&[f32]],
    scale: T,
    masks: Option<&[Masks<T>]>,
    wt: &Transposed<T>,
    ws: &mut BatchWorkspace<T>,
    grad: &mut [T],
    sse: &mut f64,
) {
    assert!(
        targets.len() == ws.n && masks.is_none_or(|m| m.len() == ws.n),
        "one target and one set of masks for each of the forward pass's {} windows",
        ws.n
    );
    #[cfg(target_arch = "x86_64")]
    if use_avx2() {
        // SAFETY: the CPU supports AVX2 (detected at run time by `use_avx2`).
        unsafe { backward_avx2(layout, params, targets, scale, masks, wt, ws, grad, sse) };
        return;
    }
    backward_impl(layout, params, targets, scale, masks, wt, ws, grad, sse);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)] // as `backward`
fn backward_avx2<T: Real>(
    layout: &Layout,
    params: &[T],
    targets: &[&[f32]],
    scale: T,
    masks: Option<&[Masks<T>]>,
    wt: &Transposed<T>,
    ws: &mut BatchWorkspace<T>,
    grad: &mut [T],
    sse: &mut f64,
) {
    backward_impl(layout, params, targets, scale, masks, wt, ws, grad, sse);
}

/// Copies the first `n` lanes of `rows` lane-minor rows into `dst`, each window's rows
/// contiguous (window `b` at `b * rows`): one pass reading `src` in order.
#[inline(always)]
fn unlace<T: Real>(dst: &mut [T], src: &[T], rows: usize, n: usize) {
    for (k, lanes) in src[..rows * L].chunks_exact(L).enumerate() {
        for (b, v) in lanes[..n].iter().enumerate() {
            dst[b * rows + k] = *v;
        }
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)] // as `backward`
fn backward_impl<T: Real>(
    layout: &Layout,
    params: &[T],
    targets: &[&[f32]],
    scale: T,
    masks: Option<&[Masks<T>]>,
    wt: &Transposed<T>,
    ws: &mut BatchWorkspace<T>,
    grad: &mut [T],
    sse: &mut f64,
) {
    let a = layout.arch;
    let (f, h, l, o) = (a.features, a.hidden, a.input_len, a.output_len);
    let g = 4 * h;
    let n = ws.n;
    let two_scale = scale + scale;
    // Each window's summed squared error (f64, in its values' order) and output gradient.
    for (b, target) in targets.iter().enumerate() {
        let mut s = 0.0;
        for (k, t) in target.iter().enumerate() {
            let y = ws.out[k * L + b];
            let e = y.to_f64() - f64::from(*t);
            s += e * e;
            ws.dy[k * L + b] = two_scale * (y - T::from_f64(f64::from(*t)));
        }
        *sse += s;
    }
    let dense_w = &params[layout.dense_w.clone()];
    for j in 0..h {
        for k in 0..f {
            ws.dense_wt[k * h + j] = dense_w[j * f + k];
        }
    }

    // Decoder, last step first.
    ws.dh_next.fill(T::ZERO);
    ws.dc_next.fill(T::ZERO);
    ws.dz_sum.fill(T::ZERO);
    for t in (0..o).rev() {
        ws.dh.fill(T::ZERO);
        gemm_acc(
            &mut ws.dh,
            &ws.dy[t * f * L..(t + 1) * f * L],
            f,
            &ws.dense_wt,
            h,
            h,
        );
        if let Some(m) = masks {
            for (b, m) in m.iter().enumerate() {
                for u in 0..h {
                    ws.dh[u * L + b] *= m.decoder[t * h + u];
                }
            }
        }
        for (d, next) in ws.dh.iter_mut().zip(&ws.dh_next) {
            *d += *next;
        }
        step_back(ws, Lstm::Decoder, t, h);
        ws.dh_next.fill(T::ZERO);
        gemm_acc(&mut ws.dh_next, &ws.dz, g, &wt.dec_wh, wt.stride, wt.stride);
    }
    // The decoder's parameters, window by window, each in the reference's order.
    let (dy_rows, hd_rows, dec_rows) = (o * f, o * h, (o + 1) * h);
    {
        let (dy, rest) = ws.win_small.split_at_mut(n * dy_rows);
        let (hd, rest) = rest.split_at_mut(n * hd_rows);
        let (dzs, _) = rest.split_at_mut(n * g);
        unlace(dy, &ws.dy, dy_rows, n);
        unlace(hd, &ws.dec_hd, hd_rows, n);
        unlace(dzs, &ws.dz_sum, g, n);
        unlace(&mut ws.win_h, &ws.dec_h, dec_rows, n);
        unlace(&mut ws.win_dz, &ws.dec_dz, o * g, n);
        unlace(&mut ws.win_x, &ws.latent, h, n);
        for b in 0..n {
            let dy = &dy[b * dy_rows..(b + 1) * dy_rows];
            let hd = &hd[b * hd_rows..(b + 1) * hd_rows];
            let dzs = &dzs[b * g..(b + 1) * g];
            {
                let gb = &mut grad[layout.dense_b.clone()];
                for t in (0..o).rev() {
                    for (gb, d) in gb.iter_mut().zip(&dy[t * f..(t + 1) * f]) {
                        *gb += *d;
                    }
                }
            }
            {
                let gw = &mut grad[layout.dense_w.clone()];
                for t in (0..o).rev() {
                    let dy = &dy[t * f..(t + 1) * f];
                    for j in 0..h {
                        let a = hd[t * h + j];
                        for (w, d) in gw[j * f..(j + 1) * f].iter_mut().zip(dy) {
                            *w += a * *d;
                        }
                    }
                }
            }
            {
                let gw = &mut grad[layout.dec_w.clone()];
                let (_, gwh) = gw.split_at_mut(h * g);
                outer_acc(
                    gwh,
                    &ws.win_h[b * dec_rows..(b + 1) * dec_rows],
                    h,
                    &ws.win_dz[b * o * g..(b + 1) * o * g],
                    h,
                    g,
                    o,
                );
            }
            for r in [layout.dec_bi.clone(), layout.dec_bh.clone()] {
                for (gb, d) in grad[r].iter_mut().zip(dzs) {
                    *gb += *d;
                }
            }
            let gw = &mut grad[layout.dec_w.clone()];
            let latent = &ws.win_x[b * h..(b + 1) * h];
            for k in 0..h {
                let lat = latent[k];
                for (w, d) in gw[k * g..(k + 1) * g].iter_mut().zip(dzs) {
                    *w += lat * *d;
                }
            }
        }
    }
    ws.dh.fill(T::ZERO);
    gemm_acc(&mut ws.dh, &ws.dz_sum, g, &wt.dec_wx, wt.stride, wt.stride);
    if let Some(m) = masks {
        for (b, m) in m.iter().enumerate() {
            for u in 0..h {
                ws.dh[u * L + b] *= m.latent[u];
            }
        }
    }

    // Encoder, last step first; only the last hidden state feeds forward.
    ws.dc_next.fill(T::ZERO);
    ws.dz_sum.fill(T::ZERO);
    for t in (0..l).rev() {
        if t + 1 < l {
            ws.dh.copy_from_slice(&ws.dh_next);
        }
        step_back(ws, Lstm::Encoder, t, h);
        if t > 0 {
            ws.dh_next.fill(T::ZERO);
            gemm_acc(&mut ws.dh_next, &ws.dz, g, &wt.enc_wh, wt.stride, wt.stride);
        }
    }
    let (x_rows, h_rows, dz_rows) = (l * f, (l + 1) * h, l * g);
    unlace(&mut ws.win_x, &ws.x, x_rows, n);
    unlace(&mut ws.win_h, &ws.enc_h, h_rows, n);
    unlace(&mut ws.win_dz, &ws.enc_dz, dz_rows, n);
    unlace(&mut ws.win_small, &ws.dz_sum, g, n);
    for b in 0..n {
        let gw = &mut grad[layout.enc_w.clone()];
        let (gwx, gwh) = gw.split_at_mut(f * g);
        let dz = &ws.win_dz[b * dz_rows..(b + 1) * dz_rows];
        outer_acc(gwx, &ws.win_x[b * x_rows..(b + 1) * x_rows], f, dz, f, g, l);
        outer_acc(gwh, &ws.win_h[b * h_rows..(b + 1) * h_rows], h, dz, h, g, l);
        let dzs = &ws.win_small[b * g..(b + 1) * g];
        for r in [layout.enc_bi.clone(), layout.enc_bh.clone()] {
            for (gb, d) in grad[r].iter_mut().zip(dzs) {
                *gb += *d;
            }
        }
    }
}

/// The autoencoder's two LSTMs, as a backward step names them.
#[derive(Debug, Clone, Copy)]
enum Lstm {
    Encoder,
    Decoder,
}

/// One backward step of `lstm` at step `t` for every lane, as the reference's `step_back`:
/// the gate gradients into `dz` (kept per step), added to `dz_sum`, and `dc_next` carried.
#[inline(always)]
fn step_back<T: Real>(ws: &mut BatchWorkspace<T>, lstm: Lstm, t: usize, h: usize) {
    let (hl, gl) = (h * L, 4 * h * L);
    let BatchWorkspace {
        enc_gates,
        enc_c,
        enc_tc,
        enc_dz,
        dec_gates,
        dec_c,
        dec_tc,
        dec_dz,
        dh,
        dc_next,
        dz,
        dz_sum,
        ..
    } = ws;
    let (gates, c, tc, kept) = match lstm {
        Lstm::Encoder => (&enc_gates[..], &enc_c[..], &enc_tc[..], enc_dz),
        Lstm::Decoder => (&dec_gates[..], &dec_c[..], &dec_tc[..], dec_dz),
    };
    let gates = &gates[t * gl..(t + 1) * gl];
    let (c_prev, tc) = (&c[t * hl..(t + 1) * hl], &tc[t * hl..(t + 1) * hl]);
    let one = T::ONE;
    for u in 0..hl {
        let (i, f, gg, o) = (
            gates[u],
            gates[hl + u],
            gates[2 * hl + u],
            gates[3 * hl + u],
        );
        let dc = dh[u] * o * (one - tc[u] * tc[u]) + dc_next[u];
        dz[u] = dc * gg * i * (one - i);
        dz[hl + u] = dc * c_prev[u] * f * (one - f);
        dz[2 * hl + u] = dc * i * (one - gg * gg);
        dz[3 * hl + u] = dh[u] * tc[u] * o * (one - o);
        dc_next[u] = dc * f;
    }
    for (s, d) in dz_sum.iter_mut().zip(dz.iter()) {
        *s += *d;
    }
    kept[t * gl..(t + 1) * gl].copy_from_slice(dz);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bptt::{self, Workspace};
    use crate::params::Params;
    use tipguard_lstm_kernel::Architecture;
    use tipguard_trials::SplitMix64;

    fn bits<T: Real>(v: &[T]) -> Vec<u64> {
        v.iter().map(|x| x.to_f64().to_bits()).collect()
    }

    /// Forecasts, gradient and summed error of `n` windows, window at a time (the reference)
    /// and batched (with the AVX2 build where `avx2`, else the portable one), from the same
    /// starting gradient.
    fn both<T: Real>(arch: Architecture, n: usize, dropout: bool, avx2: bool) {
        let p = Params::<T>::init(arch, 3);
        let lay = &p.layout;
        let (li, lo) = (
            arch.input_len * arch.features,
            arch.output_len * arch.features,
        );
        let mut rng = SplitMix64::new(9 + n as u64);
        let inputs: Vec<Vec<f32>> = (0..n)
            .map(|_| (0..li).map(|_| rng.uniform(-3.0, 3.0) as f32).collect())
            .collect();
        let targets: Vec<Vec<f32>> = (0..n)
            .map(|_| (0..lo).map(|_| rng.uniform(-3.0, 3.0) as f32).collect())
            .collect();
        let masks: Vec<Masks<T>> = (0..n)
            .map(|_| {
                let mut m = Masks::new(lay);
                m.redraw(0.3, &mut rng);
                m
            })
            .collect();
        let wt = Transposed::new(lay, &p.values);
        let start: Vec<T> = (0..lay.len)
            .map(|_| T::from_f64(rng.uniform(-0.1, 0.1)))
            .collect();
        let scale = T::from_f64(1.0 / (n * lo) as f64);

        let mut ws = Workspace::new(lay);
        let (mut grad, mut sse, mut outs) = (start.clone(), 0.0, Vec::new());
        for b in 0..n {
            let m = dropout.then(|| &masks[b]);
            bptt::forward(lay, &p.values, &inputs[b], m, &mut ws);
            outs.extend_from_slice(ws.output());
            sse += bptt::backward(
                lay,
                &p.values,
                &targets[b],
                scale,
                m,
                &wt,
                &mut ws,
                &mut grad,
            );
        }

        let mut bws = BatchWorkspace::new(lay);
        let ins: Vec<&[f32]> = inputs.iter().map(Vec::as_slice).collect();
        let tgs: Vec<&[f32]> = targets.iter().map(Vec::as_slice).collect();
        let m = dropout.then_some(&masks[..]);
        let (mut bgrad, mut bsse) = (start.clone(), 0.0);
        if avx2 {
            forward(lay, &p.values, &ins, m, &mut bws);
        } else {
            forward_impl(lay, &p.values, &ins, m, &mut bws);
        }
        let mut bouts = vec![T::ZERO; n * lo];
        for (b, dst) in bouts.chunks_exact_mut(lo).enumerate() {
            bws.output_into(b, dst);
        }
        if avx2 {
            backward(
                lay, &p.values, &tgs, scale, m, &wt, &mut bws, &mut bgrad, &mut bsse,
            );
        } else {
            backward_impl(
                lay, &p.values, &tgs, scale, m, &wt, &mut bws, &mut bgrad, &mut bsse,
            );
        }
        let what = format!("{arch:?}, {n} windows, dropout {dropout}, avx2 build {avx2}");
        assert_eq!(bits(&outs), bits(&bouts), "forecasts, {what}");
        assert_eq!(sse.to_bits(), bsse.to_bits(), "summed error, {what}");
        for (name, r) in [
            ("encoder weights", lay.enc_w.clone()),
            ("encoder bias_ih", lay.enc_bi.clone()),
            ("encoder bias_hh", lay.enc_bh.clone()),
            ("decoder weights", lay.dec_w.clone()),
            ("decoder bias_ih", lay.dec_bi.clone()),
            ("decoder bias_hh", lay.dec_bh.clone()),
            ("dense weights", lay.dense_w.clone()),
            ("dense bias", lay.dense_b.clone()),
        ] {
            let differ = grad[r.clone()]
                .iter()
                .zip(&bgrad[r.clone()])
                .filter(|(a, b)| a.to_f64().to_bits() != b.to_f64().to_bits())
                .count();
            assert_eq!(
                differ,
                0,
                "{name}: {differ} of {} gradients differ, {what}",
                r.len()
            );
        }
    }

    fn archs() -> [Architecture; 3] {
        let arch = |hidden, input_len, output_len| Architecture {
            features: 6,
            hidden,
            input_len,
            output_len,
        };
        // The paper's; a larger one with a row count no block width divides; one whose
        // forecast is longer than its input.
        [arch(19, 25, 5), arch(61, 50, 5), arch(3, 4, 7)]
    }

    /// The batched pass must leave the bits the window-at-a-time pass leaves, for every
    /// window count a chunk can hold, with and without dropout: then training with it gives
    /// the same model, and a study resumed with it the same trials.
    #[test]
    fn batched_passes_give_the_window_at_a_time_bits() {
        for arch in archs() {
            for n in 1..=LANES {
                for dropout in [false, true] {
                    both::<f32>(arch, n, dropout, true);
                }
            }
            both::<f64>(arch, LANES, true, true);
        }
    }

    /// The portable (SSE2) build of the batched loops must give the same bits as the AVX2
    /// build (the same operations in the same order, no FMA contraction).
    #[test]
    fn the_portable_batched_build_gives_the_same_bits() {
        for arch in archs() {
            both::<f32>(arch, LANES, true, false);
            both::<f32>(arch, 3, false, false);
        }
    }
}
