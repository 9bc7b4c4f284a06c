"""Exceptions raised by :mod:`certificates`."""

from __future__ import annotations

from typing import Any

__all__ = [
    "CertificateError",
    "ClaimInputError",
    "ExactArithmeticError",
    "ReplayError",
    "ReportError",
    "SearchError",
    "UnknownClaim",
]


class CertificateError(Exception):
    """Root of every exception raised on purpose by :mod:`certificates`."""

    def __init__(self, message: str, *, field: str | None = None, **details: Any) -> None:
        super().__init__(message)
        self.field = field
        self.details = details


class UnknownClaim(CertificateError, KeyError):
    """A claim id that is not registered; the message suggests the nearest ids."""

    def __str__(self) -> str:  # KeyError would repr() the message
        return str(self.args[0])


class ClaimInputError(CertificateError, TypeError):
    """The input given to a claim is not of the kind the claim takes."""


class ReplayError(CertificateError, ValueError):
    """A certificate's serialized input cannot be decoded and re-checked."""


class ExactArithmeticError(CertificateError, ArithmeticError):
    """An exact recheck cannot be carried out: a non-finite value has no exact rational
    value, an exact system is singular, or a ball enclosure is too wide to decide."""


class SearchError(CertificateError, RuntimeError):
    """A counterexample search could not run: bad arguments, or a strategy that generates
    no valid input."""


class ReportError(CertificateError, ValueError):
    """Report data is malformed: a plot of an unknown type or with a missing or ragged field,
    or a report directory that cannot be written."""
