/* cspace_planner._rowbins: the binning step of a level's row evaluation, compiled.
 *
 * bin_pairs(pts, cls, pid, count, start, order, cos_r, sin_r, dz_r, geom, ints, table, out_bin, out_slot)
 * does in one pass what rows.py does with a dozen numpy passes per (obstacle point, row) pair:
 * it turns the point (in F_{k-2}) about, or slides it along, axis k-1 by the row's joint value,
 * takes it into the row's F_{k-1}, finds its bin of link k (cylindrical about axis k for a revolute
 * joint, Cartesian for a prismatic one), looks up the (class, motion level, bin) group and writes
 * the pair's joint-coordinate bin and (row, group) slot. Pairs outside the bins, or in bins the link
 * never reaches, are dropped. Arithmetic is in double precision; the
 * angle bin is exactly floor(atan2 / pitch) (a fast approximation decides away from bin boundaries).
 *
 * pts (m, 3) float64 points of F_{k-2}; cls (m,) int64 class id of each point;
 * pid, count, start (u,) int64: point pid[i] meets count[i] rows, the rows order[start[i] ...];
 * order (r,) int64 row index (within the parent) of each rank; cos_r, sin_r, dz_r (r,) float64:
 * per row, x' = c x + s y, y' = c y - s x, z' = z - dz, then F_{k-1} = R (x', y', z') + t;
 * geom (17,) float64: R row-major (9), t (3), size, lo_a, lo_b, lo_z, pitch;
 * ints (8,) int64: prismatic level, n_a, n_b, n_zb, n_fft, class stride, n_groups, row base;
 * table int64 (class * stride + ia * n_b + ib) -> group or -1;
 * out_bin, out_slot int64, at least sum(count) long: the kept pairs' bin and slot
 * ((row base + row) * n_groups + group). Returns the number of kept pairs.
 * The buffers are read without the GIL; numpy arrays of the stated dtypes, C-contiguous.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#define TWO_PI 6.283185307179586476925286766559

/* kind: 'd' float64, 'i' int64, 'c' complex64 (2-d) */
static int get(PyObject *obj, Py_buffer *view, char kind, int writable, const char *name) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) return -1;
    const char *f = view->format ? view->format : "B";
    if (*f == '<' || *f == '=' || *f == '@') f++;
    int ok;
    if (kind == 'd') ok = strcmp(f, "d") == 0;
    else if (kind == 'c') ok = strcmp(f, "Zf") == 0 && view->itemsize == 8 && view->ndim == 2;
    else ok = view->itemsize == 8 && (strcmp(f, "l") == 0 || strcmp(f, "q") == 0);
    if (!ok) {
        PyErr_Format(PyExc_TypeError, "%s: expected a C-contiguous %s array", name,
                     kind == 'd' ? "float64" : kind == 'c' ? "2-d complex64" : "int64");
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

/* atan(a) for a in [0, 1]: Abramowitz & Stegun 4.4.49, |error| <= 1e-5. Good enough to pick the bin
 * away from its boundaries; near them atan2 decides (tests/engine/test_rowbins.py puts points at 1e-7 to
 * 1e-3 rad from every boundary). */
static inline double atan_unit(double a) {
    const double a2 = a * a;
    return a * (0.9998660 + a2 * (-0.3302995 + a2 * (0.1801410 + a2 * (-0.0851330 + a2 * 0.0208351))));
}

#define ATAN_ERR 2e-5 /* bound of |fast_phi - atan2|: the approximation's 1e-5, doubled */

/* The angle of (x, y) in [0, 2 pi) to within ATAN_ERR, by octant reduction. */
static inline double fast_phi(double x, double y) {
    const double ax = fabs(x), ay = fabs(y);
    const int steep = ay > ax;
    const double hi = steep ? ay : ax, lo = steep ? ax : ay;
    double phi = atan_unit(lo / (hi > 0.0 ? hi : 1.0));  /* in [0, pi/4]; 0 at the origin */
    phi = steep ? 1.5707963267948966 - phi : phi;
    phi = x < 0.0 ? 3.1415926535897932 - phi : phi;
    return y < 0.0 ? TWO_PI - phi : phi;
}

/* floor(phi / pitch) of the angle of (x, y) in [0, 2 pi), exactly as from atan2: the fast angle
 * decides unless it lies within the guard of a bin boundary (or of 0 / 2 pi), then atan2 does. */
static inline int64_t phi_bin(double x, double y, double inv_pitch, double guard) {
    const double f = fast_phi(x, y) * inv_pitch;
    const double fl = floor(f);
    if (f - fl > guard && fl + 1.0 - f > guard) return (int64_t)fl;
    double phi = atan2(y, x);
    if (phi < 0.0) phi += TWO_PI;
    return (int64_t)(phi * inv_pitch);
}

#define N_BUF 13

static PyObject *bin_pairs(PyObject *self, PyObject *args) {
    PyObject *obj[N_BUF];
    static const char kinds[] = "diiiiiddddiii";
    static const char *names[N_BUF] = {"pts", "cls", "pid", "count", "start", "order", "cos_r", "sin_r",
                                       "dz_r", "geom", "ints", "table", "out_bin"};
    PyObject *out_slot_obj;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOOOOO", &obj[0], &obj[1], &obj[2], &obj[3], &obj[4], &obj[5], &obj[6],
                          &obj[7], &obj[8], &obj[9], &obj[10], &obj[11], &obj[12], &out_slot_obj))
        return NULL;
    Py_buffer b[N_BUF + 1];
    int got = 0;
    for (; got < N_BUF; got++) {
        if (get(obj[got], &b[got], kinds[got], got == 12, names[got]) < 0) goto fail;
    }
    if (get(out_slot_obj, &b[N_BUF], 'i', 1, "out_slot") < 0) goto fail;
    got++;

    const double *pts = b[0].buf, *cr = b[6].buf, *sr = b[7].buf, *dz = b[8].buf, *geom = b[9].buf;
    const int64_t *cls = b[1].buf, *pid = b[2].buf, *count = b[3].buf, *start = b[4].buf, *order = b[5].buf;
    const int64_t *ints = b[10].buf, *table = b[11].buf;
    int64_t *out_bin = b[12].buf, *out_slot = b[13].buf;
    Py_ssize_t m = b[0].len / (3 * 8), u = b[2].len / 8, r = b[5].len / 8, nt = b[11].len / 8;
    Py_ssize_t cap = b[12].len / 8;
    if (b[0].len % 24 || b[1].len / 8 != m || b[3].len / 8 != u || b[4].len / 8 != u || b[6].len / 8 != r ||
        b[7].len / 8 != r || b[8].len / 8 != r || b[9].len / 8 != 17 || b[10].len / 8 != 8 ||
        b[13].len / 8 != cap) {
        PyErr_SetString(PyExc_ValueError, "bin_pairs: array lengths do not match");
        goto fail;
    }
    int64_t total = 0;
    for (Py_ssize_t i = 0; i < u; i++) {
        if (pid[i] < 0 || pid[i] >= m || count[i] < 0 || start[i] < 0 || start[i] + count[i] > r) {
            PyErr_SetString(PyExc_IndexError, "bin_pairs: a point or row index is out of range");
            goto fail;
        }
        total += count[i];
    }
    if (total > cap) {
        PyErr_SetString(PyExc_ValueError, "bin_pairs: the output arrays are too short");
        goto fail;
    }
    for (Py_ssize_t i = 0; i < r; i++) {
        if (order[i] < 0 || order[i] >= r) {
            PyErr_SetString(PyExc_IndexError, "bin_pairs: a row index is out of range");
            goto fail;
        }
    }
    const int prismatic = (int)ints[0];
    const int64_t n_a = ints[1], n_b = ints[2], n_zb = ints[3], n_fft = ints[4], stride = ints[5];
    const int64_t n_groups = ints[6], row_base = ints[7];
    const double size = geom[12], lo_a = geom[13], lo_b = geom[14], lo_z = geom[15], pitch = geom[16];
    const double inv = 1.0 / size, inv_pitch = 1.0 / pitch, rho_max2 = (n_a * size) * (n_a * size);
    const double guard = 4.0 * ATAN_ERR * inv_pitch;  /* in bins */
    int64_t max_cls = 0;
    for (Py_ssize_t i = 0; i < m; i++) {
        if (cls[i] < 0) {
            PyErr_SetString(PyExc_IndexError, "bin_pairs: a negative class id");
            goto fail;
        }
        if (cls[i] > max_cls) max_cls = cls[i];
    }
    if (max_cls * stride + stride > nt) {
        PyErr_SetString(PyExc_IndexError, "bin_pairs: a class id is beyond the group table");
        goto fail;
    }
    Py_ssize_t kept = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < u; i++) {
        const double *p = pts + 3 * pid[i];
        const double px = p[0], py = p[1], pz = p[2];
        const int64_t tbase = cls[pid[i]] * stride;
        for (int64_t j = start[i], e = start[i] + count[i]; j < e; j++) {
            const int64_t row = order[j];
            const double c = cr[row], s = sr[row];
            const double x1 = c * px + s * py, y1 = c * py - s * px, z1 = pz - dz[row];
            const double x = geom[0] * x1 + geom[1] * y1 + geom[2] * z1 + geom[9];
            const double y = geom[3] * x1 + geom[4] * y1 + geom[5] * z1 + geom[10];
            const double z = geom[6] * x1 + geom[7] * y1 + geom[8] * z1 + geom[11];
            int64_t ia, ib, bin;
            if (prismatic) {
                const double fa = floor((x - lo_a) * inv), fb = floor((y - lo_b) * inv), fm = floor((z - lo_z) / pitch);
                if (!(fa >= 0.0 && fa < (double)n_a && fb >= 0.0 && fb < (double)n_b && fm >= 0.0 && fm < (double)n_zb))
                    continue;
                ia = (int64_t)fa;
                ib = (int64_t)fb;
                bin = (int64_t)fm;
            } else {
                const double fb = floor((z - lo_b) * inv), rho2 = x * x + y * y;
                if (!(rho2 < rho_max2 && fb >= 0.0 && fb < (double)n_b)) continue;
                ia = (int64_t)(sqrt(rho2) * inv);
                if (ia > n_a - 1) ia = n_a - 1;
                ib = (int64_t)fb;
                bin = phi_bin(x, y, inv_pitch, guard);
                if (bin > n_fft - 1) bin = n_fft - 1;
            }
            const int64_t g = table[tbase + ia * n_b + ib];
            if (g < 0) continue;
            out_bin[kept] = bin;
            out_slot[kept] = (row_base + row) * n_groups + g;
            kept++;
        }
    }
    Py_END_ALLOW_THREADS
    for (int i = 0; i < got; i++) PyBuffer_Release(&b[i]);
    return PyLong_FromSsize_t(kept);
fail:
    for (int i = 0; i < got; i++) PyBuffer_Release(&b[i]);
    return NULL;
}

/* accumulate_spectra(spec, spectra, groups, starts, out): out[r] = sum over the slots i of row r
 * (starts[r] <= i < starts[r + 1], the last row to the end) of spec[i] * spectra[groups[i]], complex64;
 * the product-and-sum of the FFT correlation without numpy's gathered temporary. */
static PyObject *accumulate_spectra(PyObject *self, PyObject *args) {
    PyObject *o_spec, *o_spectra, *o_groups, *o_starts, *o_out;
    if (!PyArg_ParseTuple(args, "OOOOO", &o_spec, &o_spectra, &o_groups, &o_starts, &o_out)) return NULL;
    Py_buffer b[5];
    int got = 0;
    if (get(o_spec, &b[0], 'c', 0, "spec") < 0) goto fail;
    got++;
    if (get(o_spectra, &b[1], 'c', 0, "spectra") < 0) goto fail;
    got++;
    if (get(o_groups, &b[2], 'i', 0, "groups") < 0) goto fail;
    got++;
    if (get(o_starts, &b[3], 'i', 0, "starts") < 0) goto fail;
    got++;
    if (get(o_out, &b[4], 'c', 1, "out") < 0) goto fail;
    got++;
    const Py_ssize_t S = b[0].shape[0], F = b[0].shape[1], G = b[1].shape[0], R = b[3].len / 8;
    const int64_t *groups = b[2].buf, *starts = b[3].buf;
    if (b[1].shape[1] != F || b[2].len / 8 != S || b[4].shape[0] != R || b[4].shape[1] != F) {
        PyErr_SetString(PyExc_ValueError, "accumulate_spectra: array shapes do not match");
        goto fail;
    }
    for (Py_ssize_t i = 0; i < S; i++)
        if (groups[i] < 0 || groups[i] >= G) {
            PyErr_SetString(PyExc_IndexError, "accumulate_spectra: a group index is out of range");
            goto fail;
        }
    for (Py_ssize_t r = 0; r < R; r++)
        if (starts[r] < 0 || starts[r] > S || (r > 0 && starts[r] < starts[r - 1]) || (r == 0 && starts[0] != 0)) {
            PyErr_SetString(PyExc_ValueError, "accumulate_spectra: starts must rise from 0 within the slots");
            goto fail;
        }
    const float *spec = b[0].buf, *spectra = b[1].buf;
    float *out = b[4].buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t r = 0; r < R; r++) {
        float *o = out + 2 * F * r;
        for (Py_ssize_t f = 0; f < 2 * F; f++) o[f] = 0.0f;
        const Py_ssize_t end = r + 1 < R ? starts[r + 1] : S;
        for (Py_ssize_t i = starts[r]; i < end; i++) {
            const float *a = spec + 2 * F * i, *l = spectra + 2 * F * groups[i];
            for (Py_ssize_t f = 0; f < F; f++) {
                const float ar = a[2 * f], ai = a[2 * f + 1], lr = l[2 * f], li = l[2 * f + 1];
                o[2 * f] += ar * lr - ai * li;
                o[2 * f + 1] += ar * li + ai * lr;
            }
        }
    }
    Py_END_ALLOW_THREADS
    for (int i = 0; i < got; i++) PyBuffer_Release(&b[i]);
    Py_RETURN_NONE;
fail:
    for (int i = 0; i < got; i++) PyBuffer_Release(&b[i]);
    return NULL;
}

static PyMethodDef methods[] = {
    {"accumulate_spectra", accumulate_spectra, METH_VARARGS,
     "accumulate_spectra(spec, spectra, groups, starts, out): out[r] = sum of spec[i] * spectra[groups[i]] "
     "over row r's slots (complex64)"},
    {"bin_pairs", bin_pairs, METH_VARARGS,
     "bin_pairs(pts, cls, pid, count, start, order, cos_r, sin_r, dz_r, geom, ints, table, out_bin, out_slot)"
     " -> kept: bin every (point, row) pair of one parent's block (see the module source)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_rowbins", NULL, -1, methods};

PyMODINIT_FUNC PyInit__rowbins(void) { return PyModule_Create(&module); }
