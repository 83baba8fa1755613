"""`railjax critical-speed`: v_lin (Hopf point) and v_nlin (fold of the hunting branch) of a
model; also the model arguments and the computation that `diagram` and `sweep` share."""

import argparse
import math

from ._figures import extra_plots, have_matplotlib, plot_diagram_pair, title
from ._parsing import (
    EXIT_OK,
    UserError,
    add_output_arguments,
    check_v_range,
    echo,
    load_model,
    out_dir,
    parse_sets,
    write_json,
    wrote,
)
from ._progress import Progress

NAME = "critical-speed"
HELP = "linear (Hopf) and nonlinear (fold) critical speed of a model"
DESCRIPTION = ("Compute v_lin (the Hopf point of the stationary running) and v_nlin "
               "(the lowest speed at which hunting exists: the fold of the limit-cycle "
               "branch) by continuation in the speed. Prints a table (m/s and km/h) and "
               "writes summary.json, diagram.png and results.npz into --out.")


def add_model_arguments(p: argparse.ArgumentParser, v_default=(5.0, 150.0)) -> None:
    """The model, `--set`, `--v-range`, `--state`, `--no-cycles`, `--out`, `--speed-unit`."""
    p.add_argument("model", nargs="?", default="bogie",
                   help="reference model (see `railjax models`) or a .toml parameter file "
                        "(default: bogie)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter, by its unique field name or a dotted path "
                        "(e.g. --set primary.k_y=2e6 --set mu_n=4500); repeatable")
    p.add_argument("--v-range", nargs=2, type=float, default=v_default, metavar=("LO", "HI"),
                   help=f"speed range in m/s (default: {v_default[0]:g} {v_default[1]:g})")
    p.add_argument("--state", default=None,
                   help="state whose amplitude is shown (default: the leading wheelset's "
                        "lateral displacement y_ws1)")
    p.add_argument("--no-cycles", action="store_true",
                   help="skip the limit-cycle branch (v_lin only, much faster)")
    p.add_argument("--locate-all", action="store_true",
                   help="locate every special point of the hunting branch (folds, torus, "
                        "period doubling), not only the fold at v_nlin; the others are "
                        "otherwise reported between the two branch points around them")
    p.add_argument("--speed-unit", choices=("m/s", "km/h"), default="m/s",
                   help="speed unit of the plots (default m/s)")
    add_output_arguments(p)


add_arguments = add_model_arguments


def compute_critical(args, progress: Progress):
    """Load the model with its overrides and run `rj.critical_speeds` over `--v-range`."""
    import railjax as rj

    overrides = parse_sets(args.set)
    v_range = check_v_range(args.v_range)
    model = load_model(args.model, overrides)
    if args.state is not None and args.state not in model.state_names:
        raise UserError(f"--state {args.state!r}: the states of {model.name} are "
                        f"{', '.join(model.state_names)}")
    what = "equilibria and Hopf point" if args.no_cycles else \
        "equilibria, Hopf point and the hunting branch (limit cycles)"
    with progress.stage(f"{model.name}: continuing {what} for "
                        f"{v_range[0]:g}-{v_range[1]:g} m/s (the first run compiles)",
                        live=False):
        cs = rj.critical_speeds(model, v_range=v_range, cycles=not args.no_cycles,
                                state=args.state, progress=not progress.quiet,
                                locate="all" if getattr(args, "locate_all", False)
                                else "lowest_fold")
    return model, overrides, v_range, cs


def _speed_row(label, v):
    if v is None or not math.isfinite(v):
        return f"  {label:<22}{'-':>10}{'-':>10}"
    return f"  {label:<22}{v:10.2f}{3.6 * v:10.1f}"


def print_table(model, cs) -> None:
    echo(f"{model.name}: {model.description}")
    echo(f"  {'':<22}{'m/s':>10}{'km/h':>10}")
    echo(_speed_row("v_lin  (Hopf point)", cs.v_lin))
    echo(_speed_row("v_nlin (fold, hunting)", cs.v_nlin))
    extra = []
    if math.isfinite(cs.hopf_frequency):
        extra.append(f"hunting frequency at v_lin: {cs.hopf_frequency:.3g} Hz")
    if cs.hopf_type not in ("none", "unknown"):
        extra.append(f"Hopf bifurcation: {cs.hopf_type}")
    if math.isfinite(cs.fold_amplitude) and cs.fold_amplitude > 0:
        extra.append(f"amplitude at the fold: max |{cs.state}| = {1e3 * cs.fold_amplitude:.2f} mm")
    for line in extra:
        echo(f"  {line}")
    note = cs.diagnostics.get("note")
    if note:
        echo(f"  note: {note}")


def _summary(command, model, overrides, v_range, cs, files) -> dict:
    import railjax as rj

    return {
        "railjax_version": rj.__version__,
        "command": command,
        "model": model.name,
        "description": model.description,
        "overrides": overrides,
        "v_range_m_s": list(v_range),
        "state": cs.state,
        "critical_speeds": cs.summary(),
        "special_points": {
            "equilibria": [{"kind": s.kind, "speed_m_s": s.p, "converged": s.converged}
                           for s in cs.equilibria.special_points],
            "cycles": [] if cs.cycles is None else [
                {"kind": s.kind, "speed_m_s": s.p, "period_s": s.period,
                 "converged": s.converged,
                 "located": not bool(s.result == rj.RESULTS.not_requested)}
                for s in cs.cycles.special_points],
        },
        "files": sorted(files),
    }


def write_critical_outputs(out, command, model, overrides, v_range, cs, speed_unit, full):
    """summary.json, results.npz, diagram.png (and with `full` the extra plots)."""
    from .. import io

    files = ["summary.json", "results.npz"]
    if have_matplotlib():
        plot_diagram_pair(out / "diagram.png", cs, model.state_names, speed_unit,
                          title(model.name, overrides, cs))
        files.append("diagram.png")
        if full:
            files += extra_plots(out, cs, speed_unit)
    io.save({"critical_speeds": cs, "model": model.name, "state_names": model.state_names,
             "overrides": overrides}, out / "results.npz")
    write_json(out / "summary.json", _summary(command, model, overrides, v_range, cs, files))
    return files


def run(args) -> int:
    model, overrides, v_range, cs = compute_critical(args, Progress(args.quiet))
    out = out_dir(args.out)
    files = write_critical_outputs(out, NAME, model, overrides, v_range, cs,
                                   args.speed_unit, full=False)
    print_table(model, cs)
    wrote(out, files)
    return EXIT_OK
