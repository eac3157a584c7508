"""CasADi functions compiled to C once and cached on disk, so later processes load them in milliseconds.

The cache key is the SHA-256 of the generated C source and the compiler flags: the same problem (robot,
horizon, slots, options) always generates the same source. Libraries are written atomically (compiled to a
temporary file, then renamed), so concurrent processes never load a half-written file. The cache lives in
``$ECFLOW_OPT_CACHE`` or ``~/.cache/ecflow_opt``.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from .errors import CompilationError, MissingDependencyError

FLAGS = ("-O2", "-shared", "-fPIC")
COMPILER_OUTPUT_CHARS = 2000  # the end of the compiler's output kept in the error
log = logging.getLogger(__name__)


def cache_dir() -> Path:
    return Path(os.environ.get("ECFLOW_OPT_CACHE", Path.home() / ".cache" / "ecflow_opt"))


def compiled_functions(functions: dict[str, ca.Function]) -> tuple[dict[str, ca.Function], bool]:
    """Compile ``functions`` (keyed by their names) into one shared library, or load it from the cache.

    Returns:
        (externals, compiled_now): the loaded functions, and whether this call ran the compiler.

    Raises:
        MissingDependencyError: no C compiler (``cc`` or ``gcc``) on the PATH.
        CompilationError: the compiler failed.
    """
    cg = ca.CodeGenerator("ecflow_opt_problem.c", {"with_header": False})
    for fn in functions.values():
        cg.add(fn)
    source = cg.dump()
    key = hashlib.sha256((source + " ".join(FLAGS)).encode()).hexdigest()[:24]
    lib = cache_dir() / f"{key}.so"
    compiled_now = not lib.exists()
    if compiled_now:
        compiler = shutil.which("cc") or shutil.which("gcc")
        if compiler is None:
            raise MissingDependencyError("a C compiler (cc or gcc) for jit=True", "system")
        lib.parent.mkdir(parents=True, exist_ok=True)
        log.warning("compiling %d CasADi functions to %s (once; later runs load it)", len(functions), lib)
        with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
            src, out = Path(tmp) / "problem.c", Path(tmp) / "problem.so"
            src.write_text(source)
            command = [compiler, *FLAGS, str(src), "-o", str(out)]
            result = subprocess.run(command, capture_output=True, text=True)
            if result.returncode != 0:
                raise CompilationError(command, result.stderr[-COMPILER_OUTPUT_CHARS:])
            os.replace(out, lib)
    return {name: ca.external(name, str(lib)) for name in functions}, compiled_now
