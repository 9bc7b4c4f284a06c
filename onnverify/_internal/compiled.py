"""The optional compiled kernels (``onnverify._internal._compiled``, built by ``setup.py`` where a C
compiler is found at install) and the switch that turns them off.

Two kernels, each the same arithmetic as a numpy path that stays in the package and answers
where the module did not build:

* ``FusedFrame``: the prepared CPL frame of :class:`onnverify._internal.frame_kernel.FrameKernel`
  in one call instead of sixteen numpy calls;
* ``grounded_triangle``: one triangle of the grounded Laplacian ``B1r' W B1r`` from the edge
  list, the matrix :func:`onnverify._internal.program_factor.grounded_laplacian_lower` builds by
  numpy calls, bit for bit.

``ONNVERIFY_KERNELS=numpy`` runs the numpy paths even where the module imports (to compare, or
to rule the compiled code out); ``compiled`` (or unset) uses the module where it exists.
"""

from __future__ import annotations

import os

#: the environment variable of the switch
KERNELS_ENV = "ONNVERIFY_KERNELS"

try:
    from onnverify._internal import _compiled as module
except ImportError:  # no compiler at install: the numpy paths serve
    module = None


def wanted() -> bool:
    """Whether the compiled kernels are to be used: the module imports and the switch does not
    say ``numpy``; a switch of any other value is a named error."""
    value = os.environ.get(KERNELS_ENV, "").strip().lower()
    if value not in ("", "compiled", "numpy"):
        from onnverify.errors import InvalidValueError

        raise InvalidValueError(f"{KERNELS_ENV}: expected 'compiled' or 'numpy', got {value!r}",
                                field=KERNELS_ENV)
    return module is not None and value != "numpy"
