"""Validation of the FEA and LPM forces against a force dataset (measured or otherwise).

The dataset is read by :func:`fit.csvio.read_force_csv`; this module computes the
per-point errors and their statistics, overall and split at 0.5 mm (SPEC §7, Fig. 7.5).
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["error_statistics", "compare", "example_path", "EXAMPLE_NAME"]


def error_statistics(measured, predicted, gap_mm) -> dict:
    """RMS and max absolute [N] and relative errors, overall and split at 0.5 mm."""
    measured = np.asarray(measured, float)
    predicted = np.asarray(predicted, float)
    gap_mm = np.asarray(gap_mm, float)

    def block(sel):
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


def compare(points, fea_force, lpm_force) -> tuple[list[dict], dict]:
    """Per-point rows and statistics of the FEA and LPM predictions."""
    meas = points["force_N"]
    rows = []
    for k in range(meas.size):
        r = {"row": int(points["row"][k]), "magnet": str(points["magnet"][k]), "gap_mm": float(points["gap_mm"][k]),
             "current_A": float(points["current_A"][k]), "measured_N": float(meas[k]),
             "fea_N": float(fea_force[k]), "lpm_N": float(lpm_force[k])}
        for name in ("fea", "lpm"):
            e = r[f"{name}_N"] - r["measured_N"]
            r[f"{name}_error_N"] = e
            r[f"{name}_rel_error"] = e / r["measured_N"] if r["measured_N"] != 0 else float("nan")
        rows.append(r)
    stats = {"fea": error_statistics(meas, fea_force, points["gap_mm"]),
             "lpm": error_statistics(meas, lpm_force, points["gap_mm"])}
    return rows, stats


EXAMPLE_NAME = "example_force_published_lpm_table61_NOT_MEASURED.csv"


def example_path() -> str:
    """Return the shipped example dataset: the *published LPM* on the Table 6.1 grid, NOT measurements."""
    return os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", EXAMPLE_NAME)
