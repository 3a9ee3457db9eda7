"""Animations of the experiments (``--animate``): the arm with its surroundings, as GIFs.

Each function takes an experiment's simulation result and writes ``path`` (a GIF) with
sim.view.animate: the compliance push (the hand's force as an arrow), surface following
(the cylinder wall and the steel ball), the collision (the struck pendulum). With
``video=True`` (``--video``) each also writes the same animation as an .mp4 beside the GIF
(imageio-ffmpeg, the ``video`` extra).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import view

ARM_FILE = Path(__file__).resolve().parent.parent / "arms" / "tachi_dd3.toml"


def arm_spec(path=ARM_FILE):
    """The experiments' arm as an arm-file Arm (geometry and inertias for drawing)."""
    from derive.armload import load_arm
    return load_arm(path)


def _write(path, video, draw):
    """draw(p) for the GIF path, and for the .mp4 beside it when `video`; returns the GIF's."""
    draw(path)
    if video:
        draw(str(Path(path).with_suffix(".mp4")))
    return path


def compliance(r, path, time_scale=0.25, fps=10, video=False):
    """The tool pushed by the hand: the contact force (r.F, N) drawn at the tool (both
    pushes, 4x faster than real time)."""
    def scene(k):
        F = r.F[k]
        return [view.Arrow(tuple(r.x[k]), tuple(F), scale=0.004)] if np.any(F) else []
    return _write(path, video, lambda p: view.animate(
        arm_spec(), r.t, r.q, p, scene=scene, time_scale=time_scale, fps=fps,
        title="compliance (Fig. 4), 4x speed"))


def surface(r, cfg, path, time_scale=1.0, video=False):
    """Surface following: the cylinder wall (radius cfg['R'] about axis 1) and the ball."""
    import math
    z, R = cfg["z"], cfg["R"]
    ball_c = (R * math.cos(cfg["ball_phi"]), R * math.sin(cfg["ball_phi"]), z)
    objects = [view.Cylinder(0.0, 0.0, R, z - 0.08, z + 0.08, -0.45, 0.45),
               view.Ball(ball_c, cfg["ball_radius"] * 3, color="#707070")]
    return _write(path, video, lambda p: view.animate(
        arm_spec(), r.t, r.q, p, scene=lambda k: objects, time_scale=time_scale,
        title="surface following (Figs. 5-6; ball x3)", azim=-30.0))


def collision(r, pend, cfg, path, t_hit, time_scale=4.0, video=False):
    """The strike: the pendulum's rod and ball from its state (r.s[:, :2]), from 0.4 s before
    the hit (t_hit, s) to 0.6 s after it."""
    def scene(k):
        bob, _ = pend.bob(r.s[k, :2])
        return [view.PendulumBob(tuple(pend.pivot), tuple(bob), cfg["ball_radius"])]
    return _write(path, video, lambda p: view.animate(
        arm_spec(), r.t, r.q, p, scene=scene, time_scale=time_scale,
        title="collision (Figs. 7-8), slow motion x4", window=(t_hit - 0.4, t_hit + 0.6)))
