"""The ``ecflow`` command line."""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ecflow", description="EC-Flow to robot motion")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("demo", help="solve a synthetic scene and print the result")
    args = parser.parse_args(argv)
    if args.command == "demo":
        from .demo import run_demo

        return run_demo()
    return 1


if __name__ == "__main__":
    sys.exit(main())
