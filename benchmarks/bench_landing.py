r"""Issue-14 landing targets: every row measured by the real ``simulate`` command, and the 5-bar release bound.

    python benchmarks/bench_landing.py --model DIR [--controller-model DIR2] [--cycles 200] [--out DIR]
                                       [--rows nominal_s0,k1.1,...] [--seeds 0,1,2]
    python benchmarks/bench_landing.py --model DIR --tradeoff [--out DIR]

``DIR``: an identified model on the thesis grid (the output directory of ``python pipeline.py run``).
``DIR2``: a model identified from a different FEA run, e.g. a coarser mesh::

    printf '[mesh]\nscale = 1.6\n' > dir2.toml
    python pipeline.py tables --config dir2.toml --out dir2 && python pipeline.py fit --tables dir2 --out dir2

Rows that need ``DIR2`` are left out without it.  ``--seeds 0,1,2`` runs each row once per seed (a row that
names its own seed runs once), and a target is met only if it is on every seed: the seed draws the sensors'
noise, the EVO pressures and the scenario's spreads, and one seed's 200 cycles miss the tails that a failure of
a fraction of a percent leaves.  Two ``simulate`` commands run at a time (the machine's two cores), so a row's
wall time is with the other core busy.  Prints one line per run, then every target of the issue with its
measured value, then the release delay at 5 bar against the holding coil's flux bound
(``clapper_control.release``): the part of command-to-impact that no landing law can shorten.

``--tradeoff`` instead runs, in process, the profile law with its default gains and with faster ones
(:data:`TRADEOFF`): 5-bar command-to-impact against the impact speeds of 60 random cycles, nominal and
with the spring 10 % stiffer -- how much of the transition a harder landing buys.  Then where the time of a
transition goes and what bounds each part (``--out DIR`` also writes ``DIR/transition_bounds.png``):

* the release, from the command until the armature moves: against the holding coil's flux bound at the
  discharge voltage (``clapper_control.release.release_delay_bounds``), at 42 V and with ``--release-V 84``;
* the landing, from the engagement at 1.5 mm to the seat: against the profile law's own plan
  (:class:`clapper_control.landing.ProfileLanding`) at the whole bridge's slew rate.  That plan is the fastest
  approach whose pull rises to the seat's push as fast as 42 V raises the flux, so its duration at the
  engagement speed is the least any stroke of this law can take, and the fastest engagement speed it can
  take at all is where the plan at the whole slew rate stops reaching;
* the flight between them, as simulated (20 cycles at 1 and at 5 bar, each discharge voltage).
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

#: Issue 26's combined worst case: another identification in the controller, a hot coil, one control period of
#: sensor delay, per-cycle preload, damping and EVO spread (plus the spring of each row).
COMBINED = ["--controller-model", "{DIR2}", "--plant-resistance-scale", "1.4", "--sensor-delay-us", "20",
            "--preload-sigma", "0.03", "--damping-sigma", "0.2", "--evo-sigma-bar", "0.3"]

ROWS = {  # name: (simulate flags, needs the second model)
    "published": ([], False),
    "nominal_s0": (["--seed", "0"], False),
    "nominal_s1": (["--seed", "1"], False),
    "nominal_s2": (["--seed", "2"], False),
    "ctrl_dir2": (["--controller-model", "{DIR2}"], True),
    "k0.9": (["--stiffness-scale", "0.9"], False),
    "k1.1": (["--stiffness-scale", "1.1"], False),
    "ctrl_dir2_k0.9": (["--controller-model", "{DIR2}", "--stiffness-scale", "0.9"], True),
    "ctrl_dir2_k1.1": (["--controller-model", "{DIR2}", "--stiffness-scale", "1.1"], True),
    "R1.4": (["--plant-resistance-scale", "1.4"], False),
    "delay20": (["--sensor-delay-us", "20"], False),
    "var": (["--preload-sigma", "0.03", "--damping-sigma", "0.2"], False),
    "rpm3000": (["--rpm", "3000"], False),
    "evo5": (["--evo-bar", "5"], False),
    "evo1": (["--evo-bar", "1"], False),
    # issue 26: the noise-free reference beside the default (realistic) sensing, and deviations combined
    "noise_free": (["--noise-free"], False),
    "combined_k0.9": (COMBINED + ["--stiffness-scale", "0.9"], True),
    "combined_k1.1": (COMBINED + ["--stiffness-scale", "1.1"], True),
    "rpm3000_k1.1": (["--rpm", "3000", "--stiffness-scale", "1.1"], False),
    # a real dwell at 3000 rpm (an engine cycle is 40 ms; the valve is open ~13 ms of it): each hold 10 ms, the
    # lift-off watch over all of it
    "rpm3000_k1.1_dwell10": (["--rpm", "3000", "--stiffness-scale", "1.1", "--hold-ms", "10"], False),
    "sag36": (["--plant-supply-V", "36"], False),
    "gas_Cd0.8": (["--discharge-scale", "0.8"], False),
    "gas_rpm_+5deg": (["--rpm", "3000", "--discharge-scale", "0.8", "--evo-crank-offset-deg", "5"], False),
    "gas_rpm_-5deg": (["--rpm", "3000", "--discharge-scale", "0.8", "--evo-crank-offset-deg", "-5"], False),
    # the flux integrators' gain off by an RC tolerance, with and without the seat calibration that recovers it
    "fluxgain0.97": (["--flux-sensor-gain", "0.97"], False),
    "fluxgain1.03": (["--flux-sensor-gain", "1.03"], False),
    "fluxgain0.97_nocal": (["--flux-sensor-gain", "0.97", "--no-seat-calibration"], False),
}

def _iv(s, m, k):
    return s[m]["impact_velocity_m_per_s"][k]


def _both(f):
    return lambda s: all(f(s, m) for m in ("opener", "closer"))


#: The issue's targets: (rows, what, test of one row's summary).
TARGETS = [
    (["nominal_s0", "nominal_s1", "nominal_s2", "ctrl_dir2"], "100 % landed, mean <= 0.05, max <= 0.10 m/s",
     _both(lambda s, m: s[m]["landed_fraction"] == 1.0 and _iv(s, m, "mean") <= 0.05 and _iv(s, m, "max") <= 0.10)),
    (["k0.9", "k1.1", "ctrl_dir2_k0.9", "ctrl_dir2_k1.1"], "100 % landed, max <= 0.15 m/s",
     _both(lambda s, m: s[m]["landed_fraction"] == 1.0 and _iv(s, m, "max") <= 0.15)),
    (["R1.4"], "max <= 0.10 m/s", _both(lambda s, m: _iv(s, m, "max") <= 0.10)),
    (["delay20"], "max <= 0.10 m/s", _both(lambda s, m: _iv(s, m, "max") <= 0.10)),
    (["var"], "mean <= 0.05, p95 <= 0.10 m/s",
     _both(lambda s, m: _iv(s, m, "mean") <= 0.05 and _iv(s, m, "p95") <= 0.10)),
    (["rpm3000"], ">= 99 % landed, max <= 0.15 m/s",
     _both(lambda s, m: s[m]["landed_fraction"] >= 0.99 and _iv(s, m, "max") <= 0.15)),
    (["evo5"], "98-98 <= 4.5 ms", _both(lambda s, m: s[m]["transition_98_s"]["max"] <= 4.5e-3)),
    (["evo5"], "command-to-impact <= 6.2 ms", _both(lambda s, m: s[m]["transition_command_s"]["max"] <= 6.2e-3)),
    ([n for n in ROWS if not n.endswith("_nocal")], "peak current <= 40 A",
     _both(lambda s, m: s[m]["peak_current_A"]["max"] <= 40.0)),
    # issue 26 (realistic sensing by default)
    (["combined_k0.9", "combined_k1.1"], "issue 26: >= 99.5 % landed, mean <= 0.08, max <= 0.20 m/s",
     _both(lambda s, m: s[m]["landed_fraction"] >= 0.995 and _iv(s, m, "mean") <= 0.08 and _iv(s, m, "max") <= 0.20)),
    (["rpm3000_k1.1", "rpm3000_k1.1_dwell10", "sag36", "gas_Cd0.8", "gas_rpm_+5deg", "gas_rpm_-5deg"],
     "issue 26: >= 99.5 % landed, max <= 0.15 m/s",
     _both(lambda s, m: s[m]["landed_fraction"] >= 0.995 and _iv(s, m, "max") <= 0.15)),
    (["nominal_s0", "nominal_s1", "nominal_s2"], "issue 26: sigma <= 0.025 m/s",
     _both(lambda s, m: _iv(s, m, "std") <= 0.025)),
    (["evo5"], "issue 26: 5 bar command-to-impact <= 6.2 ms, opener mean <= 0.05",
     lambda s: s["opener"]["transition_command_s"]["max"] <= 6.2e-3 and _iv(s, "opener", "mean") <= 0.05),
    (["evo1"], "issue 26: 1 bar command-to-impact <= 4.5 ms",
     _both(lambda s, m: s[m]["transition_command_s"]["max"] <= 4.5e-3)),
    (["fluxgain0.97", "fluxgain1.03"], "flux integrator gain +-3 %: 100 % landed, max <= 0.10 m/s",
     _both(lambda s, m: s[m]["landed_fraction"] == 1.0 and _iv(s, m, "max") <= 0.10)),
    (["published"], "issue 26: published model 100 % landed, mean <= 0.05, max <= 0.10",
     _both(lambda s, m: s[m]["landed_fraction"] == 1.0 and _iv(s, m, "mean") <= 0.05 and _iv(s, m, "max") <= 0.10)),
]


#: Landing-law settings of ``--tradeoff``: (label, SimConfig overrides).
TRADEOFF = [
    ("defaults", {}),
    ("force gain 3e4/s", {"profile_force_gain_per_s": 3e4}),
    ("force gain 5e4/s", {"profile_force_gain_per_s": 5e4}),
    ("velocity gain 3e3/s", {"profile_velocity_gain_per_s": 3e3}),
    ("force gain 5e4/s, v_f 0.1 m/s, slew 1.0", {"profile_force_gain_per_s": 5e4, "v_final_m_per_s": 0.1,
                                                 "profile_slew_fraction": 1.0}),
]


def _tradeoff_case(job):
    import dataclasses

    from clapper_control.config import SimConfig
    from clapper_control.simulation import Scenario, run_simulation
    from fit.io import load_model

    model_dir, over, evo, n, k = job
    cfg = dataclasses.replace(SimConfig(), **over)
    doc, _ = run_simulation(cfg, n, evo, model=load_model(model_dir), scenario=Scenario(stiffness_scale=k))
    return doc["summary"]


def _tradeoff(model_dir):
    from multiprocessing import get_context

    jobs = [(model_dir, over, evo, n, k) for _, over in TRADEOFF
            for evo, n, k in (("5", 20, 1.0), ("random:1:5", 60, 1.0), ("random:1:5", 60, 1.1))]
    with get_context("spawn").Pool(2) as pool:
        res = pool.map(_tradeoff_case, jobs)
    print("| landing law | 5 bar: command-to-impact max o/c ms | impact o/c m/s | 1-5 bar: mean/max o | mean/max c "
          "| k x1.1: max o/c | landed |")
    print("|---|---|---|---|---|---|---|")
    iv = _iv
    for j, (label, _) in enumerate(TRADEOFF):
        e5, nom, k11 = res[3 * j:3 * j + 3]
        landed = min(s[m]["landed_fraction"] for s in (e5, nom, k11) for m in ("opener", "closer"))
        print(f"| {label} | {e5['opener']['transition_command_s']['max'] * 1e3:.2f} / "
              f"{e5['closer']['transition_command_s']['max'] * 1e3:.2f} | {iv(e5, 'opener', 'max'):.3f} / "
              f"{iv(e5, 'closer', 'max'):.3f} | {iv(nom, 'opener', 'mean'):.3f} / {iv(nom, 'opener', 'max'):.3f} | "
              f"{iv(nom, 'closer', 'mean'):.3f} / {iv(nom, 'closer', 'max'):.3f} | {iv(k11, 'opener', 'max'):.3f} / "
              f"{iv(k11, 'closer', 'max'):.3f} | {landed:.0%} |")


def _split_strokes(tr, cycles):
    """Per opening and closing: mean (release, flight, landing) durations [s] and engagement speed [m/s] of the strokes.

    The command is the first sample after a hold, the release the record's ``release_s``, the engagement the
    first sample of the ``landing`` mode, the end the record's command-to-impact.
    """
    import numpy as np

    modes, t = tr["mode"], np.asarray(tr["t"])
    starts = [k for k in range(1, len(modes)) if modes[k - 1] == "hold" and modes[k] != "hold"]
    strokes = [(c, name) for c in cycles for name in ("opener", "closer")]
    out = {"opener": [], "closer": []}
    for k0, (c, name) in zip(starts, strokes, strict=False):
        rec = c[name]
        k = k0
        while k < len(modes) and modes[k] not in ("landing", "hold"):
            k += 1
        if k == len(modes) or modes[k] != "landing" or rec["transition_command_s"] is None:
            continue
        t_eng = t[k] - t[k0] + 20e-6  # the command is the sample before the first of the stroke
        out[name].append((rec["release_s"], t_eng - rec["release_s"], rec["transition_command_s"] - t_eng,
                          abs(tr["v"][k])))
    return {m: np.mean(v, axis=0) if v else None for m, v in out.items()}


def _bounds_case(job):
    import dataclasses

    from clapper_control.config import SimConfig
    from clapper_control.simulation import run_simulation
    from fit.io import load_model

    model_dir, evo, release_V = job
    cfg = dataclasses.replace(SimConfig(), release_V=release_V)
    doc, tr = run_simulation(cfg, 20, evo, model=load_model(model_dir), trace=True)
    return doc["summary"], _split_strokes(tr, doc["cycles"])


def _landing_plan(model_dir, speeds, fractions):
    """{slew fraction: [(engagement speed, planned landing time [s], the plan's speed at 1.5 mm)]} of the opener."""
    import dataclasses

    from clapper_control.config import SimConfig
    from clapper_control.landing import ProfileLanding
    from clapper_control.models import control_magnets
    from fit.io import load_model
    from lpm.mechanics import TABLE_B2
    from lpm.published import HALF_STROKE_M, LANDING_GAP_M

    ctrl = control_magnets(load_model(model_dir)).ctrl["opener"]
    res = {}
    for rho in fractions:
        law = ProfileLanding(ctrl, TABLE_B2, TABLE_B2.F_v_N,
                             dataclasses.replace(SimConfig(), profile_slew_fraction=rho).law, None, 0.0)
        res[rho] = []
        for v0 in speeds:
            law.start(HALF_STROKE_M - LANDING_GAP_M, v0, 0.0, 0.0)
            res[rho].append((v0, law.tf, law.profile(LANDING_GAP_M)[0]))
    return res


def _transition_bounds(model_dir, out):
    """Print where a transition's time goes and each part's bound; the figure into ``out`` (if given)."""
    from multiprocessing import get_context

    import numpy as np

    from clapper_control.config import SimConfig
    from clapper_control.models import control_magnets
    from clapper_control.release import release_delay_bounds, seat_push_N
    from fit.io import load_model
    from lpm.gas import GasParams, gas_force_N
    from lpm.mechanics import TABLE_B2
    from lpm.published import HALF_STROKE_M, LANDING_GAP_M

    speeds = np.round(np.arange(1.4, 3.41, 0.1), 2)
    plan = _landing_plan(model_dir, speeds, (0.2, 0.5, 1.0))
    full = plan[1.0]
    v_max = max(v for _, _, v in full)
    t_min = min(tf for _, tf, _ in full)
    reach = [(v0, tf) for v0, tf, v in full if v >= v0 - 1e-3]
    print(f"\nlanding from 1.5 mm, the profile law's plan (opener, no gas at the seat): at the whole bridge's slew "
          f"rate the fastest engagement it can take is {v_max:.2f} m/s, and it lands from there in "
          f"{t_min * 1e3:.3f} ms")
    print("| engagement speed m/s | " + " | ".join(f"plan at slew {r:g}: ms" for r in plan) + " |")
    print("|---|" + "---|" * len(plan))
    for j, v0 in enumerate(speeds[::2]):
        cells = [f"{plan[r][2 * j][1] * 1e3:.3f}" if plan[r][2 * j][2] >= v0 - 1e-3 else "can't" for r in plan]
        print(f"| {v0:.1f} | " + " | ".join(cells) + " |")
    cfg, mags = SimConfig(), control_magnets(load_model(model_dir))
    jobs = [(model_dir, evo, V) for evo in ("1", "5") for V in (None, 84.0)]
    with get_context("spawn").Pool(2) as pool:
        res = pool.map(_bounds_case, jobs)
    print("\n| EVO | discharge | magnet | release (bound) ms | flight ms | engagement speed m/s | landing (plan at the "
          "whole slew rate from that speed) ms | command-to-impact mean / max ms | impact mean / max m/s |")
    print("|---|---|---|---|---|---|---|---|---|")
    rows = []
    for (_, evo, V), (summ, split) in zip(jobs, res, strict=True):
        for name in ("opener", "closer"):
            gas = gas_force_N(GasParams(), float(evo) * 1e5) if name == "opener" else 0.0
            hold = mags.plant["closer" if name == "opener" else "opener"]
            push = seat_push_N(TABLE_B2, name == "opener", gas)
            b = release_delay_bounds(hold, push, cfg.i_hold_A - cfg.hold_band_A, V or cfg.supply_V)
            r, f, land, v_e = split[name]
            t_plan = float(np.interp(v_e, [p[0] for p in reach], [p[1] for p in reach]))
            tc, iv = summ[name]["transition_command_s"], summ[name]["impact_velocity_m_per_s"]
            rows.append((evo, V or cfg.supply_V, name, r, b["t_min_s"], f, land, t_plan))
            print(f"| {evo} bar | -{V or cfg.supply_V:g} V | {name} | {r * 1e3:.2f} ({b['t_min_s'] * 1e3:.2f}) | "
                  f"{f * 1e3:.2f} | {v_e:.2f} | {land * 1e3:.2f} ({t_plan * 1e3:.2f}) | {tc['mean'] * 1e3:.2f} / "
                  f"{tc['max'] * 1e3:.2f} | {iv['mean']:.3f} / {iv['max']:.3f} |")
    # the spring's own swing from rest on one seat to the engagement gap of the other, no loss and no magnet
    w = math.sqrt(TABLE_B2.k_N_per_m / TABLE_B2.m_kg)
    t_free = (math.pi / 2 + math.asin((HALF_STROKE_M - LANDING_GAP_M) / HALF_STROKE_M)) / w
    print(f"\nthe spring's free swing from one seat to the other's 1.5 mm (no loss, no magnet): {t_free * 1e3:.2f} ms; "
          f"with the release bound and the fastest landing plan, at 1 bar (opener): "
          + ", ".join(f"-{r[1]:g} V {(r[4] + t_free + t_min) * 1e3:.2f} ms" for r in rows
                      if r[0] == "1" and r[2] == "opener"))
    if out:
        _bounds_figure(plan, rows, os.path.join(out, "transition_bounds.png"))


def _bounds_figure(plan, rows, path):
    from lpm.atomic import save_figure
    from lpm.figure import fixed_layout, new_figure

    fig = new_figure(figsize=(11, 4.5), dpi=110)
    ax = fig.subplots(1, 2)
    for rho, pts in plan.items():
        ok = [(v0, tf) for v0, tf, v in pts if v >= v0 - 1e-3]
        ax[0].plot([p[0] for p in ok], [p[1] * 1e3 for p in ok], "o-", ms=3, label=f"slew fraction {rho:g}")
    ax[0].set_xlabel("engagement speed at 1.5 mm [m/s]")
    ax[0].set_ylabel("planned landing time [ms]")
    ax[0].set_title("profile law's landing from 1.5 mm (ends where the bridge cannot follow)", fontsize=9)
    ax[0].legend(fontsize=8)
    labels = [f"{evo} bar {name[0]}\n-{V:g} V" for evo, V, name, *_ in rows]
    x = range(len(rows))
    bottom = [0.0] * len(rows)
    for j, (lab, c) in enumerate((("release", "C3"), ("flight", "C0"), ("landing", "C1"))):
        h = [r[(3, 5, 6)[j]] * 1e3 for r in rows]
        ax[1].bar(x, h, bottom=bottom, color=c, label=lab)
        bottom = [b + hh for b, hh in zip(bottom, h, strict=True)]
    ax[1].plot(x, [r[4] * 1e3 for r in rows], "k_", ms=14, label="release bound")
    ax[1].plot(x, [(r[3] + r[5] + r[7]) * 1e3 for r in rows], "kv", ms=5, label="landing as planned at the whole slew")
    ax[1].axhline(6.2, c="r", ls="--", lw=0.8, label="targets 6.2 / 4.5 ms")
    ax[1].axhline(4.5, c="r", ls="--", lw=0.8)
    ax[1].set_xticks(list(x), labels, fontsize=7)
    ax[1].set_ylabel("command to impact [ms], means of 20 cycles")
    ax[1].legend(fontsize=7)
    fixed_layout(fig, wspace=0.3)
    save_figure(fig, path)
    print(f"wrote {path}")


class RowFailed(RuntimeError):
    """A row's ``simulate`` command failed (bad input, missing model files)."""


def _run(label, name, flags, a, out):
    cmd = [sys.executable, "pipeline.py", "simulate", "--cycles", str(a.cycles), "--out", os.path.join(out, label)]
    if name != "published":
        cmd += ["--model", a.model]
    cmd += [f.replace("{DIR2}", a.controller_model or "") for f in flags]
    t = time.perf_counter()
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if r.returncode not in (0, 1):
        raise RowFailed(f"row {name}: simulate exited {r.returncode}: {r.stderr.strip()[-400:]}")
    with open(os.path.join(out, label, "simulate.json")) as f:
        return label, json.load(f)["summary"], wall, cmd


def _runs(names, seeds):
    """(label, row, flags) of every run: each row once per seed, but a row that names its own seed runs once.

    With one seed the labels are the rows' names; with more, ``row@sN``.
    """
    runs = []
    for n in names:
        flags = ROWS[n][0]
        if "--seed" in flags:
            runs.append((n, n, flags))
            continue
        for sd in seeds:
            runs.append((n if len(seeds) == 1 else f"{n}@s{sd}", n, flags + ["--seed", str(sd)]))
    return runs


def _fmt_row(name, s, wall):
    def iv(m):
        d = s[m]["impact_velocity_m_per_s"]
        return f"{d['mean']:.3f}/{d['p95']:.3f}/{d['max']:.3f}"

    def ms(m, k):
        return f"{s[m][k]['max'] * 1e3:.2f}"

    peak = max(s[m]["peak_current_A"]["max"] for m in ("opener", "closer"))
    return (f"{name:15s} o {iv('opener')} c {iv('closer')} m/s  landed {s['opener']['landed_fraction']:.1%}/"
            f"{s['closer']['landed_fraction']:.1%}  cmd {ms('opener', 'transition_command_s')}/"
            f"{ms('closer', 'transition_command_s')} ms  98-98 {ms('opener', 'transition_98_s')}/"
            f"{ms('closer', 'transition_98_s')} ms  release {ms('opener', 'release_s')}/{ms('closer', 'release_s')} ms"
            f"  peak {peak:.1f} A  {wall:.1f} s")


def _release_bound(model_dir, summary, p_bar=5.0):
    from clapper_control.config import SimConfig
    from clapper_control.models import control_magnets
    from clapper_control.release import release_delay_bounds, seat_push_N
    from fit.io import load_model
    from lpm.gas import GasParams, gas_force_N
    from lpm.mechanics import TABLE_B2

    cfg, g = SimConfig(), GasParams()
    mags = control_magnets(load_model(model_dir))
    push = seat_push_N(TABLE_B2, True, gas_force_N(g, p_bar * 1e5))
    lo = release_delay_bounds(mags.plant["closer"], push, cfg.i_hold_A - cfg.hold_band_A, cfg.supply_V)
    hi = release_delay_bounds(mags.plant["closer"], push, cfg.i_hold_A + cfg.hold_band_A, cfg.supply_V)
    o = summary["opener"]
    print(f"\nopening at {p_bar:g} bar (plant: {model_dir}): the closer holds {cfg.i_hold_A:g} ± {cfg.hold_band_A:g} A,"
          f" flux {hi['flux_hold_Wb']:.4f} Wb; the push off the seat is {push:.0f} N, reached at "
          f"{lo['i_release_A']:.2f} A ({lo['flux_release_Wb']:.4f} Wb)")
    print(f"  release bound at {cfg.supply_V:g} V: {lo['t_min_s'] * 1e3:.2f}-{hi['t_max_s'] * 1e3:.2f} ms; simulated "
          f"release max {o['release_s']['max'] * 1e3:.2f} ms; command-to-impact max "
          f"{o['transition_command_s']['max'] * 1e3:.2f} ms, of which 98-98 {o['transition_98_s']['max'] * 1e3:.2f} ms")


def main():
    """Run the rows and print their figures, the targets and the release bound."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--controller-model")
    ap.add_argument("--cycles", type=int, default=200)
    ap.add_argument("--out")
    ap.add_argument("--rows", help="comma-separated subset of: " + ",".join(ROWS))
    ap.add_argument("--seeds", default="0", help="comma-separated sensor-noise and scenario seeds: each row (but "
                    "those that name their own) runs once per seed, and a target is met only on every seed")
    ap.add_argument("--tradeoff", action="store_true", help="the landing law's speed against its softness")
    a = ap.parse_args()
    if a.tradeoff:
        _tradeoff(a.model)
        if a.out:
            os.makedirs(a.out, exist_ok=True)
        _transition_bounds(a.model, a.out)
        return
    names = a.rows.split(",") if a.rows else list(ROWS)
    unknown = [n for n in names if n not in ROWS]
    if unknown:
        ap.error(f"--rows: unknown {', '.join(unknown)}")
    names = [n for n in names if a.controller_model or not ROWS[n][1]]
    try:
        seeds = [int(x) for x in a.seeds.split(",")]
    except ValueError:
        ap.error(f"--seeds: {a.seeds!r} is not a comma-separated list of integers")
    runs = _runs(names, seeds)
    out = a.out or tempfile.mkdtemp(prefix="bench_landing_")
    print(f"{len(runs)} runs of {a.cycles} cycles ({len(names)} rows, seeds {a.seeds}), two at a time, into {out}")
    res, row_of = {}, {label: n for label, n, _ in runs}
    try:
        with ThreadPoolExecutor(2) as ex:
            for label, s, wall, cmd in ex.map(lambda r: _run(*r, a, out), runs):
                res[label] = (s, wall)
                print(_fmt_row(label, s, wall), flush=True)
                print("    python " + " ".join(cmd[1:]))
    except RowFailed as e:
        print(f"bench_landing: {e}", file=sys.stderr)
        sys.exit(2)
    print("\ntargets:")
    for rows, what, ok in TARGETS:
        got = [lab for lab in res if row_of[lab] in rows and (row_of[lab] != "published" or rows == ["published"])]
        if got:
            met = [n for n in got if ok(res[n][0])]
            print(f"  {what:48s} {'met' if len(met) == len(got) else 'MISSED'} ({len(met)}/{len(got)} rows: "
                  f"{', '.join(n + ('' if n in met else ' (missed)') for n in got)})")
    if a.cycles == 200:
        walls = [w for n, (s, w) in res.items()]
        print(f"  {'200 cycles in <= 30 s':48s} slowest row {max(walls):.1f} s (two rows at a time)")
    evo5 = next((lab for lab in res if row_of[lab] == "evo5"), None)
    if evo5:
        _release_bound(a.model, res[evo5][0])


if __name__ == "__main__":
    main()
