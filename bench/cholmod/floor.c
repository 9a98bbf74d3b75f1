/* The floor of the factorization: CHOLMOD (SuiteSparse) on a matrix that graphslam wrote
 * (`cargo run --release --example export_omega -- FILE OUT.mtx`), timed as graphslam times its own:
 * the symbolic analysis once, then the median of RUNS numeric factorizations and of as many solves.
 *
 *   cc -O2 floor.c -o floor -I/usr/include/suitesparse -lcholmod -lsuitesparseconfig -lm
 *   ./floor OUT.mtx [RUNS [OUT.perm]]
 *
 * One JSON line per way of factorizing: simplicial LDLᵀ and supernodal LLᵀ, each in graphslam's elimination
 * order (when OUT.perm is given: the same L as graphslam's), with CHOLMOD's AMD and with METIS (nested
 * dissection of the scalar graph). A development benchmark, not part of the tests. */
#include <cholmod.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

static int by_value(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(double *v, int n) {
    qsort(v, n, sizeof *v, by_value);
    return v[n / 2];
}

static void run(cholmod_sparse *A, int supernodal, int ordering, int *perm, const char *name, int runs,
                cholmod_common *c) {
    c->supernodal = supernodal ? CHOLMOD_SUPERNODAL : CHOLMOD_SIMPLICIAL;
    c->nmethods = 1;
    c->method[0].ordering = ordering;
    c->postorder = 1;
    double t = now();
    cholmod_factor *L = perm ? cholmod_analyze_p(A, perm, NULL, 0, c) : cholmod_analyze(A, c);
    double analyse = now() - t;
    if (!L) {
        printf("{\"way\":\"%s\",\"error\":\"analyse failed (%d)\"}\n", name, c->status);
        return;
    }
    cholmod_dense *b = cholmod_ones(A->nrow, 1, CHOLMOD_REAL, c);
    double *tf = malloc(runs * sizeof *tf), *ts = malloc(runs * sizeof *ts);
    for (int r = 0; r < runs; r++) {
        t = now();
        cholmod_factorize(A, L, c);
        tf[r] = now() - t;
        if (c->status != CHOLMOD_OK) {
            printf("{\"way\":\"%s\",\"error\":\"factorize failed (%d)\"}\n", name, c->status);
            return;
        }
        t = now();
        cholmod_dense *x = cholmod_solve(CHOLMOD_A, L, b, c);
        ts[r] = now() - t;
        cholmod_free_dense(&x, c);
    }
    printf("{\"way\":\"%s\",\"nnz_l\":%.0f,\"flops\":%.4g,\"seconds_analyse\":%.6f,"
           "\"seconds_factorize\":%.6f,\"seconds_solve\":%.6f}\n",
           name, c->lnz, c->fl, analyse, median(tf, runs), median(ts, runs));
    free(tf);
    free(ts);
    cholmod_free_dense(&b, c);
    cholmod_free_factor(&L, c);
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s MATRIX.mtx [RUNS]\n", argv[0]);
        return 2;
    }
    int runs = argc > 2 ? atoi(argv[2]) : 11;
    if (runs < 1) runs = 1;
    cholmod_common c;
    cholmod_start(&c);
    FILE *f = fopen(argv[1], "r");
    if (!f) {
        perror(argv[1]);
        return 1;
    }
    cholmod_sparse *A = cholmod_read_sparse(f, &c);
    fclose(f);
    if (!A || A->stype == 0) {
        fprintf(stderr, "%s: not a symmetric sparse matrix\n", argv[1]);
        return 1;
    }
    if (argc > 3) {
        int n = (int)A->nrow, *perm = malloc(n * sizeof *perm);
        FILE *p = fopen(argv[3], "r");
        if (!p) {
            perror(argv[3]);
            return 1;
        }
        for (int i = 0; i < n; i++) {
            if (fscanf(p, "%d", &perm[i]) != 1 || perm[i] < 1 || perm[i] > n) {
                fprintf(stderr, "%s: line %d: not an index in 1..%d\n", argv[3], i + 1, n);
                return 1;
            }
            perm[i] -= 1;
        }
        fclose(p);
        run(A, 0, CHOLMOD_GIVEN, perm, "simplicial-graphslam-order", runs, &c);
        run(A, 1, CHOLMOD_GIVEN, perm, "supernodal-graphslam-order", runs, &c);
        free(perm);
    }
    run(A, 0, CHOLMOD_AMD, NULL, "simplicial-amd", runs, &c);
    run(A, 1, CHOLMOD_AMD, NULL, "supernodal-amd", runs, &c);
    run(A, 0, CHOLMOD_METIS, NULL, "simplicial-metis", runs, &c);
    run(A, 1, CHOLMOD_METIS, NULL, "supernodal-metis", runs, &c);
    cholmod_free_sparse(&A, &c);
    cholmod_finish(&c);
    return 0;
}
