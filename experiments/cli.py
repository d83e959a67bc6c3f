"""The `quadatt` command: simulate, tune, bench, leaderboard, evaluate-agent, paper, headroom.

This module only assembles the subcommands (each command module's ``add_parser``) and
dispatches; the commands share nothing but :mod:`experiments.cliargs`.
"""
from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    from .bench import add_parser as add_bench
    from .headroom import add_parser as add_headroom
    from .leaderboard.cli import add_parser as add_leaderboard
    from .paper.cli import add_parser as add_paper
    from .simulate import add_parser as add_simulate
    from .tune import add_parser as add_tune

    p = argparse.ArgumentParser(prog="quadatt", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    for add in (add_simulate, add_tune, add_bench, add_leaderboard, add_paper, add_headroom):
        add(sub)
    return p


def main(argv=None) -> int:
    """Run one command; returns its exit code (2 for every usage error, argparse's included,
    so a caller of ``main`` sees the code the shell would)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse: usage error (2, message on stderr) or --help (0)
        return exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
