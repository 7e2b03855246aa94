"""``pipeline.py identify-mechanics``: grey-box m, b, F_v from free-release records (k given)."""

from __future__ import annotations

import argparse

from fit.csvio import DataError, read_release_csv
from fit.mechanics import IdentificationError, identify_mechanics
from lpm import strict_json

from .errors import UsageError
from .ranges import check

__all__ = ["command"]


def command(args: argparse.Namespace) -> int:
    """Run ``identify-mechanics``."""
    check("--k-N-per-m", args.k_N_per_m)
    try:
        recs = read_release_csv(args.data)
        r = identify_mechanics(recs, args.k_N_per_m)
    except DataError as exc:
        raise UsageError(str(exc) if str(exc).startswith(args.data) else f"{args.data}: {exc}") from None
    except IdentificationError as exc:
        raise UsageError(f"{args.data}: {exc}") from None
    if args.json:
        print(strict_json.dumps(r, indent=1))
    else:
        p = r["parameters"]
        print(f"m {p['m_kg']:.4f} kg, b {p['b_N_s_per_m']:.3f} N s/m, F_v {p['F_v_N']:.2f} N "
              f"(k {p['k_N_per_m']:.0f} N/m given); fit {r['fit_percent']:.1f} % on the {r['held_out']}")
    return 0
