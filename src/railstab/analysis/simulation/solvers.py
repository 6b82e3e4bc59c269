"""Integrators of the vehicle DAE: a base class with a stated contract and a method table.

Contract of a :class:`Integrator` (as SciPy's ``integrate._ivp`` solvers have one):

* it is built on a :class:`~railstab.analysis.simulation.system.VehicleDAE`, a speed (m/s, or
  a function of time for a ramp: the creep forces follow it, the vehicle's longitudinal
  inertia does not), tolerances (``rtol``, ``atol`` in the coordinates' units) and the
  distance run as a function of time (where the wheelsets meet a track irregularity);
* :meth:`Integrator.run` ``(times, q0, v0, u0, on_output)`` integrates from ``times[0]`` and
  reports the state at every output time to ``on_output(i, t, q, v, u, lam)`` as soon as it is
  reached (so that a long run can be written as it goes and stopped cleanly); it returns the
  number of steps;
* the constraints g(q) = 0 hold at every output to the tolerance, and the constraint residual
  is the caller's to measure;
* with ``drive = (k, d)`` a drive holds the rate of coordinate k at its initial value: a
  generalized force d sigma (d a direction in q, sigma algebraic) with the velocity condition
  q_k' = const (the bifurcation analysis holds the rolling speed so: d = M w, a force on every
  body proportional to its inertia along the rolling mode w).

Methods (:data:`METHODS`):

* ``ida`` -- SUNDIALS IDA (variable-order BDF, scikit-sundae) on the DAE with the constraints
  kept, in the stabilized index-2 form of Gear, Gupta and Leimkuhler (1985):

      q' = v - G(q)^T mu,   M v' + f(q, v) - G_s u + G(q)^T lambda = 0,   u' = (k / c)(D q - u),
      g(q) = 0,   G(q) v = 0

  (mu and lambda algebraic; mu vanishes on the exact solution and keeps the positions on the
  constraints, so they do not drift).  The Newton matrix is the element-assembled Jacobian of
  the reference state (M, B + F, C + K, L of the linear analysis; ``jacobian="reference"``) or
  IDA's finite differences (``jacobian="fd"``).
* ``radau`` -- SciPy's Radau IIA (order 5) on the ODE of the accelerations, the multipliers
  eliminated through [M G^T; G 0] [q''; lambda] = [-f + G_s u; -G' q' - 2 a G q' - a^2 g]
  (Baumgarte's stabilization, a = :data:`BAUMGARTE` 1/s): an independent method and
  formulation, the reference the tests compare IDA with.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ...errors import RequestError

__all__ = ["Integrator", "IDAIntegrator", "RadauIntegrator", "METHODS", "BAUMGARTE", "MAX_STEPS"]

#: Baumgarte's stabilization rate of the Radau method, 1/s.
BAUMGARTE = 20.0
#: The most internal steps between two outputs: beyond, the run is refused (the step has collapsed).
MAX_STEPS = 100000


class Integrator:
    """Base class: see the module's contract."""

    name = ""

    def __init__(self, dae, speed, rtol: float = 1e-8, atol: float = 1e-10, max_step: float = 0.0,
                 jacobian: str = "reference", distance=None, drive=None):
        self.dae = dae
        #: (k, d): the drive holding q_k' (see the module), or None.
        self.drive = None if drive is None else (int(drive[0]), np.asarray(drive[1], dtype=float))
        self.speed_at = speed if callable(speed) else (lambda t, _v=float(speed): _v)
        #: The distance run at time t, m (where the wheelsets meet a track irregularity).
        self.distance_at = distance if distance is not None else (lambda t: 0.0)
        self.rtol, self.atol, self.max_step, self.jacobian = rtol, atol, max_step, jacobian

    def accelerations(self, q, v, u, baumgarte: float = 0.0, t: float = 0.0):
        """q'' and lambda from the saddle system at (q, v, u) and time t (with Baumgarte's terms)."""
        dae = self.dae
        rhs = -(dae.forces(q, v, self.speed_at(t), self.distance_at(t)) + dae.internal_forces(q, u))
        if not dae.m and self.drive is None:
            return sla.solve(dae.mass, rhs, assume_a="pos"), np.zeros(0)
        n, m = dae.n, dae.m
        if m:
            g_mat = dae.constraint_jacobian(q)
            h = 1e-6
            scale = max(np.abs(v).max(initial=0.0), 1e-300)
            # G' q' by a central difference of G along q' (0 for the linear constraints)
            gdot_v = (dae.constraint_jacobian(q + h * v / scale) - dae.constraint_jacobian(q - h * v / scale)) @ v \
                * (scale / (2 * h)) if scale > 1e-300 and not dae.linear else np.zeros(m)
            target = -gdot_v
            if baumgarte:
                target = target - 2 * baumgarte * (g_mat @ v) - baumgarte ** 2 * dae.constraints(q)
        else:                   # the drive alone: [M d; e_k 0] [q''; sigma] = [rhs; 0]
            g_mat, target = np.zeros((0, n)), np.zeros(0)
        extra = 0 if self.drive is None else 1
        saddle = np.zeros((n + m + extra, n + m + extra))
        saddle[:n, :n], saddle[:n, n:n + m], saddle[n:n + m, :n] = dae.mass, g_mat.T, g_mat
        b = np.concatenate([rhs, target])
        if extra:
            k, d = self.drive
            saddle[:n, n + m], saddle[n + m, k] = d, 1.0
            b = np.concatenate([b, [0.0]])
        sol = np.linalg.solve(saddle, b)
        if extra:
            #: sigma of the drive at the last call (N, per unit of d).
            self.drive_force = float(sol[n + m])
        return sol[:n], sol[n:n + m]

    def run(self, times, q0, v0, u0, on_output) -> int:
        raise NotImplementedError


class IDAIntegrator(Integrator):
    """SUNDIALS IDA on the stabilized index-2 DAE (see the module)."""

    name = "ida"

    def run(self, times, q0, v0, u0, on_output) -> int:
        try:
            from sksundae.ida import IDA
        except ImportError:
            raise RequestError("--solver ida needs scikit-sundae (pip install 'railstab[simulation]'); "
                               "--solver radau needs nothing more") from None
        dae, speed_at, distance_at = self.dae, self.speed_at, self.distance_at
        n, s, m = dae.n, dae.s, dae.m
        iq, iv, iu = slice(0, n), slice(n, 2 * n), slice(2 * n, 2 * n + s)
        il, im = slice(2 * n + s, 2 * n + s + m), slice(2 * n + s + m, 2 * n + s + 2 * m)
        driven = self.drive is not None
        size = 2 * n + s + 2 * m + driven
        mass = dae.mass
        if driven:              # sigma, the drive's force, last; q_k' held at its initial value
            isig = size - 1
            k_drive, d_drive = self.drive
            v_drive = float(v0[k_drive])

        def residual(t, y, yp, res):
            q, v, u, lam, mu = y[iq], y[iv], y[iu], y[il], y[im]
            force, g, g_mat = dae.evaluate(q, v, u, speed_at(t), distance_at(t))
            res[iv] = mass @ yp[iv] + force
            if driven:
                res[iv] += d_drive * y[isig]
                res[isig] = v[k_drive] - v_drive
            if m:
                res[iq] = yp[iq] - v + g_mat.T @ mu
                res[iv] += g_mat.T @ lam
                res[il] = g
                res[im] = g_mat @ v
            else:
                res[iq] = yp[iq] - v
            if s:
                res[iu] = yp[iu] - dae.internal_rates(q, u)

        options = dict(rtol=self.rtol, atol=self._atol(size, n, s, m), algebraic_idx=list(range(2 * n + s, size)) or None,
                       max_num_steps=100000, max_step=self.max_step)
        if self.jacobian == "reference":
            sm = dae.matrices
            stiff = sm.stiffness + sm.creep_stiffness
            internal = sm.internal

            def jac(t, y, yp, res, cj, jj):
                jj[:, :] = 0.0
                jj[iq, iq] = cj * np.eye(n)
                jj[iq, iv] = -np.eye(n)
                jj[iv, iq] = stiff
                jj[iv, iv] = sm.damping + sm.creep_damping / speed_at(t) + cj * mass
                if m:           # the constraints' own Jacobian at q (exact and cheap)
                    g_now = dae.constraint_jacobian(y[iq])
                    jj[iq, im] = g_now.T
                    jj[iv, il] = g_now.T
                    jj[il, iq] = g_now
                    jj[im, iv] = g_now
                if s:
                    jj[iv, iu] = -internal.coupling()
                    jj[iu, iq] = -internal.rates()
                    jj[iu, iu] = np.diag(internal.decay() + cj)
                if driven:
                    jj[iv, isig] = d_drive
                    jj[isig, n + k_drive] = 1.0
            options["jacfn"] = jac
        elif self.jacobian != "fd":
            raise RequestError(f"--jacobian: expected reference or fd, got {self.jacobian!r}")
        y0 = np.zeros(size)
        yp0 = np.zeros(size)
        y0[iq], y0[iv], y0[iu] = q0, v0, u0
        acc, lam0 = self.accelerations(q0, v0, u0, t=float(times[0]))
        y0[il] = lam0
        if driven:
            y0[isig] = self.drive_force
        yp0[iq], yp0[iv] = v0, acc
        if s:
            yp0[iu] = dae.internal_rates(q0, u0)
        solver = IDA(residual, **options)
        solver.init_step(float(times[0]), y0, yp0)
        on_output(0, float(times[0]), q0, v0, u0, lam0)
        steps = 0
        for i, t in enumerate(times[1:], start=1):
            t = float(t)
            taken = 0
            while True:           # one internal step at a time, never past the output time
                out = solver.step(t, method="onestep", tstop=t)
                now = float(np.ravel(out.t)[0])
                if not out.success:
                    raise RequestError(f"the IDA integrator stopped at t = {now:.6g} s: {out.message}")
                steps += 1
                taken += 1
                if now >= t * (1 - 1e-15):
                    break
                if taken > MAX_STEPS:
                    raise RequestError(f"the IDA integrator took {MAX_STEPS} steps from t = {times[i - 1]:.6g} s "
                                       f"without reaching {t:.6g} s (it stands at {now:.6g} s): the motion is beyond "
                                       "what the model describes (a disturbance too large?) or the tolerances too tight")
            y = np.ravel(out.y)
            q, v, u = y[iq], y[iv], y[iu]
            # the multipliers of the state reached (IDA keeps them out of its error test in effect)
            on_output(i, t, q, v, u, self.accelerations(q, v, u, t=t)[1] if m else y[il])
        return steps

    def _atol(self, size, n, s, m):
        atol = np.full(size, self.atol)
        atol[2 * n + s:] = 1e3      # the multipliers (N) and mu are out of the error test in effect
        return atol


class RadauIntegrator(Integrator):
    """SciPy's Radau on the accelerations' ODE with Baumgarte's stabilization (see the module)."""

    name = "radau"

    def run(self, times, q0, v0, u0, on_output) -> int:
        from scipy.integrate import Radau

        dae = self.dae
        n = dae.n

        def rhs(t, x):
            q, v, u = x[:n], x[n:2 * n], x[2 * n:]
            acc, _ = self.accelerations(q, v, u, BAUMGARTE if dae.m else 0.0, t)
            return np.concatenate([v, acc, dae.internal_rates(q, u)])

        def emit(i, t, x):
            q, v, u = x[:n], x[n:2 * n], x[2 * n:]
            _, lam = self.accelerations(q, v, u, t=float(t))
            on_output(i, float(t), q, v, u, lam)

        x0 = np.concatenate([q0, v0, u0])
        times = np.asarray(times, dtype=float)
        kw = {} if not self.max_step else {"max_step": self.max_step}
        solver = Radau(rhs, float(times[0]), x0, float(times[-1]), rtol=self.rtol, atol=self.atol, **kw)
        emit(0, times[0], x0)
        nxt, steps, taken = 1, 0, 0
        while nxt < times.size:          # step by step, each output as soon as a step passes it
            message = solver.step()
            steps += 1
            taken += 1
            if solver.status == "failed":
                raise RequestError(f"the Radau integrator stopped at t = {solver.t:.6g} s: {message}")
            if nxt < times.size and times[nxt] <= solver.t:
                dense = solver.dense_output()
                while nxt < times.size and times[nxt] <= solver.t:
                    emit(nxt, times[nxt], dense(times[nxt]) if times[nxt] < solver.t else solver.y)
                    nxt += 1
                taken = 0
            if taken > MAX_STEPS:
                raise RequestError(f"the Radau integrator took {MAX_STEPS} steps without reaching the next output "
                                   f"(t = {solver.t:.6g} s)")
            if solver.status == "finished" and nxt < times.size:
                for k in range(nxt, times.size):
                    emit(k, times[k], solver.y)
                break
        return steps


#: The integrators by name.
METHODS = {"ida": IDAIntegrator, "radau": RadauIntegrator}
