"""The Sec. 5.4.6 study: each landing law alone from the nominal engagement state.

At 500 V and 42 V, under the thesis' perturbations (initial velocity ±0.5 m/s, stiffness ±10 %,
damping ×6 and ÷6).
"""

from __future__ import annotations

import dataclasses

from fit.model import IdentifiedModel
from lpm.gas import GasParams
from lpm.magnets import MagnetModel, SaturableMagnet
from lpm.mechanics import TABLE_B2, MechParams
from lpm.published import HALF_STROKE_M, LANDING_GAP_M, SUPPLY_V

from .config import CONTROLLERS, SimConfig
from .flatness import Reference
from .hbridge import clip_to_supply, current_limit, diode_block
from .landing import landing_law, nominal_references
from .models import control_magnets
from .plant import MagnetChannel, Plant

__all__ = ["land_from", "thesis_comparison", "THESIS_5_4_6"]


def land_from(plant_mag: MagnetModel, ctrl_mag: MagnetModel, magnet: str, y0: float, v0: float, i0: float,
              cfg: SimConfig | None = None, mech: MechParams = TABLE_B2, plant_mech: MechParams | None = None,
              nominal: Reference | None = None, t_end_s: float = 6e-3):
    """Landing law alone from a full-state engagement (Sec. 5.4.6 study).

    Returns (impact velocity [m/s] or None if the armature never seats, peak current [A], closest gap [m]).
    """
    cfg = cfg or SimConfig()
    sign = 1 if magnet == "opener" else -1
    F_pre = sign * mech.F_v_N
    land = MagnetChannel(plant_mag, sign)
    other = MagnetChannel(SaturableMagnet(ctrl_mag.p, ctrl_mag.R), -sign)
    o, c = (land, other) if sign > 0 else (other, land)
    plant = Plant(plant_mech or mech, o, c, GasParams())
    plant.x, plant.v = sign * y0, sign * v0
    land.lam = plant_mag.flux(HALF_STROKE_M - y0, i0)
    law = landing_law(cfg.controller, ctrl_mag, mech, F_pre, cfg.law, nominal, cfg.magnet(magnet).t_land_s)
    law.start(y0, v0, land.lam, 0.0)
    dt, h = cfg.dt_control_s, cfg.dt_control_s / cfg.substeps
    t, peak, V, y_max = 0.0, 0.0, cfg.supply_V, y0
    while t < t_end_s:
        i = land.current(plant.x)
        peak = max(peak, i)
        u = law.voltage(t, sign * plant.x, sign * plant.v, land.lam, i, 0.0)
        land.u = current_limit(diode_block(clip_to_supply(u, V), land.lam), i, cfg.i_limit_A, V)
        for _ in range(cfg.substeps):
            r = plant.step(h, o.u, c.u)
            y_max = max(y_max, sign * plant.x)
            if r is not None and plant.last_contact == sign:
                return r, peak, 0.0
        t += dt
    return None, peak, HALF_STROKE_M - y_max


#: Sec. 5.4.6: what the thesis says of each law (landing laws alone, full state, no gas, the opener)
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


def thesis_comparison(model: IdentifiedModel | None = None, magnet: str = "opener") -> dict:
    """Tabulate the Sec. 5.4.6 study: each landing law at 500 V and 42 V under the thesis' perturbations."""
    mags = control_magnets(model)
    plant, ctrl, desc = mags.plant, mags.ctrl, mags.description
    mech = TABLE_B2
    base = SimConfig(integral=False)  # the thesis' laws, as Sec. 5.4.6 studies them (no integral action)
    v0, i0 = base.magnet(magnet).v_engage_m_per_s, base.magnet(magnet).i_engage_A
    cases = [("nominal", 0.0, mech), ("v0 -0.5 m/s", -0.5, mech), ("v0 +0.5 m/s", 0.5, mech),
             ("stiffness -10 %", 0.0, dataclasses.replace(mech, k_N_per_m=0.9 * mech.k_N_per_m)),
             ("stiffness +10 %", 0.0, dataclasses.replace(mech, k_N_per_m=1.1 * mech.k_N_per_m)),
             ("damping x6 (+500 %)", 0.0, dataclasses.replace(mech, b_N_s_per_m=6 * mech.b_N_s_per_m)),
             ("damping /6", 0.0, dataclasses.replace(mech, b_N_s_per_m=mech.b_N_s_per_m / 6))]
    rows = []
    for supply in (500.0, SUPPLY_V):
        cfg0 = dataclasses.replace(base, supply_V=supply)
        nom = nominal_references(ctrl, mech, cfg0.reference)[magnet][0]
        for label, dv, pm in cases:
            if supply == 500.0 and label != "nominal":
                continue
            for c in CONTROLLERS:
                cfg = dataclasses.replace(cfg0, controller=c)
                imp, peak, bias = land_from(plant[magnet], ctrl[magnet], magnet, HALF_STROKE_M - LANDING_GAP_M,
                                            v0 + dv, i0, cfg, mech, pm, nom)
                key = (f"{supply:g} V", label)
                rows.append({"supply_V": supply, "case": label, "controller": c,
                             "impact_velocity_m_per_s": imp, "landed": imp is not None,
                             "stall_gap_mm": None if imp is not None else bias * 1e3,
                             "peak_current_A": peak, "thesis": THESIS_5_4_6.get(key, {}).get(c, "")})
    lines = [f"Sec. 5.4.6 study: {magnet}, landing law alone from 1.5 mm gap, v0 = {v0} m/s, i0 = {i0} A, "
             f"full state, no gas; plant: {desc}.", "",
             "| supply | case | controller | impact velocity [m/s] | peak i [A] | thesis |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        iv = (f"{r['impact_velocity_m_per_s']:.3f}" if r["landed"]
              else f"no landing (stops {r['stall_gap_mm']:.2f} mm short)")
        lines.append(f"| {r['supply_V']:g} V | {r['case']} | {r['controller']} | {iv} | {r['peak_current_A']:.1f} | "
                     f"{r['thesis']} |")
    return {"magnet": magnet, "model": desc, "rows": rows, "markdown": "\n".join(lines) + "\n"}
