/* Bilinear forms and rank-1 updates of weight vectors over a Kronecker-product basis:
 * the 3^9-node part of the RBF-NN law (gibcosim/control/laws/nn.py), as two CasADi
 * external functions. nn.py calls them from the law's CasADi expressions (so CasADi
 * evaluates them in Python, loaded from a shared library built from this file, and
 * its generated C calls them in the FMU, linked from this file).
 *
 * Block i (i < KK_NB) has the basis S_i = P_i (x) Q_i (P_i of length KK_LP, Q_i of
 * length KK_LQ) and the weights theta_i (KK_LP*KK_LQ, row-major: the KK_LP x KK_LQ
 * matrix T_i), and
 *
 *   gibcosim_kron_out  (P, Q, theta)         -> y:      y_i = theta_i . S_i = P_i' T_i Q_i
 *   gibcosim_kron_step (P, Q, theta, dd, gz) -> (theta_next, norms):
 *       theta_next_i = dd_i theta_i + gz_i S_i,  norms_i = ||theta_next_i||_2
 *
 * without ever forming S_i: the output is one read pass over theta, the update one
 * pass that also sums the squares. Sizes come from kron_kernel_config.h, generated per
 * configuration by nn.py. A null input means zeros and a null output is not wanted
 * (CasADi's convention); outputs must not overlap inputs.
 *
 * With KK_PREP and KK_UPDATE defined (the FMU build), KK_UPDATE is the FMU wrapper's
 * discrete update (x, d, u, p, xi, delta) -> d_next with d = [theta, norms]: the
 * generated KK_PREP (the law's CasADi part, same inputs) gives [P, Q, dd, gz] and the
 * kernel writes theta_next and the norms straight into d_next. (Called through the
 * generated code, the kernel's output would land in a work vector and be copied.)
 *
 * Vectorisation: -O3 with -fassociative-math (the short final sums may be reordered);
 * with GCC >= 11 on x86-64 the two passes are cloned for x86-64-v4 (AVX-512) and -v3
 * (AVX2) and the variant is picked when the library is loaded, so the binary still runs
 * on any x86-64.
 */
#include <math.h>

#include "kron_kernel_config.h"

typedef double casadi_real;
typedef long long int casadi_int;

#define KK_L (KK_LP * KK_LQ)
#define KK_ZEROS (KK_LP > KK_LQ ? KK_LP : KK_LQ)
/* Independent partial sums of the squares in the update (several vector registers). */
#define KK_CHUNK 32

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 11
#define KK_CLONES __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#else
#define KK_CLONES
#endif

static const casadi_real kk_zeros[KK_ZEROS];

/* Compressed column sparsity of dense column vectors: {rows, 1, 1} means dense. */
static const casadi_int kk_sp_p[3] = {KK_NB * KK_LP, 1, 1};
static const casadi_int kk_sp_q[3] = {KK_NB * KK_LQ, 1, 1};
static const casadi_int kk_sp_theta[3] = {KK_NB * KK_L, 1, 1};
static const casadi_int kk_sp_nb[3] = {KK_NB, 1, 1};

/* P' T Q for one block: the rows of T are accumulated into w = T' P, two rows at a
 * time (the long loop has no reduction, so it vectorises as it is), then w . Q. */
KK_CLONES static casadi_real kk_bilinear(const casadi_real *restrict p,
                                         const casadi_real *restrict q,
                                         const casadi_real *restrict t) {
    casadi_real w[KK_LQ], y = 0.0;
    int a = 0, b;
    for (b = 0; b < KK_LQ; ++b) w[b] = 0.0;
    for (; a + 1 < KK_LP; a += 2) {
        const casadi_real *r0 = t + a * KK_LQ, *r1 = r0 + KK_LQ, p0 = p[a], p1 = p[a + 1];
        for (b = 0; b < KK_LQ; ++b) w[b] += p0 * r0[b] + p1 * r1[b];
    }
    for (; a < KK_LP; ++a) {
        const casadi_real *r0 = t + a * KK_LQ, p0 = p[a];
        for (b = 0; b < KK_LQ; ++b) w[b] += p0 * r0[b];
    }
    for (b = 0; b < KK_LQ; ++b) y += w[b] * q[b];
    return y;
}

/* T' = dd T + gz P Q' for one block (t null: T = 0; out null: not stored); returns
 * ||T'||^2, summed in KK_CHUNK partial sums so it is not one long dependency chain. */
KK_CLONES static casadi_real kk_update(const casadi_real *restrict p,
                                       const casadi_real *restrict q,
                                       const casadi_real *restrict t, casadi_real dd,
                                       casadi_real gz, casadi_real *restrict out) {
    casadi_real part[KK_CHUNK], scratch[KK_LQ], sq = 0.0;
    int a, b, k;
    for (k = 0; k < KK_CHUNK; ++k) part[k] = 0.0;
    for (a = 0; a < KK_LP; ++a) {
        const casadi_real *row = t ? t + a * KK_LQ : kk_zeros;
        casadi_real *dst = out ? out + a * KK_LQ : scratch;
        const casadi_real g = gz * p[a];
        for (b = 0; b + KK_CHUNK <= KK_LQ; b += KK_CHUNK) {
            for (k = 0; k < KK_CHUNK; ++k) {
                const casadi_real v = dd * row[b + k] + g * q[b + k];
                dst[b + k] = v;
                part[k] += v * v;
            }
        }
        for (; b < KK_LQ; ++b) {
            const casadi_real v = dd * row[b] + g * q[b];
            dst[b] = v;
            sq += v * v;
        }
    }
    for (k = 0; k < KK_CHUNK; ++k) sq += part[k];
    return sq;
}

/* (P, Q, theta) -> y */
int gibcosim_kron_out(const casadi_real **arg, casadi_real **res, casadi_int *iw,
                      casadi_real *w, int mem) {
    int i;
    (void)iw; (void)w; (void)mem;
    if (!res[0]) return 0;
    for (i = 0; i < KK_NB; ++i)
        res[0][i] = (arg[0] && arg[1] && arg[2])
            ? kk_bilinear(arg[0] + i * KK_LP, arg[1] + i * KK_LQ, arg[2] + i * KK_L) : 0.0;
    return 0;
}

/* (P, Q, theta, dd, gz) -> (theta_next, norms) */
int gibcosim_kron_step(const casadi_real **arg, casadi_real **res, casadi_int *iw,
                       casadi_real *w, int mem) {
    int i;
    (void)iw; (void)w; (void)mem;
    for (i = 0; i < KK_NB; ++i) {
        const casadi_real *p = arg[0] ? arg[0] + i * KK_LP : kk_zeros;
        const casadi_real *q = arg[1] ? arg[1] + i * KK_LQ : kk_zeros;
        const casadi_real *t = arg[2] ? arg[2] + i * KK_L : 0;
        const casadi_real dd = arg[3] ? arg[3][i] : 0.0, gz = arg[4] ? arg[4][i] : 0.0;
        const casadi_real sq = kk_update(p, q, t, dd, gz, res[0] ? res[0] + i * KK_L : 0);
        if (res[1]) res[1][i] = sqrt(sq);
    }
    return 0;
}

/* CasADi's external-function interface (read when the library is loaded from Python). */
casadi_int gibcosim_kron_out_n_in(void) { return 3; }
casadi_int gibcosim_kron_out_n_out(void) { return 1; }
const casadi_int *gibcosim_kron_out_sparsity_in(casadi_int i) {
    return i == 0 ? kk_sp_p : i == 1 ? kk_sp_q : i == 2 ? kk_sp_theta : 0;
}
const casadi_int *gibcosim_kron_out_sparsity_out(casadi_int i) {
    return i == 0 ? kk_sp_nb : 0;
}
casadi_int gibcosim_kron_step_n_in(void) { return 5; }
casadi_int gibcosim_kron_step_n_out(void) { return 2; }
const casadi_int *gibcosim_kron_step_sparsity_in(casadi_int i) {
    return i == 0 ? kk_sp_p : i == 1 ? kk_sp_q : i == 2 ? kk_sp_theta
        : (i == 3 || i == 4) ? kk_sp_nb : 0;
}
const casadi_int *gibcosim_kron_step_sparsity_out(casadi_int i) {
    return i == 0 ? kk_sp_theta : i == 1 ? kk_sp_nb : 0;
}

#if defined(KK_PREP) && defined(KK_UPDATE)
int KK_PREP(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w,
            int mem);

/* The FMU's discrete update: arg = (x, d, u, p, xi, delta), res[0] = d_next. The
 * wrapper's res array is sized for KK_PREP too; res[0] is restored before returning. */
int KK_UPDATE(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w,
              int mem) {
    casadi_real small[KK_NB * (KK_LP + KK_LQ + 2)];
    casadi_real *d_next = res[0];
    const casadi_real *kargs[5];
    casadi_real *kres[2];
    int flag;
    res[0] = small;
    flag = KK_PREP(arg, res, iw, w, mem);
    res[0] = d_next;
    if (flag) return flag;
    kargs[0] = small;
    kargs[1] = small + KK_NB * KK_LP;
    kargs[2] = arg[1];
    kargs[3] = small + KK_NB * (KK_LP + KK_LQ);
    kargs[4] = kargs[3] + KK_NB;
    kres[0] = d_next;
    kres[1] = d_next ? d_next + KK_NB * KK_L : 0;
    return gibcosim_kron_step(kargs, kres, iw, w, mem);
}
#endif
