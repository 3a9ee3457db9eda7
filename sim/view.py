"""See the arm: its links, joints and inertias drawn in 3-D, as a PNG or an animated GIF.

    python -m sim.view ARM [--tip LINK] [--q Q1 Q2 ...] [--out pose.png] [--elev 20 --azim -60]

ARM is an arm file or a URDF (with ``--tip``). The drawing (matplotlib 3-D, Agg; base frame,
m): each link is a capsule from its joint's origin to the next joint's origin (the last one to
the tool point), each joint a short dark cylinder along its axis, each link's inertia the
translucent box of uniform density with the same mass and principal moments, at its centre
of mass along its principal axes (half extents clipped at BOX_CLIP x the arm's length), and
the tool point a red dot. Scene objects (``Cylinder``,
``Ball``, ``PendulumBob``, ``Arrow``) add the experiments' surroundings.

``animate(arm, t, Q, path, scene=...)`` writes a GIF (Pillow, which matplotlib brings) of a
joint trajectory; ``scene(k)`` gives the objects at frame time t[k]. The experiments call it
with ``--animate`` (``python -m sim.experiments --animate``).
"""
from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass

import numpy as np

from derive.frames import joint_frames, tool_point
from derive.inertia import matrix, rotated

from .plots import pyplot

LINK_COLOR = "#4a78b5"
JOINT_COLOR = "#222222"
BOX_COLOR = "#e0a030"
BOX_CLIP = 0.12          # box half extents at most this x the arm's length (CAD inertias of
                         # small links are often inflated far beyond their body)


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder wall (axis along z through (x, y)), radius and z range, m."""
    x: float
    y: float
    radius: float
    z0: float
    z1: float
    phi0: float = -math.pi
    phi1: float = math.pi


@dataclass(frozen=True)
class Ball:
    """A sphere: centre (3, m) and radius (m)."""
    center: tuple
    radius: float
    color: str = "#888888"


@dataclass(frozen=True)
class PendulumBob:
    """A pendulum: its pivot and bob centre (3, m) and the bob's radius (m)."""
    pivot: tuple
    bob: tuple
    radius: float


@dataclass(frozen=True)
class Arrow:
    """A force arrow at a point (3, m): the force (N) drawn at `scale` m per N."""
    at: tuple
    force: tuple
    scale: float = 0.01


def _box_corners(center, R, half):
    s = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    return np.asarray(center) + (s * half) @ np.asarray(R).T


_FACES = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))


def inertia_box(mass, ic6):
    """(principal axes R, half extents) of the uniform box with this mass and inertia about
    its centre; extents of a degenerate (triangle-equality) body are clipped at zero."""
    w, R = np.linalg.eigh(matrix(ic6))
    sq = [max(6.0 / mass * (w[(i + 1) % 3] + w[(i + 2) % 3] - w[i]), 0.0) for i in range(3)]
    return R, 0.5 * np.sqrt(sq)


def arm_points(arm, q):
    """Joint origins and the tool point (n + 1 points, m, base frame) at q."""
    return np.array([p for _, p, _ in joint_frames(arm, q)] + [tool_point(arm, q)])


def _length_scale(arm):
    L = sum(math.sqrt(sum(v * v for v in j.origin_xyz)) for j in arm.joints)
    return max(L + math.sqrt(sum(v * v for v in arm.ee_point)), 0.05)


def draw_arm(ax, arm, q, boxes=True, alpha=1.0):
    """Draw the arm at q (rad) into a 3-D axes; returns its points (for the view limits)."""
    fr = joint_frames(arm, q)
    pts = arm_points(arm, q)
    L = _length_scale(arm)
    base = np.zeros(3)
    ax.plot(*np.array([base, pts[0]]).T, color="#777777", lw=6, solid_capstyle="round",
            alpha=alpha)
    ax.plot(*pts.T, color=LINK_COLOR, lw=7, solid_capstyle="round", alpha=alpha)
    for R, p, z in fr:
        seg = np.array([p - 0.04 * L * z, p + 0.04 * L * z])
        ax.plot(*seg.T, color=JOINT_COLOR, lw=11, solid_capstyle="butt", alpha=alpha)
    if boxes:
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection
        for (R, p, _), j in zip(fr, arm.joints):
            lk = j.link
            if lk.mass <= 0:
                continue
            P, half = inertia_box(lk.mass, rotated(lk.inertia, R))
            half = np.minimum(half, BOX_CLIP * L)
            c = p + R @ np.asarray(lk.com, float)
            cor = _box_corners(c, P, half)
            ax.add_collection3d(Poly3DCollection([cor[list(f)] for f in _FACES],
                                                 facecolor=BOX_COLOR, edgecolor="#9a6a10",
                                                 linewidths=0.4, alpha=0.22 * alpha))
    ax.scatter(*pts[-1], color="red", s=25, depthshade=False)
    return np.vstack([base, pts])


def _sphere(ax, c, r, color, alpha=0.6):
    u, v = np.mgrid[0:2 * np.pi:16j, 0:np.pi:9j]
    ax.plot_surface(c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v),
                    c[2] + r * np.cos(v), color=color, alpha=alpha, linewidth=0)


def draw_scene(ax, objects):
    """Draw scene objects; returns their extreme points (for the view limits)."""
    pts = []
    for ob in objects:
        if isinstance(ob, Cylinder):
            ph, z = np.meshgrid(np.linspace(ob.phi0, ob.phi1, 25), np.linspace(ob.z0, ob.z1, 2))
            X, Y = ob.x + ob.radius * np.cos(ph), ob.y + ob.radius * np.sin(ph)
            ax.plot_surface(X, Y, z, color="#6aa86a", alpha=0.25, linewidth=0)
            pts += [[X.min(), Y.min(), ob.z0], [X.max(), Y.max(), ob.z1]]
        elif isinstance(ob, Ball):
            _sphere(ax, ob.center, ob.radius, ob.color)
            pts.append(ob.center)
        elif isinstance(ob, PendulumBob):
            ax.plot(*np.array([ob.pivot, ob.bob]).T, color="#555555", lw=1.5)
            _sphere(ax, ob.bob, ob.radius, "#c8d23c", alpha=0.8)
            pts += [ob.pivot, ob.bob]
        elif isinstance(ob, Arrow):
            a, f = np.asarray(ob.at, float), np.asarray(ob.force, float) * ob.scale
            ax.quiver(*(a - f), *f, color="#c03030", linewidth=2, arrow_length_ratio=0.25)
            pts += [a, a - f]
    return np.array(pts).reshape(-1, 3)


def _limits(ax, pts, pad=0.1):
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c, r = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) * (1 + pad) + 1e-3
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(max(c[2] - r, min(lo[2], 0.0) - 0.02), c[2] + r)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


def _figure(elev, azim, size=5.0):
    plt = pyplot()
    fig = plt.figure(figsize=(size, size))
    ax = fig.add_subplot(projection="3d")
    ax.view_init(elev=elev, azim=azim)
    return plt, fig, ax


def render(arm, q, path, scene=(), title=None, elev=20.0, azim=-60.0, dpi=100):
    """The arm at q (rad) with scene objects, as a PNG at `path`."""
    plt, fig, ax = _figure(elev, azim)
    pts = np.vstack([draw_arm(ax, arm, q), draw_scene(ax, scene)])
    _limits(ax, pts)
    ax.set_title(title or f"{arm.name} at q = [" + ", ".join(f"{x:.2f}" for x in q) + "] rad",
                 fontsize=9)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return path


class VideoUnavailable(RuntimeError):
    """An .mp4 was asked for without imageio-ffmpeg installed."""


def _writer(path, fps):
    """The matplotlib writer for `path`: Pillow for .gif, ffmpeg (imageio-ffmpeg's) for .mp4."""
    from matplotlib.animation import FFMpegWriter, PillowWriter
    suffix = str(path).lower().rsplit(".", 1)[-1]
    if suffix == "gif":
        return PillowWriter(fps=fps)
    if suffix != "mp4":
        raise ValueError(f"{path}: an animation is a .gif or an .mp4")
    try:
        import imageio_ffmpeg
    except ImportError:
        raise VideoUnavailable(f"{path}: an .mp4 needs imageio-ffmpeg: pip install -e '.[video]' "
                               "(or write a .gif)") from None
    import matplotlib
    matplotlib.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
    # yuv420p and even frame sizes: the H.264 stream every player opens
    return FFMpegWriter(fps=fps, codec="libx264",
                        extra_args=["-pix_fmt", "yuv420p", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2"])


def animate(arm, t, Q, path, scene=None, fps=20, title="", elev=20.0, azim=-60.0, size=4.0,
            dpi=72, time_scale=1.0, window=None):
    """A GIF (or, for a path ending in .mp4, an H.264 video) of the joint trajectory Q
    (N x n, rad) at times t (s): one frame per 1/fps s of simulated time divided by
    `time_scale` (> 1: slow motion), over `window` = (t0, t1) s (default: all of t).
    scene(k) -> the objects at t[k]. The view limits hold the motion. A video needs the
    `video` extra (imageio-ffmpeg, which ships ffmpeg): `pip install -e '.[video]'`."""
    from matplotlib.animation import FuncAnimation
    writer = _writer(path, fps)
    t = np.asarray(t, float)
    Q = np.asarray(Q, float)
    t0, t1 = (t[0], t[-1]) if window is None else (max(window[0], t[0]), min(window[1], t[-1]))
    frames = np.searchsorted(t, np.arange(t0, t1, 1.0 / (fps * time_scale)))
    frames = np.unique(np.clip(frames, 0, len(t) - 1))
    every = np.vstack([arm_points(arm, Q[k]) for k in frames[:: max(len(frames) // 20, 1)]]
                      + [np.zeros((1, 3))])
    if scene is not None:
        every = np.vstack([every] + [draw_scene_points(scene(k)) for k in frames[::10]])
    plt, fig, ax = _figure(elev, azim, size)

    def frame(i):
        k = frames[i]
        ax.cla()
        draw_arm(ax, arm, Q[k])
        if scene is not None:
            draw_scene(ax, scene(k))
        _limits(ax, every)
        ax.view_init(elev=elev, azim=azim)
        ax.set_title(f"{title}  t = {t[k]:.2f} s", fontsize=8)
    anim = FuncAnimation(fig, frame, frames=len(frames))
    anim.save(path, writer=writer, dpi=dpi)
    plt.close(fig)
    return path


def draw_scene_points(objects):
    """The points draw_scene would span, without drawing (view limits of an animation)."""
    pts = []
    for ob in objects:
        if isinstance(ob, Cylinder):
            pts += [[ob.x - ob.radius, ob.y - ob.radius, ob.z0], [ob.x + ob.radius, ob.y + ob.radius, ob.z1]]
        elif isinstance(ob, Ball):
            pts.append(ob.center)
        elif isinstance(ob, PendulumBob):
            pts += [ob.pivot, ob.bob]
        elif isinstance(ob, Arrow):
            pts.append(ob.at)
    return np.array(pts, float).reshape(-1, 3)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim.view", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("arm", help="arm file (.toml) or URDF (.urdf, with --tip)")
    ap.add_argument("--tip", default=None, help="URDF tip link")
    ap.add_argument("--q", type=float, nargs="+", default=None, help="joint angles, rad "
                    "(default: all zero)")
    ap.add_argument("--out", default="pose.png", help="PNG to write (default pose.png)")
    ap.add_argument("--elev", type=float, default=20.0, help="view elevation, deg")
    ap.add_argument("--azim", type=float, default=-60.0, help="view azimuth, deg")
    a = ap.parse_args(argv)
    from derive.armfile import ArmFileError, one_line
    from derive.armload import load_arm
    try:
        arm = load_arm(a.arm, tip=a.tip)
    except ArmFileError as e:
        for p in e.problems:
            print(f"error: {one_line(p)}", file=sys.stderr)
        return 2
    q = a.q if a.q is not None else [0.0] * arm.n
    if len(q) != arm.n:
        print(f"error: --q: {arm.name} has {arm.n} joints, got {len(q)} angles", file=sys.stderr)
        return 2
    try:
        render(arm, q, a.out, elev=a.elev, azim=a.azim)
    except OSError as e:
        print(f"error: {a.out}: cannot write: {e.strerror or e}", file=sys.stderr)
        return 2
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
