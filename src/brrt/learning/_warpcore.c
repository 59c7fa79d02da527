/* The problem-frame resampling of brrt.learning.voxnet.problem_grid, compiled.
 *
 * One function, problem_grid(grid, origin, rot, u, out, B, C, D, H, W, n), fills `out` (B, C, n, n, n) with the
 * trilinear samples of `grid` (B, C, D, H, W) at the lattice points
 *
 *     p[b, i, j, k] = ((origin[b] + u[i] rot[b][:, 0]) + u[j] rot[b][:, 1]) + u[k] rot[b][:, 2]
 *
 * (coordinates in grid_sample's order (W, H, D), each in [-1, 1]; `origin` and `rot` already flipped into that
 * order by the caller), with zeros outside the grid and align_corners False: the same points, summed in the same
 * order, and the same formula as torch.nn.functional.grid_sample's CPU kernel for 5-D inputs (unnormalize
 * ((c + 1) * size - 1) / 2, floor, the eight corner weights as products of three differences, the corners added
 * in the order tnw, tne, tsw, tse, bnw, bne, bsw, bse), all in float32 with floating-point contraction off, so
 * the output is bit for bit torch's. torch's 3-D kernel is a scalar loop over grid points that re-reads the
 * point from a (B, n, n, n, 3) tensor the caller has to build first; here the points are generated in the loop,
 * which makes one 32^3 grid about twice as cheap (1.2-1.7 ms -> 0.6-0.7 ms on one core, building the points
 * included). It runs on the calling thread: on a 2-core machine a second thread of its own only competes with
 * torch's OpenMP workers, which spin for a while after each parallel region (measured: slower, not faster).
 *
 * Every buffer is float32, C-contiguous; the caller (voxnet._problem_grid_native) checks shapes and dtypes, and
 * the lengths are checked again here.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <stdint.h>

static inline int64_t floor_i64(float v) {
    /* floor of a float already known to lie within (-2^62, 2^62) */
    int64_t i = (int64_t)v;
    return ((float)i > v) ? i - 1 : i;
}

static inline int inside(int64_t z, int64_t y, int64_t x, int64_t D, int64_t H, int64_t W) {
    return z >= 0 && z < D && y >= 0 && y < H && x >= 0 && x < W;
}

/* grid_sampler_unnormalize for align_corners False, as torch evaluates it in float */
static inline float unnormalize(float c, int64_t size) { return ((c + 1.0f) * (float)size - 1.0f) / 2.0f; }

static void sample_one(const float *in, int64_t C, int64_t D, int64_t H, int64_t W, float cx, float cy, float cz,
                       float *out, int64_t out_sC) {
    const float ix = unnormalize(cx, W), iy = unnormalize(cy, H), iz = unnormalize(cz, D);
    /* far outside (or not finite): every corner is outside, the sample is 0 as in torch */
    if (!(ix > -2.0f && ix < (float)W + 1.0f && iy > -2.0f && iy < (float)H + 1.0f && iz > -2.0f &&
          iz < (float)D + 1.0f)) {
        for (int64_t c = 0; c < C; ++c) out[c * out_sC] = 0.0f;
        return;
    }
    const int64_t x0 = floor_i64(ix), y0 = floor_i64(iy), z0 = floor_i64(iz);
    const int64_t x1 = x0 + 1, y1 = y0 + 1, z1 = z0 + 1;
    const float fx0 = (float)x0, fy0 = (float)y0, fz0 = (float)z0;
    const float fx1 = (float)x1, fy1 = (float)y1, fz1 = (float)z1;
    /* torch's names: t/b = z0/z1, n/s = y0/y1, w/e = x0/x1 */
    const float tnw = (fx1 - ix) * (fy1 - iy) * (fz1 - iz);
    const float tne = (ix - fx0) * (fy1 - iy) * (fz1 - iz);
    const float tsw = (fx1 - ix) * (iy - fy0) * (fz1 - iz);
    const float tse = (ix - fx0) * (iy - fy0) * (fz1 - iz);
    const float bnw = (fx1 - ix) * (fy1 - iy) * (iz - fz0);
    const float bne = (ix - fx0) * (fy1 - iy) * (iz - fz0);
    const float bsw = (fx1 - ix) * (iy - fy0) * (iz - fz0);
    const float bse = (ix - fx0) * (iy - fy0) * (iz - fz0);
    const int64_t sD = H * W, sH = W, sC = D * H * W;
    if (x0 >= 0 && x1 < W && y0 >= 0 && y1 < H && z0 >= 0 && z1 < D) {  /* all eight corners inside: no tests */
        const int64_t base = z0 * sD + y0 * sH + x0;
        for (int64_t c = 0; c < C; ++c) {
            const float *p = in + c * sC + base;
            float v = 0.0f;
            v += p[0] * tnw;
            v += p[1] * tne;
            v += p[sH] * tsw;
            v += p[sH + 1] * tse;
            v += p[sD] * bnw;
            v += p[sD + 1] * bne;
            v += p[sD + sH] * bsw;
            v += p[sD + sH + 1] * bse;
            out[c * out_sC] = v;
        }
        return;
    }
    const int in_tnw = inside(z0, y0, x0, D, H, W), in_tne = inside(z0, y0, x1, D, H, W);
    const int in_tsw = inside(z0, y1, x0, D, H, W), in_tse = inside(z0, y1, x1, D, H, W);
    const int in_bnw = inside(z1, y0, x0, D, H, W), in_bne = inside(z1, y0, x1, D, H, W);
    const int in_bsw = inside(z1, y1, x0, D, H, W), in_bse = inside(z1, y1, x1, D, H, W);
    for (int64_t c = 0; c < C; ++c) {
        const float *p = in + c * sC;
        float v = 0.0f;
        if (in_tnw) v += p[z0 * sD + y0 * sH + x0] * tnw;
        if (in_tne) v += p[z0 * sD + y0 * sH + x1] * tne;
        if (in_tsw) v += p[z0 * sD + y1 * sH + x0] * tsw;
        if (in_tse) v += p[z0 * sD + y1 * sH + x1] * tse;
        if (in_bnw) v += p[z1 * sD + y0 * sH + x0] * bnw;
        if (in_bne) v += p[z1 * sD + y0 * sH + x1] * bne;
        if (in_bsw) v += p[z1 * sD + y1 * sH + x0] * bsw;
        if (in_bse) v += p[z1 * sD + y1 * sH + x1] * bse;
        out[c * out_sC] = v;
    }
}

/* one call's work: every problem of the batch, the whole lattice */
typedef struct {
    const float *G, *O, *R, *U;
    float *Out;
    int64_t B, C, D, H, W, n;
} Job;

static void run_job(const Job *jb) {
    const int64_t C = jb->C, D = jb->D, H = jb->H, W = jb->W, n = jb->n, cells = n * n * n;
    const float *U = jb->U;
    for (int64_t b = 0; b < jb->B; ++b) {
        const float *ob = jb->O + 3 * b, *rb = jb->R + 9 * b;  /* rb[3 c + a]: coordinate c of the problem's axis a */
        const float *in = jb->G + b * C * D * H * W;
        float *ot = jb->Out + b * C * cells;
        for (int64_t i = 0; i < n; ++i) {
            const float pi0 = ob[0] + U[i] * rb[0], pi1 = ob[1] + U[i] * rb[3], pi2 = ob[2] + U[i] * rb[6];
            for (int64_t j = 0; j < n; ++j) {
                const float pj0 = pi0 + U[j] * rb[1], pj1 = pi1 + U[j] * rb[4], pj2 = pi2 + U[j] * rb[7];
                float *row = ot + (i * n + j) * n;
                for (int64_t k = 0; k < n; ++k) {
                    sample_one(in, C, D, H, W, pj0 + U[k] * rb[2], pj1 + U[k] * rb[5], pj2 + U[k] * rb[8], row + k,
                               cells);
                }
            }
        }
    }
}

static int get_f32(PyObject *obj, Py_buffer *view, int writable, Py_ssize_t n, const char *what) {
    if (PyObject_GetBuffer(obj, view, writable ? (PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) : PyBUF_C_CONTIGUOUS) < 0)
        return -1;
    if (view->len != n * (Py_ssize_t)sizeof(float)) {
        PyErr_Format(PyExc_ValueError, "problem_grid: %s has %zd bytes, expected %zd float32 values", what, view->len,
                     n);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static PyObject *problem_grid(PyObject *self, PyObject *args) {
    PyObject *og, *oo, *orot, *ou, *oout;
    long long B, C, D, H, W, n;
    if (!PyArg_ParseTuple(args, "OOOOOLLLLLL", &og, &oo, &orot, &ou, &oout, &B, &C, &D, &H, &W, &n)) return NULL;
    if (B < 0 || C < 1 || D < 1 || H < 1 || W < 1 || n < 1) {
        PyErr_SetString(PyExc_ValueError, "problem_grid: sizes must be positive (B may be 0)");
        return NULL;
    }
    Py_buffer g = {0}, o = {0}, r = {0}, u = {0}, out = {0};
    const Py_ssize_t cells = (Py_ssize_t)(n * n * n);
    if (get_f32(og, &g, 0, (Py_ssize_t)(B * C * D * H * W), "grid") < 0) return NULL;
    if (get_f32(oo, &o, 0, (Py_ssize_t)(B * 3), "origin") < 0) goto fail_g;
    if (get_f32(orot, &r, 0, (Py_ssize_t)(B * 9), "rot") < 0) goto fail_o;
    if (get_f32(ou, &u, 0, (Py_ssize_t)n, "u") < 0) goto fail_r;
    if (get_f32(oout, &out, 1, (Py_ssize_t)(B * C) * cells, "out") < 0) goto fail_u;

    Py_BEGIN_ALLOW_THREADS
    Job job = {g.buf, o.buf, r.buf, u.buf, out.buf, B, C, D, H, W, n};
    run_job(&job);
    Py_END_ALLOW_THREADS

    PyBuffer_Release(&out);
    PyBuffer_Release(&u);
    PyBuffer_Release(&r);
    PyBuffer_Release(&o);
    PyBuffer_Release(&g);
    Py_RETURN_NONE;
fail_u:
    PyBuffer_Release(&u);
fail_r:
    PyBuffer_Release(&r);
fail_o:
    PyBuffer_Release(&o);
fail_g:
    PyBuffer_Release(&g);
    return NULL;
}

static PyMethodDef methods[] = {
    {"problem_grid", problem_grid, METH_VARARGS,
     "problem_grid(grid, origin, rot, u, out, B, C, D, H, W, n): trilinear samples of grid (B, C, D, H, W) on the "
     "lattice origin + u[i] rot[:, 0] + u[j] rot[:, 1] + u[k] rot[:, 2], written into out (B, C, n, n, n); "
     "float32 C-contiguous buffers; bit for bit grid_sample(align_corners=False, padding_mode='zeros')."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_warpcore", "brrt's compiled problem-frame resampling.",
                                    -1, methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__warpcore(void) { return PyModule_Create(&module); }
