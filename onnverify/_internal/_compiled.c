/* The prepared CPL frame of onnverify._internal.frame_kernel._FusedFrame in one compiled call.
 *
 * FrameKernel._frame_fused runs a frame as sixteen numpy/scipy calls over one work buffer: two
 * compiled CSR products (the factor's triangular solves and x; then Cx and C'y for the residual
 * check) and a dozen elementwise operations, dot products and norms around them.  At 1e3 edges
 * the two products are ~14 us of arithmetic and the calls around them cost as much again, in
 * per-call overhead.  This module does the same steps in one C function, on the same buffer
 * layout (_fused_layout), with the same CSR matrices (their index arrays copied and checked
 * here once; their values read where Python keeps them) and the calling kernel's own weights
 * (passed at each call, as the numpy frame reads them: the residuals are judged on the frame's
 * own problem data, whatever product object the kernel holds):
 *
 *   a = w * x_hat;  tau_b = tau
 *   buf[i] = sum_jj A[jj] buf[Aj[jj]]          rows of A in order (z, u, x): each row reads
 *                                              the inputs or what an earlier row wrote
 *   px = w * x;  h = a - px
 *   buf[o3 + i] = sum_jj K[jj] buf[Kj[jj]]     the check rows: Cx, C'y (reading x and h)
 *   r = x - x_hat;  prim = Cx - tau_b;  stat = C'y - h;  y = h[closing]
 *   a'x, (Px)'x, h'r, tau'y;  the infinity norms of x, Cx, C'y, prim, stat, a, Px, tau
 *
 * Each product row sums its terms in the order scipy's csr_matvec does (from 0.0, entries in
 * storage order), and each elementwise step is the same IEEE operation numpy performs, so x, y,
 * both residual vectors and every norm are the numbers the numpy frame gives, bit for bit (the
 * module is compiled without floating-point contraction: see setup.py).  The four dot products
 * are summed in another order than BLAS's, so they (and the duality gap) agree to rounding.
 * Norms propagate NaN as numpy's maximum does.
 *
 * Safety: the index arrays are copied at construction and every index checked against the
 * buffer; every per-frame buffer is checked for type, layout and length on each call (a
 * mismatch answers NotImplemented, and the caller takes the numpy path).  The GIL is released
 * during the arithmetic.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#define N_SEGMENTS 12 /* z u x cx cty prim stat a px tau h r */

typedef struct {
    Py_ssize_t n_rows;
    int32_t *indptr;  /* owned copies, checked */
    int32_t *indices;
    PyObject *data;   /* the float64 values, read at each call (kept where Python keeps them) */
    Py_ssize_t nnz;
} csr_t;

typedef struct {
    PyObject_HEAD
    Py_ssize_t m, q, k;
    Py_ssize_t o[N_SEGMENTS + 1];
    csr_t solve, check;
    int64_t *closing;   /* owned copy, checked: (q,) in [0, m) */
} FusedFrame;

static void csr_clear(csr_t *c) {
    PyMem_Free(c->indptr);
    PyMem_Free(c->indices);
    c->indptr = c->indices = NULL;
    Py_CLEAR(c->data);
}

static void FusedFrame_dealloc(FusedFrame *self) {
    csr_clear(&self->solve);
    csr_clear(&self->check);
    PyMem_Free(self->closing);
    self->closing = NULL;
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* A read-only C-contiguous buffer of `count` items of format `fmt` ("d", "i" or "q"); -1 with
 * an exception set otherwise. */
static int get_vector(PyObject *obj, Py_buffer *view, const char *fmt, Py_ssize_t itemsize,
                      Py_ssize_t count, int writable, const char *name) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) return -1;
    const char *f = view->format ? view->format : "B";
    if (f[0] == '=' || f[0] == '<' || f[0] == '@') f++;
    int ok = view->itemsize == itemsize && view->len == count * itemsize && f[1] == '\0' &&
             (f[0] == fmt[0] || (fmt[0] == 'q' && (f[0] == 'l' && sizeof(long) == 8)) ||
              (fmt[0] == 'i' && (f[0] == 'l' && sizeof(long) == 4)));
    if (!ok) {
        PyBuffer_Release(view);
        PyErr_Format(PyExc_ValueError, "%s: expected %zd contiguous items of format '%s'", name,
                     count, fmt);
        return -1;
    }
    return 0;
}

/* Copy and check one CSR: rows write buf[row_offset + i], every column index lies in
 * [0, n_cols). */
static int csr_init(csr_t *c, PyObject *indptr, PyObject *indices, PyObject *data,
                    Py_ssize_t n_rows, Py_ssize_t n_cols, const char *name) {
    Py_buffer vp, vi, vd;
    if (get_vector(indptr, &vp, "i", 4, n_rows + 1, 0, name) < 0) return -1;
    const int32_t *p = (const int32_t *)vp.buf;
    Py_ssize_t nnz = p[n_rows];
    if (p[0] != 0 || nnz < 0) {
        PyBuffer_Release(&vp);
        PyErr_Format(PyExc_ValueError, "%s: indptr must start at 0", name);
        return -1;
    }
    for (Py_ssize_t i = 0; i < n_rows; i++) {
        if (p[i + 1] < p[i]) {
            PyBuffer_Release(&vp);
            PyErr_Format(PyExc_ValueError, "%s: indptr must not decrease", name);
            return -1;
        }
    }
    if (get_vector(indices, &vi, "i", 4, nnz, 0, name) < 0) {
        PyBuffer_Release(&vp);
        return -1;
    }
    if (get_vector(data, &vd, "d", 8, nnz, 0, name) < 0) {
        PyBuffer_Release(&vp);
        PyBuffer_Release(&vi);
        return -1;
    }
    PyBuffer_Release(&vd);
    const int32_t *ix = (const int32_t *)vi.buf;
    for (Py_ssize_t j = 0; j < nnz; j++) {
        if (ix[j] < 0 || ix[j] >= n_cols) {
            PyBuffer_Release(&vp);
            PyBuffer_Release(&vi);
            PyErr_Format(PyExc_ValueError, "%s: column index out of range", name);
            return -1;
        }
    }
    c->indptr = PyMem_Malloc((size_t)(n_rows + 1) * sizeof(int32_t));
    c->indices = PyMem_Malloc((size_t)(nnz > 0 ? nnz : 1) * sizeof(int32_t));
    if (!c->indptr || !c->indices) {
        PyBuffer_Release(&vp);
        PyBuffer_Release(&vi);
        PyErr_NoMemory();
        return -1;
    }
    memcpy(c->indptr, p, (size_t)(n_rows + 1) * sizeof(int32_t));
    memcpy(c->indices, ix, (size_t)nnz * sizeof(int32_t));
    PyBuffer_Release(&vp);
    PyBuffer_Release(&vi);
    c->n_rows = n_rows;
    c->nnz = nnz;
    Py_INCREF(data);
    c->data = data;
    return 0;
}

static int FusedFrame_init(FusedFrame *self, PyObject *args, PyObject *kwds) {
    static char *kwlist[] = {"m", "q", "k", "offsets", "solve_indptr", "solve_indices",
                             "solve_data", "check_indptr", "check_indices", "check_data",
                             "closing", NULL};
    Py_ssize_t m, q, k;
    PyObject *offsets, *sp, *si, *sd, *cp, *ci, *cd, *closing;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "nnnOOOOOOOO", kwlist, &m, &q, &k, &offsets,
                                     &sp, &si, &sd, &cp, &ci, &cd, &closing))
        return -1;
    if (self->closing || self->solve.indptr || self->check.indptr) {
        PyErr_SetString(PyExc_RuntimeError, "FusedFrame is initialized once");
        return -1;
    }
    if (m < 1 || q < 1 || k < 1) {
        PyErr_SetString(PyExc_ValueError, "m, q and k must be positive");
        return -1;
    }
    self->m = m, self->q = q, self->k = k;
    /* the layout of _fused_layout: z u x cx cty prim stat a px tau h r */
    Py_ssize_t sizes[N_SEGMENTS] = {k, k, m, q, m, q, m, m, m, q, m, m};
    self->o[0] = 0;
    for (int s = 0; s < N_SEGMENTS; s++) self->o[s + 1] = self->o[s] + sizes[s];
    Py_buffer vo;
    if (get_vector(offsets, &vo, "q", 8, N_SEGMENTS + 1, 0, "offsets") < 0) return -1;
    int same = memcmp(vo.buf, self->o, sizeof(self->o)) == 0;
    PyBuffer_Release(&vo);
    if (!same) {
        PyErr_SetString(PyExc_ValueError, "offsets: not the fused frame's layout");
        return -1;
    }
    Py_ssize_t n_buf = self->o[N_SEGMENTS];
    /* the solve rows write z, u, x (buf[0 .. o3)); the check rows write Cx, C'y */
    if (csr_init(&self->solve, sp, si, sd, self->o[3], n_buf, "solve") < 0) return -1;
    if (csr_init(&self->check, cp, ci, cd, self->o[5] - self->o[3], n_buf, "check") < 0) return -1;
    /* each solve row reads only the inputs (a, tau) or a row written before it; each check
     * row reads only x or h (what the numpy frame's products read) */
    for (Py_ssize_t i = 0; i < self->solve.n_rows; i++) {
        for (int32_t jj = self->solve.indptr[i]; jj < self->solve.indptr[i + 1]; jj++) {
            Py_ssize_t c = self->solve.indices[jj];
            int input = (c >= self->o[7] && c < self->o[8]) || (c >= self->o[9] && c < self->o[10]);
            if (!input && c >= i) {
                PyErr_SetString(PyExc_ValueError, "solve: a row reads a value before it is written");
                return -1;
            }
        }
    }
    for (Py_ssize_t jj = 0; jj < self->check.nnz; jj++) {
        Py_ssize_t c = self->check.indices[jj];
        if (!((c >= self->o[2] && c < self->o[3]) || (c >= self->o[10] && c < self->o[11]))) {
            PyErr_SetString(PyExc_ValueError, "check: a row reads outside x and h");
            return -1;
        }
    }
    Py_buffer vc;
    if (get_vector(closing, &vc, "q", 8, q, 0, "closing") < 0) return -1;
    self->closing = PyMem_Malloc((size_t)q * sizeof(int64_t));
    if (!self->closing) {
        PyBuffer_Release(&vc);
        PyErr_NoMemory();
        return -1;
    }
    memcpy(self->closing, vc.buf, (size_t)q * sizeof(int64_t));
    PyBuffer_Release(&vc);
    for (Py_ssize_t i = 0; i < q; i++) {
        if (self->closing[i] < 0 || self->closing[i] >= m) {
            PyErr_SetString(PyExc_ValueError, "closing: an edge index out of range");
            return -1;
        }
    }
    return 0;
}

static inline void csr_rows(const csr_t *c, const double *restrict val, double *buf,
                            double *out) {
    const int32_t *p = c->indptr, *ix = c->indices;
    for (Py_ssize_t i = 0; i < c->n_rows; i++) {
        double s = 0.0;
        for (int32_t jj = p[i]; jj < p[i + 1]; jj++) s += val[jj] * buf[ix[jj]];
        out[i] = s;
    }
}

/* A running infinity norm: the largest |v| (exact in any order) and whether a NaN was seen
 * (numpy's maximum propagates it); two of each, for the even and odd entries of a loop
 * unrolled by two, so that neither chain waits on the other. */
typedef struct {
    double m0, m1;
    int nan;
} norm_t;

#define NORM_INIT {0.0, 0.0, 0}
#define NORM_ADD(n, v, lane)                  \
    do {                                      \
        double a_ = fabs(v);                  \
        n.m##lane = a_ > n.m##lane ? a_ : n.m##lane; \
        n.nan |= a_ != a_;                    \
    } while (0)

static inline double norm_value(norm_t n) {
    return n.nan ? (double)NAN : (n.m0 > n.m1 ? n.m0 : n.m1);
}

/* run(buf, weights, x_hat, tau, x_out, y_out) -> 12 floats, None, or NotImplemented */
static PyObject *FusedFrame_run(FusedFrame *self, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 6) {
        PyErr_SetString(PyExc_TypeError, "run(buf, weights, x_hat, tau, x_out, y_out)");
        return NULL;
    }
    const Py_ssize_t m = self->m, q = self->q;
    const Py_ssize_t *o = self->o;
    Py_buffer vb, vx, vt, vxo, vyo, vw, vs, vc;
    Py_buffer *held[8];
    int n_held = 0;
    struct {
        PyObject *obj;
        Py_buffer *view;
        Py_ssize_t count;
        int writable;
        const char *name;
    } spec[8] = {{args[0], &vb, o[N_SEGMENTS], 1, "buf"}, {args[1], &vw, m, 0, "weights"},
                 {args[2], &vx, m, 0, "x_hat"},          {args[3], &vt, q, 0, "tau"},
                 {args[4], &vxo, m, 1, "x_out"},         {args[5], &vyo, q, 1, "y_out"},
                 {self->solve.data, &vs, self->solve.nnz, 0, "solve_data"},
                 {self->check.data, &vc, self->check.nnz, 0, "check_data"}};
    for (int s = 0; s < 8; s++) {
        if (get_vector(spec[s].obj, spec[s].view, "d", 8, spec[s].count, spec[s].writable,
                       spec[s].name) < 0) {
            for (int h = 0; h < n_held; h++) PyBuffer_Release(held[h]);
            if (s < 6) { /* a frame's own array of another layout: the caller's numpy path */
                PyErr_Clear();
                Py_RETURN_NOTIMPLEMENTED;
            }
            return NULL;
        }
        held[n_held++] = spec[s].view;
    }
    double *buf = (double *)vb.buf, *xo = (double *)vxo.buf, *yo = (double *)vyo.buf;
    const double *xh = (const double *)vx.buf, *tau = (const double *)vt.buf;
    const double *w = (const double *)vw.buf;
    int overlap = 0;
    /* the outputs must not be the inputs or the buffer (the caller makes them fresh) */
    const char *lo[3] = {(const char *)buf, (const char *)xh, (const char *)tau};
    const Py_ssize_t ln[3] = {vb.len, vx.len, vt.len};
    const char *outs[2] = {(const char *)xo, (const char *)yo};
    const Py_ssize_t outn[2] = {vxo.len, vyo.len};
    for (int a = 0; a < 2; a++) {
        for (int b = 0; b < 3; b++)
            if (outs[a] < lo[b] + ln[b] && lo[b] < outs[a] + outn[a]) overlap = 1;
    }
    if (outs[0] < outs[1] + outn[1] && outs[1] < outs[0] + outn[0]) overlap = 1;
    if ((const char *)xh < (const char *)buf + vb.len && (const char *)buf < (const char *)xh + vx.len)
        overlap = 1;
    if ((const char *)tau < (const char *)buf + vb.len && (const char *)buf < (const char *)tau + vt.len)
        overlap = 1;
    if (overlap) {
        for (int h = 0; h < n_held; h++) PyBuffer_Release(held[h]);
        Py_RETURN_NOTIMPLEMENTED;
    }
    double res[12];
    const double *sval = (const double *)vs.buf, *cval = (const double *)vc.buf;
    const int64_t *closing = self->closing;
    Py_BEGIN_ALLOW_THREADS
    double *x = buf + o[2], *cx = buf + o[3], *cty = buf + o[4], *prim = buf + o[5];
    double *stat = buf + o[6], *a = buf + o[7], *px = buf + o[8], *tb = buf + o[9];
    double *h = buf + o[10], *r = buf + o[11];
    norm_t n_x = NORM_INIT, n_cx = NORM_INIT, n_cty = NORM_INIT, n_prim = NORM_INIT;
    norm_t n_stat = NORM_INIT, n_a = NORM_INIT, n_px = NORM_INIT, n_tau = NORM_INIT;
    double xpx0 = 0.0, xpx1 = 0.0, ax0 = 0.0, ax1 = 0.0, hr0 = 0.0, hr1 = 0.0;
    double ty0 = 0.0, ty1 = 0.0;
    Py_ssize_t i;
    for (i = 0; i + 2 <= m; i += 2) {
        a[i] = w[i] * xh[i];
        a[i + 1] = w[i + 1] * xh[i + 1];
        NORM_ADD(n_a, a[i], 0);
        NORM_ADD(n_a, a[i + 1], 1);
    }
    for (; i < m; i++) {
        a[i] = w[i] * xh[i];
        NORM_ADD(n_a, a[i], 0);
    }
    for (i = 0; i < q; i++) {
        tb[i] = tau[i];
        NORM_ADD(n_tau, tau[i], 0);
    }
    res[7] = norm_value(n_tau);
    res[9] = norm_value(n_a); /* ||c|| */
    if (res[7] - res[7] == 0.0 && res[9] - res[9] == 0.0) { /* else None: the caller names it */
        csr_rows(&self->solve, sval, buf, buf);             /* z, u, x */
        for (i = 0; i < m; i++) {
            px[i] = w[i] * x[i]; /* P = W */
            h[i] = a[i] - px[i]; /* h = -(Px + c), c = -a */
        }
        csr_rows(&self->check, cval, buf, buf + o[3]); /* Cx, C'y (y = h[closing]) */
        for (i = 0; i + 2 <= m; i += 2) {
            double x0 = x[i], x1 = x[i + 1];
            r[i] = x0 - xh[i];
            r[i + 1] = x1 - xh[i + 1];
            stat[i] = cty[i] - h[i]; /* Px + c + C'y */
            stat[i + 1] = cty[i + 1] - h[i + 1];
            xo[i] = x0;
            xo[i + 1] = x1;
            NORM_ADD(n_x, x0, 0);
            NORM_ADD(n_x, x1, 1);
            NORM_ADD(n_px, px[i], 0);
            NORM_ADD(n_px, px[i + 1], 1);
            NORM_ADD(n_cty, cty[i], 0);
            NORM_ADD(n_cty, cty[i + 1], 1);
            NORM_ADD(n_stat, stat[i], 0);
            NORM_ADD(n_stat, stat[i + 1], 1);
            xpx0 += px[i] * x0;
            xpx1 += px[i + 1] * x1;
            ax0 += a[i] * x0;
            ax1 += a[i + 1] * x1;
            hr0 += h[i] * r[i];
            hr1 += h[i + 1] * r[i + 1];
        }
        for (; i < m; i++) {
            r[i] = x[i] - xh[i];
            stat[i] = cty[i] - h[i];
            xo[i] = x[i];
            NORM_ADD(n_x, x[i], 0);
            NORM_ADD(n_px, px[i], 0);
            NORM_ADD(n_cty, cty[i], 0);
            NORM_ADD(n_stat, stat[i], 0);
            xpx0 += px[i] * x[i];
            ax0 += a[i] * x[i];
            hr0 += h[i] * r[i];
        }
        for (i = 0; i + 2 <= q; i += 2) {
            prim[i] = cx[i] - tb[i];
            prim[i + 1] = cx[i + 1] - tb[i + 1];
            yo[i] = h[closing[i]];
            yo[i + 1] = h[closing[i + 1]];
            NORM_ADD(n_cx, cx[i], 0);
            NORM_ADD(n_cx, cx[i + 1], 1);
            NORM_ADD(n_prim, prim[i], 0);
            NORM_ADD(n_prim, prim[i + 1], 1);
            ty0 += tb[i] * yo[i];
            ty1 += tb[i + 1] * yo[i + 1];
        }
        for (; i < q; i++) {
            prim[i] = cx[i] - tb[i];
            yo[i] = h[closing[i]];
            NORM_ADD(n_cx, cx[i], 0);
            NORM_ADD(n_prim, prim[i], 0);
            ty0 += tb[i] * yo[i];
        }
        res[0] = norm_value(n_prim); /* primal_abs */
        res[1] = norm_value(n_stat); /* stationarity_abs */
        res[2] = xpx0 + xpx1;        /* x'Px */
        res[3] = ax0 + ax1;          /* a'x = -c'x */
        res[4] = ty0 + ty1;          /* tau'y */
        res[5] = norm_value(n_x);
        res[6] = norm_value(n_cx);
        res[8] = norm_value(n_px);
        res[10] = norm_value(n_cty);
        res[11] = hr0 + hr1; /* h'r = -r'W r */
    }
    Py_END_ALLOW_THREADS
    for (int s = 0; s < n_held; s++) PyBuffer_Release(held[s]);
    if (res[7] - res[7] != 0.0 || res[9] - res[9] != 0.0) Py_RETURN_NONE;
    PyObject *out = PyTuple_New(12);
    if (!out) return NULL;
    for (int s = 0; s < 12; s++) {
        PyObject *v = PyFloat_FromDouble(res[s]);
        if (!v) {
            Py_DECREF(out);
            return NULL;
        }
        PyTuple_SET_ITEM(out, s, v);
    }
    return out;
}

/* ------------------------------------------------------------------ the grounded Laplacian
 *
 * grounded_triangle(edges, keep_index, weights, nk, lower, indptr, indices, data) -> nnz
 *
 * One triangle of the grounded weighted Laplacian B1r' W B1r, canonical CSC (rows sorted in each
 * column, parallel edges summed), assembled from the edge list into the caller's arrays
 * (indptr: int32 (nk + 1,); indices: int32 and data: float64, each at least m + nk long):
 * program_factor._grounded_triangle's matrix, bit for bit.  That one builds the COO list
 * [off-diagonals in edge order; diagonal], sorts it by two stable counting passes (by row, then
 * by column) and sums repeated entries left to right; this does the same passes on the same
 * list, without the list: the diagonal is the two per-endpoint sums of the weights in edge order
 * (numpy's two bincounts, then their sum), an off-diagonal entry is -w_e at
 * (max, min) of its kept endpoints (lower) or (min, max) (upper), self-loops contribute nothing,
 * an edge with a grounded endpoint (keep_index < 0) only its kept endpoint's diagonal.
 * edges: int64 (m, 2), node numbers in [0, len(keep_index)); keep_index: int64, each in
 * [-1, nk).  A value out of range is a ValueError; nothing is written past the arrays' ends. */
static PyObject *grounded_triangle(PyObject *mod, PyObject *args) {
    PyObject *edges, *keep, *weights, *o_ptr, *o_idx, *o_val;
    Py_ssize_t nk;
    int lower;
    if (!PyArg_ParseTuple(args, "OOOnpOOO", &edges, &keep, &weights, &nk, &lower, &o_ptr, &o_idx,
                          &o_val))
        return NULL;
    Py_buffer ve, vk, vw, vp, vi, vv;
    if (PyObject_GetBuffer(keep, &vk, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return NULL;
    Py_ssize_t n = vk.len / 8;
    PyBuffer_Release(&vk);
    if (PyObject_GetBuffer(weights, &vw, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return NULL;
    Py_ssize_t m = vw.len / 8;
    PyBuffer_Release(&vw);
    if (nk < 0 || nk + m >= INT32_MAX) {
        PyErr_SetString(PyExc_ValueError, "grounded_triangle: nk out of range for 32-bit indices");
        return NULL;
    }
    if (get_vector(edges, &ve, "q", 8, 2 * m, 0, "edges") < 0) return NULL;
    if (get_vector(keep, &vk, "q", 8, n, 0, "keep_index") < 0) goto fail_e;
    if (get_vector(weights, &vw, "d", 8, m, 0, "weights") < 0) goto fail_k;
    if (get_vector(o_ptr, &vp, "i", 4, nk + 1, 1, "indptr") < 0) goto fail_w;
    if (PyObject_GetBuffer(o_idx, &vi, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) < 0)
        goto fail_p;
    if (PyObject_GetBuffer(o_val, &vv, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) < 0)
        goto fail_i;
    if (vi.itemsize != 4 || vi.len < (m + nk) * 4 || vv.itemsize != 8 || vv.len < (m + nk) * 8) {
        PyErr_SetString(PyExc_ValueError, "indices, data: each must hold at least m + nk entries (int32, float64)");
        goto fail_v;
    }
    const int64_t *E = (const int64_t *)ve.buf, *K = (const int64_t *)vk.buf;
    const double *w = (const double *)vw.buf;
    int32_t *indptr = (int32_t *)vp.buf, *indices = (int32_t *)vi.buf;
    double *data = (double *)vv.buf;
    for (Py_ssize_t e = 0; e < 2 * m; e++) {
        if (E[e] < 0 || E[e] >= n) {
            PyErr_SetString(PyExc_ValueError, "edges: a node number out of range");
            goto fail_v;
        }
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        if (K[i] < -1 || K[i] >= nk) {
            PyErr_SetString(PyExc_ValueError, "keep_index: a value outside [-1, nk)");
            goto fail_v;
        }
    }
    /* work: d1, d2 (nk doubles); row counts and cursors (nk + 1 int32); the row-major list
     * (m int32 columns, m doubles); column cursors (nk int32) */
    double *d1 = PyMem_Calloc((size_t)nk + 1, sizeof(double));
    double *d2 = PyMem_Calloc((size_t)nk + 1, sizeof(double));
    int32_t *rp = PyMem_Calloc((size_t)nk + 2, sizeof(int32_t));
    int32_t *cur = PyMem_Calloc((size_t)nk + 1, sizeof(int32_t));
    int32_t *rc = PyMem_Malloc(((size_t)m + 1) * sizeof(int32_t));
    double *rv = PyMem_Malloc(((size_t)m + 1) * sizeof(double));
    if (!d1 || !d2 || !rp || !cur || !rc || !rv) {
        PyErr_NoMemory();
        goto fail_work;
    }
    Py_ssize_t nnz;
    Py_BEGIN_ALLOW_THREADS
    /* the diagonal (the two bincounts) and the off-diagonal entries per row */
    for (Py_ssize_t e = 0; e < m; e++) {
        int64_t u = E[2 * e], v = E[2 * e + 1];
        if (u == v) continue; /* a self-loop: a zero column of B1 */
        int64_t s = K[u], t = K[v];
        if (s >= 0) d1[s] += w[e];
        if (t >= 0) d2[t] += w[e];
        if (s >= 0 && t >= 0) rp[(lower ? (s > t ? s : t) : (s < t ? s : t)) + 1]++;
    }
    for (Py_ssize_t i = 0; i < nk; i++) rp[i + 1] += rp[i];
    for (Py_ssize_t i = 0; i < nk; i++) cur[i] = rp[i];
    /* the row-major list, each row's entries in edge order (COO -> CSR, stable) */
    for (Py_ssize_t e = 0; e < m; e++) {
        int64_t u = E[2 * e], v = E[2 * e + 1];
        if (u == v) continue;
        int64_t s = K[u], t = K[v];
        if (s < 0 || t < 0) continue;
        int64_t lo = s < t ? s : t, hi = s < t ? t : s;
        int64_t r = lower ? hi : lo, c = lower ? lo : hi;
        int32_t pos = cur[r]++;
        rc[pos] = (int32_t)c;
        rv[pos] = -w[e];
    }
    /* column counts: the off-diagonal entries and one diagonal entry each */
    for (Py_ssize_t j = 0; j <= nk; j++) indptr[j] = 0;
    for (Py_ssize_t p = 0; p < rp[nk]; p++) indptr[rc[p] + 1]++;
    for (Py_ssize_t j = 0; j < nk; j++) indptr[j + 1] += indptr[j] + 1;
    /* CSR -> CSC, rows in order (stable): in a column, rows ascending, repeats in edge order;
     * the diagonal is a column's first row (lower) or its last (upper) */
    for (Py_ssize_t j = 0; j < nk; j++) {
        cur[j] = indptr[j];
        if (lower) {
            indices[cur[j]] = (int32_t)j;
            data[cur[j]++] = d1[j] + d2[j];
        }
    }
    for (Py_ssize_t r = 0; r < nk; r++) {
        if (!lower) { /* (r, r) closes column r: every other row of it is smaller */
            indices[cur[r]] = (int32_t)r;
            data[cur[r]++] = d1[r] + d2[r];
        }
        for (int32_t p = rp[r]; p < rp[r + 1]; p++) {
            int32_t c = rc[p], pos = cur[c]++;
            indices[pos] = (int32_t)r;
            data[pos] = rv[p];
        }
    }
    /* the repeated entries (parallel edges), summed left to right, compacted in place */
    nnz = 0;
    Py_ssize_t start = 0;
    for (Py_ssize_t j = 0; j < nk; j++) {
        Py_ssize_t end = indptr[j + 1], jj = start;
        while (jj < end) {
            int32_t row = indices[jj];
            double x = data[jj++];
            while (jj < end && indices[jj] == row) x += data[jj++];
            indices[nnz] = row;
            data[nnz++] = x;
        }
        start = end;
        indptr[j + 1] = (int32_t)nnz;
    }
    Py_END_ALLOW_THREADS
    PyMem_Free(d1), PyMem_Free(d2), PyMem_Free(rp), PyMem_Free(cur), PyMem_Free(rc), PyMem_Free(rv);
    PyBuffer_Release(&vv), PyBuffer_Release(&vi), PyBuffer_Release(&vp);
    PyBuffer_Release(&vw), PyBuffer_Release(&vk), PyBuffer_Release(&ve);
    return PyLong_FromSsize_t(nnz);
fail_work:
    PyMem_Free(d1), PyMem_Free(d2), PyMem_Free(rp), PyMem_Free(cur), PyMem_Free(rc), PyMem_Free(rv);
fail_v:
    PyBuffer_Release(&vv);
fail_i:
    PyBuffer_Release(&vi);
fail_p:
    PyBuffer_Release(&vp);
fail_w:
    PyBuffer_Release(&vw);
fail_k:
    PyBuffer_Release(&vk);
fail_e:
    PyBuffer_Release(&ve);
    return NULL;
}

/* ------------------------------------------------------------------ a CPL answer's residuals
 *
 * equality_check(weights, q, indptr, indices, data, tau, x, y, px, cty, cx) -> 8 floats
 *
 * The products and infinity norms of frame_kernel.equality_residuals (the residuals of
 * solvers.compute_residuals for min 1/2 x'Wx + q'x s.t. Cx = tau, at (x, y)), in one pass over
 * C (CSR: indptr, indices of int32 or int64, data float64; k rows, m columns):
 *   px = w * x;  cty = C'y;  cx = Cx;  s = (px + q) + cty;  then cx - tau,
 * returning (||px||, ||q||, ||C'y||, ||s||, ||x||, ||Cx||, ||tau||, ||Cx - tau||) with NaN
 * propagating, and writing px, cty and cx (Cx, not Cx - tau) into the caller's arrays.  Cx sums
 * each row from 0.0 in storage order (scipy's csr_matvec), C'y accumulates row by row in storage
 * order (scipy's csc_matvec on the same arrays, which the numpy path calls): the same numbers,
 * bit for bit.  The three dot products stay with the caller (numpy's pairwise sums). */
#define EQ_CHECK_LOOP(IDX)                                                        \
    do {                                                                          \
        const IDX *p = (const IDX *)vp.buf, *ix = (const IDX *)vi.buf;            \
        for (Py_ssize_t j = 0; j < k; j++) {                                      \
            double sx = 0.0, yj = y[j];                                           \
            for (IDX jj = p[j]; jj < p[j + 1]; jj++) {                            \
                IDX c = ix[jj];                                                   \
                double v = val[jj];                                               \
                sx += v * x[c];                                                   \
                cty[c] += v * yj;                                                 \
            }                                                                     \
            cx[j] = sx;                                                           \
        }                                                                         \
    } while (0)

static int check_csr(const Py_buffer *vp, const Py_buffer *vi, Py_ssize_t k, Py_ssize_t m,
                     int wide) {
    Py_ssize_t nnz = vi->len / vi->itemsize;
    for (Py_ssize_t j = 0; j <= k; j++) {
        int64_t a = wide ? ((const int64_t *)vp->buf)[j] : ((const int32_t *)vp->buf)[j];
        if (a < 0 || a > nnz || (j == 0 && a != 0)) return -1;
        if (j > 0) {
            int64_t b = wide ? ((const int64_t *)vp->buf)[j - 1] : ((const int32_t *)vp->buf)[j - 1];
            if (a < b) return -1;
        }
    }
    int64_t end = wide ? ((const int64_t *)vp->buf)[k] : ((const int32_t *)vp->buf)[k];
    if (end != nnz) return -1;
    for (Py_ssize_t jj = 0; jj < nnz; jj++) {
        int64_t c = wide ? ((const int64_t *)vi->buf)[jj] : ((const int32_t *)vi->buf)[jj];
        if (c < 0 || c >= m) return -1;
    }
    return 0;
}

static PyObject *equality_check(PyObject *mod, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 11) {
        PyErr_SetString(PyExc_TypeError,
                        "equality_check(weights, q, indptr, indices, data, tau, x, y, px, cty, cx)");
        return NULL;
    }
    Py_buffer vw, vq, vp, vi, vd, vt, vx, vy, vpx, vcty, vcx;
    Py_buffer *held[11];
    int n_held = 0;
    PyObject *result = NULL;
    /* sizes from weights (m) and tau (k) */
    if (PyObject_GetBuffer(args[0], &vw, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return NULL;
    Py_ssize_t m = vw.len / 8;
    PyBuffer_Release(&vw);
    if (PyObject_GetBuffer(args[5], &vt, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return NULL;
    Py_ssize_t k = vt.len / 8;
    PyBuffer_Release(&vt);
    if (PyObject_GetBuffer(args[2], &vp, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return NULL;
    int wide = vp.itemsize == 8;
    PyBuffer_Release(&vp);
    const char *ifmt = wide ? "q" : "i";
    Py_ssize_t isz = wide ? 8 : 4;
    if (PyObject_GetBuffer(args[3], &vi, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return NULL;
    Py_ssize_t nnz = vi.itemsize ? vi.len / vi.itemsize : 0;
    PyBuffer_Release(&vi);
    struct {
        PyObject *obj;
        Py_buffer *view;
        const char *fmt;
        Py_ssize_t size, count;
        int writable;
        const char *name;
    } spec[11] = {{args[0], &vw, "d", 8, m, 0, "weights"},   {args[1], &vq, "d", 8, m, 0, "q"},
                  {args[2], &vp, ifmt, isz, k + 1, 0, "indptr"},
                  {args[3], &vi, ifmt, isz, nnz, 0, "indices"},
                  {args[4], &vd, "d", 8, nnz, 0, "data"},    {args[5], &vt, "d", 8, k, 0, "tau"},
                  {args[6], &vx, "d", 8, m, 0, "x"},         {args[7], &vy, "d", 8, k, 0, "y"},
                  {args[8], &vpx, "d", 8, m, 1, "px"},       {args[9], &vcty, "d", 8, m, 1, "cty"},
                  {args[10], &vcx, "d", 8, k, 1, "cx"}};
    for (int s = 0; s < 11; s++) {
        if (get_vector(spec[s].obj, spec[s].view, spec[s].fmt, spec[s].size, spec[s].count,
                       spec[s].writable, spec[s].name) < 0)
            goto done;
        held[n_held++] = spec[s].view;
    }
    if (check_csr(&vp, &vi, k, m, wide) < 0) {
        PyErr_SetString(PyExc_ValueError, "equality_check: C is not a valid CSR of k x m");
        goto done;
    }
    /* the outputs must be distinct from each other and from the inputs */
    for (int a = 8; a < 11; a++) {
        for (int b = 0; b < 11; b++) {
            if (a == b) continue;
            const char *pa = spec[a].view->buf, *pb = spec[b].view->buf;
            if (pa < pb + spec[b].view->len && pb < pa + spec[a].view->len) {
                PyErr_SetString(PyExc_ValueError, "equality_check: an output overlaps another array");
                goto done;
            }
        }
    }
    {
        const double *w = vw.buf, *q = vq.buf, *val = vd.buf, *tau = vt.buf, *x = vx.buf;
        const double *y = vy.buf;
        double *px = vpx.buf, *cty = vcty.buf, *cx = vcx.buf;
        double res[8];
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t i = 0; i < m; i++) {
            px[i] = w[i] * x[i];
            cty[i] = 0.0;
        }
        if (wide) EQ_CHECK_LOOP(int64_t);
        else EQ_CHECK_LOOP(int32_t);
        norm_t n_px = NORM_INIT, n_q = NORM_INIT, n_cty = NORM_INIT, n_s = NORM_INIT;
        norm_t n_x = NORM_INIT, n_cx = NORM_INIT, n_tau = NORM_INIT, n_prim = NORM_INIT;
        for (Py_ssize_t i = 0; i < m; i++) {
            double si = (px[i] + q[i]) + cty[i];
            NORM_ADD(n_px, px[i], 0);
            NORM_ADD(n_q, q[i], 0);
            NORM_ADD(n_cty, cty[i], 1);
            NORM_ADD(n_s, si, 1);
            NORM_ADD(n_x, x[i], 0);
        }
        for (Py_ssize_t j = 0; j < k; j++) {
            NORM_ADD(n_cx, cx[j], 0);
            NORM_ADD(n_tau, tau[j], 1);
            NORM_ADD(n_prim, cx[j] - tau[j], 0);
        }
        res[0] = norm_value(n_px), res[1] = norm_value(n_q), res[2] = norm_value(n_cty);
        res[3] = norm_value(n_s), res[4] = norm_value(n_x), res[5] = norm_value(n_cx);
        res[6] = norm_value(n_tau), res[7] = norm_value(n_prim);
        Py_END_ALLOW_THREADS
        result = PyTuple_New(8);
        if (result) {
            for (int s = 0; s < 8; s++) {
                PyObject *v = PyFloat_FromDouble(res[s]);
                if (!v) {
                    Py_CLEAR(result);
                    break;
                }
                PyTuple_SET_ITEM(result, s, v);
            }
        }
    }
done:
    for (int h = 0; h < n_held; h++) PyBuffer_Release(held[h]);
    return result;
}

/* ------------------------------------------------------------------ fundamental cycles
 *
 * cycle_lengths(edges, nontree, parent, parent_edge, depth, lengths) -> nnz
 * cycle_fill(edges, nontree, parent, parent_edge, depth, indptr, indices, data)
 *
 * cochains.fundamental_cycles' matrix C row by row.  Row l is the cycle closed by the non-tree
 * edge e = (u, v) = edges[nontree[l]]: +1 on e, then the tree path from v up to the lowest common
 * ancestor and down to u, each tree edge (the parent edge of a node x walked) signed +1 where the
 * walk follows its orientation: from v's side a step from x up to its parent follows the edge
 * when edges[parent_edge[x], 0] == x; from u's side (walked down) when it does not.  Each entry
 * is the key 2 * column + (sign < 0), and a row's keys are sorted (its columns are distinct, so
 * this sorts the columns, sign and all): the numpy construction's keys and order, so the same
 * CSR, bit for bit.  The first call gives each row's length (1 + the two walks), the second
 * writes the rows into the caller's arrays (indptr of the lengths; indices int32 or int64).
 * The forest is checked first (every parent one level up, every parent edge joining the two),
 * so that each walk ends; a non-tree edge whose ends reach different roots is a ValueError. */
typedef struct {
    const int64_t *E, *nontree, *parent, *pedge, *depth;
    Py_ssize_t m, q, n;
} forest_t;

static int forest_views(PyObject *const *args, Py_buffer *views, forest_t *f) {
    /* edges (m, 2), nontree (q,), parent, parent_edge, depth (n,): int64 */
    Py_buffer *ve = &views[0], *vn = &views[1], *vp = &views[2], *vpe = &views[3], *vd = &views[4];
    if (PyObject_GetBuffer(args[0], ve, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return -1;
    f->m = ve->len / 16;
    PyBuffer_Release(ve);
    if (PyObject_GetBuffer(args[1], vn, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return -1;
    f->q = vn->len / 8;
    PyBuffer_Release(vn);
    if (PyObject_GetBuffer(args[2], vp, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return -1;
    f->n = vp->len / 8;
    PyBuffer_Release(vp);
    if (get_vector(args[0], ve, "q", 8, 2 * f->m, 0, "edges") < 0) return -1;
    if (get_vector(args[1], vn, "q", 8, f->q, 0, "nontree") < 0) goto f1;
    if (get_vector(args[2], vp, "q", 8, f->n, 0, "parent") < 0) goto f2;
    if (get_vector(args[3], vpe, "q", 8, f->n, 0, "parent_edge") < 0) goto f3;
    if (get_vector(args[4], vd, "q", 8, f->n, 0, "depth") < 0) goto f4;
    f->E = ve->buf, f->nontree = vn->buf, f->parent = vp->buf, f->pedge = vpe->buf;
    f->depth = vd->buf;
    for (Py_ssize_t e = 0; e < 2 * f->m; e++) {
        if (f->E[e] < 0 || f->E[e] >= f->n) {
            PyErr_SetString(PyExc_ValueError, "edges: a node number out of range");
            goto f5;
        }
    }
    for (Py_ssize_t x = 0; x < f->n; x++) {
        int64_t pe = f->pedge[x], px = f->parent[x];
        if (pe < 0) {
            if (f->depth[x] != 0) {
                PyErr_SetString(PyExc_ValueError, "depth: a root not at depth 0");
                goto f5;
            }
            continue;
        }
        if (pe >= f->m || px < 0 || px >= f->n || f->depth[px] != f->depth[x] - 1 ||
            !((f->E[2 * pe] == x && f->E[2 * pe + 1] == px) ||
              (f->E[2 * pe + 1] == x && f->E[2 * pe] == px))) {
            PyErr_SetString(PyExc_ValueError,
                            "parent: not a forest (a parent not one level up or not joined by the parent edge)");
            goto f5;
        }
    }
    for (Py_ssize_t l = 0; l < f->q; l++) {
        if (f->nontree[l] < 0 || f->nontree[l] >= f->m) {
            PyErr_SetString(PyExc_ValueError, "nontree: an edge index out of range");
            goto f5;
        }
    }
    return 0;
f5:
    PyBuffer_Release(vd);
f4:
    PyBuffer_Release(vpe);
f3:
    PyBuffer_Release(vp);
f2:
    PyBuffer_Release(vn);
f1:
    PyBuffer_Release(ve);
    return -1;
}

static void forest_release(Py_buffer *views) {
    for (int i = 0; i < 5; i++) PyBuffer_Release(&views[i]);
}

/* a node's step up: its parent and the key of its parent edge walked from v's side (u's side
 * flips the sign bit); one record per node, so a step reads one cache line */
typedef struct {
    int64_t parent, key, depth;
} step_t;

/* the steps of every node (key -1 at a root), or NULL with MemoryError set */
static step_t *forest_steps(const forest_t *f) {
    step_t *st = PyMem_Malloc(((size_t)f->n + 1) * sizeof(step_t));
    if (!st) {
        PyErr_NoMemory();
        return NULL;
    }
    for (Py_ssize_t x = 0; x < f->n; x++) {
        int64_t pe = f->pedge[x];
        st[x].parent = pe < 0 ? x : f->parent[x];
        st[x].key = pe < 0 ? -1 : 2 * pe + (f->E[2 * pe] == x ? 0 : 1);
        st[x].depth = f->depth[x];
    }
    return st;
}

/* the walk of row l: calls EMIT(key) for each entry (closing edge first, then the walks);
 * sets `bad` when the ends meet no common ancestor */
#define CYCLE_WALK(f, st, l, EMIT, bad)                                               \
    do {                                                                              \
        int64_t e_ = (f)->nontree[l];                                                 \
        int64_t b_ = (f)->E[2 * e_], a_ = (f)->E[2 * e_ + 1]; /* a: v's side, b: u's */ \
        EMIT(2 * e_);                                                                 \
        while (st[a_].depth > st[b_].depth) {                                         \
            EMIT(st[a_].key);                                                         \
            a_ = st[a_].parent;                                                       \
        }                                                                             \
        while (st[b_].depth > st[a_].depth) {                                         \
            EMIT(st[b_].key ^ 1);                                                     \
            b_ = st[b_].parent;                                                       \
        }                                                                             \
        while (a_ != b_) {                                                            \
            if (st[a_].key < 0) { /* two roots: the ends are in different trees */    \
                bad = 1;                                                              \
                break;                                                                \
            }                                                                         \
            EMIT(st[a_].key);                                                         \
            EMIT(st[b_].key ^ 1);                                                     \
            a_ = st[a_].parent;                                                       \
            b_ = st[b_].parent;                                                       \
        }                                                                             \
    } while (0)

static PyObject *cycle_lengths(PyObject *mod, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 6) {
        PyErr_SetString(PyExc_TypeError,
                        "cycle_lengths(edges, nontree, parent, parent_edge, depth, lengths)");
        return NULL;
    }
    Py_buffer views[5], vl;
    forest_t f;
    if (forest_views(args, views, &f) < 0) return NULL;
    if (get_vector(args[5], &vl, "q", 8, f.q, 1, "lengths") < 0) {
        forest_release(views);
        return NULL;
    }
    int64_t *len = vl.buf, total = 0;
    int bad = 0;
    step_t *st = forest_steps(&f);
    if (!st) {
        PyBuffer_Release(&vl);
        forest_release(views);
        return NULL;
    }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t l = 0; l < f.q && !bad; l++) {
        int64_t c = 0;
#define COUNT(key) ((void)(key), c++)
        CYCLE_WALK(&f, st, l, COUNT, bad);
#undef COUNT
        len[l] = c;
        total += c;
    }
    Py_END_ALLOW_THREADS
    PyMem_Free(st);
    PyBuffer_Release(&vl);
    forest_release(views);
    if (bad) {
        PyErr_SetString(PyExc_ValueError, "nontree: an edge whose ends lie in different trees");
        return NULL;
    }
    return PyLong_FromLongLong(total);
}

#define SORT_RUN 16

static void insertion_sort(int64_t *k, Py_ssize_t n) {
    for (Py_ssize_t i = 1; i < n; i++) {
        int64_t v = k[i];
        Py_ssize_t j = i;
        while (j > 0 && k[j - 1] > v) {
            k[j] = k[j - 1];
            j--;
        }
        k[j] = v;
    }
}

/* ascending, in place (tmp: n scratch keys): insertion sort on runs of SORT_RUN keys, then
 * bottom-up merges without branches on the keys (a conditional move per key), so that a row
 * of ~180 keys costs a few thousand cycles and not insertion sort's ~n^2 / 4 shifts */
static void sort_keys(int64_t *k, int64_t *tmp, Py_ssize_t n) {
    if (n <= SORT_RUN) {
        insertion_sort(k, n);
        return;
    }
    for (Py_ssize_t i = 0; i < n; i += SORT_RUN)
        insertion_sort(k + i, (n - i < SORT_RUN) ? n - i : SORT_RUN);
    int64_t *src = k, *dst = tmp;
    for (Py_ssize_t width = SORT_RUN; width < n; width *= 2) {
        for (Py_ssize_t lo = 0; lo < n; lo += 2 * width) {
            Py_ssize_t mid = lo + width < n ? lo + width : n;
            Py_ssize_t hi = lo + 2 * width < n ? lo + 2 * width : n;
            Py_ssize_t i = lo, j = mid, o = lo;
            while (i < mid && j < hi) {
                int64_t a = src[i], b = src[j];
                int take_b = b < a; /* stable: equal keys keep their order (keys are distinct) */
                dst[o++] = take_b ? b : a;
                j += take_b;
                i += 1 - take_b;
            }
            while (i < mid) dst[o++] = src[i++];
            while (j < hi) dst[o++] = src[j++];
        }
        int64_t *t = src;
        src = dst, dst = t;
    }
    if (src != k) memcpy(k, src, (size_t)n * sizeof(int64_t));
}

static PyObject *cycle_fill(PyObject *mod, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 8) {
        PyErr_SetString(PyExc_TypeError,
                        "cycle_fill(edges, nontree, parent, parent_edge, depth, indptr, indices, data)");
        return NULL;
    }
    Py_buffer views[5], vp, vi, vd;
    forest_t f;
    if (forest_views(args, views, &f) < 0) return NULL;
    if (get_vector(args[5], &vp, "q", 8, f.q + 1, 0, "indptr") < 0) {
        forest_release(views);
        return NULL;
    }
    const int64_t *indptr = vp.buf;
    int64_t nnz = indptr[f.q];
    int ok = indptr[0] == 0;
    for (Py_ssize_t l = 0; l < f.q && ok; l++) ok = indptr[l + 1] >= indptr[l];
    if (!ok) {
        PyBuffer_Release(&vp);
        forest_release(views);
        PyErr_SetString(PyExc_ValueError, "indptr: not a row pointer");
        return NULL;
    }
    if (PyObject_GetBuffer(args[6], &vi, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) < 0) {
        PyBuffer_Release(&vp);
        forest_release(views);
        return NULL;
    }
    int wide = vi.itemsize == 8;
    if (!(vi.itemsize == 4 || wide) || vi.len != nnz * vi.itemsize ||
        get_vector(args[7], &vd, "d", 8, nnz, 1, "data") < 0) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError, "indices: expected nnz int32 or int64 entries");
        PyBuffer_Release(&vi);
        PyBuffer_Release(&vp);
        forest_release(views);
        return NULL;
    }
    /* each row's keys walked into a scratch row, sorted there (sort_keys), then written; at 1e5
     * edges half the entries lie in rows longer than 32 (up to ~180): there a heapsort's
     * unpredictable branches cost 38 ms of the fill, insertion sort's shifts 23 ms, two global
     * counting passes' cache misses 50 ms */
    int64_t longest = 0;
    for (Py_ssize_t l = 0; l < f.q; l++)
        if (indptr[l + 1] - indptr[l] > longest) longest = indptr[l + 1] - indptr[l];
    int64_t *keys = PyMem_Malloc(2 * ((size_t)longest + 1) * sizeof(int64_t));
    step_t *st = keys ? forest_steps(&f) : NULL;
    if (!keys || !st) {
        PyMem_Free(keys);
        PyBuffer_Release(&vd);
        PyBuffer_Release(&vi);
        PyBuffer_Release(&vp);
        forest_release(views);
        return PyErr_Occurred() ? NULL : PyErr_NoMemory();
    }
    int bad = 0;
    double *data = vd.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t l = 0; l < f.q && !bad; l++) {
        int64_t c = 0, want = indptr[l + 1] - indptr[l];
#define STORE(key)                      \
        do {                            \
            if (c < want) keys[c] = (key); \
            c++;                        \
        } while (0)
        CYCLE_WALK(&f, st, l, STORE, bad);
#undef STORE
        if (c != want) { /* not the lengths cycle_lengths gave */
            bad = 2;
            break;
        }
        sort_keys(keys, keys + longest + 1, c);
        int64_t at = indptr[l];
        for (int64_t p = 0; p < c; p++) {
            int64_t key = keys[p];
            if (wide) ((int64_t *)vi.buf)[at + p] = key >> 1;
            else ((int32_t *)vi.buf)[at + p] = (int32_t)(key >> 1);
            data[at + p] = (key & 1) ? -1.0 : 1.0;
        }
    }
    Py_END_ALLOW_THREADS
    PyMem_Free(st);
    PyMem_Free(keys);
    PyBuffer_Release(&vd);
    PyBuffer_Release(&vi);
    PyBuffer_Release(&vp);
    forest_release(views);
    if (bad) {
        PyErr_SetString(PyExc_ValueError, bad == 1 ? "nontree: an edge whose ends lie in different trees"
                                                   : "indptr: not the cycles' lengths");
        return NULL;
    }
    Py_RETURN_NONE;
}

static PyMethodDef module_methods[] = {
    {"cycle_lengths", (PyCFunction)(void (*)(void))cycle_lengths, METH_FASTCALL,
     "cycle_lengths(edges, nontree, parent, parent_edge, depth, lengths) -> nnz: the length of\n"
     "each fundamental cycle's row (written into lengths)."},
    {"cycle_fill", (PyCFunction)(void (*)(void))cycle_fill, METH_FASTCALL,
     "cycle_fill(edges, nontree, parent, parent_edge, depth, indptr, indices, data): the rows\n"
     "of the fundamental-cycle matrix, sorted, into the given CSR arrays."},
    {"equality_check", (PyCFunction)(void (*)(void))equality_check, METH_FASTCALL,
     "equality_check(weights, q, indptr, indices, data, tau, x, y, px, cty, cx) -> (||Px||,\n"
     "||q||, ||C'y||, ||Px + q + C'y||, ||x||, ||Cx||, ||tau||, ||Cx - tau||), writing Px, C'y, Cx."},
    {"grounded_triangle", grounded_triangle, METH_VARARGS,
     "grounded_triangle(edges, keep_index, weights, nk, lower, indptr, indices, data) -> nnz:\n"
     "one triangle of the grounded weighted Laplacian, canonical CSC, into the given arrays."},
    {NULL, NULL, 0, NULL}};

static PyMethodDef FusedFrame_methods[] = {
    {"run", (PyCFunction)(void (*)(void))FusedFrame_run, METH_FASTCALL,
     "run(buf, weights, x_hat, tau, x_out, y_out) -> (primal_abs, stationarity_abs, x'Px, a'x, tau'y,\n"
     "||x||, ||Cx||, ||tau||, ||Px||, ||c||, ||C'y||, h'r), writing x and y; None when tau or\n"
     "W x_hat is not finite; NotImplemented when an array is not a contiguous float64 vector\n"
     "of its length (or overlaps another)."},
    {NULL, NULL, 0, NULL}};

static PyTypeObject FusedFrameType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "onnverify._internal._compiled.FusedFrame",
    .tp_basicsize = sizeof(FusedFrame),
    .tp_dealloc = (destructor)FusedFrame_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "The fused CPL frame's arithmetic (see the module's docstring).",
    .tp_methods = FusedFrame_methods,
    .tp_init = (initproc)FusedFrame_init,
    .tp_new = PyType_GenericNew,
};

static struct PyModuleDef compiled_module = {
    PyModuleDef_HEAD_INIT, "_compiled",
    "The prepared CPL frame in one compiled call (optional: onnverify runs the same frame in\n"
    "numpy calls without it).",
    -1, module_methods};

PyMODINIT_FUNC PyInit__compiled(void) {
    if (PyType_Ready(&FusedFrameType) < 0) return NULL;
    PyObject *mod = PyModule_Create(&compiled_module);
    if (!mod) return NULL;
    Py_INCREF(&FusedFrameType);
    if (PyModule_AddObject(mod, "FusedFrame", (PyObject *)&FusedFrameType) < 0) {
        Py_DECREF(&FusedFrameType);
        Py_DECREF(mod);
        return NULL;
    }
    return mod;
}
