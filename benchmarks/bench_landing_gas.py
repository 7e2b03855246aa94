"""The opening landing's gas at engine speed: the shape f1 against the controller's blowdown model and the plant.

    python benchmarks/bench_landing_gas.py [--model DIR] [--cycles 200] [--seed 2] [--rpm 3000]
                                           [--discharge-scale 0.8] [--evo-crank-offset-deg 5]

Runs the cycles with the landing's frozen gas held along the shape f1 (``landing_blowdown`` off, the thesis'
way) and takes the hardest opening. Along its landing it prints three gas forces. The plant's is from its
cylinder pressure in the trace. The shape's is the frozen estimate times f1 at the lift. The controller's nominal
blowdown (``lpm.gas``) is propagated from the frozen estimate through the plant's lift. The observer propagates
it through its *estimated* lift, so this replay is close to, not equal to, what the controller had. Then it runs
the same cycles with the blowdown on (the default) and prints the impact of that cycle and each run's summary
(docs/theory.md §10, "The landing's gas"; docs/simulate.md).
"""

import argparse
import dataclasses
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from clapper_control.config import SimConfig  # noqa: E402
from clapper_control.simulation import Scenario, run_simulation  # noqa: E402
from fit.io import load_model  # noqa: E402
from lpm.gas import GasParams, f1, gas_force_N, pressure_rate_Pa_per_s  # noqa: E402
from lpm.published import GAMMA_PER_BAR_N, HALF_STROKE_M  # noqa: E402


def _landing(tr: dict, j: int):
    """Trace indices (command, landing start, seat) of the ``j``-th opening."""
    x, P, mode = np.asarray(tr["x"]), np.asarray(tr["P"]), np.asarray(tr["mode"])
    ups = np.where((x[:-1] < 0) & (x[1:] >= 0))[0]  # one upward pass through mid-stroke per opening
    k_mid = ups[j]
    k_seat = k_mid + int(np.argmax(x[k_mid:] >= HALF_STROKE_M - 1e-9))
    k_eng = k_mid + int(np.argmax(mode[k_mid:k_seat] == "landing"))
    k_cmd = k_mid - int(np.argmax(P[k_mid::-1] <= P[0] + 1.0)) + 1  # the blowdown starts at the command
    return k_cmd, k_eng, k_seat


def replay(doc: dict, tr: dict, j: int) -> list:
    """Rows (ms after the landing's start, lift mm, plant N, shape N, blowdown N) along the ``j``-th landing."""
    gas = GasParams(**doc["config"]["controller_gas_model"])
    c = doc["config"]["observer_gas_shape"]
    gamma = doc["cycles"][j]["opener"]["gas_estimate_bar"] * GAMMA_PER_BAR_N  # the estimate frozen at the landing
    t, x, P = np.asarray(tr["t"]), np.asarray(tr["x"]), np.asarray(tr["P"])
    k_cmd, k_eng, k_seat = _landing(tr, j)

    def shape(k):
        return gamma * max(float(f1(c, x[k] + HALF_STROKE_M)), 0.0)

    Pm = gas.p_atm_Pa + shape(k_eng) / (gas.C_gf * gas.A_v_m2)
    rows, every = [], max((k_seat - k_eng) // 8, 1)
    for k in range(k_eng, k_seat + 1):
        if (k - k_eng) % every == 0 or k == k_seat:
            rows.append(((t[k] - t[k_eng]) * 1e3, (x[k] + HALF_STROKE_M) * 1e3,
                         gas_force_N(gas, P[k] - gas.p_atm_Pa), shape(k), gas_force_N(gas, Pm - gas.p_atm_Pa)))
        Pm += (t[k + 1] - t[k]) * pressure_rate_Pa_per_s(gas, Pm, x[k] + HALF_STROKE_M, t[k] - t[k_cmd])
    return rows


def main() -> None:
    """Run both ways, replay the hardest opening's landing with the shape, print both summaries."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=None, help="identified model directory (default: the published LPM)")
    ap.add_argument("--cycles", type=int, default=200)
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--rpm", type=float, default=3000.0)
    ap.add_argument("--discharge-scale", type=float, default=0.8)
    ap.add_argument("--evo-crank-offset-deg", type=float, default=5.0)
    a = ap.parse_args()
    model = load_model(a.model) if a.model else None
    sc = Scenario(rpm=a.rpm, discharge_scale=a.discharge_scale, evo_crank_offset_deg=a.evo_crank_offset_deg)
    runs = {}
    for blowdown in (False, True):
        cfg = dataclasses.replace(SimConfig(seed=a.seed), landing_blowdown=blowdown)
        runs[blowdown] = run_simulation(cfg, a.cycles, "random:1:5", model=model, scenario=sc, trace=not blowdown)
    doc, tr = runs[False]
    iv = [c["opener"]["impact_velocity_m_per_s"] or np.inf for c in doc["cycles"]]
    j = int(np.argmax(iv))
    print(f"hardest opening with the shape: cycle {j}, EVO {doc['cycles'][j]['evo_bar']:.2f} bar, {iv[j]:.3f} m/s")
    print("  ms after the landing's start | lift mm | plant N | shape N | nominal blowdown N")
    for r in replay(doc, tr, j):
        print("  {:7.2f} | {:5.2f} | {:7.1f} | {:7.1f} | {:7.1f}".format(*r))
    on = runs[True][0]
    print(f"the same cycle with the blowdown: {on['cycles'][j]['opener']['impact_velocity_m_per_s']:.3f} m/s")
    for blowdown, (d, _) in runs.items():
        s = d["summary"]["opener"]
        v = s["impact_velocity_m_per_s"]
        print(f"  blowdown {'on ' if blowdown else 'off'}: openings landed {s['landed_fraction']:.1%}, "
              f"mean {v['mean']:.3f} / p95 {v['p95']:.3f} / max {v['max']:.3f} m/s")


if __name__ == "__main__":
    main()
