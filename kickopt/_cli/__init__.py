"""kickopt: simulate, solve and audit set-piece kicks, and drive the referee's wristband.

Each command is a module with ``register(subparsers)``, which adds its parser(s) and sets
``run`` (a function of the parsed arguments returning the exit code) as a default; this table
is the one place commands are listed, and :func:`main` the one place they are dispatched.
Command modules import their heavy dependencies inside ``run``, so that ``kickopt --help``
and a bad flag answer at once.
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
from collections.abc import Sequence

from ._args import EXIT_INTERNAL, EXIT_USAGE, CliError, Parser, quote

COMMANDS = (
    "kickopt._cli._simulate",
    "kickopt._cli._solve",
    "kickopt._cli._reproduce",
    "kickopt._cli._sweep",
    "kickopt._cli._sensitivity",
    "kickopt._cli._fit",
    "vision._cli",
    "device._cli",
)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("kickopt")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown"


def make_parser() -> Parser:
    """The full ``kickopt`` argument parser."""
    parser = Parser(prog="kickopt", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"kickopt {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``kickopt`` console script.

    Arguments:
        argv: arguments (default ``sys.argv[1:]``).

    Returns:
        Exit code: 0 ok, 1 internal error, 2 bad input, 3 no goal (the answer is "no"),
        130 interrupted, 141 its output's reader went away (a broken pipe); the band
        commands have codes of their own (``kickopt band --help``).
    """
    parser = make_parser()
    args = parser.parse_args(argv)
    command = args.command
    try:
        if command != "band":  # the band commands start no JAX
            from .._config import configure_jax

            configure_jax()
        return args.run(args)
    except CliError as exc:
        print(f"kickopt {command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"kickopt {command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (`kickopt ... | head`): not a bug. Point stdout at devnull so
        # that the interpreter's final flush does not raise again (Python docs, "Note on
        # SIGPIPE"), and exit as a shell reports a process killed by SIGPIPE.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE
    except Exception as exc:  # noqa: BLE001 (a bug: say so in one line, not as bad input)
        if os.environ.get("KICKOPT_DEBUG") == "1":
            raise
        if isinstance(exc, OSError) and exc.filename is not None:
            # The file system refused a path the user gave (or one made from it): too long
            # a name, a folder that is not there or cannot be written. Not a bug.
            print(f"kickopt {command}: error: {quote(exc.filename)}: "
                  f"{exc.strerror or exc}", file=sys.stderr)
            return EXIT_USAGE
        message = str(exc).splitlines()[0] if str(exc) else ""
        print(f"kickopt {command}: internal error: {type(exc).__name__}: {message[:200]} "
              "(KICKOPT_DEBUG=1 shows the traceback; please report it)", file=sys.stderr)
        return EXIT_INTERNAL


def console() -> None:
    """The ``kickopt`` console script: :func:`main`, then a prompt exit.

    Tearing down the interpreter with JAX and its compiled programs loaded takes a quarter
    of a second here, as long as the rest of a warm ``kickopt solve``. Every file the CLI
    writes is complete (atomic replace, fsynced logs) before :func:`main` returns, so the
    process flushes its output, waits for any background compile, and ends without it.
    """
    code = main()
    from .. import _programs

    _programs.wait()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (BrokenPipeError, OSError):  # e.g. `kickopt solve | head`: output was cut
            pass
    os._exit(code)


__all__ = ["COMMANDS", "EXIT_USAGE", "CliError", "console", "main", "make_parser"]
