"""The nonlinear equations of motion of a model as a DAE, from the same element laws as the
linear analysis.

    M q'' + f(q, q', V) - G_s u + G(q)^T lambda = 0,      c u' = k (D q - u),      g(q) = 0

f is the sum of the element laws' forces (:meth:`railstab.mechanics.assembly.CompiledSystem.forces`:
finite rotations, kinematic creepages) plus, for a model with weight, the static preloads
of the springs acting along their exact kinematics, J(q)^T F_s, so that the reference state
is at rest (the weights balanced by the preloads and the static multipliers); u are the
internal states of series spring-dampers; g the constraints (rigid joints with finite
rotations, generic linear constraints, the wheel-rail contact to second order) and G = dg/dq.
At the reference state the Jacobian of the forces is the linear model's (B + F, C + K; tested).

``linear=True`` takes the linearized forces (B + F) q' + (C + K) q and the constant L instead:
the system whose solution is the matrix exponential of the state matrix.
"""

from __future__ import annotations

import numpy as np

from ...errors import RequestError
from ...mechanics.assembly import compile_vehicle
from ...mechanics.connections import ConnectionBatch
from ...mechanics.laws import ConnectionLaw, Element, NonlinearSuspension, SpringDamper

__all__ = ["VehicleDAE"]


class VehicleDAE:
    """The DAE of a model at a speed: forces, constraints and their Jacobians on (q, q', u).

    Parameters
    ----------
    model : Model
    linear : bool
        The linearized equations (the linear analysis' matrices) instead of the element laws' forces.

    Attributes
    ----------
    n, s, m : int
        Coordinates, internal states, constraint rows.
    coordinates : list of str
    mass : ndarray (n, n)
    """

    def __init__(self, model, linear: bool = False):
        from ...mechanics import kernels

        #: Whether the force loops are compiled (numba installed: :mod:`railstab.mechanics.kernels`).
        self.compiled = kernels.compile_kernels()
        self.model = model
        self.system = compile_vehicle(model)
        self.matrices = self.system.matrices(getattr(model, "source", ""))
        sm = self.matrices
        self.coordinates = list(sm.coordinates)
        self.n = sm.n
        self.mass = sm.mass
        self.linear = linear
        self.internal = sm.internal
        self.s = 0 if sm.internal is None else sm.internal.count
        self.m = sm.constraints.shape[0]
        self._constraint_laws = [(law, len(law.rows())) for law in self.system.laws if law.rows()]
        #: Each constraint law's first row in L (by the law's identity).
        self._constraint_rows = {}
        row = 0
        for law, count in self._constraint_laws:
            self._constraint_rows[id(law)] = row
            row += count
        # the springs' static forces (preloads), acting along their exact kinematics
        self._preloads = []
        st = self.system.statics
        if st is not None:
            for law in self.system.laws:
                if isinstance(law, (SpringDamper, NonlinearSuspension)):
                    f = law.static_forces(st.deflection[law.index])
                    if f.any():
                        self._preloads.append((law, f))
            self._lambda_static = st.multipliers
        else:
            self._lambda_static = np.zeros(self.m)
        self._set_normal_loads(st)
        #: Notes on the contact tables (non-Hertzian shifts), for the run's notes.
        self.table_notes = []
        self._set_contact_tables()
        laws = self.system.laws
        # every connection law in one batch (their rigid directions are the first rows of L, in order);
        # the other laws with forces, and the other constraint laws, one by one
        self.connections = ConnectionBatch([law for law in laws if isinstance(law, ConnectionLaw)], self.n,
                                           {id(law): f for law, f in self._preloads})
        # the wheel-rail forces of every wheelset in one batch
        from ...mechanics.contact.wheelrail import ContactBatch, FlangeContact, GravitationalStiffness, WheelRailContact

        wheel_rail = (WheelRailContact, FlangeContact, GravitationalStiffness)
        self.contacts = ContactBatch([law for law in laws if isinstance(law, WheelRailContact)], self.n,
                                     [law for law in laws if isinstance(law, FlangeContact)],
                                     [law for law in laws if isinstance(law, GravitationalStiffness)])
        self._others = [law for law in laws if not isinstance(law, (ConnectionLaw,) + wheel_rail) and law.index.size
                        and type(law).forces is not Element.forces]
        self.track, self.track_positions = None, None
        self._other_constraints = [(law, count) for law, count in self._constraint_laws
                                   if not isinstance(law, ConnectionLaw)]
        if self.s:
            self._coupling = sm.internal.coupling()
            self._rates = sm.internal.rates()
            self._decay = sm.internal.decay()
            if len(self.connections.series) != self.s:
                raise AssertionError("the series elements' internal states do not match the batch's")

    def _set_contact_tables(self) -> None:
        """Planar wheelsets with contact from profiles roll on their profiles' rolling-radius difference
        delta r(y) (up to the flange contact), not on the linearized lambda y; with ``contact.axle_load``
        W they also take the lateral force of their wheels' normal loads, W dz/dy (z the axle's rise),
        and creep coefficients that follow the Hertz contact across the profiles.  Not with ``linear``."""
        if self.linear:
            return
        from ...mechanics.contact.wheelrail import GravitationalStiffness, WheelRailContact
        from ...model.schema import file_digest, profile_contact_table

        for law in self.system.laws:
            w = getattr(law, "wheelset", None)
            if isinstance(law, WheelRailContact) and w.contact_spec and not w.rigid_contact:
                wheel, rail, incl, gauge, b2b = w.contact_spec
                load = w.axle_load
                t = profile_contact_table(wheel, rail, (file_digest(wheel), file_digest(rail)), incl, gauge, b2b,
                                          w.rolling_radius, None if load is None else 0.5 * load)
                values = np.ones((t["y"].size, 6))
                values[:, 0] = t["delta_r"]
                values[:, 1] = 0.0 if load is None else load * t["rise_slope"]
                if load is not None:
                    values[:, 2:] = t["creep_scales"]
                    if t["non_hertzian"]:
                        self.table_notes.append(f"{w.name}: {t['non_hertzian']} of the contact table's shifts had no "
                                                "Hertz contact (conformal): their creep coefficients are interpolated "
                                                "between the nearest Hertzian shifts")
                law.table = (t["y"], values)
                if load is not None:          # the table's lateral force is the gravitational stiffness's
                    for other in self.system.laws:
                        if isinstance(other, GravitationalStiffness) and other.wheelset is w:
                            other.lateral_in_table = True

    def nonlinearities(self) -> list[str]:
        """What makes the forces nonlinear beyond the finite rotations (a name each): creep
        saturation, flanges, contact tables and constraints, the nonlinear suspension elements."""
        from ...mechanics.contact.wheelrail import FlangeContact, LinearCreep, RigidContact, WheelRailContact


        out = []
        for law in self.system.laws:
            if isinstance(law, WheelRailContact) and (type(law.law) is not LinearCreep or law.table is not None):
                out.append(f"{law.wheelset.name}: " + ("its contact table" if type(law.law) is LinearCreep
                                                       else type(law.law).__name__))
            elif isinstance(law, FlangeContact):
                out.append(f"{law.wheelset.name}: its flanges")
            elif isinstance(law, RigidContact):
                out.append(f"{law.wheelset.name}: its contact geometry")
            elif isinstance(law, NonlinearSuspension):
                out.append(f"{law.connection.name}: its nonlinear elements")
        return out

    def beyond_tables(self) -> list[str]:
        """Notes on the wheelsets whose shift left their contact table (their rolling radii were held at
        the table's ends: a rigid wheel climbs its rail there), and on tables with non-Hertzian shifts."""
        out = list(self.table_notes)
        for law, beyond in zip(self.contacts.contacts, self.contacts.beyond_at):
            if beyond is not None:
                ty = law.table[0]
                out.append(f"{law.wheelset.name}: the shift reached {beyond * 1e3:.3g} mm, beyond its contact table "
                           f"({ty[0] * 1e3:.3g} to {ty[-1] * 1e3:.3g} mm, to the flange contact): the rolling radii "
                           "(and the contact's lateral force and creep coefficients) were held at the table's ends there")
        return out

    def _set_normal_loads(self, statics) -> None:
        """Saturated creep laws without a normal load take the static one (the mean of the wheelset's two)."""
        from ...mechanics.contact.wheelrail import ShenHedrickElkins, WheelRailContact

        normal = statics.normal_forces() if statics is not None else {}
        for law in self.system.laws:
            if isinstance(law, WheelRailContact) and isinstance(law.law, ShenHedrickElkins) and law.law.normal_load is None:
                name = law.wheelset.name
                if law.wheelset.axle_load is not None:        # a planar wheelset on profiles with its load
                    law.law.normal_load = 0.5 * law.wheelset.axle_load
                    continue
                pair = [normal.get(f"{name}.left"), normal.get(f"{name}.right")]
                if None in pair:
                    raise RequestError(f"{law.wheelset.key}.saturation: give normal_load (N), or z and roll so that "
                                       "the static equilibrium gives the wheels' normal loads")
                law.law.normal_load = 0.5 * (pair[0] + pair[1])

    # ----------------------------------------------------------------------- forces
    def set_track(self, alignment) -> None:
        """Run on a lateral track irregularity (:class:`~railstab.analysis.simulation.track.TrackAlignment`):
        each wheelset meets it at its ``position`` plus the distance run.

        Raises
        ------
        RequestError
            For a model without wheelsets, a wheelset without ``position``, a wheelset on contact
            constraints (z and roll: not supported yet), or the linearized equations.
        """
        where = f"--track-alignment {alignment.source}"
        if self.linear:
            raise RequestError(f"{where}: not with --linear (the linearized equations are of the straight track)")
        if not self.contacts.contacts:
            raise RequestError(f"{where}: the model has no wheelsets to meet the track")
        positions = []
        for law in self.contacts.contacts:
            w = law.wheelset
            if w.rigid_contact:
                raise RequestError(f"{where}: {w.key} stands on contact constraints (z and roll): a track "
                                   "irregularity under it is not supported yet (planar wheelsets only)")
            if w.position is None:
                raise RequestError(f"{where}: {w.key}.position is needed: the wheelset's longitudinal position in "
                                   "the vehicle (m, forward positive), where it meets the track")
            positions.append(w.position)
        self.track, self.track_positions = alignment, np.array(positions)

    def track_under(self, distance: float) -> np.ndarray | None:
        """(y_t, y_t') of the track under each wheelset (W, 2) when the vehicle has run ``distance`` (m);
        None on straight track."""
        if self.track is None:
            return None
        return self.track.at(self.track_positions + distance)

    def evaluate(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray, speed: float, distance: float = 0.0):
        """All of the DAE's functions at once: f(q, q', V) - G_s u (n,), g(q) (m,) and G(q) (m, n)
        (the connections' kinematics computed once), the vehicle having run ``distance`` (m; on a
        track irregularity)."""
        if self.linear:
            return self.forces(q, qd, speed) + self.internal_forces(q, u), self.constraints(q), \
                self.constraint_jacobian(q)
        batch = self.connections
        r, rate, jac = batch.motion(q, qd)
        out = batch.generalized(batch.direction_forces(r, rate, u if self.s else None), jac)
        self._add_others(out, q, qd, speed, distance)
        if not self.m:
            return out, np.zeros(0), np.zeros((0, self.n))
        g_rigid, jac_rigid = batch.constraints(r, jac)
        g, jac = self._other_constraint_parts(q)
        return out, np.concatenate([g_rigid, g]), np.vstack([jac_rigid, jac])

    def _add_others(self, out, q, qd, speed, distance=0.0) -> None:
        if self.contacts.contacts:
            out += self.contacts.forces(q, qd, speed, self.track_under(distance))
        for law in self._others:
            np.add.at(out, law.index, law.forces(q[law.index], qd[law.index], speed))

    def _other_constraint_parts(self, q):
        rows = sum(count for _, count in self._other_constraints)
        g, jac = np.zeros(rows), np.zeros((rows, self.n))
        row = 0
        for law, count in self._other_constraints:
            g[row:row + count] = law.residual(q[law.index])
            jac[row:row + count, law.index] = law.constraint_jacobian(q[law.index])
            row += count
        return g, jac

    def forces(self, q: np.ndarray, qd: np.ndarray, speed: float, distance: float = 0.0) -> np.ndarray:
        """f(q, q', V) on the left-hand side, without the internal states' part (n,), N or N m (the vehicle
        having run ``distance``, m, on a track irregularity)."""
        sm = self.matrices
        if self.linear:
            return (sm.damping + sm.creep_damping / speed) @ qd + (sm.stiffness + sm.creep_stiffness) @ q
        out = self.connections.forces(q, qd)
        self._add_others(out, q, qd, speed, distance)
        return out

    def internal_forces(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """-sum_j k_j J_j(q)^T u_j: the series elements' force beyond their springs' (n,), on their exact
        kinematics (the linear equations: -G_s u)."""
        if not self.s:
            return np.zeros(self.n)
        if self.linear:
            return -(self._coupling @ u)
        batch = self.connections
        r, _, jac = batch.motion(q)
        f = np.zeros_like(r)
        cl, dr = np.array(batch.series).T
        f[cl, dr] = -batch.series_stiffness * u
        return batch.generalized(f, jac)

    def internal_rates(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """u' = (k / c) (r(q) - u) (s,), r the exact relative displacement (linear: D q)."""
        if not self.s:
            return np.zeros(0)
        if self.linear:
            return self._rates @ q - self._decay * u
        return self._decay * (self.strokes_at_rest(q) - u)

    def strokes_at_rest(self, q: np.ndarray) -> np.ndarray:
        """The strokes of relaxed dampers at q, u = r(q) (s,)."""
        if not self.s:
            return np.zeros(0)
        if self.linear:
            return self.matrices.internal.rows @ q
        return self.connections.strokes(self.connections.motion(q)[0])

    # ----------------------------------------------------------------------- constraints
    def constraints(self, q: np.ndarray) -> np.ndarray:
        """g(q) (m,)."""
        if self.linear:
            return self.matrices.constraints @ q
        if not self.m:
            return np.zeros(0)
        r, _, jac = self.connections.motion(q)
        return np.concatenate([self.connections.constraints(r, jac)[0], self._other_constraint_parts(q)[0]])

    def constraint_jacobian(self, q: np.ndarray) -> np.ndarray:
        """G(q) = dg/dq (m, n): each constraint law's own (exact) derivative at q."""
        if self.linear or not self.m:
            return self.matrices.constraints
        r, _, jac = self.connections.motion(q)
        return np.vstack([self.connections.constraints(r, jac)[1], self._other_constraint_parts(q)[1]])

    def guiding_forces(self, q: np.ndarray, v: np.ndarray, lam: np.ndarray, speed: float,
                       distance: float = 0.0) -> dict:
        """The lateral force of each wheelset on the track (positive to the left), N: the wheel-rail
        forces' share of its generalized force on y -- its creep forces, its flanges, its
        gravitational stiffness given as numbers (:class:`~railstab.mechanics.contact.wheelrail.ContactBatch`),
        and the lateral part of its contact constraints' forces G^T lambda (the normal forces'
        lateral components).  ``{WHEELSET: N}``."""
        from ...mechanics.contact.wheelrail import RigidContact

        wheel_rail = self.contacts.forces(q, v, speed, self.track_under(distance)) if self.contacts.contacts \
            else np.zeros(self.n)
        out = {}
        for law in self.contacts.contacts:
            w = law.wheelset
            if "y" in w.dofs:
                out[w.name] = float(wheel_rail[law.index[w.dofs.index("y")]])
        rows = self._constraint_rows
        for law in self.system.laws:
            if isinstance(law, RigidContact) and "y" in law.wheelset.dofs:
                start = rows[id(law)]
                f = (law.constraint_jacobian(q[law.index]).T @ lam[start:start + 2])[law.wheelset.dofs.index("y")]
                out[law.wheelset.name] = out.get(law.wheelset.name, 0.0) + float(f)
        return out

    def potential_energy(self, q: np.ndarray) -> float:
        """V(q), J: every linear spring's 1/2 k (r(q) + F_s / k)^2 on the exact kinematics r(q) (F_s its
        static preload, so that the reference state is the loaded equilibrium) and the weights'
        m g z.  Only the linear springs: series springs, bump stops, tabulated springs and the
        wheel-rail contact are not in it (the contact constraints'
        forces are the multipliers')."""
        from ...mechanics.kinematics import DIRECTIONS
        from ...mechanics.laws import Weight

        preload = {id(law): f for law, f in self._preloads}
        energy = 0.0
        for law in self.system.laws:
            if isinstance(law, SpringDamper):
                rel, _ = law.relative_motion(q[law.index])
                f = preload.get(id(law))
                for k, d in enumerate(DIRECTIONS):
                    kd = law.connection.stiffness.get(d, 0.0)
                    if kd and d not in law.connection.rigid:
                        energy += 0.5 * kd * (rel[k] + (0.0 if f is None else f[k] / kd)) ** 2
            elif isinstance(law, Weight):
                energy += float(law.static_load() @ q[law.index])
        return energy

    def static_multipliers(self) -> np.ndarray:
        """lambda at the reference state (the static equilibrium's, 0 without weight)."""
        return self._lambda_static.copy()

    # ----------------------------------------------------------------------- initial state
    def consistent(self, q0: np.ndarray, fixed) -> np.ndarray:
        """q0 moved onto g(q) = 0 by the least change of the coordinates not in ``fixed`` (Newton).

        Raises
        ------
        RequestError
            When the constraints cannot be met with the coordinates given held (an initial state
            that the constraints forbid).
        """
        q = np.array(q0, dtype=float)
        if not self.m:
            return q
        free = np.ones(self.n, dtype=bool)
        free[list(fixed)] = False
        for _ in range(30):
            g = self.constraints(q)
            if np.abs(g).max(initial=0.0) < 1e-13:
                return q
            jac = self.constraint_jacobian(q)[:, free]
            step = np.linalg.lstsq(jac, -g, rcond=None)[0]
            q[free] += step
        if np.abs(self.constraints(q)).max() > 1e-9:
            raise RequestError("--initial: the constraints of the model cannot be met with the coordinates given "
                               "(a rigid joint or the wheel-rail contact holds one of them)")
        return q
