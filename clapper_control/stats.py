"""Statistics of the simulated cycles: per magnet mean, std, p95 and max of each quantity."""

from __future__ import annotations

import numpy as np

__all__ = ["summarise", "energy_per_cycle", "QUANTITIES", "ENERGY_PARTS"]

QUANTITIES = ("impact_velocity_m_per_s", "transition_command_s", "transition_98_s", "release_s", "energy_J",
              "peak_current_A", "controller_seated_s")
ENERGY_PARTS = ("supply_J", "returned_J", "copper_J", "eddy_J", "work_on_armature_J", "hysteresis_J")


def _stats(vals):
    v = np.array([a for a in vals if a is not None], float)
    if v.size == 0:
        return {"mean": None, "std": None, "p95": None, "max": None}
    return {"mean": float(v.mean()), "std": float(v.std()), "p95": float(np.percentile(v, 95)),
            "max": float(v.max())}


def summarise(cycles: list[dict]) -> dict:
    """Per magnet: {quantity: {mean, std, p95, max}}, the landed fraction and the failed cycles."""
    out = {}
    for direction, magnet in (("open", "opener"), ("close", "closer")):
        rows = [c[direction] for c in cycles]
        out[magnet] = {k: _stats([r[k] for r in rows]) for k in QUANTITIES}
        out[magnet]["landed_fraction"] = float(np.mean([r["landed"] for r in rows])) if rows else 0.0
        out[magnet]["failed_cycles"] = [c["cycle"] for c in cycles if not c[direction]["landed"]]
        out[magnet]["bounces"] = int(sum(r.get("bounces", 0) for r in rows))
        out[magnet]["lift_offs"] = int(sum(r.get("lift_offs", 0) for r in rows))
        out[magnet]["replans"] = int(sum(r.get("replans", 0) for r in rows))
    return out


def energy_per_cycle(cycles: list[dict]) -> dict:
    """Mean energy per cycle [J] (both strokes, each with the hold after it), split by :data:`ENERGY_PARTS`.

    A part that some stroke lacks (None: the hysteresis loss of a model without loop data) is None.
    """
    per = {k: [[c[d]["energy"][k] for d in ("open", "close")] for c in cycles] for k in ENERGY_PARTS}
    return {k: (float(np.mean([sum(p) for p in v])) if v and all(x is not None for p in v for x in p) else None)
            for k, v in per.items()}
