"""Phase-margin maps: effective phase margin and stability over delay x design-parameter grids.

Three methods, each on the same base loop ``C G`` (the design's compensator, controller and
plant; its own delay is ignored, the map's delays replace it):

- ``"direct"``: ``k C G e^{-s dt}``, no delay-aware compensation (the paper's "direct
  compensation", whose margin falls as ``phi_design - 360 f_c dt``);
- ``"ortsf"``: ``C_delay k C G e^{-s dt}`` with the algorithm's compensator
  ``C_delay = (1 + tau_D s)/(1 + tau_D s / K_c)``, ``tau_D = dt`` (alg:ortsf step 2);
- ``"smith"``: the Smith predictor around ``k C`` with the model ``G`` and model delay ``dt``
  (a perfect model unless ``smith_model_delay_s`` fixes the model delay).

``parameter="crossover_rad_s"``: each value ``w`` sets ``k = 1/|C G(j w)|`` so that the
uncompensated loop crosses over at ``w``; ``parameter="k_c"`` (ORTSF only) sweeps ``K_c`` with
``k = 1``. ``"direct"`` and ``"ortsf"`` cells use the exact analysis (:func:`analyze_loop`):
effective PM = min over gain crossovers of ``180 + arg L(j w_i)`` (continuous phase), stability
by the exact Nyquist count. ``"smith"`` cells are numerical (:mod:`._internal.quasi`): PM from
crossovers found on a grid (principal phase), stability from the argument of the two-delay
characteristic quasi-polynomial.

Rows (one per parameter value) run through :func:`onnverify.campaign.map_tasks`, serially, on a
local process pool or on a Dask cluster.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from onnverify.errors import ControlDesignError, InvalidValueError
from onnverify.ortsf._internal.quasi import gain_crossovers_numeric, rhp_count_numeric
from onnverify.ortsf.analysis import analyze_loop
from onnverify.ortsf.compensators import SmithPredictor, ortsf_compensator
from onnverify.ortsf.design import LoopDesign, check_delay

if TYPE_CHECKING:
    import control

__all__ = ["METHODS", "PhaseMarginMap", "phase_margin_map", "plot_phase_margin_map"]

METHODS = ("direct", "ortsf", "smith")
_PARAMETERS = ("crossover_rad_s", "k_c")


@dataclass(frozen=True)
class PhaseMarginMap:
    """``phase_margin_deg[i, j]`` and ``stable[i, j]`` at ``values[i]`` and ``delays_s[j]``.

    Made by :func:`phase_margin_map` (see the module docstring for the three methods).
    ``safe`` is the eq:phase_safe region (stable and effective PM >= ``safe_phase_deg``).

    Attributes:
        design: the base :class:`LoopDesign` (``C_delay C G``); its own delay is ignored.
        method: ``"direct"``, ``"ortsf"`` or ``"smith"`` (``METHODS``).
        parameter: what ``values`` sweep: ``"crossover_rad_s"`` (each value is the gain
            crossover ``w`` in [rad/s] of the uncompensated loop, set by the gain
            ``k = 1/|C G(j w)|``) or ``"k_c"`` (each value is ``K_c`` of alg:ortsf step 2,
            dimensionless, with ``k = 1``; ORTSF only).
        values: the parameter values, one row ``i`` each (units per ``parameter``).
        delays_s: the delays ``Delta t`` in [s], one column ``j`` each.
        phase_margin_deg: ``(len(values), len(delays_s))`` float array of the effective phase
            margin in [deg] (eq:phase_margin): for ``"direct"``/``"ortsf"`` the exact minimum
            over gain crossovers (continuous phase), ``nan`` where the loop is unstable at
            zero delay; for ``"smith"`` the numerical minimum, principal phase in
            [-180, 180). ``inf`` where there is no gain crossover.
        stable: boolean array of the same shape: closed-loop stability at ``delays_s[j]``
            (exact Nyquist count; numerical argument count for ``"smith"``).
        k_c: ``K_c`` of the ORTSF compensator used when ``parameter == "crossover_rad_s"``
            (recorded but unused by ``"direct"``/``"smith"``, and replaced by ``values`` when
            ``parameter == "k_c"``).
        safe_phase_deg: ``phi_safe`` in [deg] (eq:phase_safe), the threshold of ``safe``,
            :meth:`max_safe_delay_s` and the plotted contour; default 20.
    """

    design: LoopDesign
    method: str
    parameter: str
    values: tuple[float, ...]
    delays_s: tuple[float, ...]
    phase_margin_deg: np.ndarray
    stable: np.ndarray
    k_c: float
    safe_phase_deg: float = 20.0

    @property
    def safe(self) -> np.ndarray:
        """Stable with effective phase margin >= ``safe_phase_deg`` (eq:phase_safe)."""
        return self.stable & (self.phase_margin_deg >= self.safe_phase_deg)

    def max_safe_delay_s(self) -> tuple[float, ...]:
        """Per parameter value: the largest grid delay up to which every cell is safe (0 if none)."""
        out = []
        for row in self.safe:
            bad = np.flatnonzero(~row)
            last = (bad[0] - 1) if bad.size else row.size - 1
            out.append(float(self.delays_s[last]) if last >= 0 else 0.0)
        return tuple(out)

    def to_artifact(self, *, max_numbers: int = 2000) -> dict[str, Any]:
        """A ``"heatmap"`` plot dict for certificate reports (unstable cells as None), downsampled."""
        ni, nj = self.phase_margin_deg.shape
        stride = max(1, math.ceil(math.sqrt(ni * nj / max_numbers)))
        pm = np.where(self.stable, self.phase_margin_deg, np.nan)[::stride, ::stride]
        return {
            "type": "heatmap",
            "title": f"effective phase margin [deg], {self.method}",
            "x": [float(v) for v in self.delays_s[::stride]],
            "y": [float(v) for v in self.values[::stride]],
            "values": [[None if not math.isfinite(v) else float(v) for v in row] for row in pm],
            "xlabel": "delay [s]",
            "ylabel": self.parameter,
            "contour_level": self.safe_phase_deg,
        }


def _scaled(design: LoopDesign, gain: float) -> control.TransferFunction:
    import control

    base = design.controller if design.compensator is None else design.compensator * design.controller
    return control.TransferFunction([gain], [1.0]) * base


def _gain_for_crossover(design: LoopDesign, w: float) -> float:
    L = design.with_delay(0.0).frequency_response(w, delay_s=0.0)
    if not np.isfinite(L) or abs(L) == 0:
        raise ControlDesignError(f"crossover_rad_s={w!r}: |C G(jw)| is 0 or infinite there", field="values")
    return 1.0 / abs(complex(L))


def _cell_exact(design: LoopDesign, delay_s: float | None = None) -> tuple[float, bool]:
    a = analyze_loop(design, delay_s=delay_s, allow_unstable=True, gain_margin=False)
    if not a.stable_at_zero_delay:
        return (math.nan, bool(a.stable))
    return (a.phase_margin_deg, bool(a.stable))


def _cell_smith(design: LoopDesign, controller: control.TransferFunction, dt: float, model_delay: float | None) -> tuple[float, bool]:
    sp = SmithPredictor(controller, design.plant, dt if model_delay is None else model_delay)
    mags = np.abs(np.concatenate([design.plant.poles(), controller.poles(), controller.zeros()]))
    mags = mags[mags > 1e-9]
    w_scale = float(np.exp(np.mean(np.log(mags)))) if mags.size else 1.0
    z = rhp_count_numeric(sp.characteristic_terms(design.plant, dt), w_scale=w_scale)
    wc = gain_crossovers_numeric(lambda w: sp.loop_response(design.plant, dt, w), 1e-4 * w_scale, 1e4 * w_scale)
    if wc.size == 0:
        return (math.inf, z == 0)
    phase = np.degrees(np.angle(sp.loop_response(design.plant, dt, wc)))
    pm = (phase + 180.0 + 180.0) % 360.0 - 180.0
    return (float(np.min(pm)), z == 0)


def _row(task: tuple[dict[str, Any], str, str, float, tuple[float, ...], float, float | None]) -> list[tuple[float, bool]]:
    """One row of a map (top-level so that process pools and Dask can pickle it)."""
    design_dict, method, parameter, value, delays, k_c, smith_model_delay = task
    design = LoopDesign.from_dict(design_dict)
    if parameter == "crossover_rad_s":
        gain, kc = _gain_for_crossover(design, value), k_c
    else:
        gain, kc = 1.0, value
    controller = _scaled(design, gain)
    direct = LoopDesign(design.plant, controller, None)  # one rational loop for the whole row
    out = []
    for dt in delays:
        if method == "direct":
            out.append(_cell_exact(direct, dt))
        elif method == "ortsf":
            comp = ortsf_compensator(dt, kc).transfer_function if dt > 0 else None
            out.append(_cell_exact(LoopDesign(design.plant, controller, comp, delay_s=dt)))
        else:
            out.append(_cell_smith(design, controller, dt, smith_model_delay))
    return out


def phase_margin_map(
    design: LoopDesign,
    *,
    delays_s: Any,
    values: Any,
    parameter: str = "crossover_rad_s",
    method: str = "ortsf",
    k_c: float = 2.0,
    smith_model_delay_s: float | None = None,
    safe_phase_deg: float = 20.0,
    scheduler: str | None = None,
    client: Any = None,
    max_workers: int | None = None,
    progress: str | None = None,
) -> PhaseMarginMap:
    """Effective phase margin and stability of ``method`` over ``values x delays_s``.

    See the module docstring for the methods and parameters. ``scheduler``/``client``/
    ``max_workers``/``progress`` go to :func:`onnverify.campaign.map_tasks` (default: serial).

    Args:
        design: the base :class:`LoopDesign` (its compensator, controller and plant form
            ``C G``; its delay is ignored, the grid's delays replace it).
        delays_s: 1-D grid of delays ``Delta t`` in [s], each finite and >= 0 (columns).
        values: 1-D grid of parameter values, each finite and > 0 (rows): gain crossovers in
            [rad/s] for ``parameter="crossover_rad_s"``, ``K_c`` for ``parameter="k_c"``.
        parameter: ``"crossover_rad_s"`` (default) or ``"k_c"`` (only with ``method="ortsf"``).
        method: ``"direct"``, ``"ortsf"`` (default) or ``"smith"``.
        k_c: ``K_c`` > 0 of the ORTSF compensator ``(1 + tau_D s)/(1 + tau_D s / K_c)`` with
            ``tau_D = Delta t`` (alg:ortsf step 2) for ``parameter="crossover_rad_s"``;
            default 2.
        smith_model_delay_s: the Smith predictor's model delay ``dhat`` in [s] (>= 0) for
            every cell; ``None`` (default) uses ``dhat = Delta t`` of each column (a perfect
            model). Only ``method="smith"`` uses it.
        safe_phase_deg: ``phi_safe`` in [deg] (eq:phase_safe) stored on the map; default 20.
        scheduler: address ``"tcp://HOST:PORT"`` of a Dask scheduler to run rows on.
        client: a ``distributed.Client`` to run rows on (not closed here).
        max_workers: local process-pool size; ``None`` (default) runs serially when neither
            ``scheduler`` nor ``client`` is given.
        progress: description for a progress bar on stderr; ``None`` for none.

    Raises :class:`InvalidValueError` for an unknown ``method``/``parameter``, empty or
    non-positive grids or ``k_c <= 0`` and :class:`DelayError` for a bad delay, before any
    cell is computed. An error inside a row (e.g. :class:`ControlDesignError` when
    ``|C G(j w)|`` is 0 or infinite at a requested crossover) arrives as
    :class:`onnverify.errors.TaskFailedError` from :func:`onnverify.campaign.map_tasks`, naming
    the row and chaining the original exception.
    """
    if method not in METHODS:
        raise InvalidValueError(f"method={method!r}: expected one of {METHODS}", field="method")
    if parameter not in _PARAMETERS:
        raise InvalidValueError(f"parameter={parameter!r}: expected one of {_PARAMETERS}", field="parameter")
    if parameter == "k_c" and method != "ortsf":
        raise InvalidValueError(f"parameter='k_c' applies to method='ortsf' only, got method={method!r}", field="parameter")
    delays = tuple(check_delay(d, field=f"delays_s[{i}]") for i, d in enumerate(np.atleast_1d(np.asarray(delays_s, dtype=float))))
    vals = tuple(float(v) for v in np.atleast_1d(np.asarray(values, dtype=float)))
    if not delays or not vals:
        raise InvalidValueError("delays_s/values: expected non-empty grids", field="values")
    for i, v in enumerate(vals):
        if not (math.isfinite(v) and v > 0):
            raise InvalidValueError(f"values[{i}]={v!r}: expected a finite number > 0", field=f"values[{i}]")
    if not (math.isfinite(k_c) and k_c > 0):
        raise InvalidValueError(f"k_c={k_c!r}: expected K_c > 0", field="k_c")
    model_delay = None if smith_model_delay_s is None else check_delay(smith_model_delay_s, field="smith_model_delay_s")
    base = design.to_dict()
    tasks = [(base, method, parameter, v, delays, float(k_c), model_delay) for v in vals]
    from onnverify.campaign import map_tasks

    rows = map_tasks(
        _row, tasks, scheduler=scheduler, client=client,
        max_workers=1 if (max_workers is None and scheduler is None and client is None) else max_workers,
        progress=progress,
    )
    pm = np.asarray([[c[0] for c in row] for row in rows], dtype=float)
    st = np.asarray([[c[1] for c in row] for row in rows], dtype=bool)
    return PhaseMarginMap(design, method, parameter, vals, delays, pm, st, float(k_c), float(safe_phase_deg))


def plot_phase_margin_map(pm_map: PhaseMarginMap, *, ax: Any = None, vmin: float = -30.0, vmax: float = 90.0) -> Any:
    """A matplotlib heatmap of the effective PM (unstable cells grey) with the safety contour.

    Delay on the x axis, ``pm_map.parameter`` on the y axis; the red contour is
    ``PM = pm_map.safe_phase_deg`` (eq:phase_safe), drawn when both grids have > 1 point.

    Args:
        pm_map: the :class:`PhaseMarginMap` to draw.
        ax: a matplotlib ``Axes`` to draw into; ``None`` (default) creates a 6 x 4 inch figure.
        vmin: lower end of the colour scale in [deg]; default -30.
        vmax: upper end of the colour scale in [deg]; default 90.

    Returns:
        The matplotlib ``Figure`` holding ``ax``.
    """
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4))
    x, y = np.asarray(pm_map.delays_s), np.asarray(pm_map.values)
    data = np.ma.masked_where(~pm_map.stable | ~np.isfinite(pm_map.phase_margin_deg), pm_map.phase_margin_deg)
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.75")
    mesh = ax.pcolormesh(x, y, data, shading="nearest", cmap=cmap, vmin=vmin, vmax=vmax)
    ax.figure.colorbar(mesh, ax=ax, label="effective phase margin [deg]")
    if x.size > 1 and y.size > 1:
        filled = np.where(pm_map.stable, pm_map.phase_margin_deg, -1e3)
        filled = np.where(np.isfinite(filled), filled, 1e3)
        ax.contour(x, y, filled, levels=[pm_map.safe_phase_deg], colors="red", linewidths=1.5)
    ax.set_xlabel("delay [s]")
    ax.set_ylabel(pm_map.parameter)
    ax.set_title(f"{pm_map.method}: {pm_map.safe_phase_deg:g} deg line in red, unstable grey")
    return ax.figure
