"""Simulation of the one-joint swing model

    qdd = -( a sin(q - qe) + k (q - qs) + d qd + c sgn(qd) ) + u(t)

in ratio form (a = Gm/Ieff, k = K/Ieff, d = Dv/Ieff, c = Cr/Ieff, all per Ieff; u an
optional external acceleration, used by the generator for the release transient).
At a velocity zero the link sticks when the static moment |a sin(q - qe) + k (q - qs)|
is at most the breakaway level cs (>= c; cs = c without stiction), otherwise it
reverses with the Coulomb sign flipped.

`simulate_fast` is the fitter's integrator: fixed-step RK4 in plain Python (a few
hundred steps per log), each velocity zero located to machine precision and stepped
onto exactly, with cubic-Hermite dense output at the sample times. `simulate_reference`
is the generator's: scipy solve_ivp (DOP853, tight tolerances) with velocity-zero events.
`simulate_smooth` is the generator's model-mismatch case: the same equation with the sign
function replaced by a smooth friction law (the fitter does not know it), so the link creeps
near rest instead of sticking:
    tanh:     c tanh(v / vs)
    stribeck: tanh(v / vs) (c + (cs - c) exp(-(v / vst)^2))     (cs >= c breakaway level)
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp


def _acc(q, v, sg, a, k, d, c, qe, qs):
    return -(a * math.sin(q - qe) + k * (q - qs) + d * v + c * sg)


def _static(q, a, k, qe, qs):
    return a * math.sin(q - qe) + k * (q - qs)


def simulate_fast(p, q0, v0, t0, times, h):
    """Angle at `times` (sorted, >= t0) for p = (a, k, d, c, qe, qs), fixed RK4 step h."""
    a, k, d, c, qe, qs = p
    t_end = float(times[-1])
    T = [t0]
    Q = [q0]
    V = [v0]
    t, q, v = t0, q0, v0
    sin = math.sin
    stuck = False
    if v == 0.0:
        F = _static(q, a, k, qe, qs)
        if abs(F) <= c:
            stuck = True
        sg = -1.0 if F > 0 else 1.0
    else:
        sg = 1.0 if v > 0 else -1.0
    csg = c * sg
    Tap, Qap, Vap = T.append, Q.append, V.append
    while t < t_end and not stuck:
        hh = h if t + h <= t_end else t_end - t
        hh2 = 0.5 * hh
        # RK4 step with the current friction sign
        a1 = -(a * sin(q - qe) + k * (q - qs) + d * v + csg)
        q2 = q + hh2 * v; v2 = v + hh2 * a1
        a2 = -(a * sin(q2 - qe) + k * (q2 - qs) + d * v2 + csg)
        q3 = q + hh2 * v2; v3 = v + hh2 * a2
        a3 = -(a * sin(q3 - qe) + k * (q3 - qs) + d * v3 + csg)
        q4 = q + hh * v3; v4 = v + hh * a3
        a4 = -(a * sin(q4 - qe) + k * (q4 - qs) + d * v4 + csg)
        vn = v + hh / 6 * (a1 + 2 * (a2 + a3) + a4)
        if vn * sg > 0:
            q = q + hh / 6 * (v + 2 * (v2 + v3) + v4)
            v = vn
            t += hh
            Tap(t); Qap(q); Vap(v)
            continue
        qn = q + hh / 6 * (v + 2 * (v2 + v3) + v4)
        # velocity zero inside the step: Hermite root guess, then Newton on the RK4 sub-step
        an = _acc(qn, vn, sg, a, k, d, c, qe, qs)
        tau = _hermite_root(v, a1, vn, an, hh)
        for _ in range(3):
            qt, vt = _rk4(q, v, tau, sg, a, k, d, c, qe, qs)
            at = _acc(qt, vt, sg, a, k, d, c, qe, qs)
            if at == 0:
                break
            step = -vt / at
            tau = min(max(tau + step, 0.0), hh)
            if abs(step) < 1e-14 * (1 + hh):
                break
        qt, vt = _rk4(q, v, tau, sg, a, k, d, c, qe, qs)
        t += tau; q, v = qt, 0.0
        T.append(t); Q.append(q); V.append(0.0)
        F = _static(q, a, k, qe, qs)
        if abs(F) <= c:
            stuck = True
            break
        sg = -1.0 if F > 0 else 1.0
        csg = c * sg
    return hermite_eval(np.array(T), np.array(Q), np.array(V), times)


def _rk4(q, v, hh, sg, a, k, d, c, qe, qs):
    a1 = _acc(q, v, sg, a, k, d, c, qe, qs)
    q2 = q + 0.5 * hh * v; v2 = v + 0.5 * hh * a1
    a2 = _acc(q2, v2, sg, a, k, d, c, qe, qs)
    q3 = q + 0.5 * hh * v2; v3 = v + 0.5 * hh * a2
    a3 = _acc(q3, v3, sg, a, k, d, c, qe, qs)
    q4 = q + hh * v3; v4 = v + hh * a3
    a4 = _acc(q4, v4, sg, a, k, d, c, qe, qs)
    return (q + hh / 6 * (v + 2 * v2 + 2 * v3 + v4), v + hh / 6 * (a1 + 2 * a2 + 2 * a3 + a4))


def _hermite_root(v0, a0, v1, a1, h):
    """Root in [0, h] of the cubic Hermite interpolant of v (v0, v1 of opposite sign): Illinois."""
    def f(x):
        return ((2 * x**3 - 3 * x**2 + 1) * v0 + (x**3 - 2 * x**2 + x) * h * a0
                + (-2 * x**3 + 3 * x**2) * v1 + (x**3 - x**2) * h * a1)
    xa, xb, fa, fb = 0.0, 1.0, v0, v1
    side = 0
    x = 0.5
    for _ in range(30):
        if fb == fa:
            break
        x = (xa * fb - xb * fa) / (fb - fa)
        fx = f(x)
        if (fx > 0) == (fb > 0):
            xb, fb = x, fx
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            xa, fa = x, fx
            if side == 1:
                fb *= 0.5
            side = 1
        if abs(fx) <= 1e-12 * (abs(v0) + abs(v1)) or xb - xa < 1e-10:
            break
    return x * h


def hermite_eval(T, Q, V, times):
    """Cubic Hermite interpolation of the nodes (T, Q, V) at `times`; constant after the last node."""
    times = np.asarray(times, float)
    out = np.empty_like(times)
    last = times >= T[-1]
    out[last] = Q[-1]
    m = ~last
    if np.any(m):
        tt = times[m]
        i = np.clip(np.searchsorted(T, tt, side="right") - 1, 0, len(T) - 2)
        dt = T[i + 1] - T[i]
        dt = np.where(dt > 0, dt, 1.0)
        x = (tt - T[i]) / dt
        x2, x3 = x * x, x * x * x
        out[m] = ((2 * x3 - 3 * x2 + 1) * Q[i] + (x3 - 2 * x2 + x) * dt * V[i]
                  + (-2 * x3 + 3 * x2) * Q[i + 1] + (x3 - x2) * dt * V[i + 1])
    return out


def simulate_reference(p, q0, v0, t0, t_end, cs=None, u=None, u_end=None, rtol=1e-11):
    """Event-driven solve_ivp simulation. Returns (dense(t) -> (q, v), t_stop or None).

    cs: breakaway (stiction) level per Ieff, >= c; u(t): external acceleration, zero after u_end.
    """
    a, k, d, c, qe, qs = p
    cs = c if cs is None else max(cs, c)
    segs = []   # (t_start, t_end, OdeSolution | None, q_const)
    t, y = t0, np.array([q0, v0], float)
    uu = u if u is not None else (lambda tt: 0.0)
    u_end = t0 if u is None else u_end

    def sign_at_rest(tt, q):
        F = _static(q, a, k, qe, qs) - (uu(tt) if tt < u_end else 0.0)
        if abs(F) <= cs:
            return 0.0
        return -1.0 if F > 0 else 1.0

    sg = (1.0 if y[1] > 0 else -1.0) if y[1] != 0 else sign_at_rest(t, y[0])
    t_stop = None
    while t < t_end:
        if sg == 0.0:
            if t < u_end:   # held by stiction while the transient acts: wait for breakaway
                tt = np.linspace(t, u_end, 200)
                moving = [x for x in tt if sign_at_rest(x, y[0]) != 0.0]
                if moving:
                    segs.append((t, moving[0], None, y[0]))
                    t = moving[0]
                    sg = sign_at_rest(t, y[0])
                    continue
            segs.append((t, t_end, None, y[0]))
            t_stop = t
            break
        s = sg

        def rhs(tt, yy, s=s):
            return [yy[1], _acc(yy[0], yy[1], s, a, k, d, c, qe, qs) + (uu(tt) if tt < u_end else 0.0)]

        def ev(tt, yy, s=s):
            return yy[1]
        ev.terminal = True
        ev.direction = -s
        sol = solve_ivp(rhs, (t, t_end), y, method="DOP853", rtol=rtol, atol=1e-13,
                        events=ev, dense_output=True)
        segs.append((t, sol.t[-1], sol.sol, None))
        if sol.status == 1 and sol.t_events[0].size:
            t = float(sol.t_events[0][0])
            y = np.array([sol.y_events[0][0][0], 0.0])
            sg = sign_at_rest(t, y[0])
            if sg == 0.0 and t >= u_end:
                segs.append((t, t_end, None, y[0]))
                t_stop = t
                break
        else:
            break

    def dense(times):
        times = np.asarray(times, float)
        q = np.full(times.shape, float(q0))
        v = np.zeros(times.shape)
        for (ta, tb, so, qc) in segs:
            m = (times >= ta) & (times <= tb)
            if not np.any(m):
                continue
            if so is None:
                q[m] = qc
                v[m] = 0.0
            else:
                yy = so(times[m])
                q[m], v[m] = yy[0], yy[1]
        return q, v
    return dense, t_stop


def smooth_friction(v, c, law="tanh", vs=1e-3, cs=None, vst=0.05):
    """Friction acceleration (per Ieff, rad/s^2) of a smooth law at speed v (rad/s)."""
    s = math.tanh(v / vs)
    if law == "tanh":
        return c * s
    if law == "stribeck":
        cs = c if cs is None else max(cs, c)
        return s * (c + (cs - c) * math.exp(-(v / vst) ** 2))
    raise ValueError(f"unknown friction law {law!r} (tanh, stribeck)")


def simulate_smooth(p, q0, v0, t0, t_end, law="tanh", vs=1e-3, cs=None, vst=0.05, u=None,
                    u_end=None, rtol=1e-10):
    """solve_ivp (LSODA, dense) simulation with a smooth friction law; returns (dense, None)
    like simulate_reference (there is no exact stop: the link creeps)."""
    a, k, d, c, qe, qs = p
    uu = u if u is not None else (lambda tt: 0.0)
    u_end = t0 if u is None else u_end

    def rhs(tt, y):
        q, v = y
        acc = -(a * math.sin(q - qe) + k * (q - qs) + d * v
                + smooth_friction(v, c, law, vs, cs, vst))
        return [v, acc + (uu(tt) if tt < u_end else 0.0)]
    sol = solve_ivp(rhs, (t0, t_end), [q0, v0], method="LSODA", rtol=rtol, atol=1e-12,
                    dense_output=True, max_step=0.01)

    def dense(times):
        times = np.asarray(times, float)
        y = sol.sol(np.clip(times, t0, t_end))
        return y[0], y[1]
    return dense, None
