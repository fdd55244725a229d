/* The thermal step of clutchjax.thermal.step written as tightly as the structured grid
 * allows: the practical limit baseline of benchmarks/thermal_speed.py (beside the general
 * per-node-coefficient loop of stencil.c). Built there with `cc -O3 -march=native` and also
 * with -mprefer-vector-width=512 (see below), never -ffast-math: the sums are evaluated in
 * the order written (only FMA contraction, which GNU C allows by default, changes the
 * rounding), so the field matches the JAX step to round-off (measured after 2000 steps:
 * ~2e-16 relative in float64, ~6e-8 in float32).
 *
 * Why per-index coefficients. On the grid of make_grid the capacity of node (j, k) is
 * rho*c*A_j*h_k, the radial conductance between j and j+1 is lam*2*pi*r_{j+1/2}/dr*h_k and
 * the axial one lam*A_j/dz. Divided by the capacity, h_k cancels from the radial rates and
 * A_j from the axial ones, so with every rate pre-multiplied by dt:
 *   au[j] = dt*g_r(j, j+1)/C_j   (flow from the node above in r; 0 unused on j = nr-1)
 *   ad[j] = dt*g_r(j-1, j)/C_j   (flow from the node below in r; 0 unused on j = 0)
 *   az    = dt*lam/(rho*c*dz^2)  (interior k), 2*az on the half cells k = 0, nz-1
 *   qf[j] = dt*q_j/C_{j,0}       (face heat; the same on both faces, both are half cells)
 *   cin, cout = dt*h*r*2*pi*h_k/C_{rim,k}: h_k cancels, one scalar per rim.
 * So the loop reads two field rows' worth of data per node (the three rows it touches stay
 * in L1 as j advances) and writes one: no per-node coefficient array is streamed, where
 * stencil.c streams five. That is all the data the explicit step needs.
 *
 * Why this loop shape. Row-major (nr, nz) as in JAX, k contiguous: the interior of a row
 * (k = 1 .. nz-2) is one branch-free loop with row constants au, ad, az broadcast, which
 * the compiler vectorises (AVX2/AVX-512 on this machine); the two face columns k = 0 and
 * k = nz-1 are peeled (face heat, half-cell axial rate, one axial neighbour), and the two
 * rim rows j = 0 and j = nr-1 use the same row code specialised at compile time (one
 * radial neighbour, convection to ambient), so no branch is left per node. Each term is
 * written as rate*(neighbour - centre), the form of the JAX step (flows of temperature
 * differences), which keeps the update small against the centre value and the rounding
 * at the level of the JAX result. Two buffers are swapped by pointer each step (no copy);
 * the sweep of one step is its own function with restrict pointers, so the compiler may
 * assume the step's source and destination do not overlap, which holds within a step (the
 * swap is outside it, where restrict would not hold).
 *
 * What bounds it (measured on the development machine, a 2-core Sapphire Rapids VM, with
 * gcc 12): not memory. The two float64 buffers (2 x 196 KB on 401 x 61) stay in L2, and a
 * grid small enough for L1 runs within ~10 % of the same ns/node; the core is the limit:
 * per vector of nodes, 5 loads (4 unaligned), 9 arithmetic ops and 1 store. Hence the
 * benchmark also builds it with -mprefer-vector-width=512 (gcc's default on this CPU is
 * 256-bit vectors), ~25 % faster in float64, with bit-identical results. Tried and dropped,
 * as no faster within the noise: the shorter form sum(rate*T_nb) - (sum rate)*T (6 ops
 * instead of 9, but larger rounding: it cancels against the centre value), register
 * blocking of two rows per inner loop (8 loads per 2 nodes instead of 10), -funroll-loops.
 * Not tried, as it is no longer one step per sweep (what the JAX step is compared with):
 * fusing several time steps per sweep over a few rows (temporal blocking).
 *
 * After nsteps the field is in t when nsteps is even, in tmp when odd (as in stencil.c). */

#define ALWAYS_INLINE static inline __attribute__((always_inline))

#define TIGHT(T, S)                                                                                 \
    /* One row j; has_u/has_d: the radial neighbours exist; rim: the row loses heat to amb       \
     * at rate crim. Called with constant flags, so each of the three uses is its own code. */   \
    ALWAYS_INLINE void row_##S(T *restrict o, const T *restrict s, const T *restrict u,            \
                               const T *restrict d, T au, T ad, T az, T az2, T q, T crim, T amb,    \
                               int nz, const int has_u, const int has_d, const int rim) {           \
        /* k = 0: a face half cell, axial neighbour k = 1 only, face heat q */                     \
        {                                                                                           \
            T c = s[0], dT = q + az2 * (s[1] - c);                                                  \
            if (has_u) dT += au * (u[0] - c);                                                       \
            if (has_d) dT += ad * (d[0] - c);                                                       \
            if (rim) dT -= crim * (c - amb);                                                        \
            o[0] = c + dT;                                                                          \
        }                                                                                           \
        /* interior k: branch-free, vectorised */                                                   \
        for (int k = 1; k < nz - 1; k++) {                                                          \
            T c = s[k], dT = az * ((s[k + 1] - c) + (s[k - 1] - c));                                \
            if (has_u) dT += au * (u[k] - c);                                                       \
            if (has_d) dT += ad * (d[k] - c);                                                       \
            if (rim) dT -= crim * (c - amb);                                                        \
            o[k] = c + dT;                                                                          \
        }                                                                                           \
        /* k = nz-1: the other face */                                                              \
        {                                                                                           \
            int k = nz - 1;                                                                         \
            T c = s[k], dT = q + az2 * (s[k - 1] - c);                                              \
            if (has_u) dT += au * (u[k] - c);                                                       \
            if (has_d) dT += ad * (d[k] - c);                                                       \
            if (rim) dT -= crim * (c - amb);                                                        \
            o[k] = c + dT;                                                                          \
        }                                                                                           \
    }                                                                                               \
    /* One step: src -> dst. */                                                                     \
    static void sweep_##S(int nr, int nz, const T *restrict src, T *restrict dst,                  \
                          const T *restrict au, const T *restrict ad, T az, const T *restrict qf,   \
                          T cin, T cout, T amb) {                                                   \
        T az2 = 2 * az;                                                                             \
        row_##S(dst, src, src + nz, src, au[0], 0, az, az2, qf[0], cin, amb, nz, 1, 0, 1);          \
        for (int j = 1; j < nr - 1; j++) {                                                          \
            const T *s = src + (long)j * nz;                                                        \
            row_##S(dst + (long)j * nz, s, s + nz, s - nz, au[j], ad[j], az, az2, qf[j], 0, amb, nz,\
                    1, 1, 0);                                                                       \
        }                                                                                           \
        const T *s = src + (long)(nr - 1) * nz;                                                     \
        row_##S(dst + (long)(nr - 1) * nz, s, s, s - nz, 0, ad[nr - 1], az, az2, qf[nr - 1], cout, \
                amb, nz, 0, 1, 1);                                                                  \
    }                                                                                               \
    void stencil_tight_##S(int nr, int nz, int nsteps, T *t, T *tmp, const T *au, const T *ad,     \
                           T az, const T *qf, T cin, T cout, T amb) {                               \
        for (int n = 0; n < nsteps; n++) {                                                          \
            sweep_##S(nr, nz, t, tmp, au, ad, az, qf, cin, cout, amb);                              \
            T *sw = t;                                                                              \
            t = tmp;                                                                                \
            tmp = sw;                                                                               \
        }                                                                                           \
    }

TIGHT(double, f64)
TIGHT(float, f32)
