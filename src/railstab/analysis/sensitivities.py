"""Sensitivity of the critical speed to every numeric parameter, by implicit differentiation.

At the critical speed V_c the crossing eigenvalue has Re p(V_c, theta) = 0.  Differentiating,

    dV_c/dtheta = - Re(dp/dtheta) / Re(dp/dV),
    dp/dtheta = w^H (dA/dtheta) v / (w^H v),     dp/dV = w^H A'(V) v / (w^H v)
    (:func:`railstab.linear.eigen.eigenvalue_derivatives` for both),

with v, w the right and left eigenvectors of the projector's state matrix A (whose
coordinates q do not depend on the parameters), A'(V) = dA/dV from the formulation's family,
and dA/dtheta at V_c by central differences of the formulated state matrices (relative step
:data:`STEP`; A is smooth in every parameter).  Elasticities theta / V_c dV_c/dtheta are
reported, ranked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import RailstabError, RequestError
from ..linear.eigen import eig_lr, eigenvalue_derivatives
from ..linear.formulation import formulate
from ..mechanics.assembly import assemble
from ..model import Model, load_model
from .critical import critical_speed

__all__ = ["Sensitivity", "sensitivity", "numeric_parameters", "STEP"]

#: Relative step of the central differences of A with respect to a parameter.
STEP = 1e-5


def numeric_parameters(model: Model) -> dict[str, float]:
    """The model's named parameters that hold a number (SI) or a quantity with units."""
    from ..units import parse_quantity

    out = {}
    for name, raw in model.parameters.items():
        v = raw
        seen = set()
        while isinstance(v, str) and v.strip() in model.parameters and v.strip() not in seen:
            seen.add(v.strip())
            v = model.parameters[v.strip()]
        if isinstance(v, bool):
            continue
        if isinstance(v, (int, float)):
            out[name] = float(v)
        elif isinstance(v, str):
            try:
                out[name] = parse_quantity(v.strip())[0]
            except ValueError:
                continue
    return {k: v for k, v in out.items() if math.isfinite(v)}


def _parameter_derivative(model, name, theta, h, vc, a0) -> np.ndarray:
    """dA/dθ at the critical speed by central differences, or (where the model refuses θ - h, a
    stiffness of 0 say, or θ + h) by the second-order one-sided difference
    (-3 A(θ) + 4 A(θ ± h) - A(θ ± 2h)) / (± 2h)."""
    def at(value):
        return _formulation(model.with_overrides([(name, value)])).state_matrix(vc)

    try:
        return (at(theta + h) - at(theta - h)) / (2 * h)
    except RailstabError as central:
        for sign in (1.0, -1.0):
            try:
                return (-3.0 * a0 + 4.0 * at(theta + sign * h) - at(theta + 2 * sign * h)) / (2 * sign * h)
            except RailstabError:
                continue
        raise central


@dataclass
class Sensitivity:
    """Derivatives of the critical speed (m/s per SI unit) and elasticities, ranked by |elasticity|."""

    model: Model
    critical_speed: float
    label: str
    derivatives: dict[str, float]
    elasticities: dict[str, float]
    values: dict[str, float]
    skipped: dict[str, str]

    def ranked(self) -> list[str]:
        return sorted(self.elasticities, key=lambda k: -abs(self.elasticities[k]))

    def to_dict(self) -> dict:
        return {"model": self.model.name, "variant": self.model.variant, "critical_speed": self.critical_speed,
                "label": self.label,
                "parameters": [{"name": k, "value": self.values[k], "derivative": self.derivatives[k],
                                "elasticity": self.elasticities[k]} for k in self.ranked()],
                "skipped": self.skipped}

    def __repr__(self) -> str:
        from ..display import model_title

        top = self.ranked()[:3]
        return (f"Sensitivity({model_title(self.model)!r}, critical speed {self.critical_speed:.6g} m/s, "
                f"{len(self.derivatives)} parameters; largest elasticities: "
                + ", ".join(f"{n} {self.elasticities[n]:+.3f}" for n in top) + ")")

    def _repr_html_(self) -> str:
        from ..display import html_table

        rows = [(n, f"{self.values[n]:.6g}", f"{self.derivatives[n]:.6g}", f"{self.elasticities[n]:+.4f}")
                for n in self.ranked()]
        return html_table(repr(self), ("parameter", "value (SI)", "dV_c/dθ", "elasticity"), rows)

    def to_frame(self):
        """A pandas DataFrame: one row per parameter (value, derivative, elasticity), ranked."""
        from ..display import frame

        return frame([{"parameter": n, "value": self.values[n], "derivative": self.derivatives[n],
                       "elasticity": self.elasticities[n]} for n in self.ranked()])

    def plot(self, ax=None, count: int = 15):
        """A tornado chart of the elasticities."""
        import matplotlib.pyplot as plt

        names = self.ranked()[:count][::-1]
        vals = [self.elasticities[n] for n in names]
        if ax is None:
            _, ax = plt.subplots(figsize=(7, 0.4 * len(names) + 1.5))
        ax.barh(names, vals, color=["C3" if v < 0 else "C0" for v in vals])
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlabel("elasticity  (θ / V_c) dV_c/dθ")
        ax.set_title(f"{self.model.name}: V_c = {self.critical_speed * 3.6:.1f} km/h", fontsize=10)
        return ax.figure


def _formulation(model: Model):
    return formulate(assemble(model), "projector")


def sensitivity(model: Model | str, vmin, vmax, parameters=None, variant=None, overrides=()) -> Sensitivity:
    """Derivative of the critical speed with respect to each parameter (implicit differentiation).

    Parameters
    ----------
    model : Model or str
    vmin, vmax : float or str
        Range of the critical-speed search.
    parameters : list of str, optional
        Named parameters (default: every numeric one).
    variant : str, optional
        A variant of the model file's ``[variants]`` (when ``model`` is a file or bundled name).
    overrides : iterable of (str, value)
        Key-path or parameter assignments applied after the variant (``"suspension.kx=1 MN/m"``).
    """
    if not isinstance(model, Model):
        model = load_model(model, variant=variant, overrides=overrides)
    crit = critical_speed(model, vmin, vmax)
    if crit.critical is None:
        raise RequestError(f"no critical speed in the range ({crit.status}): nothing to differentiate")
    vc = crit.critical.speed
    form = _formulation(model)
    w, vr, vl = eig_lr(form.state_matrix(vc))
    target = 1j * crit.critical.eigenvalue.imag
    k = int(np.argmin(np.abs(w - target)))
    dpdv = eigenvalue_derivatives(form.derivative(vc), w, vr, vl)[k]
    values = numeric_parameters(model)
    names = list(parameters) if parameters else list(values)
    derivs, elas, skipped = {}, {}, {}
    for name in names:
        if name not in values:
            raise RequestError(f"{name!r} is not a numeric parameter of the model; "
                               f"numeric ones: {', '.join(values) or 'none'}")
        theta = values[name]
        h = STEP * abs(theta) if theta != 0 else STEP
        try:
            da = _parameter_derivative(model, name, theta, h, vc, form.state_matrix(vc))
        except RailstabError as exc:
            skipped[name] = str(exc)
            continue
        dpdt = eigenvalue_derivatives(da, w, vr, vl)[k]
        d = -dpdt.real / dpdv.real
        derivs[name] = float(d)
        elas[name] = float(d * theta / vc)
    return Sensitivity(model=model, critical_speed=vc, label=crit.critical.label, derivatives=derivs,
                       elasticities=elas, values={k: values[k] for k in derivs}, skipped=skipped)
