"""Plain-words labels of mode shapes ("wheelset sway and hunting", "bolster yaw").

Each coordinate's amplitude is turned into a displacement so that translations
and rotations compare: a yaw angle is multiplied by a length of its body (the
farthest attachment point of its connections, 1 m if it has none), a wheelset's
yaw by the kinematic length sqrt(r s / lambda) (so that Klingel's kinematic
hunting has equal sway and yaw amplitude), a wheelset's spin by its rolling
radius.  The label names the body groups (bodies sharing a ``label``) whose
largest amplitude is at least :data:`SHARE` of the largest, at most
:data:`MAX_GROUPS` of them, largest first (amplitudes within :data:`TIE` of each
other in file order).
"""

from __future__ import annotations

import math

import numpy as np

from ..mechanics.kinematics import GROUND
from ..model import Model

__all__ = ["coordinate_scales", "wheelset_yaw_scale", "label_groups", "mode_label", "mode_labels", "dominant_coordinates", "SHARE",
           "MAX_GROUPS"]

SHARE = 0.4
MAX_GROUPS = 3
#: Group amplitudes closer than this fraction of the largest rank as equal (file order then
#: decides), so that a symmetric mode gets the same label whatever the rounding.
TIE = 1e-9

_WORDS_BODY = {"x": "longitudinal", "y": "sway", "yaw": "yaw"}
_WORDS_WHEELSET = {"x": "longitudinal", "y": "sway", "spin": "spin", "yaw": "hunting"}
_ORDER = {"y": 0, "yaw": 1, "x": 2, "spin": 3}


def wheelset_yaw_scale(rolling_radius, half_contact_distance, conicity):
    """The kinematic length sqrt(r s / lambda) of a wheelset's yaw (s when lambda = 0), m;
    element-wise for arrays."""
    lam = np.asarray(conicity, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(lam > 0, np.sqrt(rolling_radius * half_contact_distance / np.where(lam > 0, lam, 1.0)),
                       half_contact_distance)
    return float(out) if out.ndim == 0 else out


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
                scales.append(wheelset_yaw_scale(b.rolling_radius, b.half_contact_distance, b.conicity))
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


def label_groups(model: Model) -> tuple[list[str], list[int], list[str], list[bool]]:
    """The body groups of mode labels: per coordinate its group index and dof, and per group
    its label and whether it is a wheelset group (computed once per model by callers that
    label many shapes)."""
    names: list[str] = []
    wheelset: list[bool] = []
    of: list[int] = []
    dofs: list[str] = []
    for b in model.bodies:
        for d in b.dofs:
            lab = b.label_of(d)
            if lab not in names:
                names.append(lab)
                wheelset.append(b.is_wheelset)
            g = names.index(lab)
            wheelset[g] = b.is_wheelset
            of.append(g)
            dofs.append(d)
    return dofs, of, names, wheelset


def mode_label(model: Model, shape: np.ndarray, scales: np.ndarray | None = None, groups=None) -> str:
    """A plain label of a mode shape gamma (complex, one entry per coordinate).

    ``scales`` (:func:`coordinate_scales`) and ``groups`` (:func:`label_groups`) may be
    given when many shapes of one model are labelled (or use :func:`mode_labels`)."""
    if scales is None:
        scales = coordinate_scales(model)
    return mode_labels(model, np.asarray(shape)[None], scales, groups)[0]


def mode_labels(model: Model, shapes: np.ndarray, scales: np.ndarray, groups=None) -> list[str]:
    """Labels of many mode shapes at once, shapes (P, n) and scales (P, n) or (n,).

    The rule of the module: per body group (and degree of freedom) the largest scaled
    amplitude; groups ranked by it (within :data:`TIE` in file order), at most
    :data:`MAX_GROUPS`, each naming its degrees of freedom at :data:`SHARE` of the largest
    amplitude or more.  Amplitudes are compared in array operations; each distinct outcome
    is worded once."""
    dofs, of, names, wheelset = groups if groups is not None else label_groups(model)
    amp = np.abs(np.atleast_2d(shapes)) * scales
    npts = amp.shape[0]
    if not amp.shape[1]:
        return ["no motion"] * npts
    cells = list(dict.fromkeys(zip(of, dofs)))          # (group, dof) in order of appearance
    cell_of = np.array([cells.index(c) for c in zip(of, dofs)])
    cell_amp = np.zeros((npts, len(cells)))
    np.maximum.at(cell_amp.T, cell_of, amp.T)           # largest amplitude per (group, dof)
    group_amp = np.zeros((npts, len(names)))
    np.maximum.at(group_amp.T, np.array([g for g, _ in cells]), cell_amp.T)
    top = amp.max(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        level = np.floor(group_amp / np.where(top > 0, top, 1.0)[:, None] / TIE)
    ranked = np.argsort(-level, axis=1, kind="stable")[:, :MAX_GROUPS]
    big = cell_amp >= SHARE * top[:, None]
    out: list[str] = []
    cache: dict = {}
    for i in range(npts):
        if top[i] == 0.0 or not math.isfinite(top[i]):
            out.append("no motion")
            continue
        key = (ranked[i].tobytes(), big[i].tobytes())
        text = cache.get(key)
        if text is None:
            parts = []
            for g in ranked[i].tolist():
                sel = [cells[k][1] for k in range(len(cells)) if cells[k][0] == g and big[i, k]]
                if not sel:
                    continue
                words = _WORDS_WHEELSET if wheelset[g] else _WORDS_BODY
                sel.sort(key=lambda d: _ORDER[d])
                parts.append(f"{names[g]} " + " and ".join(words[d] for d in sel))
            text = cache[key] = ", ".join(parts)
        out.append(text)
    return out
