"""The paper's experiments in simulation (Tachi, Sakaki & Arai 1990, section IV), a stability
map and the rendered impedance.

    python -m sim.experiments --out DIR [--fast] [--only 1,5 | --only stability_map]
                              [--results docs/results.json] [--animate]

writes one PNG per experiment and DIR/results.json (all numbers and pass/fail checks); with
``--results PATH`` also the committed copy whose numbers the docs quote (``quoted``). One
experiment alone: ``--only ID`` or ``python -m sim.exp_<name> --out DIR``. ``--animate`` also
writes a GIF of the arm (sim.view, sim.animations) for experiments 1, 2 and 3.

1. compliance (Fig. 4)           sim.exp_compliance
4. estimation (Fig. A-1)         sim.exp_estimation
3. collision (Figs. 7-8)         sim.exp_collision
2. surface following (Figs. 5-6) sim.exp_surface
5. stability map                 sim.exp_stability
6. rendered impedance Z(jw)      sim.exp_impedance
7. unified strategy online       sim.exp_unified
8. pose compliance (Fig. 4, 6-D) sim.exp_pose            (UR5, Panda)
9. pose collision (Fig. 8, tool) sim.exp_pose_collision  (UR5)
10. Panda null-space push        sim.exp_pose
11. friction on real arms        sim.exp_friction        (stick-slip plant; Z1, UR5)
12. claims map                   sim.exp_claims (where each claim holds: period x delay x
                                 contact stiffness; --workers)

The controller in the loop is the runtime's ``runtime.controller.ImpedanceController``; the
tuning is ``runtime.tuning``; shared set-up in sim.scenario, measures in sim.criteria, figure
plumbing in sim.plots. ``--mismatch PCT`` gives every controller a model whose dynamic
parameters are off by PCT % (sim.mismatch). ``--fast`` is the short version that
``tests/test_sim_experiments.py`` runs and checks.
"""
from __future__ import annotations

import sys
from functools import partial

from . import exp_claims as exp_claims_mod
from . import exp_collision as exp_collision_mod
from . import exp_compliance as exp_compliance_mod
from . import exp_estimation as exp_estimation_mod
from . import exp_friction as exp_friction_mod
from . import exp_impedance as exp_impedance_mod
from . import exp_pose as exp_pose_mod
from . import exp_pose_collision as exp_pose_collision_mod
from . import exp_stability as exp_stability_mod
from . import exp_surface as exp_surface_mod
from . import exp_unified as exp_unified_mod
from . import runner
from .registry import Experiment

# ============================================================================ registry
#: every experiment, in the order of a full run; the variants run only in the full run
REGISTRY = (
    exp_compliance_mod.EXPERIMENT,
    exp_estimation_mod.EXPERIMENT,
    exp_collision_mod.EXPERIMENT,
    exp_surface_mod.EXPERIMENT,
    exp_stability_mod.EXPERIMENT,
    exp_impedance_mod.EXPERIMENT,
    exp_unified_mod.EXPERIMENT,
    exp_pose_mod.EXPERIMENT,
    exp_pose_collision_mod.EXPERIMENT,
    exp_pose_mod.NULLSPACE,
    exp_friction_mod.EXPERIMENT,
    exp_claims_mod.EXPERIMENT,
    Experiment("1m", "compliance_mismatch_10pct",
               partial(exp_compliance_mod.exp_compliance, mismatch_pct=10.0),
               gate=False, full_only=True, subdir="variants",
               title="compliance again with the controller's model off by +10 % (robustness)"),
    Experiment("2d", "surface_following_one_sample_delay",
               partial(exp_surface_mod.exp_surface, compute_delay="one_sample"),
               gate=False, full_only=True, subdir="variants",
               title="surface following again with the one-sample actuation delay"),
)
EXPERIMENTS = {e.id: e for e in REGISTRY}
ORDER = tuple(e.id for e in REGISTRY if not e.full_only)


def main(argv=None):
    return runner.main(sys.argv[1:] if argv is None else argv, REGISTRY,
                       "python -m sim.experiments", __doc__)


if __name__ == "__main__":
    sys.exit(main())
