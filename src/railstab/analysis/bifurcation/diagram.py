"""The nonlinear critical speed of a vehicle and its bifurcation diagram, by several methods.

:func:`bifurcation` runs, on one model file,

* ``continuation`` -- the Hopf point of the linear analysis, its kind (the first Lyapunov
  coefficient, for smooth laws), and the branch of periodic orbits continued from it through
  its folds (:mod:`railstab.analysis.bifurcation.continuation`): the lowest speed on the branch
  is the nonlinear critical speed v1;
* ``brute-force`` -- as industry does it: constant-speed runs going down in speed, from a large
  disturbance until hunting is found, then each from the last one's end until the hunting dies:
  v1 is the last speed that still hunted;
* ``ramp`` -- one run at a slowly falling speed from a disturbed state: v1 where the hunting
  amplitude collapses after its largest (a fast ramp skips attractors and lags: the estimate is low by about the
  decay time times the ramp rate);

and returns a :class:`BifurcationResult` (``to_dict`` is the JSON of ``railstab bifurcation``;
``plot`` the diagram: amplitude against speed, stable branches solid, unstable dashed, Hopf and
folds marked, ramp and brute-force points overlaid).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...errors import RequestError

__all__ = ["BifurcationResult", "bifurcation", "METHODS"]

#: The methods of :func:`bifurcation` (``all`` runs the four).
METHODS = ("continuation", "brute-force", "ramp", "quasi-linear")


@dataclass
class BifurcationResult:
    """What :func:`bifurcation` found.

    Attributes
    ----------
    model : Model
    coordinate : str
        The coordinate whose peak is the amplitude (m).
    linear_critical_speed : float or None
        m/s.
    linear_status : str
        The linear search's status (``ok``, ``stable-in-range``, ``unstable-at-low-end``).
    critical_mode : str
        The label of the linear critical mode.
    critical_frequency_hz : float or None
        Its frequency at the linear critical speed, Hz.
    hopf : HopfPoint or None
    nonlinear_critical_speed : float or None
        The lowest speed of a periodic orbit (hunting) found in the range, m/s.
    method : str
    branches : list of dict
        ``{"method", "speed", "amplitude", "period", "stable", "max_floquet"}`` each (lists).
    folds : list of Fold
    estimates : dict
        Each method's own v1 (m/s or None).
    events : list of dict
        Period-doubling and torus points on the continued branch (``{"kind", "speed", "amplitude"}``).
    evaluations : int
        Flows and simulations run.
    notes : list of str
    """

    model: object
    coordinate: str
    speed_range: tuple
    linear_critical_speed: float | None = None
    linear_status: str = ""
    critical_mode: str = ""
    critical_frequency_hz: float | None = None
    hopf: object = None
    nonlinear_critical_speed: float | None = None
    method: str = "continuation"
    branches: list = field(default_factory=list)
    folds: list = field(default_factory=list)
    estimates: dict = field(default_factory=dict)
    evaluations: int = 0
    notes: list = field(default_factory=list)
    events: list = field(default_factory=list)

    def __repr__(self) -> str:
        v1 = "none" if self.nonlinear_critical_speed is None else f"{self.nonlinear_critical_speed:.5g} m/s"
        v2 = "none" if self.linear_critical_speed is None else f"{self.linear_critical_speed:.5g} m/s"
        return f"BifurcationResult({self.model.name!r}, {self.method}, linear {v2}, nonlinear {v1})"

    def _repr_html_(self) -> str:
        from ...display import html_table

        rows = [(k, "none" if v is None else f"{v:.6g}") for k, v in self.estimates.items()]
        rows += [("fold", f"{f.parameter:.6g} m/s, {1e3 * f.amplitude:.4g} mm") for f in self.folds]
        if self.hopf is not None:
            rows.append(("Hopf point", f"{self.hopf.parameter:.6g} m/s, {self.hopf.kind or 'kind unknown'}"))
        return html_table(repr(self), ("", "m/s"), rows)

    def to_frame(self):
        """A pandas DataFrame of the branches' points (method, speed, amplitude, period, stable, max_floquet)."""
        from ...display import frame

        return frame([{"method": b["method"], "speed": v, "amplitude": a, "period": t, "stable": s, "max_floquet": m}
                      for b in self.branches
                      for v, a, t, s, m in zip(b["speed"], b["amplitude"], b["period"], b["stable"], b["max_floquet"])])

    def to_dict(self) -> dict:
        """The JSON document of ``railstab bifurcation --format json``."""
        hopf = None if self.hopf is None else self.hopf.to_dict()
        return {"model": self.model.name, "variant": self.model.variant,
                "linear_critical_speed": self.linear_critical_speed, "hopf": hopf,
                "nonlinear_critical_speed": self.nonlinear_critical_speed, "method": self.method,
                "coordinate": self.coordinate, "range": list(self.speed_range),
                "branches": [dict(b) for b in self.branches], "folds": [f.to_dict() for f in self.folds],
                "estimates": dict(self.estimates), "bifurcations": [dict(e) for e in self.events],
                "evaluations": int(self.evaluations), "notes": list(self.notes)}

    def plot(self, ax=None):
        """The bifurcation diagram: amplitude (mm) against speed (km/h); a Figure."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(7, 4.5))
        styles = {"brute-force": ("o", "tab:red"), "ramp": ("-", "tab:green"), "quasi-linear": ("-.", "tab:purple")}
        for b in self.branches:
            v = np.asarray(b["speed"], dtype=float) * 3.6
            a = np.asarray(b["amplitude"], dtype=float) * 1e3
            if b["method"] == "continuation":
                if self.hopf is not None and v.size:      # the branch begins at the Hopf point, amplitude 0
                    ax.plot([self.hopf.parameter * 3.6, v[0]], [0.0, a[0]], "-" if b["stable"][0] else "--",
                            color="tab:blue")
                stable = np.asarray(b["stable"], dtype=bool)
                for flag, ls in ((True, "-"), (False, "--")):
                    part = np.where(stable == flag, a, np.nan)
                    # join the pieces where the stability changes
                    edge = np.flatnonzero(np.diff(stable.astype(int)) != 0)
                    for k in edge:      # a piece ending at k reaches k + 1; one starting at k + 1 reaches back to k
                        j = k + 1 if stable[k] == flag else k
                        part[j] = a[j]
                    ax.plot(v, part, ls, color="tab:blue",
                            label=("stable" if flag else "unstable") + " periodic orbits")
            else:
                marker, colour = styles.get(b["method"], ("x", "k"))
                ax.plot(v, a, marker, color=colour, ms=4, lw=1, label=b["method"])
        if self.linear_critical_speed is not None:
            ax.plot([self.linear_critical_speed * 3.6], [0.0], "k^", ms=8, label="Hopf (linear critical speed)")
        for k, f in enumerate(self.folds):
            ax.plot([f.parameter * 3.6], [f.amplitude * 1e3], "rs", ms=7, label="fold" if k == 0 else None)
        if self.nonlinear_critical_speed is not None:
            ax.axvline(self.nonlinear_critical_speed * 3.6, color="grey", lw=0.8, ls=":",
                       label=f"nonlinear critical speed {self.nonlinear_critical_speed * 3.6:.5g} km/h")
        ax.ticklabel_format(axis="x", useOffset=False)
        ax.set_xlabel("speed (km/h)")
        ax.set_ylabel(f"peak of {self.coordinate} (mm)")
        ax.set_title(f"{self.model.name}" + (f" [{self.model.variant}]" if self.model.variant else ""), fontsize=10)
        handles, labels = ax.get_legend_handles_labels()
        seen = {}
        for h, lab in zip(handles, labels):
            if lab and lab not in seen:
                seen[lab] = h
        ax.legend(seen.values(), seen.keys(), fontsize=8)
        ax.set_ylim(bottom=0)
        return ax.figure


def _continuation(result, model, field_, hopf, k, phase, scale, vmin, vmax, max_amplitude, on_point):
    from .continuation import continue_branch
    from .hopf import first_orbit

    try:
        start = first_orbit(field_, hopf, min(2e-4, 0.02 * max_amplitude), k, phase, scale)
    except RequestError as exc:
        result.notes.append(f"continuation: no first orbit near the Hopf point ({exc})")
        result.estimates["continuation"] = None
        return
    branch = continue_branch(field_, start, (vmin, vmax), k, phase, scale, ds=0.3, ds_max=2.0,
                             max_amplitude=max_amplitude, max_points=120, on_point=on_point)
    data = branch.to_dict()
    data["method"] = "continuation"
    result.branches.append(data)
    # a turn at an amplitude below the first orbit's is the branch reaching a Hopf point, not a fold
    for f in branch.folds:
        if f.amplitude < start.amplitude:
            result.notes.append(f"continuation: the branch ends at a Hopf point near {f.parameter:.6g} m/s (its "
                                "amplitude falls to zero there)")
        else:
            result.folds.append(f)
    result.notes.extend(branch.notes)
    marginal = sum(1 for o in branch.orbits if abs(o.max_floquet - 1.0) < 1e-3)
    if marginal:
        result.notes.append(f"continuation: {marginal} orbits have a multiplier within 1e-3 of the unit circle: their "
                            "stability is not decided by the finite differences (flagged by the sign of |mu| - 1)")
    result.events.extend(branch.events)
    for e in branch.events:
        result.notes.append(f"continuation: a {e['kind']} point near {e['speed']:.6g} m/s (amplitude "
                            f"{e['amplitude'] * 1e3:.4g} mm): a multiplier leaves the unit circle there; the branch of "
                            "the new orbits is not followed")
    # the branch begins at the Hopf point (amplitude 0), so the lowest speed with hunting is the lowest
    # of the Hopf point's, the orbits' and the folds'
    inside = [o.parameter for o in branch.orbits if vmin <= o.parameter <= vmax] + \
        [f.parameter for f in result.folds if vmin <= f.parameter <= vmax] + [hopf.parameter]
    result.estimates["continuation"] = min(inside)


def _amplitude(r, name, fraction=0.25):
    """The peak of |coordinate| over the last ``fraction`` of a run, m."""
    x = r.coordinate(name)
    tail = r.t >= r.t[-1] - fraction * (r.t[-1] - r.t[0])
    return float(np.abs(x[tail]).max())


def _end_state(r) -> dict:
    """A run's last state as the ``initial`` of the next (displacements and rates, ``"c'"``)."""
    out = {c: float(r.q[-1, j]) for j, c in enumerate(r.coordinates) if r.q[-1, j] != 0}
    out.update({f"{c}'": float(r.v[-1, j]) for j, c in enumerate(r.coordinates) if r.v[-1, j] != 0})
    return out


#: Brute force: the runs added at a speed whose motion decays too slowly to tell in one run.
MAX_EXTENSIONS = 5
#: ... and the amplitude ratio over a run above which the motion has settled (an attractor).
SETTLED = 0.98


def _brute_force(result, model, name, vmin, vmax, step, disturbance, duration, on_point):
    from ..simulation import simulate
    from ..simulation.detect import hunting

    speeds = np.arange(vmax, vmin - 1e-9, -abs(step))
    data = {"method": "brute-force", "speed": [], "amplitude": [], "period": [], "stable": [], "max_floquet": []}
    last, initial, extended = None, {name: disturbance}, []
    for v in speeds:
        r = simulate(model, float(v), duration, initial=initial, every=0.002)
        result.evaluations += 1
        if on_point is not None:
            on_point(None)
        h = hunting(r)
        runs = 0
        # before an attractor is followed, a run from the disturbance that decays within the
        # detector's resolution: run on from its end until the amplitude settles (an attractor) or
        # keeps falling (a decay to rest, the ghost of a fold's orbits), at most MAX_EXTENSIONS times
        while last is None and h["detected"] and (h["growth_rate"] or 0.0) < 0 and runs < MAX_EXTENSIONS:
            before = _amplitude(r, name)
            r = simulate(model, float(v), duration, initial=_end_state(r), every=0.002)
            result.evaluations += 1
            runs += 1
            h = hunting(r)
            if _amplitude(r, name) < SETTLED * before:
                continue
            break
        else:
            if runs == MAX_EXTENSIONS and (h["growth_rate"] or 0.0) < 0:
                h["detected"] = False       # still falling after the extensions: a decay, not hunting
        if runs:
            extended.append(float(v))
        if not h["detected"]:
            if last is not None:
                break               # the hunting followed down from above has died: v1 is the last speed
            initial = {name: disturbance}   # not hunting yet: the next speed from the disturbance again
            continue
        data["speed"].append(float(v))
        data["amplitude"].append(_amplitude(r, name))
        data["period"].append(1.0 / h["frequency_hz"] if h["frequency_hz"] else None)
        data["stable"].append(True)
        data["max_floquet"].append(None)
        last = float(v)
        # the next speed starts from this run's end (the attractor followed down)
        initial = _end_state(r)
    result.branches.append(data)
    result.estimates["brute-force"] = last
    if last is None:
        result.notes.append(f"brute force: no hunting from {disturbance * 1e3:g} mm at any speed from {vmax:g} down to "
                            f"{vmin:g} m/s: a larger disturbance or a wider range")
    else:
        result.notes.append(f"brute force: hunting from {data['speed'][0]:g} down to {last:g} m/s in steps of "
                            f"{abs(step):g} m/s ({duration:g} s a speed, each from the last one's end)")
    if extended:
        result.notes.append(f"brute force: at {', '.join(f'{v:g}' for v in extended)} m/s the motion decayed too slowly "
                            f"to tell in {duration:g} s: run on (up to {MAX_EXTENSIONS} times) until its amplitude "
                            f"settled or kept falling (by more than {100 * (1 - SETTLED):g} % a run: a decay)")


def _ramp(result, model, name, vmin, vmax, rate, disturbance):
    from ..simulation import simulate

    warm = simulate(model, vmax, 3.0, initial={name: disturbance}, every=0.002)
    initial = _end_state(warm)
    duration = (vmax - vmin) / rate
    r = simulate(model, (vmax, vmin), duration, initial=initial, every=0.002)
    result.evaluations += 2
    x, speeds = np.abs(r.coordinate(name)), r.speeds()
    # the envelope: the peak over each 0.25 s
    width = max(int(0.25 / 0.002), 1)
    count = x.size // width
    env = x[:count * width].reshape(count, width).max(axis=1)
    v_env = speeds[:count * width].reshape(count, width).mean(axis=1)
    top = int(np.argmax(env))
    gone = top + np.flatnonzero(env[top:] < 0.1 * env[top])
    v1 = float(v_env[gone[0]]) if gone.size and env[top] > 1e-5 else None
    result.branches.append({"method": "ramp", "speed": v_env.tolist(), "amplitude": env.tolist(),
                            "period": [None] * count, "stable": [True] * count, "max_floquet": [None] * count})
    result.estimates["ramp"] = v1
    result.notes.append(f"ramp: {vmax:g} to {vmin:g} m/s at {rate:g} m/s per s ({duration:g} s), v1 where the "
                        "hunting's envelope falls below a tenth of its largest; a fast ramp skips attractors and lags "
                        "behind them, so its estimate is low; slower is nearer")
    if v1 is None:
        result.notes.append("ramp: the hunting did not die out in the range")


def bifurcation(model, vmin, vmax, method: str = "continuation", coordinate: str | None = None,
                variant=None, overrides=(), max_amplitude: float = 0.02, brute_step: float = 1.0,
                brute_duration: float = 4.0, disturbance: float = 0.006, ramp_rate: float = 0.5,
                on_point=None, workers: int = 1) -> BifurcationResult:
    """The nonlinear critical speed of a model by one method or all (the module).

    Parameters
    ----------
    model : Model or str
    vmin, vmax : float
        The speed range, m/s.
    method : {"continuation", "brute-force", "ramp", "quasi-linear", "all"}
    coordinate : str, optional
        The amplitude's coordinate (default: the first wheelset's y).
    variant, overrides
        As for :func:`railstab.load_model`.
    max_amplitude : float
        The continuation stops beyond this peak, m.
    brute_step, brute_duration : float
        Brute force: the speed step (m/s) and the time run at each speed (s).
    disturbance : float
        The initial displacement of the coordinate for brute force and ramps, m.
    ramp_rate : float
        The ramp's deceleration, m/s per s.
    on_point : callable, optional
        Called after each orbit or run (a progress bar).
    workers : int
        Processes sharing the continuation's flows (the results do not depend on it).

    Returns
    -------
    BifurcationResult
    """
    from ...model import Model, load_model
    from ..critical.solver import critical_speed

    if not isinstance(model, Model):
        model = load_model(model, variant=variant, overrides=overrides)
    methods = METHODS if method == "all" else (method,)
    for m in methods:
        if m not in METHODS:
            raise RequestError(f"--method: expected one of {', '.join(METHODS + ('all',))}, got {m!r}")
    if not (0 < vmin < vmax):
        raise RequestError(f"--range: expected 0 < V1 < V2, got {vmin:g}:{vmax:g}")
    wheelsets = [w for w in model.wheelsets if "y" in w.dofs]
    name = coordinate or (f"{wheelsets[0].name}.y" if wheelsets else None)
    if name is None or name not in model.coordinates:
        from ...model.checks import suggest

        raise RequestError(f"--coordinate: unknown coordinate {name!r}{suggest(str(name), model.coordinates)}")
    if name.rsplit(".", 1)[1] not in ("x", "y", "z"):
        raise RequestError(f"--coordinate {name}: expected a displacement (x, y or z; the amplitude is a length)")
    if not 1e-4 <= max_amplitude <= 0.1:
        raise RequestError(f"--max-amplitude {max_amplitude:g} m: expected 0.1 mm to 100 mm (smaller orbits are "
                           "below the flows' accuracy, larger ones beyond what the model describes)")
    if "ramp" in methods and (vmax - vmin) / ramp_rate < 1.0:
        raise RequestError(f"--ramp-rate {ramp_rate:g} m/s^2 crosses the range in {(vmax - vmin) / ramp_rate:.3g} s: "
                           "at least 1 s is needed (a slower ramp or a wider range)")
    result = BifurcationResult(model, name, (float(vmin), float(vmax)), method=method)
    crit = critical_speed(model, vmin, vmax)
    result.linear_critical_speed = crit.critical.speed if crit.critical is not None else None
    result.linear_status = crit.status
    result.critical_mode = crit.critical.label if crit.critical is not None else ""
    result.critical_frequency_hz = crit.critical.frequency_hz if crit.critical is not None else None
    if "continuation" in methods:
        from .fields import VehicleField
        from .hopf import first_lyapunov_coefficient, hopf_point

        if result.linear_critical_speed is None or crit.critical.kind != "hopf":
            result.notes.append("continuation: no Hopf point in the range (the linear analysis is stable, or loses "
                                "stability otherwise): nothing to continue from")
            result.estimates["continuation"] = None
        else:
            field_ = VehicleField(model, workers=workers, independent=[name])
            if not field_.nonlinearities():
                raise RequestError(f"{model.source or model.name}: --method continuation: the model's forces are "
                                   "linear (no creep saturation, flange, contact geometry or nonlinear suspension "
                                   "element): its periodic orbits exist at the Hopf speed only, a branch without "
                                   "amplitude law; a variant with them has one (railstab check MODEL lists the variants)")
            if field_.held:
                result.notes.append("continuation: the rolling speed is held (the whole vehicle could roll faster "
                                    "with no force opposing it: a drive in proportion to each body's inertia holds "
                                    "the first body's longitudinal rate)")
            k = field_.names.index(name)
            phase = field_.names.index(name + "'")
            hopf = hopf_point(field_, result.linear_critical_speed, np.ones(field_.size))
            q = np.abs(hopf.eigenvector)
            if q[k] < 1e-3 * q[:field_.kept.size].max():
                field_.close()
                raise RequestError(f"--coordinate {name}: the critical mode hardly moves it (its amplitude there is "
                                   f"{q[k] / q[:field_.kept.size].max():.2g} of the largest): choose one it moves")
            scale = np.maximum(q / q[k], 0.05) * 1e-3
            if field_.smooth:
                first_lyapunov_coefficient(field_, hopf, scale)
            else:
                result.notes.append(f"the Hopf point's kind is not computed: {field_.rough}; the continued branch "
                                    "shows it")
            result.hopf = hopf
            before = field_.evaluations
            try:
                _continuation(result, model, field_, hopf, k, phase, scale, vmin, vmax, max_amplitude, on_point)
            finally:
                field_.close()
            result.evaluations += field_.evaluations - before
            if hopf.kind is None and result.branches:       # the branch's first steps say which side it leaves to
                first = result.branches[-1]["speed"]
                if len(first) > 2:
                    hopf.kind = "subcritical" if first[2] < first[0] else "supercritical"
                    result.notes.append(f"the Hopf point is {hopf.kind} by the branch's first orbits (it leaves to "
                                        f"{'lower' if hopf.kind == 'subcritical' else 'higher'} speeds)")
    if "brute-force" in methods:
        _brute_force(result, model, name, vmin, vmax, brute_step, disturbance, brute_duration, on_point)
    if "ramp" in methods:
        _ramp(result, model, name, vmin, vmax, ramp_rate, disturbance)
    if "quasi-linear" in methods:
        from .quasilinear import quasi_linear_branch

        amplitudes = np.geomspace(0.005, 1.0, 16) * max_amplitude
        ql = quasi_linear_branch(model, vmin, vmax, name, amplitudes)
        result.evaluations += len(amplitudes)
        keep = [(v, a) for v, a in zip(ql["speed"], ql["amplitude"]) if v is not None]
        result.branches.append({"method": "quasi-linear", "speed": [v for v, _ in keep],
                                "amplitude": [a for _, a in keep], "period": [None] * len(keep),
                                "stable": [None] * len(keep), "max_floquet": [None] * len(keep)})
        # the branch begins at the Hopf point (amplitude 0): the lowest speed of the two
        hopf_speed = [result.linear_critical_speed] if crit.critical is not None and \
            crit.critical.kind == "hopf" else []
        result.estimates["quasi-linear"] = min([v for v, _ in keep] + hopf_speed, default=None)
        result.notes.extend(ql["notes"])
        result.notes.append("quasi-linear: the linear critical speed with the nonlinearities replaced by their "
                            "equivalents over a cycle of each amplitude (an estimate of the branch, no time "
                            "integration)")
    found = [v for v in result.estimates.values() if v is not None]
    primary = result.estimates.get(methods[0])
    result.nonlinear_critical_speed = primary if primary is not None else (min(found) if found else None)
    return result
