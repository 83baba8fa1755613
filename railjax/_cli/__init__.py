"""The `railjax` command: critical speeds, bifurcation diagrams, sweeps, conicity, a demo.

A program, not library code: it enables float64 at startup, writes files, and turns user
mistakes (unknown model, bad `--set`, missing file) into one line on standard error and
exit code 2; a computation that fails exits with 1. `main(argv)` returns the exit code, so
tests call it in-process.

One module per command. A command module defines `NAME`, `HELP`, `DESCRIPTION`,
`add_arguments(parser)` and `run(args) -> int`, and plugs in with one line in `COMMANDS`.
Shared pieces: `_parsing` (exit codes, `UserError`, `--set` overrides, models, output
files), `_progress` (the stage display) and `_figures` (matplotlib helpers).
"""

import argparse
import sys

from . import _conicity, _critical_speed, _demo, _diagram, _models, _stability_map, _sweep
from ._parsing import EXIT_FAILED, EXIT_OK, EXIT_USAGE, PROG, Parser, UserError, echo

__all__ = ["COMMANDS", "EXIT_FAILED", "EXIT_OK", "EXIT_USAGE", "UserError", "build_parser", "main"]

# The commands, in the order `railjax --help` lists them.
COMMANDS = (_critical_speed, _diagram, _sweep, _stability_map, _conicity, _demo, _models)


def build_parser() -> Parser:
    """The argument parser of the `railjax` command."""
    from .. import __version__

    parser = Parser(
        prog=PROG,
        description="railjax: critical speeds and bifurcation diagrams of railway vehicles "
                    "(differentiable continuation in JAX).",
        epilog="Run `railjax COMMAND --help` for the options of a command.",
    )
    parser.add_argument("--version", action="version", version=f"railjax {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help="show Python tracebacks instead of one-line errors")
    _add_store_arguments(parser, None, False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for command in COMMANDS:
        p = sub.add_parser(command.NAME, help=command.HELP, description=command.DESCRIPTION)
        command.add_arguments(p)
        # Accepted after the command too (`railjax critical-speed coach --kernel-store DIR`);
        # SUPPRESS keeps a value given before the command.
        _add_store_arguments(p, argparse.SUPPRESS, argparse.SUPPRESS)
        p.set_defaults(run=command.run)
    return parser


def _add_store_arguments(parser, store_default, flag_default) -> None:
    parser.add_argument("--kernel-store", default=store_default, metavar="DIR",
                        help="keep compiled kernels here so that the next run starts warm "
                             "(default $RAILJAX_KERNEL_STORE, else ~/.cache/railjax/kernels)")
    parser.add_argument("--no-kernel-store", action="store_true", default=flag_default,
                        help="compile everything afresh and store nothing")
    parser.add_argument("--threads", type=int, default=store_default, metavar="N",
                        help="CPU threads of JAX's computations (default $RAILJAX_THREADS, "
                             "else JAX's: one per CPU). 1 runs the steps of mid-size models "
                             "(coach, coach-3d) in 0.6-0.75x the time on a 2-core machine; "
                             "compilation and large models (train-2) take longer on fewer")


def _set_threads(threads) -> None:
    """JAX's CPU threads from `--threads`, else `$RAILJAX_THREADS`, else JAX's own choice
    (before the first computation; a no-op in a process that has computed already, e.g. a
    test)."""
    import os

    from .._cpu import set_cpu_threads

    if threads is None:
        env = os.environ.get("RAILJAX_THREADS", "").strip()
        if not env:
            return
        try:
            threads = int(env)
        except ValueError:
            raise UserError(f"RAILJAX_THREADS must be a positive integer, got {env!r}") from None
    try:
        set_cpu_threads(threads)
    except ValueError as e:
        raise UserError(f"--threads: {e}") from None


def main(argv=None) -> int:
    """Run the `railjax` command with `argv` (default `sys.argv[1:]`); return the exit code."""
    import jax

    # A program may set global JAX options; float64 is what every railjax routine needs.
    jax.config.update("jax_enable_x64", True)
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in argv
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return EXIT_USAGE
        _set_threads(args.threads)
        if not args.no_kernel_store:
            from .._kernels import use_kernel_store

            try:
                use_kernel_store(args.kernel_store)
            except OSError as e:  # a read-only home, say: run without a store
                echo(f"{PROG}: note: no kernel store ({e}); compiling afresh", err=True)
        return args.run(args)
    except UserError as e:
        if debug:
            raise
        echo(f"{PROG}: error: {e}", err=True)
        return EXIT_USAGE
    except SystemExit as e:  # --help and --version
        return int(e.code or 0) if isinstance(e.code, int) else EXIT_USAGE
    except KeyboardInterrupt:
        echo(f"{PROG}: interrupted", err=True)
        return 130
    except (RuntimeError, ValueError, FloatingPointError) as e:
        if debug:
            raise
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        echo(f"{PROG}: error: the computation failed: {first} (rerun with --debug for the "
             "traceback)", err=True)
        return EXIT_FAILED
    finally:
        from .._kernels import disable_kernel_store

        disable_kernel_store()  # an in-process caller gets its JAX cache settings back
