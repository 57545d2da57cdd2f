/* hmpc_tree: the stage-wise branch and bound of toolbox/backends/bnb.py in C, over DAQP
 * QPs with a persistent workspace, every prune proven (see hmpc_tree.h).
 *
 * The steps, in the order of hmpc_tree_solve:
 *   1. integer bounds of the binaries, trivial infeasibility (as common.py);
 *   2. groups of binaries by stage and their admissible patterns (as bnb._Tree); a group
 *      with one admissible pattern is fixed, one with none proves infeasibility;
 *   3. fixed variables substituted, rows of fixed variables checked (as qp.ConvexQP);
 *   4. the relaxation: Hp = H + diag(mu) on the free binaries, fp = f - mu/2, so that
 *      0.5 x'Hp x + fp'x equals the cost at every 0/1 point.  mu = eps (the curvature
 *      of common.relaxation) makes Hp positive definite where H is singular in the
 *      binaries; with tightening, mu = eps - t diag(H) moves curvature of the binaries
 *      into the linear term (x^2 = x on 0/1), which raises every relaxation (x^2 <= x on
 *      [0, 1]) as far as Hp stays positive definite (t from the largest eigenvalue of
 *      D^1/2 (H + eps)^-1 D^1/2, checked by a Cholesky factorization);
 *   5. depth-first search, children nearest to the parent's relaxation first, each QP
 *      continued from its parent's DAQP state (working set, multipliers and LDL factors
 *      kept per depth; the branched binaries enter as equalities), else warm-started
 *      from its parent's working set (bounds-only DAQP updates);
 *   6. every relaxation's answer is judged by a KKT check with DAQP's multipliers, which
 *      gives a proven lower bound J'(y) >= L for every feasible y (qp.check_kkt), and
 *      J'(y) >= L + 0.5 (y - x)'Hp (y - x), so a child that fixes binaries S to p has
 *      the bound L + 0.5 d'[(Hp^-1)_SS]^-1 d, d = p - x_S, before its QP is solved;
 *      DAQP's "infeasible" counts only with a Farkas certificate checked here (row
 *      weights from DAQP's singular direction, else from a least-violation QP).
 * A node without a certified answer ends the search with HMPC_UNRESOLVED (the Python
 * backend then hands the problem to bnb).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "api.h"
#include "utils.h"          /* daqp_update_ldp */
#include "hmpc_tree.h"

#define FEAS_TOL 1e-6           /* qp.FEAS_TOL */
#define GAP_TOL 1e-8            /* qp.GAP_TOL */
#define INTEGRAL_TOL 1e-9       /* bnb.INTEGRAL_TOL */
#define PRUNE_TOL 1e-9          /* bnb: 1e-9 (1 + |best|) */
#define BINARY_CURVATURE 1e-4   /* common.BINARY_CURVATURE */
#define CURVATURE_TOL 1e-9      /* daqp.CURVATURE_TOL */
#define MAX_CHILDREN 64         /* bnb.MAX_CHILDREN */
#define TIGHTEN_FRACTION 0.9    /* of the largest admissible shift */
#define BIG 1e30                /* DAQP's infinity */
#define SNAPSHOT_BYTES ((size_t)64 << 20)   /* kept DAQP states per solve, at most */
#define VERSION 7

#define QP_OPTIMAL 0
#define QP_INFEASIBLE 1
#define QP_FAILED 2
#define CUTOFF_EXIT 100         /* daqp_node: DAQP stopped at the cutoff (t->cutoff) */

int hmpc_tree_version(void) { return VERSION; }

static double now_s(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static int within(double v, double lo, double hi) {
    return v >= lo - FEAS_TOL * (1.0 + fabs(lo)) && v <= hi + FEAS_TOL * (1.0 + fabs(hi));
}

/* violation of lo <= v <= hi relative to 1 + |bound| (qp.violation) */
static double violation(double v, double lo, double hi) {
    double a = lo - v > 0.0 ? (lo - v) / (1.0 + fabs(lo)) : 0.0;
    double b = v - hi > 0.0 ? (v - hi) / (1.0 + fabs(hi)) : 0.0;
    if (v != v) return INFINITY;
    return a > b ? a : b;
}

static double clip(double v) { return v > BIG ? BIG : (v < -BIG ? -BIG : v); }

/* sum a[i] b[i] in four interleaved sums (the chains of one sum bound a dot product) */
static double dot4(const double *a, const double *b, int n) {
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    int i = 0;
    for (; i + 4 <= n; i += 4) {
        s0 += a[i] * b[i]; s1 += a[i + 1] * b[i + 1];
        s2 += a[i + 2] * b[i + 2]; s3 += a[i + 3] * b[i + 3];
    }
    for (; i < n; i++) s0 += a[i] * b[i];
    return (s0 + s1) + (s2 + s3);
}

/* Cholesky factor L (lower, row-major) of S - shift I; returns 0 if not positive definite */
static int cholesky(const double *S, int n, double shift, double *L) {
    int i, j;
    for (i = 0; i < n; i++) {
        for (j = 0; j <= i; j++) {
            double s = S[(size_t)i * n + j] - (i == j ? shift : 0.0)
                       - dot4(L + (size_t)i * n, L + (size_t)j * n, j);
            if (i == j) {
                if (!(s > 0.0)) return 0;
                L[(size_t)i * n + i] = sqrt(s);
            } else {
                L[(size_t)i * n + j] = s / L[(size_t)j * n + j];
            }
        }
        for (j = i + 1; j < n; j++) L[(size_t)i * n + j] = 0.0;
    }
    return 1;
}

/* z = L^-1 e_c (forward substitution from row c) */
static void unit_solve(const double *L, int n, int c, double *z) {
    int i, k;
    for (i = 0; i < c; i++) z[i] = 0.0;
    for (i = c; i < n; i++) {
        double s = i == c ? 1.0 : 0.0;
        for (k = c; k < i; k++) s -= L[(size_t)i * n + k] * z[k];
        z[i] = s / L[(size_t)i * n + i];
    }
}

/* --------------------------------------------------------------------------- memory */
struct hmpc_tree_memory {
    int nf, nfb, cap_nn, cap_lp, cap_mu, cap_nfb;   /* the cached relaxation (nf > 0) */
    double *Hr, *Lp, *mu, theta;
    double last_theta;                /* the shift of the last solve (0: none yet) */
    int *fb_red;
    int nws, cap_ws;                  /* the last root's working set */
    int *ws_row, *ws_id, *ws_lower;   /* row (1) or bound (0), row id or variable, side */
    int root_answered;                /* the last root's relaxation was the answer
                                       * (certified and integral): predicted_root is tried */
};

hmpc_tree_memory *hmpc_tree_memory_new(void) {
    return calloc(1, sizeof(hmpc_tree_memory));
}

void hmpc_tree_memory_free(hmpc_tree_memory *mem) {
    if (!mem) return;
    free(mem->Hr); free(mem->Lp); free(mem->mu); free(mem->fb_red);
    free(mem->ws_row); free(mem->ws_id); free(mem->ws_lower);
    free(mem);
}

/* ------------------------------------------------------------------------ workspace */
typedef struct {
    const hmpc_problem *p;
    hmpc_result *res;
    hmpc_tree_memory *mem;
    int n, m, nb;
    /* binaries */
    double *lo, *hi;        /* integer bounds (nb) */
    int *kind;              /* n: -1 continuous, else position k among the binaries */
    /* groups that are branched, their members (positions k) and patterns */
    int ng, *g_start, *g_len, *g_members, *g_npat, *g_pat;
    double *pats;           /* patterns: g_npat[g] rows of g_len[g] values */
    /* the reduced problem (fixed variables substituted) */
    int nf, *free_, *pos;   /* free variables (original index), pos: reduced or -1 */
    double *xfix;           /* n: fixed values (0 for free variables) */
    double *Hp, *fp, cr;    /* relaxation cost over the free variables */
    int mr, *rows;          /* rows kept (original index) */
    double *Ar, *lor, *hir; /* their coefficients on the free variables and bounds */
    double *lbf, *ubf;      /* bounds of the free variables (binaries: integer bounds) */
    int nfb, *fb_red, *fb_k;/* free binaries: reduced position, position k */
    int *k_fb;              /* nb: free binary index j or -1 */
    double *Lp;             /* Cholesky factor of Hp (less a tiny shift) */
    double *zcol;           /* nfb x nf: Lp^-1 e_j, computed when first needed */
    int *zdone;
    /* DAQP */
    DAQPProblem qp;
    DAQPWorkspace work;
    DAQPSettings settings;
    int ready;
    int resumed_now;        /* the last daqp_node continued from the kept state */
    int hot_ok;             /* the workspace holds a completed optimal solve of the node
                             * QP with the binaries' bounds in bu/bl (hot_switch) */
    int ws_is;              /* the workspace is the snapshot of this depth (-1: none) */
    int snap_state;         /* snapshots: 0 not yet allocated, 1 ready, -1 no memory */
    int snap_cap, *snap_ok, *snap_k, *snap_ws;   /* see snapshot(): per depth, the flags,
                             * sizes, and the working set and constraint states */
    double **snap_ld;       /* per depth: multipliers, D, L, the binaries' bounds and d */
    size_t *snap_len, snap_bytes;
    double *bu, *bl, *xq, *xkeep, *lam;
    int *sense, *sense0;
    /* search */
    double *nlo, *nhi;      /* node bounds of the free binaries (nfb) */
    int *ws;                /* (ng + 1) saved working sets (sense flags, nf + mr each) */
    double *inc_x, inc_cost, inc_lower;
    int have_inc;
    int claimed;            /* the last node QP: DAQP said infeasible, no proof found */
    double cutoff;          /* the node QP may stop once DAQP's bound reaches it: the
                             * incumbent's pruning margin (INFINITY: none) */
    double t_end;
    /* scratch */
    double *r, *tmp, *y;
    /* allocations */
    void *blocks[128];
    int nblocks;
} tree;

static void *take(tree *t, size_t count, size_t size) {
    void *p;
    if (t->nblocks >= 128) return NULL;
    p = calloc(count ? count : 1, size);
    if (p) t->blocks[t->nblocks++] = p;
    return p;
}

static void snapshots_free(tree *t);

static void release(tree *t) {
    int i;
    snapshots_free(t);
    if (t->ready) {
        t->work.settings = NULL;
        free_daqp_workspace(&t->work);
        free_daqp_ldp(&t->work);
        t->ready = 0;
    }
    for (i = 0; i < t->nblocks; i++) free(t->blocks[i]);
    t->nblocks = 0;
}

/* ------------------------------------------------------ 1. bounds, trivial checks */
static int trivial(tree *t) {
    const hmpc_problem *p = t->p;
    int i, j, k;
    for (k = 0; k < t->nb; k++) {
        double lb = p->lbx[p->binary[k]], ub = p->ubx[p->binary[k]];
        if (lb > ub) { t->lo[k] = 1.0; t->hi[k] = 0.0; }
        else { t->lo[k] = ceil(lb - 1e-9); t->hi[k] = floor(ub + 1e-9); }
    }
    for (i = 0; i < t->n; i++) if (p->lbx[i] > p->ubx[i]) return 1;
    for (k = 0; k < t->nb; k++) if (t->lo[k] > t->hi[k]) return 1;
    for (i = 0; i < t->m; i++) if (p->lbA[i] > p->ubA[i]) return 1;
    for (i = 0; i < t->m; i++) {
        int zero = 1;
        for (j = 0; j < t->n; j++) if (p->A[(size_t)i * t->n + j] != 0.0) { zero = 0; break; }
        if (zero && (p->lbA[i] > FEAS_TOL || p->ubA[i] < -FEAS_TOL)) return 1;
    }
    return 0;
}

/* ------------------------------------------------------- 2. groups and patterns */
/* Rows whose nonzeros are only on binaries (and at least one). */
static int logic_row(const tree *t, int i) {
    int j, any = 0;
    const double *a = t->p->A + (size_t)i * t->n;
    for (j = 0; j < t->n; j++) {
        if (a[j] == 0.0) continue;
        if (t->kind[j] < 0) return 0;
        any = 1;
    }
    return any;
}

/* Patterns of members[0..len) within lo/hi satisfying the logic rows that lie inside
 * the group (own_rows); written to out (count x len), in the order of bnb._patterns. */
static int patterns(tree *t, const int *members, int len, const int *own, int nown,
                    double *out) {
    int freeidx[MAX_CHILDREN], nfree = 0, c, q, r, count = 0;
    for (q = 0; q < len; q++) if (t->lo[members[q]] < t->hi[members[q]]) freeidx[nfree++] = q;
    for (c = 0; c < (1 << nfree); c++) {
        double *pat = out + (size_t)count * len;
        int ok = 1;
        for (q = 0; q < len; q++) pat[q] = t->lo[members[q]];
        for (q = 0; q < nfree; q++) pat[freeidx[q]] = (double)((c >> (nfree - 1 - q)) & 1);
        for (r = 0; r < nown && ok; r++) {
            const double *a = t->p->A + (size_t)own[r] * t->n;
            double v = 0.0;
            for (q = 0; q < len; q++) v += a[t->p->binary[members[q]]] * pat[q];
            ok = within(v, t->p->lbA[own[r]], t->p->ubA[own[r]]);
        }
        if (ok) count++;
    }
    return count;
}

static int cmp_int(const void *a, const void *b) {
    int x = *(const int *)a, y = *(const int *)b;
    return (x > y) - (x < y);
}

/* Returns 0, or -1 (infeasible: a group without a pattern; t->res->aux = the group's
 * first binary), -3 (no memory). */
static int groups(tree *t) {
    const hmpc_problem *p = t->p;
    int nb = t->nb, k, q, i, ns = 0, *st, *members, *own, nown, nlogic = 0, *logic;
    int *inside;
    double *pat;
    st = take(t, nb, sizeof(int));
    members = take(t, nb, sizeof(int));
    logic = take(t, t->m, sizeof(int));
    own = take(t, t->m, sizeof(int));
    inside = take(t, t->n, sizeof(int));
    t->g_start = take(t, nb + 1, sizeof(int));
    t->g_len = take(t, nb + 1, sizeof(int));
    t->g_members = take(t, nb + 1, sizeof(int));
    t->g_npat = take(t, nb + 1, sizeof(int));
    t->g_pat = take(t, nb + 1, sizeof(int));
    t->pats = take(t, (size_t)nb * MAX_CHILDREN + 1, sizeof(double));
    pat = take(t, (size_t)MAX_CHILDREN * (nb + 1), sizeof(double));
    if (!st || !members || !logic || !own || !inside || !t->g_start || !t->g_len ||
        !t->g_members || !t->g_npat || !t->g_pat || !t->pats || !pat) return -3;
    for (i = 0; i < t->m; i++) if (logic_row(t, i)) logic[nlogic++] = i;
    /* distinct stages >= 0, ascending */
    for (k = 0; k < nb; k++) if (p->stage[k] >= 0) st[ns++] = p->stage[k];
    qsort(st, ns, sizeof(int), cmp_int);
    {
        int u = 0;
        for (k = 0; k < ns; k++) if (k == 0 || st[k] != st[k - 1]) st[u++] = st[k];
        ns = u;
    }
    t->ng = 0;
    {
        int used = 0, npat_total = 0, gi;
        int ngroups = ns;
        for (k = 0; k < nb; k++) if (p->stage[k] < 0) ngroups++;
        for (gi = 0; gi < ngroups; gi++) {
            int len = 0, nfree = 0, split, s;
            if (gi < ns) {
                for (k = 0; k < nb; k++) if (p->stage[k] == st[gi]) members[len++] = k;
            } else {
                int seen = -1;
                for (k = 0; k < nb; k++) if (p->stage[k] < 0 && ++seen == gi - ns) break;
                members[len++] = k;
            }
            for (q = 0; q < len; q++) if (t->lo[members[q]] < t->hi[members[q]]) nfree++;
            split = nfree > 6;              /* 2^free > MAX_CHILDREN: binary by binary */
            nown = 0;
            if (!split) {
                for (q = 0; q < t->n; q++) inside[q] = 0;
                for (q = 0; q < len; q++) inside[p->binary[members[q]]] = 1;
                for (i = 0; i < nlogic; i++) {
                    const double *a = p->A + (size_t)logic[i] * t->n;
                    int ok = 1, j;
                    for (j = 0; j < t->n && ok; j++) if (a[j] != 0.0 && !inside[j]) ok = 0;
                    if (ok) own[nown++] = logic[i];
                }
            }
            for (s = 0; s < (split ? len : 1); s++) {
                const int *mem = split ? members + s : members;
                int l = split ? 1 : len, cnt = patterns(t, mem, l, own, split ? 0 : nown, pat);
                if (cnt == 0) { t->res->aux = mem[0]; return -1; }
                if (cnt == 1) {             /* one admissible pattern: fixed */
                    for (q = 0; q < l; q++) t->lo[mem[q]] = t->hi[mem[q]] = pat[q];
                    continue;
                }
                {
                    int any_free = 0;
                    for (q = 0; q < l; q++) if (t->lo[mem[q]] < t->hi[mem[q]]) any_free = 1;
                    if (!any_free) continue;
                }
                t->g_start[t->ng] = used;
                t->g_len[t->ng] = l;
                t->g_npat[t->ng] = cnt;
                t->g_pat[t->ng] = npat_total;
                for (q = 0; q < l; q++) t->g_members[used + q] = mem[q];
                memcpy(t->pats + npat_total, pat, (size_t)cnt * l * sizeof(double));
                npat_total += cnt * l;
                used += l;
                t->ng++;
            }
        }
    }
    return 0;
}

/* --------------------------------------------------------------- 3. substitution */
/* Returns 0, or -1 (a row of fixed variables is violated: t->res->aux = the row). */
static int reduce(tree *t) {
    const hmpc_problem *p = t->p;
    int n = t->n, i, j, a, b;
    double *lbx = take(t, n, sizeof(double)), *ubx = take(t, n, sizeof(double));
    int *fixed = take(t, n, sizeof(int));
    t->pos = take(t, n, sizeof(int));
    t->free_ = take(t, n, sizeof(int));
    t->xfix = take(t, n, sizeof(double));
    t->rows = take(t, t->m, sizeof(int));
    t->k_fb = take(t, t->nb, sizeof(int));
    if (!lbx || !ubx || !fixed || !t->pos || !t->free_ || !t->xfix || !t->rows || !t->k_fb)
        return -3;
    for (i = 0; i < n; i++) { lbx[i] = p->lbx[i]; ubx[i] = p->ubx[i]; }
    for (a = 0; a < t->nb; a++) { lbx[p->binary[a]] = t->lo[a]; ubx[p->binary[a]] = t->hi[a]; }
    t->nf = 0;
    for (i = 0; i < n; i++) {
        fixed[i] = lbx[i] == ubx[i];
        t->xfix[i] = fixed[i] ? lbx[i] : 0.0;
        t->pos[i] = fixed[i] ? -1 : t->nf;
        if (!fixed[i]) t->free_[t->nf++] = i;
    }
    {
        int nf = t->nf;
        t->Hp = take(t, (size_t)nf * nf + 1, sizeof(double));
        t->fp = take(t, nf + 1, sizeof(double));
        t->lbf = take(t, nf + 1, sizeof(double));
        t->ubf = take(t, nf + 1, sizeof(double));
        t->Ar = take(t, (size_t)t->m * nf + 1, sizeof(double));
        t->lor = take(t, t->m + 1, sizeof(double));
        t->hir = take(t, t->m + 1, sizeof(double));
        t->fb_red = take(t, t->nb + 1, sizeof(int));
        t->fb_k = take(t, t->nb + 1, sizeof(int));
        if (!t->Hp || !t->fp || !t->lbf || !t->ubf || !t->Ar || !t->lor || !t->hir ||
            !t->fb_red || !t->fb_k) return -3;
        for (a = 0; a < nf; a++) {
            int ia = t->free_[a];
            double s = p->f[ia];
            for (b = 0; b < nf; b++) t->Hp[(size_t)a * nf + b] = p->H[(size_t)ia * n + t->free_[b]];
            for (j = 0; j < n; j++) if (fixed[j]) s += p->H[(size_t)ia * n + j] * t->xfix[j];
            t->fp[a] = s;
            t->lbf[a] = lbx[ia];
            t->ubf[a] = ubx[ia];
        }
        t->cr = p->c;
        for (i = 0; i < n; i++) {
            double hv = 0.0;
            if (!fixed[i]) continue;
            for (j = 0; j < n; j++) if (fixed[j]) hv += p->H[(size_t)i * n + j] * t->xfix[j];
            t->cr += p->f[i] * t->xfix[i] + 0.5 * t->xfix[i] * hv;
        }
        t->mr = 0;
        for (i = 0; i < t->m; i++) {
            const double *row = p->A + (size_t)i * n;
            double shift = 0.0, lo, hi;
            int nonzero = 0;
            for (j = 0; j < n; j++) {
                if (row[j] == 0.0) continue;
                if (fixed[j]) shift += row[j] * t->xfix[j];
                else nonzero = 1;
            }
            lo = p->lbA[i] - shift;
            hi = p->ubA[i] - shift;
            if (!nonzero) {
                if (!within(0.0, lo, hi)) { t->res->aux = i; return -1; }
                continue;
            }
            if (!isfinite(lo) && !isfinite(hi)) continue;
            for (b = 0; b < nf; b++) t->Ar[(size_t)t->mr * nf + b] = row[t->free_[b]];
            t->lor[t->mr] = lo;
            t->hir[t->mr] = hi;
            t->rows[t->mr++] = i;
        }
        t->nfb = 0;
        for (a = 0; a < t->nb; a++) {
            int r = t->pos[p->binary[a]];
            t->k_fb[a] = -1;
            if (r < 0) continue;
            t->k_fb[a] = t->nfb;
            t->fb_red[t->nfb] = r;
            t->fb_k[t->nfb++] = a;
        }
    }
    return 0;
}

/* ------------------------------------------------------------- 4. the relaxation */
/* mu (nfb) and theta of the relaxation, and Lp = chol(Hr + diag(mu) - tol I); returns 1,
 * 0 when Hr with eps on the binaries is not positive definite, -3 without memory. */
static int curvature(tree *t, double *mu) {
    int nf = t->nf, nfb = t->nfb, j, i, it;
    double scale = 1.0, eps, tol, theta = 0.0;
    double *Heps, *z, *B, *v, *w, *D;
    for (i = 0; i < nf; i++) {
        double d = fabs(t->Hp[(size_t)i * nf + i]);
        if (d > scale) scale = d;
    }
    eps = BINARY_CURVATURE * scale;
    tol = CURVATURE_TOL * scale;
    Heps = take(t, (size_t)nf * nf + 1, sizeof(double));
    D = take(t, nfb + 1, sizeof(double));
    if (!Heps || !D) return -3;
    memcpy(Heps, t->Hp, (size_t)nf * nf * sizeof(double));
    for (j = 0; j < nfb; j++) {
        int r = t->fb_red[j];
        D[j] = t->Hp[(size_t)r * nf + r] > 0.0 ? t->Hp[(size_t)r * nf + r] : 0.0;
        Heps[(size_t)r * nf + r] += eps;
    }
    if (t->p->tighten && nfb > 0 && t->mem && t->mem->last_theta > 0.0) {
        /* the shift of the last solve, if this Hessian admits it too (one factorization;
         * it implies the convexity checked below) */
        double th = t->mem->last_theta;
        for (j = 0; j < nfb; j++) {
            int r = t->fb_red[j];
            Heps[(size_t)r * nf + r] -= th * D[j];
        }
        if (cholesky(Heps, nf, tol, t->Lp)) {
            for (j = 0; j < nfb; j++) mu[j] = eps - th * D[j];
            t->res->theta = th;
            return 1;
        }
        for (j = 0; j < nfb; j++) {
            int r = t->fb_red[j];
            Heps[(size_t)r * nf + r] += th * D[j];
        }
    }
    if (!cholesky(Heps, nf, tol, t->Lp)) return 0;
    if (t->p->tighten && nfb > 0) {
        z = take(t, (size_t)nfb * nf + 1, sizeof(double));
        B = take(t, (size_t)nfb * nfb + 1, sizeof(double));
        v = take(t, nfb + 1, sizeof(double));
        w = take(t, nfb + 1, sizeof(double));
        if (!z || !B || !v || !w) return -3;
        for (j = 0; j < nfb; j++) unit_solve(t->Lp, nf, t->fb_red[j], z + (size_t)j * nf);
        for (i = 0; i < nfb; i++)
            for (j = 0; j <= i; j++) {
                double sum = 0.0;
                int k, k0 = t->fb_red[i] > t->fb_red[j] ? t->fb_red[i] : t->fb_red[j];
                for (k = k0; k < nf; k++) sum += z[(size_t)i * nf + k] * z[(size_t)j * nf + k];
                sum *= sqrt(D[i] * D[j]);
                B[(size_t)i * nfb + j] = B[(size_t)j * nfb + i] = sum;
            }
        /* the largest eigenvalue of D^1/2 (Heps^-1)_bb D^1/2 by power iteration; the
         * shift it allows is checked below by factorizing the shifted matrix */
        {
            double lam = 0.0;
            for (j = 0; j < nfb; j++) v[j] = 1.0;
            for (it = 0; it < 100; it++) {
                double nrm = 0.0, prev = lam, vn = 0.0;
                for (i = 0; i < nfb; i++) {
                    double sum = 0.0;
                    for (j = 0; j < nfb; j++) sum += B[(size_t)i * nfb + j] * v[j];
                    w[i] = sum;
                }
                for (i = 0; i < nfb; i++) { nrm += w[i] * w[i]; vn += v[i] * v[i]; }
                nrm = sqrt(nrm);
                if (!(nrm > 0.0)) { lam = 0.0; break; }
                lam = 0.0;
                for (i = 0; i < nfb; i++) lam += v[i] * w[i];
                lam /= vn;
                for (i = 0; i < nfb; i++) v[i] = w[i] / nrm;
                if (it > 5 && fabs(lam - prev) <= 1e-10 * lam) break;
            }
            theta = lam > 0.0 ? TIGHTEN_FRACTION / lam : 0.0;
        }
        for (it = 0; it < 6 && theta > 0.0; it++) {
            memcpy(Heps, t->Hp, (size_t)nf * nf * sizeof(double));
            for (j = 0; j < nfb; j++) {
                int r = t->fb_red[j];
                Heps[(size_t)r * nf + r] += eps - theta * D[j];
            }
            if (cholesky(Heps, nf, tol, t->Lp)) break;
            theta *= 0.5;
        }
        if (it == 6) theta = 0.0;
        if (theta == 0.0) {            /* back to eps only (positive definite, see above) */
            memcpy(Heps, t->Hp, (size_t)nf * nf * sizeof(double));
            for (j = 0; j < nfb; j++) Heps[(size_t)t->fb_red[j] * nf + t->fb_red[j]] += eps;
            if (!cholesky(Heps, nf, tol, t->Lp)) return 0;
        }
    }
    for (j = 0; j < nfb; j++) mu[j] = eps - theta * D[j];
    t->res->theta = theta;
    if (t->mem) t->mem->last_theta = theta;
    return 1;
}

static int grow(void **p, int *cap, int need, size_t size) {
    void *q;
    if (need <= *cap) return 1;
    q = realloc(*p, (size_t)(need + 1) * size);
    if (!q) return 0;
    *p = q;
    *cap = need;
    return 1;
}

static void remember_relaxation(tree *t, const double *mu) {
    hmpc_tree_memory *mem = t->mem;
    int nf = t->nf, nfb = t->nfb, nn = nf * nf;
    mem->nf = 0;                        /* invalid until complete */
    if (!grow((void **)&mem->Hr, &mem->cap_nn, nn, sizeof(double)) ||
        !grow((void **)&mem->Lp, &mem->cap_lp, nn, sizeof(double)) ||
        !grow((void **)&mem->mu, &mem->cap_mu, nfb, sizeof(double)) ||
        !grow((void **)&mem->fb_red, &mem->cap_nfb, nfb, sizeof(int))) return;
    memcpy(mem->Hr, t->Hp, (size_t)nn * sizeof(double));
    memcpy(mem->Lp, t->Lp, (size_t)nn * sizeof(double));
    memcpy(mem->mu, mu, (size_t)nfb * sizeof(double));
    memcpy(mem->fb_red, t->fb_red, (size_t)nfb * sizeof(int));
    mem->theta = t->res->theta;
    mem->nf = nf;
    mem->nfb = nfb;
}

/* Hp, fp of the relaxation (exact at 0/1) and the factor Lp; from the memory when the
 * reduced Hessian and its free binaries are those of its last solve.  Returns as
 * curvature(). */
static int relaxation(tree *t) {
    int nf = t->nf, nfb = t->nfb, j, flag;
    hmpc_tree_memory *mem = t->mem;
    double *mu = take(t, nfb + 1, sizeof(double));
    size_t nn = (size_t)nf * nf;
    t->Lp = take(t, nn + 1, sizeof(double));
    t->zcol = take(t, (size_t)nfb * nf + 1, sizeof(double));
    t->zdone = take(t, nfb + 1, sizeof(int));
    if (!mu || !t->Lp || !t->zcol || !t->zdone) return -3;
    if (mem && t->p->tighten && nf > 0 && mem->nf == nf && mem->nfb == nfb &&
        !memcmp(mem->fb_red, t->fb_red, (size_t)nfb * sizeof(int)) &&
        !memcmp(mem->Hr, t->Hp, nn * sizeof(double))) {
        memcpy(t->Lp, mem->Lp, nn * sizeof(double));
        memcpy(mu, mem->mu, (size_t)nfb * sizeof(double));
        t->res->theta = mem->theta;
    } else {
        flag = curvature(t, mu);
        if (flag != 1) return flag;
        if (mem && t->p->tighten && nf > 0) remember_relaxation(t, mu);
    }
    for (j = 0; j < nfb; j++) {
        int r = t->fb_red[j];
        t->Hp[(size_t)r * nf + r] += mu[j];
        t->fp[r] -= 0.5 * mu[j];
    }
    return 1;
}

/* ----------------------------------------------------------------------- DAQP */
static int daqp_ready(tree *t) {
    int nf = t->nf, mt = t->nf + t->mr, i;
    t->bu = take(t, mt + 1, sizeof(double));
    t->bl = take(t, mt + 1, sizeof(double));
    t->xq = take(t, nf + 1, sizeof(double));
    t->xkeep = take(t, nf + 1, sizeof(double));
    t->lam = take(t, mt + 1, sizeof(double));
    t->sense = take(t, mt + 1, sizeof(int));
    t->sense0 = take(t, mt + 1, sizeof(int));
    if (!t->bu || !t->bl || !t->xq || !t->xkeep || !t->lam || !t->sense || !t->sense0) return -3;
    for (i = 0; i < nf; i++) { t->bu[i] = clip(t->ubf[i]); t->bl[i] = clip(t->lbf[i]); }
    for (i = 0; i < t->mr; i++) { t->bu[nf + i] = clip(t->hir[i]); t->bl[nf + i] = clip(t->lor[i]); }
    for (i = 0; i < mt; i++) t->sense0[i] = t->bl[i] == t->bu[i] ? 5 : 0;
    t->qp.n = nf; t->qp.m = mt; t->qp.ms = nf;
    t->qp.H = t->Hp; t->qp.f = t->fp; t->qp.A = t->Ar;
    t->qp.bupper = t->bu; t->qp.blower = t->bl; t->qp.sense = t->sense;
    t->qp.break_points = NULL; t->qp.nh = 0; t->qp.problem_type = 0;
    daqp_default_settings(&t->settings);
    t->settings.eq_reduction = DAQP_EQ_REDUCTION_OFF;
    return 0;
}

/* Node bounds of the free binaries into bu/bl/sense; warm: saved flags or NULL. */
static void node_data(tree *t, const int *warm) {
    int mt = t->nf + t->mr, i, j;
    memcpy(t->sense, t->sense0, (size_t)mt * sizeof(int));
    for (j = 0; j < t->nfb; j++) {
        int r = t->fb_red[j];
        t->bu[r] = t->nhi[j];
        t->bl[r] = t->nlo[j];
        t->sense[r] = t->nlo[j] == t->nhi[j] ? 5 : 0;
    }
    if (warm)
        for (i = 0; i < mt; i++)
            if (!(t->sense[i] & 4) && (warm[i] & 1)) t->sense[i] |= warm[i] & 3;
}

/* Add bound r (a binary fixed at the node) to DAQP's working set as an equality.  Where
 * the working set implies the binary's value (the new row makes it singular), the
 * mutable constraint of largest weight in the dependency leaves the working set (a
 * dual feasible step: its multiplier is dropped), as a warm set-up would activate the
 * equalities first.  Returns 0, or -1 when no such constraint is found in 3 tries. */
static int enter_equality(DAQPWorkspace *w, int r) {
    int tries, i;
    for (tries = 0; tries < 3; tries++) {
        int best = -1;
        double big = 0.0;
        w->sense[r] = (w->sense[r] & ~7) | 4;  /* immutable, upper side */
        daqp_add_constraint(w, r, 1.0);
        if (w->sing_ind == DAQP_EMPTY_IND) return 0;
        if (w->sing_ind != w->n_active - 1) return -1;
        daqp_compute_singular_direction(w);
        for (i = 0; i < w->sing_ind; i++) {
            double v = fabs(w->lam_star[i]);
            if (!(w->sense[w->WS[i]] & 4) && v > big) { big = v; best = i; }
        }
        daqp_drop_singular_last(w);            /* r again inactive */
        if (best < 0) return -1;
        daqp_remove_constraint(w, best);
        if (w->sing_ind != DAQP_EMPTY_IND) return -1;
    }
    return -1;
}

/* Continue DAQP from the state of the node's parent (put back by resume(): working set,
 * factorization) for the node bounds nlo/nhi of the free binaries, as DAQP's own branch
 * and bound does for a child: each binary the node fixes enters the working set as an
 * equality, its d moved to the fixed value.  The other constraints stay in the working
 * set with their multipliers (dual feasible), so DAQP starts from the parent's optimal
 * working set instead of forming it again.  A node differs from its parent only by
 * binaries fixed anew; any other difference returns -1, as does a failed entry (the
 * workspace may then be half changed: the caller sets it up again from node_data). */
static int hot_switch(tree *t) {
    DAQPWorkspace *w = &t->work;
    int j;
    for (j = 0; j < t->nfb; j++) {
        int r = t->fb_red[j], pos;
        double v = t->nlo[j], s;
        if (v == t->bl[r] && t->nhi[j] == t->bu[r]) continue;
        if (v != t->nhi[j] || t->bl[r] == t->bu[r]) return -1;   /* not fixed anew */
        s = w->scaling ? w->scaling[r] : 1.0;
        w->dupper[r] += (v - t->bu[r]) * s;
        w->dlower[r] += (v - t->bl[r]) * s;
        t->bu[r] = t->bl[r] = v;
        if (w->sense[r] & 1) {              /* at one of its bounds in the parent */
            for (pos = 0; pos < w->n_active && w->WS[pos] != r; pos++) {}
            if (pos == w->n_active) return -1;
            daqp_remove_constraint(w, pos);
            if (w->sing_ind != DAQP_EMPTY_IND) return -1;
        }
        if (enter_equality(w, r)) return -1;
    }
    w->reuse_ind = 0;                          /* d changed */
    return 0;
}

/* One DAQP solve of the node QP; returns DAQP's exit flag.  settings_variant -1: from
 * the parent's state in the workspace (resume, hot_switch; a warm set-up where it
 * cannot), 0: warm (the saved flags warm), 1 and 2: afresh. */
static int daqp_node(tree *t, const int *warm, int settings_variant) {
    DAQPResult out;
    int flag, hot = settings_variant < 0;
    t->ws_is = -1;
    t->resumed_now = 0;
    memset(&out, 0, sizeof(out));
    out.x = t->xq;
    out.lam = t->lam;
    daqp_default_settings(&t->settings);
    t->settings.eq_reduction = DAQP_EQ_REDUCTION_OFF;
    if (settings_variant == 1) t->settings.pivot_tol = 1e-6;
    if (hot) settings_variant = 0;
    if (hot && t->hot_ok && t->ready && !t->p->fresh && hot_switch(t) == 0) {
        t->resumed_now = 1;
    } else if (t->p->fresh || settings_variant > 0 || !t->ready) {
        if (t->ready) {
            t->work.settings = NULL;
            free_daqp_workspace(&t->work);
            free_daqp_ldp(&t->work);
            t->ready = 0;
        }
        node_data(t, t->p->fresh || settings_variant > 0 ? NULL : warm);
        memset(&t->work, 0, sizeof(t->work));
        t->work.settings = &t->settings;
        flag = setup_daqp(&t->qp, &t->work, NULL);
        if (flag < 0) {
            t->work.settings = NULL;   /* setup freed its workspace */
            return flag;
        }
        t->ready = 1;
    } else {
        node_data(t, warm);
        flag = daqp_update_ldp(DAQP_UPDATE_d | DAQP_UPDATE_sense, &t->work, &t->qp);
        if (flag < 0) return flag;
    }
    t->hot_ok = 0;
    if (isfinite(t->cutoff) && t->work.v) {
        /* DAQP's cost is J = 0.5 fval - 0.5 ||v||^2 (v = R^-T f) and the node's is cr + J;
         * DAQP stops when its dual feasible iterate's fval exceeds 2 fval_bound */
        double c = 0.0;
        int i;
        for (i = 0; i < t->nf; i++) c += 0.5 * t->work.v[i] * t->work.v[i];
        t->settings.fval_bound = t->cutoff - t->cr + c;
    }
    daqp_solve(&out, &t->work);
    t->res->iterations += out.iter;
    if (out.exitflag == DAQP_EXIT_INFEASIBLE && isfinite(t->cutoff) &&
        t->work.sing_ind == DAQP_EMPTY_IND && t->work.fval > 2.0 * t->settings.fval_bound) {
        /* stopped at the cutoff: the dual feasible iterate (its x minimizes the
         * Lagrangian of its multipliers), packaged as DAQP packages an answer, for the
         * KKT check to prove its bound (node_qp) */
        ldp2qp_solution(&t->work);
        out.exitflag = 1;
        daqp_extract_result(&out, &t->work);
        return CUTOFF_EXIT;
    }
    t->hot_ok = out.exitflag == 1 && t->work.sing_ind == DAQP_EMPTY_IND &&
                !(t->work.state & (DAQP_STATE_PENDING | DAQP_STATE_UNCONSTRAINED));
    return out.exitflag;
}

/* ---------------------------------------------------------------- certificates */
/* KKT check of the node QP at (x, lam) (qp.check_kkt): primal violation, proven lower
 * bound and cost of the relaxation. */
static void kkt(tree *t, const double *x, const double *lam, double *primal, double *lower,
                double *cost) {
    int nf = t->nf, mr = t->mr, i, j;
    double pr = 0.0, comp = 0.0, low, c, worst = 0.0;
    const double eps_mach = 2.220446049250313e-16;
    double *r = t->r, *noise = t->tmp;
    for (i = 0; i < nf; i++) {
        double v = violation(x[i], t->bl[i], t->bu[i]);
        if (v > pr) pr = v;
    }
    c = t->cr;
    for (i = 0; i < nf; i++) {
        double hx = 0.0, nz = 0.0;
        for (j = 0; j < nf; j++) {
            hx += t->Hp[(size_t)i * nf + j] * x[j];
            nz += fabs(t->Hp[(size_t)i * nf + j]) * fabs(x[j]);
        }
        c += x[i] * (0.5 * hx + t->fp[i]);
        r[i] = hx + t->fp[i] + lam[i];
        noise[i] = nz + fabs(t->fp[i]) + fabs(lam[i]);
    }
    for (i = 0; i < mr; i++) {
        const double *a = t->Ar + (size_t)i * nf;
        double ax = 0.0, li = lam[nf + i], g, lo = t->lor[i], hi = t->hir[i];
        for (j = 0; j < nf; j++) ax += a[j] * x[j];
        {
            double v = violation(ax, lo, hi);
            if (v > pr) pr = v;
        }
        if (li != 0.0) {
            for (j = 0; j < nf; j++) { r[j] += a[j] * li; noise[j] += fabs(a[j]) * fabs(li); }
            g = li > 0.0 ? hi - ax : ax - lo;
            comp += fabs(li) * (isfinite(g) ? fabs(g) : INFINITY);
        }
    }
    for (i = 0; i < nf; i++) {
        double li = lam[i], g, w;
        if (li != 0.0) {
            g = li > 0.0 ? t->bu[i] - x[i] : x[i] - t->bl[i];
            if (fabs(li > 0.0 ? t->bu[i] : t->bl[i]) >= BIG) g = INFINITY;
            comp += fabs(li) * (isfinite(g) ? fabs(g) : INFINITY);
        }
        if (fabs(r[i]) <= 4.0 * (nf + 1) * eps_mach * noise[i]) continue;
        if (r[i] > 0.0) w = t->bl[i] <= -BIG ? -INFINITY : r[i] * (t->bl[i] - x[i]);
        else w = t->bu[i] >= BIG ? -INFINITY : r[i] * (t->bu[i] - x[i]);
        if (w < 0.0) worst += w;
    }
    low = c - comp + worst;
    *primal = pr;
    *cost = c;
    *lower = isfinite(low) ? low : -INFINITY;
}

/* Farkas margin of row weights y (qp.farkas_certificate) over the node's box. */
static double farkas(tree *t, const double *y) {
    int nf = t->nf, i, j;
    double left = 0.0, right = 0.0, *g = t->tmp, scale = 1.0;
    for (j = 0; j < nf; j++) g[j] = 0.0;
    for (i = 0; i < t->mr; i++) {
        const double *a = t->Ar + (size_t)i * nf;
        if (y[i] == 0.0) continue;
        for (j = 0; j < nf; j++) g[j] += a[j] * y[i];
        right += y[i] > 0.0 ? y[i] * t->hir[i] : y[i] * t->lor[i];
        scale += fabs(y[i]);
    }
    for (j = 0; j < nf; j++) {
        if (g[j] == 0.0) continue;
        left += g[j] > 0.0 ? g[j] * t->bl[j] : g[j] * t->bu[j];
    }
    if (!isfinite(left) || !isfinite(right)) return -INFINITY;
    for (j = 0; j < nf; j++)        /* the box as DAQP saw it: +-1e30 is no bound */
        if (g[j] != 0.0 && fabs(g[j] > 0.0 ? t->bl[j] : t->bu[j]) >= BIG) return -INFINITY;
    return (left - right) / scale;
}

/* Whether row weights y (changed in place) prove infeasibility: as given, and with their
 * components below 1e-10 and 1e-7 of the largest dropped (rounding leaves tiny weights on
 * rows that an unbounded variable, e.g. a slack, could satisfy; any y that passes the
 * check is a proof). */
static int farkas_proves(tree *t, double *y) {
    int i, pass;
    double ymax = 0.0;
    if (farkas(t, y) > 1e-9) return 1;
    for (i = 0; i < t->mr; i++) if (fabs(y[i]) > ymax) ymax = fabs(y[i]);
    for (pass = 0; pass < 2; pass++) {
        double cut = (pass == 0 ? 1e-10 : 1e-7) * ymax;
        for (i = 0; i < t->mr; i++) if (fabs(y[i]) <= cut) y[i] = 0.0;
        if (farkas(t, y) > 1e-9) return 1;
    }
    return 0;
}

/* Row weights from DAQP's direction of infeasibility (the working set made singular by
 * the constraint that cannot be added). */
static int farkas_from_daqp(tree *t) {
    DAQPWorkspace *w = &t->work;
    int k, i, ms = w->ms, side;
    if (!t->ready || w->sing_ind == DAQP_EMPTY_IND || w->sing_ind >= w->n_active) return 0;
    for (side = 0; side < 2; side++) {
        for (i = 0; i < t->mr; i++) t->y[i] = 0.0;
        for (k = 0; k <= w->sing_ind; k++) {
            int id = w->WS[k];
            double s = w->scaling != NULL ? w->scaling[id] : 1.0;
            if (id >= ms) t->y[id - ms] += (side ? -1.0 : 1.0) * w->lam_star[k] * s;
        }
        if (farkas_proves(t, t->y)) return 1;
    }
    return 0;
}

/* Row weights from min 0.5||s||^2 + 0.5 delta||x||^2, box, lbA <= A x + s <= ubA
 * (qp._least_violation_weights). */
static int farkas_least_violation(tree *t) {
    int nf = t->nf, mr = t->mr, N = nf + mr, M = N + mr, i, j, ok = 0;
    double amax = 1.0, delta;
    double *H = calloc((size_t)N * N, sizeof(double)), *f = calloc(N, sizeof(double));
    double *A = calloc((size_t)mr * N + 1, sizeof(double)), *bu = malloc(M * sizeof(double));
    double *bl = malloc(M * sizeof(double)), *x = malloc(N * sizeof(double));
    double *lam = malloc(M * sizeof(double));
    int *sense = calloc(M, sizeof(int));
    if (mr == 0 || !H || !f || !A || !bu || !bl || !x || !lam || !sense) goto done;
    for (i = 0; i < mr * nf; i++) if (fabs(t->Ar[i]) > amax) amax = fabs(t->Ar[i]);
    delta = 1e-10 * amax * amax;
    for (i = 0; i < nf; i++) H[(size_t)i * N + i] = delta;
    for (i = nf; i < N; i++) H[(size_t)i * N + i] = 1.0;
    for (i = 0; i < mr; i++) {
        for (j = 0; j < nf; j++) A[(size_t)i * N + j] = t->Ar[(size_t)i * nf + j];
        A[(size_t)i * N + nf + i] = 1.0;
    }
    for (i = 0; i < nf; i++) { bu[i] = t->bu[i]; bl[i] = t->bl[i]; }
    for (i = nf; i < N; i++) { bu[i] = BIG; bl[i] = -BIG; }
    for (i = 0; i < mr; i++) { bu[N + i] = clip(t->hir[i]); bl[N + i] = clip(t->lor[i]); }
    for (i = 0; i < M; i++) sense[i] = bl[i] == bu[i] ? 5 : 0;
    {
        DAQPProblem qp = {N, M, N, H, f, A, bu, bl, sense, NULL, 0, 0};
        DAQPResult res;
        DAQPSettings s;
        memset(&res, 0, sizeof(res));
        res.x = x;
        res.lam = lam;
        daqp_default_settings(&s);
        daqp_quadprog(&res, &qp, &s);
        if (res.exitflag == 1) {
            for (i = 0; i < mr; i++) t->y[i] = lam[N + i];
            ok = farkas_proves(t, t->y);
        }
    }
done:
    free(H); free(f); free(A); free(bu); free(bl); free(x); free(lam); free(sense);
    return ok;
}

/* Solve the node QP (t->nlo/nhi) with a certificate: QP_OPTIMAL (x in t->xq, its proven
 * lower bound, and whether the KKT check certifies x itself), QP_INFEASIBLE (proved) or
 * QP_FAILED.  Attempts: (hot) the parent's DAQP state continued (hot_switch; where it
 * cannot, this is the warm attempt); the persistent workspace warm-started from the
 * parent's working set; DAQP set up afresh (cold); afresh with a larger pivoting
 * tolerance (cycling).  The least-violation QP, which depends on the node only, runs
 * at most once. */
static int node_qp(tree *t, const int *warm, double *lower, double *cost, int *certified,
                   int allow_lv, int hot) {
    int attempt, flag, have = 0, lv_done = 0;
    t->claimed = 0;
    double keep_lower = -INFINITY, keep_cost = INFINITY;
    t->res->nodes++;
    for (attempt = hot ? -1 : 0; attempt < 3; attempt++) {
        double primal, low, c;
        flag = daqp_node(t, attempt <= 0 ? warm : NULL, attempt);
        if (attempt < 0 && !t->resumed_now) attempt = 0;  /* it was the warm attempt */
        if (flag == CUTOFF_EXIT) {      /* its bound, if the KKT check proves it */
            kkt(t, t->xq, t->lam, &primal, &low, &c);
            if (low >= t->cutoff) {
                *lower = low;
                *cost = c;
                *certified = 0;
                t->res->resumed += t->resumed_now;
                t->res->cut_off++;
                return QP_OPTIMAL;
            }
            t->cutoff = INFINITY;       /* not proved: this node is solved to the end */
            continue;
        }
        if (flag == 1 || flag == 2 || flag == 4) {
            kkt(t, t->xq, t->lam, &primal, &low, &c);
            if (primal <= FEAS_TOL && (c - low) / (1.0 + fabs(c)) <= GAP_TOL) {
                *lower = low;
                *cost = c;
                *certified = 1;
                t->res->resumed += t->resumed_now;
                return QP_OPTIMAL;
            }
            if (!have || low > keep_lower) {  /* a valid bound even so (see kkt) */
                memcpy(t->xkeep, t->xq, (size_t)t->nf * sizeof(double));
                keep_lower = low;
                keep_cost = c;
                have = 1;
            }
            continue;
        }
        if (flag == -1) {
            if (farkas_from_daqp(t)) { t->res->resumed += t->resumed_now; return QP_INFEASIBLE; }
            t->claimed = 1;
            if (!allow_lv) break;
            if (lv_done) continue;      /* the least-violation QP depends on the node only */
            lv_done = 1;
            if (farkas_least_violation(t)) { t->res->farkas_lv++; return QP_INFEASIBLE; }
        }
    }
    if (!have) return QP_FAILED;
    memcpy(t->xq, t->xkeep, (size_t)t->nf * sizeof(double));
    *lower = keep_lower;
    *cost = keep_cost;
    *certified = 0;
    return QP_OPTIMAL;
}

/* ------------------------------------------------- the root from the last working set */
/* z = L^-1 a (forward substitution; L lower, row-major, n x n) */
static void lower_solve(const double *L, int n, const double *a, double *z) {
    int i;
    for (i = 0; i < n; i++) z[i] = (a[i] - dot4(L + (size_t)i * n, z, i)) / L[(size_t)i * n + i];
}

/* PA = LU of the square A (n x n, row-major, overwritten: L unit lower, U upper; piv
 * the row swaps); returns 0 when a pivot is below 1e-12 of A's largest entry. */
static int lu_factor(double *A, int n, int *piv) {
    int i, j, k;
    double big = 0.0;
    for (i = 0; i < n * n; i++) if (fabs(A[i]) > big) big = fabs(A[i]);
    for (k = 0; k < n; k++) {
        int p = k;
        double v = fabs(A[(size_t)k * n + k]);
        for (i = k + 1; i < n; i++)
            if (fabs(A[(size_t)i * n + k]) > v) { v = fabs(A[(size_t)i * n + k]); p = i; }
        if (!(v > 1e-12 * big)) return 0;
        piv[k] = p;
        if (p != k)
            for (j = 0; j < n; j++) {
                double tmp = A[(size_t)k * n + j];
                A[(size_t)k * n + j] = A[(size_t)p * n + j];
                A[(size_t)p * n + j] = tmp;
            }
        for (i = k + 1; i < n; i++) {
            double l = A[(size_t)i * n + k] /= A[(size_t)k * n + k];
            for (j = k + 1; j < n; j++) A[(size_t)i * n + j] -= l * A[(size_t)k * n + j];
        }
    }
    return 1;
}

/* b := A^-1 b from lu_factor's factors */
static void lu_solve(const double *LU, int n, const int *piv, double *b) {
    int i, k;
    for (k = 0; k < n; k++) if (piv[k] != k) { double v = b[k]; b[k] = b[piv[k]]; b[piv[k]] = v; }
    for (i = 0; i < n; i++) b[i] -= dot4(LU + (size_t)i * n, b, i);
    for (i = n - 1; i >= 0; i--)
        b[i] = (b[i] - dot4(LU + (size_t)i * n + i + 1, b + i + 1, n - i - 1)) /
               LU[(size_t)i * n + i];
}

/* c := A^-T c from lu_factor's factors (A' = U' L' P) */
static void lu_solve_transposed(const double *LU, int n, const int *piv, double *c) {
    int i, j, k;
    for (i = 0; i < n; i++) {
        double s = c[i];
        for (j = 0; j < i; j++) s -= LU[(size_t)j * n + i] * c[j];
        c[i] = s / LU[(size_t)i * n + i];
    }
    for (i = n - 1; i >= 0; i--) {
        double s = c[i];
        for (j = i + 1; j < n; j++) s -= LU[(size_t)j * n + i] * c[j];
        c[i] = s;
    }
    for (k = n - 1; k >= 0; k--) if (piv[k] != k) { double v = c[k]; c[k] = c[piv[k]]; c[piv[k]] = v; }
}

/* The working set's bounds and rows (predicted_root): the variables its bounds fix
 * (their values in t->xq), the others (F, np) and its rows (Wr, nr: constraint
 * indices), and each row's right side less its fixed variables (bw).  Returns 0 when a
 * bound in the set is infinite or it has more rows than free variables (dependent). */
typedef struct { int np, nr, *F, *Wr; double *bw; } working_set;

static int split_working_set(tree *t, working_set *s) {
    int nf = t->nf, mt = nf + t->mr, i, k;
    s->np = s->nr = 0;
    for (i = 0; i < nf; i++) {
        if (t->sense[i] & 1) {
            double b = (t->sense[i] & 2) ? t->bl[i] : t->bu[i];
            if (fabs(b) >= BIG) return 0;
            t->xq[i] = b;
        } else {
            s->F[s->np++] = i;
        }
    }
    for (i = nf; i < mt; i++) if (t->sense[i] & 1) s->Wr[s->nr++] = i;
    if (s->nr > s->np) return 0;
    for (k = 0; k < s->nr; k++) {
        int c = s->Wr[k];
        const double *a = t->Ar + (size_t)(c - nf) * nf;
        double b = (t->sense[c] & 2) ? t->bl[c] : t->bu[c];
        if (fabs(b) >= BIG) return 0;
        for (i = 0; i < nf; i++) if (t->sense[i] & 1) b -= a[i] * t->xq[i];
        s->bw[k] = b;
    }
    return 1;
}

/* A vertex (as many rows as free variables): A_F x_F = bw, then the rows' multipliers
 * from stationarity on F, A_F' lam = -(Hp x + fp)_F, into lw.  scratch: np * np. */
static int vertex_point(tree *t, const working_set *s, double *scratch, int *piv,
                        double *lw) {
    int nf = t->nf, np = s->np, i, k;
    double *AF = scratch;
    for (k = 0; k < np; k++) {
        const double *a = t->Ar + (size_t)(s->Wr[k] - nf) * nf;
        for (i = 0; i < np; i++) AF[(size_t)k * np + i] = a[s->F[i]];
    }
    if (!lu_factor(AF, np, piv)) return 0;
    memcpy(lw, s->bw, (size_t)np * sizeof(double));
    lu_solve(AF, np, piv, lw);
    for (i = 0; i < np; i++) t->xq[s->F[i]] = lw[i];
    for (i = 0; i < np; i++)
        lw[i] = -(dot4(t->Hp + (size_t)s->F[i] * nf, t->xq, nf) + t->fp[s->F[i]]);
    lu_solve_transposed(AF, np, piv, lw);
    return 1;
}

/* Fewer rows than free variables: x_F = -H_FF^-1 (g_F + A_F' lam), g_F = fp_F + H_FB x_B,
 * lam from the Schur complement A_F H_FF^-1 A_F' lam = -(bw + A_F H_FF^-1 g_F), into lw.
 * scratch: np (2 np + nr + 2) + 2 nr^2. */
static int schur_point(tree *t, const working_set *s, double *scratch, double *lw) {
    int nf = t->nf, np = s->np, nr = s->nr, i, j, k;
    double *HF = scratch, *L = HF + (size_t)np * np, *Z = L + (size_t)np * np;
    double *g = Z + (size_t)nr * np, *aF = g + np, *S = aF + np, *R = S + (size_t)nr * nr;
    for (j = 0; j < np; j++) {      /* H_FF, g_F */
        const double *h = t->Hp + (size_t)s->F[j] * nf;
        double v = t->fp[s->F[j]];
        for (i = 0; i < np; i++) HF[(size_t)j * np + i] = h[s->F[i]];
        for (i = 0; i < nf; i++) if (t->sense[i] & 1) v += h[i] * t->xq[i];
        g[j] = v;
    }
    if (!cholesky(HF, np, 0.0, L)) return 0;
    lower_solve(L, np, g, g);                       /* g := u = L^-1 g_F */
    for (k = 0; k < nr; k++) {      /* z_k = L^-1 a_F, rhs -(bw + z_k'u) */
        const double *a = t->Ar + (size_t)(s->Wr[k] - nf) * nf;
        for (i = 0; i < np; i++) aF[i] = a[s->F[i]];
        lower_solve(L, np, aF, Z + (size_t)k * np);
        lw[k] = -(s->bw[k] + dot4(Z + (size_t)k * np, g, np));
    }
    for (k = 0; k < nr; k++)
        for (j = 0; j <= k; j++)
            S[(size_t)k * nr + j] = S[(size_t)j * nr + k] =
                dot4(Z + (size_t)k * np, Z + (size_t)j * np, np);
    if (nr > 0) {
        if (!cholesky(S, nr, 0.0, R)) return 0;     /* dependent rows */
        lower_solve(R, nr, lw, lw);                 /* R R' lam = rhs */
        for (k = nr - 1; k >= 0; k--) {
            double v = lw[k];
            for (j = k + 1; j < nr; j++) v -= R[(size_t)j * nr + k] * lw[j];
            lw[k] = v / R[(size_t)k * nr + k];
        }
    }
    for (j = 0; j < np; j++) {                      /* w = -(u + Z' lam) */
        double v = g[j];
        for (k = 0; k < nr; k++) v += Z[(size_t)k * np + j] * lw[k];
        g[j] = -v;
    }
    for (j = np - 1; j >= 0; j--) {                 /* x_F = L^-T w */
        double v = g[j];
        for (i = j + 1; i < np; i++) v -= L[(size_t)i * np + j] * t->xq[s->F[i]];
        t->xq[s->F[j]] = v / L[(size_t)j * np + j];
    }
    return 1;
}

/* The root QP answered from the last root's working set (warm: its flags, root_warm),
 * without DAQP.  The working set's bounds fix their variables; on the others (F) the
 * QP with the working set's rows (and the node's own equalities) as equalities is
 * solved directly (a vertex by an LU factorization of its rows, else through the Schur
 * complement of H_FF), the bounds' multipliers follow from stationarity.  The answer is
 * accepted only as node_qp accepts DAQP's: the multipliers' signs, then the KKT check
 * (primal feasible within FEAS_TOL, gap to its proven lower bound within GAP_TOL).
 * From the same working set DAQP's warm start verifies the same point in one
 * iteration, after forming M = A R^-1 and adding the working set one constraint at a
 * time.  Returns 1 (certified: x in t->xq, the multipliers in t->lam, the node's data
 * in bu/bl/sense) or 0 (the working set is not the optimal one, or is dependent: the
 * caller solves the root with DAQP). */
static int predicted_root(tree *t, const int *warm, double *lower, double *cost) {
    int nf = t->nf, mt = nf + t->mr, i, k, ok, *ints;
    double *scratch, *lw, primal;
    working_set s;
    node_data(t, warm);
    ints = take(t, (size_t)mt + nf + 1, sizeof(int));  /* F, Wr, the pivots */
    s.bw = take(t, (size_t)2 * nf + 2, sizeof(double)); /* bw, then lw (nr <= np <= nf) */
    if (!ints || !s.bw || nf == 0) return 0;
    s.F = ints;
    s.Wr = ints + nf;
    lw = s.bw + nf + 1;
    if (!split_working_set(t, &s)) return 0;
    scratch = take(t, (size_t)s.np * (2 * s.np + s.nr + 2) + (size_t)2 * s.nr * s.nr + 1,
                   sizeof(double));
    if (!scratch) return 0;
    ok = s.nr == s.np ? vertex_point(t, &s, scratch, ints + mt, lw)
                      : schur_point(t, &s, scratch, lw);
    if (!ok) return 0;
    for (i = 0; i < mt; i++) t->lam[i] = 0.0;
    for (k = 0; k < s.nr; k++) t->lam[s.Wr[k]] = lw[k];
    for (i = 0; i < nf; i++) {      /* the bounds': -(Hp x + fp + A_W' lam)_i */
        double v;
        if (!(t->sense[i] & 1)) continue;
        v = dot4(t->Hp + (size_t)i * nf, t->xq, nf) + t->fp[i];
        for (k = 0; k < s.nr; k++) v += t->Ar[(size_t)(s.Wr[k] - nf) * nf + i] * lw[k];
        t->lam[i] = -v;
    }
    for (i = 0; i < mt; i++) {      /* the signs: upper >= 0, lower <= 0, equalities any */
        if (!(t->sense[i] & 1) || t->bl[i] == t->bu[i]) continue;
        if ((t->sense[i] & 2) ? t->lam[i] > 0.0 : t->lam[i] < 0.0) return 0;
    }
    kkt(t, t->xq, t->lam, &primal, lower, cost);
    return primal <= FEAS_TOL && (*cost - *lower) / (1.0 + fabs(*cost)) <= GAP_TOL;
}

/* ------------------------------------------------------------- DAQP snapshots */
/* The DAQP state a node's solve left (working set, multipliers, LDL factors, constraint
 * states, and the binaries' bounds and d), kept per depth while the node's children are
 * open, so that every child, not only the first, continues from its parent's state
 * (hot_switch) instead of forming its working set again.  A depth's snapshot belongs
 * to the last node of that depth that pushed children: by the depth-first order every
 * open entry of depth d + 1 is a child of that node.  The factors take k(k+1)/2 numbers
 * a depth for k active constraints, grown as needed, SNAPSHOT_BYTES in all per solve;
 * a depth beyond that budget is not kept (its children are warm-started). */
static int snapshots_ready(tree *t) {
    int depths = t->ng + 1, k1 = t->nf + 1, mt = t->nf + t->mr;
    t->snap_cap = k1;
    t->snap_ok = take(t, depths, sizeof(int));
    t->snap_k = take(t, depths, sizeof(int));
    t->snap_ld = take(t, depths, sizeof(double *));
    t->snap_len = take(t, depths, sizeof(size_t));
    t->snap_ws = malloc((size_t)depths * (k1 + mt) * sizeof(int));
    if (!t->snap_ok || !t->snap_k || !t->snap_ld || !t->snap_len || !t->snap_ws) return -3;
    return 0;
}

static void snapshots_free(tree *t) {
    int d;
    if (t->snap_ld)
        for (d = 0; d <= t->ng; d++) free(t->snap_ld[d]);
    free(t->snap_ws);
    t->snap_ws = NULL;
    t->snap_ld = NULL;
}

/* The block of depth d for k active constraints (multipliers, D, L, the binaries'
 * bounds and d), grown as needed within SNAPSHOT_BYTES in all; NULL beyond. */
static double *snap_block(tree *t, int d, int k) {
    size_t need = 2 * (size_t)k + (size_t)k * (k + 1) / 2 + 4 * ((size_t)t->nfb + 1);
    double *blk;
    if (need <= t->snap_len[d]) return t->snap_ld[d];
    if (t->snap_bytes + (need - t->snap_len[d]) * sizeof(double) > SNAPSHOT_BYTES)
        return NULL;
    blk = realloc(t->snap_ld[d], need * sizeof(double));
    if (!blk) return NULL;
    t->snap_bytes += (need - t->snap_len[d]) * sizeof(double);
    t->snap_ld[d] = blk;
    t->snap_len[d] = need;
    return blk;
}

/* Keep the state of the node just solved at depth d (its children come next). */
static void snapshot(tree *t, int d) {
    DAQPWorkspace *w = &t->work;
    int k = w->n_active, mt = t->nf + t->mr, j, nb1 = t->nfb + 1;
    double *lam, *b;
    int *ints;
    if (t->p->fresh || t->p->warm_only || t->snap_state < 0) return;
    if (t->snap_state == 0) {                   /* first use in this solve */
        t->snap_state = snapshots_ready(t) ? -1 : 1;
        if (t->snap_state < 0) {                /* no memory: every node warm */
            snapshots_free(t);
            t->snap_ok = NULL;
            return;
        }
    }
    t->snap_ok[d] = 0;
    if (!t->hot_ok || k > t->nf || !(lam = snap_block(t, d, k))) return;
    b = lam + 2 * (size_t)k + (size_t)k * (k + 1) / 2;
    ints = t->snap_ws + (size_t)d * (t->snap_cap + mt);
    memcpy(ints, w->WS, (size_t)k * sizeof(int));
    memcpy(ints + t->snap_cap, w->sense, (size_t)mt * sizeof(int));
    memcpy(lam, w->lam, (size_t)k * sizeof(double));
    memcpy(lam + k, w->D, (size_t)k * sizeof(double));
    memcpy(lam + 2 * k, w->L, (size_t)k * (k + 1) / 2 * sizeof(double));
    for (j = 0; j < t->nfb; j++) {
        int r = t->fb_red[j];
        b[j] = t->bl[r];
        b[nb1 + j] = t->bu[r];
        b[2 * nb1 + j] = w->dlower[r];
        b[3 * nb1 + j] = w->dupper[r];
    }
    t->snap_k[d] = k;
    t->snap_ok[d] = 1;
    t->ws_is = d;
}

/* Put the parent's state (depth d) back into DAQP's workspace for one of its children;
 * returns 1 (the child's QP continues from it), or 0 (no snapshot: a warm set-up). */
static int resume(tree *t, int d) {
    DAQPWorkspace *w = &t->work;
    int k, mt = t->nf + t->mr, j, nb1 = t->nfb + 1;
    const double *lam, *b;
    const int *ints;
    if (!t->snap_ok || !t->snap_ok[d] || !t->ready) return 0;
    if (t->ws_is == d) return t->hot_ok;   /* the workspace is the parent's, unchanged */
    k = t->snap_k[d];
    lam = t->snap_ld[d];
    b = lam + 2 * (size_t)k + (size_t)k * (k + 1) / 2;
    ints = t->snap_ws + (size_t)d * (t->snap_cap + mt);
    memcpy(w->WS, ints, (size_t)k * sizeof(int));
    memcpy(w->sense, ints + t->snap_cap, (size_t)mt * sizeof(int));
    memcpy(w->lam, lam, (size_t)k * sizeof(double));
    memcpy(w->D, lam + k, (size_t)k * sizeof(double));
    memcpy(w->L, lam + 2 * k, (size_t)k * (k + 1) / 2 * sizeof(double));
    for (j = 0; j < t->nfb; j++) {
        int r = t->fb_red[j];
        t->bl[r] = b[j];
        t->bu[r] = b[nb1 + j];
        w->dlower[r] = b[2 * nb1 + j];
        w->dupper[r] = b[3 * nb1 + j];
    }
    w->n_active = k;
    w->sing_ind = DAQP_EMPTY_IND;
    w->reuse_ind = 0;
    t->hot_ok = 1;
    t->ws_is = d;
    return 1;
}

/* ------------------------------------------------------------------- the search */
typedef struct {
    int depth;      /* groups fixed */
    int pat;        /* pattern of group depth-1 */
    double bound;   /* proven lower bound before the node's QP */
} entry;

static void set_path(tree *t, const int *path, int depth) {
    int j, g, q;
    for (j = 0; j < t->nfb; j++) {
        t->nlo[j] = t->lo[t->fb_k[j]];
        t->nhi[j] = t->hi[t->fb_k[j]];
    }
    for (g = 0; g < depth; g++) {
        const double *pat = t->pats + t->g_pat[g] + (size_t)path[g] * t->g_len[g];
        for (q = 0; q < t->g_len[g]; q++) {
            int j2 = t->k_fb[t->g_members[t->g_start[g] + q]];
            if (j2 >= 0) t->nlo[j2] = t->nhi[j2] = pat[q];
        }
    }
}

static int integral(const tree *t, const double *x) {
    int j;
    for (j = 0; j < t->nfb; j++) {
        double v = x[t->fb_red[j]];
        if (fabs(v - rint(v)) > INTEGRAL_TOL) return 0;
    }
    return 1;
}

static void offer(tree *t, double cost, double lower) {
    if (t->have_inc && cost >= t->inc_cost) return;
    memcpy(t->inc_x, t->xq, (size_t)t->nf * sizeof(double));
    t->inc_cost = cost;
    t->inc_lower = lower;
    t->have_inc = 1;
    t->res->incumbents++;
}

static double margin(const tree *t) {
    return t->have_inc ? t->inc_cost - PRUNE_TOL * (1.0 + fabs(t->inc_cost)) : INFINITY;
}

/* 0.5 d'[(Hp^-1)_SS]^-1 d for the free binaries S of group g at pattern pat, from the
 * parent's point x (0 when the block is not safely invertible). */
static double curvature_bound(tree *t, int g, const double *pat, const double *x) {
    int len = t->g_len[g], q, s, k, nf = t->nf, js[MAX_CHILDREN], ns = 0;
    double B[36], L[36], d[6], val = 0.0;
    for (q = 0; q < len; q++) {
        int j = t->k_fb[t->g_members[t->g_start[g] + q]];
        if (j < 0) continue;
        if (ns == 6) return 0.0;
        js[ns] = j;
        d[ns++] = pat[q] - x[t->fb_red[j]];
    }
    for (s = 0; s < ns; s++)
        if (!t->zdone[js[s]]) {
            unit_solve(t->Lp, nf, t->fb_red[js[s]], t->zcol + (size_t)js[s] * nf);
            t->zdone[js[s]] = 1;
        }
    for (s = 0; s < ns; s++)
        for (q = 0; q <= s; q++) {
            double v = 0.0;
            const double *za = t->zcol + (size_t)js[s] * nf, *zb = t->zcol + (size_t)js[q] * nf;
            for (k = 0; k < nf; k++) v += za[k] * zb[k];
            B[s * ns + q] = B[q * ns + s] = v;
        }
    if (!cholesky(B, ns, 0.0, L)) return 0.0;
    /* d' B^-1 d = ||L^-1 d||^2 */
    for (s = 0; s < ns; s++) {
        double v = d[s];
        for (k = 0; k < s; k++) v -= L[s * ns + k] * d[k];
        d[s] = v / L[s * ns + s];
        val += d[s] * d[s];
    }
    return isfinite(val) ? 0.5 * val : 0.0;
}

/* children of the node at depth (its x in t->xq, bound lower), nearest pushed last */
static void push_children(tree *t, entry *stack, int *top, int depth, double lower) {
    int g = depth, np = t->g_npat[g], len = t->g_len[g], c, q, order[MAX_CHILDREN];
    double dist[MAX_CHILDREN];
    for (c = 0; c < np; c++) {
        const double *pat = t->pats + t->g_pat[g] + (size_t)c * len;
        dist[c] = 0.0;
        for (q = 0; q < len; q++) {
            int j = t->k_fb[t->g_members[t->g_start[g] + q]];
            if (j >= 0) dist[c] += fabs(pat[q] - t->xq[t->fb_red[j]]);
        }
        order[c] = c;
    }
    for (c = 1; c < np; c++) {      /* insertion sort, farthest first */
        int o = order[c], k = c;
        while (k > 0 && dist[order[k - 1]] < dist[o]) { order[k] = order[k - 1]; k--; }
        order[k] = o;
    }
    for (c = 0; c < np; c++) {
        const double *pat = t->pats + t->g_pat[g] + (size_t)order[c] * len;
        entry *e = stack + (*top)++;
        e->depth = depth + 1;
        e->pat = order[c];
        e->bound = isfinite(lower) ? lower + curvature_bound(t, g, pat, t->xq) : lower;
    }
}

static int limit_reached(tree *t) {
    if (t->p->node_limit > 0 && t->res->nodes >= t->p->node_limit) return HMPC_NODE_LIMIT;
    if (t->p->time_limit > 0.0 && now_s() >= t->t_end) return HMPC_TIME_LIMIT;
    return 0;
}

/* The warm start's pattern as a leaf (if within the bounds and admissible). */
static void warm_leaf(tree *t) {
    int g, c, q, j, ok = 1, certified;
    double lower, cost;
    const double *w = t->p->warm;
    for (j = 0; j < t->nb && ok; j++) {
        double v = rint(w[j]);
        ok = v >= t->lo[j] && v <= t->hi[j];
    }
    for (g = 0; g < t->ng && ok; g++) {     /* an admissible pattern of every group */
        int found = 0, len = t->g_len[g];
        for (c = 0; c < t->g_npat[g] && !found; c++) {
            const double *pat = t->pats + t->g_pat[g] + (size_t)c * len;
            found = 1;
            for (q = 0; q < len; q++)
                if (rint(w[t->g_members[t->g_start[g] + q]]) != pat[q]) found = 0;
        }
        ok = found;
    }
    if (!ok) return;
    for (j = 0; j < t->nfb; j++) t->nlo[j] = t->nhi[j] = rint(w[t->fb_k[j]]);
    if (node_qp(t, NULL, &lower, &cost, &certified, 0, resume(t, 0)) == QP_OPTIMAL && certified)
        offer(t, cost, lower);
}

/* The last root's working set (memory) as warm-start flags of this root, or NULL. */
static const int *root_warm(tree *t) {
    hmpc_tree_memory *mem = t->mem;
    const int *ids = t->p->row_ids;
    int mt = t->nf + t->mr, i, k, maxid = -1, *flags, *map;
    if (!mem || mem->nws == 0) return NULL;
    for (i = 0; i < t->mr; i++) {
        int id = ids ? ids[t->rows[i]] : t->rows[i];
        if (id > maxid) maxid = id;
    }
    flags = take(t, mt + 1, sizeof(int));
    map = take(t, maxid + 2, sizeof(int));
    if (!flags || !map) return NULL;
    for (i = 0; i <= maxid; i++) map[i] = -1;
    for (i = 0; i < t->mr; i++) {
        int id = ids ? ids[t->rows[i]] : t->rows[i];
        if (id >= 0) map[id] = i;
    }
    for (k = 0; k < mem->nws; k++) {
        int c = -1, id = mem->ws_id[k];
        if (mem->ws_row[k]) { if (id >= 0 && id <= maxid && map[id] >= 0) c = t->nf + map[id]; }
        else if (id >= 0 && id < t->n && t->pos[id] >= 0) c = t->pos[id];
        if (c >= 0) flags[c] = 1 | (mem->ws_lower[k] ? 2 : 0);
    }
    return flags;
}

/* Keep the root's final working set (its mutable constraints: sense, DAQP's or that of
 * predicted_root) in the memory. */
static void remember_root(tree *t, const int *sense) {
    hmpc_tree_memory *mem = t->mem;
    const int *ids = t->p->row_ids;
    int mt = t->nf + t->mr, i, k = 0;
    if (!mem) return;
    mem->nws = 0;
    if (!grow((void **)&mem->ws_row, &mem->cap_ws, mt, sizeof(int))) return;
    {
        int cap = mem->cap_ws;
        mem->cap_ws = 0;
        if (!grow((void **)&mem->ws_id, &mem->cap_ws, cap, sizeof(int))) return;
        mem->cap_ws = 0;
        if (!grow((void **)&mem->ws_lower, &mem->cap_ws, cap, sizeof(int))) return;
        mem->cap_ws = cap;
    }
    for (i = 0; i < mt; i++) {
        int sn = sense[i];
        if (!(sn & 1) || (sn & 4)) continue;
        mem->ws_row[k] = i >= t->nf;
        mem->ws_id[k] = i >= t->nf ? (ids ? ids[t->rows[i - t->nf]] : t->rows[i - t->nf])
                                   : t->free_[i];
        mem->ws_lower[k] = (sn & 2) != 0;
        k++;
    }
    mem->nws = k;
}

static int search(tree *t) {
    int mt = t->nf + t->mr, top = 0, certified, *path, st, limit;
    double lower, cost;
    entry *stack;
    t->nlo = take(t, t->nfb + 1, sizeof(double));
    t->nhi = take(t, t->nfb + 1, sizeof(double));
    t->inc_x = take(t, t->nf + 1, sizeof(double));
    t->ws = take(t, (size_t)(t->ng + 1) * (mt + 1), sizeof(int));
    t->r = take(t, t->nf + t->mr + 1, sizeof(double));
    t->tmp = take(t, t->nf + t->mr + 1, sizeof(double));
    t->y = take(t, t->mr + 1, sizeof(double));
    path = take(t, t->ng + 1, sizeof(int));
    stack = take(t, (size_t)t->ng * MAX_CHILDREN + 2, sizeof(entry));
    if (!t->nlo || !t->nhi || !t->inc_x || !t->ws || !t->r || !t->tmp || !t->y || !path ||
        !stack) return HMPC_NO_MEMORY;
    if (daqp_ready(t)) return HMPC_NO_MEMORY;
    /* the root */
    set_path(t, path, 0);
    if ((limit = limit_reached(t))) return limit;
    {
        const int *warm = root_warm(t);
        if (warm && t->mem->root_answered && !t->p->root_daqp && !t->p->fresh &&
            predicted_root(t, warm, &lower, &cost) && integral(t, t->xq)) {
            /* the last root's working set, verified, and integral: the answer */
            t->res->nodes++;
            t->res->predicted = 1;
            remember_root(t, t->sense);
            offer(t, cost, lower);
            return HMPC_OPTIMAL;
        }
        st = node_qp(t, warm, &lower, &cost, &certified, 0, 0);
        if (t->mem)
            t->mem->root_answered = st == QP_OPTIMAL && certified && integral(t, t->xq);
    }
    if (st == QP_FAILED && t->claimed) {  /* the root: DAQP's claim, for HiGHS to confirm */
        t->res->detail = HMPC_CLAIM_ROOT;
        return HMPC_INFEASIBLE;
    }
    if (st == QP_OPTIMAL && t->ready) remember_root(t, t->work.sense);
    if (st == QP_FAILED) return HMPC_UNRESOLVED;
    if (st == QP_INFEASIBLE) { t->res->pruned_infeasible++; return HMPC_INFEASIBLE; }
    if (certified && integral(t, t->xq)) { offer(t, cost, lower); return HMPC_OPTIMAL; }
    if (t->ng == 0) return HMPC_UNRESOLVED;   /* nothing to branch on, not certified */
    {   /* children bounds from the root's point, then the warm start's leaf */
        int j;
        for (j = 0; j < mt; j++) t->ws[j] = t->ready ? t->work.sense[j] & 3 : 0;
        snapshot(t, 0);
        push_children(t, stack, &top, 0, lower);
    }
    if (t->p->warm) {
        if ((limit = limit_reached(t))) return limit;
        warm_leaf(t);
    }
    while (top > 0) {
        entry e = stack[--top];
        if (e.bound >= margin(t)) { t->res->pruned_parent++; continue; }
        path[e.depth - 1] = e.pat;
        set_path(t, path, e.depth);
        if ((limit = limit_reached(t))) return limit;
        t->cutoff = t->p->no_cutoff ? INFINITY : margin(t);
        st = node_qp(t, t->ws + (size_t)(e.depth - 1) * mt, &lower, &cost, &certified, 1,
                     resume(t, e.depth - 1));
        t->cutoff = INFINITY;
        if (st == QP_FAILED) return HMPC_UNRESOLVED;
        if (st == QP_INFEASIBLE) { t->res->pruned_infeasible++; continue; }
        if (lower >= margin(t)) { t->res->pruned_bound++; continue; }
        if (certified && (e.depth == t->ng || integral(t, t->xq))) {
            offer(t, cost, lower);
            continue;
        }
        if (e.depth == t->ng) return HMPC_UNRESOLVED;   /* a leaf without a certificate */
        {
            int j;
            for (j = 0; j < mt; j++)
                t->ws[(size_t)e.depth * mt + j] = t->ready ? t->work.sense[j] & 3 : 0;
        }
        snapshot(t, e.depth);
        push_children(t, stack, &top, e.depth, lower);
    }
    return t->have_inc ? HMPC_OPTIMAL : HMPC_INFEASIBLE;
}

/* ------------------------------------------------------------------- the answer */
static void answer(tree *t) {
    const hmpc_problem *p = t->p;
    hmpc_result *res = t->res;
    int n = t->n, i, j, k;
    double J = p->c, pr = 0.0, integ = 0.0;
    double *x = res->x;
    for (i = 0; i < n; i++) x[i] = t->xfix[i];
    for (i = 0; i < t->nf; i++) x[t->free_[i]] = t->inc_x[i];
    for (j = 0; j < t->nfb; j++) {      /* binaries snapped to 0/1 within their bounds */
        int b = p->binary[t->fb_k[j]];
        double v = rint(x[b]);
        if (v < t->lo[t->fb_k[j]]) v = t->lo[t->fb_k[j]];
        if (v > t->hi[t->fb_k[j]]) v = t->hi[t->fb_k[j]];
        x[b] = v;
    }
    for (i = 0; i < n; i++) {
        double hx = 0.0;
        for (k = 0; k < n; k++) hx += p->H[(size_t)i * n + k] * x[k];
        J += x[i] * (0.5 * hx + p->f[i]);
        {
            double v = violation(x[i], p->lbx[i], p->ubx[i]);
            if (v > pr) pr = v;
        }
    }
    for (i = 0; i < t->m; i++) {
        double ax = 0.0, v;
        for (k = 0; k < n; k++) ax += p->A[(size_t)i * n + k] * x[k];
        v = violation(ax, p->lbA[i], p->ubA[i]);
        if (v > pr) pr = v;
    }
    for (k = 0; k < t->nb; k++) {
        double v = x[p->binary[k]], d = fabs(v) < fabs(v - 1.0) ? fabs(v) : fabs(v - 1.0);
        if (d > integ) integ = d;
    }
    res->has_point = 1;
    res->cost = J;
    res->lower_bound = t->inc_lower;
    res->leaf_gap = (J - t->inc_lower) / (1.0 + fabs(J));
    res->primal = pr;
    res->integrality = integ;
}

int hmpc_tree_solve(const hmpc_problem *prob, hmpc_result *res, hmpc_tree_memory *mem) {
    tree t;
    int flag, status;
    double *x = res->x;
    memset(res, 0, sizeof(*res));
    res->x = x;
    res->cost = INFINITY;
    res->leaf_gap = NAN;
    memset(&t, 0, sizeof(t));
    t.p = prob;
    t.res = res;
    t.mem = mem;
    t.n = prob->n;
    t.m = prob->m;
    t.nb = prob->nb;
    t.t_end = prob->time_limit > 0.0 ? now_s() + prob->time_limit : INFINITY;
    t.cutoff = INFINITY;
    t.lo = take(&t, t.nb + 1, sizeof(double));
    t.hi = take(&t, t.nb + 1, sizeof(double));
    t.kind = take(&t, t.n + 1, sizeof(int));
    if (!t.lo || !t.hi || !t.kind) { release(&t); return res->status = HMPC_NO_MEMORY; }
    {
        int i, k;
        for (i = 0; i < t.n; i++) t.kind[i] = -1;
        for (k = 0; k < t.nb; k++) t.kind[prob->binary[k]] = k;
    }
    if (trivial(&t)) { release(&t); return res->status = HMPC_TRIVIAL_INFEASIBLE; }
    flag = groups(&t);
    if (flag == -1) {
        release(&t);
        res->detail = HMPC_PROOF_LOGIC;
        return res->status = HMPC_INFEASIBLE;
    }
    if (flag < 0) { release(&t); return res->status = HMPC_NO_MEMORY; }
    flag = reduce(&t);
    if (flag == -1) {
        release(&t);
        res->detail = HMPC_PROOF_FIXED_ROW;
        return res->status = HMPC_INFEASIBLE;
    }
    if (flag < 0) { release(&t); return res->status = HMPC_NO_MEMORY; }
    flag = relaxation(&t);
    if (flag == 0) { release(&t); return res->status = HMPC_NOT_STRICTLY_CONVEX; }
    if (flag < 0) { release(&t); return res->status = HMPC_NO_MEMORY; }
    res->detail = HMPC_PROOF_TREE;
    status = search(&t);            /* may set detail (HMPC_CLAIM_ROOT) */
    if (t.have_inc) answer(&t);
    res->status = status;
    release(&t);
    return status;
}

/* The tree's acceptance of row weights y (m) as a Farkas proof that no x with
 * bl <= x <= bu (n) satisfies lo <= A x <= hi (A m x n row-major): 1 if accepted.  The
 * check every "infeasible" node passes (tests compare it with an independent margin). */
int hmpc_farkas_check(int n, int m, const double *A, const double *lo, const double *hi,
                      const double *bl, const double *bu, double *y) {
    tree t;
    int ok, j;
    memset(&t, 0, sizeof(t));
    t.nf = n;
    t.mr = m;
    t.Ar = (double *)A;
    t.lor = (double *)lo;
    t.hir = (double *)hi;
    t.bl = malloc((size_t)(n + 1) * sizeof(double));
    t.bu = malloc((size_t)(n + 1) * sizeof(double));
    t.tmp = malloc((size_t)(n + m + 1) * sizeof(double));
    if (!t.bl || !t.bu || !t.tmp) { free(t.bl); free(t.bu); free(t.tmp); return -1; }
    for (j = 0; j < n; j++) { t.bl[j] = clip(bl[j]); t.bu[j] = clip(bu[j]); }
    ok = farkas_proves(&t, y);
    free(t.bl); free(t.bu); free(t.tmp);
    return ok;
}
