"""The articulated-body algorithm (Featherstone) on the recursive formulation's frames:
forward dynamics qdd = I^-1 (tau - c - g + J^T F) without forming I(q).

Spatial vectors are (angular; linear) at each link frame's origin, in the link's folded
frame (derive/recursive.py); every operation folds constants (derive/sxfold.py). Chosen per
function where it costs fewer operations than LDL^T of the CRBA result (from
recursive.ABA_MIN_JOINTS joints on).
"""
from __future__ import annotations

from .sxfold import cross, fadd, fdot, fmul, fsub, mv, vadd, vscale, vsub


def inertia_up(rec, i, S):
    """A symmetric spatial (6x6, angular-linear blocks) inertia of frame i in frame i-1:
    Tf R S R^T Tf^T with R = diag(E_i, E_i) and Tf = [[1, [p_i]], [0, 1]]."""
    blk = [[[S[3 * r + a][3 * c + b] for b in range(3)] for a in range(3)]
           for r in range(2) for c in range(2)]
    A, B, C = blk[0], blk[1], blk[3]                      # S = [[A, B], [B^T, C]]
    A = rec.rot_sym_up(i, A)
    C = rec.rot_sym_up(i, C)
    EB = [rec.rot_up(i, [B[0][k], B[1][k], B[2][k]]) for k in range(3)]   # cols of E B
    B = [[None] * 3 for _ in range(3)]
    for r in range(3):
        row = rec.rot_up(i, [EB[k][r] for k in range(3)])                # (E B E^T)[r]
        for k in range(3):
            B[r][k] = row[k]
    p = rec.p[i]
    # [[1, P], [0, 1]] [[A, B], [B^T, C]] [[1, 0], [P^T, 1]], P = [p]x, P^T = -P
    PC = [cross(p, [C[0][k], C[1][k], C[2][k]]) for k in range(3)]     # cols of P C
    PBt = [cross(p, [B[k][0], B[k][1], B[k][2]]) for k in range(3)]    # cols of P B^T
    B2 = [[fadd(B[r][k], PC[k][r]) for k in range(3)] for r in range(3)]   # B + P C
    # A2 = A + P B^T + B2 P^T with B2 = B + P C; row r of B2 P^T is p x B2[r, :]
    B2Pt = [[None] * 3 for _ in range(3)]
    for r in range(3):
        v = cross(p, B2[r])
        for k in range(3):
            B2Pt[r][k] = v[k]
    A2 = [[None] * 3 for _ in range(3)]
    for r in range(3):
        for k in range(r, 3):
            A2[r][k] = A2[k][r] = fadd(A[r][k], fadd(PBt[k][r], B2Pt[r][k]))
    out = [[0.0] * 6 for _ in range(6)]
    for r in range(3):
        for k in range(3):
            out[r][k] = A2[r][k]
            out[r][3 + k] = B2[r][k]
            out[3 + k][r] = B2[r][k]
            out[3 + r][3 + k] = C[r][k]
    return out

def articulated_body(rec, tau, tool_force=None):
    """qdd = I^-1 (tau - c - g + J^T F) by the articulated-body algorithm (Featherstone),
    rad/s^2. tau: joint torques after friction (N*m); F: base-frame force on the tool
    point. Spatial vectors (angular; linear) at each link frame's origin, link frame."""
    n = rec.n
    fw = rec.forward(rec.qd, None, gravity=False)
    IA, pA, cc = [None] * n, [None] * n, [None] * n
    for i in range(n):
        lk = rec.links[i]
        w, _, v, _ = fw[i]
        Io, h, m = lk.Io, lk.h, lk.m
        # rigid-body spatial inertia [[Io, [h]x], [[h]x^T, m 1]]
        H = [[0.0, fmul(-1.0, h[2]), h[1]], [h[2], 0.0, fmul(-1.0, h[0])],
             [fmul(-1.0, h[1]), h[0], 0.0]]
        IA[i] = [[Io[r][0], Io[r][1], Io[r][2], H[r][0], H[r][1], H[r][2]]
                 for r in range(3)] + \
                [[H[0][r], H[1][r], H[2][r]] + [m if k == r else 0.0 for k in range(3)]
                 for r in range(3)]
        # bias force v x* (I v): I v = (Io w + h x v, m v - h x w)
        Iw = vadd(mv(Io, w), cross(h, v))
        Iv = vsub(vscale(m, v), cross(h, w))
        pA[i] = vadd(cross(w, Iw), cross(v, Iv)) + cross(w, Iv)
        if i == n - 1 and tool_force is not None:
            Fl = rec.to_tool(tool_force)
            nl = cross(rec.ee, Fl)
            pA[i] = vsub(pA[i][:3], nl) + vsub(pA[i][3:], Fl)
        qdi = rec.qd[i]
        # velocity-product acceleration c = v x (e_z qd): (w x e_z qd, v x e_z qd)
        cc[i] = [fmul(w[1], qdi), fmul(-1.0, fmul(w[0], qdi)), 0.0,
                 fmul(v[1], qdi), fmul(-1.0, fmul(v[0], qdi)), 0.0]
    U, D, u = [None] * n, [None] * n, [None] * n
    for i in reversed(range(n)):
        I6 = IA[i]
        U[i] = [I6[r][2] for r in range(6)]
        D[i] = fadd(I6[2][2], rec.Ia[i])
        u[i] = fsub(tau[i], pA[i][2])
        if i == 0:
            break
        invD = 1.0 / D[i]
        Ud = [fmul(x, invD) for x in U[i]]
        Ia = [[fsub(I6[r][k], fmul(Ud[r], U[i][k])) for k in range(6)] for r in range(6)]
        for r in range(6):
            for k in range(r):
                Ia[r][k] = Ia[k][r]
        pa = [fadd(pA[i][r], fadd(fdot(Ia[r], cc[i]), fmul(Ud[r], u[i])))
              for r in range(6)]
        up = inertia_up(rec, i, Ia)
        IA[i - 1] = [[fadd(IA[i - 1][r][k], up[r][k]) for k in range(6)]
                     for r in range(6)]
        fu = rec.rot_up(i, pa[3:])
        nu = vadd(rec.rot_up(i, pa[:3]), cross(rec.p[i], fu))
        pA[i - 1] = vadd(pA[i - 1][:3], nu) + vadd(pA[i - 1][3:], fu)
    qdd = [None] * n
    a = [0.0, 0.0, 0.0] + [-g for g in rec.gravity]
    for i in range(n):
        w_in, v_in = a[:3], a[3:]
        ai = rec.rot_down(i, w_in) + rec.rot_down(i, vadd(v_in, cross(w_in, rec.p[i])))
        ai = [fadd(x, y) for x, y in zip(ai, cc[i])]
        qdd[i] = fmul(fsub(u[i], fdot(U[i], ai)), 1.0 / D[i])
        ai[2] = fadd(ai[2], qdd[i])
        a = ai
    return qdd
