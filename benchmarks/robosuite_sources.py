"""What the robosuite flow benchmarks share: their command line (sources, tasks, seeds, workers, JSON) and the
loop that runs one worker call per episode and gathers its figures per task and source."""

from __future__ import annotations

import argparse
from collections import defaultdict
from collections.abc import Callable
from multiprocessing import Pool


def source_parser(description: str) -> argparse.ArgumentParser:
    """The shared options: ``name=model:CHECKPOINT`` or ``name=nearest:DATASET`` sources, ``--tasks``,
    ``--seeds`` (default validation 25-34), ``--workers``, ``--json``."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("sources", nargs="+", help="name=model:CHECKPOINT or name=nearest:DATASET")
    p.add_argument("--tasks", default="Lift,Door,Stack,PickPlaceCan")
    p.add_argument("--seeds", default="25-34")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--json")
    return p


def parse_sources(specs: list[str]) -> dict[str, str]:
    """{name: kind:path} of the ``name=kind:path`` arguments."""
    sources = dict(s.split("=", 1) for s in specs)
    if any(not s.startswith(("model:", "nearest:")) for s in sources.values()):
        raise SystemExit("a source is name=model:CHECKPOINT or name=nearest:DATASET")
    return sources


def gather(one: Callable, jobs: list, workers: int, brief: Callable[[dict], object]
           ) -> dict[str, dict[str, dict[str, list]]]:
    """``one(job) -> (task, seed, {source: {figure: value}})`` over ``jobs`` in a pool of ``workers``, a fresh
    process per episode (robosuite's memory); each episode printed as ``brief(figures)`` per source. Returns
    {task: {source: {figure: [values]}}}."""
    rows: dict[str, dict[str, dict[str, list]]] = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    with Pool(workers, maxtasksperchild=1) as pool:
        for task, seed, out in pool.imap_unordered(one, jobs):
            for name, figures in out.items():
                for key, value in figures.items():
                    rows[task][name][key].append(value)
            print(task, seed, {n: brief(f) for n, f in out.items()}, flush=True)
    return rows
