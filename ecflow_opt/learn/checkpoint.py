"""The checkpoint format: a released ``model.pt`` (read by the predictor, written by training), written
atomically, and identified by its SHA-256 so that every record can name the exact weights it ran with."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import torch

from ..errors import InvalidInputError

MODEL_FORMAT = "ecflow-flow-model"
MODEL_VERSION = 1
_HASH_CHUNK_BYTES = 1 << 20


def atomic_save(obj: object, path: Path) -> None:
    """``torch.save`` to a temporary file beside ``path``, then rename: a crash never leaves half a file."""
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def release_path(path: str | Path) -> Path:
    """The ``model.pt`` that ``path`` names (the file, or a folder holding one)."""
    path = Path(path)
    return path / "model.pt" if path.is_dir() else path


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes, hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(_HASH_CHUNK_BYTES), b""):
            digest.update(chunk)
    return digest.hexdigest()


def read_release(path: str | Path) -> dict:
    """The checkpoint dict of a released ``model.pt`` (or a folder holding one), checked for format and version."""
    path = release_path(path)
    if not path.is_file():
        raise InvalidInputError(f"no flow model at {path}; train one with `ecflow train`")
    try:
        ckpt = torch.load(path, weights_only=True, map_location="cpu")
    except Exception as exc:  # pickle, zip and torch errors alike
        raise InvalidInputError(f"{path}: not a readable flow model ({exc})") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != MODEL_FORMAT:
        raise InvalidInputError(f"{path}: not an ecflow_opt flow model")
    if ckpt.get("version") != MODEL_VERSION:
        raise InvalidInputError(f"{path}: flow model version {ckpt.get('version')} is not supported")
    return ckpt


def init_chain(path: str | Path, release: dict) -> list[dict]:
    """The warm-start lineage of a run started from the release at ``path``: that release (path, SHA-256,
    steps, seconds) first, then the checkpoints it was itself started from, as far as they are recorded."""
    trained = release.get("trained", {}) or {}
    me = {"path": str(path), "sha256": file_sha256(release_path(path)),
          **{k: trained.get(k) for k in ("steps", "seconds")}}
    earlier = trained.get("init_chain")
    if earlier is None and trained.get("init"):  # a release that recorded only its own start
        earlier = [trained["init"]]
    return [me, *(earlier or [])]


def write_release(path: Path, config: dict, text_encoder, state_dict: dict, trained: dict) -> Path:
    """Write a release: the EMA weights, the config, the text encoder's name and width and the vectors of the
    instructions it encoded (where it keeps them), the training facts."""
    atomic_save({"format": MODEL_FORMAT, "version": MODEL_VERSION, "config": config,
                 "text_encoder": text_encoder.name, "text_dim": text_encoder.dim, "state_dict": state_dict,
                 "instructions": getattr(text_encoder, "known", {}), "trained": trained}, path)
    return path
