"""An engineer's report in one self-contained HTML file (``railstab report``).

The page holds, with nothing fetched at view time (the figures are inline SVG, the script
and style are in the page):

* the model: bodies, wheelsets with their contact and creep, connections, constraints and
  their rank, and the parameters as written in the file with their comments (where the file
  gives each value's source);
* the eigenvalues at the operating speed in the form of the paper's Table 2 (damping as a
  ratio and in %, the undamped natural frequency beside the damped one, real roots as such),
  and the mode shapes in the form of its Table 3;
* the mode shapes drawn as a top view of the vehicle (bodies as outlines displaced by the
  mode, :mod:`railstab.report.layout`), animated over one period, every physical mode
  selectable;
* the critical speed(s) with their modes, the root locus and damping and frequency against
  speed, and with a damping criterion the speed below which every mode keeps it;
* where asked, the stiff-limit table and the nonlinear critical speed (bifurcation diagram).

The numbers of the page are the JSON documents of the commands (``modes``, ``critical-speed``,
...), kept in the page as ``<script type="application/json" id="railstab-data">``: the tests
read the tables against them in a browser.
"""

from __future__ import annotations

import html
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..version import __version__
from .layout import vehicle_layout

__all__ = ["Report", "build_report"]


@dataclass
class Report:
    """What ``railstab report`` computed, and the page.

    Attributes
    ----------
    model : Model
    speed : float
        The operating speed of the eigenvalue table, m/s.
    speed_range : (float, float)
        m/s.
    modal : ModalAnalysis
    critical : CriticalSpeed
        Every crossing in the range.
    sweep : Sweep
    damping : DampingLimit or None
    limit : StiffLimit or None
    bifurcation : BifurcationResult or None
    check : dict
        ``railstab check --format json``.
    """

    model: object
    speed: float
    speed_range: tuple
    modal: object
    critical: object
    sweep: object
    check: dict
    damping: object = None
    limit: object = None
    bifurcation: object = None
    notes: list = field(default_factory=list)
    #: When the report was computed (local time, ISO 8601 to the second).
    written: str = ""

    def __repr__(self) -> str:
        return (f"Report({self.model.name!r}, V={self.speed:.4g} m/s, range={self.speed_range[0]:.4g}-"
                f"{self.speed_range[1]:.4g} m/s, critical={self.critical.critical_speed!r})")

    def to_dict(self) -> dict:
        """The numbers of the page: the commands' JSON documents."""
        modal = self.modal
        return {"model": self.model.name, "variant": self.model.variant, "speed": self.speed,
                "range": list(self.speed_range),
                "modes": {"stable": modal.verdict == "stable", "verdict": modal.verdict,
                          "modes": [m.to_dict(modal.coordinates) for m in modal.modes]},
                "critical_speed": self.critical.to_dict(),
                "damping_criterion": None if self.damping is None else self.damping.to_dict(),
                "limit": None if self.limit is None else self.limit.to_dict(),
                "bifurcation": None if self.bifurcation is None else self.bifurcation.to_dict(),
                "check": self.check, "notes": list(self.notes)}

    def html(self) -> str:
        """The page (a str)."""
        return _page(self)

    def save(self, path) -> Path:
        """Write the page to ``path`` (UTF-8); the path."""
        path = Path(path)
        path.write_text(self.html(), encoding="utf-8")
        return path

    def save_pdf(self, path, browser: str | None = None) -> Path:
        """Print the page to PDF with a headless Chromium (``browser``, default the one on the PATH);
        the animation is printed as its first frame.

        Raises
        ------
        RequestError
            When no Chromium is installed, or it fails.
        """
        import shutil
        import subprocess
        import tempfile

        from ..errors import RequestError

        exe = browser or shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
        if exe is None:
            raise RequestError("--format pdf needs Chromium (Debian: apt-get install chromium); --format html "
                               "writes the page, which any browser prints")
        path = Path(path).resolve()
        with tempfile.TemporaryDirectory() as tmp:
            page = Path(tmp) / "report.html"
            page.write_text(self.html(), encoding="utf-8")
            args = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                    "--disable-background-networking", "--disable-component-update", "--disable-sync",
                    f"--user-data-dir={tmp}/profile", "--no-pdf-header-footer", f"--print-to-pdf={path}",
                    page.as_uri()]
            try:
                done = subprocess.run(args, capture_output=True, text=True, timeout=120)
            except (OSError, subprocess.TimeoutExpired) as exc:
                raise RequestError(f"--format pdf: Chromium failed: {exc}") from None
        if done.returncode != 0 or not path.is_file() or path.stat().st_size == 0:
            raise RequestError(f"--format pdf: Chromium failed (exit {done.returncode}): "
                               f"{done.stderr.strip().splitlines()[-1] if done.stderr.strip() else 'no output'}")
        return path

    def _repr_html_(self) -> str:
        c = self.critical
        v = "none in range" if c.critical is None else f"{c.critical.speed * 3.6:.5g} km/h"
        return (f"<b>railstab report</b>: {html.escape(self.model.name)}, verdict at {self.speed * 3.6:.4g} km/h: "
                f"<b>{self.modal.verdict}</b>; critical speed {v}")


def build_report(model, speed=None, vmin: float = 1.0, vmax: float = 100.0, min_damping=None, limit: bool = False,
                 nonlinear: str | None = None, points: int = 120, progress=None) -> Report:
    """Compute what the report shows.

    Parameters
    ----------
    model : Model
    speed : float, optional
        The eigenvalue table's speed, m/s (default: the model's).
    vmin, vmax : float
        The speed range of the critical speed, the sweep and the damping criterion, m/s.
    min_damping : float or str, optional
        A damping criterion (0.05 or "5%").
    limit : bool
        Add the stiff-limit table (``railstab limit``).
    nonlinear : str, optional
        A bifurcation method (``continuation``, ``brute-force``, ``ramp``, ``quasi-linear``):
        add the nonlinear critical speed and the diagram.
    points : int
        The sweep's speeds.
    progress : callable, optional
        ``progress(step_name)`` after each stage.

    Returns
    -------
    Report
    """
    import warnings

    from ..analysis.critical.solver import critical_speed
    from ..analysis.modal import modes, resolve_speed
    from ..analysis.tracking import sweep
    from ..linear.formulation import formulate
    from ..mechanics.assembly import assemble
    from .tables import check_report

    tell = progress or (lambda step: None)
    notes = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        v = resolve_speed(speed, model)
        bif = None
        if nonlinear is not None:       # the slowest and the likeliest to be refused: first
            from ..analysis.bifurcation import bifurcation

            bif = bifurcation(model, vmin, vmax, method=nonlinear)
            tell("bifurcation")
        check = check_report(model, formulate(assemble(model), "nullspace"))
        modal = modes(model, speed=v)
        tell("modes")
        crit = critical_speed(model, vmin, vmax, all_crossings=True)
        tell("critical speed")
        sw = sweep(model, np.geomspace(vmin, vmax, points))
        tell("sweep")
        damping = None
        if min_damping is not None:
            from ..analysis.damping import damping_limit

            damping = damping_limit(model, vmin, vmax, min_damping)
            tell("damping criterion")
        lim = None
        if limit:
            from ..analysis.limit import stiff_limit

            lim = stiff_limit(model)
            tell("stiff limit")
    for w in caught:
        text = str(w.message)
        if text not in notes:
            notes.append(text)
    from datetime import datetime

    return Report(model, float(v), (float(vmin), float(vmax)), modal, crit, sw, check, damping, lim, bif, notes,
                  datetime.now().astimezone().isoformat(timespec="seconds"))


# --------------------------------------------------------------------------------------------- page
_STYLE = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0 auto;max-width:1100px;
padding:0 1.5em 3em;color:#1b1b1b;line-height:1.45}
h1{font-size:1.6em;margin-bottom:.2em}h2{margin-top:1.8em;border-bottom:2px solid #d0d7de;padding-bottom:.2em}
table{border-collapse:collapse;margin:.6em 0;font-size:.9em}
th,td{padding:.25em .6em;border-bottom:1px solid #e1e4e8;text-align:left;vertical-align:top}
th{background:#f3f5f7}td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
.verdict{font-size:1.15em;padding:.6em 1em;border-radius:6px;display:inline-block;margin:.4em 0}
.stable{background:#dcf5e3;color:#0a5a26}.unstable{background:#fde2e1;color:#8a1111}
.marginal{background:#fff4cc;color:#6b5200}
.note{color:#57606a;font-size:.9em}figure{margin:1em 0}figure svg{max-width:100%;height:auto}
#mode-view{border:1px solid #d0d7de;border-radius:6px;background:#fbfcfd}
nav a{margin-right:1em}code{background:#f3f5f7;padding:0 .25em;border-radius:3px}
.wide{overflow-x:auto;max-width:100%}
"""

_SCRIPT = r"""
(function(){
  const data = JSON.parse(document.getElementById('railstab-view').textContent);
  const svg = document.getElementById('mode-view');
  const select = document.getElementById('mode-select');
  const info = document.getElementById('mode-info');
  const NS = 'http://www.w3.org/2000/svg';
  const groups = {};
  let mode = null, start = performance.now();
  function el(tag, attrs, parent){ const e = document.createElementNS(NS, tag);
    for (const k in attrs) e.setAttribute(k, attrs[k]); (parent || svg).appendChild(e); return e; }
  // the reference outlines (grey) and the moving ones (coloured)
  for (const b of data.bodies){
    for (const moving of [false, true]){
      const g = el('g', {'class': moving ? 'body moving' : 'body reference', 'data-body': b.name});
      const stroke = moving ? (b.wheelset ? '#b3261e' : '#1f6feb') : '#c4c9cf';
      if (b.wheelset){
        el('line', {x1: 0, y1: -b.contact, x2: 0, y2: b.contact, stroke: stroke, 'stroke-width': 0.04}, g);
        for (const side of [-1, 1]) el('rect', {x: -b.radius, y: side * b.contact - 0.07, width: 2 * b.radius,
          height: 0.14, fill: 'none', stroke: stroke, 'stroke-width': 0.03}, g);
      } else {
        el('rect', {x: -b.half_length, y: -b.half_width, width: 2 * b.half_length, height: 2 * b.half_width,
          fill: moving ? 'rgba(31,111,235,0.08)' : 'none', stroke: stroke, 'stroke-width': 0.03}, g);
      }
      g.setAttribute('transform', `translate(${b.x},${-b.y})`);
      if (moving) groups[b.name] = g;
    }
  }
  for (const m of data.modes){
    const o = document.createElement('option'); o.value = m.index; o.textContent = m.title; select.appendChild(o);
  }
  function pick(){
    mode = data.modes.find(m => String(m.index) === select.value) || data.modes[0];
    info.textContent = mode ? mode.title : '';
    start = performance.now();
  }
  select.addEventListener('change', pick);
  if (data.initial !== null && data.modes.some(m => m.index === data.initial)) select.value = String(data.initial);
  pick();
  function frame(now){
    if (mode){
      const theta = 2 * Math.PI * ((now - start) / 1000 / data.seconds_per_cycle);
      const c = Math.cos(theta), s = Math.sin(theta);
      for (const b of data.bodies){
        const d = mode.motion[b.name] || {};
        const part = k => d[k] ? (d[k][0] * c - d[k][1] * s) * mode.scale : 0;
        const dx = part('x'), dy = part('y'), yaw = part('yaw');
        groups[b.name].setAttribute('transform',
          `translate(${b.x + dx},${-(b.y + dy)}) rotate(${-yaw * 180 / Math.PI})`);
      }
      svg.setAttribute('data-phase', theta.toFixed(3));
    }
    requestAnimationFrame(frame);
  }
  requestAnimationFrame(frame);
})();
"""


def _e(x) -> str:
    return html.escape(str(x))


def _table(head, rows, numeric=(), table_id: str | None = None) -> str:
    """An HTML table; cells of the ``numeric`` columns right-aligned.  A cell is text or
    (text, exact value): the value goes to ``data-value``."""
    out = [f'<table{f" id={chr(34)}{table_id}{chr(34)}" if table_id else ""}><thead><tr>']
    out += [f"<th>{_e(h)}</th>" for h in head]
    out.append("</tr></thead><tbody>")
    for r in rows:
        out.append("<tr>")
        for k, cell in enumerate(r):
            text, value = cell if isinstance(cell, tuple) else (cell, None)
            cls = ' class="num"' if k in numeric else ""
            val = f' data-value="{value!r}"' if value is not None else ""
            out.append(f"<td{cls}{val}>{_e(text)}</td>")
        out.append("</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def _svg(fig) -> str:
    """A matplotlib figure as inline SVG (text kept as text, no external references)."""
    import matplotlib.pyplot as plt

    buf = io.StringIO()
    with plt.rc_context({"svg.fonttype": "none"}):
        fig.savefig(buf, format="svg", bbox_inches="tight")
    plt.close(fig)
    text = buf.getvalue()
    return text[text.index("<svg"):]


def _eigen_rows(modal):
    """Table 2's rows (:func:`railstab.report.tables.table2_rows`), the eigenvalue's exact value kept."""
    from .tables import table2_rows

    out = []
    for row, mode in table2_rows(modal):
        row = list(row)
        if mode is not None:
            row[1] = (row[1], [mode.eigenvalue.real, mode.eigenvalue.imag])
        out.append(row)
    return out


def critical_mode(report):
    """The mode at the operating speed that the critical speed's crossing mode is (the largest MAC
    with its shape among the oscillatory physical modes), or None without a crossing."""
    from ..linear.stability import mac

    c = report.critical.critical
    if c is None or c.shape is None:
        return None
    cands = [m for m in report.modal.physical if m.eigenvalue.imag > 0]
    if not cands:
        return None
    return max(cands, key=lambda m: mac(m.shape, c.shape))


def _view_data(report) -> dict:
    """The top view's bodies and every physical mode's motion of x, y, yaw (real, imaginary parts)."""
    model, modal = report.model, report.modal
    bodies = vehicle_layout(model)
    span = max(max(abs(b.y) + b.half_width for b in bodies), 0.5)
    coords = modal.coordinates
    modes = []
    for m in modal.physical:
        if m.eigenvalue.imag < 0:
            continue
        motion, size = {}, 0.0
        for b in bodies:
            d = {}
            for dof in ("x", "y", "yaw"):
                name = f"{b.name}.{dof}"
                if name in coords:
                    g = complex(m.shape[coords.index(name)])
                    d[dof] = [g.real, g.imag]
                    size = max(size, abs(g) * (max(b.half_length, b.half_width) if dof == "yaw" else 1.0))
            motion[b.name] = d
        scale = 0.15 * span / size if size > 0 else 0.0
        hz = f"{m.frequency_hz:.4g} Hz" if m.eigenvalue.imag else "real root"
        modes.append({"index": m.index, "title": f"j = {m.index}: {hz}, damping {100 * m.damping_ratio:.2f} %, "
                                                 f"{m.label}", "motion": motion, "scale": scale})
    first = critical_mode(report) or modal.least_stable
    return {"bodies": [b.to_dict() for b in bodies], "modes": modes, "seconds_per_cycle": 2.0,
            "initial": None if first is None else (first.index if first.eigenvalue.imag >= 0 else first.index - 1)}


def _view_box(bodies) -> str:
    x0 = min(b["x"] - b["half_length"] for b in bodies) - 0.6
    x1 = max(b["x"] + b["half_length"] for b in bodies) + 0.6
    y0 = min(-b["y"] - b["half_width"] for b in bodies) - 0.6
    y1 = max(-b["y"] + b["half_width"] for b in bodies) + 0.6
    return f"{x0:.3f} {y0:.3f} {x1 - x0:.3f} {y1 - y0:.3f}"


def _figures(report) -> dict:
    import matplotlib

    matplotlib.use("Agg", force=False)
    out = {}
    out["sweep"] = _svg(report.sweep.plot(min_damping=report.damping, operating_speed=report.speed))
    if report.bifurcation is not None and report.bifurcation.branches:
        out["bifurcation"] = _svg(report.bifurcation.plot())
    return out


def _source_text(model) -> str:
    """The model file's text ("" for a model built in Python)."""
    from ..errors import RailstabError
    from ..model.files import read_source_text

    src = (getattr(model, "source", "") or "").removesuffix(" (bundled)")
    try:
        return read_source_text(src)[0] if src else ""
    except RailstabError:
        return ""


def _file_header(model) -> str:
    """The comment lines at the top of the model file (its own account of its sources)."""
    lines = []
    for line in _source_text(model).splitlines():
        if not line.startswith("#"):
            break
        lines.append(line[1:].strip())
    return "\n".join(lines).strip()


def _parameters(model) -> list:
    """(name, value as written, comment) of the file's [parameters], from its text."""
    import re

    raw = dict(getattr(model, "raw", {}) or {}).get("parameters", {}) or {}
    comments = {}
    text = _source_text(model)
    section = None
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("["):
            section = s.strip("[]").strip()
            continue
        if section == "parameters":
            m = re.match(r"^([A-Za-z_][A-Za-z0-9_\-]*)\s*=.*?#\s*(.*)$", s)
            if m:
                comments[m.group(1)] = m.group(2)
    return [(k, v if isinstance(v, str) else repr(v), comments.get(k, "")) for k, v in raw.items()]


def _page(report) -> str:
    model, modal, crit = report.model, report.modal, report.critical
    doc = report.to_dict()
    chk = report.check
    figs = _figures(report)
    view = _view_data(report)
    title = model.name + (f", variant {model.variant}" if model.variant else "")
    v = report.speed
    lo, hi = report.speed_range
    parts = [f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>{_e(title)} — railstab report</title>",
             f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><style>{_STYLE}</style></head><body>",
             f"<h1>{_e(title)}</h1>",
             f"<p class=\"note\">railstab {_e(__version__)} report of <code>{_e(model.source or model.name)}</code>"
             f"{', --set ' + _e(', '.join(f'{k}={val}' for k, val in model.overrides)) if model.overrides else ''}; "
             f"written {_e(report.written)}; operating speed {v:.4g} m/s ({v * 3.6:.4g} km/h); speed range "
             f"{lo:.4g}–{hi:.4g} m/s ({lo * 3.6:.4g}–{hi * 3.6:.4g} km/h); eigenvalues by the {_e(modal.method)} "
             f"formulation, the critical speed by the {_e(crit.method)} one to a relative {crit.tol:g}.</p>",
             "<nav><a href=\"#summary\">Summary</a><a href=\"#model\">Model</a><a href=\"#eigenvalues\">Eigenvalues</a>"
             "<a href=\"#shapes\">Mode shapes</a><a href=\"#speed\">Against speed</a>"
             + ("<a href=\"#limit\">Stiff limit</a>" if report.limit is not None else "")
             + ("<a href=\"#nonlinear\">Nonlinear</a>" if report.bifurcation is not None else "") + "</nav>"]
    # ---- summary
    verdict = modal.verdict
    parts.append("<h2 id=\"summary\">Summary</h2>")
    parts.append(f"<div class=\"verdict {verdict}\" id=\"verdict\">At {v * 3.6:.4g} km/h the vehicle is "
                 f"<b>{verdict.upper()}</b></div>")
    items = []
    worst = modal.least_stable
    if worst is not None:
        items.append(f"least stable mode: j = {worst.index}, {_e(worst.label)}, p = {worst.eigenvalue.real:.4g} "
                     f"{'+' if worst.eigenvalue.imag >= 0 else '-'} {abs(worst.eigenvalue.imag):.4g}i 1/s, damping "
                     f"{100 * worst.damping_ratio:.2f} %")
    if crit.critical is not None:
        c = crit.critical
        items.append(f"<b>critical speed {c.speed:.6g} m/s ({c.speed * 3.6:.6g} km/h)</b>: {_e(c.label)}, "
                     f"{c.kind} at {c.frequency_hz:.4g} Hz")
        cm = critical_mode(report)
        if cm is not None:
            items.append(f"that mode at {v * 3.6:.4g} km/h: j = {cm.index}, {cm.frequency_hz:.4g} Hz, damping "
                         f"{100 * cm.damping_ratio:.2f} % (shown first below)")
    elif crit.status == "unstable-at-low-end":
        items.append(f"already unstable at the low end of the range ({lo:.4g} m/s)")
    else:
        items.append(f"stable over the whole range {lo:.4g}–{hi:.4g} m/s: no critical speed in it")
    if report.damping is not None:
        items.append(_e(report.damping.summary()))
    if report.bifurcation is not None:
        b = report.bifurcation
        kind = b.hopf.kind if b.hopf is not None and b.hopf.kind else "unknown"
        v1 = b.nonlinear_critical_speed
        items.append(f"nonlinear critical speed ({_e(b.method)}): "
                     + (f"{v1:.6g} m/s ({v1 * 3.6:.6g} km/h)" if v1 is not None else "none found")
                     + f"; Hopf point {kind}")
    parts.append("<ul>" + "".join(f"<li>{x}</li>" for x in items) + "</ul>")
    # ---- model
    parts.append("<h2 id=\"model\">Model</h2>")
    header = _file_header(model)
    if header:
        parts.append(f"<details open><summary>The model file's own notes</summary><pre class=\"note\">{_e(header)}"
                     "</pre></details>")
    cons = chk["constraints"]
    parts.append(f"<p>{len(chk['coordinates'])} coordinates, {cons['rows']} constraint rows (rank {cons['rank']}); "
                 f"{chk['states']['nullspace']} states in the null-space formulation, "
                 f"{chk['physical_zero_eigenvalues']} physical zero eigenvalues.</p>")
    rows = []
    for b in model.bodies:
        inert = [f"{b.mass:.6g} kg"] if {"x", "y", "z"} & set(b.dofs) else []
        for d, name in (("yaw", "yaw_inertia"), ("roll", "roll_inertia"), ("pitch", "pitch_inertia")):
            val = getattr(b, name, 0.0)
            if val:
                inert.append(f"{d} {val:.6g} kg·m²")
        spin = getattr(b, "spin_inertia", 0.0)
        if spin:
            inert.append(f"spin {spin:.6g} kg·m²")
        rows.append([b.name, b.label, "wheelset" if b.is_wheelset else "body", ", ".join(b.dofs), "; ".join(inert)])
    parts.append("<h3>Bodies</h3>" + _table(("name", "label", "kind", "coordinates", "mass and inertia"), rows,
                                            table_id="bodies"))
    rows = [[w["name"], (f"{w['f11']:.4g}", w["f11"]), (f"{w['f22']:.4g}", w["f22"]), (f"{w['conicity']:.4g}", w["conicity"]),
             (f"{w['rolling_radius']:.4g}", w["rolling_radius"]), w["creep"], w.get("conicity_origin") or "as given in the file"]
            for w in chk["wheelsets"]]
    if rows:
        parts.append("<h3>Wheelsets: contact and creep</h3>" + _table(
            ("wheelset", "f11 (N)", "f22 (N)", "conicity", "rolling radius (m)", "creep from", "conicity from"), rows,
            numeric=(1, 2, 3, 4), table_id="wheelsets"))

    def dirs(d):
        return ", ".join(f"{k} {val:.4g}" for k, val in d.items()) or "—"

    rows = [[c["name"], " – ".join(c["between"]), ", ".join(c["rigid"]) or "—", dirs(c["stiffness"]),
             dirs(c["damping"])] for c in chk["connections"]]
    parts.append("<h3>Connections</h3>" + _table(("name", "between", "rigid (rows of L)",
                                                  "stiffness (N/m; rotations N·m/rad)",
                                                  "damping (N·s/m; rotations N·m·s/rad)"), rows, table_id="connections"))
    names = cons["names"]
    parts.append(f"<h3>Constraints</h3><p>{cons['rows']} rows, rank {cons['rank']}"
                 + (f": {_e(', '.join(names))}" if names else "") + "</p>")
    if cons.get("dropped"):
        parts.append(f"<p class=\"note\">redundant rows dropped: {_e(', '.join(map(str, cons['dropped'])))}</p>")
    params = _parameters(model)
    if params:
        parts.append("<h3>Parameters (as written in the file, with its comments)</h3>" +
                     _table(("name", "value", "source or comment in the file"), params, table_id="parameters"))
    # ---- eigenvalues
    parts.append(f"<h2 id=\"eigenvalues\">Eigenvalues at {v:.4g} m/s ({v * 3.6:.4g} km/h)</h2>")
    parts.append("<p class=\"note\">In the form of Table 2 of Reidemeister &amp; Levytska (2018). p = Re p ± i Im p (1/s); damped frequency |Im p|/2π and "
                 "undamped natural frequency |p|/2π (Hz); damping ratio ζ = −Re p/|p| and in %. A real root "
                 "is aperiodic (no frequency). Zero and spurious eigenvalues (constant processes and "
                 "constraint violations) do not decide stability.</p>")
    parts.append(_table(("j", "p (1/s)", "damped f_d (Hz)", "undamped f_n (Hz)", "ζ (ratio)", "ζ (%)", "root",
                         "kind", "mode"), _eigen_rows(modal), numeric=(1, 2, 3, 4, 5), table_id="eigenvalue-table"))
    for n in modal.notes:
        parts.append(f"<p class=\"note\">note: {_e(n)}</p>")
    # ---- shapes
    chosen = [m for m in modal.physical if m.eigenvalue.imag >= 0]
    parts.append("<h2 id=\"shapes\">Mode shapes</h2>")
    parts.append("<p class=\"note\">Top view (x forward to the right, y to the left upwards; grey: the reference "
                 "state). The displacement is exaggerated; one cycle takes "
                 f"{view['seconds_per_cycle']:g} s whatever the mode's frequency.</p>")
    parts.append("<label for=\"mode-select\">mode: </label><select id=\"mode-select\"></select> "
                 "<span id=\"mode-info\" class=\"note\"></span>")
    parts.append(f"<svg id=\"mode-view\" xmlns=\"http://www.w3.org/2000/svg\" viewBox=\"{_view_box(view['bodies'])}\" "
                 "width=\"900\" height=\"420\" preserveAspectRatio=\"xMidYMid meet\"></svg>")
    parts.append("<h3>Mode shapes as numbers</h3><p class=\"note\">In the form of Table 3 of the paper: |γ| and "
                 "arg γ (rad) per coordinate, the largest component 1 at argument 0; blank below 0.005; x, y in m, "
                 "rotations in rad.</p>")
    head = ["coordinate"]
    for m in chosen:
        head += [f"j={m.index} |γ|", "arg γ"]
    from .tables import table3_rows

    parts.append("<div class=\"wide\">" + _table(head, table3_rows(modal, chosen), numeric=tuple(range(1, len(head))),
                                                 table_id="shape-table") + "</div>")
    # ---- against speed
    parts.append(f"<h2 id=\"speed\">Against speed ({lo * 3.6:.4g}–{hi * 3.6:.4g} km/h)</h2>")
    rows = [[(f"{x.speed:.7g}", x.speed), (f"{x.speed * 3.6:.7g}", x.speed * 3.6), x.direction, x.kind,
             (f"{x.frequency_hz:.4g}", x.frequency_hz), x.label] for x in crit.crossings]
    if rows:
        parts.append(_table(("m/s", "km/h", "crossing", "kind", "Hz", "mode"), rows, numeric=(0, 1, 4),
                            table_id="crossing-table"))
    else:
        parts.append("<p>No crossing of Re p = 0 in the range.</p>")
    for n in crit.notes:
        parts.append(f"<p class=\"note\">note: {_e(n)}</p>")
    parts.append(f"<figure id=\"figure-sweep\">{figs['sweep']}<figcaption class=\"note\">Root locus (coloured by "
                 "speed, critical points starred), damping ratio and damped frequency against speed of the modes "
                 "whose damping ratio falls below 0.5 (50 %) somewhere; dashed lines: the crossings, dotted: the "
                 "damping criterion and the operating speed.</figcaption></figure>")
    if report.damping is not None:
        parts.append(f"<p id=\"damping-criterion\">{_e(report.damping.summary())}</p>")
    # ---- optional
    if report.limit is not None:
        from .tables import limit_table

        parts.append(f"<h2 id=\"limit\">Stiff limit</h2><pre>{_e(limit_table(report.limit))}</pre>")
    if report.bifurcation is not None:
        from .tables import bifurcation_table

        parts.append(f"<h2 id=\"nonlinear\">Nonlinear critical speed</h2><pre>{_e(bifurcation_table(report.bifurcation))}</pre>")
        if "bifurcation" in figs:
            parts.append(f"<figure id=\"figure-bifurcation\">{figs['bifurcation']}</figure>")
    if report.notes:
        parts.append("<h2>Notes</h2><ul>" + "".join(f"<li class=\"note\">{_e(n)}</li>" for n in report.notes) + "</ul>")
    parts.append(f"<script type=\"application/json\" id=\"railstab-data\">{_json(doc)}</script>")
    parts.append(f"<script type=\"application/json\" id=\"railstab-view\">{_json(view)}</script>")
    parts.append(f"<script>{_SCRIPT}</script></body></html>")
    return "\n".join(parts)


def _json(doc) -> str:
    """JSON safe inside a <script> element: every <, > and & escaped as a JSON \\u escape (so no
    "</script>" nor "<!--" can end or derail the element; JSON.parse reads them back)."""
    from .tables import to_json

    return to_json(doc).replace("&", "\\u0026").replace("<", "\\u003c").replace(">", "\\u003e")
