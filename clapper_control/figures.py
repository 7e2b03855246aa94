"""Figures of the controller simulation, built without pyplot (save with :func:`lpm.atomic.save_figure`).

Traces with the control modes (Fig. 5.3), the phase plane (Fig. 7.23), impact histograms (Fig. 7.26-7.28).
"""

from __future__ import annotations

import numpy as np

from lpm.figure import fixed_layout, new_figure
from lpm.published import HALF_STROKE_M, LANDING_GAP_M, P_ATM

__all__ = ["traces", "phase_plane", "impact_histograms", "simulation_figures"]

MODE_COLOURS = {"hold": "#dddddd", "confirm": "#bbbbbb", "feedforward": "#cfe8ff", "landing": "#ffe0c0",
                "init": "#e4f5dc"}



def _end_of_cycles(tr, n_show):
    """Return the time at which ``n_show`` cycles of the trace are over (counting the hold phases)."""
    modes = tr["mode"]
    holds, k_end = 0, len(modes) - 1
    for k in range(1, len(modes)):
        if modes[k] == "hold" and modes[k - 1] != "hold":
            holds += 1
            if holds > 2 * n_show:
                k_end = k
                break
    return tr["t"][k_end]


def traces(tr: dict | None, cycles: list[dict]):
    """Position, velocity, currents and cylinder pressure of the first two cycles, modes shaded (Fig. 5.3)."""
    t = np.asarray(tr["t"])
    n_show = min(2, len(cycles))
    t_end = t[-1] if len(cycles) <= n_show else _end_of_cycles(tr, n_show)
    sel = t <= t_end
    ts = t[sel] * 1e3
    fig = new_figure(figsize=(9, 9), dpi=110)
    ax = fig.subplots(4, 1, sharex=True)
    ax[0].plot(ts, np.asarray(tr["x"])[sel] * 1e3, label="plant")
    ax[0].plot(ts, np.asarray(tr["x_est"])[sel] * 1e3, "--", lw=0.8, label="estimate")
    ax[0].set_ylabel("x [mm]")
    ax[0].legend(fontsize=8)
    ax[1].plot(ts, np.asarray(tr["v"])[sel], label="plant")
    ax[1].plot(ts, np.asarray(tr["v_est"])[sel], "--", lw=0.8, label="estimate")
    ax[1].set_ylabel("v [m/s]")
    ax[2].plot(ts, np.asarray(tr["io"])[sel], label="opener")
    ax[2].plot(ts, np.asarray(tr["ic"])[sel], label="closer")
    ax[2].set_ylabel("i [A]")
    ax[2].legend(fontsize=8)
    ax[3].plot(ts, (np.asarray(tr["P"])[sel] - P_ATM) / 1e5)
    ax[3].set_ylabel("cylinder gauge P [bar]")
    ax[3].set_xlabel("t [ms]")
    modes = np.asarray(tr["mode"])[sel]
    start = 0
    for k in range(1, len(modes) + 1):
        if k == len(modes) or modes[k] != modes[start]:
            c = MODE_COLOURS.get(modes[start])
            if c:
                for a in ax:
                    a.axvspan(ts[start], ts[k - 1], color=c, lw=0)
            start = k
    ax[0].set_title("control modes: green initialisation, grey hold (darker: its seat confirmation), blue release + "
                    "feedforward, orange landing (Fig. 5.3)", fontsize=9)
    fixed_layout(fig, hspace=0.15)
    return fig


def phase_plane(tr: dict | None, cycles: list[dict]):
    """Velocity over position of every stroke outside the holds, opener and closer apart, impacts marked (Fig. 7.23)."""
    fig = new_figure(figsize=(6.5, 4.5), dpi=110)
    ax = fig.subplots()
    x = np.asarray(tr["x"]) * 1e3
    v = np.asarray(tr["v"])
    m = np.asarray(tr["mode"]) != "hold"
    opening = m & (v >= 0)
    closing = m & (v < 0)
    ax.plot(np.where(opening, x, np.nan), np.where(opening, v, np.nan), lw=0.3, alpha=0.6, c="C0",
            label="opening (opener lands at +4 mm)")
    ax.plot(np.where(closing, x, np.nan), np.where(closing, v, np.nan), lw=0.3, alpha=0.6, c="C1",
            label="closing (closer lands at -4 mm)")
    s2 = HALF_STROKE_M * 1e3
    for name, side, c in (("opener", s2, "C0"), ("closer", -s2, "C1")):
        vi = [cy[name]["impact_velocity_m_per_s"] for cy in cycles if cy[name]["impact_velocity_m_per_s"] is not None]
        ax.plot([side] * len(vi), [np.sign(side) * a for a in vi], "x", c=c, ms=4, label=f"{name} impacts")
    ax.axvline((HALF_STROKE_M - LANDING_GAP_M) * 1e3, ls=":", c="k", lw=0.8)
    ax.axvline((-HALF_STROKE_M + LANDING_GAP_M) * 1e3, ls=":", c="k", lw=0.8)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("v [m/s]")
    ax.legend(fontsize=7, loc="lower center")
    ax.set_title(f"phase plane, {len(cycles)} cycles (dotted: landing engagement)", fontsize=9)
    fixed_layout(fig)
    return fig


#: EVO pressure classes of the histograms (thesis Fig. 7.26-7.28: 1, 3 and 5 bar) [bar]: (label, low, high)
PRESSURE_CLASSES = (("1 bar", 0.0, 2.0), ("3 bar", 2.0, 4.0), ("5 bar", 4.0, np.inf))


def impact_histograms(cycles: list[dict]):
    """Impact-velocity histograms per magnet and EVO pressure class (1, 3, 5 bar: Fig. 7.26-7.28)."""
    fig = new_figure(figsize=(11, 6), dpi=110)
    ax = fig.subplots(2, len(PRESSURE_CLASSES), sharey=True, sharex=True)
    allv = [c[n]["impact_velocity_m_per_s"] for c in cycles for n in ("opener", "closer")
            if c[n]["impact_velocity_m_per_s"] is not None]
    bins = np.linspace(0, max(0.2, max(allv, default=0.2)), 41)
    for row, name in enumerate(("opener", "closer")):
        for col, (label, lo, hi) in enumerate(PRESSURE_CLASSES):
            a = ax[row, col]
            vals = [c[name]["impact_velocity_m_per_s"] for c in cycles if lo <= c["evo_bar"] < hi
                    and c[name]["impact_velocity_m_per_s"] is not None]
            a.hist(vals, bins=bins)
            a.axvline(0.1, c="r", ls="--", lw=0.8)
            a.set_title(f"{name}, EVO {label} ({lo:g}-{hi:g}): n {len(vals)}" +
                        (f", mean {np.mean(vals):.3f}, max {np.max(vals):.3f} m/s" if vals else ""), fontsize=8)
            if row == 1:
                a.set_xlabel("impact velocity [m/s]")
        ax[row, 0].set_ylabel("cycles")
    fixed_layout(fig, wspace=0.1, hspace=0.25)
    return fig


def simulation_figures(tr: dict | None, cycles: list[dict]) -> dict:
    """{file key: Figure} of one simulation: ``traces``, ``phase_plane``, ``histograms``."""
    return {"traces": traces(tr, cycles), "phase_plane": phase_plane(tr, cycles),
            "histograms": impact_histograms(cycles)}
