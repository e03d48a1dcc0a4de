/* Compiled loops for the per-pair tests of the graph build (issues 11 and 12), for the
 * plan search's per-arc steps on large graphs, and for the ray shooter's grid walk.
 *
 * Each function is the numpy code of synth.safety / synth.visibility / synth.transition /
 * synth.navigate / synth.raycast it names, written as a loop over (target, vertex), (side,
 * edge), (beam, vertex), (ray, segment) or arc pairs with the same floating-point expressions,
 * operand for operand, so the answers are the same bits (built with -ffp-contract=off: no
 * fused multiply-adds but front_rows' explicit ones, which are BLAS's). They are reached
 * through ctypes (synth._native), which falls back to the numpy code when this library was
 * not built; the tests compare the two. One exception to "the same expressions": the angular
 * bins of the side and sightline culls are over pseudo-angles (pseudo_angle) where numpy's
 * are in radians; they keep every pair that numpy's keep, so the answers are the same.
 *
 * Arrays are C-contiguous: points (n, 2) as x0 y0 x1 y1 ..., masks as one byte each.
 */
#include <Python.h>
#include <pythread.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef int64_t i64;

/* The helpers the bins' scans call per entry are inlined (10 % fewer instructions in
 * visible_rows on captured warehouse calls, valgrind); the rare fmod path of numpy's remainder
 * stays out of line. Inlining changes no rounding (no contraction: -ffp-contract=off). */
#if defined(__GNUC__)
#define HOT_INLINE static inline __attribute__((always_inline))
#define COLD static __attribute__((noinline, cold))
#else
#define HOT_INLINE static inline
#define COLD static
#endif

/* numpy's float remainder (np.mod): the sign of the divisor, +0.0 for an exact zero. */
COLD double py_mod(double a, double b)
{
    double m = fmod(a, b);
    if (m != 0.0) {
        if ((b < 0) != (m < 0))
            m += b;
    } else {
        m = copysign(0.0, b);
    }
    return m;
}

/* A pseudo-angle of the direction (x, y): in (-2, 2], increasing with atan2(y, x) (-2, 0, 2 at
 * -pi, 0, pi), plus 2 (mod 4) for the opposite direction, so line directions are it mod 2. Its
 * derivative in the angle lies in [1/2, 1] (1 / (|cos| + |sin|)^2), so directions more than
 * d apart in it are more than d apart in angle: the angular bins below (band widths and
 * the wide-arc threshold as in radians) keep every pair that bins in radians would, for a
 * division in place of an arctangent. (0, 0) is 0. */
HOT_INLINE double pseudo_angle(double y, double x)
{
    double s = fabs(x) + fabs(y);
    if (!(s > 0))
        return 0.0;
    double p = y / s;
    return x >= 0 ? p : (y >= 0 ? 2.0 - p : -2.0 - p);
}

/* py_mod(a, 2.0) without fmod where the answer is plain: for |a| < 2 fmod(a, 2) is a itself,
 * so the remainder is a (a >= 0; +0.0 for a zero) or a + 2 (a < 0), the very operations
 * py_mod does then. The angular bins call it hundreds of millions of times. */
HOT_INLINE double py_mod_2(double a)
{
    if (a > 0 && a < 2.0)
        return a;
    if (a < 0 && a > -2.0)
        return a + 2.0;
    if (a == 0)
        return 0.0;
    return py_mod(a, 2.0);
}

/* |(x, y)| for the culls by distance (their margins are 1e-9 relative, far above this
 * form's few ulps), hypot's only where the squares overflow or underflow. */
static double cull_norm(double x, double y)
{
    double d = sqrt(x * x + y * y);
    return (d < 1e150 && d > 1e-150) ? d : hypot(x, y);
}

static double dmin(double a, double b) { return a < b ? a : b; }
/* The same double, bit for bit (a -0.0 is not a 0.0). */
static int same_bits(double a, double b) { return a == b && signbit(a) == signbit(b); }
static double dmax(double a, double b) { return a > b ? a : b; }

/* Comparisons with hypot(a, b) that call it only when its bounds do not settle them: libm's
 * hypot is faithfully rounded, so m = max(|a|, |b|) <= hypot(a, b) <= sqrt(2) m < fl(1.5 m)
 * (m finite), and rounding is monotone, so every answer is the one the full call gives, bit
 * for bit; glibc's hypot took a twelfth of the warehouse's one-worker build (py-spy), almost
 * all of it in comparisons far from their threshold. */
/* max(|a|, |b|), or -1 where the bounds do not hold (a NaN, or beyond 1e300, where 1.5 m
 * could overflow): the callers then call hypot. */
static double hypot_floor(double a, double b)
{
    double x = fabs(a), y = fabs(b);
    if (!(x <= 1e300 && y <= 1e300))
        return -1.0;
    return x > y ? x : y;
}

/* x > tol * hypot(a, b), as that expression computes it (tol > 0). */
static inline int gt_tol_hypot(double x, double tol, double a, double b)
{
    double m = hypot_floor(a, b);
    if (m >= 0) {
        if (x > tol * (1.5 * m))
            return 1;
        if (x <= tol * m)
            return 0;
    }
    return x > tol * hypot(a, b);
}

/* hypot(a, b) > tol, as that expression computes it. */
static inline int hypot_gt(double a, double b, double tol)
{
    return hypot_floor(a, b) > tol ? 1 : hypot(a, b) > tol;
}

/* hypot(a, b) <= tol, as that expression computes it. */
static inline int hypot_le(double a, double b, double tol)
{
    return hypot_floor(a, b) > tol ? 0 : hypot(a, b) <= tol;
}

/* ------------------------------------------------------------- front rows ------------ */

/* One row of front_rows: the piece p0 -> p1 (world); writes its clipped ends to j (4) and
 * returns whether it is kept (t_edge == e_s is tested by the callers). */
static inline int front_row(const double *p0, const double *p1, double ox, double oy,
                            double tx, double ty, double nx, double ny, double x_lo,
                            double x_hi, double tol, double *j)
{
    double rx = p0[0] - ox, ry = p0[1] - oy;
    double a0 = fma(rx, tx, ry * ty + 0.0), a1 = fma(rx, nx, ry * ny + 0.0);
    rx = p1[0] - ox;
    ry = p1[1] - oy;
    double b0 = fma(rx, tx, ry * ty + 0.0), b1 = fma(rx, nx, ry * ny + 0.0);
    /* Only the part above s's line can be reached: cut there, as the numpy form does
     * (first the start, then the end: at most one of them is below). */
    if (a1 < 0 && b1 > 0) {
        double w = a1 / (a1 - b1);
        a0 = a0 + w * (b0 - a0);
        a1 = 0.0;
    }
    if (b1 < 0 && a1 > 0) {
        double w = b1 / (b1 - a1);
        b0 = b0 + w * (a0 - b0);
        b1 = 0.0;
    }
    if (!(a1 > tol || b1 > tol))
        return 0;
    double djx = b0 - a0, djy = b1 - a1;
    double gs0 = djx * (0.0 - a1) - djy * (x_lo - a0);
    double gs1 = djx * (0.0 - a1) - djy * (x_hi - a0);
    /* np.maximum propagates a NaN, which then compares False */
    double g = (gs0 != gs0 || gs1 != gs1) ? NAN : dmax(gs0, gs1);
    /* g > tol * lj and lj > tol, lj = hypot(djx, djy) */
    if (!gt_tol_hypot(g, tol, djx, djy) || !hypot_gt(djx, djy, tol))
        return 0;
    j[0] = a0;
    j[1] = a1;
    j[2] = b0;
    j[3] = b1;
    return 1;
}

/* synth.safety._arcs_from's first steps, row by row (its numpy form is _front_numpy): the
 * target piece P0[r] -> P1[r] (world) in the source's frame (origin o, axes t and nrm),
 * clipped to the part above s's line, kept when it rises above that line (beyond tol), s lies
 * on its free side, it is not on s's edge and not degenerate. The frame's coordinates are
 * fma(rx, tx, ry * ty + 0.0), explicitly fused: what numpy's ``rel @ t`` (OpenBLAS's dgemv on
 * x86-64 with FMA: a sum from +0.0, so an exact zero is +0.0) gives, bit for bit, which the
 * numpy form uses; every other expression is the numpy form's, unfused. Writes the kept rows
 * (T, ascending) and their clipped ends (j0, j1: (count, 2)); returns how many. */
i64 front_rows(i64 n, const double *P0, const double *P1, double ox, double oy, double tx,
               double ty, double nx, double ny, const double *x_lo, const double *x_hi,
               const i64 *t_edge, i64 e_s, double tol, i64 *T, double *j0, double *j1)
{
    i64 cnt = 0;
    for (i64 r = 0; r < n; r++) {
        double j[4];
        if (t_edge[r] == e_s
            || !front_row(P0 + 2 * r, P1 + 2 * r, ox, oy, tx, ty, nx, ny, x_lo[r], x_hi[r],
                          tol, j))
            continue;
        T[cnt] = r;
        j0[2 * cnt] = j[0];
        j0[2 * cnt + 1] = j[1];
        j1[2 * cnt] = j[2];
        j1[2 * cnt + 1] = j[3];
        cnt++;
    }
    return cnt;
}

/* synth.safety._near_edges: per source g (its tested rows tt[g] .. tt[g + 1] - 1, whose
 * source piece is [xl[tt[g]], xh[tt[g]]]) the edges reaching above s's line (up) whose box
 * (ex0, ex1, ey0) meets the box of the source's hulls widened by m, never s's own edge e_s,
 * into per (ng x ne); their union into esel (ascending); returns its length. */
i64 near_groups(i64 ng, const i64 *tt, const double *tj0, const double *tj1, const double *xl,
                const double *xh, i64 ne, const uint8_t *up, const double *ex0,
                const double *ex1, const double *ey0, i64 e_s, double m, uint8_t *per,
                i64 *esel)
{
    for (i64 g = 0; g < ng; g++) {
        uint8_t *row = per + g * ne;
        i64 a = tt[g], b = tt[g + 1];
        if (a == b) {
            memset(row, 0, ne);
            continue;
        }
        double lo0 = tj0[2 * a], lo1 = tj1[2 * a], hi0 = lo0, hi1 = lo1;
        double y0 = tj0[2 * a + 1], y1 = tj1[2 * a + 1];
        for (i64 r = a + 1; r < b; r++) {
            lo0 = dmin(lo0, tj0[2 * r]);
            hi0 = dmax(hi0, tj0[2 * r]);
            lo1 = dmin(lo1, tj1[2 * r]);
            hi1 = dmax(hi1, tj1[2 * r]);
            y0 = dmax(y0, tj0[2 * r + 1]);
            y1 = dmax(y1, tj1[2 * r + 1]);
        }
        double bx0 = dmin(dmin(xl[a], lo0), lo1) - m;
        double bx1 = dmax(dmax(xh[a], hi0), hi1) + m;
        double by1 = dmax(y0, y1) + m;
        for (i64 e = 0; e < ne; e++)
            row[e] = up[e] && ex1[e] >= bx0 && ex0[e] <= bx1 && ey0[e] <= by1;
        if (e_s >= 0 && e_s < ne)
            row[e_s] = 0;
    }
    i64 cnt = 0;
    for (i64 e = 0; e < ne; e++) {
        uint8_t any = 0;
        for (i64 g = 0; g < ng && !any; g++)
            any = per[g * ne + e];
        if (any)
            esel[cnt++] = e;
    }
    return cnt;
}

/* Each tested row's mask over the union esel (ns long) of its source's row of per: the first
 * row of a source gathered, the others copies of it. */
void fill_allowed(i64 ng, const i64 *tt, i64 ne, const uint8_t *per, i64 ns, const i64 *esel,
                  uint8_t *al)
{
    for (i64 g = 0; g < ng; g++) {
        const uint8_t *row = per + g * ne;
        i64 a = tt[g], b = tt[g + 1];
        if (a == b)
            continue;
        uint8_t *first = al + a * ns;
        for (i64 q = 0; q < ns; q++)
            first[q] = row[esel[q]];
        for (i64 r = a + 1; r < b; r++)
            memcpy(al + r * ns, first, ns);
    }
}

/* ------------------------------------------------------------------ blockers ------------ */

/* synth.safety._blockers_pairs for one vertex (wx, wy) and one target row; lj is
 * hypot(c - a, d - b), the row's, computed once a row. */
static int blocker_pair(double wx, double wy, double x_lo, double x_hi, double a, double b,
                        double c, double d, double lj, double tol)
{
    double dx = c - a, dy = d - b;
    double gw = (dx * (wy - b) - dy * (wx - a)) / lj;
    if (!((wy > tol) && (gw > tol)))
        return 0;
    /* D(p, q) = (qx - px) * (wy - py) - (qy - py) * (wx - px), with py = 0 on the source. */
#define D(px, py, qx, qy) (((qx) - (px)) * (wy - (py)) - ((qy) - (py)) * (wx - (px)))
    double s1j0 = D(x_hi, 0.0, a, b);
    double s0j0 = D(x_lo, 0.0, a, b);
    double j0j1 = D(a, b, c, d);
    double s0j1 = D(x_lo, 0.0, c, d);
    double s1j1 = D(x_hi, 0.0, c, d);
#undef D
    double e = tol * tol;
#define NEG3(u, v, w) (((u) < -e) || ((v) < -e) || ((w) < -e))
#define POS3(u, v, w) (((u) > e) || ((v) > e) || ((w) > e))
#define TRI(u, v, w) (!(NEG3(u, v, w) && POS3(u, v, w)))
    /* tri(1, u, v): the constant 1 is negative never, positive when 1 > e. */
#define TRI1(u, v) (1.0 > e ? !(((u) < -e) || ((v) < -e)) \
                            : !((((u) < -e) || ((v) < -e)) && (((u) > e) || ((v) > e))))
    double ms0j0 = -s0j0, ms0j1 = -s0j1, ms1j1 = -s1j1;
    return TRI1(s1j0, ms0j0) || TRI(s0j0, j0j1, ms0j1) || TRI1(s1j1, ms0j1)
           || TRI(s1j0, j0j1, ms1j1);
#undef NEG3
#undef POS3
#undef TRI
#undef TRI1
}

/* First index in sorted x[0:n] with x >= v (np.searchsorted side="left"). */
static i64 lower_bound(const double *x, i64 n, double v)
{
    i64 lo = 0, hi = n;
    while (lo < hi) {
        i64 mid = lo + (hi - lo) / 2;
        if (x[mid] < v)
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo;
}

/* A band's buckets for bucket_lower_bound: its x values s[0:n] (sorted, n > 0) cut into
 * BUCKETS equal spans; bk[0] = s[0], bk[1] = BUCKETS / the width (0 for a point), then per
 * bucket b the first index with s >= its left end (stored as a double). */
#define BUCKETS 16
static void band_buckets(const double *s, i64 n, double *bk)
{
    if (n <= 0) {
        bk[0] = bk[1] = 0.0;
        return;
    }
    double w = s[n - 1] - s[0];
    bk[0] = s[0];
    bk[1] = w > 0 ? BUCKETS / w : 0.0;
    for (i64 b = 0; b < BUCKETS; b++)
        bk[2 + b] = (double)lower_bound(s, n, s[0] + w * b / BUCKETS);
}

/* lower_bound(s, n, v) for n > 0: the bucket's first index is only a start, corrected by
 * scans (the answer is exact whatever the table holds; the table keeps the scans short). It
 * replaces a bisection per band and row, whose unpredictable branches were much of the
 * blocker cull's cost (a third of the mispredictions on captured warehouse calls, in
 * cachegrind's model; 0.7-0.85x the kernel's time in most alternating runs). */
static i64 bucket_lower_bound(const double *s, i64 n, double v, const double *bk)
{
    if (!(v > s[0]))
        return 0;
    double f = (v - bk[0]) * bk[1];
    i64 b = f < BUCKETS ? (f > 0 ? (i64)f : 0) : BUCKETS - 1;
    i64 t = (i64)bk[2 + b];
    while (t > 0 && s[t - 1] >= v)
        t--;
    while (t < n && s[t] < v)
        t++;
    return t;
}

static int cmp_i64(const void *a, const void *b)
{
    i64 x = *(const i64 *)a, y = *(const i64 *)b;
    return (x > y) - (x < y);
}

/* Sort a short run of ids ascending (insertion sort; qsort past a few dozen). */
static void sort_ids(i64 *v, i64 n)
{
    if (n > 32) {
        qsort(v, (size_t)n, sizeof(i64), cmp_i64);
        return;
    }
    for (i64 i = 1; i < n; i++) {
        i64 x = v[i], j = i - 1;
        while (j >= 0 && v[j] > x) {
            v[j + 1] = v[j];
            j--;
        }
        v[j + 1] = x;
    }
}

/* One target row's cull of blockers_boxed: its box (lo_x, hi_x, hi_y) and, where the hull is
 * well conditioned, its wedge (cots c0, c1 from the source's ends); lj is the target's length. */
typedef struct {
    double lo_x, hi_x, hi_y, lj, c0, c1;
    int wedge;
} RowCull;

static void row_cull(double xl, double xh, const double *j0, const double *j1, double m,
                     double far, RowCull *rc)
{
    double a = j0[0], b = j0[1], c = j1[0], d = j1[1];
    rc->lo_x = dmin(dmin(a, c), xl) - m;
    rc->hi_x = dmax(dmax(a, c), xh) + m;
    rc->hi_y = dmax(b, d) + m;
    rc->lj = hypot(c - a, d - b);
    /* The wedge where it is well conditioned: the distances beyond far, tested on squares
     * with a relative margin far above their rounding, so it is used only where hypot > far
     * holds too (skipping it keeps more pairs, each tested exactly). */
    double f2 = far * far * (1 + 1e-9);
#define FAR(x, y) ((x) * (x) + (y) * (y) > f2)
    rc->wedge = (dmin(b, d) > far) && (rc->lj > far) && FAR(a - xh, b) && FAR(a - xl, b)
                && FAR(c - xl, d) && FAR(c - xh, d);
#undef FAR
    rc->c0 = rc->c1 = 0.0;
    if (rc->wedge) {
        rc->c0 = dmin((a - xl) / b, (c - xl) / d);
        rc->c1 = dmax((a - xh) / b, (c - xh) / d);
    }
}

/* Rows of one blockers_boxed group at most. */
#define GROUP_ROWS 8

/* synth.safety._blocker_pairs after its bands are made: per target row, the vertices of each
 * band inside the row's box and wedge (the band's x order, entered by its buckets), tested
 * exactly. The (row, vertex) pairs that block go to pr, pc in row-major order (rows
 * ascending, each row's vertices ascending), at most cap of them; returns how many there are
 * (more than cap: the caller retries with room for them all), -1 when out of memory.
 *
 * A row keeps a vertex (x, y) when it lies in its box (x in [lo_x, hi_x], y <= hi_y) and,
 * where the row has a wedge, in the wedge at y (x in [xl + c0 y - m, xh + c1 y + m]); these
 * are the rows' own tests, which imply the band run _blocker_pairs bisects for (its wedge at
 * the band's ends [ya, yb], widened by the margin, holds the wedge at every y of the band:
 * min(c ya, c yb) <= c y there, and rounding is monotone). For finite inputs the kept
 * vertices, hence the pairs, are therefore the same.
 *
 * Consecutive rows of one source (x_lo, x_hi the same bits) and one group key (``key``, the
 * target's original edge; NULL: one key) share the band walk, GROUP_ROWS at most: per band
 * the walk takes a run that holds every row's blockers there, then each row tests the
 * vertices collected. The run starts at the least box start of the rows without a wedge,
 * or, if less, at the least box start of the wedge rows raised to the wedge of their least
 * slope c0 at the band's ends (a blocker lies above the line, y > tol >= 0, where c0 y
 * grows with c0, and min(c0 ya, c0 yb) <= c0 y in the band; rounding is monotone); the
 * same for its end. The walk costs the same for a group as for one row: pieces of one wall
 * seen from one source have nearly the same hull, and a run per row and band (for the rows'
 * own readings) cost more than the walk saved (warehouse: 10.9M rows in 1.8M groups). */
i64 blockers_boxed(i64 k, const double *x_lo, const double *x_hi, const double *j0,
                   const double *j1, const i64 *key, double tol, double m, double far,
                   const double *wx, const double *wy, i64 nb, const i64 *band_ptr,
                   const i64 *order, const double *sx, const double *ya, const double *yb,
                   i64 nw, i64 cap, i64 *pr, i64 *pc)
{
    i64 n_out = 0;
    double *bk = malloc((size_t)(nb > 0 ? nb : 1) * (BUCKETS + 2) * sizeof(double));
    i64 *cand = malloc((size_t)(nw > 0 ? nw : 1) * sizeof(i64));
    if (!bk || !cand) {
        free(bk);
        free(cand);
        return -1;
    }
    for (i64 q = 0; q < nb; q++)
        band_buckets(sx + band_ptr[q], band_ptr[q + 1] - band_ptr[q], bk + q * (BUCKETS + 2));
    RowCull rcs[GROUP_ROWS];
    for (i64 r0 = 0; r0 < k;) {
        double xl = x_lo[r0], xh = x_hi[r0];
        i64 r1 = r0 + 1;
        while (r1 < k && r1 - r0 < GROUP_ROWS && same_bits(x_lo[r1], xl)
               && same_bits(x_hi[r1], xh) && (!key || key[r1] == key[r0]))
            r1++;
        /* The group's bounds: box (least start, greatest end, greatest height), and for its
         * wedge rows their least box start and slope c0, greatest box end and slope c1; the
         * rows without a wedge keep their boxes (box_lo, box_hi). */
        double g_hi_y = -INFINITY, w_lo = INFINITY, w_hi = -INFINITY, box_lo = INFINITY,
               box_hi = -INFINITY, c0 = INFINITY, c1 = -INFINITY;
        int any_wedge = 0;
        for (i64 r = r0; r < r1; r++) {
            RowCull *rc = &rcs[r - r0];
            row_cull(xl, xh, j0 + 2 * r, j1 + 2 * r, m, far, rc);
            g_hi_y = dmax(g_hi_y, rc->hi_y);
            if (rc->wedge) {
                any_wedge = 1;
                w_lo = dmin(w_lo, rc->lo_x);
                w_hi = dmax(w_hi, rc->hi_x);
                c0 = dmin(c0, rc->c0);
                c1 = dmax(c1, rc->c1);
            } else {
                box_lo = dmin(box_lo, rc->lo_x);
                box_hi = dmax(box_hi, rc->hi_x);
            }
        }
        i64 nc = 0;
        for (i64 q = 0; q < nb; q++) {
            if (!(g_hi_y >= ya[q]))
                break;  /* the bands are by height: the rest start higher still */
            double lo = box_lo, hi = box_hi;
            if (any_wedge) {
                lo = dmin(lo, dmax(w_lo, xl + dmin(c0 * ya[q], c0 * yb[q]) - m));
                hi = dmax(hi, dmin(w_hi, xh + dmax(c1 * ya[q], c1 * yb[q]) + m));
            }
            i64 p0 = band_ptr[q], n = band_ptr[q + 1] - p0;
            const double *s = sx + p0;
            if (n == 0 || !(hi >= s[0]) || !(lo <= s[n - 1]))
                continue;   /* the band's vertices all lie left or right of every row's box */
            for (i64 t = bucket_lower_bound(s, n, lo, bk + q * (BUCKETS + 2));
                 t < n && s[t] <= hi; t++) {
                i64 v = order[p0 + t];
                if (wy[v] <= g_hi_y)
                    cand[nc++] = v;
            }
        }
        for (i64 r = r0; r < r1; r++) {
            const RowCull *rc = &rcs[r - r0];
            double a = j0[2 * r], b = j0[2 * r + 1], c = j1[2 * r], d = j1[2 * r + 1];
            i64 row0 = n_out;
            for (i64 u = 0; u < nc; u++) {
                i64 v = cand[u];
                double x = wx[v], y = wy[v];
                if (!(x >= rc->lo_x && x <= rc->hi_x && y <= rc->hi_y))
                    continue;
                /* The wedge at v's own height: a vertex outside it is outside the hull by
                 * more than the margin. */
                if (rc->wedge && (x < xl + rc->c0 * y - m || x > xh + rc->c1 * y + m))
                    continue;
                if (blocker_pair(x, y, xl, xh, a, b, c, d, rc->lj, tol)) {
                    if (n_out < cap) {
                        pr[n_out] = r;
                        pc[n_out] = v;
                    }
                    n_out++;
                }
            }
            if (n_out <= cap)   /* each vertex is in one band: the row's ids are distinct */
                sort_ids(pc + row0, n_out - row0);
        }
        r0 = r1;
    }
    free(bk);
    free(cand);
    return n_out;
}

/* ------------------------------------------------------------ candidates ------------ */

typedef struct {
    double r, l;
} RL;

static int cmp_rl_desc(const void *a, const void *b)
{
    double x = ((const RL *)a)->r, y = ((const RL *)b)->r;
    return (x < y) - (x > y);
}

/* Sort (r, l) pairs by r, largest first (the order among equal r does not matter below). */
static void sort_rl_desc(RL *v, i64 n)
{
    if (n > 32) {
        qsort(v, (size_t)n, sizeof(RL), cmp_rl_desc);
        return;
    }
    for (i64 i = 1; i < n; i++) {
        RL x = v[i];
        i64 j = i - 1;
        while (j >= 0 && v[j].r < x.r) {
            v[j + 1] = v[j];
            j--;
        }
        v[j + 1] = x;
    }
}

/* synth.safety._sides_of for (target, vertex) pairs, as candidates() reads it: side[p] is 0
 * (right), 1 (left) or 2 (free) for pair p of row pr[p] (target edge tedge[pr[p]]) and vertex
 * vsel[pc[p]], the source on edge src_edge; ring[e] is edge (and vertex) e's ring, off the
 * rings' first edges (numpy's integer remainder: the ring sizes are positive). */
void pair_sides(i64 np_, const i64 *pr, const i64 *pc, const i64 *tedge, const i64 *vsel,
                const i64 *ring, const i64 *off, i64 src_edge, int8_t *side)
{
    i64 ring_i = ring[src_edge], es = src_edge - off[ring_i];
    for (i64 p = 0; p < np_; p++) {
        i64 v = vsel[pc[p]], dj = tedge[pr[p]];
        i64 vr = ring[v];
        if (!(ring[dj] == ring_i && vr == ring_i)) {
            side[p] = 2;
            continue;
        }
        i64 N = off[vr + 1] - off[vr];
        i64 dw = ((v - off[vr] - es) % N + N) % N;
        i64 dj_ = ((dj - off[ring[dj]] - es) % N + N) % N;
        side[p] = (dw > 0 && dw <= dj_) ? 0 : 1;
    }
}

/* synth.safety._candidates once its pairs' sides are known (side 0 right, 1 left, 2 free),
 * on its pairs (pr ascending: rows in order): per target row the (R, hi0) candidate, then
 * per row the free blockers' (synth.safety._free_candidates: one per distinct r below R,
 * largest r first, c_hi the largest l of the free blockers with smaller r), each kept when
 * c_lo > c_hi; the rows' own candidates first, as synth.safety._gather orders them. ct, clo,
 * chi hold k + np_; rl and suf are scratch of np_. Returns how many candidates. */
i64 candidates(i64 k, const double *x_lo, const double *x_hi, const double *j0,
               const double *j1, double tol, i64 np_, const i64 *pr, const i64 *pc,
               const int8_t *side, const double *W, i64 *ct, double *clo, double *chi,
               RL *rl, double *suf)
{
    i64 nb = 0, nf = 0, p = 0;
    for (i64 q = 0; q < k; q++) {
        i64 p0 = p;
        while (p < np_ && pr[p] == q)
            p++;
        double xl = x_lo[q], xh = x_hi[q];
        double a = j0[2 * q], b = j0[2 * q + 1], c = j1[2 * q], d = j1[2 * q + 1];
        double rj = b > tol ? (a - xh) / b : (a > xh - tol ? INFINITY : -INFINITY);
        double lj = d > tol ? (c - xl) / d : (c < xl + tol ? -INFINITY : INFINITY);
        double Rb = INFINITY, Lb = -INFINITY;
        for (i64 t = p0; t < p; t++) {
            i64 v = pc[t];
            double wx = W[2 * v], wy = W[2 * v + 1];
            if (side[t] == 0)
                Rb = dmin(Rb, (wx - xh) / wy);
            else if (side[t] == 1)
                Lb = dmax(Lb, (wx - xl) / wy);
        }
        double R = dmin(rj, Rb), L = dmax(lj, Lb);
        double Hb = -INFINITY;
        i64 n = 0;
        for (i64 t = p0; t < p; t++) {
            if (side[t] != 2)
                continue;
            i64 v = pc[t];
            double wx = W[2 * v], wy = W[2 * v + 1];
            double r_w = (wx - xh) / wy, l_w = (wx - xl) / wy;
            if (r_w < R)
                Hb = dmax(Hb, l_w);
            rl[n].r = r_w;
            rl[n].l = l_w;
            n++;
        }
        double hi0 = dmax(L, Hb);
        if (R > hi0) {
            ct[nb] = q;
            clo[nb] = R;
            chi[nb] = hi0;
            nb++;
        }
        if (n == 0)
            continue;
        sort_rl_desc(rl, n);
        double acc = -INFINITY;              /* suf[i]: the largest l after place i */
        for (i64 i = n - 1; i >= 0; i--) {
            suf[i] = acc;
            acc = dmax(acc, rl[i].l);
        }
        for (i64 i = 0; i < n; i++) {
            if (i + 1 < n && rl[i + 1].r == rl[i].r)
                continue;                    /* the last of equal r has only smaller after */
            if (!(rl[i].r < R))
                continue;
            double hi = dmax(L, suf[i]);
            if (rl[i].r > hi) {
                ct[k + nf] = q;
                clo[k + nf] = rl[i].r;
                chi[k + nf] = hi;
                nf++;
            }
        }
    }
    memmove(ct + nb, ct + k, (size_t)nf * sizeof(i64));
    memmove(clo + nb, clo + k, (size_t)nf * sizeof(double));
    memmove(chi + nb, chi + k, (size_t)nf * sizeof(double));
    return nb + nf;
}

/* ------------------------------------------------------------ connecting sides ------------ */

/* synth.visibility._proper_strict for one (side, edge) pair that straddles the side's line. */
static void proper_strict(double d1, double d2, double ax, double ay, double bx, double by,
                          double P, double qx, double qy, double tol, int *proper, int *strict)
{
    double d3 = (bx - ax) * (0.0 - ay) - (by - ay) * (P - ax);
    double d4 = (bx - ax) * (qy - ay) - (by - ay) * (qx - ax);
    *proper = d3 * d4 < 0;
    if (!*proper) {
        *strict = 0;
        return;
    }
    /* > tol * hypot(qx - P, qy) and > tol * hypot(bx - ax, by - ay) */
    *strict = gt_tol_hypot(dmin(fabs(d1), fabs(d2)), tol, qx - P, qy)
              && gt_tol_hypot(dmin(fabs(d3), fabs(d4)), tol, bx - ax, by - ay);
}

/* One (side, edge) pair: straddle, crossing and strict crossing (0 when it does not straddle).
 * The cross products are synth.visibility._straddles' expressions. */
HOT_INLINE void side_edge(double P, double qx, double qy, double ax, double ay, double bx,
                      double by, double tol, int *proper, int *strict)
{
    double d1 = (qx - P) * ay - qy * (ax - P);
    double d2 = (qx - P) * by - qy * (bx - P);
    if (!(d1 * d2 < 0)) {
        *proper = *strict = 0;
        return;
    }
    proper_strict(d1, d2, ax, ay, bx, by, P, qx, qy, tol, proper, strict);
}

/* The angular bins of synth.visibility._band_pairs for one foot (fx, 0), over pseudo-angles
 * (pseudo_angle: every pair that the radians of _band_pairs keep is kept, a few more with
 * them, which the exact tests then clear): per edge its arc of line directions (lo, span,
 * wide), and the edges of each bin (CSR in ptr / ids; bin nb holds the wide edges), and each
 * edge's distance from the foot when bn->dist is allocated.
 * Buffers are the caller's: lo, span (ne), wide (ne), ptr (nb + 2), ids (grown by the caller
 * as *cap says). Returns 0, or -1 when out of memory. */
typedef struct {
    double *lo, *span;
    double *dist;   /* each edge's distance from the foot, or NULL: not kept */
    uint8_t *wide;
    i64 *b0, *nbin;
    i64 *ptr;
    i64 *ids;
    i64 cap;
    i64 *near;   /* near_edges' answer: at most one entry per edge */
} Bins;

static int make_bins(Bins *bn, double fx, i64 ne, const double *A, const double *B, i64 nb,
                     double band, double near)
{
    double w = 2.0 / nb;   /* bins over the pseudo-angles of line directions, [0, 2) */
    i64 total = 0;
    memset(bn->ptr, 0, (nb + 2) * sizeof(i64));
    double thb_prev = 0.0;
    for (i64 e = 0; e < ne; e++) {
        double ax = A[2 * e], ay = A[2 * e + 1], bx = B[2 * e], by = B[2 * e + 1];
        /* Edges of a chain come in order: an edge's start is the last one's end, whose
         * direction is known (the same inputs, the same bits). */
        double tha = (e > 0 && ax == B[2 * e - 2] && ay == B[2 * e - 1]) ? thb_prev
                                                                  : pseudo_angle(ay, ax - fx);
        double thb = pseudo_angle(by, bx - fx);
        thb_prev = thb;
        double dl = thb - tha;
        dl = dl > 2.0 ? dl - 4.0 : (dl < -2.0 ? dl + 4.0 : dl);
        double lo = py_mod_2(dl >= 0 ? tha : thb) - band;
        double span = fabs(dl) + 2 * band;
        i64 b0 = (i64)floor(lo / w);
        i64 nbin = (i64)floor((lo + span) / w) - b0 + 1;
        int wide = (fabs(dl) > 2.0 - 1e-6) || (nbin > nb / 4);
        if ((near > 0 && !wide) || bn->dist) {
            double ex = bx - ax, ey = by - ay;
            double ll = dmax(ex * ex + ey * ey, 1e-300);
            double t = ((fx - ax) * ex + (0.0 - ay) * ey) / ll;
            t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
            double d = cull_norm(ax + t * ex - fx, ay + t * ey);
            if (near > 0 && !wide)   /* an edge passing near the foot goes to every row */
                wide = d < near;
            if (bn->dist)
                bn->dist[e] = d;
        }
        bn->lo[e] = lo;
        bn->span[e] = span;
        bn->wide[e] = (uint8_t)wide;
        bn->b0[e] = b0;
        bn->nbin[e] = nbin;
        if (wide) {
            bn->ptr[nb + 1]++;
            total++;
        } else {
            for (i64 t = 0; t < nbin; t++) {
                i64 q = b0 + t;
                if (q < 0 || q >= nb)  /* rarely: the integer division is slow */
                    q = ((q % nb) + nb) % nb;
                bn->ptr[q + 1]++;
            }
            total += nbin;
        }
    }
    if (total > bn->cap) {
        i64 cap = total + total / 2 + 16;
        i64 *ids = realloc(bn->ids, cap * sizeof(i64));
        if (!ids)
            return -1;
        bn->ids = ids;
        bn->cap = cap;
    }
    for (i64 q = 0; q <= nb; q++)
        bn->ptr[q + 1] += bn->ptr[q];
    /* Fill with a running cursor per bin (ptr[q] moves up to ptr[q + 1], then is restored). */
    for (i64 e = 0; e < ne; e++) {
        if (bn->wide[e]) {
            bn->ids[bn->ptr[nb]++] = e;
        } else {
            for (i64 t = 0; t < bn->nbin[e]; t++) {
                i64 q = bn->b0[e] + t;
                if (q < 0 || q >= nb)  /* rarely: the integer division is slow */
                    q = ((q % nb) + nb) % nb;
                bn->ids[bn->ptr[q]++] = e;
            }
        }
    }
    for (i64 q = nb; q > 0; q--)
        bn->ptr[q] = bn->ptr[q - 1];
    bn->ptr[0] = 0;
    return 0;
}

static void free_bins(Bins *bn)
{
    free(bn->dist);
    free(bn->lo);
    free(bn->span);
    free(bn->wide);
    free(bn->b0);
    free(bn->nbin);
    free(bn->ptr);
    free(bn->ids);
    free(bn->near);
}

static int alloc_bins(Bins *bn, i64 ne, i64 nb, int with_dist)
{
    i64 n = ne > 0 ? ne : 1;
    bn->dist = with_dist ? malloc(n * sizeof(double)) : NULL;
    bn->lo = malloc(n * sizeof(double));
    bn->span = malloc(n * sizeof(double));
    bn->wide = malloc(n);
    bn->b0 = malloc(n * sizeof(i64));
    bn->nbin = malloc(n * sizeof(i64));
    bn->ptr = malloc((nb + 2) * sizeof(i64));
    bn->cap = 4 * n + 16;
    bn->ids = malloc(bn->cap * sizeof(i64));
    bn->near = malloc(n * sizeof(i64));
    if (!bn->lo || !bn->span || !bn->wide || !bn->b0 || !bn->nbin || !bn->ptr || !bn->ids
        || !bn->near || (with_dist && !bn->dist)) {
        free_bins(bn);
        return -1;
    }
    return 0;
}

/* The edges the bins hold for line direction phi (a pseudo-angle mod 2), as _band_pairs pairs
 * them (phi's own bin, then the wide ones, each kept where its arc of directions holds phi;
 * the pairs of _band_pairs' radians among them), less the row's own
 * edge, those ``al`` masks (NULL: none) and, when the bins have their edges' distances from
 * the foot, those farther than ``reach``, into bn->near; returns how many. An edge is in a
 * bin once at most, and the wide ones in no other bin, so there are at most ne. */
static i64 near_edges(Bins *bn, double phi, i64 nb, i64 own, const uint8_t *al, double reach)
{
    i64 own_bin = (i64)(phi / (2.0 / nb)), n = 0;
    if (own_bin < 0 || own_bin >= nb)   /* phi in [0, 2): at most a rounding past the end */
        own_bin %= nb;                  /* (the integer division is slow) */
    for (int part = 0; part < 2; part++) {
        i64 q = part == 0 ? own_bin : nb;
        for (i64 t = bn->ptr[q]; t < bn->ptr[q + 1]; t++) {
            i64 e = bn->ids[t];
            if (bn->dist && bn->dist[e] > reach)
                continue;
            if (!(py_mod_2(phi - bn->lo[e]) <= bn->span[e] || bn->wide[e]))
                continue;
            if (own == e || (al && !al[e]))
                continue;
            bn->near[n++] = e;
        }
    }
    return n;
}

/* The bins of the last few feet (of one edge set and band), kept for reuse: the calls of one
 * visible_rows share them, and a batch's sources often share a foot (one's end is the next
 * one's start). A foot is its value's bits (a -0.0 foot is not a 0.0 one). Sixteen hold
 * every foot of most batches (a few sources each), so that the separation test after the
 * crossing test finds its feet's bins made (with four, a tenth more instructions in
 * visible_rows on the coarse warehouse under callgrind: the bins were remade). */
#define FEET_KEPT 16
typedef struct {
    Bins bins[FEET_KEPT];
    double foot[FEET_KEPT];
    int made, next, used;
} Feet;

static void feet_free(Feet *f)
{
    for (int i = 0; i < f->made; i++)
        free_bins(&f->bins[i]);
    f->made = 0;
}


/* The bins of foot (P, 0): kept ones, or made in the oldest slot; NULL when out of memory. */
static Bins *foot_bins(Feet *f, double P, i64 ne, const double *A, const double *B, i64 nb,
                       double band)
{
    for (int i = 0; i < f->used; i++)
        if (same_bits(f->foot[i], P))
            return &f->bins[i];
    int i = f->next;
    if (i >= f->made) {   /* slots are allocated as they are first needed */
        if (alloc_bins(&f->bins[i], ne, nb, 1))
            return NULL;
        f->made++;
    }
    f->next = (f->next + 1) % FEET_KEPT;
    if (f->used < FEET_KEPT)
        f->used++;
    if (make_bins(&f->bins[i], P, ne, A, B, nb, band, 0.0)) {
        f->used = 0;   /* the slot's buffers may be part grown: keep none */
        return NULL;
    }
    f->foot[i] = P;
    return &f->bins[i];
}

/* sides() (below) on the rows ``rows`` (NULL: 0 .. k - 1) of the per-row inputs: answers by
 * place in ``rows`` (the bins depend on the foot alone, so a row's answer is the same in any
 * subset), with the feet's bins from ``feet`` (for these edges and band). */
static int sides_rows(int mode, i64 k, const i64 *rows, const double *x_lo_,
                      const double *x_hi_, const double *j0_, const double *j1_, i64 ne,
                      const double *A, const double *B, const i64 *own_,
                      const uint8_t *allowed_, double tol, double band, i64 nb,
                      uint8_t *blocked, uint8_t *touched, Feet *feet)
{
    Bins *bp = NULL;
    i64 n_sides = mode == 0 ? 2 * k : k;
    double fx_cur = 0.0;
    for (i64 s = 0; s < n_sides; s++) {
        i64 r = s < k ? s : s - k;
        i64 g = rows ? rows[r] : r;          /* the row's place in the per-row inputs */
        const double *x_lo = x_lo_ + g, *x_hi = x_hi_ + g, *j0 = j0_ + 2 * g, *j1 = j1_ + 2 * g;
        const i64 *own = own_ + g;
        const uint8_t *allowed = allowed_ ? allowed_ + g * ne : NULL;
        double P = s < k ? x_lo[0] : x_hi[0];
        const double *Q = s < k ? j1 : j0;
        double qx = Q[0], qy = Q[1];
        if (!bp || !same_bits(P, fx_cur)) {
            if (!(bp = foot_bins(feet, P, ne, A, B, nb, band)))
                return -1;
            fx_cur = P;
        }
        if (mode == 0 && blocked[r] && touched[r])
            continue;   /* nothing more to learn about this target */
        double phi = py_mod_2(pseudo_angle(qy, qx - P));
        /* An edge farther from the foot than the side is long, by a margin far above the
         * rounding of the crossing tests, cannot cross it: not tested. */
        double reach = cull_norm(qx - P, qy) * (1 + 1e-9) + 16 * tol;
        i64 n = near_edges(bp, phi, nb, own[0], allowed, reach);
        for (i64 t = 0; t < n; t++) {
            i64 e = bp->near[t];
            double ax = A[2 * e], ay = A[2 * e + 1], bx = B[2 * e], by = B[2 * e + 1];
            int pr, st;
            side_edge(P, qx, qy, ax, ay, bx, by, tol, &pr, &st);
            if (mode == 0) {
                if (pr)
                    touched[r] = 1;
                if (st)
                    blocked[r] = 1;
            } else if (st) {
                side_edge(x_hi[0], j0[0], j0[1], ax, ay, bx, by, tol, &pr, &st);
                if (st) {
                    blocked[r] = 1;
                    break;
                }
            }
        }
    }
    return 0;
}

/* synth.visibility._sides_crossed (mode 0) and _separated before its convexity mask (mode 1).
 *
 * Side row s < k runs from (x_lo[s], 0) to j1[s], side row k + s from (x_hi[s], 0) to j0[s].
 * Each side is tested against the edges its foot's angular bins hold for its direction (the
 * pairs of _band_pairs, band ``band``), less its target's own edge and those ``allowed``
 * (k, ne; NULL: all) masks. Mode 0: blocked[r] (some edge crosses a side of target r beyond
 * tol) and touched[r] (some edge crosses one). Mode 1: blocked[r] when some edge crosses side
 * r beyond tol and also side k + r (tested directly: such an edge is in that side's bins too).
 * Feet are grouped in runs of equal value, in side-row order, as _band_pairs groups them.
 * Returns 0, or -1 when out of memory. */
int sides(int mode, i64 k, const double *x_lo, const double *x_hi, const double *j0,
          const double *j1, i64 ne, const double *A, const double *B, const i64 *own,
          const uint8_t *allowed, double tol, double band, i64 nb, uint8_t *blocked,
          uint8_t *touched)
{
    Feet feet = {.made = 0};   /* slots are made as first needed */
    int rc = sides_rows(mode, k, NULL, x_lo, x_hi, j0, j1, ne, A, B, own, allowed, tol, band,
                        nb, blocked, touched, &feet);
    feet_free(&feet);
    return rc;
}

/* sightline() (below) with the sightlines per place r and the rows' own edges and masks at
 * ``rows[r]`` of ``own`` and ``allowed`` (rows NULL: at r). */
static int sightline_rows(i64 k, const i64 *rows, const double *px, const double *qx,
                          const double *qy, const double *L, const double *ux,
                          const double *uy, i64 ne, const double *A, const double *B,
                          const i64 *own, const uint8_t *allowed, double M, double band,
                          double near, i64 nb, uint8_t *sure)
{
    Bins bn;
    if (alloc_bins(&bn, ne, nb, 0))
        return -1;
    double fx_cur = 0.0;
    int have = 0;
    for (i64 r = 0; r < k; r++) {
        double P = px[r];
        if (!have || P != fx_cur) {
            if (make_bins(&bn, P, ne, A, B, nb, band, near)) {
                free_bins(&bn);
                return -1;
            }
            fx_cur = P;
            have = 1;
        }
        double phi = py_mod_2(pseudo_angle(qy[r], qx[r] - P));
        i64 g = rows ? rows[r] : r;
        i64 n = near_edges(&bn, phi, nb, own[g], allowed ? allowed + g * ne : NULL, 0.0);
        double u = ux[r], v = uy[r], Lm = L[r] + M;
        uint8_t ok_row = 1;
        for (i64 t = 0; t < n && ok_row; t++) {
            i64 e = bn.near[t];
            double Ax = A[2 * e], Ay = A[2 * e + 1], Bx = B[2 * e], By = B[2 * e + 1];
            double ax = Ax - P, ay = Ay, bx = Bx - P, by = By;
            double sa = u * ay - v * ax, sb = u * by - v * bx;
            double ta = u * ax + v * ay, tb = u * bx + v * by;
            if ((dmin(sa, sb) > M) || (dmax(sa, sb) < -M) || (dmax(ta, tb) < -M)
                || (dmin(ta, tb) > Lm))
                continue;
            double dx = Bx - Ax, dy = By - Ay;
            double le = hypot(dx, dy);
            double dp = (dx * (0.0 - Ay) - dy * (P - Ax)) / le;
            double dq = (dx * (qy[r] - Ay) - dy * (qx[r] - Ax)) / le;
            ok_row = (dmin(dp, dq) > M) || (dmax(dp, dq) < -M);
        }
        sure[r] = ok_row;
    }
    free_bins(&bn);
    return 0;
}

/* synth.visibility._sightline_clear after its sightlines are made: row r's sightline from
 * (px[r], 0) to (qx[r], qy[r]), of length L[r] and direction (ux[r], uy[r]), is tested against
 * the edges its foot's bins hold for its direction (band ``band``, and every edge passing
 * within ``near`` of the foot), less the target's own edge and those ``allowed`` masks: sure[r]
 * when each passes it by more than M (one of the sufficient tests). Returns 0 or -1. */
int sightline(i64 k, const double *px, const double *qx, const double *qy, const double *L,
              const double *ux, const double *uy, i64 ne, const double *A, const double *B,
              const i64 *own, const uint8_t *allowed, double M, double band, double near,
              i64 nb, uint8_t *sure)
{
    return sightline_rows(k, NULL, px, qx, qy, L, ux, uy, ne, A, B, own, allowed, M, band,
                          near, nb, sure);
}

/* synth.visibility.visible_targets up to its sampling, in one call: the rows without a pair
 * in ``pair_rows`` (no vertex in the hull) by _sides_crossed (sides mode 0: untouched is seen
 * and clear, blocked is hidden), then the others and the touched ones by each sightline
 * (f, g) of ``sight_f``, ``sight_g`` in turn (_sightline_clear: sure is seen), then, when
 * ``separate``, by _separated (sides mode 1 and the convexity mask: cut is hidden). Every
 * step reads the rows it tests through their indices, with the expressions of the numpy
 * steps on their gathered copies, so the answers are theirs (the sightlines' bins number
 * nb_sight: few rows share a sightline's foot, so its bins serve few queries, and fewer,
 * wider bins cost less to fill than they add to the scans). seen and clear (k, zeroed) are
 * filled; the rows left for the sampled test go to ``rest`` (ascending); returns how many,
 * or -1 when out of memory. */
i64 visible_rows(i64 k, const double *x_lo, const double *x_hi, const double *j0,
                 const double *j1, i64 ne, const double *A, const double *B, const i64 *own,
                 const uint8_t *allowed, i64 n_pairs, const i64 *pair_rows, double tol,
                 double side_band, i64 nb, i64 n_sight, const double *sight_f,
                 const double *sight_g, double M, double sight_band, double near,
                 i64 nb_sight, int separate, uint8_t *seen, uint8_t *clear, i64 *rest)
{
    uint8_t *todo = malloc(k > 0 ? k : 1), *b1 = calloc(k > 0 ? k : 1, 1),
            *b2 = calloc(k > 0 ? k : 1, 1);
    double *sl = malloc(6 * (k > 0 ? k : 1) * sizeof(double));
    Feet feet = {.made = 0};
    i64 n = -1;
    if (!todo || !b1 || !b2 || !sl)
        goto done;
    /* b1: whether a row has a vertex in its hull. */
    for (i64 p = 0; p < n_pairs; p++)
        b1[pair_rows[p]] = 1;
    n = 0;
    for (i64 r = 0; r < k; r++) {
        todo[r] = 1;
        if (!b1[r])
            rest[n++] = r;
    }
    if (n > 0) {
        memset(b1, 0, (size_t)n);
        if (sides_rows(0, n, rest, x_lo, x_hi, j0, j1, ne, A, B, own, allowed, tol, side_band,
                       nb, b1, b2, &feet)) {
            n = -1;
            goto done;
        }
        for (i64 q = 0; q < n; q++) {
            i64 r = rest[q];
            if (!b2[q])
                clear[r] = seen[r] = 1;
            if (!b2[q] || b1[q])
                todo[r] = 0;
        }
    }
    n = 0;
    for (i64 r = 0; r < k; r++)
        if (todo[r])
            rest[n++] = r;
    for (i64 s = 0; s < n_sight && n > 0; s++) {
        double f = sight_f[s], g = sight_g[s];
        double *px = sl, *qx = sl + n, *qy = sl + 2 * n, *L = sl + 3 * n, *ux = sl + 4 * n,
               *uy = sl + 5 * n;
        for (i64 q = 0; q < n; q++) {
            i64 r = rest[q];
            px[q] = x_lo[r] + f * (x_hi[r] - x_lo[r]);
            qx[q] = j0[2 * r] + g * (j1[2 * r] - j0[2 * r]);
            qy[q] = j0[2 * r + 1] + g * (j1[2 * r + 1] - j0[2 * r + 1]);
            L[q] = hypot(qx[q] - px[q], qy[q]);
            ux[q] = (qx[q] - px[q]) / L[q];
            uy[q] = qy[q] / L[q];
        }
        memset(b1, 1, (size_t)n);
        if (ne > 0 && sightline_rows(n, rest, px, qx, qy, L, ux, uy, ne, A, B, own, allowed, M,
                                     sight_band, near, nb_sight, b1)) {
            n = -1;
            goto done;
        }
        i64 m = 0;
        for (i64 q = 0; q < n; q++) {
            if (b1[q])
                seen[rest[q]] = 1;
            else
                rest[m++] = rest[q];
        }
        n = m;
    }
    if (separate && n > 0 && ne > 0) {
        memset(b1, 0, (size_t)n);
        memset(b2, 0, (size_t)n);
        if (sides_rows(1, n, rest, x_lo, x_hi, j0, j1, ne, A, B, own, allowed, tol, side_band,
                       nb, b1, b2, &feet)) {
            n = -1;
            goto done;
        }
        i64 m = 0;
        for (i64 q = 0; q < n; q++) {
            i64 r = rest[q];
            double a = j0[2 * r], b = j0[2 * r + 1], c = j1[2 * r], d = j1[2 * r + 1];
            double w = x_hi[r] - x_lo[r];
            int convex = (w * b > 0) && ((a - x_hi[r]) * d - b * (c - x_hi[r]) > 0)
                         && ((c - a) * (0.0 - b) - (d - b) * (x_lo[r] - a) > 0) && (d * w > 0);
            if (!(b1[q] && convex))
                rest[m++] = r;
        }
        n = m;
    }
done:
    feet_free(&feet);
    free(todo);
    free(b1);
    free(b2);
    free(sl);
    return n;
}

/* synth.visibility._convex of one row at height 0: s0 s1 j0 j1 turns left or goes straight at
 * every corner (its cross products, operand for operand, the zero heights included). */
static int convex_row(double xl, double xh, double a, double b, double c, double d)
{
    double zy = 0.0;
#define CROSS(ox, oy, px, py, qx, qy) \
    (((px) - (ox)) * ((qy) - (oy)) - ((py) - (oy)) * ((qx) - (ox)))
    int ok = (CROSS(xl, zy, xh, zy, a, b) >= 0) && (CROSS(xh, zy, a, b, c, d) >= 0)
             && (CROSS(a, b, c, d, xl, zy) >= 0) && (CROSS(c, d, xl, zy, xh, zy) >= 0);
#undef CROSS
    return ok;
}

/* synth.visibility._relevant_edges' mask: keep[r, e] unless edge e lies on or below the source's
 * line (both ends within tol), or strictly beyond j's line, or (a convex row) strictly outside
 * one of the connecting sides s1 -> j0, j1 -> s0; never the row's own edge, nor one ``allowed``
 * (k, ne; NULL: all) masks. The cross products are that function's ``side`` expressions. */
#define SIDE(px, py, qx, qy, wx, wy) (((qx) - (px)) * ((wy) - (py)) - ((qy) - (py)) * ((wx) - (px)))
/* Whether row r keeps edge e (relevant_edges' test). */
static int relevant_one(i64 r, i64 e, i64 ne, const double *A, const double *B, const i64 *own,
                        const double *x_lo, const double *x_hi, const double *j0,
                        const double *j1, int convex, double tol, const uint8_t *allowed)
{
    double a = j0[2 * r], b = j0[2 * r + 1], c = j1[2 * r], d = j1[2 * r + 1];
    double ax = A[2 * e], ay = A[2 * e + 1], bx = B[2 * e], by = B[2 * e + 1];
    int drop = (ay <= tol) && (by <= tol);
    drop = drop || ((SIDE(a, b, c, d, ax, ay) < 0) && (SIDE(a, b, c, d, bx, by) < 0));
    if (!drop && convex) {
        double xl = x_lo[r], xh = x_hi[r];
        int right = (SIDE(xh, 0.0, a, b, ax, ay) < 0) && (SIDE(xh, 0.0, a, b, bx, by) < 0);
        int left = (SIDE(c, d, xl, 0.0, ax, ay) < 0) && (SIDE(c, d, xl, 0.0, bx, by) < 0);
        drop = right || left;
    }
    return !(drop || own[r] == e || (allowed && !allowed[r * ne + e]));
}
#undef SIDE

/* Whether every point of box cb (x0 x1 y0 y1, then a bound on its coordinates' magnitudes)
 * has SIDE(p, q, w) < 0 as computed: the box's corner where the (affine) cross product is
 * largest lies below minus a margin of 1e-12 of its terms' size, where the rounding of either
 * evaluation is a few ulps of them. */
static int box_outside(double px, double py, double qx, double qy, const double *cb)
{
    double dx = qx - px, dy = qy - py;
    double wx = dy < 0 ? cb[1] : cb[0];   /* w's x enters with the factor -dy */
    double wy = dx > 0 ? cb[3] : cb[2];
    double side = dx * (wy - py) - dy * (wx - px);
    return side < -1e-12 * (fabs(dx) + fabs(dy)) * (cb[4] + fabs(px) + fabs(py));
}

/* Edges per box of relevant_edges' cull (consecutive edges: a ring's chains keep them near). */
#define REL_RUN 16

/* synth.visibility._relevant_edges' mask of kept edges: keep (k, ne), or, when keep is NULL,
 * its rows' kept edges as CSR (ptr, k + 1; ids, in edge order: np.nonzero's order) when they
 * number at most cap. Each row's convexity is convex_row's (_convex's expressions). Returns
 * how many are kept (CSR: more than cap means nothing written past cap; call again with that
 * capacity), -1 when out of memory. A run of REL_RUN consecutive edges whose box lies
 * strictly beyond j's line, or (a convex row) outside a connecting side, is dropped without
 * its edges' tests, each of which would drop it on that line (a row keeps a few of hundreds
 * of edges on the warehouse). */
i64 relevant_edges(i64 k, i64 ne, const double *A, const double *B, const i64 *own,
                   const double *x_lo, const double *x_hi, const double *j0, const double *j1,
                   double tol, const uint8_t *allowed, uint8_t *keep, i64 cap, i64 *ptr,
                   i64 *ids)
{
    i64 nr = (ne + REL_RUN - 1) / REL_RUN;
    double *cb = malloc((size_t)(nr > 0 ? nr : 1) * 5 * sizeof(double));
    if (!cb)
        return -1;
    for (i64 q = 0; q < nr; q++) {
        double *bx = cb + 5 * q;
        bx[0] = bx[2] = INFINITY;
        bx[1] = bx[3] = -INFINITY;
        int finite = 1;
        for (i64 e = q * REL_RUN; e < ne && e < (q + 1) * REL_RUN; e++) {
            finite = finite && isfinite(A[2 * e]) && isfinite(A[2 * e + 1])
                     && isfinite(B[2 * e]) && isfinite(B[2 * e + 1]);
            bx[0] = dmin(bx[0], dmin(A[2 * e], B[2 * e]));
            bx[1] = dmax(bx[1], dmax(A[2 * e], B[2 * e]));
            bx[2] = dmin(bx[2], dmin(A[2 * e + 1], B[2 * e + 1]));
            bx[3] = dmax(bx[3], dmax(A[2 * e + 1], B[2 * e + 1]));
        }
        bx[4] = dmax(dmax(fabs(bx[0]), fabs(bx[1])), dmax(fabs(bx[2]), fabs(bx[3])));
        if (!finite)   /* a run with a NaN or infinite end is never dropped whole */
            bx[0] = bx[2] = -INFINITY, bx[1] = bx[3] = bx[4] = INFINITY;
    }
    i64 n = 0;
    if (!keep)
        ptr[0] = 0;
    for (i64 r = 0; r < k; r++) {
        double a = j0[2 * r], b = j0[2 * r + 1], c = j1[2 * r], d = j1[2 * r + 1];
        int cv = convex_row(x_lo[r], x_hi[r], a, b, c, d);
        for (i64 q = 0; q < nr; q++) {
            i64 e0 = q * REL_RUN, e1 = e0 + REL_RUN < ne ? e0 + REL_RUN : ne;
            const double *bx = cb + 5 * q;
            if (box_outside(a, b, c, d, bx)
                || (cv && (box_outside(x_hi[r], 0.0, a, b, bx)
                           || box_outside(c, d, x_lo[r], 0.0, bx)))) {
                if (keep)
                    memset(keep + r * ne + e0, 0, (size_t)(e1 - e0));
                continue;
            }
            for (i64 e = e0; e < e1; e++) {
                int kept = relevant_one(r, e, ne, A, B, own, x_lo, x_hi, j0, j1, cv, tol,
                                        allowed);
                if (keep) {
                    keep[r * ne + e] = (uint8_t)kept;
                } else if (kept) {
                    if (n < cap)
                        ids[n] = e;
                }
                n += kept;
            }
        }
        if (!keep)
            ptr[r + 1] = n;
    }
    free(cb);
    return n;
}

/* ------------------------------------------------------------------ sampled visibility -- */

/* numpy's minimum and maximum: a NaN on either side is the answer. */
static double np_min(double a, double b) { return (a <= b || a != a) ? a : b; }
static double np_max(double a, double b) { return (a >= b || a != a) ? a : b; }

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Sort a short run of doubles ascending (no NaNs; insertion sort, qsort past a few dozen). */
static void sort_doubles(double *v, i64 n)
{
    if (n > 32) {
        qsort(v, (size_t)n, sizeof(double), cmp_double);
        return;
    }
    for (i64 i = 1; i < n; i++) {
        double x = v[i];
        i64 j = i - 1;
        while (j >= 0 && v[j] > x) {
            v[j + 1] = v[j];
            j--;
        }
        v[j + 1] = x;
    }
}

/* Of the (row, column) pairs pr, pc (rows ascending), those whose row has a place (place[r]
 * >= 0), renumbered by it, into opr, opc; returns how many (pair_rows' loop, for callers with
 * their places). */
static i64 placed_pairs(i64 np_, const i64 *pr, const i64 *pc, const i64 *place, i64 *opr,
                        i64 *opc)
{
    i64 n = 0;
    for (i64 p = 0; p < np_; p++)
        if (place[pr[p]] >= 0) {
            opr[n] = place[pr[p]];
            opc[n++] = pc[p];
        }
    return n;
}

/* synth.visibility._pair_rows: of the pairs (r[p], c[p]) (rows in [0, n)), those whose row
 * is one of ``rows`` (nrows, ascending, distinct), renumbered by place in rows, in their
 * order, into out_r, out_c. Returns how many, or -1 when out of memory. */
i64 pair_rows(i64 np_, const i64 *r, const i64 *c, i64 nrows, const i64 *rows, i64 n,
              i64 *out_r, i64 *out_c)
{
    i64 *place = malloc((size_t)(n > 0 ? n : 1) * sizeof(i64));
    if (!place)
        return -1;
    for (i64 q = 0; q < n; q++)
        place[q] = -1;
    for (i64 q = 0; q < nrows; q++)
        place[rows[q]] = q;
    i64 k = placed_pairs(np_, r, c, place, out_r, out_c);
    free(place);
    return k;
}

/* synth.visibility._visibility_sampled's sample points: per target row, the events (where
 * the lines from each end of j through each vertex of its hull meet the source, kept strictly
 * inside it) in increasing order between x_lo and x_hi, and the midpoint of every interval
 * between consecutive knots wider than tol (the first interval when none is). (pr, pc): the
 * (row, vertex) pairs, row-major; buf has room for 2 np_ events. Writes the samples' rows
 * and positions (room for 2 np_ + k); returns how many there are. */
i64 sample_points(i64 k, i64 np_, const i64 *pr, const i64 *pc, const double *W,
                  const double *j0, const double *j1, const double *x_lo, const double *x_hi,
                  double tol, double *buf, i64 *st, double *xs)
{
    i64 n = 0, p = 0;
    for (i64 r = 0; r < k; r++) {
        i64 ne = 0;
        double xl = x_lo[r], xh = x_hi[r];
        for (; p < np_ && pr[p] == r; p++) {
            double wx = W[2 * pc[p]], wy = W[2 * pc[p] + 1];
            for (int s = 0; s < 2; s++) {
                const double *J = s ? j1 + 2 * r : j0 + 2 * r;
                double jx = J[0], jy = J[1];
                double xc = jx + (wx - jx) * jy / (jy - wy);
                if ((wy < jy - tol) && (xc > xl + tol) && (xc < xh - tol))
                    buf[ne++] = xc;
            }
        }
        sort_doubles(buf, ne);
        i64 first = n;
        for (i64 i = 0; i <= ne; i++) {
            double a = i == 0 ? xl : buf[i - 1], b = i == ne ? xh : buf[i];
            if (b - a > tol) {
                st[n] = r;
                xs[n++] = 0.5 * (a + b);
            }
        }
        if (n == first) {
            double b = ne ? buf[0] : xh;
            st[n] = r;
            xs[n++] = 0.5 * (xl + b);
        }
    }
    return n;
}

/* numpy's clip of _visible_from for one edge a -> b by the values fa, fb (keep f >= 0). */
static int clip_by(double *ax, double *ay, double *bx, double *by, double fa, double fb)
{
    double tt = fa != fb ? fa / (fa - fb) : 0.0;
    double px = *ax + tt * (*bx - *ax), py = *ay + tt * (*by - *ay);
    int both_out = (fa < 0) && (fb < 0);
    if (fa < 0) {
        *ax = px;
        *ay = py;
    }
    if (fb < 0) {
        *bx = px;
        *by = py;
    }
    return !both_out;
}

/* synth.visibility._visible_from's clipping: every (sample, edge) pair of the edges kept for
 * the sample's row (eid[eptr[r] : eptr[r + 1]]), the edge clipped to y >= 0 and to the near
 * side of j's line, the pairs left with something written: the clipped ends' y and x minus
 * the sample's x (the arguments of the angles, which numpy computes). ptr (S + 1) gets each
 * sample's range of pairs; returns how many pairs there are (room for sum of the rows'). */
i64 sample_clip(i64 S, const i64 *st, const double *xs, const double *j0, const double *j1,
                const i64 *eptr, const i64 *eid, const double *A, const double *B, i64 *ptr,
                double *ay_out, double *ax_out, double *by_out, double *bx_out)
{
    i64 n = 0;
    for (i64 s = 0; s < S; s++) {
        i64 r = st[s];
        double px = xs[s];
        double j0x = j0[2 * r], j0y = j0[2 * r + 1];
        double dx = j1[2 * r] - j0x, dy = j1[2 * r + 1] - j0y;
        ptr[s] = n;
        for (i64 q = eptr[r]; q < eptr[r + 1]; q++) {
            i64 e = eid[q];
            double ax = A[2 * e], ay = A[2 * e + 1], bx = B[2 * e], by = B[2 * e + 1];
            int k1 = clip_by(&ax, &ay, &bx, &by, ay, by);
            double ga = dx * (ay - j0y) - dy * (ax - j0x);
            double gb = dx * (by - j0y) - dy * (bx - j0x);
            int k2 = clip_by(&ax, &ay, &bx, &by, ga, gb);
            if (!(k1 && k2))
                continue;
            ay_out[n] = ay;
            ax_out[n] = ax - px;
            by_out[n] = by;
            bx_out[n] = bx - px;
            n++;
        }
    }
    ptr[S] = n;
    return n;
}

/* The rest of _visible_from per sample: the angular intervals [max(min(ta, tb), th_s),
 * min(max(ta, tb), th_e)] of its pairs that are not empty, by their low ends, and whether
 * some gap wider than eps is left between th_s and th_e. work has room for 2 of the widest
 * sample's pairs. */
void sample_gaps(i64 S, const i64 *ptr, const double *ta, const double *tb, const double *th_s,
                 const double *th_e, double eps, double *work, uint8_t *vis)
{
    for (i64 s = 0; s < S; s++) {
        double ts = th_s[s], te = th_e[s];
        i64 n = 0;
        for (i64 q = ptr[s]; q < ptr[s + 1]; q++) {
            double lo = np_max(np_min(ta[q], tb[q]), ts);
            double hi = np_min(np_max(ta[q], tb[q]), te);
            if (hi > lo) {
                work[2 * n] = lo;
                work[2 * n + 1] = hi;
                n++;
            }
        }
        if (n > 1)
            qsort(work, (size_t)n, 2 * sizeof(double), cmp_double);
        int gap = 0;
        double reach = -INFINITY;
        for (i64 q = 0; q < n; q++) {
            double before = q == 0 ? ts : np_max(reach, ts);
            if (work[2 * q] > before + eps && isfinite(work[2 * q]))
                gap = 1;
            reach = np_max(reach, work[2 * q + 1]);
        }
        if (np_max(reach, ts) < te - eps)
            gap = 1;
        vis[s] = (uint8_t)(gap && (te > ts + eps));
    }
}

/* ------------------------------------------------------------------ facing pairs ---------- */

/* synth.graph._facing_upper's test on the pairs i < j of one CSR matrix (sorted rows, int32
 * ids): both segments' far sides rise above the other's line beyond tol * |d|, and they lie
 * on different original edges. Writes the kept columns row by row into cols (room for
 * indptr[m]) and their counts per row; returns how many were kept. */
i64 facing_upper(i64 m, const i64 *indptr, const int32_t *indices, const double *ax,
                 const double *ay, const double *bx, const double *by, const double *dx,
                 const double *dy, const double *tl, const i64 *edge, int32_t *cols,
                 i64 *counts)
{
    i64 n = 0;
#define LEFT(px, py, vx, vy, qx, qy) ((vx) * ((qy) - (py)) - (vy) * ((qx) - (px)))
    for (i64 r = 0; r < m; r++) {
        i64 kept = 0;
        double arx = ax[r], ary = ay[r], drx = dx[r], dry = dy[r];
        for (i64 t = indptr[r]; t < indptr[r + 1]; t++) {
            i64 c = indices[t];
            if (c <= r)
                continue;
            double acx = ax[c], acy = ay[c], dcx = dx[c], dcy = dy[c];
            int ok = dmax(LEFT(arx, ary, drx, dry, acx, acy),
                          LEFT(arx, ary, drx, dry, bx[c], by[c])) > tl[r];
            ok = ok && dmax(LEFT(acx, acy, dcx, dcy, arx, ary),
                            LEFT(acx, acy, dcx, dcy, bx[r], by[r])) > tl[c];
            ok = ok && edge[c] != edge[r];
            if (ok) {
                cols[n++] = (int32_t)c;
                kept++;
            }
        }
        counts[r] = kept;
    }
#undef LEFT
    return n;
}

/* The counting sorts' first steps, for n keys in [0, nb) (int32 when narrow, else int64):
 * at (nb + 1) each key's start in the sorted order, and in *cur a copy of them (nb), the
 * cursor each key's places are filled with (the caller frees it). Returns 0, -1 for a key out
 * of range (nothing written then but at), -2 when out of memory. */
static int count_starts(i64 n, const void *keys, int narrow, i64 nb, i64 *at, i64 **cur)
{
    memset(at, 0, (size_t)(nb + 1) * sizeof(i64));
    for (i64 t = 0; t < n; t++) {
        i64 k = narrow ? ((const int32_t *)keys)[t] : ((const i64 *)keys)[t];
        if (k < 0 || k >= nb)
            return -1;
        at[k + 1]++;
    }
    for (i64 q = 0; q < nb; q++)
        at[q + 1] += at[q];
    *cur = malloc((size_t)(nb > 0 ? nb : 1) * sizeof(i64));
    if (!*cur)
        return -2;
    memcpy(*cur, at, (size_t)nb * sizeof(i64));
    return 0;
}

/* synth.graph._LowerSources' slots: the transpose of the m x m CSR pattern (indptr,
 * indices) as columns, ptr (m + 1) and src (each slot's row; increasing in each column, as
 * the rows are walked in order), and slot, each CSR entry's place among them: a counting
 * sort, where a scipy CSR to CSC conversion and a scatter took two passes more. Returns 0,
 * -1 for a column out of range (nothing written then but ptr), -2 when out of memory. */
int lower_slots(i64 m, const i64 *indptr, const int32_t *indices, i64 *ptr, i64 *src,
                i64 *slot)
{
    i64 *cur;
    int rc = count_starts(indptr[m], indices, 1, m, ptr, &cur);
    if (rc)
        return rc;
    for (i64 r = 0; r < m; r++)
        for (i64 t = indptr[r]; t < indptr[r + 1]; t++) {
            i64 pos = cur[indices[t]]++;
            src[pos] = r;
            slot[t] = pos;
        }
    free(cur);
    return 0;
}

/* ------------------------------------------------------------------ beam blockers ------- */

/* synth.transition._vertex_fails for vertex (px, py) of the map and one beam row. */
static int vertex_fails(double px, double py, const double *o, const double *t,
                        const double *nr, const double *q, const double *thr, const double *j0,
                        const double *tj, double tol)
{
    double rx = px - o[0], ry = py - o[1];
    double x = rx * t[0] + ry * t[1], y = rx * nr[0] + ry * nr[1];
    if (!(y > tol))
        return 0;
    static const int sides_order[4] = {1, 3, 2, 0};
    for (int s = 0; s < 4; s++) {
        int e = sides_order[s], f = (e + 1) % 4;
        double dx = q[2 * f] - q[2 * e], dy = q[2 * f + 1] - q[2 * e + 1];
        double cross = dx * (y - q[2 * e + 1]) - dy * (x - q[2 * e]);
        if (!(cross >= thr[e]))
            return 0;
    }
    double njx = -tj[1], njy = tj[0];
    double off = (x - j0[0]) * njx + (y - j0[1]) * njy;
    return fabs(off) > tol;
}

/* synth.transition._edge_crosses for the edge (ax, ay) -> (bx, by) of the map and side
 * p -> p1 of one beam row (lp its length). */
static int edge_crosses(double ax, double ay, double bx, double by, const double *o,
                        const double *t, const double *nr, const double *p, const double *p1,
                        double lp, double tol)
{
    double rx = ax - o[0], ry = ay - o[1];
    double e0x = rx * t[0] + ry * t[1], e0y = rx * nr[0] + ry * nr[1];
    rx = bx - o[0];
    ry = by - o[1];
    double e1x = rx * t[0] + ry * t[1], e1y = rx * nr[0] + ry * nr[1];
    double dpx = p1[0] - p[0], dpy = p1[1] - p[1];
    double d1 = (dpx * (e0y - p[1]) - dpy * (e0x - p[0])) / lp;
    double d2 = (dpx * (e1y - p[1]) - dpy * (e1x - p[0])) / lp;
    if (!(d1 * d2 < 0))
        return 0;
    double dex = e1x - e0x, dey = e1y - e0y;
    double le = hypot(dex, dey);
    if (!(le != le) && !(le > 1e-300)) /* np.maximum(le, 1e-300): NaN stays NaN */
        le = 1e-300;
    double d3 = (dex * (p[1] - e0y) - dey * (p[0] - e0x)) / le;
    double d4 = (dex * (p1[1] - e0y) - dey * (p1[0] - e0x)) / le;
    return (d3 * d4 < 0) && (fabs(d3) > tol) && (fabs(d4) > tol);
}

/* synth.transition._beam_boxes from beam_blockers' geometry rows (18 numbers a row: the
 * quadrilateral's four corners, j0, tj, the frame's origin, tangent and normal): per row the
 * world box (x0, x1, y0, y1), by the same expressions (np.minimum's NaN propagation, np.clip,
 * the corners reduced pairwise as _corners does). */
void beam_boxes(i64 L, const double *geo, double tol, double min_side, double min_half_sine,
                double *box)
{
    for (i64 r = 0; r < L; r++) {
        const double *q = geo + 18 * r, *o = q + 12, *t = q + 14, *n = q + 16;
        double hsv[4], side[4], gx[4], gy[4];
        int convex = 1;
        for (int c = 0; c < 4; c++) {
            const double *p = q + 2 * c, *nx = q + 2 * ((c + 1) % 4), *pv = q + 2 * ((c + 3) % 4);
            double ux = nx[0] - p[0], uy = nx[1] - p[1], wx = pv[0] - p[0], wy = pv[1] - p[1];
            double lu = hypot(ux, uy), lw = hypot(wx, wy);
            double crs = ux * wy - uy * wx, dot = ux * wx + uy * wy;
            double cos_a = dot / (lu * lw);
            if (cos_a < -1.0)   /* np.clip: NaN stays NaN */
                cos_a = -1.0;
            else if (cos_a > 1.0)
                cos_a = 1.0;
            hsv[c] = sqrt(0.5 * (1.0 - cos_a));
            side[c] = np_min(lu, lw);
            convex = convex && crs > 0;
            gx[c] = o[0] + p[0] * t[0] + p[1] * n[0];
            gy[c] = o[1] + p[0] * t[1] + p[1] * n[1];
        }
        double hs = np_min(np_min(hsv[0], hsv[1]), np_min(hsv[2], hsv[3]));
        double margin = 2.0 * tol / hs + 10.0 * tol;
        int prunable = convex && np_min(np_min(side[0], side[1]), np_min(side[2], side[3]))
                                     > min_side * tol
                       && hs > min_half_sine;
        double inf = prunable ? margin : INFINITY;
        box[4 * r] = np_min(np_min(gx[0], gx[1]), np_min(gx[2], gx[3])) - inf;
        box[4 * r + 1] = np_max(np_max(gx[0], gx[1]), np_max(gx[2], gx[3])) + inf;
        box[4 * r + 2] = np_min(np_min(gy[0], gy[1]), np_min(gy[2], gy[3])) - inf;
        box[4 * r + 3] = np_max(np_max(gy[0], gy[1]), np_max(gy[2], gy[3])) + inf;
    }
}

/* A grid cell's index on one axis: floor((x - x0) * inv), clamped to [0, n - 1] (NaN: 0);
 * synth.transition._beam_grid files every vertex and edge box by the same expression, which
 * is monotone in x, so the cells of [a, b] hold every point with a <= x <= b. */
static i64 grid_cell(double x, double x0, double inv, i64 n)
{
    double f = floor((x - x0) * inv);
    if (!(f >= 0))
        return 0;
    return f > (double)(n - 1) ? n - 1 : (i64)f;
}

/* synth.transition._blockers_pass on its rows: ok[r] = 0 where a vertex of the map lies in
 * row r's beam quadrilateral or an edge crosses one of its two sides (that side's corner not
 * degenerate; the row's own source and target edges excepted), among the vertices and
 * edges whose boxes meet the row's box. The same pairs and the same expressions, so the
 * same answers; a row stops at its first failing pair, which becomes its witness (tried
 * first when it comes in as one: any failing pair decides a row, so the order in which the
 * pairs are tried changes no answer).
 *
 * Row r: box[4 r ..] = x0 x1 y0 y1 (world), geo[18 r ..] = the quadrilateral a b h_r h_l
 * (frame), j0, tj, the frame's origin, tangent and normal; ij[2 r ..] = source and target
 * edge; deg[2 r ..] = degenerate right and left corners. The map's vertices V and edges
 * (ends S, E, boxes ebox[4 e ..] = x0 x1 y0 y1) are found through a uniform grid (gx by gy
 * cells from (g[0], g[1]), inverse cell sizes g[2], g[3]: synth.transition._beam_grid):
 * each cell's vertices (vptr, vids) and the edges whose boxes meet it (eptr, eids), less
 * the edges whose boxes span many cells, which every row tries (big). A row visits only
 * the cells of its box: a beam's box is a small part of the map, which the x range the
 * pairs were first found by was not (on the warehouse's certification, 335 of its 1,062
 * vertices a row lay in that range, 73 in the box). Returns 0, or -1 when out of memory. */
/* One beam row's geometry for beam_blockers' tests: its box, quadrilateral q (frame), j0, tj,
 * frame (o, t, nr), side thresholds, own edges, and its two sides: right b -> h_r (corners 1,
 * 2), left a -> h_l (corners 0, 3), each with its length, whether its corner is degenerate,
 * and in the world a foot wp, a direction wd and the margin wm beyond which an edge end's
 * cross product with it keeps its sign in edge_crosses' frame (its rounding is a few ulps of
 * these coordinates; the margin is 1e-9 of them). */
typedef struct {
    double x0, x1, y0, y1, thr[4], slen[2], wp[2][2], wd[2][2], wm[2], tol;
    const double *q, *j0, *tj, *o, *t, *nr, *sp[2], *sq[2];
    i64 si, sj;
    int sdeg[2];
} BeamRow;

static void beam_row(BeamRow *br, const double *box, const double *q, const i64 *ij,
                     const uint8_t *deg, double vmax, double tol)
{
    br->x0 = box[0], br->x1 = box[1], br->y0 = box[2], br->y1 = box[3];
    br->q = q, br->j0 = q + 8, br->tj = q + 10, br->o = q + 12, br->t = q + 14, br->nr = q + 16;
    br->si = ij[0], br->sj = ij[1], br->tol = tol;
    for (int e = 0; e < 4; e++) {
        int f = (e + 1) % 4;
        br->thr[e] = -tol * hypot(q[2 * f] - q[2 * e], q[2 * f + 1] - q[2 * e + 1]);
    }
    const double *o = br->o, *t = br->t, *nr = br->nr;
    for (int s = 0; s < 2; s++) {
        const double *u = s == 0 ? q + 2 : q + 0, *v = s == 0 ? q + 4 : q + 6;
        br->sp[s] = u, br->sq[s] = v, br->sdeg[s] = deg[s];
        br->slen[s] = hypot(v[0] - u[0], v[1] - u[1]);
        br->wp[s][0] = o[0] + u[0] * t[0] + u[1] * nr[0];
        br->wp[s][1] = o[1] + u[0] * t[1] + u[1] * nr[1];
        double dx = v[0] - u[0], dy = v[1] - u[1];
        br->wd[s][0] = dx * t[0] + dy * nr[0];
        br->wd[s][1] = dx * t[1] + dy * nr[1];
        double sc = fabs(br->wp[s][0]) + fabs(br->wp[s][1]) + fabs(o[0]) + fabs(o[1])
                    + fabs(u[0]) + fabs(u[1]) + fabs(v[0]) + fabs(v[1]) + vmax;
        br->wm[s] = 1e-9 * sc * (fabs(br->wd[s][0]) + fabs(br->wd[s][1]));
    }
}

/* Vertex (px, py) in the row's box and its quadrilateral. */
static int beam_vertex_fails(const BeamRow *br, double px, double py)
{
    return px >= br->x0 && px <= br->x1 && py >= br->y0 && py <= br->y1
           && vertex_fails(px, py, br->o, br->t, br->nr, br->q, br->thr, br->j0, br->tj,
                           br->tol);
}

/* The edge from (ax, ay) to (bx, by) crossing the row's side s (0 right, 1 left; a degenerate
 * corner's side is never crossed). */
static int beam_side_crossed(const BeamRow *br, int s, double ax, double ay, double bx,
                             double by)
{
    if (br->sdeg[s])
        return 0;
    /* Both ends well on one side of the side's line in the world: d1 and d2 have that
     * sign in the frame too. */
    const double *wp = br->wp[s], *wd = br->wd[s];
    double ca = wd[0] * (ay - wp[1]) - wd[1] * (ax - wp[0]);
    double cb = wd[0] * (by - wp[1]) - wd[1] * (bx - wp[0]);
    if ((ca > br->wm[s] && cb > br->wm[s]) || (ca < -br->wm[s] && cb < -br->wm[s]))
        return 0;
    return edge_crosses(ax, ay, bx, by, br->o, br->t, br->nr, br->sp[s], br->sq[s],
                        br->slen[s], br->tol);
}

/* Edge c (box eb) may cross the row's sides: its box meets the row's, and it is not the
 * row's own source or target edge. */
static int beam_edge_near(const BeamRow *br, i64 c, const double *eb)
{
    return eb[1] >= br->x0 && eb[0] <= br->x1 && eb[3] >= br->y0 && eb[2] <= br->y1
           && c != br->si && c != br->sj;
}

/* The first of edges ids[0:n] (each tried once a row: stamp) near the row that crosses one
 * of its sides, as a witness (nv + 2 c + side), or -1. */
static i64 beam_edges_fail(const BeamRow *br, const i64 *ids, i64 n, i64 *stamp, i64 mark,
                           const double *ebox, const double *S, const double *E, i64 nv)
{
    for (i64 p = 0; p < n; p++) {
        i64 c = ids[p];
        if (stamp[c] == mark)
            continue;
        stamp[c] = mark;
        if (!beam_edge_near(br, c, ebox + 4 * c))
            continue;
        for (int s = 0; s < 2; s++)
            if (beam_side_crossed(br, s, S[2 * c], S[2 * c + 1], E[2 * c], E[2 * c + 1]))
                return nv + 2 * c + s;
    }
    return -1;
}

int beam_blockers(i64 k, const double *box, const double *geo, const i64 *ij,
                  const uint8_t *deg, i64 nv, const double *V, i64 ne, const double *S,
                  const double *E, const double *ebox, i64 gx, i64 gy, const double *g,
                  const i64 *vptr, const i64 *vids, const i64 *eptr, const i64 *eids,
                  i64 nbig, const i64 *big, double tol, i64 *witness, uint8_t *ok)
{
    i64 *stamp = calloc((size_t)(ne > 0 ? ne : 1), sizeof(i64));
    if (!stamp)
        return -1;
    double vmax = 0.0;   /* the map's largest coordinate: a bound on every edge end's */
    for (i64 v = 0; v < 2 * nv; v++)
        vmax = dmax(vmax, fabs(V[v]));
    BeamRow br;
    for (i64 r = 0; r < k; r++) {
        beam_row(&br, box + 4 * r, geo + 18 * r, ij + 2 * r, deg + 2 * r, vmax, tol);
        ok[r] = 1;
        /* The witness first: a pair that fails decides the row. */
        i64 w = witness[r];
        if (w >= 0 && w < nv && beam_vertex_fails(&br, V[2 * w], V[2 * w + 1])) {
            ok[r] = 0;
            continue;
        }
        i64 c = (w - nv) / 2;
        if (w >= nv && beam_edge_near(&br, c, ebox + 4 * c)
            && beam_side_crossed(&br, (int)((w - nv) % 2), S[2 * c], S[2 * c + 1], E[2 * c],
                                 E[2 * c + 1])) {
            ok[r] = 0;
            continue;
        }
        /* A box with a NaN meets nothing (every comparison with it is false). */
        if (!(br.x0 <= br.x1 && br.y0 <= br.y1))
            continue;
        i64 cx0 = grid_cell(br.x0, g[0], g[2], gx), cx1 = grid_cell(br.x1, g[0], g[2], gx);
        i64 cy0 = grid_cell(br.y0, g[1], g[3], gy), cy1 = grid_cell(br.y1, g[1], g[3], gy);
        i64 hit = -1;
        /* Vertices in the box (each in one cell). */
        for (i64 cy = cy0; cy <= cy1 && hit < 0; cy++)
            for (i64 cx = cx0; cx <= cx1 && hit < 0; cx++)
                for (i64 p = vptr[cy * gx + cx]; p < vptr[cy * gx + cx + 1] && hit < 0; p++)
                    if (beam_vertex_fails(&br, V[2 * vids[p]], V[2 * vids[p] + 1]))
                        hit = vids[p];
        /* Edges whose boxes meet the row's, by cell, then the big ones (an edge in several
         * cells is tried once a row). */
        if (hit < 0 && !(br.sdeg[0] && br.sdeg[1])) {
            for (i64 cy = cy0; cy <= cy1 && hit < 0; cy++)
                for (i64 cx = cx0; cx <= cx1 && hit < 0; cx++) {
                    i64 cell = cy * gx + cx;
                    hit = beam_edges_fail(&br, eids + eptr[cell], eptr[cell + 1] - eptr[cell],
                                          stamp, r + 1, ebox, S, E, nv);
                }
            if (hit < 0)
                hit = beam_edges_fail(&br, big, nbig, stamp, r + 1, ebox, S, E, nv);
        }
        if (hit >= 0) {
            ok[r] = 0;
            witness[r] = hit;
        }
    }
    free(stamp);
    return 0;
}

/* ------------------------------------------------------------------ beam corners -------- */

/* synth.transition._beam_test's frames: per row, source edge i and target piece [u_lo, u_hi]
 * of edge j: the source's unit tangent t, the piece's ends j0, j1 in the source's frame
 * (Frame.to_local's bits), its length lj and unit direction tj (all (K, 2) but lj). */
/* One row of beam_frames: source edge a, target edge b's piece [ulo, uhi]; writes t (2),
 * j0 (2), j1 (2), lj, tj (2) to f. */
static inline void beam_frame(i64 a, i64 b, double ulo, double uhi, const double *start,
                              const double *end, const double *L, double *f)
{
    double ox = start[2 * a], oy = start[2 * a + 1];
    double dx = end[2 * a] - ox, dy = end[2 * a + 1] - oy;
    double h = hypot(dx, dy);
    double tx = dx / h, ty = dy / h, nx = -ty, ny = tx;
    double le = L[b];
    double sx = start[2 * b], sy = start[2 * b + 1];
    double tex = (end[2 * b] - sx) / le, tey = (end[2 * b + 1] - sy) / le;
    double ends[2][2];
    const double u[2] = {ulo, uhi};
    for (int q = 0; q < 2; q++) {
        double rx = (sx + tex * u[q]) - ox, ry = (sy + tey * u[q]) - oy;
        ends[q][0] = (0.0 + rx * tx) + ry * ty;
        ends[q][1] = (0.0 + rx * nx) + ry * ny;
    }
    double l = uhi - ulo;
    f[0] = tx;
    f[1] = ty;
    f[2] = ends[0][0];
    f[3] = ends[0][1];
    f[4] = ends[1][0];
    f[5] = ends[1][1];
    f[6] = l;
    f[7] = (ends[1][0] - ends[0][0]) / l;
    f[8] = (ends[1][1] - ends[0][1]) / l;
}

void beam_frames(i64 K, const i64 *i, const i64 *j, const double *u_lo, const double *u_hi,
                 const double *start, const double *end, const double *L, double *t,
                 double *j0, double *j1, double *lj, double *tj)
{
    for (i64 r = 0; r < K; r++) {
        double f[9];
        beam_frame(i[r], j[r], u_lo[r], u_hi[r], start, end, L, f);
        t[2 * r] = f[0];
        t[2 * r + 1] = f[1];
        j0[2 * r] = f[2];
        j0[2 * r + 1] = f[3];
        j1[2 * r] = f[4];
        j1[2 * r + 1] = f[5];
        lj[r] = f[6];
        tj[2 * r] = f[7];
        tj[2 * r + 1] = f[8];
    }
}

/* One row of beam_corners (j0, j1, lj, tj its frame's), its degenerate flags and corner
 * hits written; returns ok. */
/* beam_corner's tests that take no trigonometry: a proper interval in (0, pi) and pieces. */
static inline int beam_args_ok(double x_lo, double x_hi, double lo, double hi, double u_lo,
                               double u_hi)
{
    return lo > 0 && hi < M_PI && lo <= hi && x_lo <= x_hi && u_lo < u_hi;
}

static inline int beam_corner(double x_lo, double x_hi, double lo, double hi, double u_lo,
                              double u_hi, const double *j0, const double *j1, double lj,
                              const double *tj, double cp, double sp, double tl, double th,
                              double tol, double *h_r, double *h_l, uint8_t *deg_r,
                              uint8_t *deg_l)
{
    int good = beam_args_ok(x_lo, x_hi, lo, hi, u_lo, u_hi);
    double jx = j0[0], jy = j0[1];
    double cr = 1.0 / tl, cl = 1.0 / th;
    double ur = ((x_hi + cr * jy) - jx) / (cp - cr * sp);
    double ul = ((x_lo + cl * jy) - jx) / (cp - cl * sp);
    int dr = hypot_le(jx - x_hi, jy, tol);
    int dl = hypot_le(j1[0] - x_lo, j1[1], tol);
    double l = lj;
    ur = dr ? 0.0 : ur;
    ul = dl ? l : ul;
    good = good && (ur > tol || dr) && ur < l - tol && ul > tol && (ul < l - tol || dl);
    double hrx = jx + ur * tj[0], hry = jy + ur * tj[1];
    double hlx = jx + ul * tj[0], hly = jy + ul * tj[1];
    good = good && (hry > tol || dr) && (hly > tol || dl);
    h_r[0] = hrx;
    h_r[1] = hry;
    h_l[0] = hlx;
    h_l[1] = hly;
    *deg_r = (uint8_t)dr;
    *deg_l = (uint8_t)dl;
    return good;
}

void beam_corners(i64 K, const double *x_lo, const double *x_hi, const double *lo,
                  const double *hi, const double *u_lo, const double *u_hi, const double *j0,
                  const double *j1, const double *lj, const double *tj, const double *cp,
                  const double *sp, const double *tl, const double *th, double tol,
                  uint8_t *ok, double *h_r, double *h_l, uint8_t *deg_r, uint8_t *deg_l)
{
    for (i64 r = 0; r < K; r++)
        ok[r] = (uint8_t)beam_corner(x_lo[r], x_hi[r], lo[r], hi[r], u_lo[r], u_hi[r],
                                     j0 + 2 * r, j1 + 2 * r, lj[r], tj + 2 * r, cp[r], sp[r],
                                     tl[r], th[r], tol, h_r + 2 * r, h_l + 2 * r, deg_r + r,
                                     deg_l + r);
}

/* synth.safety._certify's corner-only beams (synth.transition._beam_test without blockers
 * and clearance) on its candidates sel[0:K], read through sel: first the frames (fr: 9 a
 * row, beam_frame's) and tj (K x 2, for numpy's psi), then, given cos and sin of psi and
 * tan of the rows' lo and hi (numpy's bits), the corner test, each row's answer written to
 * cert[sel[r]]. */
void light_frames(i64 K, const i64 *sel, const i64 *se, const i64 *te, const double *tu0,
                  const double *tu1, const double *start, const double *end, const double *L,
                  double *fr, double *tj)
{
    for (i64 r = 0; r < K; r++) {
        i64 q = sel[r];
        double *f = fr + 9 * r;
        beam_frame(se[q], te[q], tu0[q], tu1[q], start, end, L, f);
        tj[2 * r] = f[7];
        tj[2 * r + 1] = f[8];
    }
}

void light_corners(i64 K, const i64 *sel, const double *sx0, const double *sx1,
                   const double *lo, const double *hi, const double *tu0, const double *tu1,
                   const double *fr, const double *cp, const double *sp, const double *tl,
                   const double *th, double tol, uint8_t *cert)
{
    for (i64 r = 0; r < K; r++) {
        i64 q = sel[r];
        const double *f = fr + 9 * r;
        double h_r[2], h_l[2];
        uint8_t dr, dl;
        cert[q] = (uint8_t)beam_corner(sx0[q], sx1[q], lo[q], hi[q], tu0[q], tu1[q], f + 2,
                                       f + 4, f[6], f + 7, cp[r], sp[r], tl[r], th[r], tol,
                                       h_r, h_l, &dr, &dl);
    }
}

/* light_quick's bounds: unit roundoff, and the error of numpy's trigonometry (arctan2, cos,
 * sin, tan) taken as at most TRIG_ULPS units in the last place (libm's are within 1, SVML's
 * within 4), and a factor on every bound for the terms it treats loosely. */
#define U_ROUND 0x1p-53
#define TRIG_ULPS 16.0
#define BOUND_SLACK 4.0

/* A comparison x > t of light_quick, x known within dx: 1 true, 0 false, -1 undecided. */
static inline int surely_gt(double x, double dx, double t)
{
    if (x - dx > t)
        return 1;
    if (x + dx < t)
        return 0;
    return -1;
}

/* Two such answers joined by "and": false if either is, true if both are, else undecided. */
static inline int both_sure(int a, int b)
{
    return (a == 0 || b == 0) ? 0 : (a < 0 || b < 0) ? -1 : 1;
}

/* 1 / tan(x) for the angle x (a double, lo or hi of a row) as the exact path computes it
 * (numpy's tan, then the reciprocal), within *err: from x itself where x or pi - x is under
 * 1/1000 (cot x = 1/x - x/3 - x^3/45, the next term 2 x^5 / 945 below 1e-18 of the first;
 * pi - x is (pi_d - x) + (pi - pi_d), the first exact by Sterbenz), and elsewhere from the
 * candidate's cot bound c: x = fl(arctan2(1, c) + s m) (s = +1 for lo, -1 for hi; tm =
 * tan(m) > 0), so x is within eta of theta = arctan2(1, c) + s m, whose cot is
 * (c - s tm) / (1 + s c tm). *err is infinite where neither applies (|c tm| > 1/100). */
static inline double quick_cot(double x, double c, double tm, double s, double *err)
{
    const double u = U_ROUND, k = TRIG_ULPS;
    double q, e;
    if (x > 0 && (x < 1e-3 || x > M_PI - 1e-3)) {
        double d = x < 1e-3 ? x : (M_PI - x) + 1.2246467991473532e-16;
        q = 1.0 / d - d / 3 - d * d * d / 45;
        q = x < 1e-3 ? q : -q;
        e = 6 * u * fabs(q) + (x < 1e-3 ? 0.0 : 2 * u / d);   /* the sum's, and d's rounding */
    } else if (fabs(c * tm) <= 0.01) {
        /* den >= 0.99: the rounding of num, den and the division (under 4 u |num| + 3 u |q|
         * over den) and tm's (2 u tm, times the derivative (1 + c^2) / den^2) */
        q = (c - s * tm) / (1.0 + s * c * tm);
        double e_formula = 8 * u * (fabs(c) + tm + fabs(q)) + 4 * u * tm * (1 + c * c);
        /* x differs from theta by eta (arctan2's k ulps of a value <= pi, and the sum's
         * rounding); cot moves by at most eta / sin^2 over it, and 1 / sin^2 = 1 + cot^2
         * there within a hundredth, as sin(theta) = 1 / sqrt(1 + cot^2) is a thousand eta
         * or more */
        double eta = (2 * k + 2) * u * M_PI;
        if (!(eta * (fabs(q) + 1) <= 1e-3)) {
            *err = INFINITY;
            return 0.0;
        }
        e = e_formula + 1.01 * eta * (2 + q * q);
    } else {
        *err = INFINITY;
        return 0.0;
    }
    /* the exact path's tan (k ulps) and reciprocal, relative to cot(x) */
    *err = BOUND_SLACK * (e + (2 * k + 4) * u * (fabs(q) + e));
    return q;
}

/* beam_corner's answer from cheap trigonometry where it is sure: psi's cos and sin are tj's
 * own components (tj is a unit vector up to its rounding, which the bound takes), cot(lo)
 * and cot(hi) from the candidate's cot bounds c_lo, c_hi and the margin (lo = arctan2(1,
 * c_lo) + margin, hi = arctan2(1, c_hi) - margin: synth.safety._certify's), each with a
 * bound on its distance from the exact path's values, carried through beam_corner's
 * expressions (first order, with BOUND_SLACK over it). A row is decided when some test
 * fails beyond its bound or all pass beyond theirs: the exact path (numpy's trigonometry,
 * then light_corners) would answer the same. The others (their places r in sel) go to und;
 * returns how many. The rows' frames are light_frames'. */
i64 light_quick(i64 K, const i64 *sel, const double *sx0, const double *sx1, const double *lo,
                const double *hi, const double *c_lo, const double *c_hi, double margin,
                const double *tu0, const double *tu1, const double *fr, double tol,
                uint8_t *cert, i64 *und)
{
    const double u = U_ROUND, k = TRIG_ULPS;
    double tm = tan(margin);
    /* cos and sin of numpy's arctan2 against the true ones: psi's error, theirs */
    const double d_trig = (2 * k + 1) * u * M_PI + (2 * k + 4) * u;
    i64 n = 0;
    for (i64 r = 0; r < K; r++) {
        i64 q = sel[r];
        const double *f = fr + 9 * r;
        double x_lo = sx0[q], x_hi = sx1[q], l = f[6];
        if (!beam_args_ok(x_lo, x_hi, lo[q], hi[q], tu0[q], tu1[q])) {
            cert[q] = 0;
            continue;
        }
        const double *j0 = f + 2, *j1 = f + 4, *tj = f + 7;
        double jx = j0[0], jy = j0[1];
        int dr = hypot_le(jx - x_hi, jy, tol);
        int dl = hypot_le(j1[0] - x_lo, j1[1], tol);
        /* |tj| = h: |tj_x - tj_x / h| = |tj_x| |h - 1| / h <= |h - 1| <= |h^2 - 1| (h >= 0),
         * and the computed h^2 is within 3 u of it (the factor 2 and 4 u: room over both) */
        double s2 = tj[0] * tj[0] + tj[1] * tj[1];
        double dc = BOUND_SLACK * (d_trig + 2 * (fabs(s2 - 1.0) + 4 * u));
        double cp = tj[0], sp = tj[1];
        double ecr, ecl;
        double cr = quick_cot(lo[q], c_lo[q], tm, 1.0, &ecr);
        double cl = quick_cot(hi[q], c_hi[q], tm, -1.0, &ecl);
        double uu[2], du[2];
        const double x0s[2] = {x_hi, x_lo}, cs[2] = {cr, cl}, ecs[2] = {ecr, ecl};
        for (int sd = 0; sd < 2; sd++) {
            double x0 = x0s[sd], c = cs[sd], ec = ecs[sd];
            double N = (x0 + c * jy) - jx, D = cp - c * sp;
            double eN = fabs(jy) * ec + 4 * u * (fabs(x0) + fabs(c * jy) + fabs(jx) + fabs(N));
            double eD = dc * (1 + fabs(c) + ec) + fabs(sp) * ec
                        + 4 * u * (fabs(cp) + fabs(c * sp) + fabs(D));
            double inv = 1.0 / D, v = N * inv, a = eD * fabs(inv);
            /* |N/D - N'/D'| <= (eN + |v| eD) / |D'|, 1 / |D'| <= |inv| (1 + 2 a) for a <= 1/2 */
            double ev = a <= 0.5 ? (eN + fabs(v) * eD) * fabs(inv) * (1 + 2 * a) + 4 * u * fabs(v)
                                 : INFINITY;
            uu[sd] = v;
            du[sd] = BOUND_SLACK * ev;
            if (!(du[sd] < INFINITY) || !(fabs(v) < INFINITY))   /* NaN too */
                du[sd] = INFINITY;
        }
        if (dr) {
            uu[0] = 0.0;
            du[0] = 0.0;
        }
        if (dl) {
            uu[1] = l;
            du[1] = 0.0;
        }
        /* beam_corner's tests, each surely true, surely false or undecided; the row is
         * decided when one surely fails or all surely pass */
        double t_hi = l - tol;
        int verdict = 1;
        if (!dr)
            verdict = both_sure(verdict, surely_gt(uu[0], du[0], tol));
        verdict = both_sure(verdict, surely_gt(t_hi, du[0], uu[0]));      /* ur < l - tol */
        verdict = both_sure(verdict, surely_gt(uu[1], du[1], tol));
        if (!dl)
            verdict = both_sure(verdict, surely_gt(t_hi, du[1], uu[1]));  /* ul < l - tol */
        for (int sd = 0; sd < 2 && verdict != 0; sd++) {
            if (sd == 0 ? dr : dl)
                continue;
            double hy = jy + uu[sd] * tj[1];   /* the hit's height */
            double eh = BOUND_SLACK * (fabs(tj[1]) * du[sd]
                                       + 4 * u * (fabs(jy) + fabs(uu[sd] * tj[1]) + fabs(hy)));
            /* a NaN bound is no bound */
            verdict = both_sure(verdict, surely_gt(hy, eh < INFINITY ? eh : INFINITY, tol));
        }
        if (verdict >= 0)
            cert[q] = (uint8_t)verdict;
        else
            und[n++] = r;
    }
    return n;
}

/* ------------------------------------------------------------------ plan layers --------- */

/* One layer of synth.navigate._layers on one block of arcs: arc t (u[t] -> v[t], width w[t],
 * global id ids[t]) offers c = min(prev[u], w) (mode 0, the bottleneck) or prev[u] + w
 * (mode 1, the sum); where c is finite it raises cur[v] to the largest offer, and best[v]
 * keeps the smallest id among the arcs offering that largest value. Called for each block of
 * a layer on the same cur and best: the largest value and the smallest id at it come out the
 * same in any order, as numpy's maximum.at then minimum.at over the hits give them. */
void layer_step(int mode, i64 n_arcs, const i64 *u, const i64 *v, const double *w,
                const i64 *ids, const double *prev, double *cur, i64 *best)
{
    for (i64 t = 0; t < n_arcs; t++) {
        double a = prev[u[t]];
        double c = mode == 0 ? (a <= w[t] ? a : w[t]) : a + w[t];
        if (!isfinite(c))
            continue;
        i64 j = v[t];
        if (c > cur[j]) {
            cur[j] = c;
            best[j] = ids[t];
        } else if (c == cur[j] && ids[t] < best[j]) {
            best[j] = ids[t];
        }
    }
}

/* synth.navigate._Block.clip: every interval [lo, hi] cut to [angle, top] (numpy's maximum
 * and minimum, NaN propagating), the arcs left non-empty (hi > lo) written in order with their
 * width hi - lo; returns how many. */
i64 clip_block(i64 n, const i64 *u, const i64 *v, const double *lo, const double *hi,
               const i64 *ids, double angle, double top, i64 *uo, i64 *vo, double *loo,
               double *hio, double *wo, i64 *ido)
{
    i64 k = 0;
    for (i64 t = 0; t < n; t++) {
        double l = np_max(lo[t], angle), h = np_min(hi[t], top);
        if (!(h > l))
            continue;
        uo[k] = u[t];
        vo[k] = v[t];
        loo[k] = l;
        hio[k] = h;
        wo[k] = h - l;
        ido[k] = ids[t];
        k++;
    }
    return k;
}

/* synth.graph._Pending._by: a stable counting sort of n keys in [0, nb). order lists the
 * indices by key, each key's in increasing index (np.argsort(kind="stable")'s order), at
 * (nb + 1) each key's start in it (np.searchsorted of the sorted keys). O(n + nb), where the
 * argsort of a first query's 17M arcs took 0.7 s. order is int64 when wide, else int32 (half
 * the fresh memory: n < 2^31). Returns 0; -1 for a key out of range (nothing written then
 * but at); -2 when out of memory. */
int counting_order(i64 n, const i64 *key, i64 nb, void *order_out, int wide, i64 *at)
{
    i64 *cur;
    int rc = count_starts(n, key, 0, nb, at, &cur);
    if (rc)
        return rc;
    if (wide) {
        i64 *order = order_out;
        for (i64 t = 0; t < n; t++)
            order[cur[key[t]]++] = t;
    } else {
        int32_t *order = order_out;
        for (i64 t = 0; t < n; t++)
            order[cur[key[t]]++] = (int32_t)t;
    }
    free(cur);
    return 0;
}

/* ------------------------------------------------------------------ ray walk ------------ */

/* The rounding error of the float difference x = a - b (Knuth's two-sum; 0: x is exact). */
static double diff_error(double a, double b, double x)
{
    double bv = a - x, av = x + bv;
    return (a - av) + (bv - b);
}

/* Whether cr = p1 - p2, with p1 = dx * ry and p2 = dy * rx the products of _sides, is the
 * exact cross(d, v - o) rounded to the nearest float, as geometry._exact_cross_float gives it
 * (the float differences rx = vx - ox, ry = vy - oy exact, and the two products' rounding
 * errors equal, so the exact value is p1 - p2 and cr its one rounding; a zero is then an
 * exact zero, never an underflow). It is: a ray aimed exactly at a vertex meets it with
 * rx = dx, ry = dy. Products near underflow or overflow are left to the exact code. */
static int cross_is_rounded_exact(double dx, double dy, double vx, double vy, double ox,
                                  double oy, double rx, double ry, double p1, double p2)
{
    if (!(fabs(p1) > 1e-250 && fabs(p1) < 1e250 && fabs(p2) > 1e-250 && fabs(p2) < 1e250))
        return 0;
    if (diff_error(vx, ox, rx) != 0.0 || diff_error(vy, oy, ry) != 0.0)
        return 0;
    return fma(dx, ry, -p1) == fma(dy, rx, -p2);
}

/* One (ray, segment) pair of synth.raycast._pair_candidates for tol > 0: 1 with its contact in
 * (key, isv, id, u), 0 for none, -1 when a side's sign is not certified by the float filter
 * (the numpy code then decides it exactly, and the caller leaves the whole ray to it). */
static int ray_pair(double ox, double oy, double dx, double dy, double tol_d, double thr,
                    double cert, i64 excl, i64 seg, const double *vx, const double *vy,
                    const i64 *end_vertex, i64 n_starts, const double *length, double tol,
                    double err, double tiny, double *key, int *isv, i64 *id, double *uu)
{
    i64 ev = end_vertex[seg];
    double rxa = vx[seg] - ox, rya = vy[seg] - oy;
    double cra = dx * rya - dy * rxa;
    double rxb = vx[ev] - ox, ryb = vy[ev] - oy;
    double crb = dx * ryb - dy * rxb;
    if (!(fmin(cra, crb) <= thr && fmax(cra, crb) >= -thr))
        return 0;   /* both sides certified, one sign, beyond tol: no contact */
    double crs[2] = {cra, crb}, rxs[2] = {rxa, rxb}, rys[2] = {rya, ryb};
    for (int q = 0; q < 2; q++) {   /* geometry._uncertain_sides */
        if (fabs(crs[q]) > cert)
            continue;
        double p1 = dx * rys[q], p2 = dy * rxs[q];
        if (fabs(crs[q]) <= err * (fabs(p1) + fabs(p2)) + tiny
            && !((dx == 0 || rys[q] == 0) && (dy == 0 || rxs[q] == 0))
            && !cross_is_rounded_exact(dx, dy, q ? vx[ev] : vx[seg], q ? vy[ev] : vy[seg],
                                       ox, oy, rxs[q], rys[q], p1, p2))
            return -1;
    }
    double ala = dx * rxa + dy * rya, alb = dx * rxb + dy * ryb;
    double key_v = (fabs(cra) <= tol_d && ala > tol_d) ? ala : INFINITY;
    i64 vert = seg;
    if (ev >= n_starts) {   /* a dangling end is a vertex of its own */
        double kd = (fabs(crb) <= tol_d && alb > tol_d) ? alb : INFINITY;
        if (kd < key_v) {
            key_v = kd;
            vert = ev;
        }
    }
    int straddle = ((cra < 0 && crb > 0) || (cra > 0 && crb < 0)) && seg != excl;
    double u = straddle ? cra / (cra - crb) : 0.0;
    double alc = ala + u * (alb - ala);
    int ok = straddle && alc > tol_d;
    double key_i = ok ? alc : INFINITY;
    double len = length[seg], pos = u * len;
    if (ok && pos <= tol) {   /* the vertex rule, start then end */
        if (key_i < key_v) {
            key_v = key_i;
            vert = seg;
        }
        key_i = INFINITY;
    }
    if (ok && pos >= len - tol) {
        if (key_i < key_v) {
            key_v = key_i;
            vert = ev;
        }
        key_i = INFINITY;
    }
    int v = key_v <= key_i;
    double k = np_min(key_v, key_i);
    if (!(k < INFINITY))
        return 0;
    *key = k;
    *isv = v;
    *id = v ? vert : seg;
    *uu = u;
    return 1;
}

/* The grid and boundary a walk reads (synth.raycast_grid's Grid and Boundary). */
typedef struct {
    i64 gx, gy, n_starts;
    double lox, loy, h, tol, err, tiny, vmax;
    const i64 *new_off, *new_items, *clear;
    const double *vx, *vy, *length;
    const i64 *end_vertex;
} Scene;

/* One ray's walking state (a row of synth.raycast_grid.walk_start's tuple). */
typedef struct {
    i64 cx, cy, sx, sy, side;
    double tc, t1, dd2, hdn, ax, ay, idx, idy, hxh, hyh;
} Walk;

/* synth.raycast_grid.walk_start for one ray: 0 when it misses the grid box. */
static int walk_begin(const Scene *sc, Walk *s, double ox, double oy, double dx, double dy,
                      double dn)
{
    double lox = sc->lox, loy = sc->loy, h = sc->h;
    double hix = lox + (double)sc->gx * h, hiy = loy + (double)sc->gy * h;
    double tax = (lox - ox) / dx, tbx = (hix - ox) / dx;
    double tay = (loy - oy) / dy, tby = (hiy - oy) / dy;
    int nzx = dx != 0, nzy = dy != 0;
    double t0 = np_max(np_max(nzx ? np_min(tax, tbx) : -INFINITY,
                              nzy ? np_min(tay, tby) : -INFINITY), 0.0);
    double t1 = np_min(nzx ? np_max(tax, tbx) : INFINITY, nzy ? np_max(tay, tby) : INFINITY);
    if (!((nzx || (ox >= lox && ox <= hix)) && (nzy || (oy >= loy && oy <= hiy)) && t0 <= t1))
        return 0;
    i64 cx = (i64)floor((ox + t0 * dx - lox) / h), cy = (i64)floor((oy + t0 * dy - loy) / h);
    s->cx = cx < 0 ? 0 : (cx > sc->gx - 1 ? sc->gx - 1 : cx);
    s->cy = cy < 0 ? 0 : (cy > sc->gy - 1 ? sc->gy - 1 : cy);
    s->tc = t0;
    s->t1 = t1;
    s->dd2 = dx * dx + dy * dy;
    s->hdn = h / dn;
    s->sx = dx > 0 ? 1 : -1;
    s->sy = dy > 0 ? 1 : -1;
    s->ax = dx > 0 ? lox + h - ox : (dx < 0 ? ox - lox : 1e300);
    s->ay = dy > 0 ? loy + h - oy : (dy < 0 ? oy - loy : 1e300);
    s->idx = 1.0 / fabs(dx);
    s->idy = 1.0 / fabs(dy);
    s->hxh = dx < 0 ? -h : h;
    s->hyh = dy < 0 ? -h : h;
    s->side = 4;
    return 1;
}

/* synth.raycast._walk for one ray (tol > 0): its best contact updated in (key, isv, id, u),
 * the order and rules of the numpy walk; -1 when a side needs the exact decision. */
static int walk_ray(const Scene *sc, Walk *s, double ox, double oy, double dx, double dy,
                    double tol_d, double thr, double cert, i64 excl, double *rkey,
                    uint8_t *risv, i64 *rid, double *ru)
{
    i64 gx = sc->gx, gy = sc->gy, nc = gx * gy;
    i64 cx = s->cx, cy = s->cy, side = s->side;
    double tc = s->tc, bkey = *rkey;
    for (;;) {
        i64 cid = cx * gy + cy, code = side * nc + cid;
        i64 s0 = sc->new_off[code], s1 = sc->new_off[code + 1];
        int have = 0, bv = 0;
        double mk = 0.0, bu = 0.0;
        i64 bid = 0;
        for (i64 t = s0; t < s1; t++) {
            double key, u;
            int isv;
            i64 id;
            int rc = ray_pair(ox, oy, dx, dy, tol_d, thr, cert, excl, sc->new_items[t], sc->vx,
                              sc->vy, sc->end_vertex, sc->n_starts, sc->length, sc->tol,
                              sc->err, sc->tiny, &key, &isv, &id, &u);
            if (rc < 0)
                return -1;
            /* The cell's best: the smallest key, the first vertex at it, else the first. */
            if (rc && (!have || key < mk || (key == mk && isv && !bv))) {
                have = 1;
                mk = key;
                bv = isv;
                bid = id;
                bu = u;
            }
        }
        if (have && (mk < *rkey || (mk == *rkey && bv && !*risv))) {
            *rkey = mk;
            *risv = (uint8_t)bv;
            *rid = bid;
            *ru = bu;
            bkey = mk;
        }
        /* Leave the cell through its nearer side; stop once the best contact is behind. */
        double tx = (s->hxh * (double)cx + s->ax) * s->idx;
        double ty = (s->hyh * (double)cy + s->ay) * s->idy;
        int go_x = tx <= ty;
        double t_exit = np_min(tx, ty);
        cx += s->sx * go_x;
        cy += s->sy * !go_x;
        side = go_x ? (1 - s->sx) >> 1 : (5 - s->sy) >> 1;
        int stop = (bkey <= t_exit * s->dd2) || (t_exit > s->t1)
                   || ((uint64_t)cx >= (uint64_t)gx) || ((uint64_t)cy >= (uint64_t)gy);
        i64 cl = sc->clear[cid];
        double jump = tc + (double)(cl - 1) * s->hdn;
        if (jump > t_exit && cl > 1 && !stop) {   /* empty-space skipping */
            tc = jump;
            side = 4;
            cx = (i64)floor((ox + jump * dx - sc->lox) / sc->h);
            cy = (i64)floor((oy + jump * dy - sc->loy) / sc->h);
            stop = (jump > s->t1) || ((uint64_t)cx >= (uint64_t)gx)
                   || ((uint64_t)cy >= (uint64_t)gy);
        } else {
            tc = t_exit;
        }
        if (stop)
            return 1;
    }
}

static void scene_of(Scene *sc, const void *const *grid, const void *const *bd, i64 gx,
                     i64 gy, i64 n_starts, const double *par)
{
    *sc = (Scene){.gx = gx, .gy = gy, .n_starts = n_starts,
                  .lox = par[0], .loy = par[1], .h = par[2], .tol = par[3], .err = par[4],
                  .tiny = par[5], .vmax = par[6],
                  .new_off = grid[0], .new_items = grid[1], .clear = grid[2],
                  .vx = bd[0], .vy = bd[1], .length = bd[2], .end_vertex = bd[3]};
}

/* One ray of synth.raycast._shoot_chunk for tol > 0, from the start: its constants (tol_d,
 * cert, thr: _shoot_chunk's expressions), walk_start and the walk. 1 with its best contact in
 * (key, isv, id, u) (key inf: none), -1 when a side needs the exact decision. */
static int shoot_one(const Scene *sc, double ox, double oy, double dx, double dy, i64 excl,
                     double *key, uint8_t *isv, i64 *id, double *u)
{
    double dn = hypot(dx, dy);
    double tol_d = sc->tol * dn;
    double cert = sc->err * (1.0 + 1e-6) * (fabs(dx) + fabs(dy))
                  * (sc->vmax + np_max(fabs(ox), fabs(oy))) + 2 * sc->tiny;
    double thr = np_max(tol_d, cert);
    Walk s;
    *key = INFINITY;
    *isv = 0;
    *id = 0;
    *u = 0.0;
    if (!walk_begin(sc, &s, ox, oy, dx, dy, dn))
        return 1;   /* it misses the grid box: nothing hit */
    return walk_ray(sc, &s, ox, oy, dx, dy, tol_d, thr, cert, excl, key, isv, id, u);
}

/* synth.raycast._shoot_chunk for tol > 0, one ray after the other (each ray's walk depends on
 * its own contacts only, so the order of the rays does not matter):
 *   ray: ox, oy, dx, dy (double) and excl (i64), n rays;
 *   grid: new_off, new_items, clear (i64);
 *   bd: vx, vy, length (double), end_vertex (i64);
 *   par: lox, loy, h, tol, err (geometry._ERR), tiny (geometry._TINY), vmax (the largest
 *   |coordinate| of a vertex);
 *   res_*: each ray's best contact; redo[r] = 1 where a sign needs the exact decision (that
 *   ray's res_* are then meaningless: the numpy walk redoes it).
 * Returns the number of rays marked. */
i64 ray_walk(i64 n, const void *const *ray, const void *const *grid, const void *const *bd,
             i64 gx, i64 gy, i64 n_starts, const double *par, double *res_key,
             uint8_t *res_isv, i64 *res_id, double *res_u, uint8_t *redo)
{
    const double *ox = ray[0], *oy = ray[1], *dx = ray[2], *dy = ray[3];
    const i64 *excl = ray[4];
    Scene sc;
    scene_of(&sc, grid, bd, gx, gy, n_starts, par);
    i64 marked = 0;
    for (i64 r = 0; r < n; r++) {
        redo[r] = 0;
        if (shoot_one(&sc, ox[r], oy[r], dx[r], dy[r], excl[r], res_key + r, res_isv + r,
                      res_id + r, res_u + r) < 0) {
            redo[r] = 1;
            marked++;
        }
    }
    return marked;
}

/* ------------------------------------------------------------------ midpoint sweep ------- */

/* synth.visibility._sweep_rows (order=True), in two steps around numpy's arctan2 (whose bits
 * libm's need not have). sweep_left: per point p (o, t: (P, 2)), each vertex's (x, y) in the
 * point's frame, the expressions of _sweep_rows; the vertices strictly left of it (y > tol)
 * into Y, X, ids (room for P nv; point after point, vertices in increasing order) and their
 * number into cnt; rho[p], the nearest vertex's distance (numpy's min: NaN if any is). Returns
 * the number of left vertices. */
i64 sweep_left(i64 P, i64 nv, const double *V, const double *o, const double *t, double tol,
               double *Y, double *X, i64 *ids, i64 *cnt, double *rho)
{
    i64 n = 0;
    for (i64 p = 0; p < P; p++) {
        double ox = o[2 * p], oy = o[2 * p + 1], tx = t[2 * p], ty = t[2 * p + 1];
        double best = INFINITY;
        int nan = 0;
        i64 n0 = n;
        for (i64 v = 0; v < nv; v++) {
            double r0 = V[2 * v] - ox, r1 = V[2 * v + 1] - oy;
            double x = r0 * tx + r1 * ty;
            double y = r1 * tx - r0 * ty;
            double d = x * x + y * y;
            if (d != d)
                nan = 1;
            else if (d < best)
                best = d;
            if (y > tol) {
                Y[n] = y;
                X[n] = x;
                ids[n++] = v;
            }
        }
        cnt[p] = n - n0;
        rho[p] = nan ? NAN : sqrt(best);
    }
    return n;
}

/* numpy's sort order of doubles: NaN after everything. */
static int np_less(double a, double b) { return a < b || (b != b && a == a); }

/* Sort (key, id) pairs by key, stably (a bottom-up merge sort through buffers kb, ib). */
static void merge_sort_ids(double *key, i64 *id, i64 n, double *kb, i64 *ib)
{
    double *ks = key, *kd = kb;
    i64 *is = id, *id_ = ib;
    for (i64 w = 1; w < n; w *= 2) {
        for (i64 lo = 0; lo < n; lo += 2 * w) {
            i64 mid = lo + w < n ? lo + w : n, hi = lo + 2 * w < n ? lo + 2 * w : n;
            i64 a = lo, b = mid, q = lo;
            while (a < mid && b < hi) {
                if (np_less(ks[b], ks[a])) {
                    kd[q] = ks[b];
                    id_[q++] = is[b++];
                } else {
                    kd[q] = ks[a];
                    id_[q++] = is[a++];
                }
            }
            while (a < mid) {
                kd[q] = ks[a];
                id_[q++] = is[a++];
            }
            while (b < hi) {
                kd[q] = ks[b];
                id_[q++] = is[b++];
            }
        }
        double *kt = ks; ks = kd; kd = kt;
        i64 *it = is; is = id_; id_ = it;
    }
    if (ks != key) {
        memcpy(key, ks, (size_t)n * sizeof(double));
        memcpy(id, is, (size_t)n * sizeof(i64));
    }
}

/* sweep_left's second step, one point's row: from its n angles a (numpy's arctan2 of Y, X)
 * and vertex ids id (sorted here, with the scratch kb, ib, left), its knots kn (nv + 2): 0,
 * its left vertices' angles sorted, π for every other vertex, π (the values of _sweep_rows'
 * sorted row: NaN angles, which numpy sorts last, after the π); and its order od (nv): the
 * vertex behind each knot, the left ones by angle (ties in increasing vertex, where numpy's
 * argsort leaves them in no set order: _sweep_block's rules hold for any), then the others
 * in increasing order. */
static void order_row(i64 nv, i64 n, double *a, i64 *id, double *kn, i64 *od, double *kb,
                      i64 *ib, uint8_t *left)
{
    merge_sort_ids(a, id, n, kb, ib);
    i64 nn = 0;   /* NaN angles, last after the sort */
    while (nn < n && a[n - 1 - nn] != a[n - 1 - nn])
        nn++;
    memset(left, 0, (size_t)nv);
    kn[0] = 0.0;
    for (i64 q = 0; q < n; q++)
        left[id[q]] = 1;
    for (i64 q = 0; q < n - nn; q++) {
        kn[1 + q] = a[q];
        od[q] = id[q];
    }
    i64 w = n - nn;
    for (i64 v = 0; v < nv; v++)
        if (!left[v]) {
            kn[1 + w] = M_PI;
            od[w++] = v;
        }
    for (i64 q = n - nn; q < n; q++) {
        kn[1 + w] = a[q];
        od[w++] = id[q];
    }
    kn[nv + 1] = M_PI;
}

/* sweep_order_gaps: per point its row (order_row) and then its knots' gaps, every c with
 * kn[c + 1] - kn[c] > 1e-13 in row-major order (numpy's flatnonzero of _sweep_block's gap
 * mask), as gr (the point), gc (c), glo and ghi (the two knots); the knots themselves are
 * not kept. Returns the number of gaps, or -1 when out of memory. */
i64 sweep_order_gaps(i64 P, i64 nv, double *ang, i64 *ids, const i64 *cnt, i64 *order,
                     i64 *gr, i64 *gc, double *glo, double *ghi)
{
    size_t w = (size_t)(nv > 0 ? nv : 1);
    double *kb = malloc(w * sizeof(double)), *kn = malloc((w + 2) * sizeof(double));
    i64 *ib = malloc(w * sizeof(i64));
    uint8_t *left = malloc(w);
    i64 G = -1;
    if (!kb || !kn || !ib || !left)
        goto done;
    i64 at = 0;
    G = 0;
    for (i64 p = 0; p < P; p++) {
        order_row(nv, cnt[p], ang + at, ids + at, kn, order + p * nv, kb, ib, left);
        at += cnt[p];
        for (i64 c = 0; c <= nv; c++)
            if (kn[c + 1] - kn[c] > 1e-13) {
                gr[G] = p;
                gc[G] = c;
                glo[G] = kn[c];
                ghi[G++] = kn[c + 1];
            }
    }
done:
    free(kb);
    free(kn);
    free(ib);
    free(left);
    return G;
}

/* The C library's cos and sin of x[0:n]: synth._native.libm_trig compares them with numpy's,
 * which call these on many machines, to know whether the gap loop may make its rays' directions
 * itself. */
void libm_trig(i64 n, const double *x, double *c, double *s)
{
    for (i64 k = 0; k < n; k++) {
        c[k] = cos(x[k]);
        s[k] = sin(x[k]);
    }
}

/* Gap j's ray direction: rdx, rdy's, or, where they are NULL, _sweep_block's directions()
 * made here with its expressions (cos and sin then the libm's, which the caller made sure
 * are numpy's bits): (cos m tx + sin m (-ty), cos m ty + sin m tx), m the gap's mid angle. */
HOT_INLINE void gap_direction(const double *rdx, const double *rdy, const double *mid, i64 j,
                              double tx, double ty, double *dx, double *dy)
{
    if (rdx) {
        *dx = rdx[j];
        *dy = rdy[j];
        return;
    }
    double cs = cos(mid[j]), sn = sin(mid[j]);
    *dx = cs * tx + sn * -ty;
    *dy = cs * ty + sn * tx;
}

/* synth.visibility._sweep_block's gaps, decided one point after the other, gap after gap:
 * from the gap before (when its ray met an edge's interior and it leads), by rule 1 (the
 * knots between the two gaps lie beyond that edge's line: the same edge) or rule 2 (one knot
 * w between them: the nearest of the edge and w's two edges), else by shooting the gap's
 * ray. The rules and their margins are _sweep_block's (its docstring has the proofs), so the
 * answers are those of every gap's ray, whichever order decides them.
 *   per gap: r (point), c (gap column), mid, lead, wide, ncl (knots to the next gap), wv
 *     (the vertex of the first knot after the gap), rdx, rdy (the reference's ray; NULL:
 *     made as needed, gap_direction: most gaps are decided by the rules without it);
 *   per point: pt (ox, oy, tx, ty), excl;
 *   order_f: (P, nv) the vertex behind each knot;
 *   ed: env's edges ax, ay, bx, by, L (double), next, prev (i64), vertices vx, vy (double);
 *   grid, bd (also owner (i64) and owner_pos (double) at bd[4], bd[5]), gx, gy, n_starts:
 *     the ray shooter's, for the env's edges;
 *   par: lox, loy, h, tol, err, tiny, vmax (the shooter's), ang_round (_ANG_ROUND).
 * Writes the (row, col) pairs found (rows, cols; at most 3 a gap), each gap's edge (ge, -1
 * for none) and whether it was shot; the shots that need exact decisions go to later (their
 * gaps; ge -1, not a source), for the numpy shooter. Returns the number of pairs. */
i64 sweep_gaps(i64 G, const i64 *r, const i64 *c, const double *mid, const uint8_t *lead,
               const uint8_t *wide, const i64 *ncl, const i64 *wv, const double *rdx,
               const double *rdy, i64 nv, const i64 *order_f, const double *pt,
               const i64 *excl, const void *const *ed, const void *const *grid,
               const void *const *bd, i64 gx, i64 gy, i64 n_starts, const double *par,
               i64 *rows, i64 *cols, i64 *ge, uint8_t *shot, i64 *later, i64 *n_later)
{
    const double *eax = ed[0], *eay = ed[1], *ebx = ed[2], *eby = ed[3], *L = ed[4];
    const i64 *nxt = ed[5], *prv = ed[6];
    const double *vx = ed[7], *vy = ed[8];
    const i64 *owner = bd[4];
    const double *owner_pos = bd[5];
    Scene sc;
    scene_of(&sc, grid, bd, gx, gy, n_starts, par);
    double tol = par[3], ang_round = par[7];
    i64 np_ = 0, nl = 0;
    int src_prev = 0;   /* the gap before (of the same point) met an edge's interior */
    for (i64 j = 0; j < G; j++) {
        i64 p = r[j];
        double ox = pt[4 * p], oy = pt[4 * p + 1], tx = pt[4 * p + 2], ty = pt[4 * p + 3];
        shot[j] = 0;
        ge[j] = -1;
        int from = src_prev && j > 0 && r[j - 1] == p && wide[j];
        src_prev = 0;
        if (from) {
            i64 es = ge[j - 1], s = j - 1;
            /* Rule 1: every knot between the gaps beyond es's line (o's side positive), by
             * more than tol, and o more than tol before it (_sweep_block.lines / behind). */
            double ex = eax[es], ey = eay[es];
            double ux = ebx[es] - ex, uy = eby[es] - ey;
            double so = ux * (oy - ey) - uy * (ox - ex);
            double m = tol * L[es];
            double sg = so < 0 ? -1.0 : 1.0;
            ux = ux * sg;
            uy = uy * sg;
            int ok = fabs(so) > m;
            for (i64 q = 0; ok && q < ncl[s]; q++) {
                i64 w = order_f[p * nv + c[s] + q];
                double sw = ux * (vy[w] - ey) - uy * (vx[w] - ex);
                ok = sw < -m;
            }
            if (ok) {
                ge[j] = es;
                src_prev = 1;
                continue;
            }
            /* Rule 2 (_sweep_block.step, forward): one knot w between the gaps. */
            if (ncl[s] == 1) {
                i64 w = wv[s];
                int at_start = w == es, at_end = w == nxt[es];
                int chain = at_start || at_end;
                int fine = 1;
                if (chain) {
                    i64 far = at_start ? prv[w] : nxt[w];
                    double fx = vx[far] - ox, fy = vy[far] - oy;
                    double x = fx * tx + fy * ty, y = fy * tx - fx * ty;
                    /* libm's atan2, not numpy's: the margin covers either's rounding */
                    double ang = atan2(y, x) - mid[j];
                    fine = y > 2 * tol && ang > ang_round;
                }
                i64 cand[3] = {es, w, prv[w]};
                double pdx, pdy, m3 = 3 * tol;
                gap_direction(rdx, rdy, mid, j, tx, ty, &pdx, &pdy);
                int hit[3], allok = fine;
                double key[3];
                for (int q = 0; q < 3 && allok; q++) {
                    i64 e = cand[q];
                    double ax = eax[e] - ox, ay = eay[e] - oy, bx = ebx[e] - ox, by = eby[e] - oy;
                    double ca = pdx * ay - pdy * ax, cb = pdx * by - pdy * bx;
                    double ala = pdx * ax + pdy * ay, alb = pdx * bx + pdy * by;
                    int strad = (ca > m3 && cb < -m3) || (ca < -m3 && cb > m3);
                    double u = strad ? ca / (ca - cb) : 0.0;
                    double alc = ala + u * (alb - ala);
                    double at = u * L[e];
                    hit[q] = strad && alc > m3 && at > m3 && at < L[e] - m3;
                    int miss = (ca > m3 && cb > m3) || (ca < -m3 && cb < -m3)
                               || (ala < -m3 && alb < -m3) || (strad && alc < -m3);
                    int dup = q > 0 && e == es;
                    if (e == excl[p] || !(hit[q] || miss || dup))
                        allok = 0;
                    key[q] = (hit[q] && !dup) ? alc : INFINITY;
                }
                if (allok) {
                    int best = 0;
                    for (int q = 1; q < 3; q++)
                        if (key[q] < key[best])
                            best = q;
                    double kb = key[best], rest = INFINITY;
                    for (int q = 0; q < 3; q++)
                        if (q != best && key[q] < rest)
                            rest = key[q];
                    allok = kb < INFINITY && rest > kb + m3
                            && (chain ? (hit[1] || hit[2]) : hit[0]);
                    if (allok) {
                        ge[j] = cand[best];
                        rows[np_] = p;
                        cols[np_++] = cand[best];
                        src_prev = 1;
                        continue;
                    }
                }
            }
        }
        /* Shoot the gap's ray (and report its hit as synth.raycast._shoot_chunk does). */
        double rkey, ru;
        uint8_t risv;
        i64 rid;
        shot[j] = 1;
        double sdx, sdy;
        gap_direction(rdx, rdy, mid, j, tx, ty, &sdx, &sdy);
        if (shoot_one(&sc, ox, oy, sdx, sdy, excl[p], &rkey, &risv, &rid, &ru) < 0) {
            later[nl++] = j;
            continue;
        }
        if (!(rkey < INFINITY))
            continue;
        i64 e;
        double pos;
        if (risv) {
            e = owner[rid];
            pos = owner_pos[rid];
        } else {
            double ln = sc.length[rid];
            e = rid;
            pos = np_min(np_max(ru * ln, 0.0), ln);
        }
        ge[j] = e;
        rows[np_] = p;
        cols[np_++] = e;
        if (pos <= 2 * tol) {
            rows[np_] = p;
            cols[np_++] = prv[e];
        }
        if (pos >= L[e] - 2 * tol) {
            rows[np_] = p;
            cols[np_++] = nxt[e];
        }
        src_prev = pos > 3 * tol && pos < L[e] - 3 * tol && lead[j];
    }
    *n_later = nl;
    return np_;
}

/* ------------------------------------------------------------ one pass, fused ----------- */

/* synth.graph._one_pass's batches as two calls each (pass_front, then pass_finish once
 * numpy has taken the sampled test's angles): the batch's rows from the facing pairs and
 * the lower sources seen so far, then synth.safety._arcs_from's steps on them (front rows,
 * blockers, near edges, visible_rows, the sampled test, candidates) by the loops above, on
 * the same rows and values, so the answers are the same bits; then the batch's arcs and
 * candidates appended to the two passes' flat arrays (synth.graph._arc_arrays' layout) and
 * its pass-1 arcs recorded for their targets (synth.graph._LowerSources.add). The
 * intermediate arrays live in a Pass (scratch reused from batch to batch).
 *
 * Tables: bt (the build) e, u0, u1, P0, P1, up_ptr, up_idx (int32), lo_ptr, lo_src, lo_slot,
 * lo_seen (u8), lo_clear (u8), ring, ring_off, sight_f, sight_g; bp (doubles) m, tol,
 * box margin, wedge minimum, clearance D, side band, side bins, sightlines, M, sight band,
 * near, sight bins, separate, row budget, angle eps; ft (the source edge's frame) W (nw x 2),
 * wx, wy, vsel, band_ptr, order, sx, ya, yb, A, B (ne x 2), up (u8), ex0, ex1, ey0; fp
 * (doubles) e_s, ox, oy, tx, ty, nx, ny, nw, nb, ne. */

enum {
    B_ROWS, B_SID, B_KNOWN, B_KC, B_XL, B_XH, B_TE, B_REST0,
    B_T, B_J0, B_J1, B_BROWS, B_BXL, B_BXH, B_BJ0, B_BJ1, B_BKEY, B_PR, B_PC,
    B_TEST, B_TXL, B_TXH, B_TJ0, B_TJ1, B_TT, B_PER, B_ESEL, B_AL, B_AS, B_BS, B_OWN,
    B_EMAP, B_PLACE, B_TPR, B_TPC, B_SEENT, B_CLEART, B_REST,
    B_RXL, B_RXH, B_RJ0, B_RJ1, B_ROWN, B_RAL, B_RPR, B_RPC, B_SBUF, B_ST, B_XS, B_EPTR,
    B_EID, B_CPTR,
    B_VIS, B_WORK, B_SEEN, B_CLEAR, B_RK, B_CXL, B_CXH, B_CJ0, B_CJ1, B_CPR, B_CPC, B_SIDE,
    B_CTE, B_CT, B_CLO, B_CHI, B_RL, B_SUF, B_ARC, B_BYS, B_CNT,
    N_BUF
};

typedef struct {
    void *p[N_BUF];
    size_t cap[N_BUF];
    i64 n_edges_map;     /* B_EMAP's length, every entry -1 between uses */
    /* the batch between the two calls */
    i64 j, b, nT, npairs, ntest, nrest, S, NP;
} Pass;

void *pass_new(void) { return calloc(1, sizeof(Pass)); }

void pass_free(void *ps_)
{
    Pass *ps = ps_;
    if (!ps)
        return;
    for (int q = 0; q < N_BUF; q++)
        free(ps->p[q]);
    free(ps);
}

/* Scratch buffer id with room for count items of size bytes (its old contents are not kept);
 * NULL when out of memory. */
static void *scratch(Pass *ps, int id, i64 count, size_t size)
{
    size_t bytes = (size_t)(count > 0 ? count : 1) * size;
    if (ps->cap[id] < bytes) {
        size_t want = bytes > 2 * ps->cap[id] ? bytes : 2 * ps->cap[id];
        free(ps->p[id]);
        ps->p[id] = malloc(want);
        ps->cap[id] = ps->p[id] ? want : 0;
    }
    return ps->p[id];
}

#define NEED(var, id, count, type)                                                         \
    type *var = scratch(ps, id, (count), sizeof(type));                                   \
    if (!var)                                                                              \
        return -1

/* Rows idx[0:k] of the per-row source pieces (xl, xh) and target ends (j0, j1), gathered. */
static void gather_rows(i64 k, const i64 *idx, const double *xl, const double *xh,
                        const double *j0, const double *j1, double *oxl, double *oxh,
                        double *oj0, double *oj1)
{
    for (i64 q = 0; q < k; q++) {
        i64 t = idx[q];
        oxl[q] = xl[t];
        oxh[q] = xh[t];
        memcpy(oj0 + 2 * q, j0 + 2 * t, 2 * sizeof(double));
        memcpy(oj1 + 2 * q, j1 + 2 * t, 2 * sizeof(double));
    }
}

/* The first call: the batch from source j (on e[j], within the row budget, at least one
 * source), its steps up to the sampled test's angles. The sampled test's clipped pairs go
 * to clip (4 rows of clip_cap: y and x - sample x of each end), the samples' angle
 * arguments to th (4 rows of th_cap); info gets (pairs, samples, rows, front rows, blocker
 * pairs). Returns the batch's end b, -1 when out of memory, -2 when clip or th is too short
 * (info says for what: call again with more). */
i64 pass_front(void *ps_, void *const *bt, const double *bp, void *const *ft, const double *fp,
               i64 j, i64 *info, double *clip, i64 clip_cap, double *th, i64 th_cap)
{
    Pass *ps = ps_;
    const i64 *e = bt[0];
    const double *u0 = bt[1], *u1 = bt[2], *SP0 = bt[3], *SP1 = bt[4];
    const i64 *up_ptr = bt[5];
    const int32_t *up_idx = bt[6];
    const i64 *lo_ptr = bt[7], *lo_src = bt[8];
    const uint8_t *lo_seen = bt[10], *lo_clear = bt[11];
    const double *sight_f = bt[14], *sight_g = bt[15];
    i64 m = (i64)bp[0], budget = (i64)bp[13];
    double tol = bp[1], mbox = bp[2], far = bp[3];
    const double *W = ft[0], *wx = ft[1], *wy = ft[2];
    const i64 *band_ptr = ft[4], *order = ft[5];
    const double *sx = ft[6], *ya = ft[7], *yb = ft[8], *A = ft[9], *B = ft[10];
    const uint8_t *eup = ft[11];
    const double *ex0 = ft[12], *ex1 = ft[13], *ey0 = ft[14];
    i64 e_s = (i64)fp[0], nw = (i64)fp[7], nb = (i64)fp[8], ne = (i64)fp[9];
    double ox = fp[1], oy = fp[2], tx = fp[3], ty = fp[4], nx = fp[5], ny = fp[6];

    /* The batch: per source its lower sources seen so far (known rows), then its facing
     * pairs above it (the rest), as synth.graph._one_pass lays them out. */
    i64 n = 0, b = j;
    while (b < m && e[b] == e[j]) {
        i64 nk = 0;
        for (i64 q = lo_ptr[b]; q < lo_ptr[b + 1]; q++)
            nk += lo_seen[q];
        i64 nr = up_ptr[b + 1] - up_ptr[b];
        if (b > j && n + nk + nr > budget)
            break;
        n += nk + nr;
        b++;
    }
    i64 ns = b - j;
    NEED(rows, B_ROWS, n, i64);
    NEED(sid, B_SID, n, i64);
    NEED(known, B_KNOWN, n, uint8_t);
    NEED(kc, B_KC, n, uint8_t);
    NEED(te, B_TE, n, i64);
    NEED(rest0, B_REST0, ns, i64);
    i64 r = 0;
    for (i64 s = 0; s < ns; s++) {
        i64 src = j + s;
        for (i64 q = lo_ptr[src]; q < lo_ptr[src + 1]; q++)
            if (lo_seen[q]) {
                rows[r] = lo_src[q];
                known[r] = 1;
                kc[r] = lo_clear[q];
                sid[r++] = s;
            }
        rest0[s] = r;
        for (i64 q = up_ptr[src]; q < up_ptr[src + 1]; q++) {
            rows[r] = up_idx[q];
            known[r] = 0;
            kc[r] = 0;
            sid[r++] = s;
        }
    }
    for (i64 q = 0; q < n; q++)
        te[q] = e[rows[q]];

    /* Front rows. */
    NEED(T, B_T, n, i64);
    NEED(j0, B_J0, 2 * n, double);
    NEED(j1, B_J1, 2 * n, double);
    NEED(xl, B_XL, n, double);
    NEED(xh, B_XH, n, double);
    i64 nT = 0;
    for (i64 q = 0; q < n; q++) {
        double jj[4], a = u0[j + sid[q]], z = u1[j + sid[q]];
        if (te[q] == e_s
            || !front_row(SP0 + 2 * rows[q], SP1 + 2 * rows[q], ox, oy, tx, ty, nx, ny, a, z,
                          tol, jj))
            continue;
        T[nT] = q;
        xl[nT] = a;
        xh[nT] = z;
        memcpy(j0 + 2 * nT, jj, 2 * sizeof(double));
        memcpy(j1 + 2 * nT, jj + 2, 2 * sizeof(double));
        nT++;
    }

    /* Blockers, on the rows not known to be entirely visible. */
    i64 npairs = 0;
    {
        NEED(br, B_BROWS, nT, i64);
        i64 k = 0;
        for (i64 q = 0; q < nT; q++)
            if (!kc[T[q]])
                br[k++] = q;
        if (k > 0 && nw > 0) {
            NEED(bxl, B_BXL, k, double);
            NEED(bxh, B_BXH, k, double);
            NEED(bj0, B_BJ0, 2 * k, double);
            NEED(bj1, B_BJ1, 2 * k, double);
            NEED(bkey, B_BKEY, k, i64);
            gather_rows(k, br, xl, xh, j0, j1, bxl, bxh, bj0, bj1);
            for (i64 q = 0; q < k; q++)
                bkey[q] = te[T[br[q]]];
            i64 cap = 4 * k + 1024;
            for (;;) {
                NEED(pr, B_PR, cap, i64);
                NEED(pc, B_PC, cap, i64);
                npairs = blockers_boxed(k, bxl, bxh, bj0, bj1, bkey, tol, mbox, far, wx, wy, nb,
                                        band_ptr, order, sx, ya, yb, nw, cap, pr, pc);
                if (npairs < 0)
                    return -1;
                if (npairs <= cap)
                    break;
                cap = npairs;
            }
            i64 *pr = ps->p[B_PR];
            for (i64 p = 0; p < npairs; p++)
                pr[p] = br[pr[p]];
        }
    }
    i64 *pr = ps->p[B_PR], *pc = ps->p[B_PC];

    /* The visibility test, on the rows not known to be visible. */
    NEED(test, B_TEST, nT, i64);
    i64 ntest = 0;
    for (i64 q = 0; q < nT; q++)
        if (!known[T[q]])
            test[ntest++] = q;
    ps->nrest = ps->S = ps->NP = 0;
    if (ntest > 0) {
        NEED(txl, B_TXL, ntest, double);
        NEED(txh, B_TXH, ntest, double);
        NEED(tj0, B_TJ0, 2 * ntest, double);
        NEED(tj1, B_TJ1, 2 * ntest, double);
        NEED(tt, B_TT, ns + 1, i64);
        gather_rows(ntest, test, xl, xh, j0, j1, txl, txh, tj0, tj1);
        i64 ngt = 0;
        for (i64 q = 0; q < ntest; q++)
            /* the tested rows' sources that have some: _near_edges' groups (a source
             * without tested rows adds no edge, and one group needs no masks) */
            if (q == 0 || sid[T[test[q]]] != sid[T[test[q - 1]]])
                tt[ngt++] = q;
        tt[ngt] = ntest;
        NEED(per, B_PER, ngt * ne, uint8_t);
        NEED(esel, B_ESEL, ne, i64);
        i64 nsel = near_groups(ngt, tt, tj0, tj1, txl, txh, ne, eup, ex0, ex1, ey0, e_s, mbox,
                               per, esel);
        uint8_t *al = NULL;
        if (ngt > 1) {
            al = scratch(ps, B_AL, ntest * nsel, 1);
            if (!al)
                return -1;
            fill_allowed(ngt, tt, ne, per, nsel, esel, al);
        }
        NEED(As, B_AS, 2 * nsel, double);
        NEED(Bs, B_BS, 2 * nsel, double);
        if (ps->n_edges_map < ne) {
            i64 *em = scratch(ps, B_EMAP, ne, sizeof(i64));
            if (!em)
                return -1;
            for (i64 q = 0; q < ne; q++)
                em[q] = -1;
            ps->n_edges_map = ne;
        }
        i64 *emap = ps->p[B_EMAP];
        for (i64 q = 0; q < nsel; q++) {
            memcpy(As + 2 * q, A + 2 * esel[q], 2 * sizeof(double));
            memcpy(Bs + 2 * q, B + 2 * esel[q], 2 * sizeof(double));
            emap[esel[q]] = q;
        }
        NEED(own, B_OWN, ntest, i64);
        for (i64 q = 0; q < ntest; q++)
            own[q] = emap[te[T[test[q]]]];
        for (i64 q = 0; q < nsel; q++)
            emap[esel[q]] = -1;
        /* The pairs of the tested rows, by their place among them. */
        NEED(place, B_PLACE, nT, i64);
        for (i64 q = 0; q < nT; q++)
            place[q] = -1;
        for (i64 q = 0; q < ntest; q++)
            place[test[q]] = q;
        NEED(tpr, B_TPR, npairs, i64);
        NEED(tpc, B_TPC, npairs, i64);
        i64 ntp = placed_pairs(npairs, pr, pc, place, tpr, tpc);
        NEED(seen_t, B_SEENT, ntest, uint8_t);
        NEED(clear_t, B_CLEART, ntest, uint8_t);
        NEED(rest, B_REST, ntest, i64);
        memset(seen_t, 0, (size_t)ntest);
        memset(clear_t, 0, (size_t)ntest);
        i64 nrest = visible_rows(ntest, txl, txh, tj0, tj1, nsel, As, Bs, own, al, ntp, tpr,
                                 tol, bp[5], (i64)bp[6], (i64)bp[7], sight_f, sight_g, bp[8],
                                 bp[9], bp[10], (i64)bp[11], (int)bp[12], seen_t, clear_t,
                                 rest);
        if (nrest < 0)
            return -1;
        ps->nrest = nrest;
        if (nrest > 0) {
            /* The sampled test's rows, gathered (synth.visibility.visible_targets). */
            NEED(rxl, B_RXL, nrest, double);
            NEED(rxh, B_RXH, nrest, double);
            NEED(rj0, B_RJ0, 2 * nrest, double);
            NEED(rj1, B_RJ1, 2 * nrest, double);
            NEED(rown, B_ROWN, nrest, i64);
            uint8_t *ral = NULL;
            if (al) {
                ral = scratch(ps, B_RAL, nrest * nsel, 1);
                if (!ral)
                    return -1;
            }
            for (i64 q = 0; q < ntest; q++)
                place[q] = -1;
            gather_rows(nrest, rest, txl, txh, tj0, tj1, rxl, rxh, rj0, rj1);
            for (i64 q = 0; q < nrest; q++) {
                i64 t = rest[q];
                place[t] = q;
                rown[q] = own[t];
                if (ral)
                    memcpy(ral + q * nsel, al + t * nsel, (size_t)nsel);
            }
            NEED(rpr, B_RPR, ntp, i64);
            NEED(rpc, B_RPC, ntp, i64);
            i64 nrp = placed_pairs(ntp, tpr, tpc, place, rpr, rpc);
            NEED(sbuf, B_SBUF, 2 * nrp, double);
            NEED(st, B_ST, 2 * nrp + nrest, i64);
            NEED(xs, B_XS, 2 * nrp + nrest, double);
            i64 S = sample_points(nrest, nrp, rpr, rpc, W, rj0, rj1, rxl, rxh, tol, sbuf, st,
                                  xs);
            NEED(eptr, B_EPTR, nrest + 1, i64);
            i64 nid = 0;
            if (nsel == 0) {
                for (i64 q = 0; q <= nrest; q++)
                    eptr[q] = 0;
            } else {
                i64 cap = 16 * nrest + 1024;
                for (;;) {
                    NEED(eid, B_EID, cap, i64);
                    nid = relevant_edges(nrest, nsel, As, Bs, rown, rxl, rxh, rj0, rj1, tol,
                                         ral, NULL, cap, eptr, eid);
                    if (nid < 0)
                        return -1;
                    if (nid <= cap)
                        break;
                    cap = nid;
                }
            }
            i64 *eid = scratch(ps, B_EID, nid, sizeof(i64));
            if (!eid)
                return -1;
            i64 need = 0;
            for (i64 s = 0; s < S; s++)
                need += eptr[st[s] + 1] - eptr[st[s]];
            NEED(cptr, B_CPTR, S + 1, i64);
            ps->S = S;
            info[0] = need;
            info[1] = S;
            if (need > clip_cap || S > th_cap)
                return -2;
            ps->NP = sample_clip(S, st, xs, rj0, rj1, eptr, eid, As, Bs, cptr, clip,
                                 clip + clip_cap, clip + 2 * clip_cap, clip + 3 * clip_cap);
            for (i64 s = 0; s < S; s++) {
                i64 q = st[s];
                th[s] = rj0[2 * q + 1];
                th[th_cap + s] = rj0[2 * q] - xs[s];
                th[2 * th_cap + s] = rj1[2 * q + 1];
                th[3 * th_cap + s] = rj1[2 * q] - xs[s];
            }
        }
    }
    ps->j = j;
    ps->b = b;
    ps->nT = nT;
    ps->npairs = npairs;
    ps->ntest = ntest;
    info[0] = ps->NP;
    info[1] = ps->S;
    info[2] = n;
    info[3] = nT;
    info[4] = npairs;
    return b;
}

/* The second call: the sampled test's answers from its angles (angp: ta, tb in rows of
 * clip_cap; angs: th_s, th_e in rows of th_cap), the candidates, and the batch's arcs and
 * candidates appended: out holds per pass (1, then 2) its arcs' sources and targets, and
 * its candidates' arcs, sources, targets, corner flags (u8), c_lo and c_hi; cnt (4) the
 * passes' arc and candidate counts so far, updated (the caller made room: the batch's rows
 * more arcs, its front rows plus blocker pairs more candidates). Pass-1 arcs are recorded
 * in lo_seen and lo_clear for their targets. Returns 0, or -1 when out of memory. */
int pass_finish(void *ps_, void *const *bt, const double *bp, void *const *ft,
                const double *fp, const double *angp, i64 clip_cap, const double *angs,
                i64 th_cap, void *const *out, i64 *cnt)
{
    Pass *ps = ps_;
    const double *u0 = bt[1], *u1 = bt[2];
    const i64 *up_ptr = bt[5], *lo_slot = bt[9];
    uint8_t *lo_seen = bt[10], *lo_clear = bt[11];
    const i64 *ring = bt[12], *ring_off = bt[13];
    double tol = bp[1], D = bp[4], eps = bp[14];
    const double *W = ft[0];
    const i64 *vsel = ft[3];
    i64 e_s = (i64)fp[0];
    i64 j = ps->j, nT = ps->nT, npairs = ps->npairs, ntest = ps->ntest;
    const i64 *rows = ps->p[B_ROWS], *sid = ps->p[B_SID], *T = ps->p[B_T];
    const i64 *te = ps->p[B_TE], *rest0 = ps->p[B_REST0], *test = ps->p[B_TEST];
    const uint8_t *known = ps->p[B_KNOWN], *kc = ps->p[B_KC];
    const double *xl = ps->p[B_XL], *xh = ps->p[B_XH], *j0 = ps->p[B_J0], *j1 = ps->p[B_J1];
    const i64 *pr = ps->p[B_PR], *pc = ps->p[B_PC];
    if (nT == 0)
        return 0;
    uint8_t *seen_t = ps->p[B_SEENT], *clear_t = ps->p[B_CLEART];
    if (ntest > 0 && ps->nrest > 0) {
        i64 S = ps->S;
        const i64 *cptr = ps->p[B_CPTR], *st = ps->p[B_ST], *rest = ps->p[B_REST];
        i64 widest = 0;
        for (i64 s = 0; s < S; s++)
            if (cptr[s + 1] - cptr[s] > widest)
                widest = cptr[s + 1] - cptr[s];
        NEED(work, B_WORK, 2 * (widest > 0 ? widest : 1), double);
        NEED(vis, B_VIS, S, uint8_t);
        memset(vis, 0, (size_t)S);
        sample_gaps(S, cptr, angp, angp + clip_cap, angs, angs + th_cap, eps, work, vis);
        for (i64 q = 0; q < ps->nrest; q++)
            seen_t[rest[q]] = 0;
        for (i64 s = 0; s < S; s++)
            if (vis[s])
                seen_t[rest[st[s]]] = 1;
    }
    NEED(seen, B_SEEN, nT, uint8_t);
    NEED(clear, B_CLEAR, nT, uint8_t);
    memset(seen, 1, (size_t)nT);
    memset(clear, 0, (size_t)nT);
    for (i64 q = 0; q < ntest; q++) {
        seen[test[q]] = seen_t[q];
        clear[test[q]] = clear_t[q];
    }

    /* The batch's arcs, in row order, each pass's after its others. */
    i64 *ai1 = out[0], *aj1 = out[1], *ai2 = out[8], *aj2 = out[9];
    i64 na1 = cnt[0], na2 = cnt[2];
    NEED(arc, B_ARC, nT, i64);
    for (i64 q = 0; q < nT; q++) {
        if (!seen[q])
            continue;
        i64 row = T[q], s = sid[row];
        if (known[row]) {
            ai2[na2] = j + s;
            aj2[na2] = rows[row];
            arc[q] = na2++;
        } else {
            ai1[na1] = j + s;
            aj1[na1] = rows[row];
            arc[q] = na1++;
            i64 slot = lo_slot[up_ptr[j + s] + (row - rest0[s])];
            lo_seen[slot] = 1;
            lo_clear[slot] = clear[q];
        }
    }
    cnt[0] = na1;
    cnt[2] = na2;

    /* The candidates of the visible rows whose pieces can carry an interval. */
    NEED(rk, B_RK, nT, i64);
    i64 nrk = 0;
    for (i64 q = 0; q < nT; q++) {
        if (!seen[q])
            continue;
        if (D > 0) {
            i64 t = rows[T[q]];
            if (!(u0[t] + D < u1[t] - D) || !(xl[q] + D < xh[q] - D))
                continue;
        }
        rk[nrk++] = q;
    }
    if (nrk == 0)
        return 0;
    NEED(cxl, B_CXL, nrk, double);
    NEED(cxh, B_CXH, nrk, double);
    NEED(cj0, B_CJ0, 2 * nrk, double);
    NEED(cj1, B_CJ1, 2 * nrk, double);
    NEED(cte, B_CTE, nrk, i64);
    NEED(place, B_PLACE, nT, i64);
    for (i64 q = 0; q < nT; q++)
        place[q] = -1;
    gather_rows(nrk, rk, xl, xh, j0, j1, cxl, cxh, cj0, cj1);
    for (i64 q = 0; q < nrk; q++) {
        place[rk[q]] = q;
        cte[q] = te[T[rk[q]]];
    }
    NEED(cpr, B_CPR, npairs, i64);
    NEED(cpc, B_CPC, npairs, i64);
    i64 npc = placed_pairs(npairs, pr, pc, place, cpr, cpc);
    NEED(side, B_SIDE, npc, int8_t);
    pair_sides(npc, cpr, cpc, cte, vsel, ring, ring_off, e_s, side);
    NEED(ct, B_CT, nrk + npc, i64);
    NEED(clo, B_CLO, nrk + npc, double);
    NEED(chi, B_CHI, nrk + npc, double);
    NEED(rl, B_RL, npc, RL);
    NEED(suf, B_SUF, npc, double);
    i64 nc = candidates(nrk, cxl, cxh, cj0, cj1, tol, npc, cpr, cpc, side, W, ct, clo, chi, rl,
                        suf);
    /* By source, stably (each source's rows' own candidates, then those its free blockers
     * add: one call per source's order), by a counting sort. */
    i64 ns = ps->b - j;
    NEED(by, B_BYS, nc, i64);
    NEED(at, B_CNT, ns + 1, i64);
    for (i64 s = 0; s <= ns; s++)
        at[s] = 0;
    for (i64 c = 0; c < nc; c++)
        at[sid[T[rk[ct[c]]]] + 1]++;
    for (i64 s = 0; s < ns; s++)
        at[s + 1] += at[s];
    for (i64 c = 0; c < nc; c++)
        by[at[sid[T[rk[ct[c]]]]]++] = c;
    i64 nc1 = cnt[1], nc2 = cnt[3];
    for (i64 u = 0; u < nc; u++) {
        i64 c = by[u], q = rk[ct[c]], row = T[q];
        int two = known[row];
        i64 w = two ? nc2++ : nc1++;
        void *const *o = out + (two ? 8 : 0);
        ((i64 *)o[2])[w] = arc[q];
        ((i64 *)o[3])[w] = j + sid[row];
        ((i64 *)o[4])[w] = rows[row];
        ((uint8_t *)o[5])[w] = two ? kc[row] : clear[q];
        ((double *)o[6])[w] = clo[c];
        ((double *)o[7])[w] = chi[c];
    }
    cnt[1] = nc1;
    cnt[3] = nc2;
    return 0;
}

/* synth.geometry.orient's float filter on n rows of points (x, y): out[k] the sign of
 * cross(b - a, c - a) where Shewchuk's bound certifies it (the same products, bound and
 * rules as the numpy code: a zero factor in both products, or c equal to b, is an exact 0),
 * 2 where it does not (the caller decides those exactly). A non-finite product is never
 * certified. */
void orient_filter(i64 n, const double *a, const double *b, const double *c, double err,
                   double tiny, int8_t *out)
{
    for (i64 k = 0; k < n; k++) {
        double ax = a[2 * k], ay = a[2 * k + 1], bx = b[2 * k], by = b[2 * k + 1];
        double cx = c[2 * k], cy = c[2 * k + 1];
        double ux = bx - ax, uy = by - ay, vx = cx - ax, vy = cy - ay;
        double left = ux * vy, right = uy * vx, det = left - right;
        double bound = err * (fabs(left) + fabs(right)) + tiny;
        int8_t s = (int8_t)((det > 0) - (det < 0));
        if (fabs(det) > bound)
            out[k] = s;
        else if (((ux == 0) | (vy == 0)) & ((uy == 0) | (vx == 0)) && isfinite(det))
            out[k] = 0;
        else if (bx == cx && by == cy)
            out[k] = 0;
        else
            out[k] = 2;
    }
}

/* ------------------------------------------------------------ a caching allocator ------- */

/* numpy's data allocator (PyDataMem_Handler, numpy >= 1.22; the layout of
 * numpy/ndarraytypes.h, version 1) that keeps freed blocks of 64 KB and more for reuse
 * instead of giving them back to the kernel. On the virtual machines we build on, memory
 * given back returns to the host, and faulting it in again is the kernel zeroing each page
 * behind a host fault: a graph build frees and allocates gigabytes, and that was a sixth of
 * its time. Blocks under a MB are sized in classes of eight to an octave (at most 12.5 %
 * more), each with a 64-byte header (its class, the size asked for, the next free block, a
 * mark). A request takes a cached block of its class or of the next eight (at most twice its
 * size); else a fresh block, paid for by releasing cached blocks of other classes worth as
 * much (so the resident memory stays near the live peak: past it, faults cost more again).
 * Blocks of a MB and more are kept as pages (the mapped blocks below). The cache holds at
 * most `budget` bytes. */
typedef struct {
    void *ctx;
    void *(*malloc)(void *ctx, size_t size);
    void *(*calloc)(void *ctx, size_t nelem, size_t elsize);
    void *(*realloc)(void *ctx, void *ptr, size_t new_size);
    void (*free)(void *ctx, void *ptr, size_t size);
} NpAllocator;

typedef struct {
    char name[127];
    uint8_t version;
    NpAllocator allocator;
} NpHandler;

/* A block's header: 64 bytes before the data numpy sees (so the data keeps 16-byte
 * alignment from malloc and 64-byte alignment in a mapping). */
typedef struct Block {
    size_t cls, req;
    struct Block *next;
    uint64_t mark;
    struct Piece *pieces;   /* a mapped block of several pieces: them (else NULL) */
    size_t npieces;
    size_t pad[2];
} Block;

#define CACHE_MIN ((size_t)1 << 16)
#define CACHE_MARK 0x73796e7468636163ULL
#define N_CLASSES 512

static struct {
    int on;
    size_t budget, held;
    Block *free[N_CLASSES];
    size_t hits, misses, fresh, released;
} cache;

static PyThread_type_lock cache_lock = NULL;

/* The class of a size >= CACHE_MIN: its index and bytes. Class 0 is CACHE_MIN itself; then
 * each octave (CACHE_MIN 2^(o-1), CACHE_MIN 2^o] has eight classes, steps of its eighth. */
static int class_of(size_t size, size_t *bytes)
{
    if (size <= CACHE_MIN) {
        *bytes = CACHE_MIN;
        return 0;
    }
    int oct = 1;
    while (oct < 60 && (CACHE_MIN << oct) < size)
        oct++;
    size_t base = CACHE_MIN << (oct - 1), step = base >> 3;
    size_t k = (size - base + step - 1) / step;   /* 1..8 */
    *bytes = base + k * step;
    return 1 + (oct - 1) * 8 + (int)(k - 1);
}

/* ---- Mapped blocks (Linux): blocks of MAP_MIN and more are mappings of their own, and
 * freed ones are kept as pages, not as blocks. A request of a MB or more is served from the
 * cached pages first: the smallest cached piece that is enough (cut to size, its rest kept),
 * else the largest pieces moved side by side into a fresh mapping with mremap, which moves
 * page-table entries and neither copies nor faults; only the pages no cached piece covers
 * are faulted in. (Under MAP_FRESH a request the cached pages cannot cover goes to the class
 * cache and malloc instead: glibc's heap may hold pages faulted in already.) The class cache
 * cannot reshape blocks: a freed block served only requests of its class or the next eight,
 * so a build whose arrays change size from stage to stage released cached blocks and faulted
 * fresh ones in (the warehouse: 3.7 GB fresh, 2.2 GB released, for a peak of 1.5 GB; with
 * the pages kept, its faults went from 541k to 384k). A piece is a range inside one kernel
 * mapping (mremap moves no range that spans two), so a block assembled from several keeps
 * their list. */
#if defined(__linux__)
#include <sys/mman.h>
#include <unistd.h>
#define MAPPED 1
#else
#define MAPPED 0
#endif

static void release_other(int keep, size_t want);

typedef struct Piece {
    char *at;
    size_t len;
} Piece;

#define MAP_MIN ((size_t)1 << 20)
#define MAP_FRESH ((size_t)1 << 25)
#define MAP_MARK 0x73796e74686d6170ULL
#define MAX_PIECES 64

static struct {
    Piece *at;
    size_t n, cap, bytes;
} pool;   /* cached pieces, under cache_lock */

#if MAPPED
static size_t page_bytes(void)
{
    static size_t p = 0;
    if (!p) {
        long s = sysconf(_SC_PAGESIZE);
        p = s > 0 ? (size_t)s : 4096;
    }
    return p;
}

/* Keep a piece (under the lock): 1, or 0 when the budget or the list has no room for it
 * (the caller unmaps it). */
static int pool_keep(Piece p)
{
    if (!cache.on || cache.held + p.len > cache.budget)
        return 0;
    if (pool.n == pool.cap) {
        size_t cap = pool.cap ? 2 * pool.cap : 256;
        Piece *a = realloc(pool.at, cap * sizeof(Piece));
        if (!a)
            return 0;
        pool.at = a;
        pool.cap = cap;
    }
    pool.at[pool.n++] = p;
    pool.bytes += p.len;
    cache.held += p.len;
    return 1;
}

static Piece pool_take(size_t k)
{
    Piece p = pool.at[k];
    pool.at[k] = pool.at[--pool.n];
    pool.bytes -= p.len;
    cache.held -= p.len;
    return p;
}

/* Up to `n` pieces to unmap once the lock is released. */
typedef struct {
    Piece p[2 * MAX_PIECES + 2];
    int n;
} Unmap;

/* Cut a piece to `len` bytes, keeping the rest (unless `whole` and the rest is under a
 * quarter of `len`: the block then keeps it, as a class block keeps its rounding, so that
 * requests of wandering sizes reuse one piece without a system call). */
static void cut_to(Piece *p, size_t len, int whole, Unmap *u)
{
    if (p->len > len && !(whole && p->len - len < len / 4)) {
        Piece rest = {p->at + len, p->len - len};
        if (rest.len < CACHE_MIN || !pool_keep(rest))
            u->p[u->n++] = rest;
        p->len = len;
    }
}

/* A block from the cached pieces and, if `fresh` or they are not enough, fresh pages; NULL
 * when they are not enough and not `fresh`. */
static void *map_get(size_t size, int zero, int fresh)
{
    size_t pg = page_bytes();
    if (size > SIZE_MAX - sizeof(Block) - pg)
        return NULL;
    size_t need = (sizeof(Block) + size + pg - 1) / pg * pg;
    Piece got[MAX_PIECES];
    int ng = 0;
    size_t have = 0;
    Unmap u = {.n = 0};
    PyThread_acquire_lock(cache_lock, WAIT_LOCK);
    if (!fresh && pool.bytes < need) {
        PyThread_release_lock(cache_lock);
        return NULL;
    }
    size_t best = pool.n;
    for (size_t k = 0; k < pool.n; k++)
        if (pool.at[k].len >= need && (best == pool.n || pool.at[k].len < pool.at[best].len))
            best = k;
    if (best < pool.n) {   /* one piece is enough */
        got[ng] = pool_take(best);
        cut_to(&got[ng], need, 1, &u);
        have = got[ng++].len;
    } else {               /* the largest pieces first */
        while (have < need && pool.n && ng < MAX_PIECES - 1) {
            size_t big = 0;
            for (size_t k = 1; k < pool.n; k++)
                if (pool.at[k].len > pool.at[big].len)
                    big = k;
            got[ng] = pool_take(big);
            cut_to(&got[ng], need - have, 0, &u);
            have += got[ng++].len;
        }
    }
    if (have)
        cache.hits++;
    else
        cache.misses++;
    if (have < need) {
        /* Fresh pages: paid for by cached class blocks, as a class block's are (this
         * cache's pages are all in use by now). */
        cache.fresh += need - have;
        if (cache.held >= need - have)
            release_other(-1, need - have);
    }
    PyThread_release_lock(cache_lock);
    for (int k = 0; k < u.n; k++)
        munmap(u.p[k].at, u.p[k].len);

    char *base;
    Piece list[MAX_PIECES];
    int nl = 0;
    if (ng == 1 && have >= need) {
        base = got[0].at;
        need = have;
        list[nl++] = got[0];
    } else {
        base = mmap(NULL, need, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
        if (base == MAP_FAILED) {
            for (int k = 0; k < ng; k++)
                munmap(got[k].at, got[k].len);
            return NULL;
        }
        size_t off = 0;
        for (int k = 0; k < ng; k++) {
            void *to = mremap(got[k].at, got[k].len, got[k].len, MREMAP_MAYMOVE | MREMAP_FIXED,
                              base + off);
            if (to == MAP_FAILED)   /* the fresh pages stay where they are: zeros */
                munmap(got[k].at, got[k].len);
            list[nl++] = (Piece){base + off, got[k].len};
            off += got[k].len;
        }
        if (off < need) {
            list[nl++] = (Piece){base + off, need - off};
#ifdef MADV_POPULATE_WRITE
            /* The fresh pages faulted in by one call rather than a fault each as they are
             * first written (the blocks asked for are filled at once): a fifth less kernel
             * time in the warehouse's build (an error, on kernels before 5.14, changes
             * nothing: they fault in as before). */
            madvise(base + off, need - off, MADV_POPULATE_WRITE);
#endif
        }
    }
    Block *b = (Block *)base;
    if (zero && have > sizeof(Block)) {   /* the reused pages hold old data; fresh are zero */
        size_t dirty = have - sizeof(Block);
        memset(b + 1, 0, dirty < size ? dirty : size);
    }
    b->cls = need;
    b->req = size;
    b->next = NULL;
    b->mark = MAP_MARK;
    b->pieces = NULL;
    b->npieces = (size_t)nl;
    if (nl > 1) {
        b->pieces = malloc((size_t)nl * sizeof(Piece));
        if (!b->pieces) {   /* no list: the block cannot be given back piece by piece */
            for (int k = 0; k < nl; k++)
                munmap(list[k].at, list[k].len);
            return NULL;
        }
        memcpy(b->pieces, list, (size_t)nl * sizeof(Piece));
    }
    return b + 1;
}

static void map_put(Block *b)
{
    Piece one = {(char *)b, b->cls}, *list = b->pieces ? b->pieces : &one;
    size_t n = b->npieces;
    Piece *drop = b->pieces;   /* the list outlives the header (unmapped below, maybe) */
    Piece lost[MAX_PIECES];
    int nl = 0;
    PyThread_acquire_lock(cache_lock, WAIT_LOCK);
    for (size_t k = 0; k < n; k++)
        if (!pool_keep(list[k]))
            lost[nl++] = list[k];
    PyThread_release_lock(cache_lock);
    for (int k = 0; k < nl; k++)
        munmap(lost[k].at, lost[k].len);
    free(drop);
}

static void pool_release(void)   /* under the lock */
{
    for (size_t k = 0; k < pool.n; k++) {
        munmap(pool.at[k].at, pool.at[k].len);
        cache.held -= pool.at[k].len;
    }
    pool.n = 0;
    pool.bytes = 0;
}
#endif

static void release_all(void)
{
    for (int c = 0; c < N_CLASSES; c++) {
        while (cache.free[c]) {
            Block *b = cache.free[c];
            cache.free[c] = b->next;
            cache.held -= b->cls;
            free(b);
        }
    }
#if MAPPED
    pool_release();
#endif
}

/* Release cached blocks of other classes worth `want` bytes: one block of the smallest class
 * that is enough alone, else the smallest blocks first. */
static void release_other(int keep, size_t want)
{
    size_t got = 0;
    for (int c = keep + 1; c < N_CLASSES; c++) {
        Block *b = cache.free[c];
        if (b && b->cls >= want) {
            cache.free[c] = b->next;
            cache.held -= b->cls;
            cache.released += b->cls;
            free(b);
            return;
        }
    }
    for (int c = 0; c < N_CLASSES && got < want; c++) {
        if (c == keep)
            continue;
        while (cache.free[c] && got < want) {
            Block *b = cache.free[c];
            cache.free[c] = b->next;
            cache.held -= b->cls;
            cache.released += b->cls;
            got += b->cls;
            free(b);
        }
    }
}

static void *cache_get(size_t size, int zero)
{
#if MAPPED
    /* Past glibc's largest mmap threshold a block is a fresh mapping anyway; below it, a
     * block the cached pieces cannot cover comes from malloc, whose heap may hold pages
     * faulted in already. */
    if (size >= MAP_FRESH - sizeof(Block))
        return map_get(size, zero, 1);
    if (size >= MAP_MIN - sizeof(Block)) {
        void *p = map_get(size, zero, 0);
        if (p)
            return p;
    }
#endif
    size_t bytes = size;
    Block *b = NULL;
    if (size >= CACHE_MIN) {
        int c = class_of(size, &bytes);
        if (c >= 0 && c < N_CLASSES) {
            PyThread_acquire_lock(cache_lock, WAIT_LOCK);
            /* Its class, else a block of the next classes (at most twice the size). */
            for (int q = c; q < c + 9 && q < N_CLASSES && !b; q++) {
                b = cache.free[q];
                if (b) {
                    cache.free[q] = b->next;
                    cache.held -= b->cls;
                }
            }
            if (b) {
                cache.hits++;
            } else {   /* a fresh block: paid for by cached ones, if there are */
                cache.misses++;
                cache.fresh += bytes;
                if (cache.held >= bytes)
                    release_other(c, bytes);
            }
            PyThread_release_lock(cache_lock);
            if (b) {
                b->req = size;
                b->next = NULL;
                if (zero)
                    memset(b + 1, 0, size);
                return b + 1;
            }
        } else {
            bytes = size;
        }
    }
    b = zero ? calloc(1, sizeof(Block) + bytes) : malloc(sizeof(Block) + bytes);
    if (!b)
        return NULL;
    b->cls = bytes;
    b->req = size;
    b->next = NULL;
    b->mark = CACHE_MARK;
    b->pieces = NULL;
    b->npieces = 0;
    return b + 1;
}

static void cache_put(Block *b)
{
#if MAPPED
    if (b->mark == MAP_MARK) {
        map_put(b);
        return;
    }
#endif
    if (b->cls >= CACHE_MIN) {
        size_t bytes;
        int c = class_of(b->cls, &bytes);
        PyThread_acquire_lock(cache_lock, WAIT_LOCK);
        if (cache.on && bytes == b->cls && c < N_CLASSES && cache.held + b->cls <= cache.budget) {
            b->next = cache.free[c];
            cache.free[c] = b;
            cache.held += b->cls;
            PyThread_release_lock(cache_lock);
            return;
        }
        PyThread_release_lock(cache_lock);
    }
    free(b);
}

static void *h_malloc(void *ctx, size_t size) { (void)ctx; return cache_get(size, 0); }

static void *h_calloc(void *ctx, size_t nelem, size_t elsize)
{
    (void)ctx;
    if (elsize && nelem > (SIZE_MAX - sizeof(Block)) / elsize)
        return NULL;
    return cache_get(nelem * elsize, 1);
}

static void h_free(void *ctx, void *ptr, size_t size)
{
    (void)ctx;
    (void)size;
    if (ptr)
        cache_put((Block *)ptr - 1);
}

static void *h_realloc(void *ctx, void *ptr, size_t new_size)
{
    (void)ctx;
    if (!ptr)
        return cache_get(new_size, 0);
    Block *b = (Block *)ptr - 1;
    size_t room = b->mark == MAP_MARK ? b->cls - sizeof(Block) : b->cls;
    if (new_size <= room && (room < CACHE_MIN || new_size >= room / 2)) {
        b->req = new_size;
        return ptr;
    }
    void *q = cache_get(new_size, 0);
    if (!q)
        return NULL;
    memcpy(q, ptr, b->req < new_size ? b->req : new_size);
    cache_put(b);
    return q;
}

static NpHandler cache_handler = {"synth_cache", 1, {NULL, h_malloc, h_calloc, h_realloc, h_free}};

static void **np_api(void)
{
    static void **api = NULL;
    if (api)
        return api;
    PyObject *m = PyImport_ImportModule("numpy._core._multiarray_umath");
    if (!m) {
        PyErr_Clear();
        m = PyImport_ImportModule("numpy.core._multiarray_umath");
    }
    if (!m)
        return NULL;
    PyObject *c = PyObject_GetAttrString(m, "_ARRAY_API");
    Py_DECREF(m);
    if (!c)
        return NULL;
    void **a = PyCapsule_GetPointer(c, NULL);
    Py_DECREF(c);   /* the module keeps the table */
    if (!a)
        return NULL;
    /* PyArray_GetNDArrayCFeatureVersion (API 211) >= NPY_1_22_API_VERSION: the handlers */
    unsigned int (*feature)(void) = (unsigned int (*)(void))a[211];
    if (feature() < 0x0000000f) {
        PyErr_SetString(PyExc_RuntimeError, "numpy older than 1.22: no memory handlers");
        return NULL;
    }
    api = a;
    return api;
}

/* use_cache(budget): make the caching allocator numpy's in this context (budget bytes held
 * at most); returns the handler it replaces, for restore_handler. */
static PyObject *py_use_cache(PyObject *self, PyObject *args)
{
    (void)self;
    unsigned long long budget;
    if (!PyArg_ParseTuple(args, "K", &budget))
        return NULL;
    void **api = np_api();
    if (!api)
        return NULL;
    if (!cache_lock && !(cache_lock = PyThread_allocate_lock()))
        return PyErr_NoMemory();
    PyObject *cap = PyCapsule_New(&cache_handler, "mem_handler", NULL);
    if (!cap)
        return NULL;
    PyThread_acquire_lock(cache_lock, WAIT_LOCK);
    cache.on = 1;
    cache.budget = (size_t)budget;
    PyThread_release_lock(cache_lock);
    PyObject *(*set_handler)(PyObject *) = (PyObject * (*)(PyObject *)) api[304];
    PyObject *old = set_handler(cap);
    Py_DECREF(cap);
    return old;
}

/* restore_handler(old): put back the handler use_cache returned and release the cache (the
 * blocks still in use go back to the system when numpy frees them). Returns (hits, misses,
 * bytes allocated fresh, bytes released to pay for them) since use_cache. */
static PyObject *py_restore_handler(PyObject *self, PyObject *args)
{
    (void)self;
    PyObject *old;
    if (!PyArg_ParseTuple(args, "O", &old))
        return NULL;
    void **api = np_api();
    if (!api)
        return NULL;
    PyObject *(*set_handler)(PyObject *) = (PyObject * (*)(PyObject *)) api[304];
    PyObject *mine = set_handler(old);
    if (!mine)
        return NULL;
    Py_DECREF(mine);
    size_t hits = 0, misses = 0, fresh = 0, released = 0;
    if (cache_lock) {
        PyThread_acquire_lock(cache_lock, WAIT_LOCK);
        cache.on = 0;
        release_all();
        hits = cache.hits;
        misses = cache.misses;
        fresh = cache.fresh;
        released = cache.released;
        cache.hits = cache.misses = cache.fresh = cache.released = 0;
        PyThread_release_lock(cache_lock);
    }
    return Py_BuildValue("(nnnn)", (Py_ssize_t)hits, (Py_ssize_t)misses, (Py_ssize_t)fresh,
                         (Py_ssize_t)released);
}

/* The field layout numpy's arrays have had since 1.7 (numpy/ndarraytypes.h,
 * PyArrayObject_fields): the data pointer follows the object header. */
typedef struct {
    PyObject_HEAD
    char *data;
    int nd;
    Py_ssize_t *dimensions, *strides;
    PyObject *base, *descr;
    int flags;
} NpArrayHead;

#define NP_C_CONTIGUOUS 0x0001

/* pointers(*args) -> args with each numpy array of one or more dimensions replaced by its
 * data address (an int), for a ctypes call: what ``a.ctypes.data`` gives at a twentieth of
 * its cost (that makes an object per call; a warehouse graph build made 700k of them). An
 * array that is not C-contiguous is a TypeError; other arguments pass as they are. */
static PyObject *py_pointers(PyObject *self, PyObject *const *args, Py_ssize_t n)
{
    (void)self;
    void **api = np_api();
    if (!api)
        return NULL;
    PyTypeObject *array_type = (PyTypeObject *)api[2];
    PyObject *out = PyTuple_New(n);
    if (!out)
        return NULL;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *a = args[i], *v;
        if (!PyObject_TypeCheck(a, array_type) || ((NpArrayHead *)a)->nd == 0) {
            Py_INCREF(a);   /* a 0-d array stays itself: ctypes refuses it, as it did before */
            v = a;
        } else if (((NpArrayHead *)a)->flags & NP_C_CONTIGUOUS) {
            v = PyLong_FromVoidPtr(((NpArrayHead *)a)->data);
            if (!v) {
                Py_DECREF(out);
                return NULL;
            }
        } else {
            Py_DECREF(out);
            PyErr_Format(PyExc_TypeError, "pointers: argument %zd is not C-contiguous", i);
            return NULL;
        }
        PyTuple_SET_ITEM(out, i, v);
    }
    return out;
}

static PyMethodDef kernels_methods[] = {
    {"pointers", (PyCFunction)(void (*)(void))py_pointers, METH_FASTCALL,
     "pointers(*args) -> args, each numpy array (C-contiguous) replaced by its address."},
    {"use_cache", py_use_cache, METH_VARARGS,
     "use_cache(budget) -> old handler: numpy's arrays of 64 KB and more from a cache of "
     "freed blocks (at most budget bytes held)."},
    {"restore_handler", py_restore_handler, METH_VARARGS,
     "restore_handler(old) -> (hits, misses, fresh, released): the handler back, the cache "
     "released."},
    {NULL, NULL, 0, NULL}};

/* A module for the import system to find (the functions above are called through ctypes). */
static struct PyModuleDef kernels_module = {PyModuleDef_HEAD_INIT, "_kernels",
                                            "Compiled per-pair loops (see synth._native).", -1,
                                            kernels_methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__kernels(void) { return PyModule_Create(&kernels_module); }
