"""Pendulum-swing identification (issue 5): swing logs -> arm file with provenance.

Modules: logs (format, manifest, validation), generator (simulated swing logs),
sim (swing model integrators), fit (one swing), scale (absolute scale), model
(rigid-body regressors), campaign (least squares over swings, rank analysis),
armwrite (arm-file TOML), plots, cli. See docs/identification.md.
"""
