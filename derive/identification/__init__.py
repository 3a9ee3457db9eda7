"""Pendulum-swing identification: swing logs -> arm file with provenance.

Depends only on the arm-file layer (derive.armfile, derive.armwrite) and its own numeric
model, never on the symbolic model or the code generator.

Modules: logs (format, manifest, validation), synthetic_logs (simulated swing logs),
swing_model (swing model integrators), fit (one swing), scale (absolute scale), model
(rigid-body regressors), campaign (least squares over swings, rank analysis),
plots, cli (the arm-file writer is derive.armwrite). See docs/identification.md.
"""
