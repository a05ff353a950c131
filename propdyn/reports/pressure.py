"""The pressure-fed propulsion figure (issue 16): tank pressure, thrust, Isp and the delta-v
of each burn against what a regulated system would give.

"Regulated" is the same spacecraft with its feed held at the initial feed pressure: each
pressure-dependent thruster fires at the thrust F0 and Isp I0 its performance gives at that
pressure, so a burn of throttle u and duration d expels u d F0 / (I0 g0) (a ramping burn
delivers exactly that much full-throttle time, schedule.py), at most the propellant its
tanks still hold, and gains I0 g0 ln(m_before / m_after) (Tsiolkovsky), the burns taken in
time order from the initial mass. Pure Python and matplotlib: no schema, no kernels.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from propdyn.engine import pressure_formulas as pf
from propdyn.engine.formulas import G0
from propdyn.reports.figures import Page, as_runs, members

MPA = 1e6


def _pressure_fed(scenario: dict) -> dict[str, dict]:
    """The scenario's thrusters whose performance depends on the feed pressure."""
    return {t["name"]: t for t in scenario.get("thruster", [])
            if t.get("performance", {}).get("model", "constant") != "constant"}


def performance_at(thruster: dict, p: float, T: float) -> tuple[float, float]:
    """(F [N], Isp [s]) at full throttle at feed pressure p [Pa], gas temperature T [K]."""
    perf = thruster["performance"]
    if perf["model"] == "table":
        F, _, I, _ = pf.table_performance(p, perf["pressure"], perf["thrust"], perf["isp"],
                                          len(perf["pressure"]), perf.get("extrapolate", False))
        return F, I
    pad = lambda c: list(c) + [0.0] * (pf.N_GMAT_COEFFICIENTS - len(c))  # noqa: E731
    T_ref = perf.get("reference_temperature_C", 20.0)
    F = pf.gmat_polynomial(pad(perf["thrust_coefficients"]), p * 1e-3, T - pf.CELSIUS_ZERO,
                           T_ref)[0]
    I = pf.gmat_polynomial(pad(perf["isp_coefficients"]), p * 1e-3, T - pf.CELSIUS_ZERO,
                           T_ref)[0]
    return F, I


def regulated_delta_v(run) -> list[tuple[int, float, float]]:
    """(burn index, flown delta-v, regulated delta-v, the regulated feed pressure) of each
    completed burn of a pressure-dependent thruster (module note)."""
    fed = _pressure_fed(run.scenario)
    burns = run.scenario.get("burn", [])
    summary = getattr(run.result, "summary", {}) or {}
    m = float(run["hub/mass"][0])
    left = {t["name"]: float(t["mass"]) for t in run.scenario.get("tank", [])}
    out = []
    for i in sorted(range(len(burns)), key=lambda i: burns[i]["start"]):
        b = burns[i]
        th = fed.get(b["thruster"])
        if th is None or f"burn_{i}_delta_v" not in summary:
            continue
        p0 = float(run[f"thruster/{b['thruster']}/feed_pressure"][0])
        tanks = [t for t in run.scenario.get("tank", []) if t["name"] in th["feed"]]
        T0 = np.mean([t.get("pressurisation", {}).get("temperature_K", 293.15) for t in tanks])
        F0, I0 = performance_at(th, p0, float(T0))
        wanted = b.get("throttle", 1.0) * b["duration"] * F0 / (I0 * G0)
        # each tank gives its share, a parallel feed goes on from the others (schema docs)
        shares = {n: a for n, a in th["feed"].items() if a > 0.0}
        expelled = 0.0
        for name, share in shares.items():
            drawn = min(share * wanted, left.get(name, 0.0))
            left[name] = left.get(name, 0.0) - drawn
            expelled += drawn
        dv = I0 * G0 * math.log(m / (m - expelled))
        m -= expelled
        out.append((i, float(summary[f"burn_{i}_delta_v"]), dv, p0))
    return out


def pressure_fed(runs) -> Figure | None:
    """Tank pressures, thrust and Isp of the pressure-fed thrusters, delta-v per burn."""
    runs = [run for run in as_runs(runs) if len(run.time) and _pressure_fed(run.scenario)
            and any((run[f"tank/{n}/pressure"] > 0.0).any()
                    for n in members(run.result, "tank", "pressure"))]
    if not runs:
        return None
    page = Page(runs, "Pressure-fed propulsion: feed pressure, thrust, Isp and delta-v per burn")
    pressure, thrust, isp, bars = page.subplots(
        4, 1, gridspec_kw={"height_ratios": [1.0, 1.0, 1.0, 1.25], "hspace": 0.55})
    for k, run in enumerate(runs):
        fed = list(_pressure_fed(run.scenario))
        for j, name in enumerate(members(run.result, "tank", "pressure")):
            p = run[f"tank/{name}/pressure"]
            if (p > 0.0).any():
                page.line(pressure, k, p / MPA, member=j, label=f"tank {name}")
            pb = run[f"tank/{name}/bottle_pressure"] if f"tank/{name}/bottle_pressure" in run \
                else None
            if pb is not None and (pb > 0.0).any():
                page.line(pressure, k, np.minimum(pb, 2 * np.max(p)) / MPA, member=j,
                          label=f"bottle {name} (clipped)", linestyle="--")
        for j, name in enumerate(fed):
            F = run[f"thruster/{name}/thrust"]
            page.line(thrust, k, F, member=j, label=name)
            I = np.where(F > 0.0, run[f"thruster/{name}/isp"], np.nan)  # while firing
            page.line(isp, k, I, member=j, label=name)
    pressure.set_ylabel("pressure [MPa]")
    thrust.set_ylabel("thrust [N]")
    isp.set_ylabel("Isp while firing [s]")
    page.finish_stack([pressure, thrust, isp])
    isp.set_xlim(pressure.get_xlim())  # (its curve is blank between the burns)
    _delta_v_bars(page, bars, runs)
    return page.figure


def _delta_v_bars(page: Page, axes, runs) -> None:
    width = 0.8 / (2 * len(runs))
    shown = False
    for k, run in enumerate(runs):
        rows = regulated_delta_v(run)
        if not rows:
            continue
        shown = True
        x = np.arange(len(rows))
        flown = np.array([r[1] for r in rows])
        regulated = np.array([r[2] for r in rows])
        prefix = f"{run.label}: " if page.overlay else ""
        base = x + (2 * k - len(runs)) * width + width / 2
        axes.bar(base, flown, width, color=f"C{2 * k}", label=f"{prefix}flown")
        axes.bar(base + width, regulated, width, color=f"C{2 * k + 1}", alpha=0.7,
                 label=f"{prefix}regulated at {rows[0][3] / MPA:.3g} MPa")
        for xi, f, r in zip(base, flown, regulated):
            text = f"{100 * (f / r - 1):+.0f} %" if r > 0.0 else "regulated:\ntank empty"
            axes.annotate(text, (xi + width / 2, max(f, r)), xytext=(0, 2),
                          textcoords="offset points", ha="center", va="bottom", fontsize=7.5)
        total = (f"{prefix}in all: flown {flown.sum():.4g} m/s,\nregulated "
                 f"{regulated.sum():.4g} m/s")
        axes.plot([], [], " ", label=total)
        axes.set_xticks(x, [f"burn {r[0]}" for r in rows], fontsize=8)
    if shown:
        axes.set_ylabel("delta-v [m/s]")
        axes.set_ylim(0.0, axes.get_ylim()[1] * 1.15)
        axes.set_title("delta-v of each burn; label: flown against regulated (the same "
                       "tank, feed held at the initial pressure)", fontsize=9, loc="left")
        axes.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    else:
        axes.set_axis_off()
