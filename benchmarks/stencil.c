/* The thermal step of clutchjax.thermal.step as a plain C loop: the practical limit of
 * this CPU for the same finite-volume stencil. Built by thermal_speed.py with the system
 * compiler (gcc -O3 -march=native). Row-major (nr, nz) arrays. The interior loop has no
 * branches, so the compiler vectorises it; the boundary nodes take the general path. */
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
void NAME(int nr, int nz, int nsteps, T *restrict t, T *restrict tmp, const T *restrict gr, \
          const T *restrict gz, const T *restrict dtc, const T *restrict q,                 \
          const T *restrict hin, const T *restrict hout, T amb) {                           \
    for (int s = 0; s < nsteps; s++) {                                                      \
        for (int j = 0; j < nr; j++) {                                                      \
            if (j == 0 || j == nr - 1) {                                                    \
                for (int k = 0; k < nz; k++) NODE(T)                                        \
                continue;                                                                   \
            }                                                                               \
            { int k = 0; NODE(T) }                                                          \
            const T *tr = t + j * nz, *up = tr + nz, *dn = tr - nz;                         \
            const T *gu = gr + j * nz, *gd = gr + (j - 1) * nz, *gzr = gz + j * (nz - 1);   \
            const T *dc = dtc + j * nz;                                                     \
            T *out = tmp + j * nz;                                                          \
            for (int k = 1; k < nz - 1; k++) {                                              \
                T c = tr[k];                                                                \
                T net = gu[k] * (up[k] - c) - gd[k] * (c - dn[k])                           \
                      + gzr[k] * (tr[k + 1] - c) - gzr[k - 1] * (c - tr[k - 1]);            \
                out[k] = c + dc[k] * net;                                                   \
            }                                                                               \
            { int k = nz - 1; NODE(T) }                                                     \
        }                                                                                   \
        T *sw = t; t = tmp; tmp = sw;                                                       \
    }                                                                                       \
}
STENCIL(double, stencil_f64)
STENCIL(float, stencil_f32)
