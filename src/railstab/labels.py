"""Plain-words labels of mode shapes ("wheelset sway and hunting", "bolster yaw").

Each coordinate's amplitude is turned into a displacement so that translations
and rotations compare: a yaw angle is multiplied by a length of its body (the
farthest attachment point of its connections, 1 m if it has none), a wheelset's
yaw by the kinematic length sqrt(r s / lambda) (so that Klingel's kinematic
hunting has equal sway and yaw amplitude), a wheelset's spin by its rolling
radius.  The label names the body groups (bodies sharing a ``label``) whose
largest amplitude is at least :data:`SHARE` of the largest, at most
:data:`MAX_GROUPS` of them, largest first.
"""

from __future__ import annotations

import math

import numpy as np

from .model import GROUND, Model

__all__ = ["coordinate_scales", "mode_label", "dominant_coordinates", "SHARE", "MAX_GROUPS"]

SHARE = 0.4
MAX_GROUPS = 3

_WORDS_BODY = {"x": "longitudinal", "y": "sway", "yaw": "yaw"}
_WORDS_WHEELSET = {"x": "longitudinal", "y": "sway", "spin": "spin", "yaw": "hunting"}
_ORDER = {"y": 0, "yaw": 1, "x": 2, "spin": 3}


def coordinate_scales(model: Model) -> np.ndarray:
    """Length (m) by which each coordinate is multiplied to compare amplitudes."""
    reach: dict[str, float] = {}
    for c in model.connections:
        for body, (px, py) in zip(c.between, c.at):
            if body != GROUND:
                reach[body] = max(reach.get(body, 0.0), math.hypot(px, py))
    scales = []
    for b in model.bodies:
        for d in b.dofs:
            if d in ("x", "y"):
                scales.append(1.0)
            elif d == "spin":
                scales.append(b.rolling_radius)
            elif b.is_wheelset:
                lam = b.conicity
                scales.append(math.sqrt(b.rolling_radius * b.half_contact_distance / lam) if lam > 0
                              else b.half_contact_distance)
            else:
                scales.append(reach.get(b.name) or 1.0)
    return np.array(scales)


def dominant_coordinates(model: Model, shape: np.ndarray, scales: np.ndarray | None = None,
                         share: float = SHARE) -> list[str]:
    """Coordinates whose scaled amplitude is at least ``share`` of the largest, largest first."""
    if scales is None:
        scales = coordinate_scales(model)
    amp = np.abs(shape) * scales
    top = amp.max() if amp.size else 0.0
    if top == 0.0:
        return []
    coords = model.coordinates
    order = np.argsort(-amp, kind="stable")
    return [coords[i] for i in order if amp[i] >= share * top]


def mode_label(model: Model, shape: np.ndarray, scales: np.ndarray | None = None) -> str:
    """A plain label of a mode shape gamma (complex, one entry per coordinate)."""
    if scales is None:
        scales = coordinate_scales(model)
    amp = np.abs(shape) * scales
    top = amp.max() if amp.size else 0.0
    if top == 0.0 or not np.isfinite(top):
        return "no motion"
    groups: dict[str, dict[str, float]] = {}
    wheelset_group: dict[str, bool] = {}
    i = 0
    for b in model.bodies:
        for d in b.dofs:
            lab = b.label_of(d)
            g = groups.setdefault(lab, {})
            g[d] = max(g.get(d, 0.0), amp[i])
            wheelset_group[lab] = b.is_wheelset
            i += 1
    ranked = sorted(groups.items(), key=lambda kv: -max(kv[1].values()))
    parts = []
    for label, dofs in ranked[:MAX_GROUPS]:
        big = [d for d, a in dofs.items() if a >= SHARE * top]
        if not big:
            continue
        words = _WORDS_WHEELSET if wheelset_group[label] else _WORDS_BODY
        big.sort(key=lambda d: _ORDER[d])
        parts.append(f"{label} " + " and ".join(words[d] for d in big))
    return ", ".join(parts)
