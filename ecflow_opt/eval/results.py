"""Results files of the evaluations: one JSON line per episode, with the settings it ran with."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

SETTINGS = ("flow", "mode", "gripper", "camera", "width", "height", "horizon", "points", "max_steps", "sampling",
            "checkpoint", "train_data", "ddim_steps", "point_filter", "samples", "select", "snap_grasp", "perception")
"""A Meta-World episode's settings."""
ROBOSUITE_SETTINGS = ("flow", "checkpoint", "train_data", "ddim_steps", "samples", "select", "mode", "camera", "width",
                      "height", "horizon", "points", "perception", "max_seconds", "max_plans",
                      "after_grasp", "grasp_search_m", "free_space", "grasp_ray", "side_grasp", "finger_reading",
                      "close_ratio", "release_ratio", "frame_interval_s", "approach_scale",
                      "retry_missed", "retry_lost", "retry_stopped", "retry_as_started", "saturation_reflex",
                      "release_past_held", "hold_stiffness", "clip_opening", "own_frame",
                      "retreat_up", "release_on_stop")
"""A robosuite episode's settings."""
# settings added after results were first written: what records without them ran with
_SETTING_DEFAULTS = {"sampling": "links", "checkpoint": None, "train_data": None, "ddim_steps": 5,
                     "point_filter": "on", "samples": 1, "select": "mean",
                     "snap_grasp": 0.0, "perception": "ideal", "after_grasp": "replan",
                     "grasp_search_m": 0.0, "free_space": False, "grasp_ray": False, "side_grasp": False,
                     "finger_reading": "absolute", "close_ratio": 0.8, "release_ratio": None, "frame_interval_s": None,
                     "retry_missed": False, "retry_lost": False, "retry_stopped": False, "retry_as_started": False,
                     "saturation_reflex": False, "release_past_held": False, "hold_stiffness": 1.0,
                     "clip_opening": False, "own_frame": False,
                     "retreat_up": False, "release_on_stop": False}
_OLD_NAMES = {"balanced": "links", "area": "uniform"}  # the first names of the sampling settings


def read_results(path: Path) -> list[dict]:
    """Records of a JSONL results file (a torn last line from an interrupted run is ignored)."""
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def setting_of(record: dict, key: str):
    """A record's value of setting ``key``, with the defaults and names of older records."""
    value = record.get(key, _SETTING_DEFAULTS.get(key))
    return _OLD_NAMES.get(value, value) if key == "sampling" else value


def summarize(records: list[dict], tasks: list[str]) -> dict:
    """Per-task success rate and counts, the average over tasks, episode wall time and peak memory."""
    per_task = {}
    for task in tasks:
        rs = [r for r in records if r["task"] == task]
        per_task[task] = {"n": len(rs), "success": float(np.mean([r["success"] for r in rs])) if rs else float("nan")}
    rates = [v["success"] for v in per_task.values() if v["n"]]
    return {
        "per_task": per_task,
        "average": float(np.mean(rates)) if rates else float("nan"),
        "episodes": len(records),
        "errors": sum(1 for r in records if "error" in r),
        "wall_s_per_episode": float(np.mean([r["wall_s"] for r in records])) if records else float("nan"),
        "peak_rss_mb": float(max((r.get("peak_rss_mb", 0.0) for r in records), default=0.0)),
    }
