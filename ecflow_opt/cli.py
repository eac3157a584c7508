"""The ``ecflow`` command line."""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ecflow", description="EC-Flow to robot motion")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="one Meta-World episode with the released flow model: video + flow overlay")
    demo.add_argument("--task", default="door-open", help="Meta-World task (default door-open)")
    demo.add_argument("--seed", type=int, default=0, help="layout seed (0-24 were held out of training)")
    demo.add_argument("--flow", choices=("model", "oracle"), default="model",
                      help="model: the checkpoint's predicted flow; oracle: the scripted expert's")
    demo.add_argument("--checkpoint", help="a model.pt (default: the released models/metaworld_shift/model.pt)")
    demo.add_argument("--mode", choices=("full", "eef", "per_step"), default="full")
    demo.add_argument("--out", default="demo", help="output folder (default demo/)")
    demo.add_argument("--format", dest="video_format", choices=("mp4", "gif"), default="mp4")
    demo.add_argument("--max-steps", dest="max_steps", type=int, default=500, help="episode step limit")
    demo.add_argument("--synthetic", action="store_true",
                      help="instead: solve a synthetic scene in every mode (no MuJoCo, no torch)")
    demo.add_argument("--robot", default="franka", help="--synthetic: franka, sawyer or a URDF path")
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
    tr.add_argument("--init", help="start a new run from this released model.pt's weights (warm restart, "
                                   "fine-tuning); the schedule starts afresh")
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
        from .demo import run_metaworld_demo, run_synthetic_demo
        from .errors import ECFlowError

        if args.synthetic:
            return run_synthetic_demo(args.robot, args.seed)
        try:
            record = run_metaworld_demo(args.task, args.seed, args.flow, args.checkpoint, args.mode, args.out,
                                        args.video_format, args.max_steps)
        except ECFlowError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        print(f"{record['task']} seed {record['seed']}: {'success' if record['success'] else 'failure'} "
              f"after {record['steps']} steps, {record['plans']} plan(s) ({record['status']})")
        for kind, path in record["files"].items():
            print(f"  {kind}: {path}")
        return 0
    if args.command == "train":
        from pathlib import Path

        from .errors import ECFlowError
        from .learn import load_config, train

        try:
            out = Path(args.out) if args.out else Path(args.config).with_suffix("")
            release = train(args.data, load_config(args.config), out, steps=args.steps, init=args.init)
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
