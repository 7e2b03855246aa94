"""Statistics of the simulated cycles: per magnet mean, std, p95 and max of each quantity."""

from __future__ import annotations

import numpy as np

__all__ = ["summarise", "QUANTITIES"]

QUANTITIES = ("impact_velocity_m_per_s", "transition_command_s", "transition_98_s", "energy_J", "peak_current_A")


def _stats(vals):
    v = np.array([a for a in vals if a is not None], float)
    if v.size == 0:
        return {"mean": None, "std": None, "p95": None, "max": None}
    return {"mean": float(v.mean()), "std": float(v.std()), "p95": float(np.percentile(v, 95)),
            "max": float(v.max())}


def summarise(cycles) -> dict:
    """Per magnet: {quantity: {mean, std, p95, max}}, the landed fraction and the failed cycles."""
    out = {}
    for direction, magnet in (("open", "opener"), ("close", "closer")):
        rows = [c[direction] for c in cycles]
        out[magnet] = {k: _stats([r[k] for r in rows]) for k in QUANTITIES}
        out[magnet]["landed_fraction"] = float(np.mean([r["landed"] for r in rows])) if rows else 0.0
        out[magnet]["failed_cycles"] = [c["cycle"] for c in cycles if not c[direction]["landed"]]
    return out
