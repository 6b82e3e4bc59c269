"""``simulate``: a model's nonlinear motion from an initial disturbance, at a constant speed."""

from __future__ import annotations

import numpy as np

from ...errors import RequestError
from ...model import Model, load_model
from .result import SimulationResult
from .solvers import METHODS
from .system import VehicleDAE

__all__ = ["simulate", "distance_run", "MAX_OUTPUTS"]

#: Rates given for constrained coordinates are kept if they meet the constraints to this share
#: (then the least change of all rates removes what is left), else refused.
RATE_TOL = 1e-4

#: The most output times of one run (each keeps the state: 10^6 outputs of 100 coordinates keep 1.6 GB).
MAX_OUTPUTS = 1e6


def simulate(model, speed, duration: float, initial=None, every: float = 0.01, solver: str = "ida",
             rtol: float = 1e-8, atol: float = 1e-10, linear: bool = False, jacobian: str = "reference",
             variant=None, overrides=(), on_output=None, track=None) -> SimulationResult:
    """Integrate the model's equations of motion from a disturbed reference state.

    Parameters
    ----------
    model : Model or str
    speed : float or (float, float)
        m/s: constant, or a ramp (V1, V2) from V1 at t = 0 to V2 at the end, linear in time (the
        creep forces follow the speed; the longitudinal inertia of the accelerating vehicle is
        not modelled: a traction or braking force would carry it).
    duration : float
        s.
    initial : dict, optional
        Initial displacements (``{"ws1.y": 0.005}``, m or rad) and rates (``{"ws1.y'": 0.1}``);
        the other coordinates follow from the constraints (the least change), the rest start at rest.
    every : float
        Output interval, s.
    solver : {"ida", "radau"}
        :data:`railstab.analysis.simulation.solvers.METHODS`.
    rtol, atol : float
        Integrator tolerances (atol in m and rad).
    linear : bool
        The linearized equations instead of the element laws' forces (their solution is the matrix
        exponential of the state matrix).
    jacobian : {"reference", "fd"}
        The Newton matrix of IDA.
    variant : str, optional
        A variant of the model file's ``[variants]`` (when ``model`` is a file or bundled name).
    overrides : iterable of (str, value)
        Key-path or parameter assignments applied after the variant.
    on_output : callable, optional
        ``on_output(i, t, q, v, lam, speed)`` at every output (a progress bar, a writer).
    track : TrackAlignment or str, optional
        A lateral track irregularity (:mod:`railstab.analysis.simulation.track`; a path is read):
        each wheelset meets it at its ``position`` plus the distance run; the run must stay on
        the file's span.

    Returns
    -------
    SimulationResult
    """
    if not isinstance(model, Model):
        model = load_model(model, variant=variant, overrides=overrides)
    if solver not in METHODS:
        raise RequestError(f"--solver: expected one of {', '.join(METHODS)}, got {solver!r}")
    ramp = None
    if isinstance(speed, (tuple, list)):
        if len(speed) != 2:
            raise RequestError(f"--ramp: expected two speeds V1:V2, got {speed!r}")
        ramp = (float(speed[0]), float(speed[1]))
        checks = (("--ramp", ramp[0]), ("--ramp", ramp[1]))
    else:
        checks = (("--speed", speed),)
    for name, value in checks + (("--duration", duration), ("--every", every)):
        if not (np.isfinite(value) and value > 0):
            raise RequestError(f"{name}: expected a positive number, got {value!r}")
    for name, value in (("--rtol", rtol), ("--atol", atol)):
        if not (np.isfinite(value) and value > 0):
            raise RequestError(f"{name}: expected a positive tolerance, got {value!r}")
    if every > duration:
        raise RequestError(f"--every {every:g} s is longer than the --duration {duration:g} s")
    if duration / every > MAX_OUTPUTS:
        raise RequestError(f"--every {every:g} s over --duration {duration:g} s makes {duration / every:.3g} outputs; "
                           f"at most {MAX_OUTPUTS:.0e} (a longer --every)")
    def distance_at(t, _s=ramp if ramp is not None else float(speed), _d=float(duration)):
        return distance_run(_s, _d, t)

    dae = VehicleDAE(model, linear=linear)
    if track is not None:
        from .track import TrackAlignment, read_alignment

        track = track if isinstance(track, TrackAlignment) else read_alignment(str(track))
        dae.set_track(track)
        lo, hi = dae.track_positions.min(), dae.track_positions.max() + distance_at(float(duration))
        if lo < track.span[0] or hi > track.span[1]:
            raise RequestError(f"--track-alignment {track.source}: the file covers {track.span[0]:g} to "
                               f"{track.span[1]:g} m, the run needs {lo:g} to {hi:g} m (the wheelsets' positions "
                               "plus the distance run): a longer file or a shorter --duration")
    n = dae.n
    q0, v0 = np.zeros(n), np.zeros(n)
    fixed, fixed_rates = [], []
    for key, value in (initial or {}).items():
        rate = key.endswith("'")
        name = key[:-1] if rate else key
        if name not in dae.coordinates:
            from ...model.checks import suggest

            raise RequestError(f"--initial: unknown coordinate {name!r}{suggest(name, dae.coordinates)}")
        k = dae.coordinates.index(name)
        angle = name.rsplit(".", 1)[1] in ("roll", "pitch", "yaw", "spin")
        limit = (1.0 if angle else 0.5) if not rate else (100.0 if angle else 50.0)
        if not (np.isfinite(value) and abs(value) <= limit):
            unit = ("rad" if angle else "m") + ("/s" if rate else "")
            raise RequestError(f"--initial {key}: {value:g} {unit} is beyond a disturbance the model describes "
                               f"(at most {limit:g} {unit})")
        if rate:
            v0[k] = float(value)
            fixed_rates.append(k)
        else:
            q0[k] = float(value)
            fixed.append(k)
    q0 = dae.consistent(q0, fixed)
    if dae.m:       # the rates too: the least change of the rates not given that keeps G v = 0
        g_mat = dae.constraint_jacobian(q0)
        free = np.ones(n, dtype=bool)
        free[fixed_rates] = False
        if free.any():
            v0[free] -= np.linalg.lstsq(g_mat[:, free], g_mat @ v0, rcond=None)[0]
        scale = max(np.abs(g_mat).max(initial=0.0) * np.abs(v0).max(initial=0.0), 1e-300)
        if np.abs(g_mat @ v0).max(initial=0.0) > RATE_TOL * scale:
            raise RequestError("--initial: the rates given move the constraints (a rigid joint or the wheel-rail "
                               "contact forbids them); give fewer, the others follow")
        # what is left (round-off, or the constraints' curvature at q0): the least change of all rates
        v0 -= np.linalg.lstsq(g_mat, g_mat @ v0, rcond=None)[0]
    moved = [c for c, a, b in zip(dae.coordinates, q0, _given(initial, dae.coordinates)) if b is None and abs(a) > 1e-12]
    notes = [f"initial state: {', '.join(moved)} moved onto the constraints"] if moved else []
    u0 = dae.strokes_at_rest(q0)        # the dampers at rest: their strokes follow the initial displacement
    count = int(np.floor(duration / every + 1e-9)) + 1
    times = np.arange(count) * every
    if duration - times[-1] > 1e-9 * duration:     # the run ends at its duration, whatever --every
        times = np.append(times, duration)
        count += 1
    qs, vs = np.empty((count, n)), np.empty((count, n))
    us, lams, res = np.empty((count, dae.s)), np.empty((count, dae.m)), np.empty(count)

    def keep(i, t, q, v, u, lam):
        qs[i], vs[i], us[i], lams[i] = q, v, u, lam
        res[i] = np.abs(dae.constraints(q)).max(initial=0.0)
        if on_output is not None:
            on_output(i, t, q, v, lam, law(t) if callable(law) else law)

    if ramp is None:
        law = float(speed)
    else:
        def law(t, _a=ramp[0], _b=ramp[1], _d=float(duration)):
            return _a + (_b - _a) * min(max(t / _d, 0.0), 1.0)
    integrator = METHODS[solver](dae, law, rtol=rtol, atol=atol, jacobian=jacobian, distance=distance_at)
    steps = integrator.run(times, q0, v0, u0, keep)
    out = SimulationResult(model, float(ramp[1] if ramp else speed), solver, times, qs, vs, us, lams,
                           list(dae.coordinates), steps, res)
    out.ramp = ramp
    out.dae = dae
    out.distance_at = distance_at
    out.notes.extend(notes + dae.beyond_tables())
    if linear or not dae.nonlinearities():
        peak = np.abs(out.q).max(axis=0) if out.q.size else np.zeros(len(out.coordinates))
        grown = [f"{c} {1e3 * peak[k]:.3g} mm" for k, c in enumerate(out.coordinates)
                 if c.endswith(".y") and c.split(".")[0] in {w.name for w in model.wheelsets} and peak[k] > LINEAR_LIMIT]
        if grown:
            why = "--linear" if linear else "no creep saturation, flange or other nonlinear element in the model"
            out.notes.append(f"the forces are linear ({why}) and the wheelsets' lateral motion reached "
                             f"{', '.join(grown)}: beyond the flange clearance of a real wheelset, where nothing in "
                             "this model limits it (a variant with saturation and flanges does)")
    if not dae.compiled and not linear:
        out.notes.append("numba is not installed: the force loops ran as Python, about 15 times slower "
                         "(pip install 'railstab[fast]')")
    return out


#: A wheelset's lateral displacement beyond which a linear run is noted as leaving what it describes, m
#: (about a flange clearance: the bundled nonlinear variants' are 7 and 9.1 mm).
LINEAR_LIMIT = 0.008


def distance_run(speed, duration: float, t: float) -> float:
    """The distance the vehicle has run at time t, m: V t at a constant ``speed``, or
    V1 t + (V2 - V1) t^2 / (2 T) on a ramp (V1, V2) over the ``duration`` T."""
    if isinstance(speed, (tuple, list)):
        if t > duration:            # past the ramp: on at V2
            return 0.5 * (speed[0] + speed[1]) * duration + speed[1] * (t - duration)
        t = max(t, 0.0)
        return speed[0] * t + (speed[1] - speed[0]) * t * t / (2 * duration)
    return speed * t


def _given(initial, coordinates) -> list:
    """Per coordinate, its initial displacement as given, or None."""
    given = {k: v for k, v in (initial or {}).items() if not k.endswith("'")}
    return [given.get(c) for c in coordinates]
