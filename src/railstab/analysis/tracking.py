"""Speed sweeps with every physical mode tracked from speed to speed.

At each speed of the grid the state matrices A(V) = A0 + A1 / V are formed for
the whole stack at once and decomposed by one NumPy call (LAPACK dgeev with
right eigenvectors, per speed).  The physical eigenvalues (zero cluster removed
by the count rule) of neighbouring speeds are paired by an assignment
(scipy.optimize.linear_sum_assignment) on the cost

    |p_i - q_j| / max(|p_i|, |q_j|)  +  (1 - MAC(gamma_i, gamma_j))

with MAC(a, b) = |a^H b|^2 / (|a|^2 |b|^2) of the mode shapes, so a mode keeps its
number and label through near-crossings of frequency.  Both members of a complex
pair are tracked; the results keep the member with Im p >= 0.  A mode's label is
that of its shape at the speed where it is least stable.  The null-space system is
used with its structural zero eigenvalues deflated (:func:`railstab.linear.formulation.deflate`).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import RequestError
from ..linear.formulation import formulate
from ..linear.stability import REAL_TOL, cluster_mask, is_neutral, macs
from ..mechanics.assembly import assemble
from ..model import Model, load_model
from ..resources import check_memory
from .labels import coordinate_scales, mode_labels

__all__ = ["Sweep", "sweep", "track"]

#: Speeds decomposed per NumPy call (a progress-bar step).
CHUNK = 128
#: Products of mode shapes formed at a time by :func:`track` (complex numbers).
MAC_BLOCK = 1 << 16


def track(eigenvalues: np.ndarray, shapes: np.ndarray) -> np.ndarray:
    """Permutations that follow each mode along a sweep.

    Parameters
    ----------
    eigenvalues : ndarray (k, m) complex
        Physical eigenvalues at k speeds, in any order at each speed.
    shapes : ndarray (k, n, m) complex
        Their mode shapes (columns).

    Returns
    -------
    ndarray (k, m) int
        ``order[s, j]`` is the index, at speed s, of the mode numbered j (the
        numbering of the first speed).
    """
    from scipy.optimize import linear_sum_assignment

    k, m = eigenvalues.shape
    order = np.empty((k, m), dtype=int)
    order[0] = np.arange(m)
    if k == 1 or m == 0:
        return order
    cols = np.swapaxes(shapes, 1, 2)                                      # (k, m, n)
    # the MACs of neighbouring speeds (k-1, m, m), a block of speeds at a time: the products of all
    # of them at once, (k-1, m, m, n), would not fit in the caches (the same sums either way)
    step = max(1, MAC_BLOCK // max(1, m * m * cols.shape[2]))
    mac = np.concatenate([macs(cols[s:min(s + step, k - 1), :, None, :],
                               cols[s + 1:min(s + step, k - 1) + 1, None, :, :]) for s in range(0, k - 1, step)])
    p, q = eigenvalues[:-1, :, None], eigenvalues[1:, None, :]
    scale = np.maximum(np.abs(p), np.abs(q))
    dist = np.abs(p - q) / np.where(scale > 0, scale, 1.0)
    cost = dist + (1.0 - mac)
    prev = order[0]
    for s in range(k - 1):
        _, prev = linear_sum_assignment(cost[s, prev])          # rows: modes by number
        order[s + 1] = prev
    return order


@dataclass
class Sweep:
    """Tracked physical eigenvalues over a speed grid.

    Attributes
    ----------
    model : Model
    method : str
    speeds : ndarray (k,)
        m/s.
    eigenvalues : ndarray (k, modes) complex
        Mode j at speed s (1/s); NaN where the tracked eigenvalue has Im p < 0
        (the conjugate member of a pair that turned real and split).
    labels : list of str
        One per mode.
    """

    model: Model
    method: str
    speeds: np.ndarray
    eigenvalues: np.ndarray
    labels: list[str]
    shapes: np.ndarray = field(repr=False, default=None)
    #: Doubts about the classification of the eigenvalues.
    notes: list[str] = field(default_factory=list)

    def __repr__(self) -> str:
        from ..display import model_title

        n = len(self.crossings)
        return (f"Sweep({model_title(self.model)!r}, {self.speeds.size} speeds {self.speeds.min():.4g}-"
                f"{self.speeds.max():.4g} m/s, {len(self.labels)} modes, {n} crossing{'s' if n != 1 else ''})")

    def _repr_html_(self) -> str:
        from ..display import html_table, model_title

        with np.errstate(all="ignore"):
            least = np.nanmin(np.where(np.isfinite(self.damping_ratio), self.damping_ratio, np.inf), axis=0)
        rows = [(j + 1, lab, f"{100 * least[j]:.2f}") for j, lab in enumerate(self.labels)]
        return html_table(f"{repr(self)}: {model_title(self.model)}", ("mode", "label", "least ζ (%) over the speeds"),
                          rows)

    def to_frame(self):
        """A pandas DataFrame: one row per speed and mode (:meth:`to_records`)."""
        from ..display import frame

        return frame(self.to_records())

    @property
    def frequency_hz(self) -> np.ndarray:
        return np.abs(self.eigenvalues.imag) / (2 * math.pi)

    @property
    def damping_ratio(self) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return -self.eigenvalues.real / np.abs(self.eigenvalues)

    @property
    def max_real(self) -> np.ndarray:
        """Largest real part over the modes at each speed (1/s)."""
        return np.nanmax(self.eigenvalues.real, axis=1)

    @property
    def crossings(self) -> list[dict]:
        """Where a mode's real part changes sign between grid points (linear interpolation): a list,
        as :attr:`railstab.analysis.critical.CriticalSpeed.crossings` is."""
        out = []
        re = self.eigenvalues.real
        for j in range(re.shape[1]):
            r = re[:, j]
            neutral = is_neutral(self.eigenvalues[:, j])
            for s in range(len(r) - 1):
                a, b = r[s], r[s + 1]
                if not (np.isfinite(a) and np.isfinite(b)) or neutral[s] or neutral[s + 1]:
                    continue   # an undamped mode whose Re p is round-off makes no crossing
                if (a < 0) != (b < 0):
                    t = a / (a - b)
                    v = self.speeds[s] + t * (self.speeds[s + 1] - self.speeds[s])
                    p = self.eigenvalues[s, j] + t * (self.eigenvalues[s + 1, j] - self.eigenvalues[s, j])
                    out.append({"speed": float(v), "mode": j + 1, "eigenvalue": [0.0, float(p.imag)],
                                "frequency_hz": abs(p.imag) / (2 * math.pi), "label": self.labels[j],
                                "direction": "destabilising" if a < 0 else "stabilising"})
        return sorted(out, key=lambda d: d["speed"])

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays: speed (k,), re, im, frequency_hz, damping_ratio (k, modes)."""
        return {"speed": self.speeds.copy(), "re": self.eigenvalues.real.copy(),
                "im": self.eigenvalues.imag.copy(), "frequency_hz": self.frequency_hz,
                "damping_ratio": self.damping_ratio}

    def to_records(self) -> list[dict]:
        """One record per speed and mode: speed, mode, re, im, frequency_hz, damping_ratio, label."""
        rows = []
        f, z = self.frequency_hz, self.damping_ratio
        for s, v in enumerate(self.speeds):
            for j, label in enumerate(self.labels):
                p = self.eigenvalues[s, j]
                if not np.isfinite(p):
                    continue
                rows.append({"speed": float(v), "mode": j + 1, "re": float(p.real), "im": float(p.imag),
                             "frequency_hz": float(f[s, j]),
                             "damping_ratio": float(z[s, j]) if np.isfinite(z[s, j]) else None, "label": label})
        return rows

    def to_csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["speed", "mode", "re", "im", "frequency_hz", "damping_ratio", "label"])
        for r in self.to_records():
            w.writerow([f"{r['speed']:.10g}", r["mode"], repr(r["re"]), repr(r["im"]), f"{r['frequency_hz']:.10g}",
                        "" if r["damping_ratio"] is None else f"{r['damping_ratio']:.10g}", r["label"]])
        return buf.getvalue()

    def to_dict(self) -> dict:
        return {"model": self.model.name, "variant": self.model.variant, "method": self.method,
                "speeds": self.speeds.tolist(),
                "modes": [{"mode": j + 1, "label": lab,
                           "eigenvalues": [[float(p.real), float(p.imag)] if np.isfinite(p) else None
                                           for p in self.eigenvalues[:, j]]}
                          for j, lab in enumerate(self.labels)],
                "crossings": self.crossings}

    # ------------------------------------------------------------------------- plots
    @staticmethod
    def _styles(modes) -> dict:
        """A colour and line style per drawn mode: the ten colours of a qualitative palette in turn,
        so that neighbours in the list differ, then again with another line style."""
        dashes = ("-", "--", ":", "-.")
        return {j: (f"C{k % 10}", dashes[(k // 10) % len(dashes)]) for k, j in enumerate(modes)}

    def _mode_numbers(self, modes) -> list[int]:
        """Mode numbers (1-based, as in the tables), checked: each an integer from 1 to the number of modes."""
        n = len(self.labels)
        if isinstance(modes, (str, bytes)) or not hasattr(modes, "__iter__"):
            raise RequestError(f"modes: expected a list of mode numbers from 1 to {n}, got {modes!r}")
        out = list(modes)
        for m in out:
            if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or not 1 <= m <= n:
                raise RequestError(f"modes: expected mode numbers from 1 to {n} (1-based), got {m!r}")
        return [int(m) for m in out]

    def light_modes(self, limit: float = 0.5, count: int = 10) -> list[int]:
        """Numbers of the modes whose damping ratio drops below ``limit`` somewhere (at most
        ``count``, least damped first); the 6 least damped if there are none."""
        if isinstance(limit, bool) or not isinstance(limit, (int, float, np.floating)) or not math.isfinite(limit):
            raise RequestError(f"limit: expected a finite damping ratio, got {limit!r}")
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
            raise RequestError(f"count: expected a number of modes, 1 or more, got {count!r}")
        with np.errstate(all="ignore"):
            least = np.nanmin(np.where(np.isfinite(self.damping_ratio), self.damping_ratio, np.inf), axis=0)
        order = np.argsort(least, kind="stable")
        light = [int(j) + 1 for j in order if least[j] < limit][:count]
        return light or [int(j) + 1 for j in order[:6]]

    def plot_real(self, ax=None, modes=None):
        """Re p against speed (km/h) of the lightly damped modes (:meth:`light_modes`)."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(7, 4.5))
        kmh = self.speeds * 3.6
        drawn = [m - 1 for m in (self.light_modes() if modes is None else self._mode_numbers(modes))]
        styles = self._styles(drawn)
        for j in drawn:
            col, ls = styles[j]
            ax.plot(kmh, self.eigenvalues[:, j].real, color=col, ls=ls, lw=1.4, label=f"{j + 1}: {self.labels[j]}")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel("speed (km/h)")
        ax.set_ylabel("Re p (1/s)")
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
        m = self.model
        ax.set_title(m.name + (f" [{m.variant}]" if m.variant else ""), fontsize=10)
        return ax

    def plot(self, fig=None, modes=None, min_damping=None, operating_speed=None):
        """The root locus (Im against Re, coloured by speed, each mode labelled, critical points marked),
        damping ratio against speed and frequency against speed.

        Parameters
        ----------
        modes : list of int, optional
            Mode numbers to draw (default: the modes whose damping ratio drops below
            0.5 somewhere, at most 10, least damped first; else the 6 least damped).
        min_damping : DampingLimit, optional
            A damping criterion (:func:`railstab.analysis.damping.damping_limit`): its
            threshold drawn on the damping plot, and the speed where a mode falls below it.
        operating_speed : float, optional
            m/s: marked on the plots against speed (only when given).

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        if fig is None:
            fig = plt.figure(figsize=(12, 8), constrained_layout=True)
        gs = fig.add_gridspec(2, 2)
        ax_rl = fig.add_subplot(gs[:, 0])
        ax_z = fig.add_subplot(gs[0, 1])
        ax_f = fig.add_subplot(gs[1, 1], sharex=ax_z)
        from matplotlib.colors import Normalize

        modes = self.light_modes() if modes is None else self._mode_numbers(modes)
        kmh = self.speeds * 3.6
        norm = Normalize(vmin=kmh.min(), vmax=kmh.max())
        styles = self._styles([m - 1 for m in modes])
        sc = None
        for j in (m - 1 for m in modes):
            p = self.eigenvalues[:, j]
            col, ls = styles[j]
            ax_rl.plot(p.real, p.imag, color=col, ls=ls, lw=0.8, alpha=0.6)
            sc = ax_rl.scatter(p.real, p.imag, c=kmh, cmap="viridis", norm=norm, s=6, zorder=3)
            k = int(np.nanargmax(p.real))
            ax_rl.annotate(str(j + 1), (p.real[k], p.imag[k]), textcoords="offset points", xytext=(4, 4),
                           fontsize=8, color=col)
            ax_z.plot(kmh, self.damping_ratio[:, j], color=col, ls=ls, lw=1.2, label=f"{j + 1}: {self.labels[j]}")
            ax_f.plot(kmh, self.frequency_hz[:, j], color=col, ls=ls, lw=1.2)
        marked = set()
        for c in self.crossings:
            if c["mode"] not in modes:
                continue
            lost = c["direction"] == "destabilising"
            col, what = ("C3", "loss of stability") if lost else ("C2", "re-stabilisation")
            ax_rl.plot([0.0], [c["eigenvalue"][1]], "*", color=col, ms=14, zorder=5,
                       label=None if what in marked else what)
            ax_z.axvline(c["speed"] * 3.6, color=col, lw=0.8, ls="--", label=None if what in marked else what)
            ax_f.axvline(c["speed"] * 3.6, color=col, lw=0.8, ls="--")
            marked.add(what)
        if operating_speed is not None:
            for a in (ax_z, ax_f):
                a.axvline(operating_speed * 3.6, color="k", lw=0.9, ls=":",
                          label=f"operating speed {operating_speed * 3.6:.4g} km/h" if a is ax_z else None)
        if marked:
            ax_rl.legend(fontsize=7, loc="lower left")
        ax_rl.axvline(0.0, color="k", lw=0.8)
        ax_rl.set_xlabel("Re p (1/s)")
        ax_rl.set_ylabel("Im p (1/s)")
        ax_rl.set_title("root locus")
        if sc is not None:
            fig.colorbar(sc, ax=ax_rl, label="speed (km/h)")
        ax_z.axhline(0.0, color="k", lw=0.8)
        if min_damping is not None:
            ax_z.axhline(min_damping.threshold, color="tab:orange", lw=1.2, ls=":",
                         label=f"criterion {100 * min_damping.threshold:g} %")
            if min_damping.speed is not None:
                ax_z.axvline(min_damping.speed * 3.6, color="tab:orange", lw=1.0, ls=":",
                             label=f"a mode falls below it: {min_damping.speed * 3.6:.4g} km/h")
        ax_z.set_ylabel("damping ratio ζ (1)")
        # the legend below the figure, where it hides no data
        handles, names = ax_z.get_legend_handles_labels()
        fig.legend(handles, names, fontsize=7, loc="outside lower center", ncol=2)
        ax_f.set_xlabel("speed (km/h)")
        ax_f.set_ylabel("frequency (Hz)")
        m = self.model
        fig.suptitle(m.name + (f" [{m.variant}]" if m.variant else "") + f" — {self.method}")
        return fig


def _speeds(speeds) -> np.ndarray:
    """The speeds of a sweep as a 1-D float array (m/s); texts with units are converted."""
    from ..units import parse_speed

    if isinstance(speeds, (str, bytes, set, dict)) or not hasattr(speeds, "__len__"):
        raise RequestError(f"the speeds of a sweep: expected a sequence of speeds (m/s or texts with units), "
                           f"got {speeds!r}")
    items = list(speeds) if not isinstance(speeds, np.ndarray) else None
    if items is not None and any(isinstance(x, str) for x in items):
        return np.array([parse_speed(x, "speed") for x in items], dtype=float)
    arr = np.asarray(speeds)
    if arr.ndim != 1 or arr.dtype.kind not in "iuf":
        raise RequestError(f"the speeds of a sweep: expected a 1-D sequence of real speeds, got an array of shape "
                           f"{arr.shape} and type {arr.dtype}")
    return arr.astype(float)


def sweep(model: Model | str, speeds, method: str = "nullspace", variant: str | None = None, overrides=(),
          progress=None) -> Sweep:
    """All physical eigenvalues over a speed grid, each mode tracked from speed to speed.

    Parameters
    ----------
    model : Model or str
    speeds : array_like
        m/s, increasing.
    method : {"nullspace", "projector"}
    variant : str, optional
        Applied when ``model`` is a file or name.
    overrides : iterable of (str, value)
        Applied when ``model`` is a file or name.
    progress : callable, optional
        Called as ``progress(done, total)`` after each chunk of speeds.

    Returns
    -------
    Sweep
    """
    if not isinstance(model, Model):
        model = load_model(model, variant=variant, overrides=overrides)
    v = _speeds(speeds)
    if progress is not None and not callable(progress):
        raise RequestError(f"progress: expected a callable progress(done, total), got {progress!r}")
    if v.size == 0:
        raise RequestError("the sweep needs at least one speed")
    if np.any(np.diff(v) <= 0):
        raise RequestError("the speeds of a sweep must increase")
    form = formulate(assemble(model), method, deflated=method == "nullspace")   # no eigenvalue to classify
    form.require_motion("a sweep", model.source)
    family, cluster = form.family, form.cluster
    n_phys = form.states - cluster
    per_speed = 3 * 16 * n_phys * (form.matrices.n + 1)      # eigenvalues and shapes, with the copies of tracking
    check_memory(per_speed * v.size, f"a sweep of {v.size} speeds", per_speed, "speeds")
    evs = np.empty((v.size, n_phys), dtype=complex)
    shapes = np.empty((v.size, form.matrices.n, n_phys), dtype=complex)
    ambiguous = np.zeros(v.size, dtype=bool)
    for start in range(0, v.size, CHUNK):
        sl = slice(start, min(start + CHUNK, v.size))
        w, vec = np.linalg.eig(form.state_matrices(v[sl]))
        if cluster:
            inside, ambiguous[sl] = cluster_mask(w, cluster, exact=True)
            order = np.argsort(inside, axis=-1, kind="stable")[:, :n_phys]      # the physical ones, in LAPACK order
            w = np.take_along_axis(w, order, axis=-1)
            vec = np.take_along_axis(vec, order[:, None, :], axis=-1)
        shapes[sl] = family.shapes(vec, w, v[sl], np.zeros(sl.stop - sl.start, dtype=int))
        # a nearly repeated real eigenvalue comes out of LAPACK as two reals or as a pair with a
        # round-off imaginary part, at random: call such imaginary parts zero so tracks keep their modes
        evs[sl] = np.where(np.abs(w.imag) <= REAL_TOL * np.abs(w), w.real + 0j, w)
        if progress is not None:
            progress(sl.stop, v.size)
    order = track(evs, shapes)
    evs = np.take_along_axis(evs, order, axis=-1)
    shapes = np.take_along_axis(shapes, order[:, None, :], axis=-1)
    # keep the tracks with Im >= 0 somewhere; mask their conjugate stretches
    keep = [j for j in range(n_phys) if np.any(evs[:, j].imag >= 0)]
    evs = evs[:, keep]
    shapes = shapes[:, :, keep]
    evs = np.where(evs.imag >= 0, evs, np.nan + 1j * np.nan)
    # number modes by their frequency at the first speed, then by damping
    first = evs[0]
    rank = np.lexsort((np.nan_to_num(-first.real, nan=np.inf), np.nan_to_num(np.abs(first.imag), nan=np.inf)))
    evs, shapes = evs[:, rank], shapes[:, :, rank]
    scales = coordinate_scales(model)
    at = [int(np.nanargmax(evs[:, j].real)) for j in range(evs.shape[1])]   # where each mode is least stable
    labels = mode_labels(model, np.array([shapes[s, :, j] for j, s in enumerate(at)]).reshape(len(at), -1),
                         scales) if at else []
    notes = []
    if ambiguous.any():
        notes.append(f"the counted zero cluster was ambiguous at {int(ambiguous.sum())} of {v.size} speeds (a physical "
                     "eigenvalue near zero): use the null-space method, which has no eigenvalue to classify")
    return Sweep(model=model, method=method, speeds=v, eigenvalues=evs, labels=labels, shapes=shapes, notes=notes)
