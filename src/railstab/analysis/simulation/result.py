"""The result of a simulation: arrays over time, a summary, a plot and a table."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["SimulationResult"]


@dataclass
class SimulationResult:
    """A simulated run.

    Attributes
    ----------
    model : Model
    speed : float
        m/s.
    solver : str
    t : ndarray (T,)
        s.
    q, v : ndarray (T, n)
        Coordinates (m, rad) and their rates.
    u : ndarray (T, s)
        Internal states (series dampers' strokes).
    multipliers : ndarray (T, m)
        lambda (N).
    coordinates : list of str
    steps : int
        Internal steps of the integrator.
    constraint_residual : ndarray (T,)
        max |g(q)| at each output, m.
    """

    model: object
    speed: float
    solver: str
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    multipliers: np.ndarray
    coordinates: list
    steps: int
    constraint_residual: np.ndarray
    notes: list = field(default_factory=list)
    #: (V1, V2) of a speed ramp, else None (``speed`` is then V2).
    ramp: tuple | None = None
    dae: object = field(default=None, repr=False)

    def speeds(self) -> np.ndarray:
        """The speed at every output, m/s."""
        if self.ramp is None:
            return np.full(self.t.size, self.speed)
        frac = (self.t - self.t[0]) / max(self.t[-1] - self.t[0], 1e-300)
        return self.ramp[0] + (self.ramp[1] - self.ramp[0]) * frac

    def distances(self) -> np.ndarray:
        """The distance run at every output, m (the vehicle's reference point; 0 at t = 0)."""
        from .run import distance_run

        at = getattr(self, "distance_at", None)
        if at is not None:
            return np.array([at(t) for t in self.t])
        speed = self.ramp if self.ramp is not None else self.speed
        return np.array([distance_run(speed, float(self.t[-1] - self.t[0]), t - self.t[0]) for t in self.t])

    def guiding_forces(self) -> dict:
        """The lateral force of each wheelset on the track (positive to the left), N, at every
        output (:meth:`railstab.analysis.simulation.system.VehicleDAE.guiding_forces`),
        ``{WHEELSET: (T,)}``."""
        speeds, distances = self.speeds(), self.distances()
        rows = [self.dae.guiding_forces(self.q[i], self.v[i], self.multipliers[i], speeds[i], distances[i])
                for i in range(self.t.size)]
        return {name: np.array([r[name] for r in rows]) for name in (rows[0] if rows else {})}
    def __repr__(self) -> str:
        return (f"SimulationResult({self.model.name!r}, V={self.speed:.4g} m/s, {self.solver}, "
                f"t=0..{self.t[-1]:.4g} s, {self.t.size} outputs, {self.steps} steps)")

    def _repr_html_(self) -> str:
        from ...display import html_table

        amp = self.final_amplitude()
        rows = [(c, f"{a:.4g}") for c, a in amp.items() if a > 0]
        return html_table(repr(self), ("coordinate", "final half peak-to-peak (m or rad)"), rows)

    def coordinate(self, name: str) -> np.ndarray:
        """The time history of one coordinate (``"ws1.y"``)."""
        return self.q[:, self.coordinates.index(name)]

    def final_amplitude(self, window: float | None = None) -> dict:
        """Per coordinate, half the peak-to-peak range over the last ``window`` s (default: the last
        fifth of the run), m or rad."""
        window = window if window is not None else 0.2 * (self.t[-1] - self.t[0])
        last = self.t >= self.t[-1] - window
        part = self.q[last]
        return {c: float(0.5 * (part[:, k].max() - part[:, k].min())) for k, c in enumerate(self.coordinates)}

    def to_dict(self) -> dict:
        from .detect import hunting

        head = {"model": self.model.name, "variant": self.model.variant}
        head.update({"ramp": list(self.ramp)} if self.ramp else {"speed": float(self.speed)})
        return {**head,
                "duration": float(self.t[-1] - self.t[0]), "solver": self.solver, "steps": int(self.steps),
                "max_constraint_residual": float(self.constraint_residual.max(initial=0.0)),
                "final_amplitude": self.final_amplitude(), "hunting": hunting(self), "output": None,
                "notes": list(self.notes)}

    def instability(self, limit: float, window_length: float, centre_hz: float | None = None) -> dict:
        """The instability criterion on the sum of the guiding forces of every wheelset: its sliding
        r.m.s. band-passed about f0 (default: the hunting frequency found) over ``window_length`` m of
        track, against ``limit`` (N), both the user's (:func:`~railstab.analysis.simulation.detect.sliding_rms_criterion`).

        Returns
        -------
        dict
            ``{"limit", "window_length", "centre_hz", "max_rms": {WHEELSET: N}, "exceeded"}``.
        """
        from .detect import hunting, sliding_rms_criterion

        f0 = centre_hz if centre_hz is not None else hunting(self)["frequency_hz"]
        if not f0:
            raise ValueError("no hunting frequency to centre the band on: give one")
        window = window_length / float(np.mean(self.speeds()))
        peaks = {}
        for name, force in self.guiding_forces().items():
            rms = sliding_rms_criterion(self.t, force, f0, window)
            peaks[name] = float(np.nanmax(rms))
        return {"limit": float(limit), "window_length": float(window_length), "centre_hz": float(f0),
                "max_rms": peaks, "exceeded": any(v > limit for v in peaks.values())}

    def accelerations(self) -> np.ndarray:
        """q'' at every output (T, n), m/s^2 and rad/s^2: M q'' = -f(q, q', V) + G_s u - G(q)^T lambda
        with the multipliers of the output (the equations of motion solved for the accelerations)."""
        import scipy.linalg as sla

        dae = self.dae
        factor = sla.cho_factor(dae.mass)
        speeds, distances = self.speeds(), self.distances()
        out = np.empty_like(self.q)
        for i in range(self.t.size):
            q, v, u = self.q[i], self.v[i], self.u[i]
            rhs = -(dae.forces(q, v, speeds[i], distances[i]) + dae.internal_forces(q, u))
            if dae.m:
                rhs -= dae.constraint_jacobian(q).T @ self.multipliers[i]
            out[i] = sla.cho_solve(factor, rhs)
        return out

    def frame_acceleration(self, coordinate: str, limit: float, window_length: float,
                           centre_hz: float | None = None) -> dict:
        """The instability criterion on a lateral acceleration (EN 14363's bogie frame): the sliding
        r.m.s. of the coordinate's acceleration band-passed about f0 (default: the hunting frequency
        found) over ``window_length`` m of track, against ``limit`` (m/s^2), both the user's (the
        standard's values are not in railstab's references).

        Returns
        -------
        dict
            ``{"coordinate", "limit", "window_length", "centre_hz", "max_rms", "exceeded"}``.
        """
        from .detect import hunting, sliding_rms_criterion

        if coordinate not in self.coordinates:
            from ...model.checks import suggest

            raise ValueError(f"unknown coordinate {coordinate!r}{suggest(coordinate, self.coordinates)}")
        f0 = centre_hz if centre_hz is not None else hunting(self)["frequency_hz"]
        if not f0:
            raise ValueError("no hunting frequency to centre the band on: give one")
        window = window_length / float(np.mean(self.speeds()))
        acc = self.accelerations()[:, self.coordinates.index(coordinate)]
        peak = float(np.nanmax(sliding_rms_criterion(self.t, acc, f0, window)))
        return {"coordinate": coordinate, "limit": float(limit), "window_length": float(window_length),
                "centre_hz": float(f0), "max_rms": peak, "exceeded": peak > limit}

    def to_frame(self):
        """A pandas DataFrame (t and every coordinate)."""
        from ...display import frame

        return frame([{"t": t, **dict(zip(self.coordinates, q))} for t, q in zip(self.t.tolist(), self.q.tolist())],
                     columns=["t"] + list(self.coordinates))

    def plot(self, coordinates=None, ax=None):
        """The time histories of ``coordinates`` (default: every lateral displacement ``.y``), matplotlib axes."""
        import matplotlib.pyplot as plt

        names = list(coordinates) if coordinates else [c for c in self.coordinates if c.endswith(".y")] or \
            self.coordinates[:4]
        if ax is None:
            _, ax = plt.subplots(figsize=(7, 4))
        for name in names:
            ax.plot(self.t, self.coordinate(name) * 1e3, label=name)      # mm or mrad
        ax.set_xlabel("t (s)")
        ax.set_ylabel("displacement (mm, mrad)")
        ax.set_title(f"{self.model.name} at {self.speed * 3.6:.1f} km/h ({self.solver})", fontsize=10)
        ax.legend(fontsize=8)
        return ax.figure
