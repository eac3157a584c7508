"""A video to build flow data from: RGB frames, and whatever is known beside them.

A real video may come with nothing but its frames and frame rate; a calibrated one adds the camera and the
robot's joint state. A simulated demo (:func:`ecflow_opt.sim.record_demo`) adds the simulator's truth: metric
depth, the robot's mask, and for each robot body its pose per frame and the pixels where it is seen, which
the oracle tracker uses. No actions are ever stored: EC-Flow learns from videos without action labels.

Files: :func:`read_video` reads ``.npz`` videos written by :func:`save_video`, common video files
(``.mp4``, ``.avi``, ``.mov``, ``.mkv``, ``.gif``) and folders of numbered images.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..camera import Camera
from ..errors import InvalidInputError

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".gif")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
_OPTIONAL = ("q", "gripper", "depth", "robot_mask", "body_index", "body_pose")


@dataclass(frozen=True, eq=False)
class Video:
    """F frames of one camera, with what is known beside them.

    Attributes:
        frames: (F, H, W, 3) uint8 RGB.
        fps: frames per second of ``frames``.
        instruction: the language instruction of the episode ("" when unknown).
        name: an identifier, unique within a dataset (file stem by default).
        camera: the calibrated camera, or None.
        q: (F, n) arm joint positions (rad), or None.
        gripper: (F, g) gripper joint positions (m or rad), or None.
        depth: (F, H, W) metres along the optical axis, or None.
        robot_mask: (F, H, W) bool, pixels showing the robot (e.g. from the simulator), or None.
        body_index: (F, H, W) int16, index into ``body_names`` of the robot body seen at each pixel, -1
            elsewhere (simulator truth), or None.
        body_pose: (F, B, 4, 4) world poses of the bodies in ``body_names``, or None.
        body_names: names of the bodies of ``body_index`` / ``body_pose``.
        meta: free-form facts (task, seed, success, simulator steps per frame, ...), JSON-serialisable.
    """

    frames: np.ndarray
    fps: float
    instruction: str = ""
    name: str = "video"
    camera: Camera | None = None
    q: np.ndarray | None = None
    gripper: np.ndarray | None = None
    depth: np.ndarray | None = None
    robot_mask: np.ndarray | None = None
    body_index: np.ndarray | None = None
    body_pose: np.ndarray | None = None
    body_names: tuple[str, ...] = ()
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        frames = np.asarray(self.frames)
        if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8 or len(frames) < 2:
            raise InvalidInputError(
                f"video {self.name!r}: frames must be uint8 [F >= 2, H, W, 3], got {frames.dtype} {list(frames.shape)}"
            )
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise InvalidInputError(f"video {self.name!r}: fps must be positive, got {self.fps!r}")
        F, H, W = frames.shape[:3]
        want = {"q": (F, None), "gripper": (F, None), "depth": (F, H, W), "robot_mask": (F, H, W),
                "body_index": (F, H, W), "body_pose": (F, len(self.body_names), 4, 4)}
        for key, shape in want.items():
            val = getattr(self, key)
            if val is None:
                continue
            val = np.asarray(val)
            if val.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, val.shape, strict=False)):
                raise InvalidInputError(
                    f"video {self.name!r}: {key} must have shape {[s if s is not None else 'n' for s in shape]}, "
                    f"got {list(val.shape)}"
                )
            object.__setattr__(self, key, val)
        if self.camera is not None and (self.camera.width, self.camera.height) != (W, H):
            raise InvalidInputError(
                f"video {self.name!r}: the camera is {self.camera.width}x{self.camera.height}, the frames {W}x{H}"
            )
        object.__setattr__(self, "frames", frames)
        object.__setattr__(self, "fps", float(self.fps))
        object.__setattr__(self, "body_names", tuple(self.body_names))

    @property
    def n_frames(self) -> int:
        return int(len(self.frames))

    @property
    def size(self) -> tuple[int, int]:
        """(width, height), pixels."""
        return int(self.frames.shape[2]), int(self.frames.shape[1])

    def replace(self, **changes) -> Video:
        return replace(self, **changes)


def save_video(video: Video, path: str | Path) -> Path:
    """Write ``video`` to a compressed ``.npz`` atomically (temporary file in the same folder, then rename)."""
    path = Path(path)
    if path.suffix != ".npz":
        raise InvalidInputError(f"videos are saved as .npz, got {path.name!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {k: getattr(video, k) for k in _OPTIONAL if getattr(video, k) is not None}
    header = {"fps": video.fps, "instruction": video.instruction, "name": video.name,
              "camera": video.camera.to_dict() if video.camera is not None else None,
              "body_names": list(video.body_names), "meta": video.meta}
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp.npz")
    os.close(fd)
    try:
        np.savez_compressed(tmp, frames=video.frames, header=json.dumps(header), **arrays)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path


def read_video(path: str | Path, fps: float | None = None, instruction: str | None = None) -> Video:
    """Read a video: an ``.npz`` from :func:`save_video`, a video file, or a folder of numbered images.

    Args:
        fps: frame rate for sources that do not carry one (image folders; overrides a file's own).
        instruction: the episode's instruction (overrides one stored in an ``.npz``).
    """
    path = Path(path)
    if not path.exists():
        raise InvalidInputError(f"no video at {path}")
    if path.is_dir():
        video = _read_image_folder(path, fps)
    elif path.suffix == ".npz":
        video = _read_npz(path)
    elif path.suffix.lower() in VIDEO_SUFFIXES:
        video = _read_video_file(path)
    else:
        raise InvalidInputError(
            f"{path}: not a video; expected .npz, one of {', '.join(VIDEO_SUFFIXES)} or a folder of images"
        )
    changes = {}
    if fps is not None:
        changes["fps"] = float(fps)
    if instruction is not None:
        changes["instruction"] = instruction
    return video.replace(**changes) if changes else video


def _read_npz(path: Path) -> Video:
    try:
        with np.load(path) as z:
            header = json.loads(str(z["header"]))
            arrays = {k: z[k] for k in _OPTIONAL if k in z.files}
            frames = z["frames"]
    except (OSError, ValueError, KeyError) as exc:
        raise InvalidInputError(f"{path}: not a readable ecflow_opt video ({exc})") from None
    camera = Camera.from_dict(header["camera"]) if header.get("camera") else None
    return Video(frames, header["fps"], header.get("instruction", ""), header.get("name", path.stem), camera,
                 body_names=tuple(header.get("body_names", ())), meta=header.get("meta", {}), **arrays)


def _read_video_file(path: Path) -> Video:
    if path.suffix.lower() == ".gif":
        import imageio.v3 as iio

        frames = np.stack([np.asarray(f)[..., :3] for f in iio.imiter(path)])
        meta = iio.immeta(path)
        duration_ms = float(meta.get("duration", 100) or 100)
        return Video(frames.astype(np.uint8), 1000.0 / duration_ms, name=path.stem)
    import cv2

    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise InvalidInputError(f"{path}: OpenCV cannot open this video")
    fps = cap.get(cv2.CAP_PROP_FPS) or 30.0
    frames = []
    while True:
        ok, bgr = cap.read()
        if not ok:
            break
        frames.append(bgr[..., ::-1])
    cap.release()
    if len(frames) < 2:
        raise InvalidInputError(f"{path}: fewer than two frames could be decoded")
    return Video(np.ascontiguousarray(np.stack(frames)), fps, name=path.stem)


def _read_image_folder(path: Path, fps: float | None) -> Video:
    import cv2

    files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if len(files) < 2:
        raise InvalidInputError(f"{path}: a folder video needs at least two images ({', '.join(IMAGE_SUFFIXES)})")
    if fps is None:
        raise InvalidInputError(f"{path}: a folder of images carries no frame rate; pass fps")
    frames = []
    for f in files:
        img = cv2.imread(str(f), cv2.IMREAD_COLOR)
        if img is None:
            raise InvalidInputError(f"{f}: not a readable image")
        frames.append(img[..., ::-1])
    shapes = {im.shape for im in frames}
    if len(shapes) > 1:
        raise InvalidInputError(f"{path}: images differ in size: {sorted(shapes)}")
    return Video(np.ascontiguousarray(np.stack(frames)), fps, name=path.name)
