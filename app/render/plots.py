"""Plots of a ``Prediction`` document: SVG or PNG, drawn by matplotlib's Agg backend, headless.

Three panels over time: the drift-rate magnitude nu(t), its projections on the platform axes, and
the drift angles (the rotation vector of the platform from its initial attitude), in the display
units asked for. When the analytic method made the document, the interval ends are marked (thin
vertical lines on the nu panel). When ``compare`` was asked, the document holds the comparison
figures only (not the reference's series): they are written in the title, and when the client
names a second document (``reference``, e.g. the same request with method numerical) its series
are drawn over the first, dashed.

Rendering is CPU-bound (tens of milliseconds): callers run ``render_plot`` in a thread. Only
matplotlib's object API is used (no pyplot and its global figure manager); one lock serializes
renders, as matplotlib's text and font caches are not documented as thread-safe. Long series
are reduced to the minimum and maximum of each of ``MAX_PLOT_BUCKETS`` buckets of time, which
keeps every peak of the curve and bounds the size of an SVG.
"""

from __future__ import annotations

import io
import threading
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import orjson

from app.render.csv_format import DisplayUnits
from core.arrays import FloatArray

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["render_plot", "PlotFormat", "MAX_PLOT_BUCKETS", "MAX_MARKED_INTERVALS"]

PlotFormat = Literal["svg", "png"]
MAX_PLOT_BUCKETS = 2000
MAX_MARKED_INTERVALS = 400
"""More interval ends than this are not drawn one by one (the title says how many there are)."""
_LOCK = threading.Lock()
_AXIS_COLORS = ("#1f77b4", "#d62728", "#2ca02c")
_RC: dict[str, Any] = {
    "svg.fonttype": "path",  # glyphs as paths: the SVG needs no font
    "svg.hashsalt": "gyrodrift",  # stable ids: equal documents, equal SVG bytes
    "font.family": "DejaVu Sans",  # shipped with matplotlib
    "font.size": 9.0,
}


def _reduce(t: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
    """At most about ``2 MAX_PLOT_BUCKETS`` points keeping each bucket's minimum and maximum."""
    n = t.size
    if n <= 2 * MAX_PLOT_BUCKETS:
        return t, y
    edges = np.linspace(0, n, MAX_PLOT_BUCKETS + 1).astype(np.int64)
    index: list[int] = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        if hi <= lo:
            continue
        chunk = y[lo:hi]
        a, b = lo + int(np.argmin(chunk)), lo + int(np.argmax(chunk))
        index.extend(sorted({a, b}))
    idx = np.asarray(index, dtype=np.int64)
    return t[idx], y[idx]


def _series(document: dict[str, Any], name: str, axis: str | None = None) -> FloatArray | None:
    value = document.get(name)
    if value is None:
        return None
    return np.asarray(value if axis is None else value[axis], dtype=np.float64)


def _title(document: dict[str, Any], reference: dict[str, Any] | None) -> str:
    method = document.get("method", "?")
    title = f"gyrodrift prediction {str(document.get('id', ''))[:12]}  method: {method}"
    intervals = document.get("intervals")
    if method == "analytic" and intervals is not None:
        title += f", {len(intervals)} intervals"
    comparison = document.get("comparison")
    if comparison is not None:
        title += (
            f"\ncompare vs numerical: max projection deviation "
            f"{comparison['max_projection_deviation']:.3g}, max drift-angle deviation "
            f"{comparison['max_drift_angle_deviation_rad']:.3g} rad"
        )
        if reference is None:
            title += " (reference series not in the document)"
    if reference is not None:
        title += f"\ndashed: {reference.get('method', '?')} {str(reference.get('id', ''))[:12]}"
    return title


def _draw(
    figure: Figure,
    document: dict[str, Any],
    reference: dict[str, Any] | None,
    units: DisplayUnits,
) -> None:
    t = np.asarray(document["t_s"], dtype=np.float64)
    axes = figure.subplots(3, 1, sharex=True)
    rate, angle = units.rate, units.angle
    panels = (
        (axes[0], "nu_rad_s", (None,), units.rate_factor, f"nu [{rate}]"),
        (
            axes[1],
            "omega_platform_rad_s",
            ("x", "y", "z"),
            units.rate_factor,
            f"omega platform [{rate}]",
        ),
        (axes[2], "drift_angle_rad", ("x", "y", "z"), units.angle_factor, f"drift angle [{angle}]"),
    )
    for ax, name, components, factor, label in panels:
        drawn = False
        for k, axis in enumerate(components):
            y = _series(document, name, axis)
            if y is None:
                continue
            tt, yy = _reduce(t, y * factor)
            tag = "|omega|" if axis is None else axis.upper()
            ax.plot(tt, yy, color=_AXIS_COLORS[k], linewidth=1.2, label=tag)
            drawn = True
            if reference is not None:
                ref = _series(reference, name, axis)
                if ref is not None and ref.size == np.asarray(reference["t_s"]).size:
                    rt, ry = _reduce(np.asarray(reference["t_s"], dtype=np.float64), ref * factor)
                    ax.plot(
                        rt,
                        ry,
                        color="black",
                        linewidth=0.9,
                        linestyle=(0, (4, 3)),
                        label=f"{tag} ({reference.get('method', 'ref')})",
                    )
        if not drawn:
            ax.text(
                0.5,
                0.5,
                "left out by output.include",
                ha="center",
                va="center",
                transform=ax.transAxes,
                color="gray",
            )
        ax.set_ylabel(label)
        ax.grid(True, linewidth=0.4, alpha=0.5)
        if drawn:
            ax.legend(loc="best", fontsize=7, ncol=2 if reference is not None else 1)
    intervals = document.get("intervals") or []
    if document.get("method") == "analytic" and 0 < len(intervals) <= MAX_MARKED_INTERVALS:
        ends = [float(iv["t_end_s"]) for iv in intervals]
        axes[0].vlines(
            ends,
            0.0,
            1.0,
            transform=axes[0].get_xaxis_transform(),
            colors="#999999",
            linewidth=0.6,
            alpha=0.7,
            label="interval ends",
        )
        axes[0].legend(loc="best", fontsize=7)
    axes[2].set_xlabel("t [s]")
    figure.suptitle(_title(document, reference), fontsize=9)


def render_plot(
    document: bytes,
    units: DisplayUnits,
    fmt: PlotFormat,
    reference: bytes | None = None,
) -> bytes:
    """The plot of a ``Prediction`` document (JSON bytes) as SVG or PNG bytes.

    ``reference``: another ``Prediction`` document drawn over it, dashed (e.g. the numerical
    solution of the same request). CPU-bound: run it in a thread.
    """
    doc = orjson.loads(document)
    ref = None if reference is None else orjson.loads(reference)
    # matplotlib is imported on the first plot, not at start-up (about 0.3 s of every process's
    # import of the app, for a route few requests take); Figure with FigureCanvasAgg needs no
    # backend switch (no pyplot).
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    with _LOCK, matplotlib.rc_context(_RC):  # type: ignore[arg-type]
        figure = Figure(figsize=(9.0, 7.5), dpi=100, layout="constrained")
        FigureCanvasAgg(figure)
        _draw(figure, doc, ref, units)
        out = io.BytesIO()
        metadata: dict[str, Any] = (
            {"Date": None, "Creator": "gyrodrift"} if fmt == "svg" else {"Software": "gyrodrift"}
        )
        figure.savefig(out, format=fmt, metadata=metadata)
        return out.getvalue()
