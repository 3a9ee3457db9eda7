"""Offline simulation of the sensorless impedance controller (issue 4).

Modules:
    simulator     Simulator: true arm (generated forward dynamics, RK4) + environment +
                  encoder model + the runtime controller at its own period (ZOH torque)
    encoder       EncoderModel: quantized angles, edge time stamps on a 1 MHz clock, noise
    environments  spring-damper plane / cylinder wall (optional Hunt-Crossley), rigid ball,
                  struck pendulum with a soft ball, a "hand" spring, Combined
    mismatch      controller model with arm parameters off by a given %
    experiments   the paper's experiments (Figs. 4, 6, 8, A-1) and a stability map:
                  ``python -m sim.experiments --out DIR [--fast]``

numpy, scipy and matplotlib are fine here: this is an offline tool, not the control path.
"""
from .encoder import EncoderModel, EncoderSnapshot  # noqa: F401
from .simulator import Simulator, SimResult  # noqa: F401
