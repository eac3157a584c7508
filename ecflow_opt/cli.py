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
    demos = sub.add_parser("collect-demos", help="record Meta-World scripted-expert videos (no actions) as .npz")
    demos.add_argument("--tasks", default="paper", help="comma-separated tasks, or 'paper' for the paper's nine")
    demos.add_argument("--seeds", default="0-4", help="e.g. 0-4 or 0,3,5-7")
    demos.add_argument("--out", default="demos", help="output folder (existing demos are skipped)")
    demos.add_argument("--camera", default="corner")
    demos.add_argument("--width", type=int, default=320)
    demos.add_argument("--height", type=int, default=240)
    demos.add_argument("--every", type=int, default=1, help="keep every k-th frame")
    tr = sub.add_parser("train", help="train the flow model on a flow dataset (resumes an interrupted run)")
    tr.add_argument("--data", required=True, help="flow dataset folder (ecflow data ...)")
    tr.add_argument("--config", required=True, help="YAML config, e.g. models/metaworld.yaml")
    tr.add_argument("--out", help="output folder (default: the config's path without .yaml)")
    tr.add_argument("--steps", type=int, help="stop after this many steps in total (the config's by default)")
    sub.add_parser("metaworld", add_help=False,
                   help="evaluate on Meta-World (python -m ecflow_opt.eval.metaworld; 'ecflow metaworld --help')")
    sub.add_parser("data", add_help=False,
                   help="flow datasets: collect-metaworld, build, info ('ecflow data --help')")
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["metaworld"]:
        from .eval.metaworld import main as metaworld_main

        return metaworld_main(argv[1:])
    if argv[:1] == ["data"]:
        from .data.cli import main as data_main

        return data_main(argv[1:])
    args = parser.parse_args(argv)
    if args.command == "demo":
        from .demo import run_demo

        return run_demo(args.robot, args.seed)
    if args.command == "train":
        from pathlib import Path

        from .errors import ECFlowError
        from .learn import load_config, train

        try:
            out = Path(args.out) if args.out else Path(args.config).with_suffix("")
            release = train(args.data, load_config(args.config), out, steps=args.steps)
        except ECFlowError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        print(f"model written to {release}")
        return 0
    if args.command == "collect-demos":
        from .eval.metaworld import parse_seeds, parse_tasks
        from .sim.demos import collect_demos

        paths = collect_demos(parse_tasks(args.tasks), parse_seeds(args.seeds), args.out, camera=args.camera,
                              width=args.width, height=args.height, every=args.every)
        print(f"{len(paths)} demos in {args.out}")
        return 0
    return 1


if __name__ == "__main__":
    sys.exit(main())
