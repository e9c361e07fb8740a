"""The ``clocknet`` command. Exit status: 0 success, 2 bad input, 1 internal failure."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import NoReturn

from netsim.validate import ConfigError

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, status 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="clocknet", description="Clock synchronization experiments in mobile networks.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    demo = sub.add_parser("demo", help="beacons on a random geometric graph of drifting clocks")
    demo.add_argument("--nodes", type=int, default=20, help="number of nodes (default 20)")
    demo.add_argument("--duration-s", type=float, default=60.0, help="simulated seconds (default 60)")
    demo.add_argument("--seed", type=int, default=0, help="run seed (default 0)")
    demo.add_argument("--loss-p", type=float, default=0.1, help="Bernoulli loss probability (default 0.1)")
    demo.add_argument(
        "--mean-delay-s", type=float, default=1e-3, help="mean exponential delay (default 1e-3)"
    )
    demo.add_argument("--out", help="directory to write the trace tables to (Parquet)")
    return parser


def _demo(args: argparse.Namespace) -> None:
    from netsim.demo import build_demo, summarize_demo

    world = build_demo(args.nodes, seed=args.seed, loss_p=args.loss_p, mean_delay_s=args.mean_delay_s)
    world.run(args.duration_s)
    print(summarize_demo(world).to_string())
    if args.out:
        for path in world.trace.write_parquet(args.out):
            print(f"wrote {path}")


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "demo":
            _demo(args)
    except ConfigError as exc:
        print(f"clocknet: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
