"""Exact polynomials of a loop on the imaginary axis, with certified real roots (python-flint).

For ``L0 = N/D`` with the design's float coefficients taken as exact rationals, every quantity
whose roots decide a crossing is a real polynomial in ``w`` built here in exact rational
arithmetic (``flint.fmpq_poly``), and its positive real roots come from FLINT's certified
complex root isolation (``complex_roots``: squarefree factorization, then isolating balls; a
real root is returned with an exactly zero imaginary part). So no root is skipped and none is
invented: the lists are complete *for the polynomial of the given coefficients*; only the final
conversion of each isolating ball to a float rounds.

- ``F(w) = |D(jw)|^2 - |N(jw)|^2`` (even): gain crossovers, and the sign of ``F`` on either side
  of each one (the crossing direction of Cooke and van den Driessche).
- ``P(w) = Im(N(jw) conj D(jw))`` (odd): ``L0(jw)`` is real exactly where ``P = 0``.
- ``Re(N(jw) conj D(jw))``: the sign of ``L0`` there.
- ``phi'(w) |N|^2 |D|^2 = R_N |D|^2 - R_D |N|^2 - tau |N|^2 |D|^2`` with
  ``R_p = Re(p'(jw) conj p(jw))`` (even): critical points of the delayed phase.
- ``d/dw (|N|^2/|D|^2)`` numerator (odd): critical points of ``|L0|``.

Even polynomials are solved in ``x = w^2`` and odd ones as ``w q(w^2)``, which halves the degree
and keeps roots near ``1/tau`` of a tiny delay away from float overflow (``x`` stays an arb ball).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

from onnverify._internal.lazy import LazyModule

flint = LazyModule("flint")  # imported on first use (its import costs more than this package)

__all__ = ["ExactLoop", "Root", "fmpq_of"]


def fmpq_of(x: float) -> flint.fmpq:
    """The exact rational value of a finite float."""
    n, d = float(x).as_integer_ratio()
    return flint.fmpq(n, d)


def _arb_to_fmpq(x: flint.arb) -> flint.fmpq:
    m, e = x.mid().man_exp()
    m, e = int(m), int(e)
    return flint.fmpq(m * 2**e) if e >= 0 else flint.fmpq(m, 2 ** (-e))


def _poly(asc: Sequence[flint.fmpq]) -> flint.fmpq_poly:
    return flint.fmpq_poly(list(asc))


def axis_parts(p: flint.fmpq_poly) -> tuple[flint.fmpq_poly, flint.fmpq_poly]:
    """``(Re p(jw), Im p(jw))`` as real polynomials in ``w`` for a real polynomial ``p(s)``."""
    re, im = [], []
    for k, c in enumerate(p.coeffs()):
        r = k % 4  # j^k = 1, j, -1, -j
        re.append(c if r == 0 else (-c if r == 2 else flint.fmpq(0)))
        im.append(c if r == 1 else (-c if r == 3 else flint.fmpq(0)))
    return _poly(re), _poly(im)


def _in_x(p: flint.fmpq_poly, parity: int) -> flint.fmpq_poly:
    """``e(x)`` with ``p(w) = e(w^2)`` (parity 0) or ``q(x)`` with ``p(w) = w q(w^2)`` (parity 1)."""
    c = p.coeffs()
    return _poly(c[parity::2])


@dataclass(frozen=True)
class Root:
    """A certified positive real root ``w`` of a polynomial in ``w`` (found in ``x = w^2``)."""

    w: float  # the float nearest to the centre of the isolating ball
    x: flint.arb  # the isolating ball of x = w^2
    multiplicity: int
    sign_below: int  # sign of the polynomial just below the root (on the gap to the next root)
    sign_above: int  # and just above


def _sign(q: flint.fmpq) -> int:
    return (q > 0) - (q < 0)


def positive_roots_x(e: flint.fmpq_poly) -> list[Root]:
    """Every root ``x > 0`` of ``e(x)``, ascending, with the sign of ``e`` on the gaps around it.

    The signs are exact: ``e`` is evaluated in rational arithmetic at a rational point strictly
    between consecutive isolating balls (or beyond the last one).
    """
    if e.is_zero() or e.degree() <= 0:
        return []
    with flint.ctx.workprec(80):
        raw = e.complex_roots()
    reals = sorted(((r.real, m) for r, m in raw if r.imag.is_zero()), key=lambda t: float(t[0].mid()))
    zero_is_root = e(flint.fmpq(0)) == 0
    pos: list[tuple[flint.arb, int]] = []
    for x, m in reals:
        if x > 0:
            pos.append((x, m))
        elif x.contains(0) and not zero_is_root and float(x.mid()) > 0:
            pos.append((x, m))  # a ball straddling 0 that is not the root 0: decide by its centre
    out: list[Root] = []
    lead = _sign(e.coeffs()[-1])
    for i, (x, m) in enumerate(pos):
        lo_edge = pos[i - 1][0].upper() if i > 0 else flint.arb(0)
        hi_edge = pos[i + 1][0].lower() if i + 1 < len(pos) else None
        below_pt = (_arb_to_fmpq(lo_edge) + _arb_to_fmpq(x.lower())) / 2
        if hi_edge is None:
            above_pt = _arb_to_fmpq(x.upper()) * 2 + 1
        else:
            above_pt = (_arb_to_fmpq(x.upper()) + _arb_to_fmpq(hi_edge)) / 2
        sb, sa = _sign(e(below_pt)), _sign(e(above_pt))
        if hi_edge is None and sa == 0:
            sa = lead
        with flint.ctx.workprec(80):
            w = float(x.sqrt().mid())
        out.append(Root(w, x, int(m), sb, sa))
    return out


def sign_on_ball(p_x: flint.fmpq_poly, x: flint.arb) -> int:
    """Sign of ``p_x`` over the ball ``x`` (0 when the enclosure contains 0)."""
    with flint.ctx.workprec(120):
        v = flint.arb_poly(p_x.coeffs())(x)
    return 1 if v > 0 else (-1 if v < 0 else 0)


class ExactLoop:
    """``N(s)``, ``D(s)`` of ``L0 = N/D`` in exact rationals (unscaled: ``s`` in rad/s)."""

    def __init__(self, num_desc: Sequence[float], den_desc: Sequence[float]):
        self.N = _poly([fmpq_of(c) for c in reversed(list(num_desc))])
        self.D = _poly([fmpq_of(c) for c in reversed(list(den_desc))])
        self.Nr, self.Ni = axis_parts(self.N)
        self.Dr, self.Di = axis_parts(self.D)

    # -- |N|^2, |D|^2 and the gain crossovers ------------------------------------------------
    @cached_property
    def abs2(self) -> tuple[flint.fmpq_poly, flint.fmpq_poly]:
        return self.Nr * self.Nr + self.Ni * self.Ni, self.Dr * self.Dr + self.Di * self.Di

    @cached_property
    def F(self) -> flint.fmpq_poly:
        """``|D(jw)|^2 - |N(jw)|^2``: positive where ``|L0| < 1``."""
        a, b = self.abs2
        return b - a

    def gain_crossovers(self) -> list[Root]:
        """Every ``w > 0`` with ``|N(jw)| = |D(jw)|`` (roots of ``F``), with the sign of ``F`` around."""
        return positive_roots_x(_in_x(self.F, 0))

    # -- phase crossovers of the delay-free loop ------------------------------------------------
    @cached_property
    def im_cross(self) -> flint.fmpq_poly:
        """``Im(N(jw) conj D(jw)) = Ni Dr - Nr Di`` (odd in ``w``)."""
        return self.Ni * self.Dr - self.Nr * self.Di

    @cached_property
    def re_cross(self) -> flint.fmpq_poly:
        """``Re(N(jw) conj D(jw)) = Nr Dr + Ni Di`` (even in ``w``)."""
        return self.Nr * self.Dr + self.Ni * self.Di

    @property
    def real_on_axis(self) -> bool:
        """``Im(N(jw) conj D(jw)) = 0`` for every ``w``: ``L0(jw)`` is real on the whole axis, so
        its phase crossovers are intervals, not points."""
        return self.im_cross.is_zero()

    def real_axis_points(self) -> list[tuple[Root, int]]:
        """Every ``w > 0`` where ``L0(jw)`` is real, with the sign of ``L0`` there (0: ``L0 = 0``)."""
        re_x = _in_x(self.re_cross, 0)
        if self.real_on_axis:
            # L0 real on the whole axis (a constant, or a ratio of even or of odd polynomials):
            # the crossovers fill intervals. The points that decide the margins there are the
            # extremes of |L0| (critical points) and the points with |L0| = 1 (gain crossovers):
            # those are returned, as representatives of a continuum (see ``real_on_axis``).
            reps = sorted(self.gain_crossovers() + self.magnitude_critical_points(), key=lambda r: r.w)
            return [(r, sign_on_ball(re_x, r.x)) for r in reps]
        roots = positive_roots_x(_in_x(self.im_cross, 1))
        return [(r, sign_on_ball(re_x, r.x)) for r in roots]

    # -- critical points --------------------------------------------------------------------
    @staticmethod
    def _re_derivative_product(p: flint.fmpq_poly, pr: flint.fmpq_poly, pi: flint.fmpq_poly) -> flint.fmpq_poly:
        dr, di = axis_parts(p.derivative())
        return dr * pr + di * pi

    @cached_property
    def _phase_parts(self) -> tuple[flint.fmpq_poly, flint.fmpq_poly]:
        a, b = self.abs2
        rn = self._re_derivative_product(self.N, self.Nr, self.Ni)
        rd = self._re_derivative_product(self.D, self.Dr, self.Di)
        return rn * b - rd * a, a * b

    def phase_critical_points(self, tau_s: float) -> list[Root]:
        """Every ``w > 0`` with ``d/dw (arg L0(jw) - w tau) = 0`` (``tau`` in [s] taken exact)."""
        q0, ab = self._phase_parts
        q = q0 - ab * fmpq_of(tau_s) if tau_s else q0
        if q.is_zero():
            return []
        return positive_roots_x(_in_x(q, 0))

    def magnitude_critical_points(self) -> list[Root]:
        """Every ``w > 0`` where ``d/dw |L0(jw)|^2 = 0``."""
        a, b = self.abs2
        q = a.derivative() * b - a * b.derivative()
        if q.is_zero():
            return []
        return positive_roots_x(_in_x(q, 1))

    def axis_zeros(self) -> list[Root]:
        """Every ``w > 0`` with ``N(jw) = 0`` (where the phase of ``L0`` jumps by pi)."""
        return positive_roots_x(_in_x(self.abs2[0], 0))

    # -- the closed loop at zero delay ----------------------------------------------------------
    def zero_delay_roots(self) -> tuple[int, list[Root], int]:
        """``(open RHP count, on-axis roots w > 0, multiplicity of s = 0)`` of ``D + N``, exact.

        On-axis roots are the real roots of ``gcd(Re chi(jw), Im chi(jw))``; the count with
        ``Re s > 0`` comes from the certified isolating balls of the roots of ``chi = D + N``.
        """
        chi = self.D + self.N
        if chi.is_zero():
            raise ArithmeticError("D + N is identically zero")
        cr, ci = axis_parts(chi)
        g = flint.fmpq_poly.gcd(cr, ci)
        # multiplicity of the root s = 0
        m0 = 0
        for c in chi.coeffs():
            if c != 0:
                break
            m0 += 1
        axis: list[Root] = []
        if g.degree() > 0:
            with flint.ctx.workprec(80):
                raw = g.complex_roots()
            for r, m in raw:
                if r.imag.is_zero() and r.real > 0:
                    axis.append(Root(float(r.real.mid()), r.real * r.real, int(m), 0, 0))
        if chi.degree() <= 0:
            return 0, axis, m0
        with flint.ctx.workprec(80):
            raw = chi.complex_roots()
        on_axis_points = [flint.acb(0)] + [flint.acb(0, sgn * a.x.sqrt()) for a in axis for sgn in (1, -1)]
        open_rhp = 0
        for r, m in raw:
            if r.real > 0:
                open_rhp += int(m)
            elif not r.real < 0 and not any(r.contains(p) or r.overlaps(p) for p in on_axis_points):
                # within the isolation radius of the axis but not on it: decide by the centre
                open_rhp += int(m) if float(r.real.mid()) > 0 else 0
        return open_rhp, axis, m0
