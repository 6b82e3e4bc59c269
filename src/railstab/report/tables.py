"""Output: engineer's tables (the paper's Tables 2 and 3), JSON and CSV."""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np

from ..analysis.modal import ModalAnalysis, Mode
from ..linear.formulation import Formulation
from ..linear.stability import is_neutral
from ..model import Model

__all__ = [
    "format_eigenvalue",
    "bifurcation_table",
    "modes_table",
    "shapes_table",
    "modes_csv",
    "to_json",
    "check_report",
    "check_table",
    "models_table",
    "conicity_table",
    "contact_table",
]


def _model_title(m) -> str:
    """``name, variant V`` of a model."""
    return m.name + (f", variant {m.variant}" if m.variant else "")


#: The units of the numbers of the JSON documents, added to every command's document as ``units``
#: (the keys keep their names; every number is SI but for those named ``*_kmh``).
JSON_UNITS = {"speed": "m/s", "range": "m/s", "critical_speed": "m/s", "linear_critical_speed": "m/s",
              "nonlinear_critical_speed": "m/s", "speed_kmh": "km/h", "critical_speed_kmh": "km/h",
              "frequency_hz": "Hz", "eigenvalue": "1/s ([Re p, Im p])", "margin": "1/s",
              "damping_ratio": "1 (zeta = -Re p/|p|; 0.05 is 5 %)", "threshold": "1 (a damping ratio)",
              "derivative": "1/s per m/s", "amplitude": "m", "period": "s", "duration": "s", "t": "s",
              "stiffness": "N/m (rotations N*m/rad)", "damping": "N*s/m (rotations N*m*s/rad)"}

#: The speed unit of the tables (``railstab … --units``): None prints m/s and km/h side by side.
SPEED_UNIT: str | None = None


def set_speed_unit(unit: str | None) -> None:
    """The speed unit of the tables: "m/s", "km/h" or None (both)."""
    global SPEED_UNIT
    if unit not in (None, "m/s", "km/h"):
        raise ValueError(f"speed unit: expected m/s or km/h, got {unit!r}")
    SPEED_UNIT = unit


def speed_text(v: float, digits: int = 4) -> str:
    """A speed in the tables' unit (:data:`SPEED_UNIT`): "63.13 m/s (227.3 km/h)", "227.3 km/h" or "63.13 m/s"."""
    if SPEED_UNIT == "km/h":
        return f"{v * 3.6:.{digits}g} km/h"
    if SPEED_UNIT == "m/s":
        return f"{v:.{digits}g} m/s"
    return f"{v:.{digits}g} m/s ({v * 3.6:.{digits}g} km/h)"


def range_text(lo: float, hi: float, digits: int = 4) -> str:
    """A speed range in the tables' unit."""
    if SPEED_UNIT == "km/h":
        return f"{lo * 3.6:.{digits}g}-{hi * 3.6:.{digits}g} km/h"
    if SPEED_UNIT == "m/s":
        return f"{lo:.{digits}g}-{hi:.{digits}g} m/s"
    return f"{lo:.{digits}g}-{hi:.{digits}g} m/s ({lo * 3.6:.{digits}g}-{hi * 3.6:.{digits}g} km/h)"


def to_json(doc) -> str:
    """JSON text with NaN and infinity written as null; a command's document (a dict with a
    ``model``) gains ``units`` (:data:`JSON_UNITS`)."""
    if isinstance(doc, dict) and "model" in doc and "units" not in doc:
        doc = {**doc, "units": JSON_UNITS}
    def clean(x):
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        if isinstance(x, np.generic):
            return clean(x.item())
        return x
    return json.dumps(clean(doc), indent=2)


def _g(x: float, digits: int = 4) -> str:
    if x == 0:
        return "0"
    return f"{x:.{digits}g}"


def format_eigenvalue(p: complex, pair: bool = False, digits: int = 4) -> str:
    """``-2.33 ± 17.3i`` for a pair, ``1.24 + 11.9i`` for one member, ``-990`` for a real one.

    A real part within the neutral band (:func:`railstab.linear.stability.is_neutral`) is printed as 0,
    as the paper prints its undamped pairs (``±857i``)."""
    if p.imag != 0 and is_neutral(p):
        p = complex(0.0, p.imag)
        return f"±{_g(abs(p.imag), digits)}i" if pair else f"{'-' if p.imag < 0 else ''}{_g(abs(p.imag), digits)}i"
    if p.imag == 0:
        return _g(p.real, digits)
    if pair:
        return f"{_g(p.real, digits)} ± {_g(abs(p.imag), digits)}i"
    return f"{_g(p.real, digits)} {'-' if p.imag < 0 else '+'} {_g(abs(p.imag), digits)}i"


#: The columns of :func:`table2_rows`.
TABLE2_COLUMNS = ("j", "p_j (1/s)", "f_d (Hz)", "f_n (Hz)", "ζ", "ζ (%)", "root", "kind", "label")


def table2_rows(result: ModalAnalysis, show_all: bool = False) -> list[tuple]:
    """Rows of Table 2 (:data:`TABLE2_COLUMNS`, texts), each with its first mode (None for a
    summarised cluster): [(cells, mode)].  Complex pairs on one row; the zero and spurious
    eigenvalues summarised unless show_all; damped and undamped frequency (— for a real root),
    damping as a ratio and in %."""
    return _rows(result, show_all)


def _rows(result: ModalAnalysis, show_all: bool):
    modes = result.modes
    rows = []
    i = 0
    while i < len(modes):
        m = modes[i]
        if m.kind != "physical" and not show_all:
            same = [x for x in modes[i:] if x.kind == m.kind]
            j0, j1 = same[0].index, same[-1].index
            big = max(abs(x.eigenvalue) for x in same)
            rows.append(((f"{j0}..{j1}" if j1 > j0 else f"{j0}", f"0 (|p| < {big:.0e})" if big else "0",
                          "", "", "", "", "", f"{m.kind} ({len(same)})", m.label), None))
            i += len(same)
            continue
        nxt = modes[i + 1] if i + 1 < len(modes) else None
        pair = (m.kind == "physical" and m.eigenvalue.imag > 0 and nxt is not None and nxt.kind == m.kind
                and abs(nxt.eigenvalue - m.eigenvalue.conjugate()) <= 1e-9 * max(abs(m.eigenvalue), 1.0))
        phys = m.kind == "physical"
        if m.eigenvalue.imag:
            damped, root = f"{m.frequency_hz:.4g}", "oscillatory"
        else:
            damped, root = "—", "real"
        undamped = f"{abs(m.eigenvalue) / (2 * math.pi):.4g}" if phys and m.eigenvalue.imag else "—" if phys else ""
        rows.append(((f"{m.index}, {nxt.index}" if pair else f"{m.index}",
                      format_eigenvalue(m.eigenvalue, pair=pair), damped if phys else "", undamped,
                      _damping(m) if phys else "", _percent(m) if phys else "", root if phys else "", m.kind,
                      m.label), m))
        i += 2 if pair else 1
    return rows


def _percent(m: Mode) -> str:
    if not math.isfinite(m.damping_ratio):
        return ""
    return "0" if is_neutral(m.eigenvalue) else f"{100 * m.damping_ratio:.2f}"


def _hz(m: Mode) -> str:
    return f"{m.frequency_hz:.4g} Hz" if m.eigenvalue.imag else "aperiodic"


def _damping(m: Mode) -> str:
    if not math.isfinite(m.damping_ratio):
        return ""
    return "0" if is_neutral(m.eigenvalue) else f"{m.damping_ratio:.4f}"


def _table(header, rows, align=None) -> str:
    widths = [max(len(str(h)), *(len(str(r[k])) for r in rows)) if rows else len(str(h))
              for k, h in enumerate(header)]
    align = align or ["<"] * len(header)
    def line(cells):
        return "  ".join(f"{str(c):{a}{w}}" for c, a, w in zip(cells, align, widths)).rstrip()
    out = [line(header), line(["-" * w for w in widths])]
    out += [line(r) for r in rows]
    return "\n".join(out)


def _title(result: ModalAnalysis) -> str:
    m = result.model
    v = result.speed
    var = f", variant {m.variant}" if m.variant else ""
    return f"{m.name}{var}\nV = {speed_text(v)}, method {result.method}"


def modes_table(result: ModalAnalysis, show_all: bool = False) -> str:
    """The eigenvalue table in the form of the paper's Table 2, with the verdict."""
    f = result.formulation
    c = result.counts()
    head = [
        _title(result),
        f"{len(result.coordinates)} coordinates, {f.matrices.constraints.shape[0]} constraint rows "
        f"(rank {f.rank}); {f.states} eigenvalues: {c['physical']} physical, {c['zero']} zero, "
        f"{c['spurious']} spurious",
    ]
    loads = result.static_loads()
    if loads:
        wheels = ", ".join(f"{k} {v / 1e3:.4g}" for k, v in loads["normal_forces_n"].items())
        head.append(f"static equilibrium: weight {loads['weight_n'] / 1e3:.4g} kN" +
                    (f"; wheel-rail normal forces (kN): {wheels}" if wheels else ""))
    head.append("")
    table = _table(TABLE2_COLUMNS, [row for row, _ in _rows(result, show_all)],
                   align=["<", ">", ">", ">", ">", ">", "<", "<", "<"])
    worst = result.least_stable
    tail = ["f_d = |Im p|/2π, the damped frequency (— for a real root: aperiodic); f_n = |p|/2π, the undamped "
            "natural frequency; ζ = -Re p/|p|, the damping ratio, and in %", "",
            f"verdict: {result.verdict.upper()}"]
    if worst is not None:
        tail.append(f"  least stable (largest Re p): j = {worst.index}, p = {format_eigenvalue(worst.eigenvalue)}"
                    f" 1/s, {_hz(worst)}, damping {worst.damping_ratio:.4f} = {100 * worst.damping_ratio:.2f} % "
                    f"({worst.label})")
    light = result.least_damped
    if light is not None and light is not worst:
        tail.append(f"  least damped (smallest damping ratio): j = {light.index}, "
                    f"p = {format_eigenvalue(light.eigenvalue)} 1/s, {_hz(light)}, damping "
                    f"{light.damping_ratio:.4f} = {100 * light.damping_ratio:.2f} % ({light.label})")
    for note in result.notes:
        tail.append(f"note: {note}")
    return "\n".join(head) + table + "\n" + "\n".join(tail)


def shapes_table(result: ModalAnalysis, indices) -> str:
    """Mode shapes in the form of the paper's Table 3: |gamma| and arg gamma per coordinate."""
    chosen = [result.modes[j - 1] for j in indices]
    header = ["coordinate"]
    for m in chosen:
        header += [f"j={m.index} |γ|", "arg γ (rad)"]
    rows = [[c if isinstance(c, str) else c[0] for c in row] for row in table3_rows(result, chosen)]
    lines = ["Mode shapes (largest component 1 at argument 0; blank below 0.005; arg in rad;",
             "x, y in m and yaw, spin in rad, as in the paper's Table 3):"]
    for m in chosen:
        lines.append(f"  j={m.index}: p = {format_eigenvalue(m.eigenvalue)} 1/s, {m.kind}, {m.label}")
    return "\n".join(lines) + "\n\n" + _table(header, rows, align=["<"] + [">"] * (len(header) - 1))


def table3_rows(result: ModalAnalysis, chosen) -> list[list]:
    """Rows of Table 3 for the modes ``chosen``: the coordinate, then per mode (|γ| text, value) and
    (arg γ text, value in rad), or two "" below 0.005."""
    rows = []
    for k, coord in enumerate(result.coordinates):
        row = [coord]
        for m in chosen:
            g = m.shape[k]
            if abs(g) < 5e-3:
                row += ["", ""]
            else:
                arg = float(np.angle(g))
                if arg <= -math.pi + 5e-3:
                    arg = math.pi     # -pi and pi are the same phase: print pi
                row += [(f"{abs(g):.2f}", float(abs(g))), (f"{arg + 0.0:.2f}".replace("-0.00", "0.00"), arg)]
        rows.append(row)
    return rows


def modes_csv(result: ModalAnalysis) -> str:
    """One row per eigenvalue: j, re, im, frequency_hz, damping_ratio, kind, label, constraint_residual."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["j", "re", "im", "frequency_hz", "damping_ratio", "kind", "label", "constraint_residual"])
    for m in result.modes:
        w.writerow([m.index, repr(m.eigenvalue.real), repr(m.eigenvalue.imag), f"{m.frequency_hz:.10g}",
                     "" if not math.isfinite(m.damping_ratio) else f"{m.damping_ratio:.10g}", m.kind, m.label,
                     f"{m.constraint_residual:.3e}"])
    return buf.getvalue()


def _internal(sm) -> int:
    """The number of internal states (series spring-dampers) of a system."""
    return 0 if getattr(sm, "internal", None) is None else sm.internal.count


def _contact_point(point) -> dict:
    """A wheel's contact constraint for JSON: m, 1/m; a knife-edge rail's curvature is null."""
    out = dict(point._asdict())
    if not np.isfinite(out["rail_curvature"]):
        out["rail_curvature"] = None
    return out


def check_report(model: Model, form: Formulation) -> dict:
    """A summary of a validated model (``railstab check --format json``)."""
    sm = form.matrices
    coords = []
    for b in model.bodies:
        for d in b.dofs:
            coords.append({"name": f"{b.name}.{d}", "inertia": b.inertia(d)})
    return {
        "model": model.name,
        "source": model.source,
        "variant": model.variant,
        "variants": model.variants,
        "speed": model.speed,
        "valid": True,
        "coordinates": [c["name"] for c in coords],
        "inertia": {c["name"]: c["inertia"] for c in coords},
        "bodies": [{"name": b.name, "label": b.label, "kind": "wheelset" if b.is_wheelset else "body",
                    "dofs": list(b.dofs)} for b in model.bodies],
        "wheelsets": [{"name": w.name, "f11": w.f11, "f22": w.f22, "conicity": w.conicity,
                       "rolling_radius": w.rolling_radius, "half_contact_distance": w.half_contact_distance,
                       "creep": w.creep_origin, "conicity_origin": w.conicity_origin,
                       **({"saturation": dict(w.saturation)} if w.saturation else {}),
                       **({"flange": dict(w.flange)} if w.flange else {}),
                       **({"contact_points": [_contact_point(p) for p in w.contact_points]} if w.contact_points else {})}
                      for w in model.wheelsets],
        "connections": [{"name": c.name, "between": list(c.between), "rigid": list(c.rigid),
                         "stiffness": dict(c.stiffness), "damping": dict(c.damping),
                         **({"series": {d: list(v) for d, v in c.series.items()}} if c.series else {})}
                        for c in model.connections],
        "constraints": {"rows": int(sm.constraints.shape[0]), "rank": int(form.rank),
                        "names": list(sm.constraint_names), "dropped": list(form.dropped_constraints)},
        "states": {"projector": 2 * sm.n + _internal(sm), "nullspace": 2 * (sm.n - form.rank) + _internal(sm)},
        **({"internal_states": list(sm.internal.names)} if sm.internal is not None else {}),
        "physical_zero_eigenvalues": int(form.physical_zeros),
        **({"static": {"weight_n": float(sm.statics.weight), "normal_forces_n": sm.statics.normal_forces()}}
           if getattr(sm, "statics", None) is not None else {}),
    }


def check_table(report: dict) -> str:
    """Human-readable form of :func:`check_report`."""
    r = report
    lines = [f"{r['model']}  ({r['source']})"]
    if r["variant"]:
        lines.append(f"variant: {r['variant']}")
    if r["speed"]:
        lines.append(f"default speed: {speed_text(r['speed'])}")
    lines.append(f"OK: the model is valid. {len(r['coordinates'])} coordinates, "
                 f"{r['constraints']['rows']} constraint rows, rank {r['constraints']['rank']}")
    lines.append("")
    rows = [(i + 1, c, f"{r['inertia'][c]:.6g}", "kg*m^2" if c.endswith((".yaw", ".spin", ".roll", ".pitch")) else "kg")
            for i, c in enumerate(r["coordinates"])]
    lines.append(_table(("q", "coordinate", "inertia", "unit"), rows, ["<", "<", ">", "<"]))
    if r["wheelsets"]:
        lines.append("")
        rows = [(w["name"], f"{w['f11']:.4g}", f"{w['f22']:.4g}", f"{w['conicity']:.4g}", w["creep"])
                for w in r["wheelsets"]]
        lines.append(_table(("wheelset", "f11 (N)", "f22 (N)", "conicity", "creep from"), rows,
                            ["<", ">", ">", ">", "<"]))
        for w in r["wheelsets"]:
            if w.get("conicity_origin"):
                lines.append(f"{w['name']}: conicity from profiles: {w['conicity_origin']}")
            if w.get("saturation", {}).get("law", "linear") != "linear":
                sat = w["saturation"]
                load = f"{sat['normal_load'] / 1e3:.4g} kN" if sat.get("normal_load") else "the static normal load"
                lines.append(f"{w['name']}: in the simulation, creep saturated by {sat['law']} (friction "
                             f"{sat['friction']:.3g}, {load})")
            if w.get("flange"):
                fl = w["flange"]
                lines.append(f"{w['name']}: in the simulation, flanges beyond {fl['clearance'] * 1e3:.3g} mm at "
                             f"{fl['stiffness']:.4g} N/m (smoothed over {fl['smoothing'] * 1e3:.3g} mm)")
            for side, p in zip(("left", "right"), w.get("contact_points", ())):
                rail = "knife edge" if p["rail_curvature"] is None else f"{p['rail_curvature']:.4g} 1/m"
                lines.append(f"{w['name']}.{side}: contact constraint at eta0 = {p['lateral'] * 1e3:.2f} mm, radius "
                             f"{p['radius'] * 1e3:.2f} mm, dr/d eta = {p['slope']:.4g}, wheel curvature "
                             f"{p['curvature']:.4g} 1/m, rail curvature {rail}")
    if r.get("static"):
        st = r["static"]
        wheels = ", ".join(f"{k} {v / 1e3:.4g}" for k, v in st["normal_forces_n"].items())
        lines.append(f"static equilibrium: weight {st['weight_n'] / 1e3:.4g} kN" +
                     (f"; wheel-rail normal forces (kN): {wheels}" if wheels else ""))
    lines.append("")
    def values(table, rigid):
        return ", ".join(f"{k}={v:.4g}" for k, v in table.items() if k not in rigid) or "-"

    def series(table):
        return ", ".join(f"{d}: k={k:.4g} + c={c:.4g}" for d, (k, c) in table.items()) or "-"

    with_series = any(c.get("series") for c in r["connections"])
    rows = [(c["name"], " - ".join(c["between"]), ", ".join(c["rigid"]) or "-",
             values(c["stiffness"], c["rigid"]), values(c["damping"], c["rigid"]))
            + ((series(c.get("series", {})),) if with_series else ()) for c in r["connections"]]
    if rows:
        lines.append(_table(("connection", "between", "rigid (rows of L)", "stiffness (N/m; rotations N*m/rad)",
                             "damping (N*s/m; rotations N*m*s/rad)") + (("series spring + damper",) if with_series
                                                                         else ()), rows))
        lines.append("(a rigid direction is a constraint: the stiffness and damping given for it are not used)")
    cons = r["constraints"]
    lines.append("")
    lines.append(f"constraint rows: {', '.join(cons['names']) or 'none'}")
    if cons["dropped"]:
        lines.append(f"redundant rows dropped: {', '.join(cons['dropped'])}")
    lines.append(f"states: projector {r['states']['projector']}, null space {r['states']['nullspace']}; "
                 f"physical zero eigenvalues: {r['physical_zero_eigenvalues']}")
    if r["variants"]:
        lines.append("variants: " + "; ".join(f"{k} ({v})" if v else k for k, v in r["variants"].items()))
    for name, msg in r.get("variant_errors", {}).items():
        lines.append(f"variant {name} is NOT valid: {msg}")
    return "\n".join(lines)


def check_csv(report: dict) -> str:
    """The coordinates of a checked model: index, name, inertia."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["q", "coordinate", "inertia"])
    for i, c in enumerate(report["coordinates"], start=1):
        w.writerow([i, c, f"{report['inertia'][c]:.10g}"])
    return buf.getvalue()


def models_table(models: dict[str, dict]) -> str:
    rows = [(name, info["title"], ", ".join(info["variants"]) or "-") for name, info in models.items()]
    return _table(("model", "title", "variants"), rows)


def critical_table(res) -> str:
    """Human-readable report of a critical-speed search."""
    m = res.model
    lo, hi = res.speed_range
    lines = [_model_title(m),
             f"range {range_text(lo, hi)}, method {res.method}, tol {res.tol:g}", ""]
    if res.status == "unstable-at-low-end":
        lines.append(f"ALREADY UNSTABLE at {speed_text(lo)}, the low end of the range:")
        for p, label in res.unstable_at_low_end:
            lines.append(f"  p = {format_eigenvalue(p)} 1/s, {abs(p.imag) / (2 * math.pi):.4g} Hz, {label}")
    elif res.critical is None:
        lines.append("stable over the whole range: no critical speed")
        top = res.margin_at_top
        if top is not None:
            lines.append(f"  at {speed_text(hi)}: largest Re p {top['max_real']:.4g} 1/s (damping "
                         f"{100 * top['damping_ratio']:.3g} %), {'rising' if top['trend'] > 0 else 'falling'} "
                         f"with the speed ({top['trend']:.3g} 1/s per m/s: the margin "
                         f"{'shrinking' if top['trend'] > 0 else 'growing'})")
    else:
        c = res.critical
        lines.append(f"critical speed: {c.speed:.7g} m/s = {c.speed * 3.6:.7g} km/h" if SPEED_UNIT is None else
                     f"critical speed: {speed_text(c.speed, 7)}")
        lines.append(f"  mode: {c.label}")
        lines.append(f"  {'Hopf (a complex pair)' if c.kind == 'hopf' else 'divergence (a real eigenvalue)'}"
                     f" at {c.frequency_hz:.4g} Hz, p = {format_eigenvalue(c.eigenvalue)} 1/s, "
                     f"d(Re p)/dV = {c.derivative.real:.4g} 1/s per m/s")
    if len(res.crossings) > 1 or (res.crossings and res.critical is None):
        lines.append("")
        units = ("m/s", "km/h") if SPEED_UNIT is None else (SPEED_UNIT,)
        rows = [tuple(f"{x.speed * (3.6 if u == 'km/h' else 1.0):.7g}" for u in units)
                + (x.direction, x.kind, f"{x.frequency_hz:.4g}", x.label) for x in res.crossings]
        lines.append(_table(units + ("crossing", "kind", "Hz", "mode"), rows,
                            [">"] * len(units) + ["<", "<", ">", "<"]))
    for note in res.notes:
        lines.append(f"note: {note}")
    lines.append("")
    search = res.evaluations - res.verification
    lines.append(f"{search} eigen-analyses" + (f", and a check of max Re p at {res.verification} speeds below "
                                               "(eigenvalues only; --verify 0 to skip)" if res.verification else ""))
    return "\n".join(lines)


def sweep_table(res) -> str:
    """One row per tracked mode: eigenvalue at both ends, least damping and where; then the crossings."""
    m = res.model
    v = res.speeds
    lines = [_model_title(m),
             f"{len(v)} speeds {range_text(v[0], v[-1])}, method {res.method}, {len(res.labels)} tracked modes", ""]
    z = res.damping_ratio
    f, u = (1.0, "m/s") if SPEED_UNIT == "m/s" else (3.6, "km/h")
    rows = []
    for j, label in enumerate(res.labels):
        col = z[:, j]
        if np.all(~np.isfinite(col)):
            continue
        k = int(np.nanargmin(col))
        first = res.eigenvalues[0, j]
        last = res.eigenvalues[-1, j]
        rows.append((j + 1, format_eigenvalue(first) if np.isfinite(first) else "",
                     format_eigenvalue(last) if np.isfinite(last) else "", f"{col[k]:.4f}",
                     f"{v[k] * f:.4g}", label))
    lines.append(_table(("mode", f"p at {v[0] * f:.4g} {u}", f"p at {v[-1] * f:.4g} {u}", "min damping",
                         f"at {u}", "label"), rows, ["<", ">", ">", ">", ">", "<"]))
    cross = res.crossings
    lines.append("")
    if cross:
        lines.append("Re p = 0 crossings (linear interpolation on the grid; 'railstab critical-speed' "
                     "locates them exactly):")
        for c in cross:
            lines.append(f"  {speed_text(c['speed'], 5)}: mode {c['mode']} "
                         f"{c['direction']}, {c['frequency_hz']:.3g} Hz, {c['label']}")
    else:
        lines.append("no mode crosses Re p = 0 on the grid")
    return "\n".join(lines)


def compare_table(cmp, shapes=None) -> str:
    """Variants side by side in the form of the paper's Table 2, modes paired with the first variant."""
    names = list(cmp.results)
    ref_name = names[0]
    ref = cmp.results[ref_name]
    v = cmp.speed
    lines = [f"{cmp.model_name}", f"V = {speed_text(v)}; modes paired with {ref_name} by MAC "
             f"and eigenvalue (MAC >= 0.5)", ""]
    counts = [(n, r.counts()) for n, r in cmp.results.items()]
    lines.append(_table(("variant", "constraint rows", "physical", "zero", "spurious", "verdict"),
                        [(n, cmp.results[n].formulation.rank, c["physical"], c["zero"], c["spurious"],
                          cmp.results[n].verdict) for n, c in counts], ["<", ">", ">", ">", ">", "<"]))
    lines.append("")
    header = [f"{ref_name} j", "p_j (1/s)"]
    for n in names[1:]:
        header += [f"{n} j", "p_j (1/s)", "MAC"]
    header.append("label")
    rows = []
    for m in ref.physical:
        if m.eigenvalue.imag < 0:
            continue
        row = [str(m.index), format_eigenvalue(m.eigenvalue, pair=m.eigenvalue.imag > 0)]
        for n in names[1:]:
            hit = cmp.counterpart(n, m.index)
            row += ["-", "no counterpart", ""] if hit is None else \
                [str(hit[0].index), format_eigenvalue(hit[0].eigenvalue, pair=hit[0].eigenvalue.imag > 0),
                 f"{hit[1]:.3f}"]
        row.append(m.label)
        rows.append(row)
    lines.append(_table(header, rows, ["<", ">"] + ["<", ">", ">"] * (len(names) - 1) + ["<"]))
    for n in names[1:]:
        paired = {b.index for _, b, _, _ in cmp.pairs[n]}
        extra = [m for m in cmp.results[n].physical if m.eigenvalue.imag >= 0 and m.index not in paired]
        if extra:
            lines.append("")
            lines.append(f"{n}: physical modes with no counterpart in {ref_name}:")
            for m in extra:
                lines.append(f"  j = {m.index}: p = {format_eigenvalue(m.eigenvalue, pair=m.eigenvalue.imag > 0)} "
                             f"1/s, {m.label}")
    if shapes:
        for j in shapes:
            lines.append("")
            lines.append(_shape_side_by_side(cmp, j))
    return "\n".join(lines)


def _shape_side_by_side(cmp, j: int) -> str:
    names = list(cmp.results)
    ref = cmp.results[names[0]]
    if not 1 <= j <= len(ref.modes):
        from ..errors import RequestError

        raise RequestError(f"--shapes: {names[0]} has no mode {j}")
    cols = [(names[0], ref.modes[j - 1])]
    for n in names[1:]:
        hit = cmp.counterpart(n, j)
        if hit is not None:
            cols.append((n, hit[0]))
    header = ["coordinate"]
    for n, m in cols:
        header += [f"{n} j={m.index} |γ|", "arg γ"]
    rows = []
    for c in ref.coordinates:
        row = [c]
        for n, m in cols:
            coords = cmp.results[n].coordinates
            g = m.shape[coords.index(c)] if c in coords else 0
            row += ["", ""] if abs(g) < 5e-3 else [f"{abs(g):.2f}", f"{float(np.angle(g)) + 0.0:.2f}"]
        rows.append(row)
    title = f"Mode shapes of {names[0]} j = {j} and counterparts (Table 3 form; arg in rad):"
    return title + "\n" + _table(header, rows, ["<"] + [">"] * (len(header) - 1))


def limit_table(lim) -> str:
    """The stiff limit: each constrained mode against its elastic counterparts."""
    k = lim.stiffness
    m = lim.model
    lines = [_model_title(m),
             f"connections {', '.join(lim.connections)}: directions {', '.join(lim.directions)} elastic "
             f"({k[0]:.3g} to {k[-1]:.3g}, {len(k)} steps) against rigid; V = {lim.speed:.4g} m/s", ""]
    show = sorted({0, len(k) // 2, len(k) - 1})
    header = ["j", "constrained p (1/s)"] + [f"dist @ {k[i]:.2g}" for i in show] + ["MAC @ max", "label"]
    rows = []
    for pr in lim.pairs:
        d = [f"{pr.relative_distance[i]:.2e}" if pr.relative_distance[i] is not None else "-" for i in show]
        last = pr.mac[-1]
        rows.append([pr.index, format_eigenvalue(pr.constrained, pair=pr.constrained.imag > 0)] + d +
                    ["-" if last is None else f"{last:.5f}", pr.label])
    lines.append(_table(header, rows, ["<", ">"] + [">"] * len(show) + [">", "<"]))
    lines.append("('-': no elastic mode pairs with it at that stiffness, MAC < 0.5)")
    lines.append("")
    lines.append(f"fitted rate over all stiffnesses: relative distance ~ stiffness^{lim.rate:.3f}"
                 if lim.rate is not None else "fitted rate: not enough points")
    if lim.upper_rate is not None and len(k) >= 4:
        lines.append(f"over the upper half ({k[len(k) // 2]:.3g} to {k[-1]:.3g}): stiffness^{lim.upper_rate:.3f} "
                     "(the softest ones may not be in the asymptotic range yet)")
    top = [u for u in lim.unmatched if u["stiffness"] == k[-1]]
    prev = [u for u in lim.unmatched if len(k) > 1 and u["stiffness"] == k[-2]]
    lines.append(f"elastic modes with no constrained counterpart (they break the constraints): {len(top)} "
                 f"at {k[-1]:.3g}")
    if top and prev:
        f1 = np.median([u["frequency_hz"] for u in top])
        f0 = np.median([u["frequency_hz"] for u in prev])
        if f0 > 0:
            growth = math.log(f1 / f0) / math.log(k[-1] / k[-2])
            lines.append(f"  their median frequency {f1:.4g} Hz grows like stiffness^{growth:.3f} (sqrt: 0.5)")
    return "\n".join(lines)


def study_table(st, output=None) -> str:
    """Summary of a study: counts by status, quantiles, indices; the points when few."""
    s = st.summary()
    critical = st.quantity in ("critical_speed", "nonlinear_critical_speed", "damping_limit_speed")
    nonlinear = st.quantity == "nonlinear_critical_speed"
    if critical:
        lo, hi = st.speed_range
        what = (f"{'nonlinear ' if nonlinear else ''}critical speed searched in {range_text(lo, hi)}"
                if st.quantity != "damping_limit_speed" else
                f"speed below which every mode keeps the damping criterion, in {range_text(lo, hi)}")
    else:
        what = "least damping ratio of the oscillatory modes"
    lines = [f"{st.model_name}: {s['points']} points over {', '.join(st.names)}; {what}; {st.evaluated} computed"
             + (f", written to {output}" if output else "")]
    lines.append("status: " + ", ".join(f"{k} {v}" for k, v in s["status"].items()))
    if st.computed_by:
        lines.append(f"computed on the {st.computed_by}" if st.computed_by.startswith("parametric") else st.computed_by)
    c = s[st.quantity]
    factor, unit = ((1.0, "m/s") if SPEED_UNIT == "m/s" else (3.6, "km/h")) if critical else (100.0, "%")
    if c["min"] is not None:
        counted = int(np.isfinite(st.values).sum())
        left = s["points"] - counted
        lines.append(f"{st.quantity.replace('_', ' ') if critical else 'least damping ratio'} ({unit}): " + ", ".join(
            f"{k} {v * factor:.2f}" for k, v in c.items() if v is not None)
            + (f" (over the {counted} points with a value; the {left} others, by their status above, are not in "
               "these figures)" if left else ""))
    if st.indices:
        lines.append("")
        rows = [(n, f"{st.indices['first_order'][n]:.3f}", f"{st.indices['total'][n]:.3f}") for n in st.names]
        lines.append(_table(("parameter", "first-order S", "total S_T"), rows, ["<", ">", ">"]))
    if st.points.shape[0] <= 40:
        lines.append("")
        rows = []
        for r in st.records:
            v = r[st.quantity]
            extra = []
            if nonlinear:
                extra = ["" if r[c] is None else f"{r[c] * factor:.3f}" for c in ("linear_critical_speed", "fold_speed")]
                extra.append(r["hopf_kind"])
            rows.append([f"{r[n]:.6g}" for n in st.names] +
                        ["" if v is None else f"{v * factor:.3f}"] + extra +
                        ["" if r["frequency_hz"] is None else f"{r['frequency_hz']:.3f}", r["status"], r["label"]])
        head = [f"v1 ({unit})", f"v2 linear ({unit})", f"fold ({unit})", "Hopf"] if nonlinear else \
            [f"V_c ({unit})" if st.quantity == "critical_speed" else f"V_ζ ({unit})" if critical else "damping (%)"]
        lines.append(_table(st.names + head + ["Hz", "status", "mode"], rows,
                            [">"] * len(st.names) + [">"] * (len(head) - nonlinear) + ["<"] * nonlinear
                            + [">", "<", "<"]))
    return "\n".join(lines)


def sensitivity_table(res) -> str:
    """Elasticities of the critical speed, ranked."""
    lines = [f"{res.model.name}" + (f", variant {res.model.variant}" if res.model.variant else ""),
             f"critical speed {speed_text(res.critical_speed, 6)}, {res.label}", ""]
    rows = [(n, f"{res.values[n]:.6g}", f"{res.derivatives[n]:.6g}", f"{res.elasticities[n]:+.4f}")
            for n in res.ranked()]
    lines.append(_table(("parameter", "value (SI)", "dV_c/dθ (m/s per SI unit)", "elasticity"), rows,
                        ["<", ">", ">", ">"]))
    lines.append("")
    lines.append("elasticity = (θ / V_c) dV_c/dθ: +1 means 1 % more θ gives 1 % more critical speed")
    for n, why in res.skipped.items():
        lines.append(f"skipped {n}: {why}")
    return "\n".join(lines)


def conicity_table(res, at_3mm: dict | None = None, defaulted: bool = False) -> str:
    """The equivalent conicity against the amplitude (EN 15302), with each method's value at 3 mm.

    Parameters
    ----------
    res : railstab.mechanics.contact.conicity.EquivalentConicity
    at_3mm : dict, optional
        Method -> tan γe at 3 mm (the methods the table reaches).
    defaulted : bool
        The amplitudes are the default ones the Δr table covers (said in a note).
    """
    d = res.delta_r
    head = (f"equivalent conicity (EN 15302), {res.method} method, from {d.source}\n"
            f"Δr tabulated for y = {d.y[0] * 1e3:g} to {d.y[-1] * 1e3:g} mm, equilibrium at y0 = "
            f"{d.equilibrium * 1e3:.4g} mm; wavelength with 2 e0 = {res.contact_distance * 1e3:g} mm, "
            f"r0 = {res.rolling_radius * 1e3:g} mm\n")
    rows = [[f"{a * 1e3:.4g}", f"{c:.4f}", f"{w:.2f}"] for a, c, w in
            zip(res.amplitudes.tolist(), res.equivalent_conicity.tolist(), res.wavelength.tolist())]
    out = head + "\n" + _table(["amplitude (mm)", "tan γe", "wavelength (m)"], rows, [">", ">", ">"])
    if defaulted:
        out += (f"\n\namplitudes: the defaults (1 to 10 mm) that the table covers, up to "
                f"{d.reach(res.method) * 1e3:.3g} mm; --amplitudes chooses them")
    if at_3mm:
        out += "\nat 3 mm: " + ", ".join(f"{m} {v:.4f}" for m, v in at_3mm.items())
    return out


def _nan(x: float) -> str:
    return "" if x != x else f"{x:.4g}"


def contact_table(geo, every: float = 1e-3, patches: dict | None = None) -> str:
    """The contact geometry every ``every`` m of shift (and at the jumps), with the flange contact.

    Parameters
    ----------
    geo : railstab.mechanics.contact.geometry.ContactGeometry
    every : float
        Spacing of the rows shown, m (the JSON and CSV outputs have every shift).
    patches : dict, optional
        :meth:`~railstab.mechanics.contact.geometry.ContactGeometry.contact_patches`: the left
        wheel's ellipse and Kalker's coefficients are shown.
    """
    st = geo.settings
    head = (f"contact geometry: {st['wheel']} on {st['rail']}, gauge {st['gauge'] * 1e3:g} mm, back-to-back "
            f"{st['back_to_back'] * 1e3:g} mm, inclination {st['inclination']:.4g}, r0 {st['rolling_radius'] * 1e3:g} mm "
            f"(rigid contact)\n")
    phase = np.round(geo.y / every, 6)
    show = (np.abs(phase - np.round(phase)) < 1e-6) | geo.jumps
    rows = []
    for i in np.flatnonzero(show):
        rows.append([f"{geo.y[i] * 1e3:.2f}", f"{geo.delta_r[i] * 1e3:.4f}", f"{geo.roll[i] * 1e3:.4f}",
                     f"{geo.rise[i] * 1e3:.4f}", f"{geo.s_left[i] * 1e3:.2f}", f"{geo.s_right[i] * 1e3:.2f}",
                     f"{math.degrees(geo.angle_left[i]):.2f}", f"{math.degrees(geo.angle_right[i]):.2f}"]
                    + ([_nan(patches["a_left"][i] * 1e3), _nan(patches["b_left"][i] * 1e3),
                        _nan(patches["c11_left"][i]), _nan(patches["c22_left"][i])] if patches else [])
                    + ["jump" if geo.jumps[i] else ""])
    names = ["y (mm)", "Δr (mm)", "roll (mrad)", "rise (mm)", "s_L (mm)", "s_R (mm)", "angle_L (°)", "angle_R (°)"]
    if patches:
        names += ["a_L (mm)", "b_L (mm)", "C11_L", "C22_L"]
    out = head + "\n" + _table(names + [""], rows, [">"] * len(names) + ["<"])
    if patches:
        out += "\n\na_L, b_L: Hertz's semi-axes (rolling direction, lateral) of the left wheel's contact; C11_L, C22_L " \
               "Kalker's coefficients; blank where the contact is not Hertzian (conformal, or out of Kalker's table)"
    flange = geo.flange_contact()
    out += "\n\nflange contact (a contact angle of 60° or more) from |y| = " + (
        f"{flange * 1e3:.2f} mm" if flange is not None else "beyond the range")
    out += f"; {int(geo.jumps.sum())} jumps of a contact point (more than 1 mm along the wheel between shifts)"
    two = geo.y[geo.two_point]
    if two.size:
        out += (f"\ntwo-point contact (a second point within 0.01 mm of touching, 3 mm or more away on the wheel) at "
                f"{two.size} shifts, |y| from {np.abs(two).min() * 1e3:.2f} to {np.abs(two).max() * 1e3:.2f} mm")
    return out


def simulation_table(result, summary: dict) -> str:
    """A simulated run in words: the run, the hunting found, the largest final amplitudes."""
    h = summary["hunting"]
    m = result.model
    lines = [f"{m.name}" + (f", variant {m.variant}" if m.variant else ""),
             f"V = {speed_text(result.speed)}, {summary['duration']:.4g} s, solver "
             f"{result.solver}, {summary['steps']} steps, max constraint residual "
             f"{summary['max_constraint_residual']:.2g} m", ""]
    if h["detected"]:
        lines.append(f"hunting: {h['coordinate']} oscillates at {h['frequency_hz']:.4g} Hz with amplitude "
                     f"{h['amplitude'] * 1e3:.4g} mm (growth rate {h['growth_rate']:.3g} 1/s)")
    else:
        rate = "" if h["growth_rate"] is None else f", growth rate {h['growth_rate']:.3g} 1/s"
        lines.append(f"no hunting: {h['coordinate']} amplitude {h['amplitude'] * 1e3:.4g} mm in the second half{rate}")
    crit = summary.get("instability")
    if crit:
        worst = ", ".join(f"{k} {v / 1e3:.4g} kN" for k, v in crit["max_rms"].items())
        lines.append(f"instability criterion (sliding r.m.s. of the lateral force on the track, {crit['centre_hz']:.3g} "
                     f"+- 2 Hz, over {crit['window_length']:g} m): {worst} against {crit['limit'] / 1e3:.4g} kN: "
                     + ("EXCEEDED" if crit["exceeded"] else "not exceeded"))
    acc = summary.get("frame_acceleration")
    if acc:
        lines.append(f"frame acceleration criterion (sliding r.m.s. of {acc['coordinate']}'', {acc['centre_hz']:.3g} "
                     f"+- 2 Hz, over {acc['window_length']:g} m): {acc['max_rms']:.4g} m/s^2 against "
                     f"{acc['limit']:.4g} m/s^2: " + ("EXCEEDED" if acc["exceeded"] else "not exceeded"))
    amps = sorted(summary["final_amplitude"].items(), key=lambda kv: -kv[1])[:8]
    rows = [(c, f"{v * 1e3:.4g}", "mrad" if c.rsplit('.', 1)[1] in ("roll", "pitch", "yaw", "spin") else "mm")
            for c, v in amps]
    lines += ["", "final amplitude (half the range over the last fifth of the run):",
              _table(("coordinate", "amplitude", "unit"), rows, ["<", ">", "<"])]
    if summary.get("output"):
        lines.append(f"time history: {summary['output']}")
    for note in summary.get("notes", []):
        lines.append(f"note: {note}")
    return "\n".join(lines)


def bifurcation_table(res) -> str:
    """``railstab bifurcation`` as text: the linear and nonlinear critical speeds, the Hopf point, the
    folds, each method's estimate and the branch as a table (speed, amplitude, period, stability)."""
    d = res.to_dict()
    head = d["model"] + (f", variant {d['variant']}" if d["variant"] else "")

    def speed(v):
        return "none" if v is None else speed_text(v, 5)

    lines = [head, f"range {d['range'][0]:g}-{d['range'][1]:g} m/s, amplitude: the peak of {d['coordinate']}", "",
             f"linear critical speed:    {speed(d['linear_critical_speed'])}"]
    h = d["hopf"]
    if h:
        l1 = h["first_lyapunov_coefficient"]
        lines.append(f"Hopf point: {h['frequency_hz']:.4g} Hz, {h['kind'] or 'kind unknown'}"
                     + ("" if l1 is None else f", first Lyapunov coefficient {l1:.4g}"))
    lines.append(f"nonlinear critical speed: {speed(d['nonlinear_critical_speed'])} ({d['method']})")
    for name, v in d["estimates"].items():
        lines.append(f"  {name}: {speed(v)}")
    for f in d["folds"]:
        lines.append(f"fold at {speed(f['speed'])}: amplitude {f['amplitude'] * 1e3:.4g} mm, period {f['period']:.4g} s")
    for b in d["branches"]:
        if b["method"] != "continuation" or not b["speed"]:
            continue
        rows = [(f"{v:.5g}", f"{a * 1e3:.4g}", f"{p:.4g}", "stable" if st else "unstable", f"{m:.4g}")
                for v, a, p, st, m in zip(b["speed"], b["amplitude"], b["period"], b["stable"], b["max_floquet"])]
        lines += ["", "branch of periodic orbits from the Hopf point:",
                  _table(("speed m/s", "amplitude mm", "period s", "", "max |Floquet|"), rows, [">", ">", ">", "<", ">"])]
    lines.append(f"\n{d['evaluations']} flows and runs")
    for n in d["notes"]:
        lines.append(f"note: {n}")
    return "\n".join(lines)
