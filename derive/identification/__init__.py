"""Pendulum-swing identification: swing logs -> arm file with provenance.

Depends only on the arm-file layer (derive.armfile, derive.armwrite) and its own numeric
model, never on the symbolic model or the code generator.

As a library: ``pipeline.load(prior, manifest)`` then ``pipeline.identify_campaign(prior,
campaign) -> CampaignResult`` (values as ``estimates.ParamEstimate`` with a ``Status``);
``report`` formats a result, ``cli`` only parses the command line and writes files.

Modules, in data-flow order: logs (format, manifest, validation), synthetic_logs (simulated
swing logs), swing_model (swing model integrators), fit (one swing), scale (absolute
scale), model (rigid-body regressors), campaign (fits -> rows), solve (the scaled SVD
solve), consistency (pseudo-inertia, log-Cholesky), estimates (statuses, the arm-file
table), suggest (what stays undetermined, extra swings), diagnostics (the logs against
the prior; re-simulation), pipeline, report, plots, cli. See docs/identification.md.
"""
