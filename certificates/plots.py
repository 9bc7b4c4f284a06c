"""Plots of a certificate's ``artifacts["plots"]``, drawn with matplotlib (Agg) as PNG bytes.

Each plot is a JSON-compatible dict with a ``"type"`` (the claims guide fixes the fields):

- ``convergence``: ``errors`` (``||x_k - x*||``), ``claimed_rate``, ``measured_rate``;
- ``nyquist``: ``omega_rad_s``, ``re``, ``im``, optional ``delay_s``, ``delay_margin_s``;
- ``bode``: ``omega_rad_s``, ``mag_db``, ``phase_deg``, optional ``crossovers_rad_s``, ``delay_s``;
- ``diagrams``: ``panels``: ``[{"title", "dims": {"0": [[birth, death], ...], ...}}]``
  (death ``"inf"`` allowed);
- ``heatmap``: ``x``, ``y``, ``values`` (``len(y)`` rows of ``len(x)``), ``xlabel``,
  ``ylabel``, optional ``contour_level``;
- ``series``: ``x``, ``ys`` (``{label: values}``), ``xlabel``, ``ylabel``, optional ``logx``, ``logy``;
- ``stability_chart``: the closed-loop RHP root count against delay, a step plot: ``lo_s``, ``hi_s``,
  ``rhp_roots`` (one per open interval of delay; ``"inf"`` allowed for ``hi_s`` and for a neutral
  loop's count), optional ``switch_delays_s`` with ``switch_directions`` (+2 enter, -2 leave,
  0 touch), ``claimed_range_s`` (``[lo, hi]``, ``hi`` may be ``"inf"``: shaded), ``max_delay_s``;

and an optional ``title``. :func:`render_png` raises :class:`ReportError` naming the field
for a malformed plot; the report shows that message in place of the picture.
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from certificates.errors import ReportError

__all__ = ["PLOT_TYPES", "render_base64", "render_png"]

_DPI = 80
_SIZE_IN = (7.0, 3.8)


def _array(plot: Mapping[str, Any], key: str, *, allow_inf: bool = False) -> np.ndarray:
    if key not in plot:
        raise ReportError(f"plot[{key!r}]: missing (a {plot.get('type')!r} plot needs it)", field=key)
    try:
        values = np.array(
            [float("inf") if v == "inf" else float("-inf") if v == "-inf" else v for v in plot[key]],
            dtype=float,
        )
    except (TypeError, ValueError) as err:
        raise ReportError(f"plot[{key!r}]: expected a list of numbers ({err})", field=key) from err
    if values.ndim != 1:
        raise ReportError(f"plot[{key!r}]: expected a flat list, got shape {values.shape}", field=key)
    if not allow_inf and np.isinf(values).any():
        raise ReportError(f"plot[{key!r}]: infinite value", field=key)
    return values


def _same_length(plot: Mapping[str, Any], *arrays: tuple[str, np.ndarray]) -> None:
    lengths = {name: len(a) for name, a in arrays}
    if len(set(lengths.values())) > 1:
        raise ReportError(f"plot: fields of different lengths {lengths}", field=arrays[0][0])


def _number(plot: Mapping[str, Any], key: str) -> float | None:
    value = plot.get(key)
    if value is None:
        return None
    try:
        number = float(value)
    except (TypeError, ValueError) as err:
        raise ReportError(f"plot[{key!r}]={value!r}: expected a number", field=key) from err
    return number if math.isfinite(number) else None


def _plain_log(axis: Any) -> None:
    """A log axis without minor ticks and with plain-text labels ("1e-06"): matplotlib's
    default mathtext labels and minor ticks are most of the cost of drawing a plot."""
    from matplotlib.ticker import FuncFormatter, NullLocator

    axis.set_minor_locator(NullLocator())
    axis.set_major_formatter(FuncFormatter(lambda value, _pos: f"{value:g}"))


def _plain(text: Any) -> str:
    """A user label as literal text in a legend (no mathtext, not hidden by a leading '_')."""
    out = str(text).replace("$", r"\$")
    return " " + out if out.startswith("_") else out


def _convergence(fig: Any, plot: Mapping[str, Any]) -> None:
    errors = _array(plot, "errors")
    ax = fig.add_subplot(1, 1, 1)
    k = np.arange(len(errors))
    positive = errors > 0
    ax.semilogy(k[positive], errors[positive], "o-", ms=2.5, label="||x_k - x*|| (measured)")
    start = errors[0] if len(errors) and errors[0] > 0 else None
    for key, style, name in (("claimed_rate", "--", "claimed"), ("measured_rate", ":", "measured rate")):
        rate = _number(plot, key)
        if start is not None and rate is not None and rate > 0:
            ax.semilogy(k, start * rate**k, style, label=f"{name} rho = {rate:.4g}")
    if positive.any():
        # A claimed rate far faster than the measured one would squash the measured curve.
        low = float(errors[positive].min())
        ax.set_ylim(bottom=max(ax.get_ylim()[0], low * 1e-4))
    ax.set_xlabel("iteration k")
    ax.set_ylabel("||x_k - x*||")
    _plain_log(ax.yaxis)
    ax.legend(loc="best", fontsize=8)
    ax.grid(True, which="major", alpha=0.3)


def _nyquist(fig: Any, plot: Mapping[str, Any]) -> None:
    re, im = _array(plot, "re"), _array(plot, "im")
    omega = _array(plot, "omega_rad_s") if "omega_rad_s" in plot else None
    _same_length(plot, ("re", re), ("im", im), *((("omega_rad_s", omega),) if omega is not None else ()))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(re, im, "-", lw=1.2, label="L(jw), w > 0")
    ax.plot(re, -im, "--", lw=0.8, alpha=0.6, label="w < 0")
    ax.plot([-1], [0], "r+", ms=12, mew=2, label="-1")
    notes = []
    delay = _number(plot, "delay_s")
    margin = _number(plot, "delay_margin_s")
    if delay is not None:
        notes.append(f"delay {delay:.4g} s")
    if margin is not None:
        notes.append(f"delay margin {margin:.4g} s")
    if notes:
        ax.text(0.02, 0.02, ", ".join(notes), transform=ax.transAxes, fontsize=8)
    ax.set_xlabel("Re")
    ax.set_ylabel("Im")
    ax.axhline(0, color="0.7", lw=0.5)
    ax.axvline(0, color="0.7", lw=0.5)
    ax.legend(loc="best", fontsize=8)
    # The stability margins live near the critical point and the unit circle: frame them, even
    # when an integrator sends the low-frequency end of the curve far away.
    theta = np.linspace(0.0, 2.0 * np.pi, 200)
    ax.plot(np.cos(theta), np.sin(theta), color="0.75", lw=0.6, ls=":", label="|L| = 1")
    finite = np.isfinite(re) & np.isfinite(im)
    if finite.any():
        reach = float(np.percentile(np.hypot(re[finite], im[finite]), 95))
        span = min(max(2.5, 1.1 * reach), 5.0)
        ax.set_xlim(-span, span)
        ax.set_ylim(-span, span)
        ax.set_aspect("equal", adjustable="box")


def _bode(fig: Any, plot: Mapping[str, Any]) -> None:
    omega, mag, phase = _array(plot, "omega_rad_s"), _array(plot, "mag_db"), _array(plot, "phase_deg")
    _same_length(plot, ("omega_rad_s", omega), ("mag_db", mag), ("phase_deg", phase))
    if (omega <= 0).any():
        raise ReportError("plot['omega_rad_s']: expected positive frequencies for a log axis", field="omega_rad_s")
    top, bottom = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)
    top.semilogx(omega, mag, lw=1.2)
    top.axhline(0, color="0.5", lw=0.6)
    top.set_ylabel("|L| [dB]")
    bottom.semilogx(omega, phase, lw=1.2)
    bottom.axhline(-180, color="0.5", lw=0.6)
    bottom.set_ylabel("phase [deg]")
    bottom.set_xlabel("omega [rad/s]")
    _plain_log(top.xaxis)
    _plain_log(bottom.xaxis)
    for w in plot.get("crossovers_rad_s") or []:
        for ax in (top, bottom):
            ax.axvline(float(w), color="tab:red", ls="--", lw=0.8)
    delay = _number(plot, "delay_s")
    if delay is not None:
        top.text(0.01, 0.05, f"delay {delay:.4g} s", transform=top.transAxes, fontsize=8)
    for ax in (top, bottom):
        ax.grid(True, which="major", alpha=0.3)


def _points(panel: Mapping[str, Any], dim: str) -> np.ndarray:
    try:
        pairs = [
            [float(b), float("inf") if d in ("inf", None) else float(d)] for b, d in panel["dims"][dim]
        ]
    except (TypeError, ValueError, KeyError) as err:
        raise ReportError(f"plot['panels'][..]['dims'][{dim!r}]: expected [[birth, death], ...] ({err})", field="panels") from err
    return np.array(pairs, dtype=float).reshape(-1, 2)


def _diagrams(fig: Any, plot: Mapping[str, Any]) -> None:
    panels = plot.get("panels")
    if not isinstance(panels, Sequence) or not panels:
        raise ReportError("plot['panels']: expected a non-empty list of {title, dims}", field="panels")
    all_points = []
    for panel in panels:
        if not isinstance(panel, Mapping) or not isinstance(panel.get("dims"), Mapping):
            raise ReportError("plot['panels']: each panel needs 'dims': {dimension: [[b, d], ...]}", field="panels")
        all_points.extend(_points(panel, dim) for dim in panel["dims"])
    stacked = np.concatenate(all_points) if all_points else np.zeros((0, 2))
    finite = stacked[np.isfinite(stacked)]
    hi = float(finite.max()) if finite.size else 1.0
    lo = float(finite.min()) if finite.size else 0.0
    pad = 0.1 * max(hi - lo, 1e-9)
    inf_level = hi + 2 * pad
    for index, panel in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), index + 1)
        ax.plot([lo - pad, inf_level], [lo - pad, inf_level], color="0.6", lw=0.8)
        ax.axhline(inf_level, color="0.8", lw=0.6, ls=":")
        for dim in sorted(panel["dims"], key=str):
            pts = _points(panel, dim)
            deaths = np.where(np.isinf(pts[:, 1]), inf_level, pts[:, 1]) if len(pts) else pts[:, 1]
            ax.scatter(pts[:, 0], deaths, s=14, label=_plain(f"H{dim}"))
        ax.set_title(str(panel.get("title", "")), fontsize=9, parse_math=False)
        ax.set_xlabel("birth")
        if index == 0:
            ax.set_ylabel("death (dotted line: inf)")
        ax.set_xlim(lo - pad, inf_level + pad)
        ax.set_ylim(lo - pad, inf_level + pad)
        ax.legend(loc="lower right", fontsize=7)


def _heatmap(fig: Any, plot: Mapping[str, Any]) -> None:
    x, y = _array(plot, "x"), _array(plot, "y")
    try:
        values = np.array(
            [[float("nan") if v is None or v == "nan" else float(v) for v in row] for row in plot["values"]],
            dtype=float,
        )
    except (KeyError, TypeError, ValueError) as err:
        raise ReportError(f"plot['values']: expected len(y) lists of len(x) numbers ({err})", field="values") from err
    if values.shape != (len(y), len(x)):
        raise ReportError(
            f"plot['values']: expected shape (len(y), len(x)) = {(len(y), len(x))}, got {values.shape}",
            field="values",
        )
    ax = fig.add_subplot(1, 1, 1)
    mesh = ax.pcolormesh(x, y, np.ma.masked_invalid(values), shading="auto", cmap="viridis")
    fig.colorbar(mesh, ax=ax)
    level = _number(plot, "contour_level")
    if level is not None and len(x) > 1 and len(y) > 1 and np.nanmin(values) < level < np.nanmax(values):
        ax.contour(x, y, np.ma.masked_invalid(values), levels=[level], colors="white", linewidths=1.2)
    ax.set_xlabel(str(plot.get("xlabel", "")), parse_math=False)
    ax.set_ylabel(str(plot.get("ylabel", "")), parse_math=False)


def _series(fig: Any, plot: Mapping[str, Any]) -> None:
    x = _array(plot, "x")
    ys = plot.get("ys")
    if not isinstance(ys, Mapping) or not ys:
        raise ReportError("plot['ys']: expected a non-empty {label: values} mapping", field="ys")
    ax = fig.add_subplot(1, 1, 1)
    for label, values in ys.items():
        y = _array({"type": "series", str(label): values}, str(label), allow_inf=True)
        _same_length(plot, ("x", x), (f"ys[{label!r}]", y))
        ax.plot(x, y, "o-", ms=2.5, lw=1.0, label=_plain(label))
    if plot.get("logx"):
        ax.set_xscale("log")
        _plain_log(ax.xaxis)
    if plot.get("logy"):
        ax.set_yscale("log")
        _plain_log(ax.yaxis)
    ax.set_xlabel(str(plot.get("xlabel", "")), parse_math=False)
    ax.set_ylabel(str(plot.get("ylabel", "")), parse_math=False)
    ax.legend(loc="best", fontsize=8)
    ax.grid(True, which="major", alpha=0.3)


def _stability_chart(fig: Any, plot: Mapping[str, Any]) -> None:
    lo, hi = _array(plot, "lo_s"), _array(plot, "hi_s", allow_inf=True)
    counts = _array(plot, "rhp_roots", allow_inf=True)
    _same_length(plot, ("lo_s", lo), ("hi_s", hi), ("rhp_roots", counts))
    if not len(lo):
        raise ReportError("plot['lo_s']: expected at least one interval", field="lo_s")
    if (hi < lo).any():
        raise ReportError("plot['hi_s']: an interval ends before it starts", field="hi_s")
    switches = _array(plot, "switch_delays_s") if plot.get("switch_delays_s") is not None else np.zeros(0)
    directions = _array(plot, "switch_directions") if plot.get("switch_directions") is not None else np.zeros(len(switches))
    _same_length(plot, ("switch_delays_s", switches), ("switch_directions", directions))
    finite_ends = [v for v in (*lo, *hi[np.isfinite(hi)], *switches) if math.isfinite(v)]
    top = _number(plot, "max_delay_s") or (max(finite_ends) if finite_ends else 1.0)
    claimed = plot.get("claimed_range_s")
    c_lo = c_hi = None
    if claimed is not None:
        pair = _array({"claimed_range_s": claimed}, "claimed_range_s", allow_inf=True)
        if len(pair) != 2:
            raise ReportError("plot['claimed_range_s']: expected [lo, hi]", field="claimed_range_s")
        c_lo, c_hi = float(pair[0]), float(pair[1])
        if math.isfinite(c_hi):
            top = max(top, c_hi)
    top = top * 1.05 if top > 0 else 1.0
    finite_counts = counts[np.isfinite(counts)]
    ceiling = (float(finite_counts.max()) if finite_counts.size else 0.0) + 2.0
    ax = fig.add_subplot(1, 1, 1)
    if c_lo is not None and c_hi is not None:
        ax.axvspan(c_lo, min(c_hi, top), color="tab:orange", alpha=0.18,
                   label=f"claimed range [{c_lo:.4g}, {c_hi:.4g})" if math.isfinite(c_hi) else "claimed range [0, inf)")
    xs, ys = [], []
    for a, b, n in zip(lo, hi, counts):
        b = min(b, top)
        if a >= top:
            break
        level = ceiling if math.isinf(n) else n
        xs += [a, b]
        ys += [level, level]
    ax.plot(xs, ys, "-", color="tab:blue", lw=1.6, label="RHP roots (inf drawn at the top)")
    for d, k in zip(switches, directions):
        if d <= top:
            colour = "tab:red" if k > 0 else ("tab:green" if k < 0 else "0.4")
            ax.axvline(d, color=colour, ls="--", lw=0.8)
    if len(switches):
        ax.plot([], [], "--", color="tab:red", lw=0.8, label="switch: roots enter (red) / leave (green)")
    ax.set_xlim(0.0, top)
    ax.set_ylim(-0.3, ceiling + 0.5)
    ax.set_xlabel("delay [s]")
    ax.set_ylabel("closed-loop RHP roots")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(True, which="major", alpha=0.3)


_RENDERERS: dict[str, Callable[[Any, Mapping[str, Any]], None]] = {
    "convergence": _convergence,
    "nyquist": _nyquist,
    "bode": _bode,
    "diagrams": _diagrams,
    "heatmap": _heatmap,
    "series": _series,
    "stability_chart": _stability_chart,
}

#: The plot types a report can draw.
PLOT_TYPES: tuple[str, ...] = tuple(sorted(_RENDERERS))


def render_png(plot: Mapping[str, Any]) -> bytes:
    """The PNG image of one plot dict (see the module docstring for the fields)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not isinstance(plot, Mapping):
        raise ReportError(f"plot: expected a dict, got {type(plot).__name__}", field="plot")
    kind = plot.get("type")
    try:
        renderer = _RENDERERS[kind]
    except (KeyError, TypeError):
        raise ReportError(f"plot['type']={kind!r}: expected one of {list(PLOT_TYPES)}", field="type") from None
    size = (_SIZE_IN[0], _SIZE_IN[1] * (1.5 if kind == "bode" else 1.0))
    fig = Figure(figsize=size, dpi=_DPI)
    FigureCanvasAgg(fig)
    renderer(fig, plot)
    titled = bool(plot.get("title"))
    if titled:
        fig.suptitle(str(plot["title"]), fontsize=10, parse_math=False)
    # Fixed margins, not tight_layout: that measures every tick label and doubles the cost.
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.13 if kind != "bode" else 0.09,
                        top=0.88 if titled else 0.95, wspace=0.3, hspace=0.3)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=_DPI)
    return buffer.getvalue()


def render_base64(plot: Mapping[str, Any]) -> str:
    """:func:`render_png` as base64 text, for an inline ``data:image/png;base64,`` URI."""
    return base64.b64encode(render_png(plot)).decode("ascii")
