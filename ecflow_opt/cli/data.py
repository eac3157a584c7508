"""``ecflow data``: build flow datasets.

    ecflow data collect-metaworld --tasks paper --episodes 5 --out data/metaworld
    ecflow data collect-robosuite --tasks Lift,Door,Stack,PickPlaceCan --episodes 5 --out data/robosuite
    ecflow data build VIDEOS --tracker lk --mask simulator --out DATASET
    ecflow data info DATASET [--verify]
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time

from ..data.build import BuildConfig, build_dataset, list_videos
from ..data.masks import MASK_SOURCES
from ..data.sampling import SPREADS
from ..data.store import DEFAULT_SMALL_SIZE, open_dataset
from ..data.tracking import TRACKERS
from ..errors import ECFlowError
from ..parallel import add_executor_arguments


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    return w, h


def _common(p: argparse.ArgumentParser, tracker: str, mask: str) -> None:
    p.add_argument("--out", required=True, help="dataset folder (created, or resumed when it exists)")
    p.add_argument("--tracker", choices=TRACKERS, default=tracker)
    p.add_argument("--mask", choices=MASK_SOURCES, default=mask, help="embodiment mask source for frame 0")
    p.add_argument("--points", type=int, default=1024, help="points tracked per episode")
    p.add_argument("--spread", choices=SPREADS, default="links", help="spread points over links, or uniformly")
    p.add_argument("--small-size", type=_size, default=DEFAULT_SMALL_SIZE, help="model copy size, e.g. 128x96")
    p.add_argument("--seed", type=int, default=0, help="seeds the point sampling")
    p.add_argument("--robot", help="robot for --mask kinematic (franka, sawyer or a URDF)")
    p.add_argument("--mask-dir", help="for --mask image: folder of <video name>.png masks")
    p.add_argument("--checkpoint", help="for --tracker cotracker: a local CoTracker checkpoint")
    p.add_argument("--sam2-checkpoint", help="for --mask sam2: a local SAM 2 checkpoint")
    p.add_argument("--sam2-config", help="for --mask sam2: the SAM 2 model config name")
    p.add_argument("--depth-sensor", choices=("none", "d435"), default="none",
                   help="simulated videos: replace their true depth by what a D400-class sensor model reports "
                        "before masking and tracking (default none: the video's depth as it is)")


def _collect_options(p: argparse.ArgumentParser, camera: str, workers: int, camera_help: str | None = None) -> None:
    p.add_argument("--episodes", type=int, default=5, help="episodes per task (seeds first-seed ...)")
    p.add_argument("--first-seed", type=int, default=100,
                   help="seed of the first episode (default 100: training layouts apart from evaluation seeds 0-49)")
    p.add_argument("--camera", default=camera, help=camera_help)
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    add_executor_arguments(p, workers)
    p.add_argument("--keep-videos", help="also save the recorded videos (.npz) in this folder")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ecflow data", description="flow datasets from videos")
    sub = parser.add_subparsers(dest="command", required=True)
    mw = sub.add_parser("collect-metaworld", help="record Meta-World expert videos and build them into a dataset")
    mw.add_argument("--tasks", default="paper", help="comma-separated tasks, 'paper' for the paper's nine or 'avdc' "
                                                     "for AVDC's eleven")
    _collect_options(mw, camera="corner", workers=2, camera_help="a camera, several (corner,corner2,corner3: an "
                                                                 "episode per task, seed and camera) or 'avdc'")
    _common(mw, tracker="oracle", mask="simulator")
    rs = sub.add_parser("collect-robosuite", help="record robosuite's joint-level Panda experts and build them into "
                                                  "a dataset (the kinematic robot: the simulator's Panda)")
    rs.add_argument("--tasks", default="Lift,Door,Stack,PickPlaceCan", help="comma-separated robosuite tasks")
    _collect_options(rs, camera="agentview", workers=1)
    rs.add_argument("--every-ticks", type=int, help="a frame every this many ticks of the 1 kHz simulation "
                                                    "(default: the recorder's, 20: 50 fps)")
    rs.add_argument("--from-videos", help="build from the recordings kept in this folder (--keep-videos of an "
                                          "earlier collection) instead of recording again")
    _common(rs, tracker="lk+kinematic", mask="kinematic")
    b = sub.add_parser("build", help="build a dataset from a folder of videos (.npz, .mp4, ..., image folders)")
    b.add_argument("videos", help="folder of videos")
    b.add_argument("--instruction", help="instruction for videos that carry none")
    b.add_argument("--fps", type=float, help="frame rate for image folders")
    _common(b, tracker="lk", mask="simulator")
    add_executor_arguments(b)
    info = sub.add_parser("info", help="summarise (and with --verify, fully check) a dataset")
    info.add_argument("dataset")
    info.add_argument("--verify", action="store_true", help="read every chunk and check checksums and shapes")
    return parser


def _config(args) -> BuildConfig:
    return BuildConfig(tracker=args.tracker, mask=args.mask, n_points=args.points, spread=args.spread, seed=args.seed,
                       small_size=args.small_size, robot=args.robot, mask_dir=args.mask_dir,
                       checkpoint=args.checkpoint, sam2_checkpoint=args.sam2_checkpoint, sam2_config=args.sam2_config,
                       depth_sensor=_depth_sensor(args.depth_sensor))


def _depth_sensor(name: str):
    if name == "none":
        return None
    from ..sim.depth_noise import DepthSensor

    return DepthSensor()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    command = "ecflow data " + " ".join(shlex.quote(a) for a in (sys.argv[2:] if argv is None else argv))
    t0 = time.perf_counter()
    try:
        if args.command == "collect-metaworld":
            from ..eval.selection import parse_cameras, parse_tasks
            from ..sim.collect import collect_metaworld

            seeds = list(range(args.first_seed, args.first_seed + args.episodes))
            ds = collect_metaworld(parse_tasks(args.tasks), seeds, args.out, _config(args), workers=args.workers,
                                   videos_dir=args.keep_videos, command=command, executor=args.executor,
                                   ray_address=args.ray_address, cameras=parse_cameras(args.camera),
                                   width=args.width, height=args.height)
        elif args.command == "collect-robosuite":
            from ..sim.robosuite_demos import collect_robosuite

            seeds = list(range(args.first_seed, args.first_seed + args.episodes))
            ds = collect_robosuite(args.tasks.split(","), seeds, args.out, _config(args), workers=args.workers,
                                   videos_dir=args.keep_videos, command=command, executor=args.executor,
                                   ray_address=args.ray_address, camera=args.camera, width=args.width,
                                   height=args.height,
                                   **({} if args.every_ticks is None else {"every_ticks": args.every_ticks}),
                                   **({} if args.from_videos is None else {"from_videos": args.from_videos}))
        elif args.command == "build":
            ds = build_dataset(list_videos(args.videos), args.out, _config(args), instruction=args.instruction,
                               fps=args.fps, command=command, workers=args.workers, executor=args.executor,
                               ray_address=args.ray_address)
        else:
            ds = open_dataset(args.dataset, verify=args.verify)
            print((ds.path / "README.md").read_text() if (ds.path / "README.md").exists() else ds.path)
            if args.verify:
                print(f"verified {len(ds)} episodes: every chunk read, checksums and shapes agree")
            return 0
    except ECFlowError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{len(ds)} episodes in {ds.path} ({ds.disk_bytes() / 1e6:.1f} MB) after {time.perf_counter() - t0:.0f} s")
    return 0
