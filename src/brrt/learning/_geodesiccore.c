/* The voxel geodesics of brrt.learning.geodesic, compiled.
 *
 * One function, geodesics(free, X, Y, Z, voxel, source, out), fills `out` (X * Y * Z float64, C order) with the
 * length of the shortest 26-connected path from voxel `source` (a flat index) to every voxel through the voxels
 * where `free` (X * Y * Z uint8) is non-zero; an edge between two neighbours is `voxel` times the length of their
 * offset (1, sqrt 2 or sqrt 3), the same weights as geodesic.voxel_graph's. Voxels no such path reaches are +inf;
 * a blocked source reaches nothing but itself (distance 0), as scipy's dijkstra on voxel_graph's graph gives.
 *
 * Dijkstra's algorithm on the implicit grid, with a binary heap (stale entries skipped), so no graph is built:
 * scipy's dijkstra on voxel_graph's CSR matrix gives the same distances (to rounding: two shortest paths of one
 * length may add their edges in another order), at several times the cost (the graph alone is about 15 ms for a
 * 32^3 grid on one core, each search about 12 ms).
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
    size_t n, cap;
} Heap; /* a binary min-heap of (distance, padded voxel); stale entries are skipped when popped */

static int push(Heap *h, double d, int64_t v) {
    if (h->n == h->cap) {
        size_t cap = h->cap ? 2 * h->cap : 1024;
        Item *a = realloc(h->a, cap * sizeof(Item));
        if (!a) return -1;
        h->a = a;
        h->cap = cap;
    }
    size_t i = h->n++;
    while (i > 0) {
        size_t p = (i - 1) / 2;
        if (h->a[p].d <= d) break;
        h->a[i] = h->a[p];
        i = p;
    }
    h->a[i].d = d;
    h->a[i].v = v;
    return 0;
}

static Item pop(Heap *h) {
    Item top = h->a[0], last = h->a[--h->n];
    size_t i = 0;
    for (;;) {
        size_t l = 2 * i + 1, m;
        if (l >= h->n) break;
        m = (l + 1 < h->n && h->a[l + 1].d < h->a[l].d) ? l + 1 : l;
        if (last.d <= h->a[m].d) break;
        h->a[i] = h->a[m];
        i = m;
    }
    if (h->n > 0) h->a[i] = last;
    return top;
}

/* Dijkstra on the grid padded by one blocked voxel on every side, so that a neighbour is a fixed flat offset and
 * needs no bounds check; `dist` (X * Y * Z) is written from the padded distances at the end. */
static int run(const uint8_t *free_, int64_t X, int64_t Y, int64_t Z, double voxel, int64_t source, double *dist) {
    const int64_t PY = Y + 2, PZ = Z + 2, P = (X + 2) * PY * PZ;
    uint8_t *pf = calloc((size_t)P, 1);
    double *pd = malloc(sizeof(double) * (size_t)P);
    Heap h = {NULL, 0, 0};
    if (!pf || !pd) {
        free(pf);
        free(pd);
        return -1;
    }
    for (int64_t x = 0; x < X; ++x)
        for (int64_t y = 0; y < Y; ++y)
            for (int64_t z = 0; z < Z; ++z) pf[((x + 1) * PY + y + 1) * PZ + z + 1] = free_[(x * Y + y) * Z + z] != 0;
    for (int64_t i = 0; i < P; ++i) pd[i] = INFINITY;
    int64_t off[26];
    double w[26];
    int k = 0;
    for (int a = -1; a <= 1; ++a)
        for (int b = -1; b <= 1; ++b)
            for (int c = -1; c <= 1; ++c) {
                if (!a && !b && !c) continue;
                off[k] = ((int64_t)a * PY + b) * PZ + c;
                w[k] = voxel * sqrt((double)(a * a + b * b + c * c));
                ++k;
            }
    const int64_t sx = source / (Y * Z), sy = (source / Z) % Y, sz = source % Z;
    const int64_t s = ((sx + 1) * PY + sy + 1) * PZ + sz + 1;
    pd[s] = 0.0;
    int rc = 0;
    if (pf[s]) {
        if (push(&h, 0.0, s) < 0) rc = -1;
        while (rc == 0 && h.n > 0) {
            const Item it = pop(&h);
            if (it.d > pd[it.v]) continue; /* stale: the voxel was reached by a shorter path since */
            for (int j = 0; j < 26; ++j) {
                const int64_t v = it.v + off[j];
                if (!pf[v]) continue;
                const double nd = it.d + w[j];
                if (nd < pd[v]) {
                    pd[v] = nd;
                    if (push(&h, nd, v) < 0) {
                        rc = -1;
                        break;
                    }
                }
            }
        }
    }
    for (int64_t x = 0; x < X; ++x)
        for (int64_t y = 0; y < Y; ++y)
            for (int64_t z = 0; z < Z; ++z) dist[(x * Y + y) * Z + z] = pd[((x + 1) * PY + y + 1) * PZ + z + 1];
    free(h.a);
    free(pf);
    free(pd);
    return rc;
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
    if (PyObject_GetBuffer(ofree, &f, PyBUF_C_CONTIGUOUS) < 0) return NULL;
    if (f.len != N) {
        PyErr_Format(PyExc_ValueError, "geodesics: free has %zd bytes, expected %zd uint8 values", f.len, N);
        PyBuffer_Release(&f);
        return NULL;
    }
    if (PyObject_GetBuffer(oout, &out, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) < 0) {
        PyBuffer_Release(&f);
        return NULL;
    }
    if (out.len != N * (Py_ssize_t)sizeof(double)) {
        PyErr_Format(PyExc_ValueError, "geodesics: out has %zd bytes, expected %zd float64 values", out.len, N);
        PyBuffer_Release(&out);
        PyBuffer_Release(&f);
        return NULL;
    }
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = run(f.buf, X, Y, Z, voxel, source, out.buf);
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
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_geodesiccore", "brrt's compiled voxel geodesics.", -1,
                                    methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__geodesiccore(void) { return PyModule_Create(&module); }
