/* Exact geodesic distances from one vertex of a triangle mesh, by triangle-oriented window
 * propagation (pgse_torch/exact.py is the Python side: it builds the topology arrays below and
 * documents the algorithm). Written from the rules of Qin, Han, Yu, Yu and Zhang, "Fast and exact
 * discrete geodesic computation based on triangle-oriented wavefront propagation" (SIGGRAPH
 * 2016), in this file's own frames.
 *
 * A window is an interval [b0, b1] of an edge lit by straight lines from one source image (sx, sy)
 * at distance sigma, in the edge's frame: origin at the edge's first vertex ev[0], x toward ev[1],
 * the face the light enters at y > 0 (so sy < 0). Windows are kept in lists, one per (edge, side):
 * the windows on the edge that light the face on that side. Vertices are settled from a heap in
 * order of their current distance; settling one pushes the lists around it into a FIFO, and each
 * list is propagated across its face as a whole (vpropagate):
 *   1. a window is dropped where, at one of its ends, the path along the edge from the edge's far
 *      vertex is shorter (the difference of the two is monotone along the edge, so the whole
 *      window is then beaten, and so is everything it lights beyond);
 *   2. the list's best path to the face's third vertex C crosses the edge at sp: a window wholly
 *      left of sp lights only the edge (ev[0], C), one wholly right of it only (C, ev[1]) (any
 *      path into the other part crosses the best path to C, which is no longer from the crossing
 *      on); C's distance is lowered by that path (a settled saddle or boundary vertex then lights
 *      its opposite edges again);
 *   3. the children go to the lists of the two other edges, which are propagated once one of
 *      their edge's vertices is settled.
 * Saddle and boundary vertices (and the source) are pseudo-sources: they light the edges opposite
 * them with windows of their own. No window is ever cut by another, so no interval arithmetic
 * beyond the rays' intersections: the distances agree with MMP's to rounding. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#define PGSE_EXPORT __declspec(dllexport)
#else
#define PGSE_EXPORT __attribute__((visibility("default")))
#endif

/* an empty module: the function below is called through ctypes */
static PyModuleDef geodesic_module = {PyModuleDef_HEAD_INIT, "_geodesic_native", NULL, -1, NULL};
PyMODINIT_FUNC PyInit__geodesic_native(void) { return PyModule_Create(&geodesic_module); }

/* the plain root: the mesh's coordinates are far from overflow, and glibc's hypot is slow */
static inline double dist2d(double x, double y) { return sqrt(x * x + y * y); }

/* Where the ray from S through (qx, 0) meets the line P + t (E), as t clamped to [0, 1]. */
static double ray_param(double sx, double sy, double qx, double px, double py, double ex, double ey) {
    double dx = qx - sx, dy = -sy;
    double den = dx * ey - dy * ex;
    if (den == 0.0) return 0.0;
    double t = ((px - sx) * dy - (py - sy) * dx) / den;
    return t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
}

typedef struct {
    double b0, b1, sx, sy, sigma;
    double xc;    /* propagate's scratch: where the line from the source image to C crosses the edge */
    int64_t next; /* the next window of its list (or of the free list) */
} Window;

typedef struct {
    double key;
    int64_t v;
} Entry;

enum { OUTSIDE = 0, FRONT = 1, INSIDE = 2 };

typedef struct {
    /* topology (see exact.py) */
    int64_t n, ne;
    const int64_t *ev;     /* (E, 2) edge vertices, ev[0] < ev[1] */
    const double *elen;    /* (E,) */
    const int64_t *eopp;   /* (E, 2) the third vertex of the face on each side, -1 where none */
    const double *ec;      /* (E, 2, 2) that vertex in the edge's frame (x, y > 0) */
    const int64_t *child;  /* (E, 2, 4) per side: edge (ev[0], C), its side away from this face, edge (C, ev[1]), its side */
    const int64_t *vptr;   /* (n + 1,) CSR over vertices of vopp */
    const int64_t *vopp;   /* (., 2) the edges opposite each vertex, with the side of the face holding it */
    const uint8_t *pseudo; /* (n,) saddle or boundary vertex */
    /* state */
    double *d;
    uint8_t *state;  /* OUTSIDE, FRONT (a neighbour settled), INSIDE (settled) */
    int64_t *head;   /* (2E) each list's first window, -1: empty */
    uint8_t *queued; /* (2E) the list is in the FIFO */
    int64_t *fifo;   /* a ring of 2E list ids */
    int64_t fhead, fcount;
    Window *win;
    int64_t nwin, capwin, freewin, made;
    Entry *heap;
    int64_t nheap, capheap;
    int failed;
} Solver;

/* Room for one more element in the growing array *items of *cap elements of `size` bytes, of
 * which `used` are taken (doubled when full, `first` elements at first); 0 where memory ran out. */
static int grow(void **items, int64_t *cap, int64_t used, size_t size, int64_t first) {
    if (used < *cap) return 1;
    int64_t n = *cap ? 2 * *cap : first;
    void *p = realloc(*items, (size_t)n * size);
    if (!p) return 0;
    *items = p;
    *cap = n;
    return 1;
}

static void heap_push(Solver *s, double key, int64_t v) {
    if (!grow((void **)&s->heap, &s->capheap, s->nheap, sizeof(Entry), 1024)) {
        s->failed = 1;
        return;
    }
    Entry *h = s->heap;
    int64_t i = s->nheap++;
    while (i > 0) {
        int64_t p = (i - 1) >> 1;
        if (h[p].key < key || (h[p].key == key && h[p].v < v)) break;
        h[i] = h[p];
        i = p;
    }
    h[i].key = key;
    h[i].v = v;
}

static Entry heap_pop(Solver *s) {
    Entry *h = s->heap, top = h[0], last = h[--s->nheap];
    int64_t i = 0, n = s->nheap;
    for (;;) {
        int64_t c = 2 * i + 1;
        if (c >= n) break;
        if (c + 1 < n && (h[c + 1].key < h[c].key || (h[c + 1].key == h[c].key && h[c + 1].v < h[c].v))) c++;
        if (last.key < h[c].key || (last.key == h[c].key && last.v < h[c].v)) break;
        h[i] = h[c];
        i = c;
    }
    if (n > 0) h[i] = last;
    return top;
}

static void free_window(Solver *s, int64_t w) {
    s->win[w].next = s->freewin;
    s->freewin = w;
}

static void add_window(Solver *s, int64_t list, double b0, double b1, double sx, double sy, double sigma) {
    if (!(b1 > b0)) return;
    int64_t w = s->freewin;
    if (w >= 0) {
        s->freewin = s->win[w].next;
    } else {
        if (!grow((void **)&s->win, &s->capwin, s->nwin, sizeof(Window), 4096)) {
            s->failed = 1;
            return;
        }
        w = s->nwin++;
    }
    Window *W = &s->win[w];
    W->b0 = b0;
    W->b1 = b1;
    W->sx = sx;
    W->sy = sy < -1e-300 ? sy : -1e-300;
    W->sigma = sigma;
    W->next = s->head[list];
    s->head[list] = w;
    s->made++;
}

static void push_list(Solver *s, int64_t list) {
    if (s->queued[list] || s->head[list] < 0) return;
    s->queued[list] = 1;
    int64_t at = s->fhead + s->fcount;
    if (at >= 2 * s->ne) at -= 2 * s->ne;
    s->fifo[at] = list;
    s->fcount++;
}

static void lower(Solver *s, int64_t v, double value) {
    if (value < s->d[v]) {
        s->d[v] = value;
        if (s->state[v] == OUTSIDE) s->state[v] = FRONT;
        heap_push(s, value, v);
    }
}

/* Vertex p (a pseudo-source) lights the edges opposite it, and its neighbours along its edges;
 * `traversed`: p was settled before, so the new lists are propagated where the wavefront passed. */
static void light_from_vertex(Solver *s, int64_t p, int traversed) {
    double dp = s->d[p];
    for (int64_t k = s->vptr[p]; k < s->vptr[p + 1]; k++) {
        int64_t e = s->vopp[2 * k], own = s->vopp[2 * k + 1];
        double L = s->elen[e], vx = s->ec[(2 * e + own) * 2], vy = s->ec[(2 * e + own) * 2 + 1];
        int64_t a = s->ev[2 * e], b = s->ev[2 * e + 1];
        lower(s, a, dp + dist2d(vx, vy));
        lower(s, b, dp + dist2d(L - vx, vy));
        int64_t enter = 1 - own;
        if (s->eopp[2 * e + enter] < 0) continue; /* a boundary edge: no face beyond to light */
        int64_t list = 2 * e + enter;
        add_window(s, list, 0.0, L, vx, -vy, dp);
        if (traversed && (s->state[a] != FRONT || s->state[b] != FRONT)) push_list(s, list);
    }
}

/* A child edge's frame seen from the face being crossed: the edge from vertex p (at P) to Q, the
 * face's third vertex at R; origin at the edge's first vertex, x toward its second, y away from R.
 * The same for every window of a list. */
typedef struct {
    double ox, oy, ux, uy, nx, ny, L;
    int forward;
    int64_t list; /* -1: a boundary edge (no face beyond) */
} Frame;

static void child_frame(const Solver *s, Frame *f, int64_t e2, int64_t side2, int64_t p, double Px, double Py,
                        double Qx, double Qy, double Rx, double Ry) {
    f->list = side2 < 0 ? -1 : 2 * e2 + side2;
    f->forward = s->ev[2 * e2] == p;
    f->ox = f->forward ? Px : Qx;
    f->oy = f->forward ? Py : Qy;
    double ux = f->forward ? Qx - Px : Px - Qx, uy = f->forward ? Qy - Py : Py - Qy;
    double len = dist2d(ux, uy);
    if (len > 0.0) {
        ux /= len;
        uy /= len;
    }
    double nx = -uy, ny = ux;
    if (nx * (Rx - f->ox) + ny * (Ry - f->oy) > 0.0) {
        nx = -nx;
        ny = -ny;
    }
    f->ux = ux;
    f->uy = uy;
    f->nx = nx;
    f->ny = ny;
    f->L = s->elen[e2];
}

/* the child of a window (source image (sx, sy), distance sigma) on the frame's edge, lit between
 * the parameters t0 <= t1 of P -> Q */
static void add_child(Solver *s, const Frame *f, double t0, double t1, double sx, double sy, double sigma) {
    if (f->list < 0) return;
    double csx = (sx - f->ox) * f->ux + (sy - f->oy) * f->uy, csy = (sx - f->ox) * f->nx + (sy - f->oy) * f->ny;
    double L = f->L;
    double x0 = f->forward ? t0 * L : (1.0 - t1) * L, x1 = f->forward ? t1 * L : (1.0 - t0) * L;
    if (x0 < 0.0) x0 = 0.0;
    if (x1 > L) x1 = L;
    add_window(s, f->list, x0, x1, csx, csy, sigma);
    int64_t e2 = f->list >> 1;
    if (s->state[s->ev[2 * e2]] == INSIDE || s->state[s->ev[2 * e2 + 1]] == INSIDE) push_list(s, f->list);
}

/* Propagate list (edge e, side) across its face (rules 1-3 of the header). */
static void propagate(Solver *s, int64_t list) {
    int64_t e = list >> 1, side = list & 1;
    int64_t c = s->eopp[2 * e + side];
    int64_t w = s->head[list];
    s->head[list] = -1;
    if (c < 0) { /* never made (windows only enter faces), but harmless */
        while (w >= 0) {
            int64_t next = s->win[w].next;
            free_window(s, w);
            w = next;
        }
        return;
    }
    double L = s->elen[e];
    int64_t v0 = s->ev[2 * e], v1 = s->ev[2 * e + 1];
    double cx = s->ec[(2 * e + side) * 2], cy = s->ec[(2 * e + side) * 2 + 1];
    double d0 = s->d[v0], d1 = s->d[v1];
    int64_t kept = -1;
    double best = INFINITY, sp = 0.0;
    while (w >= 0) { /* rule 1, and each window's best path to C */
        Window *W = &s->win[w];
        int64_t next = W->next;
        double sx = W->sx, sy = W->sy, sg = W->sigma;
        if (d0 + W->b1 < sg + dist2d(W->b1 - sx, sy) || d1 + (L - W->b0) < sg + dist2d(W->b0 - sx, sy)) {
            free_window(s, w);
        } else {
            double x = sx - sy * (cx - sx) / (cy - sy), dc; /* where the line S -> C crosses the edge */
            W->xc = x;
            if (x > W->b0 && x < W->b1) {
                dc = sg + dist2d(cx - sx, cy - sy);
            } else { /* bent at the window's nearer end */
                x = x <= W->b0 ? W->b0 : W->b1;
                dc = sg + dist2d(x - sx, sy) + dist2d(cx - x, cy);
            }
            if (dc < best) {
                best = dc;
                sp = x;
            }
            W->next = kept;
            kept = w;
        }
        w = next;
    }
    if (kept < 0) return;
    if (best < s->d[c]) { /* rule 2: C's distance */
        s->d[c] = best;
        if (s->state[c] != INSIDE) {
            s->state[c] = FRONT;
            heap_push(s, best, c);
        } else if (s->pseudo[c]) {
            light_from_vertex(s, c, 1);
        }
    }
    const int64_t *ch = s->child + (2 * e + side) * 4;
    Frame left, right;
    child_frame(s, &left, ch[0], ch[1], v0, 0.0, 0.0, cx, cy, L, 0.0);
    child_frame(s, &right, ch[2], ch[3], c, cx, cy, L, 0.0, 0.0, 0.0);
    for (w = kept; w >= 0;) { /* rules 2 and 3: the children */
        Window *W = &s->win[w];
        int64_t next = W->next;
        double b0 = W->b0, b1 = W->b1, sx = W->sx, sy = W->sy, sg = W->sigma, xc = W->xc;
        if (b0 < sp && xc > b0) { /* light on the edge (v0, C) */
            double t0 = ray_param(sx, sy, b0, 0.0, 0.0, cx, cy);
            double t1 = xc <= b1 ? 1.0 : ray_param(sx, sy, b1, 0.0, 0.0, cx, cy);
            add_child(s, &left, t0, t1, sx, sy, sg);
        }
        if (b1 > sp && xc < b1) { /* light on the edge (C, v1) */
            double t0 = xc >= b0 ? 0.0 : ray_param(sx, sy, b0, cx, cy, L - cx, -cy);
            double t1 = ray_param(sx, sy, b1, cx, cy, L - cx, -cy);
            add_child(s, &right, t0, t1, sx, sy, sg);
        }
        free_window(s, w);
        w = next;
    }
}

/* Distances from `source` into d (n,). Returns the number of windows made, or -1 where memory
 * ran out (d is then incomplete). */
PGSE_EXPORT int64_t pgse_geodesic_field(int64_t n, int64_t nedges, const int64_t *ev, const double *elen,
                                        const int64_t *eopp, const double *ec, const int64_t *child,
                                        const int64_t *vptr, const int64_t *vopp, const uint8_t *pseudo,
                                        int64_t source, double *d) {
    Solver s;
    memset(&s, 0, sizeof s);
    s.n = n;
    s.ne = nedges;
    s.ev = ev;
    s.elen = elen;
    s.eopp = eopp;
    s.ec = ec;
    s.child = child;
    s.vptr = vptr;
    s.vopp = vopp;
    s.pseudo = pseudo;
    s.d = d;
    s.freewin = -1;
    s.state = (uint8_t *)calloc((size_t)n, 1);
    s.head = (int64_t *)malloc((size_t)(2 * nedges + 1) * sizeof(int64_t));
    s.queued = (uint8_t *)calloc((size_t)(2 * nedges + 1), 1);
    s.fifo = (int64_t *)malloc((size_t)(2 * nedges + 1) * sizeof(int64_t));
    if (!s.state || !s.head || !s.queued || !s.fifo) {
        free(s.state);
        free(s.head);
        free(s.queued);
        free(s.fifo);
        return -1;
    }
    for (int64_t i = 0; i < 2 * nedges; i++) s.head[i] = -1;
    for (int64_t i = 0; i < n; i++) d[i] = INFINITY;
    d[source] = 0.0;
    s.state[source] = INSIDE;
    light_from_vertex(&s, source, 0);
    while (s.nheap > 0 && !s.failed) {
        Entry top = heap_pop(&s);
        int64_t v = top.v;
        if (top.key != d[v]) continue; /* stale: lowered since */
        s.state[v] = INSIDE;
        for (int64_t k = vptr[v]; k < vptr[v + 1]; k++) { /* the neighbours join the wavefront */
            int64_t e = vopp[2 * k];
            if (s.state[ev[2 * e]] == OUTSIDE) s.state[ev[2 * e]] = FRONT;
            if (s.state[ev[2 * e + 1]] == OUTSIDE) s.state[ev[2 * e + 1]] = FRONT;
        }
        if (pseudo[v] && v != source) light_from_vertex(&s, v, 0);
        for (int64_t k = vptr[v]; k < vptr[v + 1]; k++) { /* the lists around v */
            int64_t e = vopp[2 * k], own = vopp[2 * k + 1];
            const int64_t *ch = child + (2 * e + own) * 4; /* v's own two edges in this face */
            push_list(&s, 2 * ch[0]);
            push_list(&s, 2 * ch[0] + 1);
            push_list(&s, 2 * ch[2]);
            push_list(&s, 2 * ch[2] + 1);
            int64_t beyond = eopp[2 * e + 1 - own];
            if (beyond < 0 || s.state[beyond] != OUTSIDE) {
                push_list(&s, 2 * e);
                push_list(&s, 2 * e + 1);
            }
        }
        while (s.fcount > 0 && !s.failed) {
            int64_t list = s.fifo[s.fhead];
            if (++s.fhead == 2 * nedges) s.fhead = 0;
            s.fcount--;
            s.queued[list] = 0;
            propagate(&s, list);
        }
    }
    int64_t made = s.failed ? -1 : s.made;
    free(s.state);
    free(s.head);
    free(s.queued);
    free(s.fifo);
    free(s.win);
    free(s.heap);
    return made;
}
