"""PNG plots (matplotlib, Agg backend: no display needed), each written whole under its
name or not at all (`save`, mrowa/outfiles.py: OutputError naming the file)."""

from __future__ import annotations

from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mrowa.firmware.kinematics import leg_to_robot  # noqa: E402
from mrowa.outfiles import replacing  # noqa: E402

LEG_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def save(fig, path: str, dpi: int) -> None:
    """The figure to `path` by way of a temporary name, and closed."""
    try:
        with replacing(path) as tmp:
            fig.savefig(tmp, dpi=dpi)
    finally:
        plt.close(fig)


def stance_intervals(stages: Sequence, i: int) -> list[tuple[int, int]]:
    """[t_on, t_off] ns intervals during which leg index i's foot is on the ground: a
    lowering move lands at its end, a lifting move leaves at its start."""
    out, t_on = [], None
    on = stages[0].moves[i].on_ground
    t_on = stages[0].t_start_ns if on else None
    for st in stages[1:]:
        m = st.moves[i]
        if m.on_ground and not on:
            t_on, on = m.t_end_ns, True
        elif on and not m.on_ground:
            out.append((t_on, m.t_start_ns))
            on = False
    if on:
        out.append((t_on, stages[-1].t_end_ns))
    return out


def plot_gait(stages: Sequence, legs: Sequence, path: str) -> None:
    """Foot paths in the robot frame (top and side views) and the stance/swing diagram."""
    fig, (ax_top, ax_side, ax_t) = plt.subplots(1, 3, figsize=(16, 5.5),
                                                gridspec_kw={"width_ratios": [1.1, 1, 1.4]})
    for i, leg in enumerate(legs):
        pts = np.array([leg_to_robot(leg, st.moves[i].target_mm) for st in stages])
        c = LEG_COLOURS[i]
        ax_top.plot(pts[:, 0], pts[:, 1], "-o", ms=3, color=c, label=f"leg {leg.leg}")
        ax_top.plot([leg.l1_mm], [leg.l2_mm], "s", color=c)
        ax_side.plot(pts[:, 1], pts[:, 2], "-o", ms=3, color=c, label=f"leg {leg.leg}")
        for t0, t1 in stance_intervals(stages, i):
            ax_t.barh(leg.leg, (t1 - t0) / 1e6, left=t0 / 1e6, color=c, edgecolor="none")
    ax_top.set(title="foot targets, top view (body frame: X right, Y forward)",
               xlabel="X mm (body frame)", ylabel="Y mm (body frame)", aspect="equal")
    ax_top.plot([], [], "s", color="grey", label="leg's coxa joint")
    ax_top.legend(fontsize=7)
    ax_side.set(title="foot targets, side view (body frame)", xlabel="Y mm (forward)",
                ylabel="Z mm (up)")
    ax_side.legend(fontsize=7)
    ax_t.set(title="stance (bar) and swing (gap)", xlabel="t ms", ylabel="leg",
             yticks=[1, 2, 3, 4, 5, 6])
    ax_t.invert_yaxis()
    fig.tight_layout()
    save(fig, path, dpi=90)


def plot_body_path(gt: dict, terrain, path: str, note: str = "") -> None:
    """The body's path (and the feet's) over the terrain's height map, top view."""
    xs, ys = terrain.grid_mm()
    h = terrain.heights_mm()
    body = gt["body_position_mm"]
    fig, ax = plt.subplots(figsize=(6, 9))
    im = ax.imshow(h, origin="lower", extent=(xs[0], xs[-1], ys[0], ys[-1]), cmap="terrain",
                   aspect="equal")
    from mpl_toolkits.axes_grid1 import make_axes_locatable
    # the colour bar as tall as the map drawn, beside it
    cax = make_axes_locatable(ax).append_axes("right", size="4%", pad=0.08)
    fig.colorbar(im, cax=cax, label="terrain height, mm")
    feet = gt["foot_position_mm"]
    for i in range(feet.shape[1]):
        on = gt["foot_contact"][:, i]
        ax.plot(feet[on, i, 0], feet[on, i, 1], ".", ms=1.5, color=LEG_COLOURS[i], alpha=0.6)
        ax.plot([], [], ".", ms=6, color=LEG_COLOURS[i], label=f"leg {i + 1}'s foot on the ground")
    ax.plot(body[:, 0], body[:, 1], "-", color="black", lw=1.5, label="body origin")
    if len(body):
        ax.plot(body[0, 0], body[0, 1], "o", color="black", label="start")
        ax.plot(body[-1, 0], body[-1, 1], "s", color="black", label="end")
        pad = 300
        ax.set_xlim(min(body[:, 0].min(), feet[..., 0].min()) - pad, max(body[:, 0].max(), feet[..., 0].max()) + pad)
        ax.set_ylim(min(body[:, 1].min(), feet[..., 1].min()) - pad, max(body[:, 1].max(), feet[..., 1].max()) + pad)
    ax.set(title="body path and foot contacts" + (f"\n{note}" if note else ""),
           xlabel="world X mm", ylabel="world Y mm")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    save(fig, path, dpi=90)


def plot_joint_tracking(t_ns, q_ref_rad, q_rad, leg: int, path: str, note: str = "") -> None:
    """One leg's three joints: the servo loop's reference against the true angle."""
    t = np.asarray(t_ns) / 1e9
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(t, np.degrees(q_ref_rad[:, j]), label="reference", lw=1)
        ax.plot(t, np.degrees(q_rad[:, j]), label="measured (world)", lw=1)
        ax.set_ylabel(f"{('coxa', 'femur', 'tibia')[j]} q{j + 1}, deg")
    axes[0].set_title(f"leg {leg}: joint tracking, the servo's reference against the world's angle"
                      + (f"\n{note}" if note else ""))
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("simulated time, s")
    fig.tight_layout()
    save(fig, path, dpi=90)


def plot_contact_timing(t_ns, contact, path: str, note: str = "") -> None:
    """The gait timing diagram from the world's foot contacts: a bar while on the ground."""
    t = np.asarray(t_ns) / 1e9
    contact = np.asarray(contact, dtype=bool)
    fig, ax = plt.subplots(figsize=(10, 3.5))
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.02
    for i in range(contact.shape[1] if contact.ndim == 2 else 0):
        on = contact[:, i]
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            ax.barh(i + 1, t[b - 1] - t[a] + dt, left=t[a], color=LEG_COLOURS[i], edgecolor="none")
    ax.set(title="foot contact (world ground truth): a bar while the foot is down"
           + (f"\n{note}" if note else ""),
           xlabel="simulated time, s", ylabel="leg",
           yticks=[1, 2, 3, 4, 5, 6])
    ax.invert_yaxis()
    fig.tight_layout()
    save(fig, path, dpi=90)
