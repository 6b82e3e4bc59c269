"""Vector fields and their flows: what the shooting, the continuation and the Hopf analysis work on.

Contract of a field (as :class:`OdeField` and :class:`VehicleField` state it):

* ``size`` -- the number of states n; ``names`` -- a name per state;
* ``rhs(x, p)`` -- x' = F(x, p) at the parameter p (the speed, m/s, for a vehicle);
* ``flow(x0, period, p, outputs=None)`` -- the state after ``period`` from ``x0`` (and, with
  ``outputs`` times, the states there, (len(outputs), n)); accurate to the field's tolerances;
* ``flows(starts, period, p)`` -- the states after ``period`` from each of ``starts`` (the
  columns of a monodromy matrix: a vehicle shares them among worker processes);
* ``equilibrium(p)`` -- the steady state whose Hopf bifurcation the branch starts at;
* ``smooth`` -- whether F is three times differentiable at the equilibrium (the first Lyapunov
  coefficient needs it); ``rough`` says why not.
"""

from __future__ import annotations

import numpy as np

from ...errors import RequestError

__all__ = ["OdeField", "VehicleField"]


class OdeField:
    """A plain ODE x' = F(x, p), integrated by SciPy's DOP853 (the normal forms of the tests).

    Parameters
    ----------
    rhs : callable
        ``rhs(x, p) -> ndarray (n,)``.
    size : int
    rtol, atol : float
        The integrator's tolerances.
    names : list of str, optional
    """

    smooth, rough = True, ""

    def __init__(self, rhs, size: int, rtol: float = 1e-12, atol: float = 1e-14, names=None):
        self._rhs, self.size, self.rtol, self.atol = rhs, size, rtol, atol
        self.names = list(names) if names else [f"x{k}" for k in range(size)]
        self.evaluations = 0

    def rhs(self, x, p):
        return np.asarray(self._rhs(x, p), dtype=float)

    def flows(self, starts, period, p):
        return [self.flow(x, period, p) for x in starts]

    def equilibrium(self, p) -> np.ndarray:
        return np.zeros(self.size)

    def flow(self, x0, period, p, outputs=None):
        from scipy.integrate import solve_ivp

        self.evaluations += 1
        sol = solve_ivp(lambda t, x: self.rhs(x, p), (0.0, period), np.asarray(x0, dtype=float), method="DOP853",
                        rtol=self.rtol, atol=self.atol, dense_output=outputs is not None)
        if not sol.success:
            raise RequestError(f"the integration failed: {sol.message}")
        return sol.y[:, -1] if outputs is None else (sol.y[:, -1], sol.sol(np.asarray(outputs)).T)


class VehicleField:
    """The equations of motion of a vehicle as a first-order ODE in x = (q_i, q_i', u) at the speed p:

        M q'' + f(q, q', p) - G_s u + G(q)^T lambda = 0,   g(q) = 0,   u' = (k / c) (r(q) - u)

    (:class:`~railstab.analysis.simulation.system.VehicleDAE`); flows by SUNDIALS IDA (the
    simulation's integrator, on all the coordinates).

    * Symmetries are pinned: the wheelsets' spin angles and, where the model has it, the
      translation of the whole vehicle along the track (every body's x by the same amount) --
      no force depends on them (only on their rates), so they would make every orbit one of a
      continuum (a multiplier 1 more, and singular shooting equations).  Each has a coordinate
      held at 0 (the spin; the first body's x) that is left out of x: a state reached by a flow
      is moved back along the symmetry until it is 0.  The amplitude of an x coordinate is then
      relative to that body's.
    * The rolling speed is held: where the vehicle can roll faster along the track with no force
      (every x rate and spin rate along the linear model's neutral direction w: a model with
      longitudinal coordinates and spins), a drive holds the first body's x rate at 0 in every
      flow and in :meth:`rhs` alike -- a force M w sigma on every body in proportion to its
      inertia along w, sigma whatever keeps that rate (the integrators' ``drive``); the linear
      neutral mode would otherwise make the shooting equations singular.
    * A model with constraints moves on the manifold g(q) = 0, G(q) q' = 0, which the shooting's
      perturbations must not leave.  Its states are given in *independent coordinates* q_i: the
      others, q_d, are those whose columns of G at the reference state are the best-conditioned
      basis of its rank (QR with column pivoting; the ``independent`` coordinates asked for
      excluded from q_d), and they follow from q_i by Newton on g(q_i, q_d) = 0 and from
      q_i' by G_d q_d' = -G_i q_i'.  The chart is exact both ways: a state reached by a flow is
      read back by taking its q_i (coordinate partitioning, Wehage and Haug 1982).  The user
      never chooses these coordinates; they exist only inside the shooting.

    Parameters
    ----------
    model : Model
    rtol, atol : float
        IDA's tolerances on the flows.
    workers : int
        Processes sharing the flows of :meth:`flows` (1: none).  Each flow is computed by the
        same code from the same input, so the results do not depend on the number.
    independent : sequence of str
        Coordinates that must be independent (the amplitude coordinate: its value and rate are
        then states of x).

    Raises
    ------
    RequestError
        When the constraints fix a coordinate of ``independent`` (it cannot be a state).
    """

    def __init__(self, model, rtol: float = 1e-9, atol: float = 1e-12, workers: int = 1, independent=()):
        import scipy.linalg as sla

        from ..simulation.system import VehicleDAE

        self.model, self.rtol, self.atol = model, rtol, atol
        self.independent = tuple(independent)
        self.dae = VehicleDAE(model)
        n, s, m = self.dae.n, self.dae.s, self.dae.m
        coords = list(self.dae.coordinates)
        self.n = n
        #: G at the reference state (the partition and the linear prediction of the dependent coordinates).
        self._g0 = self.dae.constraint_jacobian(np.zeros(n)) if m else np.zeros((0, n))
        #: The dependent coordinates (positions in q; none without constraints).
        self.dependent = self._partition(coords, independent) if m else np.zeros(0, dtype=int)
        free = np.setdiff1d(np.arange(n), self.dependent)
        #: The symmetries pinned: (coordinate held at 0, direction t in q) -- the spin angles and,
        #: where the forces and constraints do not depend on it, the whole vehicle's x translation.
        self.symmetries = [(k, np.eye(n)[k]) for k in range(n) if coords[k].endswith(".spin")]
        self.symmetries += self._translation(coords, free)
        pinned = {k for k, _ in self.symmetries}
        #: Positions in q of the coordinates in x (the independent ones but those pinned).
        self.kept = np.array([k for k in free if k not in pinned], dtype=int)
        #: The rolling held: (rate held at 0, direction w in q') -- where the vehicle can roll faster
        #: along the track without any force (the linear model's neutral mode of the x rates and spins).
        self.held = self._rolling(coords, free)
        #: The drive holding the rolling speed in every flow: (the held rate, M w), or None.
        self.drive = (self.held[0][0], self.dae.mass @ self.held[0][1]) if self.held else None
        #: Positions in q' of the rates in x (the independent ones but the held one).
        self.rates = np.array([k for k in free if k not in {j for j, _ in self.held}], dtype=int)
        r = self.kept.size
        self.size = r + self.rates.size + s
        self.names = [coords[k] for k in self.kept] + [coords[k] + "'" for k in self.rates] + \
            (list(self.dae.internal.names) if s else [])
        self._factor = sla.cho_factor(self.dae.mass)
        self.evaluations = 0
        self.workers, self._pool = max(int(workers), 1), None
        self.smooth, self.rough = self._smoothness()

    def _partition(self, coords, independent):
        """The dependent coordinates: a pivoted QR of G at the reference state (``independent`` last)."""
        import scipy.linalg as sla

        g0 = self._g0
        asked = [coords.index(c) for c in independent]
        order = [k for k in range(self.n) if k not in asked]     # candidates for q_d
        sv = np.linalg.svd(g0, compute_uv=False)
        rank = int((sv > 1e-10 * sv[0]).sum()) if sv.size and sv[0] > 0 else 0
        _, rr, piv = sla.qr(g0[:, order], mode="economic", pivoting=True)
        d = np.abs(np.diag(rr))
        if rank and (d.size < rank or d[rank - 1] <= 1e-10 * sv[0]):
            fixed = ", ".join(independent)
            raise RequestError(f"{self.model.source or self.model.name}: the constraints fix {fixed} (with the "
                               "other coordinates they cannot take it up): it cannot be the amplitude coordinate")
        return np.sort(np.array([order[k] for k in piv[:rank]], dtype=int))

    def _translation(self, coords, free):
        """[(pivot, t)] for the longitudinal translation t of every body (all the ".x" coordinates)
        when no force, internal rate or constraint depends on it (tested at random states), else []."""
        xs = [k for k, c in enumerate(coords) if c.endswith(".x")]
        bodies = {c.rsplit(".", 1)[0] for c in coords}
        pivots = [k for k in free if k in xs and coords[k] not in self.independent]
        if not pivots or len(xs) != len(bodies):
            return []
        t = np.zeros(self.n)
        t[xs] = 1.0
        dae, rng = self.dae, np.random.default_rng(1)
        for _ in range(3):
            q, v = 1e-3 * rng.standard_normal(self.n), 1e-2 * rng.standard_normal(self.n)
            u = 1e-3 * rng.standard_normal(self.dae.s)
            f0 = dae.forces(q, v, 10.0) + dae.internal_forces(q, u)
            f1 = dae.forces(q + 0.1 * t, v, 10.0) + dae.internal_forces(q + 0.1 * t, u)
            if np.abs(f1 - f0).max() > 1e-9 * max(np.abs(f0).max(), 1.0):
                return []
            if dae.m and np.abs(dae.constraints(q + 0.1 * t) - dae.constraints(q)).max() > 1e-12:
                return []
            if dae.s and np.abs(dae.internal_rates(q + 0.1 * t, u) - dae.internal_rates(q, u)).max() > \
                    1e-9 * max(np.abs(dae.internal_rates(q, u)).max(), 1.0):
                return []
        return [(pivots[0], t)]

    def _rolling(self, coords, free):
        """[(pivot, w)] for the direction w = t + sum_j c_j e_spin_j (t the translation's rates, the
        same for every x) along which the forces and the constraints' rates do not change at the
        reference state (at two speeds): the vehicle rolling faster; else []."""
        spins = [k for k, c in enumerate(coords) if c.endswith(".spin")]
        translation = [t for k, t in self.symmetries if not coords[k].endswith(".spin")]
        if not translation or not spins:
            return []
        basis = [translation[0]] + [np.eye(self.n)[k] for k in spins]
        sm = self.dae.matrices            # the forces' Jacobian in q' at the reference: B + F / V
        basis = np.array(basis).T
        rows = [(sm.damping + sm.creep_damping / speed) @ basis for speed in (10.0, 30.0)]
        mat = np.vstack(rows + [sm.constraints @ basis * np.abs(rows[0]).max()])
        _, sv, vt = np.linalg.svd(mat)
        if sv[-1] > 1e-9 * sv[0] or abs(vt[-1, 0]) < 1e-6:
            return []
        w = basis @ vt[-1]
        pivot = next(k for k, _ in self.symmetries if not coords[k].endswith(".spin"))
        return [(pivot, w / w[pivot])]

    def nonlinearities(self) -> list[str]:
        """What makes the forces nonlinear beyond the finite rotations
        (:meth:`~railstab.analysis.simulation.system.VehicleDAE.nonlinearities`)."""
        return self.dae.nonlinearities()

    def _smoothness(self):
        from ...mechanics.contact.wheelrail import Polach, ShenHedrickElkins

        why = []
        for law in self.dae.contacts.contacts:
            creep = law.law
            if isinstance(creep, Polach):
                if creep.friction_ratio != 1.0 and creep.friction_decay != 0.0:
                    why.append(f"{law.wheelset.name}: Polach's friction falls with |slip| (a cusp at zero)")
            elif isinstance(creep, ShenHedrickElkins):
                why.append(f"{law.wheelset.name}: Shen-Hedrick-Elkins has a term F |F| (not twice differentiable "
                           "at zero creepage; Polach's law is smooth)")
            if law.table is not None:
                why.append(f"{law.wheelset.name}: its contact table is piecewise linear")
        if self.dae.connections.tables:
            why.append("a tabulated spring is piecewise linear")
        return not why, "; ".join(why)

    def split(self, x):
        """(q, q', u) of a state x: the spin angles 0, the dependent coordinates on the constraints."""
        n, r, f = self.n, self.kept.size, self.rates.size
        q = np.zeros(n)
        v = np.zeros(n)
        q[self.kept] = x[:r]
        v[self.rates] = x[r:r + f]
        if self.dependent.size:
            q = self._positions(q)
            g = self.dae.constraint_jacobian(q)
            d = self.dependent
            v[d] = np.linalg.lstsq(g[:, d], -(g[:, self.rates] @ v[self.rates]), rcond=None)[0]
        return q, v, x[r + f:]

    def _positions(self, q):
        """q with its dependent coordinates moved onto g(q) = 0 (Newton from the linear prediction)."""
        d = self.dependent
        g0 = self._g0
        q = q.copy()
        q[d] = np.linalg.lstsq(g0[:, d], -(g0 @ q), rcond=None)[0]   # exact for linear constraints
        size = max(np.abs(q).max(initial=0.0), 1e-3)
        for _ in range(25):
            g = self.dae.constraints(q)
            step = np.linalg.lstsq(self.dae.constraint_jacobian(q)[:, d], -g, rcond=None)[0]
            q[d] += step
            if np.abs(step).max(initial=0.0) <= 1e-15 * size:
                break
        if np.abs(self.dae.constraints(q)).max(initial=0.0) > 1e-10 * size:
            raise RequestError("the orbit left the region where the vehicle's independent coordinates describe it "
                               "(its constraints cannot be met: a disturbance or an amplitude too large?)")
        return q

    def state(self, q, v, u):
        """x of a state (q, q', u) on the constraints (the chart's inverse: q_i, q_i', u, the
        symmetries' coordinates brought back to 0 along their directions first)."""
        q, v = np.array(q, dtype=float), np.array(v, dtype=float)
        for k, t in self.symmetries:
            q -= q[k] * t
        for k, w in self.held:
            v -= v[k] * w
        return np.concatenate([q[self.kept], v[self.rates], u])

    def rhs(self, x, p):
        import scipy.linalg as sla

        q, v, u = self.split(x)
        if self.dependent.size or self.held:
            from ..simulation.solvers import Integrator

            acc = Integrator(self.dae, p, drive=self.drive).accelerations(q, v, u)[0]
        else:
            acc = -sla.cho_solve(self._factor, self.dae.forces(q, v, p) + self.dae.internal_forces(q, u))
        rates = self.dae.internal_rates(q, u) if self.dae.s else np.zeros(0)
        moving = v.copy()               # the positions' rates in the chart: relative to the pinned ones'
        for k, t in self.symmetries:
            moving -= v[k] * t
        return np.concatenate([moving[self.kept], acc[self.rates], rates])

    def equilibrium(self, p) -> np.ndarray:
        return np.zeros(self.size)

    def flows(self, starts, period, p):
        """The flows from each of ``starts``, shared among :attr:`workers` processes."""
        starts = [np.asarray(x, dtype=float) for x in starts]
        if self.workers == 1 or len(starts) < 2 * self.workers:
            return [self.flow(x, period, p) for x in starts]
        if self._pool is None:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=mp.get_context("spawn"),
                                             initializer=_start_worker, initargs=(self.model, self.rtol, self.atol,
                                                                                    self.independent))
        chunks = [starts[k::self.workers] for k in range(self.workers)]
        from concurrent.futures.process import BrokenProcessPool

        try:
            parts = list(self._pool.map(_worker_flows, [(c, float(period), float(p)) for c in chunks]))
        except BrokenProcessPool:
            self._pool = None
            raise RequestError("--workers: the worker processes stopped (they are spawned and import the calling "
                               "script: from Python, call from a file with an `if __name__ == \"__main__\":` guard; "
                               "--workers 1 needs none)") from None
        self.evaluations += len(starts)
        out = [None] * len(starts)
        for k, part in enumerate(parts):
            out[k::self.workers] = part
        return out

    def close(self) -> None:
        """Stop the worker processes (if any)."""
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None

    def flow(self, x0, period, p, outputs=None):
        from ..simulation.solvers import IDAIntegrator

        if not (p > 0 and period > 0):
            raise RequestError(f"a flow at the speed {p:.4g} m/s over {period:.4g} s: outside the branch's region")
        self.evaluations += 1
        times = np.array([0.0, period]) if outputs is None else np.union1d(np.asarray(outputs, dtype=float),
                                                                           [0.0, period])
        states = np.empty((times.size, self.size))

        def keep(i, t, q, v, u, lam):
            states[i] = self.state(q, v, u)

        IDAIntegrator(self.dae, float(p), rtol=self.rtol, atol=self.atol, drive=self.drive).run(
            times, *self.split(np.asarray(x0)), keep)
        if outputs is None:
            return states[-1]
        pick = np.searchsorted(times, outputs)
        return states[-1], states[pick]


#: The field of a worker process (:meth:`VehicleField.flows`).
_WORKER = None


def _start_worker(model, rtol, atol, independent):
    global _WORKER
    _WORKER = VehicleField(model, rtol, atol, independent=independent)


def _worker_flows(job):
    starts, period, p = job
    return [_WORKER.flow(x, period, p) for x in starts]
