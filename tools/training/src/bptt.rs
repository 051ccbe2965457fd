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

use std::sync::OnceLock;

use crate::params::Layout;
use crate::real::Real;
use tipguard_trials::SplitMix64;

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

/// The weights the backward pass multiplies transposed (`dh = W^T dz`), laid out `4H` rows
/// of `H` so that product is a register-blocked `gemv_acc` like the forward ones.
/// Rebuild it ([`Transposed::update`]) whenever the parameters change. Rows are padded with
/// zeros to a multiple of 8 values, so the product runs in whole register blocks.
#[derive(Debug, Clone)]
pub struct Transposed<T> {
    pub(crate) stride: usize,
    pub(crate) enc_wh: Vec<T>,
    pub(crate) dec_wh: Vec<T>,
    pub(crate) dec_wx: Vec<T>,
}

impl<T: Real> Transposed<T> {
    /// The transposed weights of `params`.
    pub fn new(layout: &Layout, params: &[T]) -> Transposed<T> {
        let stride = padded(layout.arch.hidden);
        let n = 4 * layout.arch.hidden * stride;
        let mut t = Transposed {
            stride,
            enc_wh: vec![T::ZERO; n],
            dec_wh: vec![T::ZERO; n],
            dec_wx: vec![T::ZERO; n],
        };
        t.update(layout, params);
        t
    }

    /// Re-reads the weights from `params`.
    pub fn update(&mut self, layout: &Layout, params: &[T]) {
        let (f, h) = (layout.arch.features, layout.arch.hidden);
        let g = 4 * h;
        let hp = self.stride;
        let transpose = |dst: &mut [T], src: &[T]| {
            for j in 0..h {
                for c in 0..g {
                    dst[c * hp + j] = src[j * g + c];
                }
            }
        };
        let enc = &params[layout.enc_w.clone()];
        transpose(&mut self.enc_wh, &enc[f * g..]);
        let dec = &params[layout.dec_w.clone()];
        transpose(&mut self.dec_wx, &dec[..h * g]);
        transpose(&mut self.dec_wh, &dec[h * g..]);
    }
}

/// `h` rounded up to a multiple of 8 (the padded length of `W^T dz` products).
pub(crate) fn padded(h: usize) -> usize {
    h.div_ceil(8) * 8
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
    enc_dz: Vec<T>,
    dec_dz: Vec<T>,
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
            enc_dz: z(l * g),
            dec_dz: z(o * g),
            dz_sum: z(g),
            dh: z(padded(h)),
            dh_next: z(padded(h)),
            dc_next: z(h),
        }
    }

    /// The forecast of the last [`forward`] call, `output_len x F`, normalised units.
    pub fn output(&self) -> &[T] {
        &self.out
    }
}

/// Runs `$body` over the columns `0..$g` in blocks of compile-time width `$w`, starting at
/// `$c0`: as many of 64 as fit (eight AVX2 registers of accumulators, so eight independent
/// chains of adds), then at most one each of 32, 16, 8 and 4, then single columns. No block
/// needs masked loads, and each column's sum keeps its order whatever block it falls in.
macro_rules! column_blocks {
    ($g:expr, $w:ident, $c0:ident => $body:expr) => {{
        let g = $g;
        let mut $c0 = 0;
        {
            const $w: usize = 64;
            while $c0 + $w <= g {
                $body;
                $c0 += $w;
            }
        }
        column_blocks!(@once g, $w, $c0, $body, 32, 16, 8, 4);
        {
            const $w: usize = 1;
            while $c0 < g {
                $body;
                $c0 += $w;
            }
        }
    }};
    (@once $g:ident, $w:ident, $c0:ident, $body:expr, $($width:literal),*) => {
        $({
            const $w: usize = $width;
            if $c0 + $w <= $g {
                $body;
                $c0 += $w;
            }
        })*
    };
}

#[inline(always)]
fn axpy<T: Real>(y: &mut [T], a: T, x: &[T]) {
    for (y, &x) in y.iter_mut().zip(x) {
        *y += a * x;
    }
}

/// `z[c0..c0 + W] += sum_j a[j] * w[j * g + c0..]`, the block in registers across `j`.
#[inline(always)]
fn gemv_block<T: Real, const W: usize>(z: &mut [T], a: &[T], w: &[T], g: usize, c0: usize) {
    let mut acc = [T::ZERO; W];
    acc.copy_from_slice(&z[c0..c0 + W]);
    for (j, &aj) in a.iter().enumerate() {
        let row: &[T; W] = w[j * g + c0..j * g + c0 + W].try_into().expect("W values");
        for k in 0..W {
            acc[k] += aj * row[k];
        }
    }
    z[c0..c0 + W].copy_from_slice(&acc);
}

/// `z[c] += sum_j a[j] * w[j * g + c]` for every column `c < g`, the sum over `j` in
/// ascending order (the order a sequence of axpys would add in, so the same bits), with a
/// block of columns held in registers across `j` rather than reloaded per row
/// ([`column_blocks`]).
#[inline(always)]
fn gemv_acc<T: Real>(z: &mut [T], a: &[T], w: &[T], g: usize) {
    column_blocks!(g, W, c0 => gemv_block::<T, W>(z, a, w, g, c0));
}

/// `gw[j * g + c0..][..W] += sum_t ins[t * stride + j] * dzs[t * g + c0..]`, `t` descending.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // one block of `outer_acc`, its indices spelt out
fn outer_block<T: Real, const W: usize>(
    row: &mut [T],
    ins: &[T],
    stride: usize,
    dzs: &[T],
    j: usize,
    g: usize,
    steps: usize,
    c0: usize,
) {
    let mut acc = [T::ZERO; W];
    acc.copy_from_slice(&row[c0..c0 + W]);
    for t in (0..steps).rev() {
        let a = ins[t * stride + j];
        let d: &[T; W] = dzs[t * g + c0..t * g + c0 + W]
            .try_into()
            .expect("W values");
        for k in 0..W {
            acc[k] += a * d[k];
        }
    }
    row[c0..c0 + W].copy_from_slice(&acc);
}

/// `gw[(j0 + r) * g + c0..][..W] += sum_t ins[t * stride + j0 + r] * dzs[t * g + c0..]` for
/// `r < J`, `t` descending: `J` gradient rows at once, so `J` times as many independent
/// chains of adds as one row has, each element's sum in the same order.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // one tile of `outer_acc`, its indices spelt out
fn outer_tile<T: Real, const J: usize, const W: usize>(
    gw: &mut [T],
    ins: &[T],
    stride: usize,
    dzs: &[T],
    j0: usize,
    g: usize,
    steps: usize,
    c0: usize,
) {
    let mut acc = [[T::ZERO; W]; J];
    for (r, acc) in acc.iter_mut().enumerate() {
        acc.copy_from_slice(&gw[(j0 + r) * g + c0..(j0 + r) * g + c0 + W]);
    }
    for t in (0..steps).rev() {
        let d: &[T; W] = dzs[t * g + c0..t * g + c0 + W]
            .try_into()
            .expect("W values");
        let a: &[T; J] = ins[t * stride + j0..t * stride + j0 + J]
            .try_into()
            .expect("J values");
        for r in 0..J {
            for k in 0..W {
                acc[r][k] += a[r] * d[k];
            }
        }
    }
    for (r, acc) in acc.iter().enumerate() {
        gw[(j0 + r) * g + c0..(j0 + r) * g + c0 + W].copy_from_slice(acc);
    }
}

/// Weight gradient of a whole sequence at once: `gw[j * g + c] += sum_t ins[t * stride + j] *
/// dzs[t * g + c]` for `j < n`, `c < g`, the sum over steps `t` from the last to the
/// first (the order backpropagation visits them). Rows go four at a time in tiles of 16, 8
/// and 4 columns (eight, four or two registers of accumulators; four rows keep the narrow
/// tiles' chains of adds independent), then column blocks of a single row.
#[inline(always)]
pub(crate) fn outer_acc<T: Real>(
    gw: &mut [T],
    ins: &[T],
    stride: usize,
    dzs: &[T],
    n: usize,
    g: usize,
    steps: usize,
) {
    const J: usize = 4;
    let mut j = 0;
    while j + J <= n {
        let mut c0 = 0;
        while c0 + 16 <= g {
            outer_tile::<T, J, 16>(gw, ins, stride, dzs, j, g, steps, c0);
            c0 += 16;
        }
        if c0 + 8 <= g {
            outer_tile::<T, J, 8>(gw, ins, stride, dzs, j, g, steps, c0);
            c0 += 8;
        }
        if c0 + 4 <= g {
            outer_tile::<T, J, 4>(gw, ins, stride, dzs, j, g, steps, c0);
            c0 += 4;
        }
        while c0 < g {
            outer_tile::<T, J, 1>(gw, ins, stride, dzs, j, g, steps, c0);
            c0 += 1;
        }
        j += J;
    }
    for j in j..n {
        let row = &mut gw[j * g..(j + 1) * g];
        column_blocks!(g, W, c0 => outer_block::<T, W>(row, ins, stride, dzs, j, g, steps, c0));
    }
}

#[inline(always)]
fn dot<T: Real>(a: &[T], b: &[T]) -> T {
    let mut s = T::ZERO;
    for (x, y) in a.iter().zip(b) {
        s += *x * *y;
    }
    s
}

/// One LSTM step from pre-activations already in `z` (bias and input projection added):
/// adds the recurrent term, activates, and writes `c`, `tanh(c)` and `h`.
#[inline(always)]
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
    gemv_acc(z, h_prev, w_h, 4 * hidden);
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

/// True when this CPU runs the AVX2 build of the loops (detected once).
pub(crate) fn use_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static AVX2: OnceLock<bool> = OnceLock::new();
        *AVX2.get_or_init(|| std::arch::is_x86_feature_detected!("avx2"))
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Runs the forecaster on one normalised input window (`input_len x F`, row-major),
/// keeping every activation for [`backward`]. The forecast is [`Workspace::output`].
///
/// The loops are compiled twice, for the baseline x86-64 (SSE2) and for AVX2, and the
/// AVX2 build runs where the CPU has it: the same arithmetic in the same order (no FMA
/// contraction), only wider registers, so both give the same bits.
pub fn forward<T: Real>(
    layout: &Layout,
    params: &[T],
    input: &[f32],
    masks: Option<&Masks<T>>,
    ws: &mut Workspace<T>,
) {
    #[cfg(target_arch = "x86_64")]
    if use_avx2() {
        // SAFETY: the CPU supports AVX2 (detected at run time by `use_avx2`).
        unsafe { forward_avx2(layout, params, input, masks, ws) };
        return;
    }
    forward_impl(layout, params, input, masks, ws);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn forward_avx2<T: Real>(
    layout: &Layout,
    params: &[T],
    input: &[f32],
    masks: Option<&Masks<T>>,
    ws: &mut Workspace<T>,
) {
    forward_impl(layout, params, input, masks, ws);
}

#[inline(always)]
fn forward_impl<T: Real>(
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
        gemv_acc(z, &ws.x[t * f..(t + 1) * f], enc_wx, g);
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
    gemv_acc(&mut ws.dec_proj, &ws.latent, dec_wx, g);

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
/// ones the forward pass used. Returns the sum of squared errors (f64). Compiled twice like
/// [`forward`].
#[allow(clippy::too_many_arguments)] // the pass's inputs, outputs and scratch, each distinct
pub fn backward<T: Real>(
    layout: &Layout,
    params: &[T],
    target: &[f32],
    scale: T,
    masks: Option<&Masks<T>>,
    wt: &Transposed<T>,
    ws: &mut Workspace<T>,
    grad: &mut [T],
) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if use_avx2() {
        // SAFETY: the CPU supports AVX2 (detected at run time by `use_avx2`).
        return unsafe { backward_avx2(layout, params, target, scale, masks, wt, ws, grad) };
    }
    backward_impl(layout, params, target, scale, masks, wt, ws, grad)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)] // the pass's inputs, outputs and scratch, each distinct
fn backward_avx2<T: Real>(
    layout: &Layout,
    params: &[T],
    target: &[f32],
    scale: T,
    masks: Option<&Masks<T>>,
    wt: &Transposed<T>,
    ws: &mut Workspace<T>,
    grad: &mut [T],
) -> f64 {
    backward_impl(layout, params, target, scale, masks, wt, ws, grad)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)] // the pass's inputs, outputs and scratch, each distinct
fn backward_impl<T: Real>(
    layout: &Layout,
    params: &[T],
    target: &[f32],
    scale: T,
    masks: Option<&Masks<T>>,
    wt: &Transposed<T>,
    ws: &mut Workspace<T>,
    grad: &mut [T],
) -> f64 {
    let a = layout.arch;
    let (f, h, l, o) = (a.features, a.hidden, a.input_len, a.output_len);
    let g = 4 * h;
    let sse = sum_squared_error(ws, target);
    let two_scale = scale + scale;

    let dense_w = &params[layout.dense_w.clone()];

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
        ws.step_back(Lstm::Decoder, t, h);
        ws.dh_next.fill(T::ZERO);
        gemv_acc(&mut ws.dh_next, &ws.dz, &wt.dec_wh, wt.stride);
    }
    {
        let gw = &mut grad[layout.dec_w.clone()];
        let (_, gwh) = gw.split_at_mut(h * g);
        outer_acc(gwh, &ws.dec_h, h, &ws.dec_dz, h, g, o);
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
        }
        ws.dh.fill(T::ZERO);
        gemv_acc(&mut ws.dh, &ws.dz_sum, &wt.dec_wx, wt.stride);
        if let Some(m) = masks {
            for (d, k) in ws.dh.iter_mut().zip(&m.latent) {
                *d *= *k;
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
        ws.step_back(Lstm::Encoder, t, h);
        if t > 0 {
            ws.dh_next.fill(T::ZERO);
            gemv_acc(&mut ws.dh_next, &ws.dz, &wt.enc_wh, wt.stride);
        }
    }
    {
        let gw = &mut grad[layout.enc_w.clone()];
        let (gwx, gwh) = gw.split_at_mut(f * g);
        outer_acc(gwx, &ws.x, f, &ws.enc_dz, f, g, l);
        outer_acc(gwh, &ws.enc_h, h, &ws.enc_dz, h, g, l);
    }
    for r in [layout.enc_bi.clone(), layout.enc_bh.clone()] {
        for (gb, d) in grad[r].iter_mut().zip(&ws.dz_sum) {
            *gb += *d;
        }
    }
    sse
}

/// The autoencoder's two LSTMs, as a backward step names them.
#[derive(Debug, Clone, Copy)]
enum Lstm {
    Encoder,
    Decoder,
}

impl<T: Real> Workspace<T> {
    /// One backward step of `lstm` at step `t`: the gate gradients from `dh` and the cell
    /// gradient carried in `dc_next` (which becomes the one on the step's input cell state),
    /// added to `dz_sum` (the biases' gradient) and kept per step for the weights' gradient.
    #[inline(always)]
    fn step_back(&mut self, lstm: Lstm, t: usize, h: usize) {
        let g = 4 * h;
        let Workspace {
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
        } = self;
        let (gates, c, tc, kept) = match lstm {
            Lstm::Encoder => (&enc_gates[..], &enc_c[..], &enc_tc[..], enc_dz),
            Lstm::Decoder => (&dec_gates[..], &dec_c[..], &dec_tc[..], dec_dz),
        };
        gate_grads(
            &gates[t * g..(t + 1) * g],
            &c[t * h..(t + 1) * h],
            &tc[t * h..(t + 1) * h],
            dh,
            dc_next,
            dz,
            h,
        );
        for (s, d) in dz_sum.iter_mut().zip(dz.iter()) {
            *s += *d;
        }
        kept[t * g..(t + 1) * g].copy_from_slice(dz);
    }
}

/// Gate pre-activation gradients of one step. `gates` are the activated i, f, g, o;
/// `c_prev` the cell state before the step; `tc` = tanh of the cell state after it; `dh`
/// the gradient on the step's hidden output. Replaces `dc_next` by the gradient on
/// `c_prev` and writes `dz`.
#[inline(always)]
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;
    use tipguard_lstm_kernel::Architecture;

    /// The register-blocked products must add in the order a plain loop adds in (ascending
    /// `j` for the matrix-vector product, descending `t` for the outer products), for every
    /// width the blocks split into: training's bits, and so a resumed study's, depend on it.
    #[test]
    fn blocked_products_add_in_the_plain_loops_order() {
        let mut rng = SplitMix64::new(4);
        let mut draw =
            |n: usize| -> Vec<f32> { (0..n).map(|_| rng.uniform(-1.5, 1.5) as f32).collect() };
        for g in (1..=40).chain([64, 76, 100, 128, 244, 256]) {
            let (n, steps) = (7, 5);
            let (a, w, z0) = (draw(n), draw(n * g), draw(g));
            let mut z = z0.clone();
            gemv_acc(&mut z, &a, &w, g);
            let mut want = z0.clone();
            for (c, y) in want.iter_mut().enumerate() {
                for j in 0..n {
                    *y += a[j] * w[j * g + c];
                }
            }
            assert!(
                z.iter().zip(&want).all(|(x, y)| x.to_bits() == y.to_bits()),
                "gemv_acc, {g} columns"
            );

            let stride = n + 2;
            let (ins, dzs, gw0) = (draw(steps * stride), draw(steps * g), draw(n * g));
            let mut gw = gw0.clone();
            outer_acc(&mut gw, &ins, stride, &dzs, n, g, steps);
            let mut want = gw0.clone();
            for j in 0..n {
                for c in 0..g {
                    for t in (0..steps).rev() {
                        want[j * g + c] += ins[t * stride + j] * dzs[t * g + c];
                    }
                }
            }
            assert!(
                gw.iter()
                    .zip(&want)
                    .all(|(x, y)| x.to_bits() == y.to_bits()),
                "outer_acc, {g} columns"
            );
        }
    }

    /// The AVX2 build must give the portable build's bits (same operations, same order, no
    /// FMA contraction), or a model would depend on the CPU it was trained on.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn avx2_and_portable_builds_give_the_same_bits() {
        // Every x86-64 machine this project is built and tested on has AVX2; one without it
        // fails here saying so, rather than passing a comparison it did not make.
        assert!(
            use_avx2(),
            "this CPU has no AVX2: the AVX2 training path cannot be compared here"
        );
        let arch = Architecture {
            features: 6,
            hidden: 19,
            input_len: 25,
            output_len: 5,
        };
        let p = Params::<f32>::init(arch, 3);
        let l = &p.layout;
        let mut rng = SplitMix64::new(9);
        let input: Vec<f32> = (0..150).map(|_| rng.uniform(-3.0, 3.0) as f32).collect();
        let target: Vec<f32> = (0..30).map(|_| rng.uniform(-3.0, 3.0) as f32).collect();
        let mut masks = Masks::new(l);
        masks.redraw(0.2, &mut rng);
        let wt = Transposed::new(l, &p.values);
        let run = |avx2: bool| {
            let mut ws = Workspace::new(l);
            let mut grad = vec![0.0f32; l.len];
            if avx2 {
                forward(l, &p.values, &input, Some(&masks), &mut ws);
                backward(
                    l,
                    &p.values,
                    &target,
                    0.01,
                    Some(&masks),
                    &wt,
                    &mut ws,
                    &mut grad,
                );
            } else {
                forward_impl(l, &p.values, &input, Some(&masks), &mut ws);
                backward_impl(
                    l,
                    &p.values,
                    &target,
                    0.01,
                    Some(&masks),
                    &wt,
                    &mut ws,
                    &mut grad,
                );
            }
            (ws.out.clone(), grad)
        };
        let (ya, ga) = run(true);
        let (yb, gb) = run(false);
        assert_eq!(
            ya.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            yb.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        assert!(ga.iter().zip(&gb).all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}
