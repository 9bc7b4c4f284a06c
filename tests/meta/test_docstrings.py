"""Every public function and class says what it computes and documents every argument
(after python-control control/tests/docstrings_test.py).

A parameter counts as documented when its name appears in the docstring of the function (for
a class: of the class or its ``__init__``), which is how numpydoc, Google style and our
"Attributes:" blocks all name them.
"""

from __future__ import annotations

import enum
import inspect

import pytest

from _meta_public import public_callables

CALLABLES = sorted(public_callables(), key=lambda item: item[0])


def _documented_text(obj) -> str:
    text = inspect.getdoc(obj) or ""
    if inspect.isclass(obj):
        init_doc = inspect.getdoc(obj.__init__) or ""
        if init_doc != inspect.getdoc(object.__init__):
            text += "\n" + init_doc
    return text


@pytest.mark.parametrize("qualname, obj", CALLABLES, ids=[name for name, _ in CALLABLES])
def test_public_callable_documents_every_parameter(qualname: str, obj) -> None:
    text = _documented_text(obj)
    assert text.strip(), f"{qualname} has no docstring"
    if inspect.isclass(obj) and issubclass(obj, enum.Enum):
        return  # an enum's "parameters" are Enum's own machinery, not ours
    try:
        signature = inspect.signature(obj)
    except (TypeError, ValueError):  # builtins and some C extensions carry none
        return
    skipped = (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD)
    missing = [
        p.name
        for p in signature.parameters.values()
        if p.kind not in skipped and p.name not in ("self", "cls") and p.name not in text
    ]
    assert not missing, f"{qualname}: parameters not documented in its docstring: {missing}"
