"""Validation of the FEA and LPM forces against a force dataset (measured or otherwise).

The dataset is read by :func:`fit.csvio.read_force_csv`; this module computes the
per-point errors and their statistics, overall and split at 0.5 mm (docs/theory.md §7, Fig. 7.5).
"""

from __future__ import annotations

import os

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["error_statistics", "compare", "example_path", "EXAMPLE_NAME"]


def error_statistics(measured: ArrayLike, predicted: ArrayLike, gap_mm: ArrayLike) -> dict:
    """RMS and max absolute [N] and relative errors, overall and split at 0.5 mm."""
    measured = np.asarray(measured, float)
    predicted = np.asarray(predicted, float)
    gap_mm = np.asarray(gap_mm, float)

    def block(sel: np.ndarray):
        if not np.any(sel):
            return {"n": 0}
        e = predicted[sel] - measured[sel]
        nz = sel & (measured != 0)
        rel = (predicted[nz] - measured[nz]) / measured[nz]
        return {"n": int(sel.sum()), "rms_abs_N": float(np.sqrt(np.mean(e ** 2))),
                "max_abs_N": float(np.max(np.abs(e))),
                "rms_rel": float(np.sqrt(np.mean(rel ** 2))) if rel.size else None,
                "max_rel": float(np.max(np.abs(rel))) if rel.size else None}

    allp = np.ones(measured.size, bool)
    return {"all": block(allp), "gap_below_0.5mm": block(gap_mm < 0.5), "gap_from_0.5mm": block(gap_mm >= 0.5)}


def compare(points: dict, fea_force: np.ndarray, lpm_force: np.ndarray) -> tuple[dict, dict]:
    """Per-point columns (arrays, in the order of the output CSV) and statistics of the FEA and LPM predictions."""
    meas = np.asarray(points["force_N"], float)
    cols = {"row": np.asarray(points["row"]), "magnet": np.asarray(points["magnet"]),
            "gap_mm": np.asarray(points["gap_mm"], float), "current_A": np.asarray(points["current_A"], float),
            "measured_N": meas, "fea_N": np.asarray(fea_force, float), "lpm_N": np.asarray(lpm_force, float)}
    with np.errstate(divide="ignore", invalid="ignore"):
        for name in ("fea", "lpm"):
            e = cols[f"{name}_N"] - meas
            cols[f"{name}_error_N"] = e
            cols[f"{name}_rel_error"] = np.where(meas != 0, e / np.where(meas != 0, meas, 1.0), np.nan)
    stats = {"fea": error_statistics(meas, fea_force, points["gap_mm"]),
             "lpm": error_statistics(meas, lpm_force, points["gap_mm"])}
    return cols, stats


def repeat_statistics(points: dict) -> dict:
    """How often a (magnet, gap, current) point was measured again, and the spread [N] between its readings.

    The spread (largest minus smallest reading of a point) is the bench's repeatability: no model can be judged
    more closely than that.
    """
    keys = list(zip(np.asarray(points["magnet"]).tolist(), np.asarray(points["gap_mm"], float).tolist(),
                    np.asarray(points["current_A"], float).tolist(), strict=True))
    groups: dict = {}
    for k, F in zip(keys, np.asarray(points["force_N"], float).tolist(), strict=True):
        groups.setdefault(k, []).append(F)
    spreads = [max(v) - min(v) for v in groups.values() if len(v) > 1]
    return {"points": len(groups), "readings": len(keys), "repeated_points": len(spreads),
            "max_spread_N": max(spreads) if spreads else None,
            "mean_spread_N": float(np.mean(spreads)) if spreads else None}


EXAMPLE_NAME = "example_force_published_lpm_table61_NOT_MEASURED.csv"


def example_path() -> str:
    """Return the shipped example dataset: the *published LPM* on the Table 6.1 grid, NOT measurements."""
    return os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", EXAMPLE_NAME)
