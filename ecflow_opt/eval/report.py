"""The results table: our rows from JSONL results files, on Meta-World beside the paper's Table 1.

    python -m ecflow_opt.eval.report --out results/metaworld.md \\
        "EC-Flow, ours (learned flow)=results/model_full_flow.jsonl" \\
        "nearest demo=results/nearest_full_flow.jsonl" ...
    python -m ecflow_opt.eval.report --suite robosuite "oracle=results/robosuite/oracle_4tasks_s0-24.jsonl" ...

Each ``LABEL=FILE`` is one row: the success rate per task over the episodes of that file (one setting per
file; a file holding several settings is refused) and the average over the tasks; ``LABEL=A.jsonl,B.jsonl``
pools files of one setting on disjoint seeds; ``--per-camera`` splits a file of several cameras into a row per
camera and one over all of them. The paper's rows follow. With ``--paired-with LABEL`` every
other row is also compared with that one episode by episode (matched by task, seed and camera): the episodes only
one of the two solves, and the exact McNemar test's two-sided p (the binomial test of those discordant pairs
at ½), which asks whether the difference could be chance.
The generated Markdown names the command that produced it and every row's episode count, so nothing
in the table is a figure that was not measured.
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InvalidInputError
from ..sim.tasks import AVDC_RESULTS, AVDC_TASKS, PAPER_RESULTS, PAPER_TASKS
from .results import ROBOSUITE_SETTINGS, SETTINGS, read_results, setting_of, summarize
from .selection import parse_robosuite_tasks, parse_tasks

NOT_RECORDED = "not recorded"
SHA_SHOWN = 16  # hex digits of a checkpoint's SHA-256 shown in a report
SHORT_NAMES = {"button-press-topdown": "btn-top", "button-press": "btn", "faucet-close": "fct-close",
               "faucet-open": "fct-open", "handle-press": "handle", "shelf-place": "shelf"}


@dataclass(frozen=True)
class Suite:
    """What differs between the suites' reports: the title, what success means, the settings a row must hold
    fixed, the task parser and its default, and the statuses that end a failed episode (status -> column)."""

    title: str
    success: str
    settings: tuple[str, ...]
    parse_tasks: object
    default_tasks: str
    endings: dict[str, str]


SUITES = {
    "metaworld": Suite("Meta-World results", "Success within 500 steps", SETTINGS, parse_tasks, "paper",
                       {"step limit reached": "step limit", "out of replans": "out of replans"}),
    "robosuite": Suite("robosuite results (the Franka Panda, executed at the joint level)",
                       "Success by the task's own check within the simulated time and plans of each row's settings",
                       ROBOSUITE_SETTINGS, parse_robosuite_tasks, "Lift,Door,Stack,PickPlaceCan",
                       {"time limit reached": "time limit", "out of plans": "out of plans"}),
}


@dataclass(frozen=True)
class Row:
    """One method: average success over the tasks and per task; ``episodes`` is None for published rows."""

    label: str
    average: float
    per_task: dict[str, float]
    episodes: int | None = None
    seconds_per_episode: float | None = None


def measured_row(label: str, summary: dict, tasks: list[str]) -> Row:
    return Row(label, summary["average"], {t: summary["per_task"][t]["success"] for t in tasks},
               summary["episodes"], summary["wall_s_per_episode"])


def paper_rows(tasks: list[str]) -> list[Row]:
    """The published rows over ``tasks``: the EC-Flow paper's Table 1 (the published average when all nine are
    asked for), or, for AVDC's eleven tasks, AVDC's Table 1 and LangToMo (tasks without a published figure:
    NaN)."""
    if list(tasks) == list(AVDC_TASKS):
        return [Row(name, overall, dict(zip(tasks, per_task or [float("nan")] * len(tasks), strict=True)))
                for name, (per_task, overall) in AVDC_RESULTS.items()]
    if not set(tasks) <= set(PAPER_TASKS):
        return []
    rows = []
    for name, values in PAPER_RESULTS.items():
        by_task = dict(zip(PAPER_TASKS, values[:-1], strict=True))
        average = values[-1] if list(tasks) == list(PAPER_TASKS) else float(np.mean([by_task[t] for t in tasks]))
        rows.append(Row(name, average, {t: by_task[t] for t in tasks}))
    return rows


def format_text(rows: list[Row], tasks: list[str]) -> str:
    """Fixed-width table: method, avg, then the tasks."""
    head = ["method", "avg", *[SHORT_NAMES.get(t, t) for t in tasks]]
    width = max(len(r.label) for r in rows) + 2
    cols = [max(len(h), 5) + 2 for h in head[1:]]
    lines = [head[0].ljust(width) + "".join(h.rjust(c) for h, c in zip(head[1:], cols, strict=True))]
    for r in rows:
        values = [r.average, *[r.per_task[t] for t in tasks]]
        lines.append(r.label.ljust(width) + "".join(f"{v:.3f}".rjust(c) for v, c in zip(values, cols, strict=True)))
    return "\n".join(lines)


def _cell(value: float) -> str:
    return "—" if np.isnan(value) else f"{value:.2f}"


def format_markdown(rows: list[Row], tasks: list[str]) -> str:
    """Markdown table in the paper's layout, the best average in bold, plus episodes and s/episode."""
    head = ["method", "avg", *[SHORT_NAMES.get(t, t) for t in tasks], "episodes", "s / episode"]
    best = max(r.average for r in rows)
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        avg = f"**{r.average:.3f}**" if r.average == best else f"{r.average:.3f}"
        label = r.label if r.episodes is not None else f"*{r.label}*"
        cells = [label, avg, *[_cell(r.per_task[t]) for t in tasks],
                 str(r.episodes) if r.episodes is not None else "",
                 f"{r.seconds_per_episode:.1f}" if r.seconds_per_episode is not None else ""]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def failure_counts(records: list[dict], endings: dict[str, str] = SUITES["metaworld"].endings) -> dict[str, int]:
    """How the failed episodes ended: one column per status of ``endings`` (Meta-World: ``step limit``, still
    acting at 500 steps, and ``out of replans``), ``error`` (an exception or a typed failure), and the plans made
    and those whose solve was refused over all episodes."""
    ended = [r.get("status", "") for r in records if not r["success"]]
    counts = {"failures": len(ended)} | {column: sum(e == status for e in ended) for status, column in endings.items()}
    return counts | {"error": sum(e not in endings for e in ended),
                     "plans": sum(r.get("plans", 0) for r in records),
                     "refused solves": sum(r.get("failed_solves", r.get("failed_plans", 0)) for r in records)}


def provenance(records: list[dict]) -> tuple[str, str]:
    """Which code versions and checkpoints produced ``records``, each with its count of episodes
    (``not recorded`` for records written before records carried them, ``none`` for flows without a model)."""

    def counted(key: str, short: int | None) -> str:
        values = Counter(NOT_RECORDED if key not in r else "none" if r[key] is None else f"`{str(r[key])[:short]}`"
                         for r in records)
        return ", ".join(f"{v} ({n})" for v, n in values.most_common())

    return counted("code_version", None), counted("checkpoint_sha256", SHA_SHOWN)


Loaded = tuple[Row, dict, list[dict], str]  # a row, its settings, its records, its file(s)


def load_rows(spec: str, tasks: list[str], keys: tuple[str, ...] = SETTINGS, per_camera: bool = False) -> list[Loaded]:
    """``"LABEL=FILE"`` -> one row whose settings ``keys`` are the same in every record (else refused); with
    ``per_camera``, a row per camera (``LABEL camera``, in the file's order) and, when there are several, one
    over all of them (``LABEL, all cameras``), every other setting the same."""
    label, path, records = _read_spec(spec, tasks)
    if not per_camera:
        return [(*_checked_row(label, path, records, tasks, keys), path)]
    cameras = list(dict.fromkeys(setting_of(r, "camera") for r in records))
    rows = [(*_checked_row(f"{label} {c}", path, [r for r in records if setting_of(r, "camera") == c], tasks, keys),
             path) for c in cameras]
    if len(cameras) > 1:
        row, settings, _ = _checked_row(f"{label}, all cameras", path, records, tasks,
                                        tuple(k for k in keys if k != "camera"))
        rows.append((row, {**settings, "camera": ",".join(cameras)}, records, path))
    return rows


def _read_spec(spec: str, tasks: list[str]) -> tuple[str, str, list[dict]]:
    label, sep, path = spec.rpartition("=")
    if not sep or not label or not path:
        raise InvalidInputError(f"a row is LABEL=FILE.jsonl, got {spec!r}")
    records = [r for f in path.split(",") for r in read_results(Path(f)) if r["task"] in tasks]
    if not records:
        raise InvalidInputError(f"{path}: no results for the tasks {', '.join(tasks)}")
    return label, path, records


def _checked_row(label: str, path: str, records: list[dict], tasks: list[str], keys: tuple[str, ...]
                 ) -> tuple[Row, dict, list[dict]]:
    settings = {k: setting_of(records[0], k) for k in keys}
    mixed = [k for k in keys if any(setting_of(r, k) != settings[k] for r in records)]
    if mixed:
        raise InvalidInputError(f"{path} mixes settings ({', '.join(mixed)} differ): one setting per row")
    episodes = [episode_key(r) for r in records]
    if len(set(episodes)) < len(episodes):
        raise InvalidInputError(f"{path}: an episode (task, seed, camera) appears more than once")
    return measured_row(label, summarize(records, tasks), tasks), settings, records


def episode_key(record: dict) -> tuple:
    """What identifies an episode between rows: its task, seed and camera."""
    return record["task"], record["seed"], setting_of(record, "camera")


def mcnemar_exact(only_a: int, only_b: int) -> float:
    """Two-sided exact McNemar p: P(a split of the n = only_a + only_b discordant pairs at least this uneven)
    when each falls either way with probability ½."""
    n, k = only_a + only_b, min(only_a, only_b)
    return min(1.0, 2.0 * sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n) if n else 1.0


def paired_counts(records: list[dict], reference: list[dict]) -> dict[str, float]:
    """Episodes matched by (task, seed, camera): how many each solves alone, both, neither, and the McNemar p."""
    ref = {episode_key(r): bool(r["success"]) for r in reference}
    pairs = [(bool(r["success"]), ref[key]) for r in records if (key := episode_key(r)) in ref]
    only_a, only_b = sum(a and not b for a, b in pairs), sum(b and not a for a, b in pairs)
    return {"pairs": len(pairs), "both": sum(a and b for a, b in pairs), "only this row": only_a,
            "only the reference": only_b, "neither": sum(not (a or b) for a, b in pairs),
            "McNemar p": mcnemar_exact(only_a, only_b)}


def build_report(specs: list[str], tasks: list[str], command: str, paired_with: str | None = None,
                 suite: str = "metaworld", per_camera: bool = False) -> str:
    """The Markdown report: the table, each row's file and settings, how failures ended and, with
    ``paired_with`` (a row's label), every other row against that one episode by episode; ``per_camera``:
    each file gives a row per camera and one over all (:func:`load_rows`)."""
    kind = SUITES[suite]
    loaded = [row for spec in specs for row in load_rows(spec, tasks, kind.settings, per_camera)]
    published = paper_rows(tasks) if suite == "metaworld" else []
    source = "" if not published else ", the *italic* rows are published: AVDC's Table 1 and LangToMo" \
        if list(tasks) == list(AVDC_TASKS) else ", the *italic* rows are the EC-Flow paper's Table 1"
    rows = [row for row, *_ in loaded] + published
    parts = [f"# {kind.title}", "",
             f"Generated by `{command}`. {kind.success}; our rows are measured on this machine{source}.", "",
             format_markdown(rows, tasks), "",
             "| row | file | settings | code | checkpoint SHA-256 |", "|---|---|---|---|---|"]
    for row, settings, records, path in loaded:
        shown = ", ".join(f"{k}={v}" for k, v in settings.items() if v is not None)
        code, sha = provenance(records)
        parts.append(f"| {row.label} | `{path}` | {shown} | {code} | {sha} |")
    keys = list(failure_counts([], kind.endings))
    parts += ["", "How the failed episodes ended, and the plans made over all episodes:", "",
              "| row | " + " | ".join(keys) + " |", "|---|" + "---|" * len(keys)]
    for row, _, records, _ in loaded:
        counts = failure_counts(records, kind.endings)
        parts.append(f"| {row.label} | " + " | ".join(str(counts[k]) for k in keys) + " |")
    if paired_with is not None:
        reference = {row.label: records for row, _, records, _ in loaded}.get(paired_with)
        if reference is None:
            raise InvalidInputError(f"--paired-with {paired_with!r} is not one of the rows' labels")
        keys = list(paired_counts([], []))
        parts += ["", f"Each row against *{paired_with}*, episode by episode (matched by task, seed and camera):", "",
                  "| row | " + " | ".join(keys) + " |", "|---|" + "---|" * len(keys)]
        for row, _, records, _ in loaded:
            if row.label != paired_with:
                c = paired_counts(records, reference)
                cells = [str(c[k]) for k in keys[:-1]] + [f"{c['McNemar p']:.3g}"]
                parts.append(f"| {row.label} | " + " | ".join(cells) + " |")
    return "\n".join(parts) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m ecflow_opt.eval.report", description=__doc__.split("\n\n")[0])
    p.add_argument("rows", nargs="+", help="LABEL=FILE.jsonl, one per row, in order")
    p.add_argument("--suite", choices=sorted(SUITES), default="metaworld")
    p.add_argument("--tasks", help="Meta-World: names, paper or avdc (default paper); robosuite: names "
                                   "(default Lift,Door,Stack,PickPlaceCan)")
    p.add_argument("--paired-with", metavar="LABEL", help="compare every row with this one, episode by episode")
    p.add_argument("--per-camera", action="store_true",
                   help="a file of several cameras (eval --camera corner,corner2,corner3) gives a row per camera "
                        "and one over all of them")
    p.add_argument("--out", type=Path, help="write the Markdown here (default: print it)")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = p.parse_args(argv)
    try:
        suite = SUITES[args.suite]
        tasks = suite.parse_tasks(args.tasks or suite.default_tasks)
        report = build_report(args.rows, tasks, "python -m ecflow_opt.eval.report " + shlex.join(argv),
                              args.paired_with, args.suite, args.per_camera)
    except InvalidInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.out.with_suffix(args.out.suffix + ".tmp")
        tmp.write_text(report)
        tmp.replace(args.out)
    else:
        print(report, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
