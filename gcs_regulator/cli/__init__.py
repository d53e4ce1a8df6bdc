"""``gcs-regulator`` — one console script, one module per subcommand.

Every :class:`~gcs_regulator.errors.GcsRegulatorError` becomes one line on stderr and exit
code 2; a traceback reaching a user is a bug.
"""

from __future__ import annotations

import argparse
import sys

from ..errors import GcsRegulatorError
from ..validate import join_negative_values
from . import campaign, check, design, fly, identify, mission, plan, replay, reproduce, sim, sweep
from .common import busy

SUBCOMMANDS = (design, check, sim, fly, mission, replay, identify, plan, sweep, campaign, reproduce)
#: each subcommand's exit codes, shown in its --help
EXIT_CODES = {
    "design": "0 printed, 2 bad input",
    "check": "0 feasible, 1 infeasible, 2 bad input",
    "sim": "0 stopped (Ctrl-C or --duration), 2 bad input",
    "fly": "0 completed, 1 refused by the check, 2 bad input, 3 not completed (link error, failsafe), 4 completed but the log is incomplete",
    "replay": "0 done, 2 bad input (no such log, not MCAP, a bad flag)",
    "identify": "0 identified, 2 bad input (no such log, no attitude setpoints, not enough excitation)",
    "plan": "0 a feasible timing was written, 1 none exists, 2 bad input",
    "sweep": "0 done (whatever the success rate), 2 bad input (spec keys or values, flags)",
    "reproduce": "0 written, 2 bad input",
    "campaign": "0 flown (whatever the agreement; failed flights are rows), 2 bad input",
    "mission": "0 done, 2 bad input, 3 link failed (the vehicle keeps its previous mission)",
}


class HelpFormatter(argparse.HelpFormatter):
    """Every option's default in its help line (unless the help already states it)."""

    def _get_help_string(self, action):
        h = action.help or ""
        if "default" in h or action.default in (None, False, argparse.SUPPRESS) or not action.option_strings:
            return h
        return h + " (default: %(default)s)"


class Parser(argparse.ArgumentParser):
    """An argparse parser whose every error is one line on stderr and exit code 2."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


class VersionAction(argparse.Action):
    """``--version``: the installed distribution's version, looked up only when asked
    (importlib.metadata is a tenth of ``check``'s own start-up)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from ..log.provenance import version

        print(f"gcs-regulator {version()}")
        parser.exit()


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The CLI's parser; ``only`` a subcommand's name: that subcommand's parser alone (what
    parsing its own command line needs), else every subcommand's."""
    parser = Parser(
        prog="gcs-regulator",
        description="Output linear regulation with a hybrid Bezier exosystem, over MAVLink.",
        epilog="every subcommand: exit code 2 on bad input (one line on stderr naming what is wrong)",
    )
    parser.add_argument("--version", action=VersionAction, help="show the version and exit")
    sub = parser.add_subparsers(dest="command", required=True)
    for cmd in SUBCOMMANDS:
        if only is None or cmd.__name__.rpartition(".")[2] == only:
            cmd.add_parser(sub)
    for name, p in sub.choices.items():
        p.epilog = (
            (p.epilog + "; ") if p.epilog and "exit codes" not in p.epilog else ""
        ) + f"exit codes: {EXIT_CODES[name]}"
    return parser


#: the subcommands whose work has no progress of its own and can run over ~2 s: an elapsed-time
#: line on a terminal while they run (sweep and campaign count their samples and flights; fly,
#: sim and mission say each step)
SHOWS_ELAPSED = ("check", "plan", "reproduce", "identify", "replay", "design")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv[0] if argv and argv[0] in EXIT_CODES else None)
    for a in argv:  # argparse strips a value "--" and hands the flag an empty list (bpo-14364)
        if a.startswith("--") and a.partition("=")[2] == "--":
            parser.error(f"{a.partition('=')[0]}: expected a value, got '--'")
    args = parser.parse_args(join_negative_values(argv))
    args.argv = argv  # the command line as given (a flight log records it)
    try:
        with busy(args.command if args.command in SHOWS_ELAPSED else None):
            return int(args.func(args))
    except GcsRegulatorError as exc:
        print(f"gcs-regulator {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"gcs-regulator {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of our stdout went away (| head): not an error of ours
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
