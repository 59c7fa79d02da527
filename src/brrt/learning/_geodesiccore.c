/* The voxel geodesics of brrt.learning.geodesic, compiled.
 *
 * geodesics(free, X, Y, Z, voxel, source, out) fills `out` (X * Y * Z float64, C order) with the length of the
 * shortest 26-connected path from voxel `source` (a flat index) to every voxel through the voxels where `free`
 * (X * Y * Z uint8) is non-zero; an edge between two neighbours is `voxel` times the length of their offset (1,
 * sqrt 2 or sqrt 3), the same weights as geodesic.voxel_graph's. Voxels no such path reaches are +inf; a blocked
 * source reaches nothing but itself (distance 0), as scipy's dijkstra on voxel_graph's graph gives. It is
 * Dijkstra's algorithm on the implicit grid, with one FIFO queue per edge length (stale entries skipped), so no
 * graph is built: scipy's dijkstra on voxel_graph's CSR matrix gives the same distances (to rounding: two shortest
 * paths of one length may add their edges in another order), at many times the cost (the graph alone is about
 * 15 ms for a 32^3 grid on one core, each search about 12 ms; here a search is about 2 ms).
 *
 * edt(occ, X, Y, Z, out) is the exact Euclidean distance transform, in voxels, to the nearest voxel where `occ` is
 * non-zero: scipy.ndimage.distance_transform_edt(occ == 0) to the last bit, several times faster.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdint.h>
#include <stdlib.h>

typedef struct {
    double d;
    int64_t v;
} Item;

typedef struct {
    Item *a;
    size_t head, n, cap;
} Queue; /* a FIFO of (distance, padded voxel); a[head .. n) are waiting */

static int push(Queue *q, double d, int64_t v) {
    if (q->n == q->cap) {
        size_t cap = q->cap ? 2 * q->cap : 4096;
        Item *a = realloc(q->a, cap * sizeof(Item));
        if (!a) return -1;
        q->a = a;
        q->cap = cap;
    }
    q->a[q->n].d = d;
    q->a[q->n].v = v;
    ++q->n;
    return 0;
}

/* Dijkstra on the grid padded by one blocked voxel on every side, so that a neighbour is a fixed flat offset and
 * needs no bounds check; `dist` (X * Y * Z) is written from the padded distances at the end.
 *
 * The priority queue is three FIFO queues, one per edge length (face, edge and corner neighbours): the voxels are
 * settled in order of distance, so the distances pushed onto one queue (a settled distance plus that queue's edge
 * length) never decrease, each queue is sorted as it is, and the smallest waiting entry is one of the three heads.
 * That is Dijkstra's algorithm exactly (the same settled distances as a heap gives), at O(1) a step. Entries made
 * stale by a shorter path found later are skipped when they come up. */
static int run(const uint8_t *free_, int64_t X, int64_t Y, int64_t Z, double voxel, int64_t source, double *dist) {
    const int64_t PY = Y + 2, PZ = Z + 2, P = (X + 2) * PY * PZ;
    uint8_t *pf = calloc((size_t)P, 1);
    double *pd = malloc(sizeof(double) * (size_t)P);
    Queue q[3] = {{NULL, 0, 0, 0}, {NULL, 0, 0, 0}, {NULL, 0, 0, 0}};
    if (!pf || !pd) {
        free(pf);
        free(pd);
        return -1;
    }
    for (int64_t x = 0; x < X; ++x)
        for (int64_t y = 0; y < Y; ++y)
            for (int64_t z = 0; z < Z; ++z) pf[((x + 1) * PY + y + 1) * PZ + z + 1] = free_[(x * Y + y) * Z + z] != 0;
    for (int64_t i = 0; i < P; ++i) pd[i] = INFINITY;
    int64_t off[3][12];
    int n_off[3] = {0, 0, 0};
    double w[3];
    for (int a = -1; a <= 1; ++a)
        for (int b = -1; b <= 1; ++b)
            for (int c = -1; c <= 1; ++c) {
                const int m = a * a + b * b + c * c;
                if (!m) continue;
                off[m - 1][n_off[m - 1]++] = ((int64_t)a * PY + b) * PZ + c;
                w[m - 1] = voxel * sqrt((double)m);
            }
    const int64_t sx = source / (Y * Z), sy = (source / Z) % Y, sz = source % Z;
    const int64_t s = ((sx + 1) * PY + sy + 1) * PZ + sz + 1;
    pd[s] = 0.0;
    int rc = 0;
    if (pf[s]) {
        Item it = {0.0, s};
        for (;;) {
            if (it.d <= pd[it.v]) { /* else stale: the voxel was reached by a shorter path since */
                for (int m = 0; m < 3 && rc == 0; ++m) {
                    const double nd = it.d + w[m];
                    for (int j = 0; j < n_off[m]; ++j) {
                        const int64_t v = it.v + off[m][j];
                        if (pf[v] && nd < pd[v]) {
                            pd[v] = nd;
                            if (push(&q[m], nd, v) < 0) {
                                rc = -1;
                                break;
                            }
                        }
                    }
                }
                if (rc) break;
            }
            int best = -1; /* the smallest head; on a tie the shorter edge's queue */
            for (int m = 0; m < 3; ++m)
                if (q[m].head < q[m].n && (best < 0 || q[m].a[q[m].head].d < q[best].a[q[best].head].d)) best = m;
            if (best < 0) break;
            it = q[best].a[q[best].head++];
        }
    }
    for (int64_t x = 0; x < X; ++x)
        for (int64_t y = 0; y < Y; ++y)
            for (int64_t z = 0; z < Z; ++z) dist[(x * Y + y) * Z + z] = pd[((x + 1) * PY + y + 1) * PZ + z + 1];
    for (int m = 0; m < 3; ++m) free(q[m].a);
    free(pf);
    free(pd);
    return rc;
}

/* One line of the squared distance transform (Felzenszwalb & Huttenlocher 2012): d[i] = min_j (i - j)^2 + f[j]
 * over the n values f (stride `step` in both f and d), by the lower envelope of the parabolas; BIG stands for no
 * site. v and z are scratch of n and n + 1. All values are integers far below 2^53, so the result is exact. */
#define BIG 1e20
static void edt_line(double *f, int64_t n, int64_t step, double *g, int64_t *v, double *z) {
    int64_t k = 0, any = 0;
    for (int64_t i = 0; i < n; ++i) {
        g[i] = f[i * step];
        any |= g[i] < BIG;
    }
    if (!any) return; /* no site on the line: it stays BIG */
    v[0] = 0;
    z[0] = -INFINITY;
    z[1] = INFINITY;
    for (int64_t i = 1; i < n; ++i) {
        double s;
        for (;;) { /* z[0] is -inf, so this stops at k = 0 at the latest */
            const int64_t j = v[k];
            s = ((g[i] + (double)(i * i)) - (g[j] + (double)(j * j))) / (double)(2 * i - 2 * j);
            if (s > z[k]) break;
            --k;
        }
        ++k;
        v[k] = i;
        z[k] = s;
        z[k + 1] = INFINITY;
    }
    k = 0;
    for (int64_t i = 0; i < n; ++i) {
        while (z[k + 1] < (double)i) ++k;
        const double d = (double)(i - v[k]);
        f[i * step] = d * d + g[v[k]];
    }
}

/* The Euclidean distance, in voxels, from every voxel to the nearest voxel where `occ` is non-zero (0 there);
 * `occ` must have at least one such voxel (the caller checks). */
static int edt(const uint8_t *occ, int64_t X, int64_t Y, int64_t Z, double *out) {
    const int64_t N = X * Y * Z, L = X > Y ? (X > Z ? X : Z) : (Y > Z ? Y : Z);
    double *g = malloc(sizeof(double) * (size_t)L), *z = malloc(sizeof(double) * (size_t)(L + 1));
    int64_t *v = malloc(sizeof(int64_t) * (size_t)L);
    if (!g || !z || !v) {
        free(g);
        free(z);
        free(v);
        return -1;
    }
    for (int64_t i = 0; i < N; ++i) out[i] = occ[i] ? 0.0 : BIG;
    for (int64_t x = 0; x < X; ++x)
        for (int64_t y = 0; y < Y; ++y) edt_line(out + (x * Y + y) * Z, Z, 1, g, v, z);
    for (int64_t x = 0; x < X; ++x)
        for (int64_t z0 = 0; z0 < Z; ++z0) edt_line(out + x * Y * Z + z0, Y, Z, g, v, z);
    for (int64_t y = 0; y < Y; ++y)
        for (int64_t z0 = 0; z0 < Z; ++z0) edt_line(out + y * Z + z0, X, Y * Z, g, v, z);
    for (int64_t i = 0; i < N; ++i) out[i] = sqrt(out[i]);
    free(g);
    free(z);
    free(v);
    return 0;
}

/* Take `in` (n uint8 values, C-contiguous) into `f` and `out` (n writable float64 values) into `o`; on a wrong
 * buffer, sets a ValueError naming `fn` and returns -1 with neither held. */
static int take_buffers(const char *fn, PyObject *in, const char *in_name, PyObject *out, Py_ssize_t n, Py_buffer *f,
                        Py_buffer *o) {
    if (PyObject_GetBuffer(in, f, PyBUF_C_CONTIGUOUS) < 0) return -1;
    if (f->len != n) {
        PyErr_Format(PyExc_ValueError, "%s: %s has %zd bytes, expected %zd uint8 values", fn, in_name, f->len, n);
        PyBuffer_Release(f);
        return -1;
    }
    if (PyObject_GetBuffer(out, o, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) < 0) {
        PyBuffer_Release(f);
        return -1;
    }
    if (o->len != n * (Py_ssize_t)sizeof(double)) {
        PyErr_Format(PyExc_ValueError, "%s: out has %zd bytes, expected %zd float64 values", fn, o->len, n);
        PyBuffer_Release(o);
        PyBuffer_Release(f);
        return -1;
    }
    return 0;
}

static PyObject *geodesics(PyObject *self, PyObject *args) {
    PyObject *ofree, *oout;
    long long X, Y, Z, source;
    double voxel;
    if (!PyArg_ParseTuple(args, "OLLLdLO", &ofree, &X, &Y, &Z, &voxel, &source, &oout)) return NULL;
    if (X < 1 || Y < 1 || Z < 1 || !(voxel > 0)) {
        PyErr_SetString(PyExc_ValueError, "geodesics: X, Y, Z and voxel must be positive");
        return NULL;
    }
    const Py_ssize_t N = (Py_ssize_t)(X * Y * Z);
    if (source < 0 || source >= N) {
        PyErr_Format(PyExc_ValueError, "geodesics: source %lld outside the grid's %zd voxels", source, N);
        return NULL;
    }
    Py_buffer f = {0}, out = {0};
    if (take_buffers("geodesics", ofree, "free", oout, N, &f, &out) < 0) return NULL;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = run(f.buf, X, Y, Z, voxel, source, out.buf);
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&out);
    PyBuffer_Release(&f);
    if (rc < 0) return PyErr_NoMemory();
    Py_RETURN_NONE;
}

static PyObject *edt_py(PyObject *self, PyObject *args) {
    PyObject *oocc, *oout;
    long long X, Y, Z;
    if (!PyArg_ParseTuple(args, "OLLLO", &oocc, &X, &Y, &Z, &oout)) return NULL;
    if (X < 1 || Y < 1 || Z < 1) {
        PyErr_SetString(PyExc_ValueError, "edt: X, Y and Z must be positive");
        return NULL;
    }
    const Py_ssize_t N = (Py_ssize_t)(X * Y * Z);
    Py_buffer f = {0}, out = {0};
    if (take_buffers("edt", oocc, "occ", oout, N, &f, &out) < 0) return NULL;
    int any = 0;
    for (Py_ssize_t i = 0; i < N && !any; ++i) any = ((const uint8_t *)f.buf)[i] != 0;
    if (!any) {
        PyErr_SetString(PyExc_ValueError, "edt: occ has no non-zero voxel, so no distance is defined");
        PyBuffer_Release(&out);
        PyBuffer_Release(&f);
        return NULL;
    }
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = edt(f.buf, X, Y, Z, out.buf);
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&out);
    PyBuffer_Release(&f);
    if (rc < 0) return PyErr_NoMemory();
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"geodesics", geodesics, METH_VARARGS,
     "geodesics(free, X, Y, Z, voxel, source, out): shortest 26-connected path lengths from flat voxel `source` "
     "through the voxels where free (uint8, X*Y*Z, C order) is non-zero, written into out (float64, X*Y*Z); "
     "unreached voxels are inf."},
    {"edt", edt_py, METH_VARARGS,
     "edt(occ, X, Y, Z, out): the Euclidean distance in voxels from every voxel to the nearest one where occ (uint8, "
     "X*Y*Z, C order, at least one non-zero) is non-zero, written into out (float64, X*Y*Z); scipy.ndimage's "
     "distance_transform_edt(occ == 0), exactly."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_geodesiccore", "brrt's compiled voxel geodesics.", -1,
                                    methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__geodesiccore(void) { return PyModule_Create(&module); }
