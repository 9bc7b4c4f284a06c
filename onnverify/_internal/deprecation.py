"""Renamed keywords: the old spelling keeps working for the 0.1.x series and warns."""

from __future__ import annotations

import warnings
from typing import Any

from onnverify.errors import InvalidValueError

__all__ = ["renamed_keyword"]


def renamed_keyword(function: str, old: str, old_value: Any, new: str, new_value: Any,
                    new_default: Any) -> Any:
    """The value of keyword ``new`` of ``function``, honouring its deprecated spelling ``old``.

    ``old_value is None``: ``new_value``. Otherwise a :class:`DeprecationWarning` (pointing at
    the caller of ``function``) and ``old_value``; both spelled with different values is an
    :class:`onnverify.errors.InvalidValueError` naming both.
    """
    if old_value is None:
        return new_value
    if new_value != new_default and new_value != old_value:
        raise InvalidValueError(
            f"{old}={old_value!r} and {new}={new_value!r}: {old}= is the deprecated name of "
            f"{new}=; pass only {new}=", field=new,
        )
    warnings.warn(
        f"{function}({old}=...) is deprecated and will be removed after 0.1.x; use {new}=",
        DeprecationWarning, stacklevel=3,
    )
    return old_value
