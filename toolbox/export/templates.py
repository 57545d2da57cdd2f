"""C sources of the exported step, the check program and the Makefile (text templates).

Placeholders ``@NAME@`` etc. are filled by :mod:`toolbox.export.generate`.
"""

from __future__ import annotations

from .make_rules import link_rules

HEADER = r"""/* @NAME@: one step of an exported hybrid MPC (toolbox.export, generator @GEN@).
 *
 *   int @NAME@_step(const double *x0, const double *params,
 *                   double *u0, int *modes, double *cost);
 *
 * x0      [@NAME_U@_NX]      initial state (@STATES@)
 * params  [@NAME_U@_NPARAMS] the controller's parameter vector without x0, i.e. the
 *                            entries after x0 of HybridMPC.parameter_vector(x0, params,
 *                            previous): stage parameters (@NSTAGE@ per stage, stages
 *                            0..N, column-major per parameter), the previous applied
 *                            switching binaries (@NPREV@), then 1.0 if a previous
 *                            step exists (0.0 on the first step).
 * u0      [@NAME_U@_NU]      applied inputs at stage 0, continuous then binary
 *                            (@INPUTS@); an input that the product-factor
 *                            elimination replaced by z = c f is returned as z / c
 *                            (0 when its binary is off); NaN when no solution.
 * modes   [@NAME_U@_NB]      binaries of stages 0..N-1 (stage-major, @NBS@ per stage),
 *                            -1 when no solution.
 * cost    [1]                optimal cost of the MIQP (NaN when no solution).
 *
 * Returns @NAME_U@_OPTIMAL (0), @NAME_U@_INFEASIBLE (1: x0 outside its bounds or no
 * feasible point), or a negative DAQP exit flag (solver failure).
 * Not reentrant: the step uses static buffers (one controller per process thread).
 */
#ifndef @NAME_U@_H
#define @NAME_U@_H

#ifdef __cplusplus
extern "C" {
#endif

#define @NAME_U@_NX @NX@
#define @NAME_U@_NPARAMS @NPARAMS@
#define @NAME_U@_NU @NU@
#define @NAME_U@_NB @NB@
#define @NAME_U@_HORIZON @HORIZON@
#define @NAME_U@_NW @N@
#define @NAME_U@_OPTIMAL 0
#define @NAME_U@_INFEASIBLE 1

int @NAME@_step(const double *x0, const double *params, double *u0, int *modes,
                double *cost);
/* The full MIQP solution vector of the last successful step ([@NAME_U@_NW]). */
void @NAME@_solution(double *w);
/* Branch-and-bound nodes of the last step (QPs solved). */
int @NAME@_nodes(void);
/* Which tree answered the last step: 0 the toolbox's stage-wise tree (hmpc_tree.c),
 * 1 DAQP's branch and bound (the export's tree, or the toolbox's tree handed over),
 * -1 no tree ran (x0 outside its bounds, a failed data evaluation). */
int @NAME@_tree_used(void);
/* The relaxation of the toolbox's tree: 1 (the default) moves the binaries' curvature
 * into the linear term (backend cbnb's tighten=True), 0 keeps bnb's relaxation (more
 * nodes, the same answers).  Returns 0, or -1 when the step runs DAQP's tree. */
int @NAME@_set_tighten(int on);
/* Free what the step keeps from one call to the next (the toolbox's tree keeps the root
 * relaxation's working set, allocated on the first step); the next step starts cold.
 * Nothing to free for DAQP's tree. */
void @NAME@_release(void);
/* The box x0 must lie in ([@NAME_U@_NX] each; +-1e30 for no bound): the step returns
 * @NAME_U@_INFEASIBLE for an x0 outside it, so clip measured states into it first (as
 * the Python controllers do).  Either pointer may be NULL. */
void @NAME@_x0_bounds(double *lower, double *upper);

/* Filling params: parameter k (the @NAME_U@_PARAM_* indices below) at stage
 * 0..@NAME_U@_HORIZON, its entries column-major (a matrix parameter M[r + rows * c]).
 * HybridMPC repeats the value of stage N-1 at the terminal stage N for a per-stage
 * sequence of N values, and uses one value at every stage for a constant one.
 * Returns 0, or -1 for a bad k or stage. */
int @NAME@_set_parameter(double *params, int k, int stage, const double *value);
/* The previous step's switching binaries ([@NAME_U@_NPREV], e.g. from
 * @NAME@_previous), or NULL on the first step (sets the flag entry too). */
void @NAME@_set_previous(double *params, const double *previous);
/* The switching binaries of the last successful step, to pass on with
 * @NAME@_set_previous at the next step ([@NAME_U@_NPREV]). */
void @NAME@_previous(double *previous);

#define @NAME_U@_NPREV @NPREV@
#define @NAME_U@_NSTAGE_PARAMS @NSTAGE@
@PARAM_MACROS@

#ifdef __cplusplus
}
#endif
#endif
"""

STEP = r"""/* @NAME@ step: MIQP data (CasADi-generated) -> @TREE_NAME@ -> u0. */
#include <math.h>
#include <string.h>
#include "@NAME@.h"
#include "@NAME@_data.h"
#include "api.h"

/* 1: the toolbox's stage-wise branch and bound (hmpc_tree.c, backend cbnb) over DAQP's
 * QPs, DAQP's own branch and bound only when it hands over; 0: DAQP's branch and bound */
#define HMPC_TREE @TREE@
#if HMPC_TREE
#include "hmpc_tree.h"
int hmpc_presolve(int n, int m, const double *A, const double *lbA, const double *ubA,
                  const double *lbx, const double *ubx, const int *is_binary,
                  double *lbx_out, double *ubx_out, int *keep, double *A_out,
                  double *lbA_out, double *ubA_out);
#endif

#define NX @NX@
#define NP (@NX@ + @NPARAMS@)
#define NW @N@
#define MR @M@
#define NB @NB@
#define NC @NC@
#define NU @NU@
#define FEAS_TOL 1e-6
#define BIG 1e30
#define BIAS_ZERO @BIAS_ZERO@

@CONSTANTS@

static casadi_real p_[NP], Hreg[NW * NW + 1], freg[NW + 1], H[NW * NW + 1], f[NW + 1],
    c_[1], At[NW * MR + 1], lbA[MR + 1], ubA[MR + 1];
static casadi_real w_[@SZ_W@ + 1];
static casadi_int iw_[@SZ_IW@ + 1];
static double Ak[NW * MR + 1], bu[NW + MR + 1], bl[NW + MR + 1], lam[NW + MR + 1];
static int sense[NW + MR + 1];
static double x_[NW + 1], xlast[NW + 1];
static double Hcc[NC * NC + 1], fc[NC + 1], Ac[NC * MR + 1], xc[NC + 1];
static double pbu[NW + MR + 1], pbl[NW + MR + 1];
static int psense[NW + MR + 1];
static int nodes_ = 0, tree_used_ = -1;

static double wl[NW + 1], wu[NW + 1];   /* presolved simple bounds */
static int keep_[MR + 1];                 /* rows handed on (not moved into bounds) */
static const int IS_BIN[NW + 1] = {@IS_BIN@};

/* The Python presolve (toolbox.reductions.presolve): singleton rows become bounds
 * (rounded inward for binaries), rows implied by the bounds are dropped.  Without it
 * DAQP 0.11's branch and bound reports some feasible problems infeasible.
 * Returns -1 when a box is empty. */
static int presolve(void) {
    int i, j, r;
    for (i = 0; i < NW; i++) { wl[i] = LBW[i]; wu[i] = UBW[i]; }
    for (r = 0; r < MR; r++) {
        const double *row = At + (size_t)r * NW;
        int cnt = 0, col = -1;
        keep_[r] = 1;
        for (j = 0; j < NW; j++) if (row[j] != 0.0) { cnt++; col = j; }
        if (cnt == 1) {
            double a = row[col], lo = lbA[r] / a, hi = ubA[r] / a;
            if (a < 0) { double t = lo; lo = hi; hi = t; }
            if (IS_BIN[col]) { lo = ceil(lo - 1e-9); hi = floor(hi + 1e-9); }
            if (lo > wl[col]) wl[col] = lo;
            if (hi < wu[col]) wu[col] = hi;
            keep_[r] = 0;
        }
    }
    for (r = 0; r < MR; r++) {
        const double *row = At + (size_t)r * NW;
        double lo = 0.0, hi = 0.0, scale = 0.0;
        if (!keep_[r]) continue;
        for (j = 0; j < NW; j++) {
            double a = row[j];
            if (a > 0) { lo += a * wl[j]; hi += a * wu[j]; }
            else if (a < 0) { lo += a * wu[j]; hi += a * wl[j]; }
            if (fabs(a) > scale) scale = fabs(a);
        }
        if (isnan(lo)) lo = -INFINITY;       /* inf - inf: an unbounded side */
        if (isnan(hi)) hi = INFINITY;
        scale += 1.0;
        if (lo >= lbA[r] - 1e-9 * scale && hi <= ubA[r] + 1e-9 * scale) keep_[r] = 0;
    }
    for (i = 0; i < NW; i++) if (wl[i] > wu[i]) return -1;
    return 0;
}

static double clip(double v) { return v > BIG ? BIG : (v < -BIG ? -BIG : v); }

static int within(double v, double lo, double hi) {
    return v >= lo - FEAS_TOL * (1.0 + fabs(lo)) && v <= hi + FEAS_TOL * (1.0 + fabs(hi));
}

static void solve_qp(DAQPResult *res, DAQPProblem *qp, const DAQPSettings *s) {
    DAQPSettings copy = *s;
    daqp_quadprog(res, qp, &copy);
}

/* DAQP's problem with the regularised cost: simple bounds first, then the rows of A
 * that have a nonzero coefficient (a zero row only has to hold at 0). */
static int daqp_problem(DAQPProblem *qp) {
    int i, j, r, mr = 0;
    if (presolve()) return -1;
    for (i = 0; i < NB; i++) {                 /* as the Python backend: only the */
        int b = BIN[i];                        /* branched binaries are regularised */
        if (wl[b] == wu[b]) { Hreg[(size_t)b * NW + b] = H[(size_t)b * NW + b]; freg[b] = f[b]; }
    }
    for (i = 0; i < NW; i++) {
        bu[i] = clip(wu[i]);
        bl[i] = clip(wl[i]);
        sense[i] = IS_BIN[i] ? (wl[i] < wu[i] ? 16 : 5) : (wl[i] == wu[i] ? 5 : 0);
    }
    for (r = 0; r < MR; r++) {
        const double *row = At + (size_t)r * NW;
        int nz = 0;
        if (!keep_[r]) continue;
        for (j = 0; j < NW; j++) if (row[j] != 0.0) { nz = 1; break; }
        if (!nz) {
            if (lbA[r] > FEAS_TOL || ubA[r] < -FEAS_TOL) return -1;
            continue;
        }
        memcpy(Ak + (size_t)mr * NW, row, NW * sizeof(double));
        bu[NW + mr] = clip(ubA[r]);
        bl[NW + mr] = clip(lbA[r]);
        sense[NW + mr] = lbA[r] == ubA[r] ? 5 : 0;
        mr++;
    }
    qp->n = NW; qp->m = NW + mr; qp->ms = NW;
    qp->H = Hreg; qp->f = freg; qp->A = Ak; qp->bupper = bu; qp->blower = bl;
    qp->sense = sense; qp->break_points = NULL; qp->nh = 0; qp->problem_type = 0;
    return 0;
}

static int feasible(const double *x) {
    int i, j, r;
    for (i = 0; i < NW; i++) if (!isfinite(x[i]) || !within(x[i], wl[i], wu[i])) return 0;
    for (r = 0; r < MR; r++) {
        double v = 0.0;
        if (!keep_[r]) continue;
        const double *row = At + (size_t)r * NW;
        for (j = 0; j < NW; j++) v += row[j] * x[j];
        if (!within(v, lbA[r], ubA[r])) return 0;
    }
    return 1;
}

/* The continuous QP with the binaries of x fixed, with the original Hessian (the
 * Python backend's polish, toolbox.backends.common.PatternQP). */
static int polish(double *x) {
    int i, j, r, k, mr = 0, flag;
    for (i = 0; i < NC; i++) {
        int ci = CONT[i];
        for (j = 0; j < NC; j++) Hcc[i * NC + j] = H[(size_t)CONT[j] * NW + ci];
        fc[i] = f[ci];
        for (k = 0; k < NB; k++) fc[i] += H[(size_t)BIN[k] * NW + ci] * x[BIN[k]];
        bu[i] = clip(wu[ci]);
        bl[i] = clip(wl[ci]);
        sense[i] = wl[ci] == wu[ci] ? 5 : 0;
    }
    for (r = 0; r < MR; r++) {
        const double *row = At + (size_t)r * NW;
        double shift = 0.0;
        int has = 0;
        if (!keep_[r]) continue;
        for (k = 0; k < NB; k++) shift += row[BIN[k]] * x[BIN[k]];
        for (i = 0; i < NC; i++) if (row[CONT[i]] != 0.0) { has = 1; break; }
        if (!has) {
            if (!within(shift, lbA[r], ubA[r])) return -1;
            continue;
        }
        for (i = 0; i < NC; i++) Ac[(size_t)mr * NC + i] = row[CONT[i]];
        bu[NC + mr] = clip(ubA[r]) - shift;
        bl[NC + mr] = clip(lbA[r]) - shift;
        sense[NC + mr] = lbA[r] == ubA[r] ? 5 : 0;
        mr++;
    }
    if (NC == 0) return 1;
    memcpy(pbu, bu, (NC + mr) * sizeof(double));
    memcpy(pbl, bl, (NC + mr) * sizeof(double));
    memcpy(psense, sense, (NC + mr) * sizeof(int));
    DAQPProblem qp = {NC, NC + mr, NC, Hcc, fc, Ac, bu, bl, sense, NULL, 0, 0};
    DAQPResult res = {0};
    DAQPSettings s;
    res.x = xc; res.lam = lam;
    /* as FixedBinaryQP._cold: defaults, a larger pivot tolerance, forced prox */
    for (k = 0; k < 3; k++) {
        daqp_default_settings(&s);
        if (k == 1) s.pivot_tol = 1e-6;
        if (k == 2) { s.eps_prox = 1e-4; s.iter_limit = 100000; }
        memcpy(bu, pbu, (NC + mr) * sizeof(double));   /* fresh inputs per attempt */
        memcpy(bl, pbl, (NC + mr) * sizeof(double));
        memcpy(sense, psense, (NC + mr) * sizeof(int));
        solve_qp(&res, &qp, &s);
        if (res.exitflag == 1 || res.exitflag == -1) break;
    }
    flag = res.exitflag;
    if (flag == -1) return -1;
    if (flag != 1 && flag != 2 && flag != 4) return flag < 0 ? flag : -100;
    for (i = 0; i < NC; i++) x[CONT[i]] = xc[i];
    if (flag != 1 && !feasible(x)) return -100;
    return 1;
}

#if HMPC_TREE
static const int STAGE[NB + 1] = {@STAGE@};
static double Ap[NW * MR + 1], lbAp[MR + 1], ubAp[MR + 1], warm_[NB + 1];
static int rows_[MR + 1], have_warm_ = 0, tighten_ = 1;
static hmpc_tree_memory *memory_ = NULL;   /* root working set, carried across steps */

/* The toolbox's tree on the presolved MIQP, as backend cbnb is called from Python
 * (toolbox.reductions.presolve in C, the tightened relaxation, the rows named by their
 * index before the presolve, the previous step's binaries shifted by one stage as the
 * guess).  Returns 0 (x_ optimal), 1 (infeasible) or -1 (handed over). */
static int tree_step(void) {
    hmpc_problem p;
    hmpc_result r;
    int k;
    if (!memory_) memory_ = hmpc_tree_memory_new();   /* NULL: solved without memory */
    k = hmpc_presolve(NW, MR, At, lbA, ubA, LBW, UBW, IS_BIN, wl, wu, rows_, Ap, lbAp,
                      ubAp);
    memset(&p, 0, sizeof p);
    memset(&r, 0, sizeof r);
    p.n = NW; p.m = k; p.nb = NB;
    p.H = H; p.f = f; p.A = Ap; p.lbA = lbAp; p.ubA = ubAp; p.lbx = wl; p.ubx = wu;
    p.c = c_[0]; p.binary = BIN; p.stage = STAGE; p.warm = have_warm_ ? warm_ : NULL;
    p.tighten = tighten_; p.row_ids = rows_;
    r.x = x_;
    hmpc_tree_solve(&p, &r, memory_);
    nodes_ = r.nodes;
    if (r.status == HMPC_OPTIMAL) {
        for (k = 0; k < NB; k++) x_[BIN[k]] = rint(x_[BIN[k]]);   /* fixed at the leaf */
        return 0;
    }
    if (r.status == HMPC_INFEASIBLE || r.status == HMPC_TRIVIAL_INFEASIBLE) return 1;
    return -1;
}

/* The guess of the next step: these binaries one stage on (the last stage repeated). */
static void remember_warm(void) {
    int i;
    for (i = 0; i < NB; i++) {
        int from = i + @NBS@ < NB ? i + @NBS@ : i;
        warm_[i] = rint(x_[BIN[from]]);
    }
    have_warm_ = 1;
}
#endif

int @NAME@_step(const double *x0, const double *params, double *u0, int *modes,
                double *cost) {
    int i, j, flag;
    const casadi_real *arg[1];
    casadi_real *res[8];
    DAQPProblem qp;
    DAQPResult out = {0};
    DAQPSettings s;
    for (i = 0; i < NU; i++) u0[i] = NAN;
    for (i = 0; i < NB; i++) modes[i] = -1;
    *cost = NAN;
    nodes_ = 0;
    tree_used_ = -1;
    for (i = 0; i < NX; i++)
        if (!(x0[i] >= LBX0[i] - 1e-9 && x0[i] <= UBX0[i] + 1e-9)) return @NAME_U@_INFEASIBLE;
    memcpy(p_, x0, NX * sizeof(double));
    if (NP > NX) memcpy(p_ + NX, params, (NP - NX) * sizeof(double));
    arg[0] = p_;
    res[0] = Hreg; res[1] = freg; res[2] = H; res[3] = f; res[4] = c_; res[5] = At;
    res[6] = lbA; res[7] = ubA;
    if (@NAME@_data(arg, res, iw_, w_, 0)) return -101;
#if HMPC_TREE
    tree_used_ = 0;
    flag = tree_step();
    if (flag == 1) { have_warm_ = 0; return @NAME_U@_INFEASIBLE; }
    if (flag == 0) goto answer;
    /* handed over (continuous Hessian not strictly convex, a node without a certified
     * answer): DAQP's branch and bound answers, as bnb does in Python */
#endif
    tree_used_ = 1;
    if (daqp_problem(&qp)) return @NAME_U@_INFEASIBLE;
    daqp_default_settings(&s);
    out.x = x_; out.lam = lam;
    solve_qp(&out, &qp, &s);
    nodes_ += out.nodes;
    flag = out.exitflag;
    if (flag == -1) return @NAME_U@_INFEASIBLE;
    if (flag != 1 && flag != 2 && flag != 4 && flag != 5) return flag < 0 ? flag : -100;
    for (i = 0; i < NB; i++) {                 /* snap the binaries to 0/1 */
        double v = rint(x_[BIN[i]]);
        if (v < wl[BIN[i]]) v = wl[BIN[i]];
        if (v > wu[BIN[i]]) v = wu[BIN[i]];
        x_[BIN[i]] = v;
    }
    if (!(flag == 1 && BIAS_ZERO && feasible(x_))) {
        int pf = polish(x_);
        if (pf == -1) return -100;             /* leaf pattern has no continuous point */
        if (pf < 0) return pf;
    }
#if HMPC_TREE
answer:
    remember_warm();
#endif
    {
        double J = c_[0];
        for (i = 0; i < NW; i++) {
            double Hx = 0.0;
            for (j = 0; j < NW; j++) Hx += H[(size_t)j * NW + i] * x_[j];
            J += 0.5 * x_[i] * Hx + f[i] * x_[i];
        }
        *cost = J;
    }
    for (i = 0; i < NU; i++) u0[i] = x_[U_IDX[i]] * U_SCALE[i];
    for (i = 0; i < NB; i++) modes[i] = (int)x_[BIN[i]];
    memcpy(xlast, x_, NW * sizeof(double));
    return @NAME_U@_OPTIMAL;
}

void @NAME@_solution(double *w) { memcpy(w, xlast, NW * sizeof(double)); }

int @NAME@_set_parameter(double *params, int k, int stage, const double *value) {
    if (k < 0 || k >= N_PARDEF || stage < 0 || stage > @HORIZON@) return -1;
    memcpy(params + (size_t)stage * @NSTAGE@ + PAR_START[k], value,
           PAR_SIZE[k] * sizeof(double));
    return 0;
}

void @NAME@_set_previous(double *params, const double *previous) {
    double *at = params + (size_t)(@HORIZON@ + 1) * @NSTAGE@;
    int i;
    for (i = 0; i < @NPREV@; i++) at[i] = previous ? previous[i] : 0.0;
    at[@NPREV@] = previous ? 1.0 : 0.0;
}

void @NAME@_previous(double *previous) {
    int i;
    for (i = 0; i < @NPREV@; i++) previous[i] = xlast[PREV_IDX[i]];
}

int @NAME@_nodes(void) { return nodes_; }

int @NAME@_tree_used(void) { return tree_used_; }

void @NAME@_release(void) {
#if HMPC_TREE
    hmpc_tree_memory_free(memory_);
    memory_ = NULL;
    have_warm_ = 0;
#endif
}

int @NAME@_set_tighten(int on) {
#if HMPC_TREE
    tighten_ = on != 0;
    return 0;
#else
    (void)on;
    return -1;
#endif
}

void @NAME@_x0_bounds(double *lower, double *upper) {
    int i;
    for (i = 0; i < NX; i++) {
        if (lower) lower[i] = LBX0[i];
        if (upper) upper[i] = UBX0[i];
    }
}
"""

CHECK = r"""/* @NAME@_check: run the exported step on the exported test vectors and compare with
 * the Python controller's answers (inputs within 1e-8, or equal costs within 1e-6 rel). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "@NAME@.h"

#define NX @NAME_U@_NX
#define NPAR @NAME_U@_NPARAMS
#define NU @NAME_U@_NU
#define NB @NAME_U@_NB

static int by_value(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* ./@NAME@_check [testvectors.txt [repeats]]: each vector is solved `repeats` times
 * (default 1) and the fastest time of each counts in the printed median, p99, max. */
int main(int argc, char **argv) {
    const char *path = argc > 1 ? argv[1] : "testvectors.txt";
    int repeats = argc > 2 ? atoi(argv[2]) : 1;
    FILE *fp = fopen(path, "r");
    int K, i, k, r, matched = 0, status_ok = 0;
    double x0[NX + 1], par[NPAR + 1], u_ref[NU + 1], u[NU + 1], J_ref, J, elapsed = 0.0;
    double *times;
    int m_ref[NB + 1], m[NB + 1], st_ref;
    if (!fp || fscanf(fp, "%d", &K) != 1) { fprintf(stderr, "cannot read %s\n", path); return 2; }
    if (repeats < 1) repeats = 1;
    times = malloc((K > 0 ? K : 1) * sizeof(double));
    for (k = 0; k < K; k++) {
        struct timespec t0, t1;
        int ok = 1, same_modes = 1, st = 0;
        for (i = 0; i < NX; i++) ok &= fscanf(fp, "%lf", &x0[i]) == 1;
        for (i = 0; i < NPAR; i++) ok &= fscanf(fp, "%lf", &par[i]) == 1;
        ok &= fscanf(fp, "%d", &st_ref) == 1;
        for (i = 0; i < NU; i++) ok &= fscanf(fp, "%lf", &u_ref[i]) == 1;
        for (i = 0; i < NB; i++) ok &= fscanf(fp, "%d", &m_ref[i]) == 1;
        ok &= fscanf(fp, "%lf", &J_ref) == 1;
        if (!ok) { fprintf(stderr, "malformed test vector %d\n", k); return 2; }
        times[k] = INFINITY;
        for (r = 0; r < repeats; r++) {
            double dt;
            clock_gettime(CLOCK_MONOTONIC, &t0);
            st = @NAME@_step(x0, par, u, m, &J);
            clock_gettime(CLOCK_MONOTONIC, &t1);
            dt = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
            if (dt < times[k]) times[k] = dt;
        }
        elapsed += times[k];
        if (st != st_ref) {
            printf("vector %d: status %d, expected %d\n", k, st, st_ref);
            continue;
        }
        status_ok++;
        if (st != 0) { matched++; continue; }
        {
            int u_ok = 1;
            for (i = 0; i < NU; i++) u_ok &= fabs(u[i] - u_ref[i]) <= 1e-8;
            for (i = 0; i < NB; i++) same_modes &= m[i] == m_ref[i];
            if ((u_ok && same_modes) || fabs(J - J_ref) <= 1e-6 * fmax(1.0, fabs(J_ref)))
                matched++;
            else
                printf("vector %d: cost %.10g, expected %.10g\n", k, J, J_ref);
        }
    }
    fclose(fp);
    @NAME@_release();
    printf("matched %d of %d (statuses %d of %d); mean step %.1f us\n", matched, K,
           status_ok, K, K ? 1e6 * elapsed / K : 0.0);
    if (K > 0) {
        qsort(times, K, sizeof(double), by_value);
        printf("step time (best of %d): median %.1f us, p99 %.1f us, max %.1f us\n",
               repeats, 1e6 * times[K / 2], 1e6 * times[(int)(0.99 * (K - 1))],
               1e6 * times[K - 1]);
    }
    free(times);
    return matched == K ? 0 : 1;
}
"""

MAKEFILE = r"""# Exported hybrid MPC step @NAME@ (toolbox.export): static library, shared library,
# check program.  `make` builds all, `make check` runs the test vectors.
CC = gcc
CFLAGS = -O3 -fPIC -Wall -Idaqp/include
# DAQP @DAQP_VERSION@ built as its Python package is (setup.py), EXIT_OPTIMAL defined
# for sources that use the older constant name.
DAQP_FLAGS = -fassociative-math -fno-signed-zeros -fno-trapping-math -DEXIT_OPTIMAL=1
DAQP_SRC = $(wildcard daqp/src/*.c)
OBJ = @NAME@.o @NAME@_data.o @TREE_OBJ@$(DAQP_SRC:.c=.o)

all: lib@NAME@.a lib@NAME@.so @NAME@_check

daqp/src/%.o: daqp/src/%.c
	$(CC) $(CFLAGS) $(DAQP_FLAGS) -w -c $< -o $@

%.o: %.c @NAME@.h
	$(CC) $(CFLAGS) -c $< -o $@

@NAME@_data.o: @NAME@_data.c
	$(CC) $(CFLAGS) -Wno-unused -c $< -o $@

""" + link_rules("*.o daqp/src/*.o")
