"""Loading robots: the built-in ones by name (``robots/<name>.yaml``), any URDF by path.

``load_robot("franka")`` reads the Panda URDF shipped in ``example-robot-data``; ``load_robot("sawyer")``
builds Meta-World's Sawyer from its MJCF compiled by MuJoCo, so that its kinematics equal the simulator's;
``load_robot("path/to/robot.urdf")`` loads any URDF (limits from a YAML file beside it when present).
"""

from __future__ import annotations

import functools
import sys
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from .errors import InvalidInputError, RobotModelError, UnknownRobotError
from .mjcf import mjcf_robot
from .robot import Robot
from .robot_builder import robot_from_urdf

BUILTIN_ROBOTS: tuple[str, ...] = ("franka", "sawyer")


def load_robot(spec: str | Path | Robot, config: str | Path | dict | None = None) -> Robot:
    """Load a robot by built-in name, URDF path, or return a :class:`Robot` unchanged.

    Args:
        spec: ``"franka"``, ``"sawyer"``, a path to a ``.urdf`` file, or a :class:`Robot`.
        config: for URDF paths, a YAML file or dict with ``eef_frame``, ``gripper`` and ``limits``
            (see ``robots/franka.yaml``); defaults to ``<urdf stem>.yaml`` beside the URDF if present.

    Raises:
        UnknownRobotError: ``spec`` is not a known name nor an existing file.
        RobotModelError: the description could not be parsed or is unsupported.
    """
    if isinstance(spec, Robot):
        return spec
    if not isinstance(spec, (str, Path)):
        raise InvalidInputError(f"robot must be a name, a path or a Robot, got {type(spec).__name__}")
    if isinstance(spec, str) and spec.lower() in BUILTIN_ROBOTS:
        return _load_builtin(spec.lower())
    path = Path(spec)
    if not path.is_file():
        raise UnknownRobotError(str(spec), BUILTIN_ROBOTS)
    if path.suffix.lower() != ".urdf":
        raise RobotModelError(f"{path}: only .urdf files can be loaded by path (got {path.suffix!r})")
    cfg = _read_config(config if config is not None else path.with_suffix(".yaml"), required=config is not None)
    return robot_from_urdf(path, cfg, package_dirs=[str(path.parent), *_package_share_dirs()])


def robot_config(name: str) -> dict:
    """The config ``robots/<name>.yaml``; a ``limits_from: other`` entry takes ``other``'s motion limits (the
    same arm in another simulator keeps its vendor's figures)."""
    cfg = _read_config(resources.files("ecflow_opt.robots").joinpath(f"{name}.yaml"), required=True)
    if "limits_from" in cfg:
        cfg = {**cfg, "limits": robot_config(cfg.pop("limits_from"))["limits"]}
    return cfg


@functools.cache
def _load_builtin(name: str) -> Robot:
    cfg = robot_config(name)
    src = cfg.get("source", {})
    if "urdf" in src:
        share = _find_share_dir(src["urdf"]["share"])
        return robot_from_urdf(share / src["urdf"]["path"], cfg, package_dirs=[str(share.parent)])
    if "mjcf" in src:
        return mjcf_robot(cfg)
    raise RobotModelError(f"robots/{name}.yaml: 'source' must name a urdf or mjcf")


def _read_config(path: Any, required: bool) -> dict:
    if isinstance(path, dict):
        return path
    try:
        text = (path if hasattr(path, "read_text") else Path(path)).read_text()
    except (FileNotFoundError, IsADirectoryError) as exc:
        if required:
            raise RobotModelError(f"robot config {path} not found") from exc
        return {}
    try:
        cfg = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise RobotModelError(f"robot config {path} is not valid YAML: {exc}") from exc
    if not isinstance(cfg, dict):
        raise RobotModelError(f"robot config {path} must be a mapping, got {type(cfg).__name__}")
    return cfg


def _package_share_dirs() -> list[str]:
    return [str(Path(p) / "cmeel.prefix" / "share") for p in sys.path if (Path(p) / "cmeel.prefix").is_dir()]


def _find_share_dir(name: str) -> Path:
    for share in _package_share_dirs():
        if (Path(share) / name).is_dir():
            return Path(share) / name
    raise RobotModelError(f"data package {name!r} not found; install it: pip install {name}")
