"""The `quadatt` command: simulate, tune, bench, leaderboard, evaluate-agent, paper."""
from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    from . import bench, simulate, tune
    from .leaderboard import cli as leaderboard_cli
    from .paper import cli as paper_cli

    p = argparse.ArgumentParser(prog="quadatt", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    simulate.add_parser(sub)
    tune.add_parser(sub)
    bench.add_parser(sub)
    leaderboard_cli.add_parser(sub)
    paper_cli.add_parser(sub)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
