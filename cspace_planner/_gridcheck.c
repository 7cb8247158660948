/* cspace_planner._gridcheck: the O(1) cell lookup of a CSpaceMap, compiled.
 *
 * Grid(lower, upper, shape, wrap, table) is a callable object: grid(q0, ..., q{n-1})
 * returns True when the configuration lies in a certified-free cell, with exactly the
 * semantics of CSpaceMap.is_free: continuous (wrap) joints are taken mod 2 pi into
 * [lower, lower + 2 pi); outside the limits, NaN or inf -> False; cells are closed, so the
 * upper limit belongs to the last cell. table holds one byte per cell (C order); the objects
 * keep it packed to one bit per cell (8x less memory to miss in cache on large maps).
 * It exists because a Python state validity check costs three times OMPL's own call
 * overhead, most of it in per-joint floor() calls and dict lookups; this costs one call.
 * Walker does the same for the motion validator's cell traversal.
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
} Grid;

#define CELL_FREE(g, lin) (((g)->bits[(lin) >> 3] >> ((lin) & 7)) & 1)

static PyObject *grid_vectorcall(PyObject *self, PyObject *const *args, size_t nargsf, PyObject *kwnames) {
    Grid *g = (Grid *)self;
    Py_ssize_t nargs = PyVectorcall_NARGS(nargsf);
    if (nargs != g->n || (kwnames != NULL && PyTuple_GET_SIZE(kwnames) != 0)) {
        PyErr_Format(PyExc_TypeError, "expected %d joint values", g->n);
        return NULL;
    }
    Py_ssize_t lin = 0;
    for (int k = 0; k < g->n; k++) {
        double x = PyFloat_CheckExact(args[k]) ? PyFloat_AS_DOUBLE(args[k]) : PyFloat_AsDouble(args[k]);
        if (x == -1.0 && PyErr_Occurred()) return NULL;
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
        if (g->shape[k] < 1 || !(g->upper[k] > g->lower[k])) {
            PyErr_SetString(PyExc_ValueError, "every axis needs cells and upper > lower");
            return -1;
        }
        g->scale[k] = (double)g->shape[k] / (g->upper[k] - g->lower[k]);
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
    Py_XDECREF(g->table);
    Py_TYPE(g)->tp_free((PyObject *)g);
}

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
};


/* Walker(lower, upper, shape, wrap, table, short_way, tie_tol, max_crossings): the exact cell
 * traversal of a straight motion (Amanatides-Woo), the fast path of CSpaceMotionValidator.
 * walker(a0, ..., a{n-1}, b0, ..., b{n-1}) -> True (every cell passed is free), False, or None
 * when the motion needs the exact slow path in Python (a tie between crossings within
 * tie_tol, a joint at rest exactly on a cell boundary, more than max_crossings crossings).
 * It mirrors ompl_adapter._make_check_motion line by line. */
typedef struct {
    Grid grid;
    int short_way;
    double tie_tol;
    long long max_crossings;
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

static PyObject *walker_vectorcall(PyObject *self, PyObject *const *args, size_t nargsf, PyObject *kwnames) {
    Walker *w = (Walker *)self;
    Grid *g = &w->grid;
    int n = g->n;
    Py_ssize_t nargs = PyVectorcall_NARGS(nargsf);
    if (nargs != 2 * n || (kwnames != NULL && PyTuple_GET_SIZE(kwnames) != 0)) {
        PyErr_Format(PyExc_TypeError, "expected %d joint values (start, then end)", 2 * n);
        return NULL;
    }
    double t0[MAX_JOINTS], d[MAX_JOINTS], nx[MAX_JOINTS];
    long long c[MAX_JOINTS], r[MAX_JOINTS], st[MAX_JOINTS], of[MAX_JOINTS], wc[MAX_JOINTS];
    long long total = 0;
    for (int k = 0; k < n; k++) {
        double a = PyFloat_CheckExact(args[k]) ? PyFloat_AS_DOUBLE(args[k]) : PyFloat_AsDouble(args[k]);
        double b = PyFloat_CheckExact(args[n + k]) ? PyFloat_AS_DOUBLE(args[n + k]) : PyFloat_AsDouble(args[n + k]);
        if (PyErr_Occurred()) return NULL;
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
    w->grid.vectorcall = walker_vectorcall;
    return 0;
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
    .tp_dealloc = (destructor)grid_dealloc,
    .tp_call = PyVectorcall_Call,
    .tp_vectorcall_offset = offsetof(Grid, vectorcall),
    .tp_members = grid_members,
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
