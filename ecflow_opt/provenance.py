"""Which code produced a result: the git commit of the checkout (with a flag when the library's own files
differ from it), or the installed package's version outside a checkout."""

from __future__ import annotations

import functools
import subprocess
from importlib import metadata
from pathlib import Path

PACKAGE = "ecflow-opt"
# the files that decide what the library computes; results, notebooks and docs changing leaves it clean
CODE_PATHS = ("ecflow_opt", "robots", "pyproject.toml")
_GIT_TIMEOUT_S = 10.0


def _git(root: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                             timeout=_GIT_TIMEOUT_S, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


@functools.cache
def code_version() -> str:
    """``"git:<commit>"``, ``"git:<commit>+dirty"`` when files under :data:`CODE_PATHS` have uncommitted
    changes, or ``"<package> <version>"`` when the library does not run from a git checkout."""
    root = Path(__file__).resolve().parent.parent
    commit = _git(root, "rev-parse", "HEAD") if (root / ".git").exists() else None
    if commit is None:
        try:
            return f"{PACKAGE} {metadata.version(PACKAGE)}"
        except metadata.PackageNotFoundError:
            return f"{PACKAGE} (unknown version)"
    changes = _git(root, "status", "--porcelain", "--untracked-files=no", "--", *CODE_PATHS)
    return f"git:{commit}" + ("+dirty" if changes else "")
