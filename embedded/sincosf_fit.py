"""Fits the polynomials of the float sincos kernel (templates/c/source.c.j2, --c-scalar float).

    python embedded/sincosf_fit.py

sin r = r + r z (S1 + S2 z + S3 z^2) and cos r = 1 - z/2 + z^2 (C1 + C2 z + C3 z^2),
z = r^2, on [0, pi/4]: a weighted least-squares fit of the relative error on Chebyshev
nodes, made (near-)minimax by Lawson's iteration, with the targets computed by mpmath at
40 digits. Prints the coefficients rounded to float (9 significant digits, as written in
the template) and their error evaluated in IEEE single arithmetic (numpy float32)."""
from __future__ import annotations

import mpmath as mp
import numpy as np


def lawson(A, y, w, iterations=200):
    u = np.ones(len(y))
    for _ in range(iterations):
        W = np.sqrt(u) * w
        c = np.linalg.lstsq(A * W[:, None], y * W, rcond=None)[0]
        e = np.abs((A @ c - y) * w)
        u = u * e
        u /= u.sum()
    return c


def fit():
    mp.mp.dps = 40
    a = np.pi / 4
    n = 4000
    r = (a / 2) * (1 - np.cos(np.pi * (np.arange(n) + 0.5) / n))
    r = r[r > 1e-4]
    z = r * r
    A = np.vstack([z ** 0, z, z ** 2]).T
    ys = np.array([float((mp.sin(x) - x) / x ** 3) for x in r])
    yc = np.array([float((mp.cos(x) - 1 + x * x / 2) / x ** 4) for x in r])
    S = lawson(A, ys, r ** 3 / np.sin(r)).astype(np.float32)
    C = lawson(A, yc, z * z / np.cos(r)).astype(np.float32)
    return S, C


def main():
    S, C = fit()
    f = np.float32
    print("S1..S3:", ", ".join(f"{float(x):.9g}f" for x in S))
    print("C1..C3:", ", ".join(f"{float(x):.9g}f" for x in C))
    rr = np.linspace(-np.pi / 4, np.pi / 4, 2_000_001).astype(np.float32)
    zz = rr * rr
    sr = rr + rr * zz * (S[0] + zz * (S[1] + zz * S[2]))
    cr = f(1) - f(0.5) * zz + zz * zz * (C[0] + zz * (C[1] + zz * C[2]))
    ts, tc = np.sin(rr.astype(np.float64)), np.cos(rr.astype(np.float64))
    ulp = lambda t: np.spacing(np.abs(t).astype(np.float32)).astype(np.float64)  # noqa: E731
    print(f"on [-pi/4, pi/4]: sin <= {np.max(np.abs(sr - ts) / ulp(ts)):.2f} ulp, "
          f"cos <= {np.max(np.abs(cr - tc) / ulp(tc)):.2f} ulp")


if __name__ == "__main__":
    main()
