/* cspace_planner._gridcheck: the O(1) cell lookup of a CSpaceMap, compiled.
 *
 * Grid(lower, upper, shape, wrap, table) is a callable object: grid(q0, ..., q{n-1})
 * returns True when the configuration lies in a certified-free cell, with exactly the
 * semantics of CSpaceMap.is_free: continuous (wrap) joints are taken mod 2 pi into
 * [lower, lower + 2 pi); outside the limits, NaN or inf -> False; cells are closed, so the
 * upper limit belongs to the last cell. table holds one byte per cell (C order).
 * It exists because a Python state validity check costs three times OMPL's own call
 * overhead, most of it in per-joint floor() calls and dict lookups; this costs one call.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>
#include <math.h>

#define MAX_JOINTS 8
#define TWO_PI 6.283185307179586476925286766559

typedef struct {
    PyObject_HEAD
    vectorcallfunc vectorcall;
    int n;
    double lower[MAX_JOINTS], upper[MAX_JOINTS], scale[MAX_JOINTS];
    Py_ssize_t shape[MAX_JOINTS], strides[MAX_JOINTS];
    int wrap[MAX_JOINTS];
    PyObject *table;
    const unsigned char *bits;
} Grid;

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
    if (g->bits[lin]) Py_RETURN_TRUE;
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
    Py_INCREF(table);
    Py_XSETREF(g->table, table);
    g->bits = (const unsigned char *)PyBytes_AS_STRING(table);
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

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_gridcheck", NULL, -1, NULL};

PyMODINIT_FUNC PyInit__gridcheck(void) {
    if (PyType_Ready(&GridType) < 0) return NULL;
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) return NULL;
    Py_INCREF(&GridType);
    if (PyModule_AddObject(m, "Grid", (PyObject *)&GridType) < 0) {
        Py_DECREF(&GridType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
