/* valgrind_driver: solve recorded MIQPs with the toolbox's compiled tree (hmpc_tree.c,
 * backend cbnb), one persistent memory across them as a controller carries it, then
 * again without memory; every answer compared with the Python cbnb's.  Written for
 * benchmarks/valgrind_tree.py, which dumps the MIQPs and runs this under memcheck.
 *
 *   ./valgrind_driver miqps.bin
 *
 * miqps.bin (native byte order): int count, then per MIQP: int n, m, nb, has_warm,
 * ref_status; double c, ref_cost; double H[n*n] (row-major), f[n], A[m*n] (row-major),
 * lbA[m], ubA[m], lbx[n], ubx[n], warm[nb] (if has_warm); int binary[nb], stage[nb],
 * rows[m].  Prints the counts and exits 1 on a disagreement.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "hmpc_tree.h"

typedef struct {
    int n, m, nb, has_warm, ref_status;
    double c, ref_cost;
    double *H, *f, *A, *lbA, *ubA, *lbx, *ubx, *warm;
    int *binary, *stage, *rows;
} instance;

static int read_doubles(FILE *fp, double **out, size_t count) {
    *out = malloc((count ? count : 1) * sizeof(double));
    return *out && fread(*out, sizeof(double), count, fp) == count;
}

static int read_ints(FILE *fp, int **out, size_t count) {
    *out = malloc((count ? count : 1) * sizeof(int));
    return *out && fread(*out, sizeof(int), count, fp) == count;
}

static int read_instance(FILE *fp, instance *q) {
    int head[5];
    double vals[2];
    size_t n, m, nb;
    if (fread(head, sizeof(int), 5, fp) != 5 || fread(vals, sizeof(double), 2, fp) != 2)
        return 0;
    q->n = head[0]; q->m = head[1]; q->nb = head[2]; q->has_warm = head[3];
    q->ref_status = head[4]; q->c = vals[0]; q->ref_cost = vals[1];
    n = (size_t)q->n; m = (size_t)q->m; nb = (size_t)q->nb;
    q->warm = NULL;
    return read_doubles(fp, &q->H, n * n) && read_doubles(fp, &q->f, n) &&
           read_doubles(fp, &q->A, m * n) && read_doubles(fp, &q->lbA, m) &&
           read_doubles(fp, &q->ubA, m) && read_doubles(fp, &q->lbx, n) &&
           read_doubles(fp, &q->ubx, n) &&
           (!q->has_warm || read_doubles(fp, &q->warm, nb)) &&
           read_ints(fp, &q->binary, nb) && read_ints(fp, &q->stage, nb) &&
           read_ints(fp, &q->rows, m);
}

static void free_instance(instance *q) {
    free(q->H); free(q->f); free(q->A); free(q->lbA); free(q->ubA); free(q->lbx);
    free(q->ubx); free(q->warm); free(q->binary); free(q->stage); free(q->rows);
}

/* 0 when the answer is the reference's: the same verdict (optimal 0, infeasible 1 or 2,
 * handed over < 0 as the Python side reports it) and the cost within 1e-6 relative */
static int solve_one(const instance *q, hmpc_tree_memory *mem, int *nodes) {
    hmpc_problem p = {0};
    hmpc_result r = {0};
    double *x = malloc((size_t)q->n * sizeof(double));
    int st, bad;
    p.n = q->n; p.m = q->m; p.nb = q->nb; p.H = q->H; p.f = q->f; p.A = q->A;
    p.lbA = q->lbA; p.ubA = q->ubA; p.lbx = q->lbx; p.ubx = q->ubx; p.c = q->c;
    p.binary = q->binary; p.stage = q->stage; p.warm = q->warm; p.tighten = 1;
    p.row_ids = q->rows;
    r.x = x;
    st = hmpc_tree_solve(&p, &r, mem);
    *nodes += r.nodes;
    if (st == HMPC_TRIVIAL_INFEASIBLE) st = HMPC_INFEASIBLE;
    if (st < 0) st = -1;
    bad = st != q->ref_status ||
          (st == HMPC_OPTIMAL &&
           fabs(r.cost - q->ref_cost) > 1e-6 * fmax(1.0, fabs(q->ref_cost)));
    free(x);
    return bad;
}

int main(int argc, char **argv) {
    FILE *fp = fopen(argc > 1 ? argv[1] : "miqps.bin", "rb");
    instance *qs;
    int count, k, pass, bad = 0, nodes = 0;
    if (!fp || fread(&count, sizeof(int), 1, fp) != 1 || count < 0) {
        fprintf(stderr, "cannot read the MIQP file\n");
        return 2;
    }
    qs = calloc(count ? (size_t)count : 1, sizeof(instance));
    for (k = 0; k < count; k++)
        if (!read_instance(fp, &qs[k])) { fprintf(stderr, "malformed MIQP %d\n", k); return 2; }
    fclose(fp);
    for (pass = 0; pass < 2; pass++) {          /* 0: persistent memory, 1: none */
        hmpc_tree_memory *mem = pass == 0 ? hmpc_tree_memory_new() : NULL;
        for (k = 0; k < count; k++) {
            if (solve_one(&qs[k], mem, &nodes)) {
                printf("pass %d, MIQP %d: differs from the Python cbnb\n", pass, k);
                bad++;
            }
        }
        hmpc_tree_memory_free(mem);
    }
    for (k = 0; k < count; k++) free_instance(&qs[k]);
    free(qs);
    printf("solved %d MIQPs twice (persistent memory, none): %d disagreements, %d QPs\n",
           count, bad, nodes);
    return bad ? 1 : 0;
}
