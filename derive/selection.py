"""Selection: which formulation's program each generated function gets.

For every function the expression sets are built (closed form and/or recursive, with the
DH-like folding and the articulated-body forward dynamics where they apply), lowered to
programs (derive/program.py) and compared by operation count; `auto` keeps the cheaper
per function (ties to the closed form). Every decision counts terms, axes and operations,
never seconds, so the choice is the same on every machine.
"""
from __future__ import annotations

import time

from .armfile import Arm

FORMULATIONS = ("auto", "closed", "recursive")


class Stage:
    """Times one stage into `timings`; when it runs for more than a second, `progress`
    (a callable taking a line, or None) hears that it started and how long it took."""

    def __init__(self, name: str, timings: dict, progress=None):
        self.name, self.timings, self.progress = name, timings, progress
        self.timer = None
        self.announced = False

    def _announce(self):
        self.announced = True
        self.progress(f"{self.name} ...")

    def __enter__(self):
        self.t0 = time.perf_counter()
        if self.progress is not None:
            import threading
            self.timer = threading.Timer(1.0, self._announce)
            self.timer.daemon = True
            self.timer.start()
        return self

    def __exit__(self, *exc):
        dt = time.perf_counter() - self.t0
        self.timings[self.name] = self.timings.get(self.name, 0.0) + dt
        if self.timer is not None:
            self.timer.cancel()
            if self.announced and exc[0] is None:
                self.progress(f"{self.name} done in {dt:.1f} s")
        return False


def build_programs(arm: Arm, symbolic: bool, formulation: str, timings: dict,
                   progress=None, notes: list | None = None):
    """Lowered programs of every generated function, each from the formulation that
    costs fewer operations (`auto`; ties go to the closed form), or from the one asked
    for. Returns (programs, ops by formulation: {function: {formulation: n_ops}}, params).

    `auto` only tries the closed form when its geometry gate (dynamics.closed_form_outlook)
    passes and stops it at dynamics.MAX_INERTIA_TERMS; both decisions count terms and
    axes, never seconds, so the choice is the same on every machine."""
    from .dynamics import MAX_INERTIA_TERMS, ClosedFormTooLarge, closed_form_outlook, \
        derive_model
    from .expressions import ExpressionSet
    from .program import lower
    from .recursive import ABA_MIN_JOINTS, dh_folding_applies

    if formulation not in FORMULATIONS:
        raise ValueError(f"formulation must be one of {FORMULATIONS}, got {formulation!r}")
    notes = notes if notes is not None else []
    candidates = {}
    if formulation in ("auto", "closed"):
        why = closed_form_outlook(arm) if formulation == "auto" else None
        if why is not None:
            notes.append(f"closed form not tried: {why}; using the recursive formulation")
        else:
            try:
                with Stage("model (closed form)", timings, progress):
                    model = derive_model(arm, symbolic=symbolic,
                                         max_terms=MAX_INERTIA_TERMS
                                         if formulation == "auto" else None)
                    fns = ExpressionSet(arm, "closed", symbolic, model=model).functions()
                with Stage("cse (closed form)", timings, progress):
                    candidates["closed"] = [lower(f) for f in fns]
            except ClosedFormTooLarge as e:
                notes.append(f"closed form stopped: {e}; using the recursive formulation")
    if formulation in ("auto", "recursive"):
        with Stage("model (recursive)", timings, progress):
            # the folding of constant rotations (recursive.Recursive, dh): where it changes
            # anything, the one whose eq. 8 costs fewer operations (ties to the DH-like one)
            fns = ExpressionSet(arm, "recursive", symbolic, dh=True).functions()
            dh = True
            if dh_folding_applies(arm):
                key = f"impedance_torque_{arm.task_spaces[0]}"
                plain = ExpressionSet(arm, "recursive", symbolic, dh=False).functions()
                cost = [lower(next(f for f in fs if f.name == key)).n_ops for fs in (fns, plain)]
                if cost[1] < cost[0]:
                    fns, dh = plain, False
            # forward dynamics: LDL^T of the CRBA result or the articulated-body algorithm,
            # per function the one with fewer operations; ABA is only tried from
            # ABA_MIN_JOINTS joints (below that it has cost more on every arm we measured)
            aba = {}
            if arm.n >= ABA_MIN_JOINTS:
                aba = {f.name: f for f in ExpressionSet(arm, "recursive", symbolic, dh=dh,
                                                        aba=True).functions()
                       if f.name.startswith("forward_dynamics")}
        with Stage("cse (recursive)", timings, progress):
            progs = [lower(f) for f in fns]
            for i, p in enumerate(progs):
                if p.fn.name in aba:
                    alt = lower(aba[p.fn.name])
                    if alt.n_ops < p.n_ops:
                        progs[i] = alt
            candidates["recursive"] = progs
    if "recursive" not in candidates:
        # functions only the recursive pass builds: the regressor, and the pose space (the
        # closed form declines it)
        pose = "pose" in arm.task_spaces
        if pose:
            notes.append("pose space: generated from the recursive formulation (the closed "
                         "form declines it)")
        with Stage(f"regressor{' and pose' if pose else ''} (recursive)", timings, progress):
            fns = [f for f in ExpressionSet(arm, "recursive", symbolic).functions()
                   if f.name == "regressor" or (pose and f.name.endswith("_pose"))]
            candidates["recursive"] = [lower(f) for f in fns]
    names = [p.fn.name for p in next(iter(candidates.values()))]
    names += [p.fn.name for progs in candidates.values() for p in progs
              if p.fn.name not in names]
    by_name = {k: {p.fn.name: p for p in progs} for k, progs in candidates.items()}
    chosen, table = [], {}
    for name in names:
        opts = [(by_name[k][name].n_ops, i, k) for i, k in enumerate(("closed", "recursive"))
                if name in by_name.get(k, {})]
        _, _, best = min(opts)
        prog = by_name[best][name]
        prog.formulation = best
        chosen.append(prog)
        table[name] = {k: by_name[k][name].n_ops for _, _, k in opts}
    from .expressions import parameter_table
    return chosen, table, parameter_table(arm, symbolic)


