"""Offline simulation of the sensorless impedance controller.

Modules:
    simulator     Simulator: true arm (generated forward dynamics, RK4 of
                  runtime.fake_hardware) + environment + encoder model + the runtime controller
                  at its own period, ZOH torque after a compute delay (one sample by default)
    encoder       EncoderModel (re-exported from runtime.fake_hardware: one implementation)
    environments  spring-damper plane / cylinder wall (optional Hunt-Crossley), rigid ball,
                  struck pendulum with a soft ball, a "hand" spring, a prescribed force, Combined
    mismatch      controller model with arm parameters off by a given %
    scenario      arm, home pose, period, controller factory (cut-offs tied to Nyquist)
    criteria      measures and the contact-stability criterion
    plots         figure plumbing
    exp_*         one module per experiment (Figs. 4, 6, 8, A-1, stability map, Z(jw)); each
                  declares ``EXPERIMENT`` (a registry.Experiment) beside its function
    registry      Experiment(id, name, run, options, ...): what the driver knows of one
    runner        runs registered experiments, writes results.json; the shared command line
    results_io    JSON-ready values, atomic writes (a leaf)
    quotes        the numbers the docs quote from the results (a leaf)
    experiments   the driver: the registry in run order, ``python -m sim.experiments --out DIR
                  [--fast] [--only ...]``

numpy, scipy and matplotlib are fine here: this is an offline tool, not the control path.
sim imports runtime, never the reverse.
"""
from .encoder import EncoderModel, EncoderSnapshot  # noqa: F401
from .simulator import Simulator, SimResult  # noqa: F401
