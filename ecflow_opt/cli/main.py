"""The ``ecflow`` command: ``demo``, ``train``, ``collect-demos``, and ``metaworld`` / ``data`` handed on."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..errors import ECFlowError

MODES = ("full", "eef", "per_step")


def _add_demo(sub) -> None:
    demo = sub.add_parser("demo", help="one Meta-World episode with the released flow model: video + flow overlay")
    demo.add_argument("--suite", choices=("metaworld", "robosuite"), default="metaworld",
                      help="robosuite: the Panda at the joint level (the oracle's flow by default; --flow model: "
                           "models/robosuite_50fps_roll25/model.pt, 0.85 on the test seeds: docs/robosuite.md)")
    demo.add_argument("--task", help="the suite's task (default door-open; robosuite: Lift)")
    demo.add_argument("--seed", type=int, default=0, help="layout seed (0-24 were held out of training)")
    demo.add_argument("--flow", choices=("model", "oracle"),
                      help="model: the checkpoint's predicted flow (Meta-World's default); oracle: the scripted "
                           "expert's (robosuite's default)")
    demo.add_argument("--checkpoint", help="a model.pt (default: the suite's release, models/metaworld_realistic/"
                                           "model.pt or models/robosuite_50fps_roll25/model.pt)")
    demo.add_argument("--mode", choices=MODES, default="full")
    demo.add_argument("--out", default="demo", help="output folder (default demo/)")
    demo.add_argument("--format", dest="video_format", choices=("mp4", "gif"), default="mp4")
    demo.add_argument("--max-steps", dest="max_steps", type=int, default=500, help="episode step limit")
    demo.add_argument("--perception", choices=("ideal", "realistic"),
                      help="realistic: a depth sensor model and the robot's kinematic mask, no segmentation "
                           "(default: realistic for a model's flow, ideal for the oracle's)")
    demo.add_argument("--synthetic", action="store_true",
                      help="instead: solve a synthetic scene in every mode (no MuJoCo, no torch)")
    demo.add_argument("--robot", default="franka", help="--synthetic: franka, sawyer or a URDF path")


def _add_collect_demos(sub) -> None:
    demos = sub.add_parser("collect-demos", help="record Meta-World scripted-expert videos (no actions) as .npz")
    demos.add_argument("--tasks", default="paper", help="comma-separated tasks, or 'paper' for the paper's nine")
    demos.add_argument("--seeds", default="0-4", help="e.g. 0-4 or 0,3,5-7")
    demos.add_argument("--out", default="demos", help="output folder (existing demos are skipped)")
    demos.add_argument("--camera", default="corner")
    demos.add_argument("--width", type=int, default=320)
    demos.add_argument("--height", type=int, default=240)
    demos.add_argument("--every", type=int, default=1, help="keep every k-th frame")


def _add_train(sub) -> None:
    tr = sub.add_parser("train", help="train the flow model on a flow dataset (resumes an interrupted run)")
    tr.add_argument("--data", required=True, help="flow dataset folder (ecflow data ...)")
    tr.add_argument("--config", required=True, help="YAML config, e.g. models/metaworld.yaml")
    tr.add_argument("--out", help="output folder (default: the config's path without .yaml)")
    tr.add_argument("--steps", type=int, help="stop after this many steps in total (the config's by default)")
    tr.add_argument("--init", help="start a new run from this released model.pt's weights (warm restart, "
                                   "fine-tuning); the schedule starts afresh")
    tr.add_argument("--threads", type=int, help="torch CPU threads (the config's by default) per process; a "
                                                "resumed run may change it")
    tr.add_argument("--nproc", type=int, default=1, help="data-parallel processes on this machine (PyTorch DDP: "
                                                         "gloo on CPUs, NCCL with one GPU each); for several "
                                                         "machines use torchrun -m ecflow_opt.cli train ...")
    tr.add_argument("--device", choices=("cpu", "cuda"), default="cpu")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ecflow", description="EC-Flow to robot motion")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_demo(sub)
    _add_collect_demos(sub)
    _add_train(sub)
    sub.add_parser("metaworld", add_help=False,
                   help="evaluate on Meta-World (python -m ecflow_opt.eval.metaworld; 'ecflow metaworld --help')")
    sub.add_parser("data", add_help=False,
                   help="flow datasets: collect-metaworld, build, info ('ecflow data --help')")
    return parser


def _demo(args) -> int:
    from ..demo import run_metaworld_demo, run_robosuite_demo, run_synthetic_demo

    if args.synthetic:
        return run_synthetic_demo(args.robot, args.seed)
    flow = args.flow or ("oracle" if args.suite == "robosuite" else "model")
    perception = args.perception or ("realistic" if flow == "model" else "ideal")
    if args.suite == "robosuite":
        record = run_robosuite_demo(args.task or "Lift", args.seed, args.out, args.video_format,
                                    perception=perception, flow=flow, checkpoint=args.checkpoint)
        took = f"{record['seconds_simulated']:.1f} s"
    else:
        record = run_metaworld_demo(args.task or "door-open", args.seed, flow, args.checkpoint, args.mode, args.out,
                                    args.video_format, args.max_steps, perception=perception)
        took = f"{record['steps']} steps"
    print(f"{record['task']} seed {record['seed']}: {'success' if record['success'] else 'failure'} "
          f"after {took}, {record['plans']} plan(s) ({record['status']})")
    for kind, path in record["files"].items():
        print(f"  {kind}: {path}")
    return 0


def _train(args) -> int:
    from ..learn.config import load_config
    from ..learn.train import train

    out = Path(args.out) if args.out else Path(args.config).with_suffix("")
    release = train(args.data, load_config(args.config), out, steps=args.steps, init=args.init,
                    threads=args.threads, nproc=args.nproc, device=args.device)
    if os.environ.get("RANK", "0") == "0":  # under torchrun, the first process speaks for all
        print(f"model written to {release}")
    return 0


def _collect_demos(args) -> int:
    from ..eval.selection import parse_seeds, parse_tasks
    from ..sim.demos import collect_demos

    paths = collect_demos(parse_tasks(args.tasks), parse_seeds(args.seeds), args.out, camera=args.camera,
                          width=args.width, height=args.height, every=args.every)
    print(f"{len(paths)} demos in {args.out}")
    return 0


COMMANDS = {"demo": _demo, "train": _train, "collect-demos": _collect_demos}


def main(argv: list[str] | None = None) -> int:
    """Run ``ecflow`` with ``argv`` (default: the process's arguments); returns the exit status
    (2 for input the library refused, with its message on stderr)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["metaworld"]:
        from ..eval.metaworld import main as metaworld_main

        return metaworld_main(argv[1:])
    if argv[:1] == ["data"]:
        from .data import main as data_main

        return data_main(argv[1:])
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except ECFlowError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
