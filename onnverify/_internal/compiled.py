"""The optional compiled kernels (``onnverify._internal._compiled``, built by ``setup.py`` where a C
compiler is found at install) and the switch that turns them off.

Four kernels of the structured CPL, each the arithmetic of a numpy path that stays in the
package and answers where the module did not build, with the same numbers bit for bit (the
frame's four dot products to rounding):

* ``FusedFrame``: the prepared CPL frame of :class:`onnverify._internal.frame_kernel.FrameKernel`
  in one call instead of sixteen numpy calls;
* ``grounded_triangle``: one triangle of the grounded Laplacian ``B1r' W B1r`` from the edge
  list (:func:`onnverify._internal.program_factor.grounded_laplacian_lower` / ``_upper``);
* ``equality_check``: the products and norms of the structured CPL's residual check
  (:func:`onnverify._internal.frame_kernel.equality_residuals`) in one pass over ``C``;
* ``cycle_lengths`` / ``cycle_fill``: the fundamental-cycle matrix
  (:func:`onnverify.cochains.fundamental_cycles`).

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
