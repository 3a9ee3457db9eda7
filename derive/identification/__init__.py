"""Identification: pendulum swings, or whole-arm excitation logs -> arm file with provenance.

Swing identification depends only on the arm-file layer (derive.armfile, derive.armwrite)
and its own numeric model. Whole-arm identification also evaluates the model layer's
joint-torque regressor (derive.regressor); neither uses the code generator.

As a library: ``pipeline.load(prior, manifest)`` then ``pipeline.identify_campaign(prior,
campaign) -> CampaignResult`` (values as ``estimates.ParamEstimate`` with a ``Status``);
``report`` formats a result, ``cli`` only parses the command line and writes files.

Modules, in data-flow order: logs (format, manifest, validation), synthetic_logs (simulated
swing logs), swing_model (swing model integrators), fit (one swing), scale (absolute
scale), model (rigid-body regressors), campaign (fits -> rows), solve (the scaled SVD
solve), consistency (pseudo-inertia, log-Cholesky), estimates (statuses, the arm-file
table), suggest (what stays undetermined, extra swings), diagnostics (the logs against
the prior; re-simulation), pipeline, report, plots, cli. Whole arm: base_params (QR base
parameters), excitation (Fourier trajectory design), arm_logs (excitation logs),
arm_fit (filtering, weighted least squares, physical consistency), arm_synth (simulated
excitation logs), arm_cli (the `base`, `excite`, `fit-arm` subcommands).
See docs/identification.md.
"""
