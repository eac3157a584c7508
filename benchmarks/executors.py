"""The local process pool against Ray, in the same run: the same Meta-World episodes through both, and each
executor's per-job overhead; prints JSON.

1. ``--tasks`` x ``--seeds`` episodes (oracle flow, full mode, ideal perception: the evaluation script's defaults)
   run with ``--workers`` local processes, then on a new Ray instance (127.0.0.1) with as many CPUs. The records
   must agree in everything but their timing fields (``wall_s``, ``solve_s``, ``flow_s``, ``peak_rss_mb``).
2. The overhead of one job: ``--overhead-jobs`` empty jobs (``abs``) through each executor, wall time per job.
From the per-episode cost and Ray's per-job overhead: the expected throughput at 8, 64 and 512 workers, an
estimate (episodes independent; the driver handing out and writing one record per job is the serial part).

    python benchmarks/executors.py --tasks paper --seeds 25,26 --workers 2 --json results/scaling/executors.json
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from ecflow_opt.eval.metaworld import build_parser, run_episode, settings_of
from ecflow_opt.eval.runner import run_episodes
from ecflow_opt.eval.selection import parse_seeds, parse_tasks
from ecflow_opt.parallel import map_jobs
from ecflow_opt.provenance import code_version

TIMING_FIELDS = ("wall_s", "solve_s", "flow_s", "peak_rss_mb")
# Ray starts its workers at niceness 15; at 0, as the local pool's, on a machine shared with other work
os.environ.setdefault("RAY_worker_niceness", "0")
SCALES = (8, 64, 512)


def _episodes(executor: str, episodes: list, settings: dict, workers: int, folder: Path) -> tuple[dict, float]:
    out = folder / f"{executor}.jsonl"
    t0 = time.perf_counter()
    records = run_episodes(out, settings, episodes, run_episode, workers, executor, executor=executor)
    return {(r["task"], r["seed"]): r for r in records}, time.perf_counter() - t0


def _overhead_s(executor: str, jobs: int, workers: int) -> float:
    list(map_jobs(abs, list(range(workers)), workers, executor))  # start the workers outside the timing
    t0 = time.perf_counter()
    list(map_jobs(abs, list(range(jobs)), workers, executor, fresh_every=None))
    return (time.perf_counter() - t0) / jobs


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--tasks", default="paper")
    p.add_argument("--seeds", default="25,26")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--overhead-jobs", type=int, default=200)
    p.add_argument("--json", type=Path)
    args = p.parse_args()
    episodes = [(t, s) for t in parse_tasks(args.tasks) for s in parse_seeds(args.seeds)]
    settings = settings_of(build_parser().parse_args(["--flow", "oracle"]))
    report: dict = {"code_version": code_version(), "episodes": len(episodes), "workers": args.workers}
    with tempfile.TemporaryDirectory() as tmp:
        runs = {ex: _episodes(ex, episodes, settings, args.workers, Path(tmp)) for ex in ("local", "ray")}
    (local, t_local), (ray, t_ray) = runs["local"], runs["ray"]
    strip = [{k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in (local[e] for e in episodes)]
    differ = [e for e, a in zip(episodes, strip, strict=True)
              if a != {k: v for k, v in ray[e].items() if k not in TIMING_FIELDS}]
    report["identical_records"] = not differ
    report["differing_episodes"] = [list(e) for e in differ]
    report["successes"] = {"local": sum(r["success"] for r in local.values()),
                           "ray": sum(r["success"] for r in ray.values())}
    report["plans"] = {"local": sum(r["plans"] for r in local.values()), "ray": sum(r["plans"] for r in ray.values())}
    per_episode = sum(r["wall_s"] for r in local.values()) / len(local)
    report["wall_s"] = {"local": t_local, "ray": t_ray, "ratio_ray_over_local": t_ray / t_local}
    report["episode_s_mean"] = per_episode
    overhead = {ex: _overhead_s(ex, args.overhead_jobs, args.workers) for ex in ("local", "ray")}
    report["overhead_s_per_job"] = overhead
    # an estimate: W workers finish W episodes per episode time, until the driver's per-job cost is the limit
    report["estimated_episodes_per_hour"] = {
        str(w): 3600.0 * min(w / (per_episode + overhead["ray"]), 1.0 / overhead["ray"]) for w in SCALES}
    text = json.dumps(report, indent=1)
    print(text)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")


if __name__ == "__main__":
    main()
