"""Plots of railjax results, each drawn on a matplotlib `Axes` the caller owns.

matplotlib is an optional dependency (`pip install railjax[plot]`), imported inside the
functions only. Every function takes `ax` first, draws with labels, units and a legend, and
returns `ax`, so figures compose:

```python
import matplotlib.pyplot as plt
fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5))
rj.plotting.plot_bifurcation_diagram(a, branch, cycles, state="y_ws1", state_names=names)
rj.plotting.plot_multipliers(b, cycles)
fig.savefig("diagram.png", dpi=150)
```

The bifurcation diagram follows Figs. 3 and 6 of W. Schupp (DLR), "Railway Vehicle Dynamics,
Multibody Systems, and Bifurcation Analysis": the maximum lateral displacement of a wheelset
against the speed, stable solutions solid and unstable ones dashed, the Hopf point (`v_lin`)
and the fold of cycles (`v_nlin`) marked with their speeds.
"""

import numpy as np

from ._results import RESULTS
from .continuation._branch import state_index as _state_index

_SPEED_FACTORS = {"m/s": 1.0, "km/h": 3.6}
_EQ_COLOR = "black"
_CYCLE_COLOR = "tab:blue"
_HOPF_COLOR = "tab:red"
_FOLD_COLOR = "tab:orange"


def _speed_factor(speed_unit: str) -> float:
    if speed_unit not in _SPEED_FACTORS:
        raise ValueError(f"speed_unit must be 'm/s' or 'km/h', got {speed_unit!r}")
    return _SPEED_FACTORS[speed_unit]


def _parameter_axis(speed_unit: str, parameter_label: str | None) -> tuple[float, str]:
    """Scale and axis label of the continuation parameter (a speed unless labelled)."""
    if parameter_label is not None:
        return 1.0, parameter_label
    return _speed_factor(speed_unit), f"speed v [{speed_unit}]"


def _format_parameter(p: float, speed_unit: str, parameter_label: str | None) -> str:
    if parameter_label is not None:
        symbol = parameter_label.split(" [")[0].split()[-1]
        return f"{symbol} = {p:.4g}"
    return f"v = {p:.1f} m/s = {3.6 * p:.0f} km/h"


def _draw_branch(ax, x, y, stable, color, breaks=(), lw=1.8):
    """Draw a branch solid where stable and dashed where unstable.

    Where the stability changes between two points, both pieces end at a common break
    point: the special point (Hopf, fold) in `breaks` that lies between them, else the
    midpoint, so that the change of line style sits at the bifurcation."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    stable = np.asarray(stable, dtype=bool)
    if x.size == 0:
        return
    pieces, cur = [], ([x[0]], [y[0]], bool(stable[0]))
    for k in range(1, x.size):
        if stable[k] != stable[k - 1]:
            lo, hi = sorted((x[k - 1], x[k]))
            # A fold lies just outside its two neighbours' parameter interval.
            width = hi - lo
            mid = 0.5 * (x[k - 1] + x[k])
            near = [(abs(bx - mid), bx, by) for bx, by in breaks
                    if lo - width <= bx <= hi + width]
            if near:
                _, bx, by = min(near)
            else:
                bx, by = mid, 0.5 * (y[k - 1] + y[k])
            cur[0].append(bx)
            cur[1].append(by)
            pieces.append(cur)
            cur = ([bx], [by], bool(stable[k]))
        cur[0].append(x[k])
        cur[1].append(y[k])
    pieces.append(cur)
    for px, py, s in pieces:
        ax.plot(px, py, color=color, lw=lw, ls="-" if s else "--")


def _nearest_amplitude(cycles, sp, i_state: int) -> float:
    """Amplitude of the cycle branch at a special point (for placing its marker): the mean
    of the two branch points that bracket it."""
    amp = np.asarray(cycles.amplitude)[:, i_state]
    i = min(max(sp.index, 0), len(amp) - 1)
    return float(0.5 * (amp[i] + amp[min(i + 1, len(amp) - 1)]))


def _bracketed(sp) -> bool:
    result = getattr(sp, "result", None)
    return result is not None and bool(result == RESULTS.not_requested)


def _distinct(points, rtol: float = 1e-6) -> list:
    """Special points without repeats (the same kind at the same parameter, which a
    branch that passes a point twice reports twice)."""
    out = []
    for sp in points:
        if not any(q.kind == sp.kind and abs(q.p - sp.p) <= rtol * (1 + abs(sp.p))
                   for q in out):
            out.append(sp)
    return out


def _hopf_kind(sp, cycles) -> str:
    """"subcritical " or "supercritical ": from the cycle branch when there is one (the
    cycles emanate below the Hopf parameter for a subcritical point), else from the sign of
    the first Lyapunov coefficient (which needs a C^3 vector field to mean anything)."""
    if cycles is not None:
        p = np.asarray(cycles.p)
        near = p[: min(3, len(p))]
        if near.size and abs(float(near[0]) - sp.p) < 0.05 * (1 + abs(sp.p)):
            return "subcritical " if float(near[-1]) < sp.p else "supercritical "
    return {True: "subcritical ", False: "supercritical ", None: ""}[sp.subcritical]


def plot_bifurcation_diagram(
    ax,
    equilibria,
    cycles=None,
    *,
    state=0,
    state_names=None,
    speed_unit: str = "m/s",
    parameter_label: str | None = None,
    amplitude_scale: float = 1e3,
    amplitude_label: str | None = None,
    annotate: bool = True,
    legend: bool = True,
):
    """The bifurcation diagram: max |displacement| of one state against the speed.

    As in Schupp's Figs. 3 and 6, left (see the module docstring). Equilibria (black) are
    drawn at `|y_i|`, limit cycles (blue) at their amplitude `max_t |y_i(t)|`; stable pieces
    are solid and unstable ones dashed. Hopf points of the equilibrium branch (`v_lin`) and
    folds of the cycle branch (`v_nlin`) get a marker and a label with their speed in m/s and
    km/h.

    **Arguments:**

    - `ax`: a matplotlib `Axes`.
    - `equilibria`: an `EquilibriumBranch` (from `continue_equilibria`).
    - `cycles`: a `CycleBranch` (from `continue_cycles`), or `None`.
    - `state`: the state to plot, an index or a name from `state_names` (`"y_ws1"`, the
        lateral displacement of the leading wheelset, for the vehicle models).
    - `state_names`: the names of the states (`model.state_names`), for `state` and labels.
    - `speed_unit`: `"m/s"` or `"km/h"` on the horizontal axis.
    - `parameter_label`: a label for a continuation parameter that is not a speed (for
        example `"mu"`); then no unit conversion is done.
    - `amplitude_scale`: factor applied to the displacement (default `1e3`: metres to mm).
    - `amplitude_label`: the vertical axis label (default `"max |y_ws1| [mm]"`).
    - `annotate`: tag the special points on the curves (`v_lin`, `v_nlin`); their values
        are in the legend.
    - `legend`: draw a legend.

    **Returns:** `ax`.

    **Raises:** `ValueError` for an unknown state or speed unit.
    """
    from matplotlib.lines import Line2D

    xs, xlabel = _parameter_axis(speed_unit, parameter_label)
    y_eq = np.asarray(equilibria.y)
    i, name = _state_index(state, state_names, y_eq.shape[1])
    p = np.asarray(equilibria.p)
    eq_breaks = [(xs * sp.p, amplitude_scale * abs(float(sp.y[i])))
                 for sp in equilibria.special_points]
    _draw_branch(ax, xs * p, amplitude_scale * np.abs(y_eq[:, i]), equilibria.stable,
                 _EQ_COLOR, eq_breaks)
    handles = [
        Line2D([], [], color=_EQ_COLOR, ls="-", label="stable equilibria"),
        Line2D([], [], color=_EQ_COLOR, ls="--", label="unstable equilibria"),
    ]
    if cycles is not None:
        amp = np.asarray(cycles.amplitude)[:, i]
        cycle_breaks = [(xs * sp.p, amplitude_scale * _nearest_amplitude(cycles, sp, i))
                        for sp in cycles.special_points]
        _draw_branch(ax, xs * np.asarray(cycles.p), amplitude_scale * amp, cycles.stable,
                     _CYCLE_COLOR, cycle_breaks)
        handles += [
            Line2D([], [], color=_CYCLE_COLOR, ls="-", label="stable limit cycles"),
            Line2D([], [], color=_CYCLE_COLOR, ls="--", label="unstable limit cycles"),
        ]
    speed = parameter_label is None
    # (p, amplitude, colour, marker, legend text, tag on the curve or None)
    marks = []
    hopfs = sorted((sp for sp in equilibria.special_points if sp.kind == "hopf"),
                   key=lambda sp: sp.p)
    for k, sp in enumerate(hopfs):
        first = k == 0 and speed
        marks.append((sp.p, abs(float(sp.y[i])), _HOPF_COLOR, "o",
                      f"{_hopf_kind(sp, cycles)}Hopf" + (", v_lin" if first else "") + ": "
                      + _format_parameter(sp.p, speed_unit, parameter_label),
                      ("v_lin" if first else "Hopf") if k == 0 else None))
    for sp in _distinct(s for s in equilibria.special_points if s.kind == "fold"):
        marks.append((sp.p, abs(float(sp.y[i])), _EQ_COLOR, "s", "fold of equilibria: "
                      + _format_parameter(sp.p, speed_unit, parameter_label), None))
    if cycles is not None:
        points = _distinct(cycles.special_points)
        folds = [sp for sp in points if sp.kind == "fold"]
        # v_nlin is the lowest fold of the hunting branch; other folds (and the branch's
        # other special points) are grouped into one legend entry per kind.
        lowest = min(folds, key=lambda sp: sp.p) if folds else None
        if lowest is not None:
            marks.append((lowest.p, _nearest_amplitude(cycles, lowest, i), _FOLD_COLOR, "D",
                          "fold of cycles" + (", v_nlin" if speed else "") + ": "
                          + _format_parameter(lowest.p, speed_unit, parameter_label),
                          "v_nlin" if speed else "fold"))
        groups = {"fold": ("other folds of cycles", "tab:brown", "D"),
                  "branch_point": ("branch points of cycles", "tab:purple", "P"),
                  "period_doubling": ("period doubling", "tab:green", "v"),
                  "neimark_sacker": ("Neimark-Sacker", "tab:olive", "^")}
        for kind, (text, color, marker) in groups.items():
            rest = sorted((sp for sp in points if sp.kind == kind and sp is not lowest),
                          key=lambda sp: sp.p)
            if not rest:
                continue
            # "~" marks a point detected and left between its branch points (`locate`).
            values = ", ".join(("~" if _bracketed(sp) else "") + f"{xs * sp.p:.4g}"
                               for sp in rest[:4])
            values += ", ..." if len(rest) > 4 else ""
            unit = "" if parameter_label else f" {speed_unit}"
            for k, sp in enumerate(rest):
                marks.append((sp.p, _nearest_amplitude(cycles, sp, i), color, marker,
                              f"{text}: {values}{unit}" if k == 0 else None, None))
    for pk, ak, color, marker, label, tag in marks:
        # The values go into the legend, which cannot overlap the curves; the marker itself
        # gets a short tag (v_lin, v_nlin) at most.
        ax.plot(xs * pk, amplitude_scale * ak, marker=marker, color=color, ms=8,
                ls="none", zorder=5)
        if label is not None:
            handles.append(Line2D([], [], marker=marker, color=color, ls="none", ms=8,
                                  label=label))
        if annotate and tag is not None:
            right = color == _HOPF_COLOR
            ax.annotate(tag, (xs * pk, amplitude_scale * ak), xytext=(8, 14) if right
                        else (-10, 6), textcoords="offset points", fontsize=9, color=color,
                        ha="left" if right else "right", fontweight="bold")
    if amplitude_label is None:
        unit = {1e3: " [mm]", 1.0: " [m]"}.get(amplitude_scale, "")
        amplitude_label = f"max |{name}|{unit}"
    ax.set_xlabel(xlabel)
    ax.set_ylabel(amplitude_label)
    ax.set_ylim(bottom=min(0.0, ax.get_ylim()[0]))
    ax.grid(True, alpha=0.3)
    if legend:
        ax.legend(handles=handles, loc="best", fontsize=8.5, framealpha=0.9)
    return ax


def _multiplier_rows(cycles_or_cycle):
    """`(p, multipliers)` as 1-d and 2-d arrays; `p` is `None` for a single `Cycle`."""
    mu = np.asarray(cycles_or_cycle.multipliers)
    if mu.ndim == 1:
        return None, mu[None, :]
    return np.asarray(cycles_or_cycle.p), mu


def plot_multipliers(
    ax,
    cycles_or_cycle,
    *,
    speed_unit: str = "m/s",
    parameter_label: str | None = None,
    limit: float | None = None,
    cmap: str = "viridis",
    colorbar: bool = True,
):
    """Floquet multipliers in the complex plane, with the unit circle (Schupp, Fig. 6, right).

    A cycle is stable iff all its multipliers except the trivial one (at 1) lie inside the
    unit circle. For a `CycleBranch`, each cycle's multipliers are coloured by its speed.

    **Arguments:**

    - `ax`: a matplotlib `Axes`.
    - `cycles_or_cycle`: a `CycleBranch` or a single `Cycle`.
    - `speed_unit`, `parameter_label`: as in `plot_bifurcation_diagram` (colour bar label).
    - `limit`: half-width of the square view; default: fit the multipliers, at most 3
        (strongly unstable multipliers beyond it are counted in the title).
    - `cmap`: colour map for the parameter.
    - `colorbar`: add a colour bar for the parameter (branches only).

    **Returns:** `ax`.
    """
    p, mu = _multiplier_rows(cycles_or_cycle)
    mod = np.abs(mu)
    finite = np.isfinite(mod)
    if limit is None:
        big = float(np.max(mod[finite])) if np.any(finite) else 1.0
        limit = min(max(1.25, 1.1 * big), 3.0)
    theta = np.linspace(0.0, 2 * np.pi, 400)
    ax.plot(np.cos(theta), np.sin(theta), color="0.3", lw=1.0, label="unit circle |μ| = 1")
    ax.axhline(0.0, color="0.8", lw=0.6, zorder=0)
    ax.axvline(0.0, color="0.8", lw=0.6, zorder=0)
    if p is None:
        ax.plot(mu.real.ravel(), mu.imag.ravel(), "o", color=_CYCLE_COLOR, ms=6,
                label="Floquet multipliers")
    else:
        xs, xlabel = _parameter_axis(speed_unit, parameter_label)
        c = np.repeat(xs * p[:, None], mu.shape[1], axis=1)
        sc = ax.scatter(mu.real.ravel(), mu.imag.ravel(), c=c.ravel(), cmap=cmap, s=12,
                        label="Floquet multipliers")
        if colorbar:
            ax.figure.colorbar(sc, ax=ax, label=xlabel, shrink=0.85)
    ax.plot([1.0], [0.0], "x", color="k", ms=8, mew=1.5, label="trivial multiplier 1")
    ax.set_xlim(-limit, limit)
    ax.set_ylim(-limit, limit)
    ax.set_aspect("equal")
    ax.set_xlabel("Re μ")
    ax.set_ylabel("Im μ")
    outside = int(np.sum(mod[finite] > limit))
    title = "Floquet multipliers"
    if outside:
        title += f" ({outside} beyond |μ| > {limit:.3g}, not shown)"
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower left", fontsize=8, framealpha=0.9)
    return ax


def plot_multiplier_moduli(
    ax,
    cycles,
    *,
    num: int = 4,
    speed_unit: str = "m/s",
    parameter_label: str | None = None,
    log: bool = True,
):
    """Moduli of the largest Floquet multipliers along a cycle branch.

    The multipliers are sorted by decreasing modulus at every cycle; the `num` largest are
    drawn against the parameter, with `|μ| = 1` as the stability boundary, and the branch's
    special points (fold, period doubling, ...) as vertical lines. On a stable cycle all but
    the trivial multiplier (`|μ| = 1`) lie below that line.

    **Arguments:**

    - `ax`: a matplotlib `Axes`.
    - `cycles`: a `CycleBranch`.
    - `num`: how many of the largest moduli to draw.
    - `speed_unit`, `parameter_label`: as in `plot_bifurcation_diagram`.
    - `log`: logarithmic vertical axis.

    **Returns:** `ax`.
    """
    xs, xlabel = _parameter_axis(speed_unit, parameter_label)
    p = xs * np.asarray(cycles.p)
    mod = np.abs(np.asarray(cycles.multipliers))
    num = min(num, mod.shape[1])
    colors = ["tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive"]
    for k in range(num):
        ax.plot(p, mod[:, k], ".-", color=colors[k % len(colors)], ms=3, lw=1.2,
                label=f"|μ| rank {k + 1}" + (" (largest)" if k == 0 else ""))
    ax.axhline(1.0, color="k", lw=1.0, ls="--", label="|μ| = 1 (stability boundary)")
    for sp in cycles.special_points:
        value = _format_parameter(sp.p, speed_unit, parameter_label)
        text = f"{sp.kind.replace('_', ' ')}: {value}"
        ax.axvline(xs * sp.p, color=_FOLD_COLOR, lw=1.0, ls=":", label=text)
    if log:
        ax.set_yscale("log")
        # Strongly damped modes have moduli near 0 (1e-20 and below); show six decades
        # below the unit circle at most, so the multipliers near it stay readable.
        shown = mod[:, :num][np.isfinite(mod[:, :num]) & (mod[:, :num] > 0)]
        if shown.size:
            ax.set_ylim(max(float(shown.min()) / 2, 1e-6), 2 * max(float(shown.max()), 1.0))
    ax.set_xlabel(xlabel)
    ax.set_ylabel("Floquet multiplier modulus |μ|")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="lower right", framealpha=0.9)
    return ax


def plot_eigenvalues(
    ax,
    equilibria,
    *,
    speed_unit: str = "m/s",
    parameter_label: str | None = None,
    num_shown: int | None = None,
):
    """Real parts of the Jacobian's eigenvalues along an equilibrium branch.

    An equilibrium is stable where all real parts are negative; at a Hopf point a complex
    pair crosses zero (marked, with its frequency). The vertical range is fitted to the
    `num_shown` eigenvalues with the largest real parts, since stiff modes (real parts of
    -1e3 1/s and below) would otherwise squash the crossing; the others run off the bottom.

    **Arguments:**

    - `ax`: a matplotlib `Axes`.
    - `equilibria`: an `EquilibriumBranch`.
    - `speed_unit`, `parameter_label`: as in `plot_bifurcation_diagram`.
    - `num_shown`: how many of the leading eigenvalues set the vertical range (default:
        a third of them, at least 2).

    **Returns:** `ax`.
    """
    xs, xlabel = _parameter_axis(speed_unit, parameter_label)
    p = xs * np.asarray(equilibria.p)
    ev = np.asarray(equilibria.eigenvalues)
    re = ev.real
    n = re.shape[1]
    for k in range(n):
        cplx = np.abs(ev[:, k].imag) > 1e-8 * (1.0 + np.abs(ev[:, k]))
        lead = k < 2
        ax.plot(p, re[:, k], color="tab:red" if lead else "0.45", lw=1.6 if lead else 0.9,
                ls="-" if np.mean(cplx) > 0.5 else "-.")
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], color="tab:red", lw=1.6, label="leading eigenvalues"),
        Line2D([], [], color="0.45", lw=0.9, label="other eigenvalues"),
        Line2D([], [], color="0.45", lw=0.9, ls="-.", label="(dash-dot: real eigenvalue)"),
    ]
    ax.axhline(0.0, color="k", lw=1.0)
    for sp in equilibria.special_points:
        if sp.kind != "hopf":
            continue
        ax.plot(xs * sp.p, 0.0, "o", color=_HOPF_COLOR, ms=8, zorder=5)
        ax.annotate(f"Hopf: {_format_parameter(sp.p, speed_unit, parameter_label)}\n"
                    f"f = {sp.frequency:.3g} Hz", (xs * sp.p, 0.0), xytext=(10, 12),
                    textcoords="offset points", fontsize=8.5, color=_HOPF_COLOR,
                    bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": _HOPF_COLOR,
                          "lw": 0.6})
        handles.append(Line2D([], [], marker="o", color=_HOPF_COLOR, ls="none",
                              label="Hopf point"))
    if num_shown is None:
        num_shown = max(2, n // 3)
    shown = re[:, : min(num_shown, n)]
    shown = shown[np.isfinite(shown)]
    if shown.size:
        lo, hi = float(np.min(shown)), float(np.max(shown))
        span = max(hi - lo, 1e-12)
        ax.set_ylim(lo - 0.08 * span, max(hi, 0.0) + 0.08 * span)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("Re λ [1/s]" if parameter_label is None else "Re λ")
    ax.grid(True, alpha=0.3)
    ax.legend(handles=handles, fontsize=8, loc="best", framealpha=0.9)
    return ax


def plot_orbit(
    ax,
    cycle,
    i=0,
    j=1,
    *,
    state_names=None,
    num: int = 400,
    scale: float = 1.0,
    unit: str = "",
):
    """A limit cycle over one period: state `j` against state `i`, or `y_i(t)` if `j=None`.

    The point where the orbit crosses its Poincare section (`cycle.y0`) is marked.

    **Arguments:**

    - `ax`: a matplotlib `Axes`.
    - `cycle`: a `Cycle` (from `find_cycle`); it integrates the orbit itself.
    - `i`, `j`: the states (indices or names from `state_names`); `j=None` plots `y_i`
        against time.
    - `state_names`: the names of the states, for names and labels.
    - `num`: samples over the period.
    - `scale`, `unit`: factor and unit string applied to the states (`1e3`, `"mm"`).

    **Returns:** `ax`.
    """
    ts, ys = cycle.orbit(num)
    ts, ys = np.asarray(ts), np.asarray(ys)
    n = ys.shape[1]
    ii, name_i = _state_index(i, state_names, n)
    suffix = f" [{unit}]" if unit else ""
    period = float(cycle.period)
    stable = "stable" if bool(cycle.stable) else "unstable"
    if j is None:
        ax.plot(ts, scale * ys[:, ii], color=_CYCLE_COLOR, lw=1.6, label=name_i)
        ax.plot(0.0, scale * ys[0, ii], "o", color=_HOPF_COLOR, label="section point y0")
        ax.set_xlabel("time t [s]")
        ax.set_ylabel(name_i + suffix)
    else:
        jj, name_j = _state_index(j, state_names, n)
        ax.plot(scale * ys[:, ii], scale * ys[:, jj], color=_CYCLE_COLOR, lw=1.6,
                label="orbit over one period")
        ax.plot(scale * ys[0, ii], scale * ys[0, jj], "o", color=_HOPF_COLOR,
                label="section point y0")
        ax.set_xlabel(name_i + suffix)
        ax.set_ylabel(name_j + suffix)
    ax.set_title(f"{stable} limit cycle, period T = {period:.4g} s "
                 f"(f = {1.0 / period:.3g} Hz)", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right", framealpha=0.9)
    return ax


def plot_sweep_heatmap(
    ax,
    result,
    field: str | None = None,
    *,
    x=None,
    y=None,
    xlabel: str | None = None,
    ylabel: str | None = None,
    label: str | None = None,
    scale: float = 1.0,
    cmap: str = "viridis",
    annotate: bool | None = None,
):
    """A heatmap of a two-parameter sweep (for example the critical speed over two
    suspension parameters).

    **Arguments:**

    - `ax`: a matplotlib `Axes`.
    - `result`: a `SweepResult` of `rj.sweep` over two parameters (failed points are
        drawn grey), a dict of 2-d grids (`{"v_lin": ..., "v_nlin": ...}`), or one 2-d
        array of values `z[a, b]` (`a` along `y`, `b` along `x`).
    - `field`: which output to draw when there are several (default: the first).
    - `x`, `y`: the swept values of the second and first axis (default: the sweep's axes,
        else indices); pass them to rescale (for example to MN/m).
    - `xlabel`, `ylabel`, `label`: axis and colour bar labels.
    - `scale`: factor applied to the values (`3.6` for m/s to km/h).
    - `cmap`: colour map; NaN cells (failed points) are drawn grey.
    - `annotate`: write each cell's value (default: when there are at most 12 x 12 cells).

    **Returns:** `ax`.
    """
    grid, field, x, y, xlabel, ylabel = _sweep_grid(result, field, x, y, xlabel, ylabel)
    label = label or field
    z = scale * np.asarray(grid, dtype=float)
    if z.ndim != 2:
        raise ValueError(f"plot_sweep_heatmap needs a 2-d grid, got shape {z.shape}")
    ny, nx = z.shape
    x = np.arange(nx) if x is None else np.asarray(x, dtype=float)
    y = np.arange(ny) if y is None else np.asarray(y, dtype=float)
    import matplotlib

    cm = matplotlib.colormaps[cmap].copy()
    cm.set_bad("0.75")
    mesh = ax.pcolormesh(_edges(x), _edges(y), np.ma.masked_invalid(z), cmap=cm,
                         shading="flat")
    ax.figure.colorbar(mesh, ax=ax, label=label or "value")
    if annotate is None:
        annotate = nx <= 12 and ny <= 12
    if annotate:
        finite = z[np.isfinite(z)]
        mid = 0.5 * (finite.min() + finite.max()) if finite.size else 0.0
        for a in range(ny):
            for b in range(nx):
                txt = "n/a" if not np.isfinite(z[a, b]) else f"{z[a, b]:.3g}"
                ax.text(x[b], y[a], txt, ha="center", va="center", fontsize=7.5,
                        color="white" if np.isfinite(z[a, b]) and z[a, b] < mid else "black")
    ax.set_xlabel(xlabel or "parameter 2")
    ax.set_ylabel(ylabel or "parameter 1")
    return ax


def _edges(c: np.ndarray) -> np.ndarray:
    """Cell edges around centres `c` (midpoints, extrapolated at the ends)."""
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def _sweep_grid(result, field, x, y, xlabel, ylabel):
    """The 2-d grid to draw and its axes: from a `SweepResult`, a dict of grids, or an
    array."""
    from .sweeps import SweepResult

    if isinstance(result, SweepResult):
        if len(result.axes) != 2:
            raise ValueError(f"plot_sweep_heatmap needs a sweep over two parameters, got "
                             f"{len(result.axes)}")
        grid, field = _sweep_grid(result.outputs, field, x, y, xlabel, ylabel)[:2]
        grid = np.where(np.asarray(result.ok), np.asarray(grid, dtype=float), np.nan)
        y = result.axes[0] if y is None else y
        x = result.axes[1] if x is None else x
        ylabel = result.names[0] if ylabel is None else ylabel
        xlabel = result.names[1] if xlabel is None else xlabel
        return grid, field, x, y, xlabel, ylabel
    if isinstance(result, dict):
        if field is None:
            field = next(iter(result))
        if field not in result:
            raise ValueError(f"unknown field {field!r}; the sweep holds {tuple(result)}")
        return np.asarray(result[field]), field, x, y, xlabel, ylabel
    return np.asarray(result), field, x, y, xlabel, ylabel


def plot_contact_geometry(ax, table, **kwargs):
    """The contact-geometry figure (Schupp, Fig. 2): `railjax.contact.plot_contact_geometry`.

    Re-exported here so that all plots live in one namespace; see that function for the
    arguments.
    """
    from .contact import plot_contact_geometry as _plot

    return _plot(ax, table, **kwargs)


def plot_stability_map(ax, smap, *, speed_unit: str = "m/s", param_label: str | None = None,
                       param_scale: float = 1.0, shade: bool = True, annotate: bool = True):
    """A stability map: `v_lin` and `v_nlin` against the second parameter.

    The Hopf curve (`v_lin`) is red, the fold-of-cycles curve (`v_nlin`) orange; the bistable
    band between them (stable stationary running and stable hunting) is shaded; Bautin points
    (where the onset of hunting turns from sub- to supercritical), cusps and the curves' turning
    points are marked; the linearly stable region below `v_lin` is labelled.

    **Arguments:**

    - `ax`: a matplotlib `Axes`.
    - `smap`: a `StabilityMap` (`rj.stability_map`).
    - `speed_unit`: "m/s" or "km/h".
    - `param_label`: the parameter axis label (default: the map's parameter name).
    - `param_scale`: factor applied to the parameter values (e.g. `1e-6` for MN m/rad).
    - `shade`, `annotate`: shade the bistable band; label the regions.

    **Returns:** `ax`.
    """
    k_v = _speed_factor(speed_unit)

    def xy(curve):
        k = int(curve.num_points)
        return (np.asarray(curve.p2)[:k] * param_scale, np.asarray(curve.p)[:k] * k_v)

    x_h, v_h = xy(smap.hopf)
    ax.plot(x_h, v_h, color=_HOPF_COLOR, lw=2.0, label="$v_{lin}$ (Hopf curve)")
    marks = list(smap.hopf.special_points)
    if smap.folds is not None:
        x_f, v_f = xy(smap.folds)
        ax.plot(x_f, v_f, color=_FOLD_COLOR, lw=2.0, label="$v_{nlin}$ (fold of cycles)")
        marks += list(smap.folds.special_points)
        if shade and x_f.size > 1 and x_h.size > 1:
            order_h, order_f = np.argsort(x_h), np.argsort(x_f)
            lo = max(x_h.min(), x_f.min())
            hi = min(x_h.max(), x_f.max())
            grid = np.linspace(lo, hi, 200)
            top = np.interp(grid, x_h[order_h], v_h[order_h])
            bottom = np.interp(grid, x_f[order_f], v_f[order_f])
            ax.fill_between(grid, bottom, top, where=top >= bottom, color=_FOLD_COLOR,
                            alpha=0.2, lw=0, label="bistable (hunting or not)")
    styles = {"bautin": ("D", "black", "Bautin"), "cusp": ("^", "tab:purple", "cusp"),
              "fold": ("s", "tab:gray", "turning point"),
              "zero_hopf": ("v", "tab:green", "zero-Hopf"),
              "bogdanov_takens": ("X", "tab:brown", "Bogdanov-Takens")}
    seen = set()
    for s in marks:
        if s.kind not in styles:
            continue
        marker, color, label = styles[s.kind]
        ax.plot([s.p2 * param_scale], [s.p * k_v], marker=marker, color=color, ls="none",
                ms=7, label=None if s.kind in seen else label)
        seen.add(s.kind)
    if annotate and x_h.size:
        i = int(np.argmin(v_h))
        ax.text(x_h[i], 0.5 * v_h[i], "linearly stable", ha="center", va="center",
                fontsize=9)
        j = int(np.argmax(v_h))
        ax.text(x_h[j], v_h[j], "  unstable above", ha="left", va="bottom", fontsize=9)
    ax.set_xlabel(param_label if param_label is not None else smap.param)
    ax.set_ylabel(f"critical speed [{speed_unit}]")
    ax.set_ylim(bottom=0.0)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return ax
