"""The `flexwarp` command line: one tree of sub-commands, one exit-code table.

Each command lives in its own module of this package and defines NAME, HELP, `add_arguments(parser)` and
`run(args) -> int`; optionally `interrupted(args) -> str` (what to type to resume). This module parses, dispatches
and turns errors into exit codes:

| code | meaning |
|---|---|
| 0 | ok |
| 1 | internal error (a bug: one line here, the traceback with FLEXWARP_DEBUG=1) |
| 2 | bad input (file, field and value named in one line) |
| 3 | finished short of the goal: an instance failed (the others ran on), or no `advise` candidate meets the tolerance |
| 130 | interrupted (Ctrl-C); finished work is kept and the message says how to resume |
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings

import flexwarp
from flexwarp.errors import InputError, one_line

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT, EXIT_FAILED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130

COMMAND_MODULES = ("two_link", "run", "plot", "sweep", "advise")
COMMAND_MODULES += ("modes",)  # issue 14 (derivatives)
"""Modules of flexwarp.cli, one per command, in the order of `flexwarp --help`."""


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Shows every option's default and keeps the descriptions' line breaks. An option whose default is None says
    in its own help text what happens without it ("default: not written")."""

    def _get_help_string(self, action):
        if action.default is None:
            return action.help
        return super()._get_help_string(action)


class UsageError(Exception):
    """A command line argparse rejects; reported as one line with exit code 2."""


class Parser(argparse.ArgumentParser):
    """argparse that raises UsageError instead of printing the usage and exiting (main reports it in one line)."""

    def error(self, message):
        raise UsageError(f"{self.prog}: error: {message} (see {self.prog} --help)")


def build_parser():
    p = Parser(prog="flexwarp", description="Batched flexible-manipulator simulation on Warp. Exit codes: 0 ok, "
               "1 internal error, 2 bad input, 3 an instance failed or nothing met the tolerance, 130 interrupted.",
               formatter_class=HelpFormatter)
    p.add_argument("--version", action="version", version=f"flexwarp {flexwarp.__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        mod = importlib.import_module(f"flexwarp.cli.{name}")
        sp = sub.add_parser(mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP),
                            formatter_class=HelpFormatter)
        mod.add_arguments(sp)
        sp.set_defaults(_command=mod, _parser=sp)
    return p


def parse(argv):
    """(command module, args) of a command line; raises UsageError, or SystemExit for --help and --version."""
    args, extra = build_parser().parse_known_args(argv)
    if extra:  # reported by the command's parser, so that the message names the command
        args._parser.error(f"unrecognized arguments: {' '.join(extra)}")
    return args._command, args


def main(argv=None) -> int:
    previous = warnings.formatwarning  # one-line warnings for this command only (issue 17)
    try:
        return _main(argv)
    finally:
        warnings.formatwarning = previous


def _main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        mod, args = parse(argv)
    except UsageError as e:
        print(one_line(e), file=sys.stderr)
        return EXIT_INPUT
    except SystemExit as e:  # --help, --version
        return e.code if isinstance(e.code, int) else EXIT_OK
    warnings.formatwarning = lambda msg, cat, *a, **k: f"flexwarp {mod.NAME}: warning: {msg}\n"  # one line (issue 17)
    try:
        from flexwarp.runtime import init_warp

        init_warp()
        return int(mod.run(args))
    except InputError as e:
        print(f"flexwarp {mod.NAME}: error: {one_line(e)}", file=sys.stderr)  # one line (issue 17)
        return EXIT_INPUT
    except KeyboardInterrupt:
        hint = mod.interrupted(args) if hasattr(mod, "interrupted") else ""
        print(f"\nflexwarp {mod.NAME}: interrupted{'; ' + hint if hint else ''}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as e:  # noqa: BLE001 - the one place that turns a bug into exit code 1
        if os.environ.get("FLEXWARP_DEBUG"):
            raise
        where = f" ({type(e).__name__})"
        print(f"flexwarp {mod.NAME}: internal error{where}: {one_line(e)}; run with FLEXWARP_DEBUG=1 for the traceback",
              file=sys.stderr)
        return EXIT_INTERNAL
