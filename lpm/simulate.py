"""The controller-simulation stage (``pipeline.py simulate``): model loading, cycles, figures, the
Sec. 5.4.6 comparison.  The physics lives in :mod:`lpm.cycle` and :mod:`lpm.flatness`."""

from __future__ import annotations

import dataclasses
import json
import math
import os

import numpy as np

from .cycle import CONTROLLERS, S2, X_LC_GAP, SimConfig, land_from, nominal_references, pressure_sequence, \
    simulate_cycles, summarise
from .flatness import TABLE_B2_MECH
from .gas import GasParams
from .magnets import SaturableMagnet, TableMagnet, _cell
from .saturable import TABLE_B1, SaturableParams

__all__ = ["ModelError", "load_model", "run_simulation", "thesis_comparison", "MODEL_FILES"]

R_TABLE_B1 = {"opener": 0.51, "closer": 0.46}
MODEL_FILES = ("lookup_opener.nc", "lookup_closer.nc", "lpm_opener.json", "lpm_closer.json")


class ModelError(ValueError):
    """A model directory that cannot be used (reported as one line, exit 2)."""


class _NcLookup:
    """The regular tables of ``lookup_<magnet>.nc`` (as written by ``fit.lookup.write_lookup``)."""

    def __init__(self, path):
        import xarray as xr

        with xr.open_dataset(path, engine="h5netcdf") as ds:
            if "position_lam_lo" not in ds:
                raise ValueError(f"{os.path.basename(path)} has the old position table; rerun pipeline.py fit")
            self._t = {}
            for name in ("flux_linkage", "force_valve", "current", "position_gap"):
                da = ds[name]
                d0, d1 = da.dims
                # dims are '<table>_<axis>' in the file; the axis names are those of LookupTables.tables()
                self._t[name] = (d0[len(name) + 1:], ds[d0].values.copy(), d1[len(name) + 1:], ds[d1].values.copy(),
                                 da.values.copy(), da.attrs.get("units", ""))
            if ds.attrs.get("gap_spacing") != "log":
                raise ValueError(f"{os.path.basename(path)} has the old uniform gap axis; rerun pipeline.py fit")
            self.lam_lo = ds["position_lam_lo"].values.copy()
            self.lam_hi = ds["position_lam_hi"].values.copy()

    def tables(self):
        return self._t


def _position_fn(lookup: _NcLookup):
    """The controller's flux-based position sensor: the exported position table (as ``fluxdat.h``)."""
    _, ax0, _, ax1, v, _ = lookup.tables()["position_gap"]
    c0, dc, n = float(ax0[0]), float(ax0[1] - ax0[0]), len(ax0)
    r0, dr, nr = float(ax1[0]), float(ax1[1] - ax1[0]), len(ax1)
    rows = [list(map(float, row)) for row in v]
    lo, hi = list(map(float, lookup.lam_lo)), list(map(float, lookup.lam_hi))

    def position(i, lam):
        u = min(max((i - c0) / dc, 0.0), n - 1.0)
        k = min(int(u), n - 2)
        f = u - k
        a = (1 - f) * lo[k] + f * lo[k + 1]
        b = (1 - f) * hi[k] + f * hi[k + 1]
        w = min(max(((lam - a) / (b - a) - r0) / dr, 0.0), nr - 1.0)
        j = min(int(w), nr - 2)
        g = w - j
        r1, r2 = rows[k], rows[k + 1]
        return ((1 - f) * (1 - g) * r1[j] + f * (1 - g) * r2[j] + (1 - f) * g * r1[j + 1] + f * g * r2[j + 1])

    position.range = (c0, float(ax0[-1]), float(np.nanmax(v)))  # current range, largest gap
    return position


class _LogGapMagnet:
    """Hybrid-plant magnet from the FEA table: lambda(g, i), F(g, i) and i(g, lambda) sampled from the
    monotone interpolant on a **logarithmic gap grid** (fine where the field changes fastest), bilinear.
    The exported regular tables (uniform gap steps of 40 um) err by up to ~15 % in the current below
    0.1 mm; this grid keeps the plant's own round trip i -> lambda -> i within ~0.1 %."""

    def __init__(self, ds, R, L_ew, n_gap=321, n_cur=401, n_lam=1601, i_max=40.0):
        from fit.lookup import TableInterpolant, _invert_rows
        from fit.stage import _table_arrays

        geom, gap, cur, X, I, lam, F, sense = _table_arrays(ds)
        ok_g = np.all(np.isfinite(lam), axis=1)
        ok_c = np.all(np.isfinite(lam), axis=0)
        gap, cur = gap[ok_g], cur[ok_c]
        L = TableInterpolant(gap, cur, lam[np.ix_(ok_g, ok_c)])
        Fi = TableInterpolant(gap, cur, F[np.ix_(ok_g, ok_c)])
        self.R, self.L_ew = R, L_ew
        self.lever = 1.0
        self.g0 = float(gap.min())
        self.lg0 = math.log(self.g0)
        lg = np.linspace(self.lg0, math.log(min(float(gap.max()), 8e-3)), n_gap)
        self.dlg = float(lg[1] - lg[0])
        self.n_gap = n_gap
        g = np.clip(np.exp(lg), float(gap.min()), float(gap.max()))
        self.di = i_max / (n_cur - 1)
        ci = np.linspace(0.0, i_max, n_cur)
        lam_t = L.grid(g, ci)
        self.lam_t = [list(map(float, r)) for r in lam_t]
        W = np.concatenate([np.zeros((n_gap, 1)), np.cumsum(0.5 * (lam_t[:, 1:] + lam_t[:, :-1]) * self.di, axis=1)],
                           axis=1)
        self.W_t = [list(map(float, r)) for r in W]  # coenergy int_0^i lambda di
        self.F_t = [list(map(float, r)) for r in np.maximum(Fi.grid(g, ci), 0.0)]
        # what the flux-sensing coil links, scaled to the excitation turns (no end-winding leakage)
        Si = TableInterpolant(gap, cur, sense[np.ix_(ok_g, ok_c)])
        self.S_t = [list(map(float, r)) for r in Si.grid(g, ci)]
        lam_max = float(np.nanmax(lam_t))
        self.dl = lam_max / (n_lam - 1)
        self.cur_t = [list(map(float, r)) for r in _invert_rows(ci, lam_t, np.linspace(0, lam_max, n_lam),
                                                                    clamp=False)]
        self.n_cur, self.n_lam = n_cur, n_lam

    def _u(self, gap):
        u = ((math.log(gap) if gap > self.g0 else self.lg0) - self.lg0) / self.dlg
        return u if u < self.n_gap - 1.0 else self.n_gap - 1.0

    _bl = staticmethod(_cell)

    def current(self, gap, lam):
        if lam <= 0.0:
            return 0.0
        return max(self._bl(self.cur_t, self._u(gap), lam / self.dl, self.n_gap, self.n_lam), 0.0)

    def force(self, gap, i):
        if i <= 0.0:
            return 0.0
        return self.lever * self._bl(self.F_t, self._u(gap), i / self.di, self.n_gap, self.n_cur)

    def flux(self, gap, i):
        return self._bl(self.lam_t, self._u(gap), i / self.di, self.n_gap, self.n_cur)

    def force_lam(self, gap, lam):
        return self.force(gap, self.current(gap, lam))

    def coenergy(self, gap, i):
        return self._bl(self.W_t, self._u(gap), i / self.di, self.n_gap, self.n_cur)

    def sense(self, gap, i):
        """Sensing-coil flux linkage times N_ec/N_fc [Wb] (what the flux-based position table inverts)."""
        return self._bl(self.S_t, self._u(gap), i / self.di, self.n_gap, self.n_cur)


LEVERS_M = {"opener": (19.4e-3, 38.0e-3), "closer": (20.8e-3, 38.0e-3)}  # (l_m, l_v), SPEC §3


def _apply_lever(mags, convention):
    """The thesis' convention multiplies every magnet force the mechanics sees by l_m/l_v ((4.19)-(4.20));
    SPEC §3/§12: energy-inconsistent by that factor, offered only to reproduce the thesis."""
    if convention not in ("energy", "thesis"):
        raise ModelError(f"lever convention {convention!r}: choose 'energy' or 'thesis'")
    for objs in mags:
        for m, obj in objs.items():
            target = getattr(obj, "force_model", obj)
            for o in {id(obj): obj, id(target): target}.values():
                if hasattr(o, "lever"):
                    l_m, l_v = LEVERS_M[m]
                    o.lever = l_m / l_v if convention == "thesis" else 1.0


def load_model(model_dir: str | None, fit: str | None = None, lever_convention: str = "energy"):
    """See :func:`_load_model`; ``lever_convention`` 'energy' (default) or 'thesis' (SPEC §6 option)."""
    plant, ctrl, pos, f1, desc = _load_model(model_dir, fit)
    _apply_lever((plant, ctrl, pos), lever_convention)
    if lever_convention == "thesis":
        desc += "; thesis lever convention (magnet forces x l_m/l_v)"
    return plant, ctrl, pos, f1, desc


def _load_model(model_dir: str | None, fit: str | None = None):
    """(plant magnets, controller magnets, position functions, f1, description).

    No directory: plant and controller are the published saturable LPM (Table B.1), position
    from its closed-form inverse.  A directory from ``pipeline.py fit``: the plant is the FEA
    lookup tables (hybrid LPM-FEA plant), the controller the identified LPM, the position the
    position table, the observer's gas shape the refitted f1 — model-plant mismatch as in the thesis.
    """
    if model_dir is None:
        mags = {m: SaturableMagnet(TABLE_B1[m], R_TABLE_B1[m]) for m in ("opener", "closer")}
        return mags, mags, {}, None, "published Table B.1 LPM as plant and controller model"
    if not os.path.isdir(model_dir):
        raise ModelError(f"--model {model_dir}: not a directory")
    missing = [f for f in MODEL_FILES if not os.path.exists(os.path.join(model_dir, f))]
    if missing:
        raise ModelError(f"--model {model_dir}: missing {', '.join(missing)} (run pipeline.py fit first)")
    plant, ctrl, pos = {}, {}, {}
    for m in ("opener", "closer"):
        R, L_ew, ds = R_TABLE_B1[m], 0.0, None
        fea = os.path.join(model_dir, f"fea_{m}.nc")
        try:
            if os.path.exists(fea):
                import xarray as xr

                ds = xr.open_dataset(fea, engine="h5netcdf").load()
                geom = json.loads(ds.attrs["geometry_json"])
                R, L_ew = float(geom["resistance_ohm"]), float(geom["end_winding_inductance_H"])
            lk = _NcLookup(os.path.join(model_dir, f"lookup_{m}.nc"))
            with open(os.path.join(model_dir, f"lpm_{m}.json")) as fh:
                d = json.load(fh)
            params = SaturableParams(**d["fits"][fit or d["recommended"]]["parameters"])
        except (OSError, KeyError, ValueError, TypeError) as exc:
            raise ModelError(f"--model {model_dir}: cannot read the {m} model ({exc})") from None
        if ds is not None:  # the hybrid plant from the FEA table itself
            tm = _LogGapMagnet(ds, R, L_ew)
        else:  # only the exported lookup tables: coarser at small gaps
            tm = TableMagnet(lk, R)
            tm.L_ew = L_ew
        plant[m] = tm
        ctrl[m] = SaturableMagnet(params, R)
        pos[m] = _position_fn(lk)
        pos[m].force_model = TableMagnet(lk, R)  # the observer's force: the identified lookup table
    f1 = None
    gp = os.path.join(model_dir, "gas_f1.json")
    if os.path.exists(gp):
        with open(gp) as fh:
            g = json.load(fh)
        f1 = (float(g["c1"]), float(g["c2_per_m"]), float(g["c3_per_m2"]))
    return plant, ctrl, pos, f1, f"FEA tables of {model_dir} as plant, identified LPM as controller model"


def eddy_resistance(model_dir):
    """The eddy-current LPM of the run's transient stage (``transient_summary.json``): per magnet the
    R_e identified from the FEA eddy loss at its smallest gap, or None."""
    p = os.path.join(model_dir, "transient_summary.json")
    if not os.path.exists(p):
        return None
    with open(p) as fh:
        d = json.load(fh)
    out = {}
    for c in sorted(d.get("cases", []), key=lambda c: c["gap_mm"], reverse=True):
        if c.get("R_e_from_loss_ohm"):
            out[d.get("magnet", "opener")] = float(c["R_e_from_loss_ohm"])
    return out or None


def _rename(rec):
    return {"cycle": rec["cycle"], "evo_bar": rec["evo_bar"], "opener": rec["open"], "closer": rec["close"]}


def run_simulation(cfg: SimConfig, n_cycles: int, evo_spec: str, *, model_dir=None, rpm=0.0,
                   stiffness_scale=1.0, damping_scale=1.0, out_dir=None, progress=False, plots=True,
                   initialise=False, lever_convention="energy", eddy_R_ohm=None) -> dict:
    """Run the cycles and return the JSON document; write the figures into ``out_dir``."""
    pressures = pressure_sequence(evo_spec, n_cycles, cfg.seed)
    plant, ctrl, pos, f1, desc = load_model(model_dir, lever_convention=lever_convention)
    if eddy_R_ohm is None and model_dir is not None:
        eddy_R_ohm = eddy_resistance(model_dir)
    eddy = {m: eddy_R_ohm for m in ("opener", "closer")} if isinstance(eddy_R_ohm, (int, float)) else eddy_R_ohm
    if f1 is not None:
        cfg = dataclasses.replace(cfg, f1=f1)
    mech = TABLE_B2_MECH
    plant_mech = dataclasses.replace(mech, k_N_per_m=mech.k_N_per_m * stiffness_scale,
                                     b_N_s_per_m=mech.b_N_s_per_m * damping_scale)
    gas = GasParams(rpm=rpm)
    nominal = nominal_references(ctrl, mech, cfg)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_cycles, unit="cycle", desc="simulate")
    try:
        cycles, tr = simulate_cycles(plant, ctrl, pressures, cfg, mech, plant_mech, gas, pos,
                                     {k: v[0] for k, v in nominal.items()}, trace=plots and out_dir is not None,
                                     progress=(lambda n: bar.update(1)) if bar else None, initialise=initialise,
                                     eddy_R_ohm=eddy)
    finally:
        if bar:
            bar.close()
    summary = summarise(cycles)
    config = {"model": desc, "model_dir": model_dir, "cycles": n_cycles, "evo_bar": evo_spec, "rpm": rpm,
              "initialisation": cycles[0].get("initialisation") if cycles else None,
              "eddy_current_lpm_R_ohm": eddy,
              "stiffness_scale": stiffness_scale, "damping_scale": damping_scale, "plant_mechanics":
              dataclasses.asdict(plant_mech), "controller_mechanics": dataclasses.asdict(mech),
              "controller_model": {m: dataclasses.asdict(ctrl[m].p) for m in ctrl},
              "sim": {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(cfg).items()},
              "nominal_references": {m: {k: v for k, v in nominal[m][1].items() if k != "end_residuals"}
                                     for m in nominal},
              "pwm": "H-bridge averaged over the 50 kHz PWM period",
              "force_convention": "energy-consistent (SPEC 3)" if lever_convention == "energy" else
              "thesis (4.19)-(4.20): magnet forces x l_m/l_v (energy-inconsistent, for comparison only)"}
    doc = {"config": config, "cycles": [_rename(c) for c in cycles], "summary": summary}
    if out_dir is not None and plots:
        doc["files"] = _plots(tr, cycles, out_dir, cfg)
    return doc


def _plots(tr, cycles, out, cfg):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = {}
    t = np.asarray(tr["t"])
    # traces of the first cycle with the modes marked (Fig. 5.3)
    n_show = min(2, len(cycles))
    t_end = t[-1] if len(cycles) <= n_show else None
    if t_end is None:
        # the end of cycle n_show: count hold phases
        modes = tr["mode"]
        holds, k_end = 0, len(modes) - 1
        for k in range(1, len(modes)):
            if modes[k] == "hold" and modes[k - 1] != "hold":
                holds += 1
                if holds > 2 * n_show:
                    k_end = k
                    break
        t_end = t[k_end]
    sel = t <= t_end
    ts = t[sel] * 1e3
    fig, ax = plt.subplots(4, 1, figsize=(9, 9), sharex=True, dpi=110)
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
    ax[3].plot(ts, (np.asarray(tr["P"])[sel] - 101325.0) / 1e5)
    ax[3].set_ylabel("cylinder gauge P [bar]")
    ax[3].set_xlabel("t [ms]")
    colours = {"hold": "#dddddd", "feedforward": "#cfe8ff", "landing": "#ffe0c0", "init": "#e4f5dc"}
    modes = np.asarray(tr["mode"])[sel]
    start = 0
    for k in range(1, len(modes) + 1):
        if k == len(modes) or modes[k] != modes[start]:
            c = colours.get(modes[start])
            if c:
                for a in ax:
                    a.axvspan(ts[start], ts[k - 1], color=c, lw=0)
            start = k
    ax[0].set_title("control modes: green initialisation, grey hold, blue release + feedforward, orange landing (Fig. 5.3)",
                    fontsize=9)
    fig.tight_layout()
    files["traces"] = os.path.join(out, "simulate_traces.png")
    fig.savefig(files["traces"])
    plt.close(fig)
    # phase plane (Fig. 7.23)
    fig, ax = plt.subplots(figsize=(6, 4.5), dpi=110)
    x = np.asarray(tr["x"]) * 1e3
    v = np.asarray(tr["v"])
    m = np.asarray(tr["mode"]) != "hold"
    ax.plot(np.where(m, x, np.nan), np.where(m, v, np.nan), lw=0.3, alpha=0.6)
    ax.axvline(S2 * 1e3 - X_LC_GAP * 1e3, ls=":", c="k", lw=0.8)
    ax.axvline(-S2 * 1e3 + X_LC_GAP * 1e3, ls=":", c="k", lw=0.8)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("v [m/s]")
    ax.set_title(f"phase plane, {len(cycles)} cycles (dotted: landing engagement)", fontsize=9)
    fig.tight_layout()
    files["phase_plane"] = os.path.join(out, "simulate_phase_plane.png")
    fig.savefig(files["phase_plane"])
    plt.close(fig)
    # impact-velocity histograms (Fig. 7.26-7.28)
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6), dpi=110, sharey=True)
    for a, d, name in zip(ax, ("open", "close"), ("opener", "closer")):
        vals = [c[d]["impact_velocity_m_per_s"] for c in cycles if c[d]["impact_velocity_m_per_s"] is not None]
        a.hist(vals, bins=np.linspace(0, max(0.2, max(vals, default=0.2)), 41))
        a.axvline(0.1, c="r", ls="--", lw=0.8)
        a.set_xlabel(f"{name} impact velocity [m/s]")
        a.set_title(f"{name}: mean {np.mean(vals):.3f}, max {np.max(vals):.3f} m/s" if vals else name, fontsize=9)
    ax[0].set_ylabel("cycles")
    fig.tight_layout()
    files["histograms"] = os.path.join(out, "simulate_impact_histograms.png")
    fig.savefig(files["histograms"])
    plt.close(fig)
    return files


# Sec. 5.4.6: landing laws alone, full state, no gas, opener from the nominal engagement state
THESIS_5_4_6 = {
    ("500 V", "nominal"): {"flatness": "0.05 m/s"},
    ("42 V", "nominal"): {"flatness": "best of the four", "pi": "0.33 m/s", "lti-linear": "fails to land"},
    ("42 V", "v0 -0.5 m/s"): {"flatness": "only flatness lands in all cases"},
    ("42 V", "v0 +0.5 m/s"): {"flatness": "only flatness lands in all cases"},
    ("42 V", "stiffness -10 %"): {"flatness": "0.17 m/s", "pi": "0.35 m/s"},
    ("42 V", "stiffness +10 %"): {"flatness": "0.05 mm bias", "pi": "fails"},
    ("42 V", "damping x6 (+500 %)"): {"flatness": "changes little", "pi": "changes little"},
    ("42 V", "damping /6"): {"flatness": "changes little", "pi": "changes little"},
}


def thesis_comparison(model_dir=None, magnet="opener") -> dict:
    """The Sec. 5.4.6 study as a table: each landing law at 500 V and 42 V under the thesis' perturbations."""
    plant, ctrl, _, _, desc = load_model(model_dir)
    mech = TABLE_B2_MECH
    base = SimConfig()
    k = 0 if magnet == "opener" else 1
    v0, i0 = base.v_engage_m_per_s[k], base.i_engage_A[k]
    cases = [("nominal", 0.0, mech), ("v0 -0.5 m/s", -0.5, mech), ("v0 +0.5 m/s", 0.5, mech),
             ("stiffness -10 %", 0.0, dataclasses.replace(mech, k_N_per_m=0.9 * mech.k_N_per_m)),
             ("stiffness +10 %", 0.0, dataclasses.replace(mech, k_N_per_m=1.1 * mech.k_N_per_m)),
             ("damping x6 (+500 %)", 0.0, dataclasses.replace(mech, b_N_s_per_m=6 * mech.b_N_s_per_m)),
             ("damping /6", 0.0, dataclasses.replace(mech, b_N_s_per_m=mech.b_N_s_per_m / 6))]
    rows = []
    for supply in (500.0, 42.0):
        cfg0 = dataclasses.replace(base, supply_V=supply)
        nom = nominal_references(ctrl, mech, cfg0)[magnet][0]
        for label, dv, pm in cases:
            if supply == 500.0 and label != "nominal":
                continue
            for c in CONTROLLERS:
                cfg = dataclasses.replace(cfg0, controller=c)
                imp, peak, bias = land_from(plant[magnet], ctrl[magnet], magnet, S2 - X_LC_GAP, v0 + dv, i0, cfg,
                                            mech, pm, nom)
                key = (f"{supply:g} V", label)
                rows.append({"supply_V": supply, "case": label, "controller": c,
                             "impact_velocity_m_per_s": imp, "landed": imp is not None,
                             "stall_gap_mm": None if imp is not None else bias * 1e3,
                             "peak_current_A": peak, "thesis": THESIS_5_4_6.get(key, {}).get(c, "")})
    lines = [f"Sec. 5.4.6 study: {magnet}, landing law alone from 1.5 mm gap, v0 = {v0} m/s, i0 = {i0} A, "
             f"full state, no gas; plant: {desc}.", "",
             "| supply | case | controller | impact velocity [m/s] | peak i [A] | thesis |", "|---|---|---|---|---|---|"]
    for r in rows:
        iv = (f"{r['impact_velocity_m_per_s']:.3f}" if r["landed"]
              else f"no landing (stops {r['stall_gap_mm']:.2f} mm short)")
        lines.append(f"| {r['supply_V']:g} V | {r['case']} | {r['controller']} | {iv} | {r['peak_current_A']:.1f} | "
                     f"{r['thesis']} |")
    return {"magnet": magnet, "model": desc, "rows": rows, "markdown": "\n".join(lines) + "\n"}
