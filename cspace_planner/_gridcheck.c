/* cspace_planner._gridcheck: the O(1) cell lookup of a CSpaceMap, compiled.
 *
 * Grid(lower, upper, shape, wrap, table) is a callable object: grid(q0, ..., q{n-1})
 * returns True when the configuration lies in a certified-free cell, with exactly the
 * semantics of CSpaceMap.is_free: continuous (wrap) joints are taken mod 2 pi into
 * [lower, lower + 2 pi); outside the limits, NaN or inf -> False; cells are closed, so the
 * upper limit belongs to the last cell. table holds one byte per cell (C order); the objects
 * keep it packed to one bit per cell (8x less memory to miss in cache on large maps).
 * It exists because a Python state validity check (ompl_adapter._python_is_valid) costs
 * several times OMPL's own call overhead, most of it in the per-joint loop of floor() calls
 * and dict lookups; this costs one call.
 * Walker does the same for the motion validator's cell traversal.
 *
 * Both can also take OMPL states directly: grid.on_states(reader) and walker.on_states(fallback,
 * reader) return twins (sharing the packed table) called as twin(state) and twin(s1, s2), which
 * read the states themselves (state[k], or one serialize call into a buffer), so OMPL's callback
 * reaches C without a Python frame in between; the walker's twin calls fallback(s1, s2) where
 * it would return None.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>
#include <math.h>
#include <string.h>

#define MAX_JOINTS 8
#define TWO_PI 6.283185307179586476925286766559

typedef struct {
    PyObject_HEAD
    vectorcallfunc vectorcall;
    int n;
    double lower[MAX_JOINTS], upper[MAX_JOINTS], scale[MAX_JOINTS];
    Py_ssize_t shape[MAX_JOINTS], strides[MAX_JOINTS];
    int wrap[MAX_JOINTS];
    PyObject *table;  /* bytes: the free cells packed one bit per cell, bit (lin & 7) of byte lin >> 3 */
    const unsigned char *bits;
    int from_states;  /* called with OMPL states instead of joint values */
    /* reading a state: ser(cap, state) writes its n values into the buffer buf (at vals), or,
       when ser is NULL, state[0] ... state[n-1] */
    PyObject *ser, *cap, *buf;
    Py_buffer view;  /* held while the twin lives (buf cannot be resized or freed under it) */
    int has_view;
    const double *vals;
} Grid;

/* The n joint values of a state; -1 with an exception set. */
static int read_state(Grid *g, PyObject *state, int n, double *out) {
    if (g->ser != NULL) {
        PyObject *call[2] = {g->cap, state};
        PyObject *r = PyObject_Vectorcall(g->ser, call, 2, NULL);
        if (r == NULL) return -1;
        Py_DECREF(r);
        memcpy(out, g->vals, (size_t)n * sizeof(double));
        return 0;
    }
    for (int k = 0; k < n; k++) {
        PyObject *key = PyLong_FromLong(k);
        if (key == NULL) return -1;
        PyObject *v = PyObject_GetItem(state, key);
        Py_DECREF(key);
        if (v == NULL) return -1;
        out[k] = PyFloat_AsDouble(v);
        Py_DECREF(v);
        if (out[k] == -1.0 && PyErr_Occurred()) return -1;
    }
    return 0;
}

/* The values a call passes: n floats, or (from_states) `states` states of n values each. */
static int read_args(Grid *g, PyObject *const *args, Py_ssize_t nargs, PyObject *kwnames, int states,
                     double *out) {
    int n = g->n;
    if (kwnames != NULL && PyTuple_GET_SIZE(kwnames) != 0) {
        PyErr_SetString(PyExc_TypeError, "positional arguments only");
        return -1;
    }
    if (g->from_states) {
        if (nargs != states) {
            PyErr_Format(PyExc_TypeError, "expected %d OMPL state(s)", states);
            return -1;
        }
        for (int s = 0; s < states; s++)
            if (read_state(g, args[s], n, out + s * n) < 0) return -1;
        return 0;
    }
    if (nargs != states * n) {
        PyErr_Format(PyExc_TypeError, "expected %d joint values", states * n);
        return -1;
    }
    for (Py_ssize_t i = 0; i < nargs; i++) {
        out[i] = PyFloat_CheckExact(args[i]) ? PyFloat_AS_DOUBLE(args[i]) : PyFloat_AsDouble(args[i]);
        if (out[i] == -1.0 && PyErr_Occurred()) return -1;
    }
    return 0;
}

/* Drop a twin's state reader (a no-op on a plain grid). */
static void clear_reader(Grid *g) {
    if (g->has_view) {
        PyBuffer_Release(&g->view);
        g->has_view = 0;
        g->vals = NULL;
    }
    Py_CLEAR(g->ser);
    Py_CLEAR(g->cap);
    Py_CLEAR(g->buf);
}

#define CELL_FREE(g, lin) (((g)->bits[(lin) >> 3] >> ((lin) & 7)) & 1)

static PyObject *grid_vectorcall(PyObject *self, PyObject *const *args, size_t nargsf, PyObject *kwnames) {
    Grid *g = (Grid *)self;
    double q[MAX_JOINTS];
    if (read_args(g, args, PyVectorcall_NARGS(nargsf), kwnames, 1, q) < 0) return NULL;
    Py_ssize_t lin = 0;
    for (int k = 0; k < g->n; k++) {
        double x = q[k];
        if (!isfinite(x)) Py_RETURN_FALSE;
        double lo = g->lower[k];
        if (g->wrap[k]) {  /* the same float operations as numpy's mod: lo + (x - lo) mod 2 pi */
            double r = fmod(x - lo, TWO_PI);
            if (r < 0.0) r += TWO_PI;
            if (r >= TWO_PI) r -= TWO_PI;
            x = lo + r;
        }
        if (x < lo || x > g->upper[k]) Py_RETURN_FALSE;
        Py_ssize_t i = (Py_ssize_t)floor((x - lo) * g->scale[k]);
        if (i >= g->shape[k]) i = g->shape[k] - 1;
        if (i < 0) i = 0;
        lin += i * g->strides[k];
    }
    if (CELL_FREE(g, lin)) Py_RETURN_TRUE;
    Py_RETURN_FALSE;
}

static int grid_init(Grid *g, PyObject *args, PyObject *kwargs) {
    PyObject *lower, *upper, *shape, *wrap, *table;
    if (kwargs != NULL && PyDict_Size(kwargs) != 0) {
        PyErr_SetString(PyExc_TypeError, "Grid takes positional arguments only");
        return -1;
    }
    if (!PyArg_ParseTuple(args, "OOOOO", &lower, &upper, &shape, &wrap, &table)) return -1;
    g->from_states = 0;
    clear_reader(g);
    Py_ssize_t n = PySequence_Length(lower);
    if (n < 1 || n > MAX_JOINTS || PySequence_Length(upper) != n || PySequence_Length(shape) != n ||
        PySequence_Length(wrap) != n) {
        PyErr_SetString(PyExc_ValueError, "lower, upper, shape and wrap need 1 to 8 entries each");
        return -1;
    }
    if (!PyBytes_Check(table)) {
        PyErr_SetString(PyExc_TypeError, "table must be bytes (one byte per cell)");
        return -1;
    }
    g->n = (int)n;
    Py_ssize_t total = 1;
    for (Py_ssize_t k = n - 1; k >= 0; k--) {
        PyObject *lo = PySequence_GetItem(lower, k), *hi = PySequence_GetItem(upper, k);
        PyObject *sh = PySequence_GetItem(shape, k), *wr = PySequence_GetItem(wrap, k);
        if (lo && hi && sh && wr) {
            g->lower[k] = PyFloat_AsDouble(lo);
            g->upper[k] = PyFloat_AsDouble(hi);
            g->shape[k] = PyLong_AsSsize_t(sh);
            g->wrap[k] = PyObject_IsTrue(wr);
        }
        Py_XDECREF(lo);
        Py_XDECREF(hi);
        Py_XDECREF(sh);
        Py_XDECREF(wr);
        if (PyErr_Occurred()) return -1;
        g->scale[k] = (double)g->shape[k] / (g->upper[k] - g->lower[k]);
        if (g->shape[k] < 1 || !isfinite(g->lower[k]) || !isfinite(g->upper[k]) || !(g->upper[k] > g->lower[k]) ||
            !isfinite(g->scale[k]) || !(g->scale[k] > 0.0)) {
            PyErr_SetString(PyExc_ValueError, "every axis needs cells and finite limits with upper > lower "
                            "(and a finite cell width)");
            return -1;
        }
        if (total > PY_SSIZE_T_MAX / g->shape[k]) {
            PyErr_SetString(PyExc_ValueError, "the grid has too many cells");
            return -1;
        }
        g->strides[k] = total;
        total *= g->shape[k];
    }
    if (PyBytes_GET_SIZE(table) != total) {
        PyErr_Format(PyExc_ValueError, "table has %zd bytes, the grid %zd cells", PyBytes_GET_SIZE(table), total);
        return -1;
    }
    PyObject *packed = PyBytes_FromStringAndSize(NULL, (total + 7) / 8);
    if (packed == NULL) return -1;
    unsigned char *dst = (unsigned char *)PyBytes_AS_STRING(packed);
    const unsigned char *src = (const unsigned char *)PyBytes_AS_STRING(table);
    memset(dst, 0, (size_t)((total + 7) / 8));
    for (Py_ssize_t i = 0; i < total; i++)
        if (src[i]) dst[i >> 3] |= (unsigned char)(1u << (i & 7));
    Py_XSETREF(g->table, packed);
    g->bits = dst;
    g->vectorcall = grid_vectorcall;
    return 0;
}

static void grid_dealloc(Grid *g) {
    clear_reader(g);
    Py_XDECREF(g->table);
    Py_TYPE(g)->tp_free((PyObject *)g);
}

/* A twin of grid g (sharing its packed table) of type `type`, called with OMPL states; reader is
   NULL/None (read state[k]) or (serialize, capsule, buffer): serialize(capsule, state) writes the
   n values as doubles into buffer. */
static Grid *state_twin(Grid *g, PyTypeObject *type, PyObject *reader) {
    PyObject *ser = NULL, *cap = NULL, *buf = NULL;
    Py_buffer view;
    int has_view = 0;
    if (reader != NULL && reader != Py_None) {
        if (!PyTuple_Check(reader) || PyTuple_GET_SIZE(reader) != 3 ||
            !PyCallable_Check(PyTuple_GET_ITEM(reader, 0))) {
            PyErr_SetString(PyExc_TypeError, "reader must be None or (serialize, capsule, buffer)");
            return NULL;
        }
        ser = PyTuple_GET_ITEM(reader, 0);
        cap = PyTuple_GET_ITEM(reader, 1);
        buf = PyTuple_GET_ITEM(reader, 2);
        if (PyObject_GetBuffer(buf, &view, PyBUF_SIMPLE) < 0) return NULL;
        if (view.len < (Py_ssize_t)(g->n * sizeof(double))) {
            PyErr_Format(PyExc_ValueError, "the buffer holds %zd bytes, %d joint values need more", view.len, g->n);
            PyBuffer_Release(&view);
            return NULL;
        }
        has_view = 1;
    }
    Grid *t = (Grid *)type->tp_alloc(type, 0);
    if (t == NULL) {
        if (has_view) PyBuffer_Release(&view);
        return NULL;
    }
    if (has_view) {
        t->view = view;
        t->has_view = 1;
        t->vals = (const double *)view.buf;
    }
    Py_XINCREF(ser);
    Py_XINCREF(cap);
    Py_XINCREF(buf);
    t->ser = ser;
    t->cap = cap;
    t->buf = buf;
    t->n = g->n;
    memcpy(t->lower, g->lower, sizeof g->lower);
    memcpy(t->upper, g->upper, sizeof g->upper);
    memcpy(t->scale, g->scale, sizeof g->scale);
    memcpy(t->shape, g->shape, sizeof g->shape);
    memcpy(t->strides, g->strides, sizeof g->strides);
    memcpy(t->wrap, g->wrap, sizeof g->wrap);
    Py_XINCREF(g->table);
    t->table = g->table;
    t->bits = g->bits;
    t->from_states = 1;
    t->vectorcall = g->vectorcall;
    return t;
}

static PyObject *grid_on_states(PyObject *self, PyObject *args) {
    PyObject *reader = NULL;
    if (!PyArg_ParseTuple(args, "|O", &reader)) return NULL;
    if (((Grid *)self)->table == NULL) {
        PyErr_SetString(PyExc_ValueError, "the grid is not initialised");
        return NULL;
    }
    return (PyObject *)state_twin((Grid *)self, Py_TYPE(self), reader);
}

static PyMethodDef grid_methods[] = {
    {"on_states", grid_on_states, METH_VARARGS,
     "on_states(reader=None) -> a twin called as twin(state) with an OMPL state: it reads state[k], or "
     "with reader = (serialize, capsule, buffer) calls serialize(capsule, state) and reads the buffer"},
    {NULL, NULL, 0, NULL},
};

static PyMemberDef grid_members[] = {
    {"__vectorcalloffset__", T_PYSSIZET, offsetof(Grid, vectorcall), READONLY, NULL},
    {NULL, 0, 0, 0, NULL},
};

static PyTypeObject GridType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "cspace_planner._gridcheck.Grid",
    .tp_doc = "Grid(lower, upper, shape, wrap, table): grid(q0, ..., qn-1) -> bool, CSpaceMap.is_free compiled",
    .tp_basicsize = sizeof(Grid),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_VECTORCALL,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)grid_init,
    .tp_dealloc = (destructor)grid_dealloc,
    .tp_call = PyVectorcall_Call,
    .tp_vectorcall_offset = offsetof(Grid, vectorcall),
    .tp_members = grid_members,
    .tp_methods = grid_methods,
};


/* Walker(lower, upper, shape, wrap, table, short_way, tie_tol, max_crossings): the exact cell
 * traversal of a straight motion (Amanatides-Woo), the fast path of CSpaceMotionValidator.
 * walker(a0, ..., a{n-1}, b0, ..., b{n-1}) -> True (every cell passed is free), False, or None
 * when the motion needs the exact slow path in Python (a tie between crossings within
 * tie_tol, a joint at rest exactly on a cell boundary, more than max_crossings crossings).
 * It mirrors the Python walk ompl_adapter._walk_n (its set-up pass over the joints, then the
 * stepping of ompl_adapter._step_one / _step_many) step by step, with the same arithmetic;
 * ompl_adapter._make_check_motion hands the None cases to the numpy traversal. */
typedef struct {
    Grid grid;
    int short_way;
    double tie_tol;
    long long max_crossings;
    PyObject *fallback;  /* with states: fallback(s1, s2) decides the motions the walk leaves (None) */
} Walker;

static double py_mod(double x, double m) {  /* Python's float %: the result has the sign of m */
    double r = fmod(x, m);
    if (r != 0.0 && ((r < 0.0) != (m < 0.0))) r += m;
    return r;
}

static long long py_imod(long long x, long long m) {
    long long r = x % m;
    return r < 0 ? r + m : r;
}

/* The walk of the motion q[0..n-1] -> q[n..2n-1]: True, False, or None (slow path). */
static PyObject *walk(Walker *w, const double *q) {
    Grid *g = &w->grid;
    int n = g->n;
    double t0[MAX_JOINTS], d[MAX_JOINTS], nx[MAX_JOINTS];
    long long c[MAX_JOINTS], r[MAX_JOINTS], st[MAX_JOINTS], of[MAX_JOINTS], wc[MAX_JOINTS];
    long long total = 0;
    for (int k = 0; k < n; k++) {
        double a = q[k], b = q[n + k];
        if (!isfinite(a) || !isfinite(b)) Py_RETURN_FALSE;
        double lo = g->lower[k], sc = g->scale[k], t1;
        if (g->wrap[k]) {
            t0[k] = (py_mod(a - lo, TWO_PI) + lo - lo) * sc;
            double dl = b - a;
            if (w->short_way) {
                if (dl > M_PI) dl -= TWO_PI;
                else if (dl < -M_PI) dl += TWO_PI;
            }
            t1 = t0[k] + dl * sc;
        } else {
            t0[k] = (a - lo) * sc;
            t1 = (b - lo) * sc;
        }
        if (!isfinite(t0[k]) || !isfinite(t1) || fabs(t0[k]) > 1e15 || fabs(t1) > 1e15) {
            if (!g->wrap[k]) Py_RETURN_FALSE;  /* far outside the limits */
            Py_RETURN_NONE;
        }
        d[k] = t1 - t0[k];
        if (d[k] > 0.0) {
            c[k] = (long long)floor(t0[k]);
            r[k] = (long long)ceil(t1) - 1 - c[k];
            st[k] = 1; of[k] = 1;
        } else if (d[k] < 0.0) {
            c[k] = (long long)ceil(t0[k]) - 1;
            r[k] = c[k] - (long long)floor(t1);
            st[k] = -1; of[k] = 0;
        } else {
            c[k] = (long long)floor(t0[k]);
            if ((double)c[k] == t0[k]) Py_RETURN_NONE;
            r[k] = 0; st[k] = 0; of[k] = 0;
        }
        if (r[k] > 0) nx[k] = ((double)(c[k] + of[k]) - t0[k]) / d[k];
        else { r[k] = 0; nx[k] = INFINITY; }
        if (g->wrap[k]) wc[k] = py_imod(c[k], g->shape[k]);
        else {
            long long last = c[k] + st[k] * r[k];
            if (c[k] < 0 || c[k] >= g->shape[k] || last < 0 || last >= g->shape[k]) Py_RETURN_FALSE;
            wc[k] = c[k];
        }
        total += r[k];
    }
    if (total > w->max_crossings) Py_RETURN_NONE;
    Py_ssize_t lin = 0;
    for (int k = 0; k < n; k++) lin += (Py_ssize_t)wc[k] * g->strides[k];
    if (!CELL_FREE(g, lin)) Py_RETURN_FALSE;
    for (;;) {
        int k = 0;  /* the first joint whose next crossing is not after any later one's */
        for (int j = 1; j < n; j++)
            if (nx[j] < nx[k]) k = j;
        double u = nx[k];
        if (isinf(u)) Py_RETURN_TRUE;
        for (int j = 0; j < n; j++)
            if (j != k && nx[j] - u <= w->tie_tol) Py_RETURN_NONE;
        c[k] += st[k];
        if (g->wrap[k]) {
            long long wn = py_imod(c[k], g->shape[k]);
            lin += (Py_ssize_t)(wn - wc[k]) * g->strides[k];
            wc[k] = wn;
        } else {
            lin += (Py_ssize_t)st[k] * g->strides[k];
        }
        if (!CELL_FREE(g, lin)) Py_RETURN_FALSE;
        r[k] -= 1;
        nx[k] = r[k] ? ((double)(c[k] + of[k]) - t0[k]) / d[k] : INFINITY;
    }
}

static PyObject *walker_vectorcall(PyObject *self, PyObject *const *args, size_t nargsf, PyObject *kwnames) {
    Walker *w = (Walker *)self;
    double q[2 * MAX_JOINTS];
    Py_ssize_t nargs = PyVectorcall_NARGS(nargsf);
    if (read_args(&w->grid, args, nargs, kwnames, 2, q) < 0) return NULL;
    PyObject *res = walk(w, q);
    if (res == Py_None && w->fallback != NULL) {  /* a twin: the slow path in Python */
        Py_DECREF(res);
        return PyObject_Vectorcall(w->fallback, args, (size_t)nargs, NULL);
    }
    return res;
}

static int walker_init(Walker *w, PyObject *args, PyObject *kwargs) {
    PyObject *lower, *upper, *shape, *wrap, *table;
    int short_way;
    double tie_tol;
    long long max_crossings;
    if (!PyArg_ParseTuple(args, "OOOOOpdL", &lower, &upper, &shape, &wrap, &table, &short_way, &tie_tol,
                          &max_crossings))
        return -1;
    PyObject *grid_args = Py_BuildValue("(OOOOO)", lower, upper, shape, wrap, table);
    if (grid_args == NULL) return -1;
    int rc = grid_init(&w->grid, grid_args, NULL);
    Py_DECREF(grid_args);
    if (rc < 0) return -1;
    w->short_way = short_way;
    w->tie_tol = tie_tol;
    w->max_crossings = max_crossings;
    Py_CLEAR(w->fallback);
    w->grid.vectorcall = walker_vectorcall;
    return 0;
}

static PyObject *walker_on_states(PyObject *self, PyObject *args) {
    Walker *w = (Walker *)self;
    PyObject *fallback, *reader = NULL;
    if (!PyArg_ParseTuple(args, "O|O", &fallback, &reader)) return NULL;
    if (w->grid.table == NULL) {
        PyErr_SetString(PyExc_ValueError, "the walker is not initialised");
        return NULL;
    }
    if (!PyCallable_Check(fallback)) {
        PyErr_SetString(PyExc_TypeError, "fallback must be callable");
        return NULL;
    }
    Walker *t = (Walker *)state_twin(&w->grid, Py_TYPE(self), reader);
    if (t == NULL) return NULL;
    t->short_way = w->short_way;
    t->tie_tol = w->tie_tol;
    t->max_crossings = w->max_crossings;
    Py_INCREF(fallback);
    t->fallback = fallback;
    return (PyObject *)t;
}

static PyMethodDef walker_methods[] = {
    {"on_states", walker_on_states, METH_VARARGS,
     "on_states(fallback, reader=None) -> a twin called as twin(s1, s2) with two OMPL states (read as "
     "Grid.on_states reads them); fallback(s1, s2) decides the motions the walk leaves to the slow path"},
    {NULL, NULL, 0, NULL},
};

static void walker_dealloc(Walker *w) {
    Py_CLEAR(w->fallback);
    grid_dealloc(&w->grid);
}

static PyTypeObject WalkerType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "cspace_planner._gridcheck.Walker",
    .tp_doc = "Walker(lower, upper, shape, wrap, table, short_way, tie_tol, max_crossings): "
              "walker(*start, *end) -> True/False, or None for the slow path",
    .tp_basicsize = sizeof(Walker),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_VECTORCALL,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)walker_init,
    .tp_dealloc = (destructor)walker_dealloc,
    .tp_call = PyVectorcall_Call,
    .tp_vectorcall_offset = offsetof(Grid, vectorcall),
    .tp_members = grid_members,
    .tp_methods = walker_methods,
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_gridcheck", NULL, -1, NULL};

PyMODINIT_FUNC PyInit__gridcheck(void) {
    if (PyType_Ready(&GridType) < 0 || PyType_Ready(&WalkerType) < 0) return NULL;
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) return NULL;
    Py_INCREF(&GridType);
    if (PyModule_AddObject(m, "Grid", (PyObject *)&GridType) < 0) {
        Py_DECREF(&GridType);
        Py_DECREF(m);
        return NULL;
    }
    Py_INCREF(&WalkerType);
    if (PyModule_AddObject(m, "Walker", (PyObject *)&WalkerType) < 0) {
        Py_DECREF(&WalkerType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
