"""``solvers.QP`` takes real numbers only (issue 14): complex data, booleans, strings and
object arrays are a named ``ProblemError`` naming the field, never a cast with a
ComplexWarning; integer and float dtypes of any width give the same problem as float64."""

from __future__ import annotations

import warnings
from fractions import Fraction

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import assume, given
from hypothesis import strategies as st

from solvers import QP
from solvers.errors import ProblemError

# Every field of the QP with valid data for n = 2 (one equality row, one inequality row).
GOOD = dict(P=np.eye(2), q=np.array([1.0, -1.0]), A=np.array([[1.0, 1.0]]), b=np.array([1.0]),
            G=np.array([[1.0, 0.0]]), h=np.array([2.0]), lb=np.array([-3.0, -3.0]),
            ub=np.array([3.0, 3.0]))
FIELDS = list(GOOD)


def _bad(value: np.ndarray, kind: str):
    if kind == "complex":
        return value * (1 + 1j)
    if kind == "complex_zero_imag":  # still refused: the caller must say it means the real part
        return value.astype(complex)
    if kind == "bool":
        return value != 0
    if kind == "str":
        return value.astype(str)
    if kind == "object":
        return np.array([Fraction(int(v)) for v in value.flat], dtype=object).reshape(value.shape)
    if kind == "list_of_complex":
        return (value * 1j).tolist()
    if kind == "list_with_none":
        out = value.tolist()
        if value.ndim == 2:
            out[0][0] = None
        else:
            out[0] = None
        return out
    raise AssertionError(kind)


BAD_KINDS = ["complex", "complex_zero_imag", "bool", "str", "object", "list_of_complex",
             "list_with_none"]


@pytest.mark.parametrize("kind", BAD_KINDS)
@pytest.mark.parametrize("field", FIELDS)
def test_non_real_data_is_a_named_error_naming_the_field(field, kind):
    data = dict(GOOD)
    data[field] = _bad(GOOD[field], kind)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no ComplexWarning, no DeprecationWarning on the way
        with pytest.raises(ProblemError, match=rf"^{field}: expected ") as info:
            QP(**data)
    assert info.value.field == field
    assert isinstance(info.value, ValueError)
    if "complex" in kind:
        assert "complex" in str(info.value) and "imaginary part" in str(info.value)
    if kind == "bool":
        assert "bool" in str(info.value)


@pytest.mark.parametrize("field", ["P", "A", "G"])
@pytest.mark.parametrize("dtype", [complex, bool])
def test_sparse_matrices_of_non_real_dtype_are_refused(field, dtype):
    data = dict(GOOD)
    data[field] = sp.csr_matrix(GOOD[field].astype(dtype))
    with pytest.raises(ProblemError, match=rf"^{field}: expected real numbers") as info:
        QP(**data)
    assert info.value.field == field


@pytest.mark.parametrize("value", ["1.5", True, None, 1j])
def test_a_scalar_that_is_not_a_number_is_refused_for_a_length_one_vector(value):
    with pytest.raises(ProblemError, match=r"^q: expected a numeric vector, got ") as info:
        QP(np.eye(1), value)
    assert info.value.field == "q"


def test_with_vectors_refuses_complex_right_hand_sides():
    qp = QP(**GOOD)
    for field in ("q", "b", "h", "lb", "ub"):
        with pytest.raises(ProblemError, match=rf"^{field}: expected real numbers"):
            qp.with_vectors(**{field: GOOD[field] * 1j})


def test_objective_refuses_a_complex_point():
    qp = QP(**GOOD)
    assert qp.objective([1, 2]) == 0.5 * 5 + (1.0 - 2.0)
    with pytest.raises(ProblemError, match=r"^x: expected real numbers .*complex"):
        qp.objective([1j, 0.0])
    with pytest.raises(ProblemError, match=r"^x: expected a vector of length 2"):
        qp.objective([1.0, 0.0, 0.0])


def test_ragged_lists_are_named():
    with pytest.raises(ProblemError, match=r"^P: expected a 2-D .* rows have different lengths"):
        QP([[1.0, 0.0], [1.0]], [0.0, 0.0])


_REAL_DTYPES = [np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint32, np.float16,
                np.float32, np.float64, np.longdouble]


@given(dtype=st.sampled_from(_REAL_DTYPES), field=st.sampled_from(FIELDS),
       sparse=st.booleans())
def test_every_integer_or_float_dtype_gives_the_float64_problem(dtype, field, sparse):
    assume(np.issubdtype(dtype, np.signedinteger) or np.issubdtype(dtype, np.floating)
           or np.all(GOOD[field] >= 0))  # -1 as uint8 is 255: another problem
    data = dict(GOOD)
    value = GOOD[field].astype(dtype)
    if sparse and value.ndim == 2 and dtype is not np.float16:  # scipy.sparse has no float16
        value = sp.csc_matrix(value)
    data[field] = value
    got, ref = QP(**data), QP(**GOOD)
    for name in FIELDS:
        a, b = getattr(got, name), getattr(ref, name)
        if sp.issparse(a):
            a, b = a.toarray(), b.toarray()
        assert a.dtype == np.float64
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("x, y, field", [([1j, 0.0], [0.0], "x"), ([1.0, 0.0], [0.0, 0.0], "y"),
                                         (["a", "b"], None, "x"), ([1.0, 0.0], [[0.0], [1.0]], "y")])
def test_compute_residuals_names_a_bad_point(x, y, field):
    import solvers

    qp = solvers.QP(P=np.eye(2), q=[0.0, 0.0], A=[[1.0, 1.0]], b=[1.0])
    with pytest.raises(solvers.errors.ProblemError, match=rf"^{field}: expected a real vector of length"):
        solvers.compute_residuals(qp, x, y)
