"""Compiled CasADi functions cached on disk."""

from __future__ import annotations

import shutil

import casadi as ca
import numpy as np
import pytest

from ecflow_opt.compiled import compiled_functions

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                reason="needs a C compiler")


def _functions():
    x = ca.SX.sym("x", 3)
    f = ca.Function("toy_f", [x], [ca.sin(x[0]) * x[1] + x[2] ** 2])
    return {"toy_f": f, "jac_toy_f": f.jacobian()}


def test_compiles_once_then_loads_from_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("ECFLOW_OPT_CACHE", str(tmp_path))
    fns = _functions()
    first, compiled = compiled_functions(fns)
    assert compiled and len(list(tmp_path.glob("*.so"))) == 1
    again, compiled_again = compiled_functions(_functions())
    assert not compiled_again
    x = np.array([0.3, -1.2, 2.0])
    for f in (first["toy_f"], again["toy_f"]):
        np.testing.assert_allclose(float(f(x)), float(fns["toy_f"](x)), rtol=1e-12)
    # the derivative travels with the library: an external function can be differentiated
    xs = ca.MX.sym("x", 3)
    grad = ca.Function("g", [xs], [ca.gradient(again["toy_f"](xs), xs)])
    np.testing.assert_allclose(np.array(grad(x)).ravel(), [np.cos(0.3) * -1.2, np.sin(0.3), 4.0], rtol=1e-12)
    assert not [p for p in tmp_path.iterdir() if p.suffix != ".so"]  # no temporary left behind


def test_different_functions_get_different_libraries(tmp_path, monkeypatch):
    monkeypatch.setenv("ECFLOW_OPT_CACHE", str(tmp_path))
    compiled_functions(_functions())
    y = ca.SX.sym("y")
    compiled_functions({"other": ca.Function("other", [y], [2 * y])})
    assert len(list(tmp_path.glob("*.so"))) == 2
