"""Physics checks on the symbolic model (the SymPy reference) and the generated code."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from derive.armload import load_arm
from codegen_reference import random_inputs, reference_for, wrap_angle

ROOT = Path(__file__).resolve().parent.parent
ARMS = ["tachi_dd3", "offset_dd3"]
SPACES = ["cartesian", "cylindrical"]
N = 300


def _states(ref, n, seed, r_min=0.05, cond_max=100.0):
    """Random (q, qd, qdd), away from singular J and from the cylindrical axis."""
    rng = np.random.default_rng(seed)
    out = []
    while sum(len(o) for o in out) < n:
        q = rng.uniform(-np.pi, np.pi, (4 * n, ref.n))
        ok = np.linalg.cond(ref.jacobian("cartesian", q)) < cond_max
        ok &= np.abs(ref.fk("cylindrical", q)[:, 0]) > r_min
        out.append(q[ok])
    q = np.concatenate(out)[:n]
    return q, rng.uniform(-3, 3, q.shape), rng.uniform(-10, 10, q.shape)


def _wrapdiff(space, a, b, ref):
    d = a - b
    for i in ref.spaces[space]["angular"]:
        d[..., i] = wrap_angle(d[..., i])
    return d


# ------------------------------------------------------------------ inertia

@pytest.mark.parametrize("arm", ARMS)
def test_inertia_symmetric_positive_definite(gen_reference, gen_builds, arm):
    ref = gen_reference(arm)
    q = np.random.default_rng(1).uniform(-np.pi, np.pi, (2000, ref.n))
    I = ref.inertia(q)
    assert np.array_equal(I, np.swapaxes(I, 1, 2)), "reference I(q) is not symmetric"
    ev = np.linalg.eigvalsh(I)
    assert ev.min() > 0, f"I(q) not positive definite: min eigenvalue {ev.min()}"
    # a lower bound from the armature: I >= diag(rotor inertia) in the PD order
    Ia = np.array([j.rotor_inertia for j in ref.model.arm.joints])
    assert np.linalg.eigvalsh(I - np.diag(Ia)).min() > -1e-12
    # the generated matrix too
    b = gen_builds.get(arm)
    Ig = b.c_batch("inertia", {"q": q[:200]})[0].reshape(-1, ref.n, ref.n)
    assert np.array_equal(Ig, np.swapaxes(Ig, 1, 2)), "generated I(q) is not symmetric"


@pytest.mark.parametrize("arm", ARMS)
def test_idot_minus_2c_is_skew_symmetric(gen_reference, arm):
    ref = gen_reference(arm)
    rng = np.random.default_rng(2)
    q = rng.uniform(-np.pi, np.pi, (1000, ref.n))
    qd = rng.uniform(-3, 3, (1000, ref.n))
    Cm = ref.coriolis_matrix(q, qd)            # from Model.coriolis_matrix()
    Idot = ref.idot(q, qd)                     # SymPy differentiation of I(q)
    S = Idot - 2 * Cm
    scale = 1 + np.abs(Idot).max(axis=(1, 2)) + np.abs(Cm).max(axis=(1, 2))
    asym = np.abs(S + np.swapaxes(S, 1, 2)).max(axis=(1, 2))
    assert np.all(asym <= 1e-12 * scale), f"max |S + S^T| = {asym.max():.3g}"
    # and Cm is a factorisation of the Coriolis vector: Cm qd = c
    c = ref.coriolis(q, qd)
    assert np.allclose(np.einsum("nij,nj->ni", Cm, qd), c, rtol=1e-12, atol=1e-12)
    # the check is not vacuous: Idot itself is far from skew-symmetric
    assert np.abs(Idot + np.swapaxes(Idot, 1, 2)).max() > 1e-2


# ------------------------------------------------------------------ kinematics

@pytest.mark.parametrize("arm", ARMS)
@pytest.mark.parametrize("space", SPACES)
@pytest.mark.parametrize("source", ["reference", "generated"])
def test_jacobian_matches_finite_differences(gen_reference, gen_builds, arm, space, source):
    ref = gen_reference(arm)
    q, _, _ = _states(ref, N, seed=3)
    if source == "reference":
        L = lambda x: ref.fk(space, x)                                     # noqa: E731
        J = ref.jacobian(space, q)
    else:
        b = gen_builds.get(arm)
        L = lambda x: b.c_batch(f"fk_{space}", {"q": x})[0]                # noqa: E731
        J = b.c_batch(f"jacobian_{space}", {"q": q})[0].reshape(N, 3, ref.n)
    h = 1e-6
    fd = np.empty_like(J)
    for k in range(ref.n):
        e = np.zeros(ref.n)
        e[k] = h
        fd[:, :, k] = _wrapdiff(space, L(q + e), L(q - e), ref) / (2 * h)
    err = np.abs(fd - J) / (1 + np.abs(J))
    assert err.max() < 1e-7, f"max scaled |FD - J| = {err.max():.3g}"


@pytest.mark.parametrize("arm", ARMS)
@pytest.mark.parametrize("space", SPACES)
@pytest.mark.parametrize("source", ["reference", "generated"])
def test_jdot_matches_finite_differences(gen_reference, gen_builds, arm, space, source):
    """Jdot = d/dt J(q(t)) along q(t) = q + t qd, and Jdot*qd = d/dt (J qd)."""
    ref = gen_reference(arm)
    q, qd, _ = _states(ref, N, seed=4)
    if source == "reference":
        Jf = lambda x: ref.jacobian(space, x)                               # noqa: E731
        Jd, a = ref.jdot(space, q, qd), ref.jdot_qd(space, q, qd)
    else:
        b = gen_builds.get(arm)
        Jf = lambda x: b.c_batch(f"jacobian_{space}", {"q": x})[0].reshape(N, 3, ref.n)  # noqa
        Jd = b.c_batch(f"jdot_{space}", {"q": q, "qd": qd})[0].reshape(N, 3, ref.n)
        a = b.c_batch(f"jdot_qd_{space}", {"q": q, "qd": qd})[0]
    h = 1e-6
    dJ = (Jf(q + h * qd) - Jf(q - h * qd)) / (2 * h)
    err = np.abs(dJ - Jd) / (1 + np.abs(Jd))
    assert err.max() < 1e-6, f"Jdot: max scaled error {err.max():.3g}"
    fa = np.einsum("nrc,nc->nr", dJ, qd)
    err = np.abs(fa - a) / (1 + np.abs(a))
    assert err.max() < 1e-6, f"Jdot*qd: max scaled error {err.max():.3g}"
    assert np.allclose(np.einsum("nrc,nc->nr", Jd, qd), a, rtol=1e-10, atol=1e-10)


# ------------------------------------------------------------------ energy

def _frictionless_copy(src, tmp_path):
    text = src.read_text()
    text, n1 = re.subn(r"(?m)^(viscous_friction\s*=\s*)[^#\n]*", r"\g<1>0.0 ", text)
    text, n2 = re.subn(r"(?m)^(coulomb_friction\s*=\s*)[^#\n]*", r"\g<1>0.0 ", text)
    arm = load_arm(src)
    assert n1 == n2 == arm.n
    path = tmp_path / src.name
    path.write_text(text)
    frless = load_arm(path)
    assert all(j.viscous_friction == 0 == j.coulomb_friction for j in frless.joints)
    return frless


def _integrate(qdd_fn, energy_fn, x0, t_end=1.5):
    n = len(x0) // 2

    def rhs(t, x):
        return np.concatenate([x[n:], qdd_fn(x[:n], x[n:])])

    sol = solve_ivp(rhs, (0.0, t_end), x0, method="DOP853", rtol=1e-10, atol=1e-10,
                    dense_output=False, t_eval=np.linspace(0.0, t_end, 61))
    assert sol.success, sol.message
    E = np.array([sum(energy_fn(x[:n], x[n:])) for x in sol.y.T])
    return sol, E


@pytest.mark.parametrize("arm", ARMS)
def test_energy_conserved_without_friction(gen_reference, arm, tmp_path):
    """Frictionless reference forward dynamics (arm file copy with zero friction)."""
    ref = reference_for(_frictionless_copy(ROOT / "arms" / f"{arm}.toml", tmp_path))
    x0 = np.array([0.3, 0.6, -0.9, 1.5, -1.0, 2.0])[: 2 * ref.n]

    def qdd(q, qd):
        return ref.forward_dynamics(q[None], qd[None], np.zeros((1, ref.n)))[0]

    def energy(q, qd):
        return ref.energy(q[None], qd[None])[0]

    sol, E = _integrate(qdd, energy, x0)
    scale = np.abs(ref.energy(sol.y[: ref.n].T, sol.y[ref.n:].T)).max()
    drift = np.abs(E - E[0]).max()
    assert drift <= 1e-7 * scale, f"energy drift {drift:.3g} J (scale {scale:.3g} J)"
    # not vacuous: kinetic and potential energy are exchanged along the motion
    T = ref.energy(sol.y[: ref.n].T, sol.y[ref.n:].T)[:, 0]
    assert T.max() - T.min() > 0.1 * scale


@pytest.mark.parametrize("arm", ARMS)
def test_generated_energy_conserved_without_friction(gen_builds, arm):
    """Generated forward_dynamics with the friction cancelled by tau = friction(qd)."""
    m = gen_builds.get(arm).py

    def free(q, qd):
        q, qd = q.tolist(), qd.tolist()             # the API takes plain floats
        return np.array(m.forward_dynamics(q, qd, m.friction(qd)))

    def energy(q, qd):
        return m.energy(q.tolist(), qd.tolist())

    _, E = _integrate(free, energy, np.array([0.3, 0.6, -0.9, 1.5, -1.0, 2.0]))
    assert np.abs(E - E[0]).max() <= 1e-7 * max(abs(E[0]), 1.0)


@pytest.mark.parametrize("arm", ARMS)
def test_generated_power_balance(gen_builds, arm):
    """dE/dt along the generated forward dynamics equals qd . (tau - friction(qd)):
    the actuators' power minus the friction losses (central differences in time)."""
    b = gen_builds.get(arm)
    rng = np.random.default_rng(9)
    n = 300
    x = random_inputs([("q", 3), ("qd", 3), ("tau", 3)], n, rng)
    q, qd, tau = x["q"], x["qd"], x["tau"]
    qdd = b.c_batch("forward_dynamics", x)[0]
    h = 1e-6
    Ep = b.c_batch("energy", {"q": q + h * qd, "qd": qd + h * qdd})[0].sum(axis=1)
    Em = b.c_batch("energy", {"q": q - h * qd, "qd": qd - h * qdd})[0].sum(axis=1)
    dE = (Ep - Em) / (2 * h)
    power = np.einsum("ni,ni->n", qd, tau - b.c_batch("friction", {"qd": qd})[0])
    assert np.allclose(dE, power, rtol=1e-6, atol=1e-6), np.abs(dE - power).max()


# ------------------------------------------------------------------ eq. 8 -> eq. 1

def _impedance_case(ref, seed, n=N):
    """States with X0, Xd0, Xdd0 near the actual motion and Fe from eq. 3."""
    q, qd, qdd = _states(ref, n, seed)
    rng = np.random.default_rng(seed + 1000)
    x = random_inputs([("M", 9), ("B", 9), ("K", 9)], n, rng)
    cases = {}
    for space in ref.model.arm.task_spaces:
        J = ref.jacobian(space, q)
        X = ref.fk(space, q)
        Xd = np.einsum("nrc,nc->nr", J, qd)
        Xdd = np.einsum("nrc,nc->nr", J, qdd) + ref.jdot_qd(space, q, qd)
        X0 = X + rng.normal(0, 0.05, X.shape)
        Xd0 = Xd + rng.normal(0, 0.2, X.shape)
        Xdd0 = Xdd + rng.normal(0, 1.0, X.shape)
        inp = dict(q=q, qd=qd, qdd=qdd, X0=X0, Xd0=Xd0, Xdd0=Xdd0, **x)
        Fe = ref.impedance_force(space, q, qd, qdd, X0, Xd0, Xdd0, x["M"], x["B"], x["K"])
        cases[space] = (inp, Fe)
    return cases


@pytest.mark.parametrize("arm", ARMS)
@pytest.mark.parametrize("lang", ["py", "c"])
def test_eq8_torque_achieves_target_impedance(gen_builds, gen_reference, arm, lang):
    """Ta from eq. 8 in eq. 1 with Fe from eq. 3 gives back exactly the commanded qdd;
    the eq. 1 force estimate then returns that Fe."""
    b = gen_builds.get(arm)
    ref = gen_reference(arm)
    call = b.py_batch if lang == "py" else b.c_batch
    for space, (inp, Fe) in _impedance_case(ref, seed=5).items():
        Ta = call(f"impedance_torque_{space}", inp)[0]
        qdd = call(f"forward_dynamics_{space}",
                   {"q": inp["q"], "qd": inp["qd"], "tau": Ta, "Fe": Fe})[0]
        err = np.abs(qdd - inp["qdd"]) / (1 + np.abs(inp["qdd"]))
        assert err.max() < 1e-9, f"{space}: qdd error {err.max():.3g}"
        # not vacuous: without the external force the arm does something else
        qdd0 = call(f"forward_dynamics_{space}",
                    {"q": inp["q"], "qd": inp["qd"], "tau": Ta, "Fe": 0 * Fe})[0]
        assert np.abs(qdd0 - inp["qdd"]).max() > 1e-3
        Fe_est, status = call(f"force_estimate_{space}",
                              {"q": inp["q"], "qd": inp["qd"], "qdd": inp["qdd"], "tau": Ta})
        und = status[:, 0] == 0.0
        assert und.mean() > 0.5, "most well-conditioned states must be undamped"
        assert np.all(status[:, 1] > 0)
        err = np.abs(Fe_est[und] - Fe[und]) / (1 + np.abs(Fe[und]))
        assert err.max() < 1e-8, f"{space}: Fe error {err.max():.3g}"
        # the undamped estimate is eq. 1 solved by numpy (J^-T tau_ext)
        eq1 = ref.force_estimate_eq1(space, inp["q"], inp["qd"], inp["qdd"], Ta)
        err = np.abs(Fe_est[und] - eq1[und]) / (1 + np.abs(eq1[und]))
        assert err.max() < 1e-8


@pytest.mark.parametrize("arm", ARMS)
def test_eq8_cylindrical_phi_error_is_wrapped(gen_builds, gen_reference, arm):
    b = gen_builds.get(arm)
    ref = gen_reference(arm)
    inp, _ = _impedance_case(ref, seed=6, n=50)["cylindrical"]
    Ta = b.c_batch("impedance_torque_cylindrical", inp)[0]
    for k in (-2, -1, 1, 3):
        shifted = dict(inp, X0=inp["X0"] + np.array([0.0, 2 * np.pi * k, 0.0]))
        Tk = b.c_batch("impedance_torque_cylindrical", shifted)[0]
        assert np.allclose(Tk, Ta, rtol=1e-9, atol=1e-9)
    # not vacuous: an unwrapped shift by pi changes the torque
    half = dict(inp, X0=inp["X0"] + np.array([0.0, 1.0, 0.0]))
    assert not np.allclose(b.c_batch("impedance_torque_cylindrical", half)[0], Ta)


# ------------------------------------------------------------------ singular J

@pytest.mark.parametrize("space", SPACES)
@pytest.mark.parametrize("lang", ["py", "c"])
def test_force_estimate_near_singularity_is_damped_and_bounded(gen_builds, space, lang):
    """Default arm, elbow straight (q2 = 0): J is singular; the estimate sets the
    damped flag and stays finite with |Fe| <= |J tau_ext| / lambda^2 and
    |Fe| <= |tau_ext| / (2 lambda) (damped least squares), lambda -> damping_max."""
    b = gen_builds.get("tachi_dd3")
    arm = load_arm(b.arm_path)
    lmax, w0 = arm.damping_max, arm.manipulability_threshold
    call = b.py_batch if lang == "py" else b.c_batch
    rng = np.random.default_rng(8)
    n = 200
    q = np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.2, 1.2, n),
                         rng.choice([0.0, 1e-9, -1e-7, 1e-5], n)])
    qd, qdd = rng.uniform(-3, 3, q.shape), rng.uniform(-10, 10, q.shape)
    tau = rng.uniform(-30, 30, q.shape)
    Fe, status = call(f"force_estimate_{space}", dict(q=q, qd=qd, qdd=qdd, tau=tau))
    assert np.all(np.isfinite(Fe)) and np.all(np.isfinite(status))
    assert np.all(status[:, 0] == 1.0), "damped flag not set at a singular J"
    w = status[:, 1]
    assert np.all(w >= 0) and np.all(w < 1e-3 * w0)
    text = b.c_batch("inverse_dynamics", dict(q=q, qd=qd, qdd=qdd))[0] - tau
    lam = lmax * (1 - w / w0)
    bound = np.linalg.norm(text, axis=1) / (2 * lam)
    assert np.all(np.linalg.norm(Fe, axis=1) <= bound * (1 + 1e-9))
    # and the damped solution still explains the part of tau_ext that J^T can produce:
    # J (J^T Fe - tau_ext) = -lambda^2 Fe
    J = b.c_batch(f"jacobian_{space}", {"q": q})[0].reshape(n, 3, 3)
    res = np.einsum("nrc,nc->nr", J, np.einsum("nrc,nr->nc", J, Fe) - text)
    assert np.allclose(res, -(lam ** 2)[:, None] * Fe, rtol=1e-8, atol=1e-8)


def test_force_estimate_damping_fades_out_at_the_threshold(gen_builds):
    """Along q2 -> 0 the flag switches on exactly where w < w0, and Fe is continuous."""
    b = gen_builds.get("tachi_dd3")
    w0 = load_arm(b.arm_path).manipulability_threshold
    q2 = np.linspace(0.0, 0.5, 2001)
    n = len(q2)
    q = np.column_stack([np.full(n, 0.4), np.full(n, 0.3), q2])
    x = dict(q=q, qd=np.full((n, 3), 0.5), qdd=np.full((n, 3), 1.0),
             tau=np.tile([2.0, 15.0, 4.0], (n, 1)))
    Fe, status = b.c_batch("force_estimate_cartesian", x)
    assert np.array_equal(status[:, 0] == 1.0, status[:, 1] < w0)
    assert status[0, 0] == 1.0 and status[-1, 0] == 0.0
    jumps = np.abs(np.diff(Fe, axis=0)).max(axis=1)
    k = np.argmax(status[:, 0] == 0.0)          # first undamped sample
    assert jumps[k - 1] < 10 * np.median(jumps[k - 20:k + 20]) + 1e-9, \
        "Fe jumps where the damping switches off"
