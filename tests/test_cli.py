"""The `railjax` command: exit codes, one-line errors, JSON summaries, files written."""

import json
import subprocess
import sys

import pytest
from test_io import compute_toy

import railjax as rj
from railjax._cli import main

SUBCOMMANDS = ("critical-speed", "diagram", "sweep", "conicity", "demo", "models")


def _one_line_error(capsys, code, argv, *needles):
    assert main(argv) == code
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("railjax: error: ")
    for needle in needles:
        assert needle in lines[0]
    return lines[0]


def test_help(capsys):
    assert main(["--help"]) == 0
    text = capsys.readouterr().out
    for name in SUBCOMMANDS:
        assert name in text
        assert main([name, "--help"]) == 0
        assert "usage: railjax " + name in capsys.readouterr().out
    assert main([]) == 2  # no command: the help, and a usage exit code


@pytest.mark.parametrize(
    "setting, needle",
    [
        ("primary.k_y=abc", "'abc' is not a number"),
        ("primary.k_y=nan", "not a finite number"),
        ("primary.k_y", "expects key=value"),
        ("=3", "expects key=value"),
        ("no_such_parameter=1", "matches no parameter"),
        ("k_y=1", "ambiguous"),
        ("primary.k_y=-5", "k_y"),
    ],
)
def test_bad_set_is_one_line(capsys, setting, needle):
    _one_line_error(capsys, 2, ["critical-speed", "bogie", "--set", setting], needle)


def test_bad_thread_count_from_the_environment(capsys, monkeypatch):
    monkeypatch.setenv("RAILJAX_THREADS", "two")
    _one_line_error(capsys, 2, ["critical-speed", "rjx-w1"], "RAILJAX_THREADS")


def test_user_mistakes_exit_2(capsys, tmp_path):
    _one_line_error(capsys, 2, ["critical-speed", "no-such-model"], "unknown model",
                    "bogie")
    _one_line_error(capsys, 2, ["critical-speed", str(tmp_path / "missing.toml")],
                    "no such file")
    _one_line_error(capsys, 2, ["critical-speed", "--v-range", "80", "20"], "--v-range")
    _one_line_error(capsys, 2, ["critical-speed", "--v-range", "20"], "--v-range")
    _one_line_error(capsys, 2, ["critical-speed", "rjx-w1", "--state", "nope"], "y_ws")
    _one_line_error(capsys, 2, ["critical-speed", "rjx-w1", "--threads", "0"],
                    "threads must be a positive integer")
    _one_line_error(capsys, 2, ["conicity", str(tmp_path / "w.txt"), "uic60"], "no such")
    _one_line_error(capsys, 2, ["diagram", "--from", str(tmp_path / "r.npz")], "no such file")
    _one_line_error(capsys, 2, ["sweep", "--param", "k=1:2"], "KEY=LO:HI:N")
    _one_line_error(capsys, 2, ["sweep", "--param", "primary.k_y=1:2:x"], "integer")
    _one_line_error(capsys, 2, ["frobnicate"], "invalid choice")
    bad = tmp_path / "bad.txt"
    bad.write_text("y z\n1 2\n")
    _one_line_error(capsys, 2, ["conicity", str(bad), "uic60"], "--units")
    _one_line_error(capsys, 2, ["conicity", str(bad), "uic60", "--units", "mm"], "at least 4")


@pytest.mark.slow  # loads every model, contact tables included
def test_models(capsys):
    assert main(["models"]) == 0
    out = capsys.readouterr().out
    assert "bogie" in out and "rjx-w1" in out


def test_critical_speed_summary_schema(capsys, tmp_path):
    out = tmp_path / "cs"
    code = main(["critical-speed", "rjx-w1", "--no-cycles", "--v-range", "20", "150",
                 "--set", "k_y=3.646e5", "--out", str(out), "--quiet"])
    assert code == 0
    text = capsys.readouterr().out
    assert "m/s" in text and "km/h" in text and "v_lin" in text
    summary = json.loads((out / "summary.json").read_text())
    assert {"railjax_version", "command", "model", "description", "overrides", "v_range_m_s",
            "state", "critical_speeds", "special_points", "files"} <= set(summary)
    assert summary["command"] == "critical-speed" and summary["model"] == "rjx-w1"
    assert summary["overrides"] == {"k_y": 3.646e5}
    speeds = summary["critical_speeds"]
    assert {"v_lin_m_s", "v_lin_km_h", "v_nlin_m_s", "v_nlin_km_h", "hopf_frequency_hz",
            "hopf_type"} <= set(speeds)
    assert 20 < speeds["v_lin_m_s"] < 150
    assert abs(speeds["v_lin_km_h"] - 3.6 * speeds["v_lin_m_s"]) < 1e-9
    assert speeds["v_nlin_m_s"] is None  # --no-cycles: JSON null, not NaN
    assert [p["kind"] for p in summary["special_points"]["equilibria"]] == ["hopf"]
    for name in summary["files"]:
        assert (out / name).stat().st_size > 0
    assert {"summary.json", "diagram.png", "results.npz"} == set(summary["files"])
    saved = rj.io.load(out / "results.npz")
    assert saved["model"] == "rjx-w1"
    assert saved["critical_speeds"].v_lin == pytest.approx(speeds["v_lin_m_s"], abs=0)


@pytest.mark.slow  # default-suite time (CI): run by `pytest -m slow`
def test_diagram_from_saved_results(capsys, tmp_path):
    cs, _ = compute_toy()
    path = rj.io.save({"critical_speeds": cs, "model": "toy", "state_names": ("x", "u"),
                       "overrides": {}}, tmp_path / "results.npz")
    out = tmp_path / "plots"
    assert main(["diagram", "--from", str(path), "--out", str(out), "--speed-unit",
                 "km/h"]) == 0
    for name in ("diagram.png", "eigenvalues.png", "multiplier_moduli.png"):
        assert (out / name).stat().st_size > 5000
    capsys.readouterr()
    cs_file = rj.io.save(cs.equilibria, tmp_path / "eq.npz")
    _one_line_error(capsys, 2, ["diagram", "--from", str(cs_file)], "not a results.npz")


def test_conicity_builtin_profiles(capsys, tmp_path):
    out = tmp_path / "con"
    assert main(["conicity", "s1002", "uic60", "--amplitudes", "2", "3", "--out", str(out),
                 "--no-plot", "--quiet"]) == 0
    data = json.loads((out / "conicity.json").read_text())
    assert {"wheel", "rail", "amplitude_mm", "tan_gamma_e_annex_b", "tan_gamma_e_annex_c",
            "gauge_m", "r0_m", "files"} <= set(data)
    assert data["amplitude_mm"] == [2.0, 3.0]
    # The command reports what the library computes for the same pair ...
    table = rj.contact.contact_geometry(rj.contact.s1002(), rj.contact.uic60(1 / 40))
    for key, method in (("tan_gamma_e_annex_b", rj.contact.KinematicIntegration()),
                        ("tan_gamma_e_annex_c", rj.contact.LinearRegression())):
        lib = [float(rj.contact.table_conicity(table, a, method)) for a in (0.002, 0.003)]
        assert data[key] == pytest.approx(lib, rel=1e-9)
        # ... and S1002 on UIC60 1:40 has tan(gamma_e) ~ 0.18 at 3 mm amplitude.
        assert data[key][1] == pytest.approx(0.18, abs=0.01)
    assert "Annex B" in capsys.readouterr().out


def test_conicity_from_files_in_mm(capsys, tmp_path):
    import numpy as np

    wheel = rj.contact.s1002()
    y, z = wheel.points()
    path = tmp_path / "wheel_mm.csv"
    rows = "\n".join(f"{1e3 * a:.6f},{1e3 * b:.6f}" for a, b in zip(y[::5], z[::5]))
    path.write_text("# S1002 in mm\ny,z\n" + rows + "\n")
    out = tmp_path / "con"
    assert main(["conicity", str(path), "uic60", "--amplitudes", "3", "--no-plot", "--quiet",
                 "--units", "mm", "--out", str(out)]) == 0
    from_file = json.loads((out / "conicity.json").read_text())
    assert "(mm)" in from_file["wheel"]
    # The same S1002, read back from every fifth point in mm: ~0.18 at 3 mm like the builtin.
    assert np.isfinite(from_file["tan_gamma_e_annex_c"][0])
    assert from_file["tan_gamma_e_annex_c"][0] == pytest.approx(0.18, abs=0.01)


@pytest.mark.slow
def test_demo(capsys, tmp_path):
    assert main(["demo", "--out", str(tmp_path), "--quiet"]) == 0
    data = json.loads((tmp_path / "demo_summary.json").read_text())
    assert abs(data["hopf_alpha"]) < 1e-9
    assert abs(data["fold_alpha"] + 1.0) < 1e-6
    assert (tmp_path / "demo_diagram.png").stat().st_size > 5000


def test_subprocess_smoke(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "railjax", "critical-speed", "nosuch"],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        proc.stderr.strip().splitlines()[-1]
    ] and "unknown model 'nosuch'" in proc.stderr
    assert "Traceback" not in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "railjax", "--version"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.startswith("railjax ")


def test_sweep_one_parameter(capsys, tmp_path):
    out = tmp_path / "sweep"
    assert main(["sweep", "rjx-w1", "--no-cycles", "--v-range", "20", "150", "--param",
                 "k_psi=8e5:1.2e6:2", "--out", str(out), "--quiet"]) == 0
    data = json.loads((out / "sweep.json").read_text())
    assert {"axes", "v_lin_m_s", "v_nlin_m_s", "model", "overrides", "files"} <= set(data)
    assert data["axes"] == {"k_psi": [8e5, 1.2e6]}
    v = data["v_lin_m_s"]
    assert len(v) == 2 and 20 < v[0] < v[1] < 150  # a stiffer yaw suspension hunts later
    assert (out / "sweep.png").stat().st_size > 5000
    assert "k_psi" in capsys.readouterr().out


def test_progress_line_without_tqdm(capsys, monkeypatch):
    # Without tqdm, `progress=True` still reports: the last line counts the branch's points.
    import sys

    import jax.numpy as jnp
    from helpers import hopf_cartesian, subcritical_params

    import railjax as rj

    monkeypatch.setitem(sys.modules, "tqdm", None)  # `import tqdm` raises ImportError
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)
    br = rj.continue_equilibria(hopf_cartesian, jnp.zeros(2), subcritical_params(-0.5),
                                lambda p: p["mu"], p_span=(-0.5, 0.5), ds=0.07, ds_max=0.1,
                                progress=True)
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("continuation:")]
    assert lines and lines[-1].startswith(f"continuation: {int(br.num_points)} points, p=")


@pytest.mark.parametrize("argv", [
    ["--kernel-store", "/tmp/ks", "critical-speed", "coach"],
    ["critical-speed", "coach", "--kernel-store", "/tmp/ks"],
])
def test_kernel_store_option_before_or_after_the_command(argv):
    from railjax._cli import build_parser

    args = build_parser().parse_args(argv)
    assert args.kernel_store == "/tmp/ks" and args.no_kernel_store is False
    args = build_parser().parse_args(["critical-speed", "coach", "--no-kernel-store"])
    assert args.no_kernel_store is True and args.kernel_store is None
