"""Fits the fast tanh of the LSTM kernel (lstm_kernel/src/simd.rs).

tanh(x) ~ x P(x^2) / Q(x^2) on [-c, c], P and Q of degree 3, Q(0) = 1, by Lawson's iteratively
reweighted least squares (which converges to the minimax fit), for each clamp point c on a
grid; prints the best clamp point, the coefficients, and the maximum absolute error of the
f32 evaluation in the kernel's order (Estrin's scheme), over [-10, 10].

Degree 3 over 3 is the smallest rational that keeps the error near 1e-6: degree 3 over 2
gives 2e-5, degree 4 over 3 gives 4e-7 at two more operations per activation, and the
kernel's speed on this machine is the count of vector operations per recurrent step.

Run: python3 scripts/fit_tanh.py (needs numpy).
"""
import numpy as np


def fit(deg_p, deg_q, clamp, iters=100):
    x = np.linspace(1e-4, clamp, 20000)
    y = x * x
    t = np.tanh(x)
    w = np.ones_like(x)
    for _ in range(iters):
        # t Q(y) - x P(y) = 0, linear in the unknowns p0..p_n, q1..q_m.
        a = np.hstack([-x[:, None] * y[:, None] ** np.arange(deg_p + 1),
                       t[:, None] * y[:, None] ** np.arange(1, deg_q + 1)])
        sw = np.sqrt(w)
        sol, *_ = np.linalg.lstsq(a * sw[:, None], -t * sw, rcond=None)
        p = sol[:deg_p + 1]
        q = np.concatenate([[1.0], sol[deg_p + 1:]])
        err = np.abs(x * np.polyval(p[::-1], y) / np.polyval(q[::-1], y) - t)
        w = w * err
        w /= w.sum()
    return p, q


def f32_error(p, q, clamp):
    f = np.float32
    p = [f(v) for v in p]
    q = [f(v) for v in q]
    x = np.linspace(-10, 10, 2_000_001).astype(np.float32)
    xc = np.clip(x, -f(clamp), f(clamp))
    y = xc * xc
    y2 = y * y
    num = (p[0] + p[1] * y) + (p[2] + p[3] * y) * y2
    den = (q[0] + q[1] * y) + (q[2] + q[3] * y) * y2
    t = np.clip(num * xc / den, -1, 1)
    return np.max(np.abs(t.astype(np.float64) - np.tanh(x.astype(np.float64))))


def main():
    best = None
    for clamp in np.arange(6.5, 7.55, 0.05):
        p, q = fit(3, 3, clamp)
        e = f32_error(p, q, clamp)
        if best is None or e < best[0]:
            best = (e, clamp, p, q)
    e, clamp, p, q = best
    print(f"clamp {clamp:.4f}, f32 max abs error {e:.3e}")
    print("P:", ", ".join(repr(float(v)) for v in p))
    print("Q:", ", ".join(repr(float(v)) for v in q))


if __name__ == "__main__":
    main()
