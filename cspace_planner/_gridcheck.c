/* cspace_planner._gridcheck: the O(1) cell lookup of a CSpaceMap or a LevelTree, compiled.
 *
 * Grid(lower, upper, shape, wrap, table) is a callable object: grid(q0, ..., q{n-1})
 * returns True when the configuration lies in a certified-free cell, with exactly the
 * semantics of CSpaceMap.is_free: continuous (wrap) joints are taken mod 2 pi into
 * [lower, lower + 2 pi] by the float operations of Python's % (engine.cmap.cell_of_values);
 * outside the limits, NaN or inf -> False; cells are closed, so the upper limit belongs to
 * the last cell. table holds one byte per cell (C order); the objects keep it packed to one
 * bit per cell (8x less memory to miss in cache on large maps). Or table is a TreeRows (a
 * level tree's bits, below): the cell is then answered by descending the tree.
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
 *
 * TreeRows(shape, dense, table, fetch) holds a level tree's bits (engine.tree.LevelTree): the
 * dense levels' bits, and per deeper level k a hash table from a prefix cell (i_1 ... i_{k-1})
 * to its row, the N_k bits "free through level k". A cell is free when its dense bit is set and
 * the row of every deeper level on its path has its bit set (LevelTree.refusing_level). A row
 * not held is asked of fetch(k, prefix) (the tree computes and memoises it, and inserts it here
 * through insert() when it keeps it), so a lookup that finds its rows never leaves C. Lookups
 * answered by a held row are counted per level (hits()); the tree counts the others.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>
#include <math.h>
#include <string.h>

#define MAX_JOINTS 8
#define TWO_PI 6.283185307179586476925286766559
#define GOLDEN 0x9E3779B97F4A7C15ULL /* Fibonacci hashing: the slot of key is (key * GOLDEN) >> shift */

static double py_mod(double x, double m) {  /* Python's float %: the result has the sign of m */
    double r = fmod(x, m);
    if (r != 0.0) {
        if ((r < 0.0) != (m < 0.0)) r += m;
    } else {
        r = copysign(0.0, m);
    }
    return r;
}

static long long py_imod(long long x, long long m) {
    long long r = x % m;
    return r < 0 ? r + m : r;
}


/* ---- TreeRows: a level tree's bits --------------------------------------------------------- */

typedef struct {
    unsigned long long *slots; /* cap slots of `words` words: the key + 1 (0: empty), then the row */
    Py_ssize_t cap, count;     /* cap: 0 or a power of two, at least 16; at most half of it in use */
    Py_ssize_t words;          /* per slot: 1 + ceil(N_k / 64); cell i is bit i & 63 of word 1 + i / 64 */
    int shift;                 /* 64 - log2(cap) */
    long long hits;            /* lookups answered by a held row */
} RowTable;

typedef struct {
    PyObject_HEAD
    int n, dense;
    Py_ssize_t shape[MAX_JOINTS], dstrides[MAX_JOINTS];
    PyObject *table; /* bytes: the dense levels' free cells packed one bit per cell */
    const unsigned char *bits;
    RowTable levels[MAX_JOINTS]; /* levels[k], k >= dense: level k + 1, rows under prefixes of k cells */
    PyObject *fetch;             /* fetch(level, prefix) -> the row, for a row not held here */
} TreeRows;

static PyTypeObject TreeRowsType;

/* The row (its first word) of key, or NULL. */
static const unsigned long long *rt_find(const RowTable *t, unsigned long long key) {
    if (t->cap == 0) return NULL;
    unsigned long long want = key + 1;
    size_t mask = (size_t)t->cap - 1, i = (size_t)((key * GOLDEN) >> t->shift);
    for (;;) {
        const unsigned long long *s = t->slots + i * (size_t)t->words;
        if (s[0] == want) return s + 1;
        if (s[0] == 0) return NULL;
        i = (i + 1) & mask;
    }
}

static int rt_grow(RowTable *t) {
    Py_ssize_t cap = t->cap ? 2 * t->cap : 16;
    if (cap > PY_SSIZE_T_MAX / 8 / t->words) {
        PyErr_NoMemory();
        return -1;
    }
    int shift = 64;
    for (Py_ssize_t c = cap; c > 1; c >>= 1) shift--;
    unsigned long long *slots = PyMem_Calloc((size_t)(cap * t->words), sizeof(unsigned long long));
    if (slots == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    size_t mask = (size_t)cap - 1, w = (size_t)t->words;
    for (Py_ssize_t j = 0; j < t->cap; j++) {
        const unsigned long long *s = t->slots + (size_t)j * w;
        if (s[0] == 0) continue;
        size_t i = (size_t)(((s[0] - 1) * GOLDEN) >> shift);
        while (slots[i * w] != 0) i = (i + 1) & mask;
        memcpy(slots + i * w, s, w * sizeof *s);
    }
    PyMem_Free(t->slots);
    t->slots = slots;
    t->cap = cap;
    t->shift = shift;
    return 0;
}

/* The row of key to write into (a new one cleared), or NULL with an exception set. */
static unsigned long long *rt_slot(RowTable *t, unsigned long long key) {
    unsigned long long *row = (unsigned long long *)rt_find(t, key);
    if (row != NULL) return row;
    if (2 * (t->count + 1) > t->cap && rt_grow(t) < 0) return NULL;
    size_t mask = (size_t)t->cap - 1, w = (size_t)t->words, i = (size_t)((key * GOLDEN) >> t->shift);
    while (t->slots[i * w] != 0) i = (i + 1) & mask;
    unsigned long long *s = t->slots + i * w;
    s[0] = key + 1;
    t->count++;
    return s + 1;
}

static void rt_free(RowTable *t) {
    PyMem_Free(t->slots);
    t->slots = NULL;
    t->cap = t->count = 0;
    t->hits = 0;
}

/* The bit of cell c[k] in the row of level k + 1 under the prefix c[0 .. k-1], asked of fetch:
   1, 0, or -1 with an exception set (whatever fetch raised). */
static int fetch_bit(TreeRows *t, int k, const long long *c) {
    PyObject *fetch = t->fetch;
    if (fetch == NULL) {
        PyErr_SetString(PyExc_ValueError, "the tree rows are not initialised");
        return -1;
    }
    PyObject *prefix = PyTuple_New(k), *level = PyLong_FromLong(k + 1);
    if (prefix == NULL || level == NULL) goto fail;
    for (int j = 0; j < k; j++) {
        PyObject *v = PyLong_FromLongLong(c[j]);
        if (v == NULL) goto fail;
        PyTuple_SET_ITEM(prefix, j, v);
    }
    Py_INCREF(fetch); /* held through the call, whatever it does to t */
    PyObject *argv[2] = {level, prefix};
    PyObject *row = PyObject_Vectorcall(fetch, argv, 2, NULL);
    Py_DECREF(fetch);
    Py_DECREF(level);
    Py_DECREF(prefix);
    if (row == NULL) return -1;
    PyObject *item = PySequence_GetItem(row, (Py_ssize_t)c[k]);
    Py_DECREF(row);
    if (item == NULL) return -1;
    int bit = PyObject_IsTrue(item);
    Py_DECREF(item);
    return bit;
fail:
    Py_XDECREF(prefix);
    Py_XDECREF(level);
    return -1;
}

/* Whether the cell c (n indices inside the grid) is free: 1, 0, or -1 with an exception set.
   The order of LevelTree.refusing_level: the dense bit, then level by level, stopping at the
   first level that refuses. */
static int tree_cell_free(TreeRows *t, const long long *c) {
    Py_ssize_t lin = 0;
    for (int k = 0; k < t->dense; k++) lin += (Py_ssize_t)c[k] * t->dstrides[k];
    if (!((t->bits[lin >> 3] >> (lin & 7)) & 1)) return 0;
    unsigned long long key = (unsigned long long)lin;
    for (int k = t->dense; k < t->n; k++) {
        RowTable *lv = &t->levels[k];
        const unsigned long long *row = rt_find(lv, key);
        int bit;
        if (row != NULL) {
            lv->hits++;
            bit = (int)((row[c[k] >> 6] >> (c[k] & 63)) & 1);
        } else if ((bit = fetch_bit(t, k, c)) < 0) {
            return -1;
        }
        if (!bit) return 0;
        key = key * (unsigned long long)t->shape[k] + (unsigned long long)c[k];
    }
    return 1;
}

/* The bytes `table` (one byte per cell, `cells` of them, C order) packed to one bit per cell, bit
 * (i & 7) of byte i >> 3, in a new bytes object (NULL with an exception set); *bits its buffer. */
static PyObject *pack_bits(PyObject *table, Py_ssize_t cells, unsigned char **bits) {
    PyObject *packed = PyBytes_FromStringAndSize(NULL, (cells + 7) / 8);
    if (packed == NULL) return NULL;
    unsigned char *dst = (unsigned char *)PyBytes_AS_STRING(packed);
    const unsigned char *src = (const unsigned char *)PyBytes_AS_STRING(table);
    memset(dst, 0, (size_t)((cells + 7) / 8));
    for (Py_ssize_t i = 0; i < cells; i++)
        if (src[i]) dst[i >> 3] |= (unsigned char)(1u << (i & 7));
    *bits = dst;
    return packed;
}

static int tr_init(TreeRows *t, PyObject *args, PyObject *kwargs) {
    PyObject *shape, *table, *fetch;
    int dense;
    if (kwargs != NULL && PyDict_Size(kwargs) != 0) {
        PyErr_SetString(PyExc_TypeError, "TreeRows takes positional arguments only");
        return -1;
    }
    if (!PyArg_ParseTuple(args, "OiOO", &shape, &dense, &table, &fetch)) return -1;
    if (t->table != NULL) { /* grids and walkers read its shape: it stays what it was made */
        PyErr_SetString(PyExc_TypeError, "TreeRows cannot be initialised twice");
        return -1;
    }
    Py_ssize_t n = PySequence_Length(shape);
    if (n < 1 || n > MAX_JOINTS) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "shape needs 1 to 8 entries");
        return -1;
    }
    if (dense < 1 || dense > n) {
        PyErr_Format(PyExc_ValueError, "dense must be from 1 to %zd, got %d", n, dense);
        return -1;
    }
    if (!PyBytes_Check(table)) {
        PyErr_SetString(PyExc_TypeError, "table must be bytes (one byte per dense cell)");
        return -1;
    }
    if (!PyCallable_Check(fetch)) {
        PyErr_SetString(PyExc_TypeError, "fetch must be callable");
        return -1;
    }
    Py_ssize_t sh[MAX_JOINTS];
    for (Py_ssize_t k = 0; k < n; k++) {
        PyObject *v = PySequence_GetItem(shape, k);
        if (v == NULL) return -1;
        sh[k] = PyLong_AsSsize_t(v);
        Py_DECREF(v);
        if (sh[k] == -1 && PyErr_Occurred()) return -1;
        if (sh[k] < 1) {
            PyErr_SetString(PyExc_ValueError, "every axis needs cells");
            return -1;
        }
    }
    unsigned long long keys = 1; /* prefix cells of the deepest level: keys are linear indices below it */
    for (Py_ssize_t k = 0; k + 1 < n; k++) {
        if (keys > (1ULL << 62) / (unsigned long long)sh[k]) {
            PyErr_SetString(PyExc_ValueError, "the grid has too many prefix cells for 64-bit keys");
            return -1;
        }
        keys *= (unsigned long long)sh[k];
    }
    Py_ssize_t cells = 1;
    for (int k = dense - 1; k >= 0; k--) {
        t->dstrides[k] = cells;
        cells *= sh[k];
    }
    if (PyBytes_GET_SIZE(table) != cells) {
        PyErr_Format(PyExc_ValueError, "table has %zd bytes, the dense levels %zd cells", PyBytes_GET_SIZE(table),
                     cells);
        return -1;
    }
    unsigned char *dst;
    PyObject *packed = pack_bits(table, cells, &dst);
    if (packed == NULL) return -1;
    t->n = (int)n;
    t->dense = dense;
    for (Py_ssize_t k = 0; k < n; k++) {
        t->shape[k] = sh[k];
        t->levels[k].words = 1 + (sh[k] + 63) / 64;
    }
    Py_XSETREF(t->table, packed);
    t->bits = dst;
    Py_INCREF(fetch);
    Py_XSETREF(t->fetch, fetch);
    return 0;
}

/* The level k (dense < k <= n) of a call: 0, or -1 with an exception set. */
static int tr_level(TreeRows *t, int k) {
    if (t->table == NULL) {
        PyErr_SetString(PyExc_ValueError, "the tree rows are not initialised");
        return -1;
    }
    if (k <= t->dense || k > t->n) {
        PyErr_Format(PyExc_ValueError, "level must be from %d to %d, got %d", t->dense + 1, t->n, k);
        return -1;
    }
    return 0;
}

/* The key of a row of level k: its prefix (k - 1 cell indices inside the grid) as a linear index. */
static int tr_key(TreeRows *t, int k, PyObject *prefix, unsigned long long *key) {
    PyObject *seq = PySequence_Fast(prefix, "prefix must be a sequence of cell indices");
    if (seq == NULL) return -1;
    if (PySequence_Fast_GET_SIZE(seq) != k - 1) {
        PyErr_Format(PyExc_ValueError, "a row of level %d lies under a prefix of %d cells, got %zd", k, k - 1,
                     PySequence_Fast_GET_SIZE(seq));
        Py_DECREF(seq);
        return -1;
    }
    unsigned long long v = 0;
    for (int j = 0; j < k - 1; j++) {
        long long i = PyLong_AsLongLong(PySequence_Fast_GET_ITEM(seq, j));
        if (i == -1 && PyErr_Occurred()) {
            Py_DECREF(seq);
            return -1;
        }
        if (i < 0 || i >= t->shape[j]) {
            PyErr_Format(PyExc_ValueError, "prefix cell %lld of joint %d lies outside its %zd cells", i, j + 1,
                         t->shape[j]);
            Py_DECREF(seq);
            return -1;
        }
        v = v * (unsigned long long)t->shape[j] + (unsigned long long)i;
    }
    Py_DECREF(seq);
    *key = v;
    return 0;
}

static PyObject *tr_insert(PyObject *self, PyObject *args) {
    TreeRows *t = (TreeRows *)self;
    int k;
    PyObject *prefix, *row;
    unsigned long long key;
    if (!PyArg_ParseTuple(args, "iOO", &k, &prefix, &row)) return NULL;
    if (tr_level(t, k) < 0 || tr_key(t, k, prefix, &key) < 0) return NULL;
    Py_buffer view;
    if (PyObject_GetBuffer(row, &view, PyBUF_C_CONTIGUOUS) < 0) return NULL;
    Py_ssize_t cells = t->shape[k - 1];
    if (view.itemsize != 1 || view.len != cells) {
        PyErr_Format(PyExc_ValueError, "a row of level %d holds %zd one-byte cells, got %zd bytes of %zd-byte items",
                     k, cells, view.len, view.itemsize);
        PyBuffer_Release(&view);
        return NULL;
    }
    RowTable *lv = &t->levels[k - 1];
    unsigned long long *bits = rt_slot(lv, key);
    if (bits == NULL) {
        PyBuffer_Release(&view);
        return NULL;
    }
    memset(bits, 0, (size_t)(lv->words - 1) * sizeof *bits);
    const unsigned char *src = (const unsigned char *)view.buf;
    for (Py_ssize_t i = 0; i < cells; i++)
        if (src[i]) bits[i >> 6] |= 1ULL << (i & 63);
    PyBuffer_Release(&view);
    Py_RETURN_NONE;
}

static PyObject *tr_get(PyObject *self, PyObject *args) {
    TreeRows *t = (TreeRows *)self;
    int k;
    PyObject *prefix;
    unsigned long long key;
    if (!PyArg_ParseTuple(args, "iO", &k, &prefix)) return NULL;
    if (tr_level(t, k) < 0 || tr_key(t, k, prefix, &key) < 0) return NULL;
    const unsigned long long *bits = rt_find(&t->levels[k - 1], key);
    if (bits == NULL) Py_RETURN_NONE;
    Py_ssize_t cells = t->shape[k - 1];
    PyObject *out = PyBytes_FromStringAndSize(NULL, cells);
    if (out == NULL) return NULL;
    unsigned char *dst = (unsigned char *)PyBytes_AS_STRING(out);
    for (Py_ssize_t i = 0; i < cells; i++) dst[i] = (unsigned char)((bits[i >> 6] >> (i & 63)) & 1);
    return out;
}

static PyObject *tr_count(PyObject *self, PyObject *args) {
    TreeRows *t = (TreeRows *)self;
    int k;
    if (!PyArg_ParseTuple(args, "i", &k)) return NULL;
    if (tr_level(t, k) < 0) return NULL;
    return PyLong_FromSsize_t(t->levels[k - 1].count);
}

static PyObject *tr_hits(PyObject *self, PyObject *Py_UNUSED(ignored)) {
    TreeRows *t = (TreeRows *)self;
    if (t->table == NULL) {
        PyErr_SetString(PyExc_ValueError, "the tree rows are not initialised");
        return NULL;
    }
    PyObject *out = PyTuple_New(t->n - t->dense);
    if (out == NULL) return NULL;
    for (int k = t->dense; k < t->n; k++) {
        PyObject *v = PyLong_FromLongLong(t->levels[k].hits);
        if (v == NULL) {
            Py_DECREF(out);
            return NULL;
        }
        PyTuple_SET_ITEM(out, k - t->dense, v);
    }
    return out;
}

static int tr_traverse(TreeRows *t, visitproc visit, void *arg) {
    Py_VISIT(t->fetch);
    return 0;
}

static int tr_clear(TreeRows *t) {
    Py_CLEAR(t->fetch);
    return 0;
}

static void tr_dealloc(TreeRows *t) {
    PyObject_GC_UnTrack(t);
    tr_clear(t);
    for (int k = 0; k < MAX_JOINTS; k++) rt_free(&t->levels[k]);
    Py_XDECREF(t->table);
    Py_TYPE(t)->tp_free((PyObject *)t);
}

static PyMethodDef tr_methods[] = {
    {"insert", tr_insert, METH_VARARGS,
     "insert(k, prefix, row): hold row (N_k one-byte cells, e.g. a bool array) as the row of level k under "
     "prefix (k - 1 cell indices), replacing the one held"},
    {"get", tr_get, METH_VARARGS, "get(k, prefix) -> the row held (N_k bytes, 0 or 1), or None"},
    {"count", tr_count, METH_VARARGS, "count(k) -> the number of rows of level k held"},
    {"hits", tr_hits, METH_NOARGS,
     "hits() -> per deeper level (dense + 1 ... n), the lookups answered by a held row"},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject TreeRowsType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "cspace_planner._gridcheck.TreeRows",
    .tp_doc = "TreeRows(shape, dense, table, fetch): a level tree's dense bits (table: one byte per dense "
              "cell, C order) and rows, for Grid and Walker; fetch(k, prefix) -> the row of a level k not held",
    .tp_basicsize = sizeof(TreeRows),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)tr_init,
    .tp_dealloc = (destructor)tr_dealloc,
    .tp_traverse = (traverseproc)tr_traverse,
    .tp_clear = (inquiry)tr_clear,
    .tp_free = PyObject_GC_Del,
    .tp_methods = tr_methods,
};


/* ---- Grid: the lookup ---------------------------------------------------------------------- */

typedef struct {
    PyObject_HEAD
    vectorcallfunc vectorcall; /* NULL until initialised */
    int n;
    double lower[MAX_JOINTS], upper[MAX_JOINTS], scale[MAX_JOINTS];
    Py_ssize_t shape[MAX_JOINTS], strides[MAX_JOINTS]; /* strides: 0 over a tree */
    int wrap[MAX_JOINTS];
    PyObject *table; /* bytes: the free cells packed one bit per cell, bit (lin & 7) of byte lin >> 3 */
    const unsigned char *bits;
    TreeRows *tree; /* or the tree's rows (then table is NULL) */
    int from_states; /* called with OMPL states instead of joint values */
    /* reading a state: ser(cap, state) writes its n values into the buffer buf (at vals), or,
       when ser is NULL, state[0] ... state[n-1] */
    PyObject *ser, *cap, *buf;
    Py_buffer view; /* held while the twin lives (buf cannot be resized or freed under it) */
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

/* Whether the cell (its indices c, its flat index lin) is free: 1, 0, or -1 with an exception set. */
static inline int cell_ok(Grid *g, const long long *c, Py_ssize_t lin) {
    if (g->tree != NULL) return tree_cell_free(g->tree, c);
    return CELL_FREE(g, lin);
}

/* The cell of configuration q, as engine.cmap.cell_of_values finds it (the same float
   operations): 1 with its indices in c and its flat index in *lin, or 0 outside the limits or
   not finite. */
static int cell_of(const Grid *g, const double *q, long long *c, Py_ssize_t *lin) {
    Py_ssize_t l = 0;
    for (int k = 0; k < g->n; k++) {
        double x = q[k], lo = g->lower[k];
        if (g->wrap[k]) x = lo + py_mod(x - lo, TWO_PI); /* NaN for an infinite value */
        if (!(x >= lo && x <= g->upper[k])) return 0;   /* NaN fails too */
        long long i = (long long)floor((x - lo) * g->scale[k]);
        if (i >= g->shape[k]) i = g->shape[k] - 1;
        c[k] = i;
        l += (Py_ssize_t)i * g->strides[k];
    }
    *lin = l;
    return 1;
}

static PyObject *grid_vectorcall(PyObject *self, PyObject *const *args, size_t nargsf, PyObject *kwnames) {
    Grid *g = (Grid *)self;
    double q[MAX_JOINTS];
    long long c[MAX_JOINTS];
    Py_ssize_t lin;
    if (read_args(g, args, PyVectorcall_NARGS(nargsf), kwnames, 1, q) < 0) return NULL;
    if (!cell_of(g, q, c, &lin)) Py_RETURN_FALSE;
    int ok = cell_ok(g, c, lin);
    if (ok < 0) return NULL;
    if (ok) Py_RETURN_TRUE;
    Py_RETURN_FALSE;
}

static int grid_init(Grid *g, PyObject *args, PyObject *kwargs) {
    PyObject *lower, *upper, *shape, *wrap, *table;
    if (kwargs != NULL && PyDict_Size(kwargs) != 0) {
        PyErr_SetString(PyExc_TypeError, "Grid takes positional arguments only");
        return -1;
    }
    if (!PyArg_ParseTuple(args, "OOOOO", &lower, &upper, &shape, &wrap, &table)) return -1;
    g->vectorcall = NULL; /* not callable unless this succeeds */
    g->from_states = 0;
    clear_reader(g);
    Py_ssize_t n = PySequence_Length(lower);
    if (n < 1 || n > MAX_JOINTS || PySequence_Length(upper) != n || PySequence_Length(shape) != n ||
        PySequence_Length(wrap) != n) {
        PyErr_Clear();
        PyErr_SetString(PyExc_ValueError, "lower, upper, shape and wrap need 1 to 8 entries each");
        return -1;
    }
    int tree = PyObject_TypeCheck(table, &TreeRowsType);
    if (!tree && !PyBytes_Check(table)) {
        PyErr_SetString(PyExc_TypeError, "table must be bytes (one byte per cell) or a TreeRows");
        return -1;
    }
    if (tree && ((TreeRows *)table)->table == NULL) {
        PyErr_SetString(PyExc_ValueError, "the tree rows are not initialised");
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
        if (tree) {
            if (((TreeRows *)table)->n != n || ((TreeRows *)table)->shape[k] != g->shape[k]) {
                PyErr_SetString(PyExc_ValueError, "the tree rows are of another grid shape");
                return -1;
            }
            g->strides[k] = 0; /* cells are read by their indices */
            continue;
        }
        if (total > PY_SSIZE_T_MAX / g->shape[k]) {
            PyErr_SetString(PyExc_ValueError, "the grid has too many cells");
            return -1;
        }
        g->strides[k] = total;
        total *= g->shape[k];
    }
    if (tree) {
        Py_CLEAR(g->table);
        g->bits = NULL;
        Py_INCREF(table);
        Py_XSETREF(g->tree, (TreeRows *)table);
        g->vectorcall = grid_vectorcall;
        return 0;
    }
    if (PyBytes_GET_SIZE(table) != total) {
        PyErr_Format(PyExc_ValueError, "table has %zd bytes, the grid %zd cells", PyBytes_GET_SIZE(table), total);
        return -1;
    }
    unsigned char *dst;
    PyObject *packed = pack_bits(table, total, &dst);
    if (packed == NULL) return -1;
    Py_XSETREF(g->table, packed);
    g->bits = dst;
    Py_CLEAR(g->tree);
    g->vectorcall = grid_vectorcall;
    return 0;
}

static int grid_traverse(Grid *g, visitproc visit, void *arg) {
    Py_VISIT(g->tree);
    Py_VISIT(g->ser);
    Py_VISIT(g->cap);
    Py_VISIT(g->buf);
    return 0;
}

static int grid_clear(Grid *g) {
    g->vectorcall = NULL;
    clear_reader(g);
    Py_CLEAR(g->tree);
    return 0;
}

static void grid_dealloc(Grid *g) {
    PyObject_GC_UnTrack(g);
    grid_clear(g);
    Py_CLEAR(g->table);
    Py_TYPE(g)->tp_free((PyObject *)g);
}

/* A twin of grid g (sharing its packed table or tree rows) of type `type`, called with OMPL
   states; reader is NULL/None (read state[k]) or (serialize, capsule, buffer): serialize(capsule,
   state) writes the n values as doubles into buffer. */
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
    Py_XINCREF(g->tree);
    t->tree = g->tree;
    t->from_states = 1;
    t->vectorcall = g->vectorcall;
    return t;
}

static PyObject *grid_on_states(PyObject *self, PyObject *args) {
    PyObject *reader = NULL;
    if (!PyArg_ParseTuple(args, "|O", &reader)) return NULL;
    if (((Grid *)self)->vectorcall == NULL) {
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
    .tp_doc = "Grid(lower, upper, shape, wrap, table): grid(q0, ..., qn-1) -> bool, CSpaceMap.is_free compiled; "
              "table: bytes (one byte per cell, C order) or a TreeRows (LevelTree.is_free)",
    .tp_basicsize = sizeof(Grid),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_VECTORCALL | Py_TPFLAGS_HAVE_GC,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)grid_init,
    .tp_dealloc = (destructor)grid_dealloc,
    .tp_traverse = (traverseproc)grid_traverse,
    .tp_clear = (inquiry)grid_clear,
    .tp_free = PyObject_GC_Del,
    .tp_call = PyVectorcall_Call,
    .tp_vectorcall_offset = offsetof(Grid, vectorcall),
    .tp_members = grid_members,
    .tp_methods = grid_methods,
};


/* ---- Walker: the motion's cell walk -------------------------------------------------------- */

/* Walker(lower, upper, shape, wrap, table, short_way, tie_tol, max_crossings): the exact cell
 * traversal of a straight motion (Amanatides-Woo), the fast path of CSpaceMotionValidator;
 * table as Grid's (bytes, or a TreeRows: each cell answered by the tree, in traversal order).
 * walker(a0, ..., a{n-1}, b0, ..., b{n-1}) -> True (every cell passed is free), False, or None
 * when the motion needs the exact slow path in Python (a tie between crossings within
 * tie_tol, a joint at rest exactly on a cell boundary, more than max_crossings crossings).
 * It mirrors the Python walk ompl_adapter._walk_n (its set-up pass over the joints, then the
 * stepping of ompl_adapter._step_one / _step_many) step by step, with the same arithmetic,
 * reading the cells in the same order up to the first blocked one;
 * ompl_adapter._make_check_motion hands the None cases to the numpy traversal. */
typedef struct {
    Grid grid;
    int short_way;
    double tie_tol;
    long long max_crossings;
    PyObject *fallback; /* with states: fallback(s1, s2) decides the motions the walk leaves (None) */
} Walker;

/* The walk of the motion q[0..n-1] -> q[n..2n-1]: True, False, None (slow path), or NULL with
   an exception set (a tree's row could not be had). */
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
    int ok = cell_ok(g, wc, lin);
    if (ok <= 0) {
        if (ok < 0) return NULL;
        Py_RETURN_FALSE;
    }
    for (;;) {
        int k = 0;  /* the first joint whose next crossing is not after any later one's */
        for (int j = 1; j < n; j++)
            if (nx[j] < nx[k]) k = j;
        double u = nx[k];
        if (isinf(u)) Py_RETURN_TRUE;
        for (int j = 0; j < n; j++)
            if (j != k && nx[j] - u <= w->tie_tol) Py_RETURN_NONE;
        c[k] += st[k];
        long long wn = g->wrap[k] ? py_imod(c[k], g->shape[k]) : c[k];
        lin += (Py_ssize_t)(wn - wc[k]) * g->strides[k];
        wc[k] = wn;
        ok = cell_ok(g, wc, lin);
        if (ok <= 0) {
            if (ok < 0) return NULL;
            Py_RETURN_FALSE;
        }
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
        PyObject *fallback = w->fallback;
        Py_INCREF(fallback);
        res = PyObject_Vectorcall(fallback, args, (size_t)nargs, NULL);
        Py_DECREF(fallback);
    }
    return res;
}

static int walker_init(Walker *w, PyObject *args, PyObject *kwargs) {
    PyObject *lower, *upper, *shape, *wrap, *table;
    int short_way;
    double tie_tol;
    long long max_crossings;
    if (kwargs != NULL && PyDict_Size(kwargs) != 0) {
        PyErr_SetString(PyExc_TypeError, "Walker takes positional arguments only");
        return -1;
    }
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
    if (w->grid.vectorcall == NULL) {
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

static int walker_traverse(Walker *w, visitproc visit, void *arg) {
    Py_VISIT(w->fallback);
    return grid_traverse(&w->grid, visit, arg);
}

static int walker_clear(Walker *w) {
    Py_CLEAR(w->fallback);
    return grid_clear(&w->grid);
}

static void walker_dealloc(Walker *w) {
    PyObject_GC_UnTrack(w);
    walker_clear(w);
    Py_CLEAR(w->grid.table);
    Py_TYPE(w)->tp_free((PyObject *)w);
}

static PyTypeObject WalkerType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "cspace_planner._gridcheck.Walker",
    .tp_doc = "Walker(lower, upper, shape, wrap, table, short_way, tie_tol, max_crossings): "
              "walker(*start, *end) -> True/False, or None for the slow path",
    .tp_basicsize = sizeof(Walker),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_VECTORCALL | Py_TPFLAGS_HAVE_GC,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)walker_init,
    .tp_dealloc = (destructor)walker_dealloc,
    .tp_traverse = (traverseproc)walker_traverse,
    .tp_clear = (inquiry)walker_clear,
    .tp_free = PyObject_GC_Del,
    .tp_call = PyVectorcall_Call,
    .tp_vectorcall_offset = offsetof(Grid, vectorcall),
    .tp_members = grid_members,
    .tp_methods = walker_methods,
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_gridcheck", NULL, -1, NULL};

static int add_type(PyObject *m, const char *name, PyTypeObject *type) {
    Py_INCREF(type);
    if (PyModule_AddObject(m, name, (PyObject *)type) < 0) {
        Py_DECREF(type);
        return -1;
    }
    return 0;
}

PyMODINIT_FUNC PyInit__gridcheck(void) {
    if (PyType_Ready(&TreeRowsType) < 0 || PyType_Ready(&GridType) < 0 || PyType_Ready(&WalkerType) < 0)
        return NULL;
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) return NULL;
    if (add_type(m, "TreeRows", &TreeRowsType) < 0 || add_type(m, "Grid", &GridType) < 0 ||
        add_type(m, "Walker", &WalkerType) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
