"""Unknown keyword arguments raise (after python-control control/tests/kwargs_test.py).

A public function that swallows ``**kwargs`` hides a user's typo (``tolerence="high"``) and
silently runs at the default. So no public callable takes ``**kwargs`` unless it is listed
below with a call proving that an unknown keyword still raises ``TypeError`` naming it.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from _meta_public import public_callables


def _call_scene_from_fusion(**bogus):
    from onnverify import fusion, observations

    rng = np.random.default_rng(0)
    pts = rng.uniform(0.0, 10.0, size=(5, 2))
    a = fusion.SemanticMap(pts, ["cup", "book", "table", "cup", "shelf"])
    result = fusion.fuse(a, a, eps=0.5, lam=1.0)
    return observations.scene_from_fusion(result, **bogus)


def _call_solve(**bogus):
    import solvers

    qp = solvers.QP(np.eye(2), np.ones(2))
    return solvers.solve(qp, **bogus)


# qualified name -> a call that forwards unknown keywords to the function under test.
VAR_KEYWORD_ALLOWED = {
    "onnverify.observations.scene_from_fusion": _call_scene_from_fusion,
}


def test_no_public_callable_swallows_unknown_keywords() -> None:
    offenders = []
    for qualname, obj in public_callables():
        try:
            signature = inspect.signature(obj)
        except (TypeError, ValueError):
            continue
        takes_var_keyword = any(p.kind is p.VAR_KEYWORD for p in signature.parameters.values())
        if takes_var_keyword and qualname not in VAR_KEYWORD_ALLOWED:
            offenders.append(qualname)
    assert not offenders, f"public callables taking **kwargs without a test: {offenders}"


@pytest.mark.parametrize("call", [*VAR_KEYWORD_ALLOWED.values(), _call_solve], ids=[*VAR_KEYWORD_ALLOWED, "solvers.solve"])
def test_unknown_keyword_raises_type_error_naming_it(call) -> None:
    with pytest.raises(TypeError, match="no_such_option"):
        call(no_such_option=1)
