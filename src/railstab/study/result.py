"""The result of a study: its points and what was computed at each, with summaries and plots."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .store import StudyColumns

__all__ = ["Study", "QUANTITIES"]

#: The main quantity of each kind of study: (column, axis label, factor to the plotted unit).
QUANTITIES = {"critical_speed": ("critical speed (km/h)", 3.6), "damping_ratio": ("least damping ratio (%)", 100.0),
              "nonlinear_critical_speed": ("nonlinear critical speed (km/h)", 3.6),
              "damping_limit_speed": ("speed of the damping criterion (km/h)", 3.6)}


def _none(x: float):
    return None if x != x else x


@dataclass
class Study:
    """Result of :func:`railstab.study.run_study`: parameter values and results at every point.

    Attributes
    ----------
    names : list of str
    points : ndarray (P, d)
    columns : StudyColumns
        The results in arrays; :attr:`records` gives them as one dict per point.
    speed_range : (float, float) or None
        The range of a critical-speed study, m/s.
    axes : list of Axis or None
        For grid studies.
    quantity : str
        The main column (``critical_speed`` or ``damping_ratio``).
    """

    names: list[str]
    points: np.ndarray
    columns: StudyColumns
    speed_range: tuple[float, float] | None
    axes: list | None = None
    distributions: list | None = None
    model_name: str = ""
    operating_speed: float | None = None
    evaluated: int = 0
    indices: dict | None = field(default=None)
    #: How the points were computed: the parametric fast path, or why the model was rebuilt at every point
    #: (the computation's path, not the output file's).
    computed_by: str = ""
    quantity: str = "critical_speed"
    order: tuple = ("critical_speed", "frequency_hz", "label", "status")
    #: Each parameter's SI unit ("" when dimensionless or unknown), for the plots' axes.
    units: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        s = self.summary()
        q = s[self.quantity]
        span = "" if q["min"] is None else f", {self.quantity} {q['min']:.5g}-{q['max']:.5g}"
        return (f"Study({self.model_name!r}, {s['points']} points over {', '.join(self.names)}, "
                + ", ".join(f"{k} {v}" for k, v in s["status"].items()) + span + ")")

    def _repr_html_(self) -> str:
        from ..display import html_table

        cols = self.names + list(self.order)
        return html_table(repr(self), cols, [[r[c] for c in cols] for r in self.records])

    def to_frame(self):
        """A pandas DataFrame: one row per point (the parameters, then the computed columns)."""
        from ..display import frame

        return frame(self.records)

    @property
    def records(self) -> list[dict]:
        """One dict per point, in point order: the parameter values, the computed columns
        (None where there is no value), point."""
        col = self.columns
        cols = {name: ([_none(x) for x in col.floats[name].tolist()] if name in col.floats else col.text(name))
                for name in self.order}
        out = []
        for i, values in enumerate(self.points.tolist()):
            rec = dict(zip(self.names, values))
            rec.update({name: cols[name][i] for name in self.order})
            rec["point"] = i
            out.append(rec)
        return out

    @property
    def values(self) -> np.ndarray:
        """The main quantity at every point (SI; NaN where there is none)."""
        return self.columns.floats[self.quantity].copy()

    @property
    def critical_speeds(self) -> np.ndarray:
        """m/s; NaN where there is none (stable in range, unstable at the low end, error).

        Raises
        ------
        RequestError
            For a study that computed another quantity (:attr:`values` has it).
        """
        if "critical_speed" not in self.columns.floats:
            from ..errors import RequestError

            raise RequestError(f"this study computed {self.quantity}, not the critical speed: .values holds it")
        return self.columns.floats["critical_speed"].copy()

    @property
    def statuses(self) -> list[str]:
        return self.columns.statuses()

    def censored_speeds(self) -> np.ndarray:
        """Critical speeds with 'stable-in-range' as VMAX and 'unstable-at-low-end' as VMIN (m/s)."""
        vc = self.critical_speeds
        for i, s in enumerate(self.statuses):
            if s == "stable-in-range":
                vc[i] = self.speed_range[1]
            elif s == "unstable-at-low-end":
                vc[i] = self.speed_range[0]
        return vc

    def summary(self) -> dict:
        vals = self.values
        ok = vals[np.isfinite(vals)]
        counts: dict[str, int] = {}
        texts = self.columns.texts["status"]
        codes, number = np.unique(self.columns.codes["status"], return_counts=True)
        for c, k in zip(codes.tolist(), number.tolist()):
            key = "error" if texts[c].startswith("error") else texts[c]
            counts[key] = counts.get(key, 0) + k
        q = {f"q{int(p * 100):02d}": float(np.quantile(ok, p)) for p in (0.05, 0.25, 0.5, 0.75, 0.95)} if ok.size else {}
        return {"points": int(self.points.shape[0]), "status": counts,
                self.quantity: {"min": float(ok.min()) if ok.size else None,
                                "max": float(ok.max()) if ok.size else None,
                                "mean": float(ok.mean()) if ok.size else None, **q}}

    def to_dict(self, output=None) -> dict:
        """The JSON document of ``railstab study --format json`` (the points only without an output file)."""
        return {"model": self.model_name, "range": None if self.speed_range is None else list(self.speed_range),
                "parameters": self.names, "quantity": self.quantity, "summary": self.summary(),
                "indices": self.indices, "output": None if output is None else str(output),
                "points": [] if output else self.records}

    def _axis(self, name: str) -> str:
        unit = self.units.get(name, "")
        return f"{name} ({unit})" if unit else f"{name} (dimensionless)" if name in self.units else name

    def plot(self, fig=None, operating_speed: bool = False):
        """The main quantity against one parameter; a map over two; histogram and CDF of a sample.

        Points without a value are shown, not left out: a critical-speed study's points stable over
        the range (``stable-in-range``) at the range's top, unstable at its low end at the bottom,
        each kind with its count in the legend.  A map over two parameters is drawn cell by cell
        (no contour smoothing), with the boundaries where the critical mode changes drawn as lines.

        Parameters
        ----------
        operating_speed : bool
            Mark the model's operating speed (a line; off unless asked).

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        label, factor = QUANTITIES[self.quantity]
        vals = self.values * factor
        statuses = self.statuses
        speedlike = self.quantity in ("critical_speed", "nonlinear_critical_speed", "damping_limit_speed")
        marker = self.operating_speed * 3.6 if operating_speed and self.operating_speed and speedlike else None
        top = self.speed_range[1] * 3.6 if self.speed_range and speedlike else None
        bottom = self.speed_range[0] * 3.6 if self.speed_range and speedlike else None
        stable = np.array([s == "stable-in-range" or s == "above-in-range" for s in statuses])
        low = np.array([s == "unstable-at-low-end" for s in statuses])
        if self.axes and len(self.axes) == 1:
            fig = fig or plt.figure(figsize=(7, 4.5))
            ax = fig.add_subplot()
            x = self.axes[0].values
            ok = np.isfinite(vals)
            ax.plot(x, np.where(ok, vals, np.nan), "o-", color="C0", label=f"{label.split(' (')[0]} ({int(ok.sum())})")
            if top is not None and stable.any():
                ax.plot(x[stable], np.full(stable.sum(), top), "^", color="C2", ms=8,
                        label=f"stable up to the range's top ({int(stable.sum())})")
            if bottom is not None and low.any():
                ax.plot(x[low], np.full(low.sum(), bottom), "v", color="C3", ms=8,
                        label=f"unstable at the range's low end ({int(low.sum())})")
            ax.set_xlabel(self._axis(self.names[0]))
            ax.set_ylabel(label)
            if marker:
                ax.axhline(marker, color="C3", ls="--", label=f"operating speed {marker:.4g} km/h")
            ax.legend(fontsize=8)
        elif self.axes and len(self.axes) == 2 and min(len(a.values) for a in self.axes) >= 2:
            fig = fig or plt.figure(figsize=(7.5, 5.5))
            ax = fig.add_subplot()
            a0, a1 = self.axes
            shape = (len(a0.values), len(a1.values))
            z = vals.reshape(shape)
            mesh = ax.pcolormesh(a1.values, a0.values, np.ma.masked_invalid(z), shading="nearest", cmap="viridis")
            fig.colorbar(mesh, ax=ax, label=label)
            st = stable.reshape(shape)
            if st.any():
                jj, ii = np.meshgrid(a1.values, a0.values)
                ax.plot(jj[st], ii[st], "^", color="w", mec="k", ms=6, linestyle="none",
                        label=f"stable up to the range's top ({int(st.sum())})")
            lo_ = low.reshape(shape)
            if lo_.any():
                jj, ii = np.meshgrid(a1.values, a0.values)
                ax.plot(jj[lo_], ii[lo_], "v", color="C3", mec="k", ms=6, linestyle="none",
                        label=f"unstable at the low end ({int(lo_.sum())})")
            if "label" in self.columns.texts:
                labels = np.array([r["label"] for r in self.records], dtype=object).reshape(shape)
                self._mode_boundaries(ax, a0.values, a1.values, labels)
            if marker and np.nanmin(z) < marker < np.nanmax(z):
                c = ax.contour(a1.values, a0.values, z, levels=[marker], colors="C3", linewidths=2)
                ax.clabel(c, fmt=lambda v: f"operating {v:.0f} km/h")
            ax.set_xlabel(self._axis(a1.name))
            ax.set_ylabel(self._axis(a0.name))
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(0.0, -0.12), ncol=2)
        else:
            fig = fig or plt.figure(figsize=(11, 4.5))
            ax1, ax2 = fig.subplots(1, 2)
            ok = vals[np.isfinite(vals)]
            ax1.hist(ok, bins=max(10, int(np.sqrt(max(ok.size, 1)))), color="C0", alpha=0.8,
                     label=f"with a value ({ok.size} of {vals.size})")
            ax1.set_xlabel(label)
            ax1.set_ylabel("points")
            if stable.any() or low.any():
                ax1.set_title(f"not drawn: {int(stable.sum())} stable over the range, {int(low.sum())} unstable at "
                              "its low end", fontsize=9)
            ax1.legend(fontsize=8)
            xs = np.sort(ok)
            ax2.plot(xs, np.arange(1, xs.size + 1) / max(vals.size, 1), color="C0",
                     label="of all points (stable ones beyond the range's top)")
            ax2.set_xlabel(label)
            ax2.set_ylabel("cumulative probability")
            ax2.legend(fontsize=8)
            if marker:
                for a in (ax1, ax2):
                    a.axvline(marker, color="C3", ls="--", label="operating speed")
        fig.suptitle(f"{self.model_name}: {label.split(' (')[0]} over {', '.join(self.names)}")
        return fig

    @staticmethod
    def _mode_boundaries(ax, rows, cols, labels) -> None:
        """Lines between neighbouring cells whose critical modes differ (a mode switch)."""
        rows, cols = np.asarray(rows, dtype=float), np.asarray(cols, dtype=float)
        re_ = np.concatenate([[rows[0] - (rows[1] - rows[0]) / 2], (rows[:-1] + rows[1:]) / 2,
                              [rows[-1] + (rows[-1] - rows[-2]) / 2]])
        ce = np.concatenate([[cols[0] - (cols[1] - cols[0]) / 2], (cols[:-1] + cols[1:]) / 2,
                             [cols[-1] + (cols[-1] - cols[-2]) / 2]])
        drawn = False
        for i in range(labels.shape[0]):
            for j in range(labels.shape[1]):
                if j + 1 < labels.shape[1] and labels[i, j] and labels[i, j + 1] and labels[i, j] != labels[i, j + 1]:
                    ax.plot([ce[j + 1]] * 2, [re_[i], re_[i + 1]], color="#ff4f00", lw=2.0,
                            label=None if drawn else "the critical mode changes")
                    drawn = True
                if i + 1 < labels.shape[0] and labels[i, j] and labels[i + 1, j] and labels[i, j] != labels[i + 1, j]:
                    ax.plot([ce[j], ce[j + 1]], [re_[i + 1]] * 2, color="#ff4f00", lw=2.0,
                            label=None if drawn else "the critical mode changes")
                    drawn = True
