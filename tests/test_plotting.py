"""Plots: each function draws on the given Axes with labels, a legend, and renders to PNG."""

import numpy as np
import pytest

import railjax as rj

pytest.importorskip("matplotlib")
from matplotlib.figure import Figure  # noqa: E402
from test_io import compute_toy  # noqa: E402


def _ax():
    fig = Figure(figsize=(6, 4), layout="constrained")
    return fig, fig.subplots()


def _render(fig, tmp_path, name):
    path = tmp_path / f"{name}.png"
    fig.savefig(path, dpi=60)
    assert path.stat().st_size > 2000


def test_bifurcation_diagram(tmp_path):
    cs, _ = compute_toy()
    fig, ax = _ax()
    out = rj.plotting.plot_bifurcation_diagram(ax, cs.equilibria, cs.cycles, state="x",
                                               state_names=("x", "u"), amplitude_scale=1.0,
                                               amplitude_label="max |x|")
    assert out is ax
    assert ax.get_xlabel() == "speed v [m/s]" and ax.get_ylabel() == "max |x|"
    styles = {line.get_linestyle() for line in ax.get_lines() if len(line.get_xdata()) > 1}
    assert {"-", "--"} <= styles  # stable solid, unstable dashed
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(lab.startswith("subcritical Hopf, v_lin: v = 10.0 m/s = 36 km/h")
               for lab in labels)
    assert any(lab.startswith("fold of cycles, v_nlin: v = 9.0 m/s") for lab in labels)
    assert {"stable limit cycles", "unstable limit cycles"} <= set(labels)
    tags = {t.get_text() for t in ax.texts}
    assert {"v_lin", "v_nlin"} <= tags
    _render(fig, tmp_path, "diagram")


def test_bifurcation_diagram_km_h_and_labels():
    cs, _ = compute_toy()
    fig, ax = _ax()
    rj.plotting.plot_bifurcation_diagram(ax, cs.equilibria, None, state=0, speed_unit="km/h")
    assert ax.get_xlabel() == "speed v [km/h]" and ax.get_ylabel() == "max |y[0]| [mm]"
    hopf_x = [line.get_xdata()[0] for line in ax.get_lines() if line.get_marker() == "o"]
    assert abs(hopf_x[0] - 36.0) < 1e-6
    fig, ax = _ax()
    rj.plotting.plot_bifurcation_diagram(ax, cs.equilibria, cs.cycles, parameter_label="mu")
    assert ax.get_xlabel() == "mu"
    with pytest.raises(ValueError, match="state_names"):
        rj.plotting.plot_bifurcation_diagram(ax, cs.equilibria, state="y_ws1")
    with pytest.raises(ValueError, match="unknown state"):
        rj.plotting.plot_bifurcation_diagram(ax, cs.equilibria, state="z", state_names="xu")
    with pytest.raises(ValueError, match="speed_unit"):
        rj.plotting.plot_bifurcation_diagram(ax, cs.equilibria, speed_unit="mph")


def test_multipliers_and_moduli(tmp_path):
    cs, cycle = compute_toy()
    fig = Figure(figsize=(12, 4), layout="constrained")
    a, b, c = fig.subplots(1, 3)
    rj.plotting.plot_multipliers(a, cs.cycles)
    assert a.get_xlabel() == "Re μ" and a.get_ylabel() == "Im μ"
    circle = a.get_lines()[0]
    r = np.hypot(circle.get_xdata(), circle.get_ydata())
    assert np.allclose(r, 1.0)
    assert any("unit circle" in t.get_text() for t in a.get_legend().get_texts())
    rj.plotting.plot_multipliers(b, cycle)
    rj.plotting.plot_multiplier_moduli(c, cs.cycles, num=2)
    assert c.get_yscale() == "log" and c.get_xlabel() == "speed v [m/s]"
    assert any("fold" in t.get_text() for t in c.get_legend().get_texts())
    _render(fig, tmp_path, "multipliers")


def test_eigenvalues_and_orbit(tmp_path):
    cs, cycle = compute_toy()
    fig = Figure(figsize=(12, 4), layout="constrained")
    a, b, c = fig.subplots(1, 3)
    rj.plotting.plot_eigenvalues(a, cs.equilibria)
    assert a.get_ylabel() == "Re λ [1/s]"
    assert any("Hopf" in t.get_text() for t in a.texts)
    rj.plotting.plot_orbit(b, cycle, "x", "u", state_names=("x", "u"))
    xs, ys = b.get_lines()[0].get_data()
    assert np.allclose(np.hypot(xs, ys), np.hypot(xs[0], ys[0]), atol=1e-6)  # a circle
    assert "period T" in b.get_title()
    rj.plotting.plot_orbit(c, cycle, 0, None, scale=1e3, unit="mm")
    assert c.get_xlabel() == "time t [s]" and c.get_ylabel() == "y[0] [mm]"
    _render(fig, tmp_path, "eigen_orbit")


def test_sweep_heatmap(tmp_path):
    fig, ax = _ax()
    z = np.array([[50.0, 55.0, np.nan], [60.0, 65.0, 70.0]])
    rj.plotting.plot_sweep_heatmap(ax, z, x=[1.0, 2.0, 3.0], y=[0.1, 0.2], xlabel="c_y [N s/m]",
                                   ylabel="k_y [N/m]", label="v_lin [m/s]")
    assert ax.get_xlabel() == "c_y [N s/m]"
    texts = [t.get_text() for t in ax.texts]
    assert "n/a" in texts and "65" in texts
    with pytest.raises(ValueError, match="2-d"):
        rj.plotting.plot_sweep_heatmap(ax, np.zeros(3))
    _render(fig, tmp_path, "heatmap")


@pytest.mark.slow  # builds a contact table
def test_contact_geometry_reexport(tmp_path):
    y = np.linspace(-0.008, 0.008, 161)
    table = rj.contact.contact_geometry(rj.contact.s1002(), rj.contact.uic60(), y=y,
                                        smoothing=2e-4)
    fig = Figure(figsize=(10, 4), layout="constrained")
    axes = fig.subplots(1, 2)
    rj.plotting.plot_contact_geometry(tuple(axes), table)
    assert axes[0].get_xlabel() and axes[1].get_xlabel()
    _render(fig, tmp_path, "contact")


def test_sweep_heatmap_from_sweep_result():
    from test_io import _small_sweep

    result = _small_sweep()
    fig, ax = _ax()
    rj.plotting.plot_sweep_heatmap(ax, result, "v")
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("c", "k")
    assert "20.2" in [t.get_text() for t in ax.texts]
    with pytest.raises(ValueError, match="unknown field"):
        rj.plotting.plot_sweep_heatmap(ax, result, "nope")
