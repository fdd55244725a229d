/* The thermal step of clutchjax.thermal.step as a general C loop: one of the two C
 * baselines of benchmarks/thermal_speed.py (the other, stencil_tight.c, is the structured
 * grid's practical limit). Built there with the system compiler (cc -O3 -march=native, no
 * -ffast-math, so the field matches the JAX step to round-off). Row-major (nr, nz) arrays.
 *
 * Why "general": it reads the coefficients the way a code for an arbitrary (unstructured in
 * the coefficients) grid must, one value per node or link: gr (nr-1, nz) and gz (nr, nz-1)
 * conductances [W/K], dtc (nr, nz) = dt/capacity [s*K/J], plus the face heat q (nr) [W] and
 * the rim conductances hin, hout (nz) [W/K]. It does not exploit that on make_grid's grid
 * these collapse to per-index rates (see stencil_tight.c), so each step streams three full-size
 * coefficient arrays (gr, gz, dtc) beside the field: the cost of a per-node-coefficient
 * stencil on this CPU.
 *
 * Why this shape: the interior of each row (k = 1 .. nz-2 of j = 1 .. nr-2) is a branch-free
 * loop the compiler vectorises; the boundary nodes (rim rows, face columns) take the general
 * NODE path with its branches (a few percent of the nodes). One step is its own function
 * with restrict pointers (source and destination do not overlap within a step), and the two
 * buffers are swapped by pointer between steps outside it, where restrict would not hold.
 * After nsteps the field is in t when nsteps is even, in tmp when odd. */
#define NODE(T)                                                                             \
    {                                                                                       \
        int i = j * nz + k;                                                                 \
        T c = t[i], net = 0;                                                                \
        if (j + 1 < nr) net += gr[i] * (t[i + nz] - c);                                     \
        if (j > 0) net -= gr[i - nz] * (c - t[i - nz]);                                     \
        if (k + 1 < nz) net += gz[j * (nz - 1) + k] * (t[i + 1] - c);                       \
        if (k > 0) net -= gz[j * (nz - 1) + k - 1] * (c - t[i - 1]);                        \
        if (k == 0 || k == nz - 1) net += q[j];                                             \
        if (j == 0) net -= hin[k] * (c - amb);                                              \
        if (j == nr - 1) net -= hout[k] * (c - amb);                                        \
        tmp[i] = c + dtc[i] * net;                                                          \
    }
#define STENCIL(T, NAME)                                                                    \
static void NAME##_sweep(int nr, int nz, const T *restrict t, T *restrict tmp,              \
                         const T *restrict gr, const T *restrict gz, const T *restrict dtc, \
                         const T *restrict q, const T *restrict hin, const T *restrict hout,\
                         T amb) {                                                           \
    for (int j = 0; j < nr; j++) {                                                          \
        if (j == 0 || j == nr - 1) {                                                        \
            for (int k = 0; k < nz; k++) NODE(T)                                            \
            continue;                                                                       \
        }                                                                                   \
        { int k = 0; NODE(T) }                                                              \
        const T *tr = t + j * nz, *up = tr + nz, *dn = tr - nz;                             \
        const T *gu = gr + j * nz, *gd = gr + (j - 1) * nz, *gzr = gz + j * (nz - 1);       \
        const T *dc = dtc + j * nz;                                                         \
        T *out = tmp + j * nz;                                                              \
        for (int k = 1; k < nz - 1; k++) {                                                  \
            T c = tr[k];                                                                    \
            T net = gu[k] * (up[k] - c) - gd[k] * (c - dn[k])                               \
                  + gzr[k] * (tr[k + 1] - c) - gzr[k - 1] * (c - tr[k - 1]);                \
            out[k] = c + dc[k] * net;                                                       \
        }                                                                                   \
        { int k = nz - 1; NODE(T) }                                                         \
    }                                                                                       \
}                                                                                           \
void NAME(int nr, int nz, int nsteps, T *t, T *tmp, const T *gr, const T *gz, const T *dtc, \
          const T *q, const T *hin, const T *hout, T amb) {                                 \
    for (int s = 0; s < nsteps; s++) {                                                      \
        NAME##_sweep(nr, nz, t, tmp, gr, gz, dtc, q, hin, hout, amb);                       \
        T *sw = t; t = tmp; tmp = sw;                                                       \
    }                                                                                       \
}
STENCIL(double, stencil_f64)
STENCIL(float, stencil_f32)
