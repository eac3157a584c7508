"""The ``ecflow`` command line."""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ecflow", description="EC-Flow to robot motion")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="solve a synthetic EC-Flow scene in every mode and print the result")
    demo.add_argument("--robot", default="franka", help="franka, sawyer or a URDF path (default franka)")
    demo.add_argument("--seed", type=int, default=0)
    sub.add_parser("metaworld", add_help=False,
                   help="evaluate on Meta-World (python -m ecflow_opt.eval.metaworld; 'ecflow metaworld --help')")
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["metaworld"]:
        from .eval.metaworld import main as metaworld_main

        return metaworld_main(argv[1:])
    args = parser.parse_args(argv)
    if args.command == "demo":
        from .demo import run_demo

        return run_demo(args.robot, args.seed)
    return 1


if __name__ == "__main__":
    sys.exit(main())
