/* hmpc_tree: the toolbox's stage-wise branch and bound over certified DAQP QPs, in C
 * (backend "cbnb", toolbox/backends/cbnb.py; the Python reference is backend "bnb").
 *
 *   minimize 0.5 x'Hx + f'x + c  s.t.  lbA <= A x <= ubA,  lbx <= x <= ubx,
 *            x[binary[k]] in {0, 1}
 *
 * H (n x n) and A (m x n) dense, row-major.  The binaries are branched stage by
 * stage (stage[k]; -1: a group of its own): a node fixes the binaries of the first
 * groups to admissible patterns (those that satisfy every row involving only the
 * group's binaries, e.g. 3 for d1 + d2 <= 1).  Every prune is proven: by a lower
 * bound from a KKT check of the node's relaxation (weak duality, as
 * toolbox.backends.qp.check_kkt) or from the parent's certificate and the curvature
 * along the fixed binaries, or by a Farkas certificate checked here.
 */
#ifndef HMPC_TREE_H
#define HMPC_TREE_H

#ifdef __cplusplus
extern "C" {
#endif

/* result status */
#define HMPC_OPTIMAL 0
#define HMPC_INFEASIBLE 1            /* proved: see detail */
#define HMPC_TRIVIAL_INFEASIBLE 2    /* empty box, binary without 0/1, lbA > ubA, zero row */
#define HMPC_NODE_LIMIT 3            /* budget of QPs spent (incumbent in x if has_point) */
#define HMPC_TIME_LIMIT 4
#define HMPC_NOT_STRICTLY_CONVEX -1  /* the continuous part of H has no curvature somewhere */
#define HMPC_UNRESOLVED -2           /* a node QP had no certified answer */
#define HMPC_NO_MEMORY -3

/* detail of HMPC_INFEASIBLE */
#define HMPC_PROOF_TREE 0            /* every branch refuted by a checked Farkas certificate */
#define HMPC_PROOF_LOGIC 1           /* a group's logic rows admit no pattern (group in aux) */
#define HMPC_PROOF_FIXED_ROW 2       /* a row of fixed variables only is violated (row in aux) */
#define HMPC_CLAIM_ROOT 3            /* NOT a proof: DAQP found the root relaxation infeasible
                                      * and its direction gave no Farkas certificate; the
                                      * caller must confirm (the registry asks HiGHS) */

typedef struct {
    int n, m, nb;
    const double *H, *f, *A, *lbA, *ubA, *lbx, *ubx;
    double c;
    const int *binary;      /* nb positions */
    const int *stage;       /* nb stages (-1: none) */
    const double *warm;     /* nb guessed binaries, or NULL */
    int node_limit;         /* largest number of QPs (<= 0: none) */
    double time_limit;      /* s (<= 0: none) */
    int tighten;            /* 1: the tightened relaxation; 0: curvature eps on binaries */
    int fresh;              /* 1: DAQP set up afresh for every QP (reference path) */
    const int *row_ids;     /* m ids naming each row across calls (warm start), or NULL */
    int warm_only;          /* 1: every node's working set formed again from its parent's
                             * (the path before version 5; reference for tests); 0: a
                             * child continues from its parent's DAQP state */
    int root_daqp;          /* 1: the root QP always by DAQP (reference for tests; the
                             * path before version 6); 0: first from the last root's
                             * working set (memory), solved directly and KKT-checked,
                             * taken when certified and integral */
    int no_cutoff;          /* 1: every node QP solved to its end (reference for tests;
                             * the path before version 7); 0: a node QP stops once DAQP's
                             * bound reaches the incumbent's, pruned if the KKT check of
                             * its iterate proves that bound */
} hmpc_problem;

typedef struct {
    int status, detail, aux;
    int has_point;          /* x holds a certified point */
    int nodes;              /* QPs solved (relaxations and leaves) */
    int pruned_bound;       /* nodes pruned on their own proven bound */
    int pruned_parent;      /* nodes pruned on the parent's bound, without a QP */
    int pruned_infeasible;  /* nodes refuted by a checked Farkas certificate */
    int farkas_lv;          /* of which from a least-violation QP */
    int incumbents;         /* certified leaves that improved the incumbent */
    int iterations;         /* DAQP iterations in all */
    int resumed;            /* node QPs answered from their parent's DAQP state (kept
                             * working set and factors, the branched binaries switched) */
    int predicted;          /* 1: the root QP was answered from the last root's working
                             * set, without DAQP (see root_daqp) */
    int cut_off;            /* node QPs stopped at the incumbent's bound and pruned
                             * (see no_cutoff) */
    double cost;            /* J(x) of the original problem */
    double lower_bound;     /* proven lower bound of the incumbent's pattern QP */
    double leaf_gap;        /* (cost - lower_bound) / (1 + |cost|) */
    double primal;          /* largest bound or row violation of x, relative */
    double integrality;     /* largest distance of a binary of x from 0/1 */
    double theta;           /* the tightening used (0: none) */
    double *x;              /* n entries, the caller's buffer */
} hmpc_result;

/* What a caller may carry from one solve to the next (e.g. a controller's steps): the
 * relaxation's factorization for an unchanged reduced Hessian (compared entry by entry)
 * and the root relaxation's final working set, which warm-starts the next root.  It
 * never changes an answer's certificate, only how fast it is found. */
typedef struct hmpc_tree_memory hmpc_tree_memory;
hmpc_tree_memory *hmpc_tree_memory_new(void);
void hmpc_tree_memory_free(hmpc_tree_memory *mem);

/* Solve; returns res->status.  mem may be NULL.  The workspace is allocated per call
 * (freed on return). */
int hmpc_tree_solve(const hmpc_problem *prob, hmpc_result *res, hmpc_tree_memory *mem);

/* Whether row weights y prove that no bl <= x <= bu satisfies lo <= A x <= hi (the check
 * of every node refuted as infeasible; for tests).  A m x n row-major; y is changed. */
int hmpc_farkas_check(int n, int m, const double *A, const double *lo, const double *hi,
                      const double *bl, const double *bu, double *y);

/* The version of this interface (checked by the Python loader). */
int hmpc_tree_version(void);

#ifdef __cplusplus
}
#endif
#endif
