/* The RRT* search loop of brrt.planning.rrt_star, compiled.
 *
 * One function, search(), runs the loop that rrt_star._solve describes (and that rrt_star._solve_python runs in
 * plain Python, the reference the tests compare against): sample (in blocks, from the Python sampler), nearest
 * vertex, steer by at most `step`, the nearest edge's check, choose-parent over the k nearest (lazily, in cost
 * order), rewire, the goal connection, stop at the first path or at the iteration/time budget. The tree, the
 * nearest-neighbour scans and the cost propagation of a rewire are C; collision checks call the checker's
 * segment_free(a, b) (Python) unless the checker hands over a native primitive set (see brrt_prims below); the
 * domain test of a steered point is either a reach-map voxel lookup done here or a Python callable.
 *
 * Nearest neighbours are a linear scan of exact squared distances (ties: the lowest index), k best kept by
 * insertion: for the trees a first-solution search grows (hundreds to tens of thousands of vertices), this is
 * a few microseconds, with no Python in it.
 *
 * The clock is CLOCK_MONOTONIC, the clock of Python's time.perf_counter on Linux, so deadlines and the time of
 * the first path are in perf_counter's units.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define TINY 1e-12
#define SAMPLE_BLOCK 256

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ------------------------------------------------------------------------------------------------ the tree */
typedef struct {
    double *P;          /* 3 per vertex */
    int64_t *parent;
    double *cost;
    int64_t *child;     /* first child, -1 none */
    int64_t *sib;       /* next sibling, -1 none */
    int64_t n, cap, maxcap;
    int64_t *stack;     /* scratch for cost propagation (cap entries) */
} Tree;

static void tree_free(Tree *t) {
    free(t->P); free(t->parent); free(t->cost); free(t->child); free(t->sib); free(t->stack);
    memset(t, 0, sizeof(*t));
}

static int tree_grow(Tree *t, int64_t cap) {
    double *P = realloc(t->P, (size_t)cap * 3 * sizeof(double));
    if (!P) return -1;
    t->P = P;
#define GROW(field, type) do { type *q = realloc(t->field, (size_t)cap * sizeof(type)); if (!q) return -1; t->field = q; } while (0)
    GROW(parent, int64_t);
    GROW(cost, double);
    GROW(child, int64_t);
    GROW(sib, int64_t);
    GROW(stack, int64_t);
#undef GROW
    t->cap = cap;
    return 0;
}

static int64_t tree_add(Tree *t, double x, double y, double z, int64_t par, double c) {
    if (t->n >= t->cap) {
        if (t->cap >= t->maxcap) return -2;
        int64_t cap = t->cap * 2;
        if (cap > t->maxcap) cap = t->maxcap;
        if (tree_grow(t, cap) < 0) return -1;
    }
    int64_t i = t->n++;
    t->P[3 * i] = x; t->P[3 * i + 1] = y; t->P[3 * i + 2] = z;
    t->parent[i] = par;
    t->cost[i] = c;
    t->child[i] = -1;
    t->sib[i] = -1;
    if (par >= 0) {  /* appended last among the parent's children, as the Python lists do */
        int64_t *slot = &t->child[par];
        while (*slot >= 0) slot = &t->sib[*slot];
        *slot = i;
    }
    return i;
}

static void tree_reparent(Tree *t, int64_t m, int64_t new_par, double new_cost) {
    int64_t *slot = &t->child[t->parent[m]];
    while (*slot != m) slot = &t->sib[*slot];
    *slot = t->sib[m];
    t->sib[m] = -1;
    t->parent[m] = new_par;
    slot = &t->child[new_par];
    while (*slot >= 0) slot = &t->sib[*slot];
    *slot = m;
    double delta = new_cost - t->cost[m];
    t->cost[m] = new_cost;
    int64_t top = 0;
    for (int64_t c = t->child[m]; c >= 0; c = t->sib[c]) t->stack[top++] = c;
    while (top > 0) {
        int64_t q = t->stack[--top];
        t->cost[q] += delta;
        for (int64_t c = t->child[q]; c >= 0; c = t->sib[c]) t->stack[top++] = c;
    }
}

/* The k nearest vertices to (x, y, z), nearest first, ties to the lowest index; *near gets the nearest. With
 * k >= n every vertex, in index order (as the Python core). Returns how many were written to out; best is
 * scratch for k distances. */
static int k_nearest(const Tree *t, double x, double y, double z, int k, int64_t *out, double *best) {
    int64_t n = t->n;
    if (k >= n) {
        for (int64_t i = 0; i < n; i++) out[i] = i;
        return (int)n;
    }
    int cnt = 0;
    const double *P = t->P;
    for (int64_t i = 0; i < n; i++) {
        double dx = P[3 * i] - x, dy = P[3 * i + 1] - y, dz = P[3 * i + 2] - z;
        double d2 = dx * dx + dy * dy + dz * dz;
        if (cnt == k && d2 >= best[k - 1]) continue;
        int j = cnt < k ? cnt++ : k - 1;
        while (j > 0 && best[j - 1] > d2) { best[j] = best[j - 1]; out[j] = out[j - 1]; j--; }
        best[j] = d2;
        out[j] = i;
    }
    return cnt;
}

static int64_t nearest(const Tree *t, double x, double y, double z) {
    const double *P = t->P;
    int64_t bi = 0;
    double bd = INFINITY;
    for (int64_t i = 0; i < t->n; i++) {
        double dx = P[3 * i] - x, dy = P[3 * i + 1] - y, dz = P[3 * i + 2] - z;
        double d2 = dx * dx + dy * dy + dz * dz;
        if (d2 < bd) { bd = d2; bi = i; }
    }
    return bi;
}


/* ------------------------------------------------------------------------- the native narrow phase (prims) */
/* A SceneChecker's obstacles, for its segment_free without Python: the same broad phase (inflated AABBs, the
 * oriented-box separation test) and the same exact primitive tests as collision._prim_decides, in the same
 * order, plus exact distances where those leave a case undecided: box edges and corners (the box swept by the
 * ball is the union of three face-inflated boxes and twelve edge capsules) and mesh triangles (segment-triangle
 * distance). Those distance tests decide only when the distance is more than DECIDE_MARGIN away from the tool
 * radius; closer cases, and cylinder caps, are left to fcl (the Python fallback), so an answer is fcl's wherever
 * the two could disagree by rounding. */
#define DECIDE_MARGIN 1e-5
#define EPS_LEN 1e-12

enum { K_NONE = 0, K_BOX = 1, K_SPHERE = 2, K_CAPSULE = 3, K_CYLINDER = 4, K_MESH = 5 };

typedef struct {
    double lo[3], hi[3];   /* inflated AABB */
    int has_obb;
    double obb[15];        /* centre, rotation (row-major), inflated half extents */
    int kind;
    double p[15];          /* _prim_decides' data, less the kind */
    int64_t ntri;
    double *tri;           /* 9 per triangle (world frame) */
    double *tbox;          /* 6 per triangle: lo, hi */
} Obst;

typedef struct {
    int m;
    Obst *ob;
    double r;              /* the radius of the exact tests (the checker's _r_fcl) */
    double g[6];           /* global inflated box: lo, hi */
    int any;
    int64_t *near;         /* scratch, m entries */
} Prims;

static void prims_free(PyObject *cap) {
    Prims *P = (Prims *)PyCapsule_GetPointer(cap, "brrt.prims");
    if (!P) return;
    for (int j = 0; j < P->m; j++) { free(P->ob[j].tri); free(P->ob[j].tbox); }
    free(P->ob);
    free(P->near);
    free(P);
}

static double clamp01(double x) { return x < 0.0 ? 0.0 : (x > 1.0 ? 1.0 : x); }

/* collision._seg_seg: squared distance between segments a->b and c->d, and t on c->d (Ericson 5.1.9). */
static double seg_seg(double ax, double ay, double az, double bx, double by, double bz, double cx, double cy,
                      double cz, double dx, double dy, double dz, double *t_out) {
    double ux = bx - ax, uy = by - ay, uz = bz - az;
    double vx = dx - cx, vy = dy - cy, vz = dz - cz;
    double wx = ax - cx, wy = ay - cy, wz = az - cz;
    double a = ux * ux + uy * uy + uz * uz;
    double e = vx * vx + vy * vy + vz * vz;
    double f = vx * wx + vy * wy + vz * wz;
    double s, t;
    if (a <= EPS_LEN * EPS_LEN) {
        s = 0.0;
        t = e > EPS_LEN * EPS_LEN ? clamp01(f / e) : 0.0;
    } else {
        double c = ux * wx + uy * wy + uz * wz;
        if (e <= EPS_LEN * EPS_LEN) {
            t = 0.0;
            s = clamp01(-c / a);
        } else {
            double b = ux * vx + uy * vy + uz * vz;
            double den = a * e - b * b;
            s = den > 1e-18 * a * e ? clamp01((b * f - c * e) / den) : 0.0;
            t = (b * s + f) / e;
            if (t < 0.0) {
                t = 0.0;
                s = clamp01(-c / a);
            } else if (t > 1.0) {
                t = 1.0;
                s = clamp01((b - c) / a);
            }
        }
    }
    double px = wx + ux * s - vx * t, py = wy + uy * s - vy * t, pz = wz + uz * s - vz * t;
    if (t_out) *t_out = t;
    return px * px + py * py + pz * pz;
}

/* collision._prim_decides: 1 touches, 0 misses, -1 undecided. */
static int prim_decides(const Obst *o, double r, double ax, double ay, double az, double bx, double by, double bz) {
    const double *q = o->p;
    if (o->kind == K_BOX) {
        double cx = q[0], cy = q[1], cz = q[2];
        double r00 = q[3], r01 = q[4], r02 = q[5], r10 = q[6], r11 = q[7], r12 = q[8], r20 = q[9], r21 = q[10],
               r22 = q[11], h0 = q[12], h1 = q[13], h2 = q[14];
        double px = ax - cx, py = ay - cy, pz = az - cz;
        double qx = bx - cx, qy = by - cy, qz = bz - cz;
        double u0 = px * r00 + py * r10 + pz * r20, v0 = qx * r00 + qy * r10 + qz * r20;
        double u1 = px * r01 + py * r11 + pz * r21, v1 = qx * r01 + qy * r11 + qz * r21;
        double u2 = px * r02 + py * r12 + pz * r22, v2 = qx * r02 + qy * r12 + qz * r22;
        int in0 = -h0 <= u0 && u0 <= h0 && -h0 <= v0 && v0 <= h0;
        int in1 = -h1 <= u1 && u1 <= h1 && -h1 <= v1 && v1 <= h1;
        int in2 = -h2 <= u2 && u2 <= h2 && -h2 <= v2 && v2 <= h2;
        double lo, hi, h;
        if (in0 && in1) { h = h2; lo = u2 <= v2 ? u2 : v2; hi = u2 <= v2 ? v2 : u2; }
        else if (in0 && in2) { h = h1; lo = u1 <= v1 ? u1 : v1; hi = u1 <= v1 ? v1 : u1; }
        else if (in1 && in2) { h = h0; lo = u0 <= v0 ? u0 : v0; hi = u0 <= v0 ? v0 : u0; }
        else return -1;
        double g = lo - h;
        if (-h - hi > g) g = -h - hi;
        if (0.0 > g) g = 0.0;
        return g < r;
    }
    if (o->kind == K_SPHERE) {
        double d2 = seg_seg(ax, ay, az, bx, by, bz, q[0], q[1], q[2], q[0], q[1], q[2], NULL);
        return d2 < (q[3] + r) * (q[3] + r);
    }
    if (o->kind == K_CAPSULE || o->kind == K_CYLINDER) {
        double t;
        double d2 = seg_seg(ax, ay, az, bx, by, bz, q[0], q[1], q[2], q[3], q[4], q[5], &t);
        double lim = (q[6] + r) * (q[6] + r);
        if (o->kind == K_CAPSULE) return d2 < lim;
        if (d2 >= lim) return 0;
        if (0.0 < t && t < 1.0) return 1;
        return -1;
    }
    return -1;
}

/* Segment [u, v] (box frame) meets the axis-aligned box [-e, e] (Liang-Barsky). */
static int seg_meets_box(const double *u, const double *v, const double *e) {
    double t0 = 0.0, t1 = 1.0;
    for (int i = 0; i < 3; i++) {
        double d = v[i] - u[i];
        if (fabs(d) < 1e-300) {
            if (u[i] < -e[i] || u[i] > e[i]) return 0;
            continue;
        }
        double ta = (-e[i] - u[i]) / d, tb = (e[i] - u[i]) / d;
        if (ta > tb) { double x = ta; ta = tb; tb = x; }
        if (ta > t0) t0 = ta;
        if (tb < t1) t1 = tb;
        if (t0 > t1) return 0;
    }
    return 1;
}

/* The ball of radius rho swept along [u, v] (box frame) meets the box of half extents h. */
static int box_hit_at(const double *u, const double *v, const double *h, double rho, double edge_d2) {
    if (rho > 0.0 && edge_d2 < rho * rho) return 1;
    for (int i = 0; i < 3; i++) {
        double e[3] = {h[0], h[1], h[2]};
        e[i] += rho;
        if (seg_meets_box(u, v, e)) return 1;
    }
    return 0;
}

/* Box edges and corners, which prim_decides leaves to fcl: 1 / 0, or -1 within DECIDE_MARGIN of touching. */
static int box_decides(const Obst *o, double r, double ax, double ay, double az, double bx, double by, double bz) {
    const double *q = o->p;
    double pa[3] = {ax - q[0], ay - q[1], az - q[2]}, pb[3] = {bx - q[0], by - q[1], bz - q[2]};
    double u[3], v[3];
    for (int i = 0; i < 3; i++) {  /* local = R^T (p - c): column i of the row-major rotation */
        u[i] = pa[0] * q[3 + i] + pa[1] * q[6 + i] + pa[2] * q[9 + i];
        v[i] = pb[0] * q[3 + i] + pb[1] * q[6 + i] + pb[2] * q[9 + i];
    }
    const double *h = q + 12;
    double ed2 = INFINITY;
    for (int ax_i = 0; ax_i < 3; ax_i++) {  /* the 4 edges parallel to axis ax_i */
        int j = (ax_i + 1) % 3, k = (ax_i + 2) % 3;
        for (int sj = -1; sj <= 1; sj += 2)
            for (int sk = -1; sk <= 1; sk += 2) {
                double c[3], d[3];
                c[ax_i] = -h[ax_i]; d[ax_i] = h[ax_i];
                c[j] = d[j] = sj * h[j];
                c[k] = d[k] = sk * h[k];
                double d2 = seg_seg(u[0], u[1], u[2], v[0], v[1], v[2], c[0], c[1], c[2], d[0], d[1], d[2], NULL);
                if (d2 < ed2) ed2 = d2;
            }
    }
    if (box_hit_at(u, v, h, r - DECIDE_MARGIN, ed2)) return 1;
    if (!box_hit_at(u, v, h, r + DECIDE_MARGIN, ed2)) return 0;
    return -1;
}

/* The projection of x onto the plane of triangle (p0, p0 + e1, p0 + e2) lies in the triangle (barycentric). */
static int in_triangle(const double *x, const double *p0, const double *e1, const double *e2) {
    double w[3] = {x[0] - p0[0], x[1] - p0[1], x[2] - p0[2]};
    double d00 = e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2];
    double d01 = e1[0] * e2[0] + e1[1] * e2[1] + e1[2] * e2[2];
    double d11 = e2[0] * e2[0] + e2[1] * e2[1] + e2[2] * e2[2];
    double d20 = w[0] * e1[0] + w[1] * e1[1] + w[2] * e1[2];
    double d21 = w[0] * e2[0] + w[1] * e2[1] + w[2] * e2[2];
    double den2 = d00 * d11 - d01 * d01;
    double bv = (d11 * d20 - d01 * d21) / den2, bw = (d00 * d21 - d01 * d20) / den2;
    return bv >= 0.0 && bw >= 0.0 && bv + bw <= 1.0;
}

/* Squared distance from segment a->b to triangle T (9 numbers). */
static double seg_tri_d2(const double *a, const double *b, const double *T) {
    const double *p0 = T, *p1 = T + 3, *p2 = T + 6;
    double e1[3], e2[3], n[3], d[3];
    for (int i = 0; i < 3; i++) { e1[i] = p1[i] - p0[i]; e2[i] = p2[i] - p0[i]; d[i] = b[i] - a[i]; }
    n[0] = e1[1] * e2[2] - e1[2] * e2[1];
    n[1] = e1[2] * e2[0] - e1[0] * e2[2];
    n[2] = e1[0] * e2[1] - e1[1] * e2[0];
    double nn = n[0] * n[0] + n[1] * n[1] + n[2] * n[2];
    double best = INFINITY;
    if (nn > 1e-30) {
        /* the segment crosses the triangle: distance 0 */
        double sa = (a[0] - p0[0]) * n[0] + (a[1] - p0[1]) * n[1] + (a[2] - p0[2]) * n[2];
        double sb = (b[0] - p0[0]) * n[0] + (b[1] - p0[1]) * n[1] + (b[2] - p0[2]) * n[2];
        if ((sa <= 0.0 && sb >= 0.0) || (sa >= 0.0 && sb <= 0.0)) {
            double den = sa - sb;
            double t = fabs(den) > 0.0 ? sa / den : 0.0;
            double x[3] = {a[0] + t * d[0], a[1] + t * d[1], a[2] + t * d[2]};
            if (in_triangle(x, p0, e1, e2)) return 0.0;
        }
        /* an endpoint over the triangle's interior */
        const double *ends[2] = {a, b};
        double sgn[2] = {sa, sb};
        for (int q = 0; q < 2; q++) {
            if (in_triangle(ends[q], p0, e1, e2)) {  /* its projection onto the plane lies in the triangle */
                double d2 = sgn[q] * sgn[q] / nn;
                if (d2 < best) best = d2;
            }
        }
    }
    /* the segment against the three edges */
    const double *E[3][2] = {{p0, p1}, {p1, p2}, {p2, p0}};
    for (int q = 0; q < 3; q++) {
        double d2 = seg_seg(a[0], a[1], a[2], b[0], b[1], b[2], E[q][0][0], E[q][0][1], E[q][0][2], E[q][1][0],
                            E[q][1][1], E[q][1][2], NULL);
        if (d2 < best) best = d2;
    }
    return best;
}

/* A mesh (its triangle surface, as fcl sees it): 1 / 0, or -1 within DECIDE_MARGIN of touching. */
static int mesh_decides(const Obst *o, double r, double ax, double ay, double az, double bx, double by, double bz) {
    double a[3] = {ax, ay, az}, b[3] = {bx, by, bz};
    double pad = r + DECIDE_MARGIN;
    double lo[3], hi[3];
    for (int i = 0; i < 3; i++) {
        lo[i] = (a[i] < b[i] ? a[i] : b[i]) - pad;
        hi[i] = (a[i] < b[i] ? b[i] : a[i]) + pad;
    }
    double lim_hit = r - DECIDE_MARGIN, lim_free = r + DECIDE_MARGIN;
    double hit2 = lim_hit > 0.0 ? lim_hit * lim_hit : -1.0, free2 = lim_free * lim_free;
    int unsure = 0;
    for (int64_t t = 0; t < o->ntri; t++) {
        const double *bx6 = o->tbox + 6 * t;
        if (bx6[0] > hi[0] || bx6[3] < lo[0] || bx6[1] > hi[1] || bx6[4] < lo[1] || bx6[2] > hi[2] || bx6[5] < lo[2])
            continue;
        double d2 = seg_tri_d2(a, b, o->tri + 9 * t);
        if (d2 < hit2) return 1;
        if (d2 <= free2) unsure = 1;
    }
    return unsure ? -1 : 0;
}

/* collision._BroadPhaseChecker.segment_free's decision: 0 free, 1 hit, 2 undecided (the obstacles fcl must
 * test are in P->near[0 .. *n_out)). *narrow is set when the query reached the narrow phase. */
static int prims_query(Prims *P, double ax, double ay, double az, double bx, double by, double bz, int *n_out,
                       int *narrow) {
    *n_out = 0;
    *narrow = 0;
    if (!P->any) return 0;
    double lx = ax < bx ? ax : bx, ly = ay < by ? ay : by, lz = az < bz ? az : bz;
    double hx = ax < bx ? bx : ax, hy = ay < by ? by : ay, hz = az < bz ? bz : az;
    const double *g = P->g;
    if (lx > g[3] || hx < g[0] || ly > g[4] || hy < g[1] || lz > g[5] || hz < g[2]) return 0;
    int nn = 0;
    for (int j = 0; j < P->m; j++) {
        const Obst *o = &P->ob[j];
        if (lx > o->hi[0] || hx < o->lo[0] || ly > o->hi[1] || hy < o->lo[1] || lz > o->hi[2] || hz < o->lo[2])
            continue;
        if (o->has_obb) {  /* collision._obb_separated */
            const double *b = o->obb;
            double px = ax - b[0], py = ay - b[1], pz = az - b[2];
            double qx = bx - b[0], qy = by - b[1], qz = bz - b[2];
            int sep = 0;
            for (int i = 0; i < 3 && !sep; i++) {
                double u = px * b[3 + i] + py * b[6 + i] + pz * b[9 + i];
                double v = qx * b[3 + i] + qy * b[6 + i] + qz * b[9 + i];
                double e = b[12 + i];
                sep = (u > e && v > e) || (u < -e && v < -e);
            }
            if (sep) continue;
        }
        P->near[nn++] = j;
    }
    if (nn == 0) return 0;
    *narrow = 1;
    double dx = bx - ax, dy = by - ay, dz = bz - az;
    if (sqrt(dx * dx + dy * dy + dz * dz) <= EPS_LEN) { bx = ax; by = ay; bz = az; }  /* a point: the sphere */
    int nr = 0;
    for (int q = 0; q < nn; q++) {  /* collision.SceneChecker._undecided */
        int64_t j = P->near[q];
        const Obst *o = &P->ob[j];
        int hit = o->kind >= K_BOX && o->kind <= K_CYLINDER ? prim_decides(o, P->r, ax, ay, az, bx, by, bz) : -1;
        if (hit == 1) return 1;
        if (hit < 0) P->near[nr++] = j;
    }
    int nf = 0;
    for (int q = 0; q < nr; q++) {  /* exact distances where those leave it open */
        int64_t j = P->near[q];
        const Obst *o = &P->ob[j];
        int hit = o->kind == K_BOX ? box_decides(o, P->r, ax, ay, az, bx, by, bz)
                  : o->kind == K_MESH ? mesh_decides(o, P->r, ax, ay, az, bx, by, bz) : -1;
        if (hit == 1) return 1;
        if (hit < 0) P->near[nf++] = j;
    }
    *n_out = nf;
    return nf ? 2 : 0;
}

static int parse_floats(PyObject *seq, double *out, Py_ssize_t n, const char *what) {
    PyObject *f = PySequence_Fast(seq, what);
    if (!f) return -1;
    if (PySequence_Fast_GET_SIZE(f) != n) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd numbers, got %zd", what, n, PySequence_Fast_GET_SIZE(f));
        Py_DECREF(f);
        return -1;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        out[i] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(f, i));
        if (out[i] == -1.0 && PyErr_Occurred()) { Py_DECREF(f); return -1; }
    }
    Py_DECREF(f);
    return 0;
}

/* prims(r, boxes, prims, meshes) -> capsule. boxes[j] = (lo0, lo1, lo2, hi0, hi1, hi2, obb or None) as in
 * _BroadPhaseChecker._boxes; prims[j] = _prim_decides' tuple or None; meshes[j] = world-frame triangles as a
 * C-contiguous float64 buffer (T x 9) or None. */
static PyObject *make_prims(PyObject *self, PyObject *args) {
    double r;
    PyObject *boxes, *prims, *meshes;
    if (!PyArg_ParseTuple(args, "dOOO", &r, &boxes, &prims, &meshes)) return NULL;
    Py_ssize_t m = PySequence_Size(boxes);
    if (m < 0) return NULL;
    if (PySequence_Size(prims) != m || PySequence_Size(meshes) != m) {
        PyErr_SetString(PyExc_ValueError, "prims: boxes, prims and meshes must have one entry per obstacle");
        return NULL;
    }
    Prims *P = calloc(1, sizeof(Prims));
    if (!P) return PyErr_NoMemory();
    PyObject *cap = PyCapsule_New(P, "brrt.prims", prims_free);
    if (!cap) { free(P); return NULL; }
    P->r = r;
    P->m = (int)m;
    P->ob = calloc((size_t)(m ? m : 1), sizeof(Obst));
    P->near = calloc((size_t)(m ? m : 1), sizeof(int64_t));
    if (!P->ob || !P->near) { Py_DECREF(cap); return PyErr_NoMemory(); }
    P->any = m > 0;
    for (int i = 0; i < 3; i++) { P->g[i] = INFINITY; P->g[3 + i] = -INFINITY; }
    for (Py_ssize_t j = 0; j < m; j++) {
        Obst *o = &P->ob[j];
        PyObject *bx = PySequence_GetItem(boxes, j);
        if (!bx) { Py_DECREF(cap); return NULL; }
        PyObject *six = PySequence_GetSlice(bx, 0, 6);
        PyObject *obb = PySequence_GetItem(bx, 6);
        Py_DECREF(bx);
        double lh[6];
        int bad = !six || !obb || parse_floats(six, lh, 6, "prims: box") < 0;
        Py_XDECREF(six);
        if (!bad && obb != Py_None) {
            o->has_obb = 1;
            bad = parse_floats(obb, o->obb, 15, "prims: oriented box") < 0;
        }
        Py_XDECREF(obb);
        if (bad) { Py_DECREF(cap); return NULL; }
        for (int i = 0; i < 3; i++) {
            o->lo[i] = lh[i]; o->hi[i] = lh[3 + i];
            if (lh[i] < P->g[i]) P->g[i] = lh[i];
            if (lh[3 + i] > P->g[3 + i]) P->g[3 + i] = lh[3 + i];
        }
        PyObject *pr = PySequence_GetItem(prims, j);
        if (!pr) { Py_DECREF(cap); return NULL; }
        if (pr != Py_None) {
            Py_ssize_t n = PySequence_Size(pr);
            PyObject *k = n > 0 ? PySequence_GetItem(pr, 0) : NULL;
            long kind = k ? PyLong_AsLong(k) : -1;
            Py_XDECREF(k);
            Py_ssize_t want = kind == K_BOX ? 16 : kind == K_SPHERE ? 5 : (kind == K_CAPSULE || kind == K_CYLINDER) ? 8 : -1;
            if (want < 0 || n != want) {
                Py_DECREF(pr); Py_DECREF(cap);
                if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "prims: unknown primitive tuple");
                return NULL;
            }
            PyObject *rest = PySequence_GetSlice(pr, 1, n);
            int bad2 = !rest || parse_floats(rest, o->p, n - 1, "prims: primitive") < 0;
            Py_XDECREF(rest);
            if (bad2) { Py_DECREF(pr); Py_DECREF(cap); return NULL; }
            o->kind = (int)kind;
        }
        Py_DECREF(pr);
        PyObject *me = PySequence_GetItem(meshes, j);
        if (!me) { Py_DECREF(cap); return NULL; }
        if (me != Py_None) {
            Py_buffer mb;
            if (PyObject_GetBuffer(me, &mb, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) { Py_DECREF(me); Py_DECREF(cap); return NULL; }
            int okfmt = mb.format && strcmp(mb.format, "d") == 0 && mb.len % (9 * sizeof(double)) == 0;
            if (!okfmt) {
                PyBuffer_Release(&mb); Py_DECREF(me); Py_DECREF(cap);
                PyErr_SetString(PyExc_ValueError, "prims: mesh triangles must be a C-contiguous float64 (T, 9) array");
                return NULL;
            }
            o->ntri = (int64_t)(mb.len / (9 * sizeof(double)));
            o->tri = malloc((size_t)(o->ntri ? o->ntri : 1) * 9 * sizeof(double));
            o->tbox = malloc((size_t)(o->ntri ? o->ntri : 1) * 6 * sizeof(double));
            if (!o->tri || !o->tbox) { PyBuffer_Release(&mb); Py_DECREF(me); Py_DECREF(cap); return PyErr_NoMemory(); }
            memcpy(o->tri, mb.buf, (size_t)o->ntri * 9 * sizeof(double));
            PyBuffer_Release(&mb);
            for (int64_t t = 0; t < o->ntri; t++) {
                const double *T = o->tri + 9 * t;
                for (int i = 0; i < 3; i++) {
                    double a = T[i], b = T[3 + i], c = T[6 + i];
                    o->tbox[6 * t + i] = fmin(a, fmin(b, c));
                    o->tbox[6 * t + 3 + i] = fmax(a, fmax(b, c));
                }
            }
            o->kind = K_MESH;
        }
        Py_DECREF(me);
    }
    return cap;
}

static PyObject *undecided_list(const Prims *P, int n) {
    PyObject *l = PyList_New(n);
    if (!l) return NULL;
    for (int q = 0; q < n; q++) {
        PyObject *v = PyLong_FromLongLong((long long)P->near[q]);
        if (!v) { Py_DECREF(l); return NULL; }
        PyList_SET_ITEM(l, q, v);
    }
    return l;
}

/* prims_segment(capsule, ax, ay, az, bx, by, bz) -> (code, narrow, undecided): code 0 free, 1 hit, 2 fcl must
 * decide the obstacles in the list undecided. */
static PyObject *prims_segment(PyObject *self, PyObject *args) {
    PyObject *cap;
    double ax, ay, az, bx, by, bz;
    if (!PyArg_ParseTuple(args, "Odddddd", &cap, &ax, &ay, &az, &bx, &by, &bz)) return NULL;
    Prims *P = (Prims *)PyCapsule_GetPointer(cap, "brrt.prims");
    if (!P) return NULL;
    int n, narrow;
    int code = prims_query(P, ax, ay, az, bx, by, bz, &n, &narrow);
    if (code != 2) return Py_BuildValue("(iiO)", code, narrow, Py_None);
    PyObject *l = undecided_list(P, n);
    if (!l) return NULL;
    return Py_BuildValue("(iiN)", code, narrow, l);
}

/* ------------------------------------------------------------------------------------ callbacks to Python */
typedef struct {
    PyObject *segment_free;   /* callable (a, b) -> truthy */
    Prims *prims;             /* a SceneChecker's native narrow phase, or NULL */
    PyObject *fallback;       /* with prims: callable (ax, ay, az, bx, by, bz, undecided) -> truthy (fcl) */
    int64_t n_checks, n_narrow;
    PyObject *inside;         /* callable (x, y, z) -> truthy, or NULL */
    /* reach-map voxel lookup (when inside is NULL and grid is set) */
    int grid;
    double ox, oy, oz, res;
    int64_t nx, ny, nz;
    const unsigned char *flat;
} Ctx;

static PyObject *triple(double x, double y, double z) {
    return Py_BuildValue("(ddd)", x, y, z);
}

/* 1 free, 0 blocked, -1 error */
static int seg_free(Ctx *c, double ax, double ay, double az, double bx, double by, double bz) {
    if (c->prims) {
        int n, narrow;
        c->n_checks++;
        int code = prims_query(c->prims, ax, ay, az, bx, by, bz, &n, &narrow);
        c->n_narrow += narrow;
        if (code != 2) return code == 0;
        PyObject *l = undecided_list(c->prims, n);
        if (!l) return -1;
        PyObject *r = PyObject_CallFunction(c->fallback, "ddddddN", ax, ay, az, bx, by, bz, l);
        if (!r) return -1;
        int hit = PyObject_IsTrue(r);
        Py_DECREF(r);
        return hit < 0 ? -1 : !hit;
    }
    PyObject *a = triple(ax, ay, az);
    PyObject *b = a ? triple(bx, by, bz) : NULL;
    if (!b) { Py_XDECREF(a); return -1; }
    PyObject *r = PyObject_CallFunctionObjArgs(c->segment_free, a, b, NULL);
    Py_DECREF(a);
    Py_DECREF(b);
    if (!r) return -1;
    int ok = PyObject_IsTrue(r);
    Py_DECREF(r);
    return ok;
}

/* 1 inside, 0 outside, -1 error */
static int inside(Ctx *c, double x, double y, double z) {
    if (c->inside) {
        PyObject *r = PyObject_CallFunction(c->inside, "ddd", x, y, z);
        if (!r) return -1;
        int ok = PyObject_IsTrue(r);
        Py_DECREF(r);
        return ok;
    }
    if (c->grid) {  /* ReachMap.contains_point */
        double fx = (x - c->ox) / c->res, fy = (y - c->oy) / c->res, fz = (z - c->oz) / c->res;
        if (!(0.0 <= fx && fx < (double)c->nx && 0.0 <= fy && fy < (double)c->ny && 0.0 <= fz && fz < (double)c->nz))
            return 0;
        return c->flat[((int64_t)fx * c->ny + (int64_t)fy) * c->nz + (int64_t)fz] != 0;
    }
    return 1;
}

/* --------------------------------------------------------------------------------------------- search() */
static PyObject *bytes_of(const void *p, int64_t nbytes) {
    return PyBytes_FromStringAndSize((const char *)p, (Py_ssize_t)nbytes);
}

static PyObject *search(PyObject *self, PyObject *args, PyObject *kwargs) {
    static char *kwlist[] = {"start", "goal", "step", "k", "goal_radius", "max_iterations", "rewire",
                             "stop_at_first", "extra_time_s", "t0", "deadline", "goal_vertex", "first_time",
                             "sample_n", "segment_free", "inside", "grid", "prims", "fallback", NULL};
    double sx, sy, sz, gx, gy, gz, step, goal_radius, extra_time_s, t0, deadline, first_time;
    int k, rewire, stop_at_first, goal_vertex;
    long long max_it;
    PyObject *sample_n, *segment_free, *inside_fn = Py_None, *grid = Py_None, *prims = Py_None, *fallback = Py_None;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "(ddd)(ddd)didLppdddpdOO|OOOO", kwlist, &sx, &sy, &sz, &gx, &gy,
                                     &gz, &step, &k, &goal_radius, &max_it, &rewire, &stop_at_first, &extra_time_s,
                                     &t0, &deadline, &goal_vertex, &first_time, &sample_n, &segment_free,
                                     &inside_fn, &grid, &prims, &fallback))
        return NULL;
    if (k < 1) {
        PyErr_Format(PyExc_ValueError, "k_nearest must be >= 1, got %d", k);
        return NULL;
    }
    if (max_it < 0) max_it = 0;

    Ctx ctx = {0};
    ctx.segment_free = segment_free;
    ctx.inside = inside_fn == Py_None ? NULL : inside_fn;
    if (prims != Py_None) {
        ctx.prims = (Prims *)PyCapsule_GetPointer(prims, "brrt.prims");
        if (!ctx.prims) return NULL;
        if (!PyCallable_Check(fallback)) {
            PyErr_SetString(PyExc_TypeError, "search: prims needs a callable fallback");
            return NULL;
        }
        ctx.fallback = fallback;
    }
    Py_buffer gridbuf = {0};
    int have_gridbuf = 0;
    if (!ctx.inside && grid != Py_None) {
        PyObject *flat;
        long long nx, ny, nz;
        if (!PyArg_ParseTuple(grid, "ddddLLLO", &ctx.ox, &ctx.oy, &ctx.oz, &ctx.res, &nx, &ny, &nz, &flat)) return NULL;
        if (PyObject_GetBuffer(flat, &gridbuf, PyBUF_SIMPLE) < 0) return NULL;
        have_gridbuf = 1;
        if (gridbuf.len < (Py_ssize_t)(nx * ny * nz)) {
            PyBuffer_Release(&gridbuf);
            PyErr_SetString(PyExc_ValueError, "grid: occupancy bytes shorter than nx * ny * nz");
            return NULL;
        }
        ctx.nx = nx; ctx.ny = ny; ctx.nz = nz;
        ctx.flat = (const unsigned char *)gridbuf.buf;
        ctx.grid = 1;
    }

    Tree t = {0};
    t.maxcap = (int64_t)max_it + 2;
    PyObject *block = NULL;          /* the current sample block (kept alive while its buffer is read) */
    Py_buffer sbuf = {0};
    int have_sbuf = 0;
    const double *S = NULL;
    int64_t goal_idx = -1, first_n = 0, first_it = 0;
    int have_first = goal_vertex ? 1 : 0;
    double first_at = goal_vertex ? first_time : NAN;
    int64_t it = 0;
    int reason = 0;  /* 0 iteration budget, 1 time limit, 2 stopped at the first path */
    int err = 0;
    /* per neighbour slot (k nearest, plus the nearest vertex when it is not among them) */
    int64_t *nb = malloc((size_t)(k + 1) * sizeof(int64_t));
    double *Dl = malloc((size_t)(k + 1) * sizeof(double));
    double *cc = malloc((size_t)(k + 1) * sizeof(double));    /* candidate costs, sorted */
    double *kbest = malloc((size_t)(k + 1) * sizeof(double)); /* k_nearest's scratch */
    int *order = malloc((size_t)(k + 1) * sizeof(int));
    signed char *known = malloc((size_t)(k + 1));            /* -1 unknown, 0 blocked, 1 free */
    if (!nb || !Dl || !cc || !kbest || !order || !known) { PyErr_NoMemory(); goto fail; }

    if (tree_grow(&t, t.maxcap < 1024 ? t.maxcap : 1024) < 0) { PyErr_NoMemory(); goto fail; }
    tree_add(&t, sx, sy, sz, -1, 0.0);
    if (goal_vertex) {
        double ex = gx - sx, ey = gy - sy, ez = gz - sz;
        goal_idx = tree_add(&t, gx, gy, gz, 0, sqrt(ex * ex + ey * ey + ez * ez));
        first_n = 2;
        first_it = 0;
    }

    while (it < max_it) {
        int64_t j = it % SAMPLE_BLOCK;
        if (j == 0) {
            if (have_sbuf) { PyBuffer_Release(&sbuf); have_sbuf = 0; }
            Py_XDECREF(block);
            int64_t m = max_it - it < SAMPLE_BLOCK ? max_it - it : SAMPLE_BLOCK;
            block = PyObject_CallFunction(sample_n, "L", (long long)m);
            if (!block) goto fail;
            if (PyObject_GetBuffer(block, &sbuf, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) goto fail;
            have_sbuf = 1;
            if (sbuf.len != (Py_ssize_t)(m * 3 * sizeof(double)) || !sbuf.format || strcmp(sbuf.format, "d") != 0) {
                PyErr_SetString(PyExc_ValueError, "sample_n: expected a C-contiguous float64 (n, 3) array");
                goto fail;
            }
            S = (const double *)sbuf.buf;
        }
        it++;
        if (now_s() > deadline) { it--; reason = 1; break; }
        double rx = S[3 * j], ry = S[3 * j + 1], rz = S[3 * j + 2];
        int nnb = 0;
        int64_t i_near;
        double nx, ny, nz;
        if (t.n <= k) {
            i_near = nearest(&t, rx, ry, rz);
        } else {
            nnb = k_nearest(&t, rx, ry, rz, k, nb, kbest);  /* the sample's k nearest; the first is the nearest */
            i_near = nb[0];
        }
        double px = t.P[3 * i_near], py = t.P[3 * i_near + 1], pz = t.P[3 * i_near + 2];
        double dx = rx - px, dy = ry - py, dz = rz - pz;
        double d = sqrt(dx * dx + dy * dy + dz * dz);
        if (d <= TINY) continue;
        if (d > step) {
            double f = step / d;
            nx = px + dx * f; ny = py + dy * f; nz = pz + dz * f;
            int in = inside(&ctx, nx, ny, nz);
            if (in < 0) goto fail;
            if (!in) continue;
            nnb = k_nearest(&t, nx, ny, nz, k, nb, kbest);
        } else {
            nx = rx; ny = ry; nz = rz;
            int in = inside(&ctx, nx, ny, nz);
            if (in < 0) goto fail;
            if (!in) continue;
            if (t.n <= k) nnb = k_nearest(&t, nx, ny, nz, k, nb, kbest);
            /* else: nb already holds the sample's neighbours */
        }
        int has_near = 0;
        for (int q = 0; q < nnb; q++) if (nb[q] == i_near) { has_near = 1; break; }
        if (!has_near) nb[nnb++] = i_near;
        double dmin = INFINITY;
        int q_near = 0;
        for (int q = 0; q < nnb; q++) {
            const double *Q = t.P + 3 * nb[q];
            double qx = Q[0] - nx, qy = Q[1] - ny, qz = Q[2] - nz;
            Dl[q] = sqrt(qx * qx + qy * qy + qz * qz);
            if (Dl[q] < dmin) dmin = Dl[q];
            if (nb[q] == i_near) q_near = q;
            known[q] = -1;
        }
        if (dmin <= TINY) continue;  /* already a vertex */
        int ok = seg_free(&ctx, px, py, pz, nx, ny, nz);
        if (ok < 0) goto fail;
        if (!ok) continue;
        known[q_near] = 1;
        int64_t best = i_near;
        double c_new = t.cost[i_near] + Dl[q_near];
        if (nnb > 1) {  /* candidates cheaper than the nearest, in (cost, index) order, until one is free */
            for (int q = 0; q < nnb; q++) {
                double c = t.cost[nb[q]] + Dl[q];
                int p = q;
                while (p > 0 && (cc[p - 1] > c || (cc[p - 1] == c && nb[order[p - 1]] > nb[q]))) {
                    cc[p] = cc[p - 1]; order[p] = order[p - 1]; p--;
                }
                cc[p] = c; order[p] = q;
            }
            for (int p = 0; p < nnb; p++) {
                int q = order[p];
                if (nb[q] == i_near || cc[p] >= c_new) break;
                const double *Q = t.P + 3 * nb[q];
                int f = seg_free(&ctx, Q[0], Q[1], Q[2], nx, ny, nz);
                if (f < 0) goto fail;
                known[q] = (signed char)f;
                if (f) { best = nb[q]; c_new = cc[p]; break; }
            }
        }
        int64_t nw = tree_add(&t, nx, ny, nz, best, c_new);
        if (nw < 0) { if (nw == -1) PyErr_NoMemory(); else PyErr_SetString(PyExc_IndexError, "tree is full"); goto fail; }
        if (rewire) {
            for (int q = 0; q < nnb; q++) {
                int64_t m = nb[q];
                if (m != best && c_new + Dl[q] < t.cost[m] - TINY) {
                    int f = known[q];
                    if (f < 0) {
                        const double *Q = t.P + 3 * m;
                        f = seg_free(&ctx, Q[0], Q[1], Q[2], nx, ny, nz);
                        if (f < 0) goto fail;
                    }
                    if (f) tree_reparent(&t, m, nw, c_new + Dl[q]);
                }
            }
        }
        double ex = nx - gx, ey = ny - gy, ez = nz - gz;
        double dg = sqrt(ex * ex + ey * ey + ez * ez);
        if (dg <= goal_radius) {
            if (dg <= TINY) {
                if (goal_idx < 0) goal_idx = nw;
            } else if (goal_idx < 0) {
                int f = seg_free(&ctx, nx, ny, nz, gx, gy, gz);
                if (f < 0) goto fail;
                if (f) {
                    goal_idx = tree_add(&t, gx, gy, gz, nw, c_new + dg);
                    if (goal_idx < 0) {
                        if (goal_idx == -1) PyErr_NoMemory(); else PyErr_SetString(PyExc_IndexError, "tree is full");
                        goto fail;
                    }
                }
            } else if (c_new + dg < t.cost[goal_idx] - TINY) {
                int f = seg_free(&ctx, nx, ny, nz, gx, gy, gz);
                if (f < 0) goto fail;
                if (f) tree_reparent(&t, goal_idx, nw, c_new + dg);
            }
        }
        if (goal_idx >= 0 && !have_first) {
            double now = now_s();
            have_first = 1;
            first_at = now - t0;
            first_n = t.n;
            first_it = it;
            if (extra_time_s > 0.0) {
                if (now + extra_time_s < deadline) deadline = now + extra_time_s;
            } else if (stop_at_first) {
                reason = 2;
                break;
            }
        }
    }
    goto done;

fail:
    err = 1;
done:
    if (have_sbuf) PyBuffer_Release(&sbuf);
    Py_XDECREF(block);
    if (have_gridbuf) PyBuffer_Release(&gridbuf);
    free(nb); free(Dl); free(cc); free(kbest); free(order); free(known);
    if (err) { tree_free(&t); return NULL; }
    PyObject *pts = bytes_of(t.P, t.n * 3 * (int64_t)sizeof(double));
    PyObject *par = bytes_of(t.parent, t.n * (int64_t)sizeof(int64_t));
    PyObject *cst = bytes_of(t.cost, t.n * (int64_t)sizeof(double));
    int64_t n = t.n;
    tree_free(&t);
    if (!pts || !par || !cst) { Py_XDECREF(pts); Py_XDECREF(par); Py_XDECREF(cst); return NULL; }
    return Py_BuildValue("{s:L,s:i,s:L,s:d,s:L,s:L,s:L,s:N,s:N,s:N,s:L,s:L}", "iterations", (long long)it, "reason", reason,
                         "goal_index", (long long)goal_idx, "first_time", first_at, "first_tree_size",
                         (long long)first_n, "first_iterations", (long long)first_it, "n", (long long)n, "points",
                         pts, "parents", par, "costs", cst, "n_checks", (long long)ctx.n_checks, "n_narrow",
                         (long long)ctx.n_narrow);
}

static PyMethodDef methods[] = {
    {"search", (PyCFunction)(void (*)(void))search, METH_VARARGS | METH_KEYWORDS,
     "search(start, goal, step, k, goal_radius, max_iterations, rewire, stop_at_first, extra_time_s, t0, deadline,\n"
     "       goal_vertex, first_time, sample_n, segment_free, inside=None, grid=None) -> dict\n\n"
     "The RRT* loop (see brrt.planning.rrt_star). Returns iterations, reason (0 iteration budget, 1 time limit,\n"
     "2 stopped at the first path), goal_index, first_time (s after t0, NaN if none), first_tree_size,\n"
     "first_iterations, n and the tree as bytes: points (n x 3 float64), parents (int64), costs (float64)."},
    {"prims", make_prims, METH_VARARGS,
     "prims(r, boxes, prims, meshes) -> capsule: a SceneChecker's obstacles for the native narrow phase."},
    {"prims_segment", prims_segment, METH_VARARGS,
     "prims_segment(prims, ax, ay, az, bx, by, bz) -> (code, narrow, undecided): 0 free, 1 hit, 2 ask fcl about\n"
     "the obstacles in undecided."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_rrtcore", "The compiled RRT* loop of brrt.planning.", -1,
                                    methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__rrtcore(void) { return PyModule_Create(&module); }
