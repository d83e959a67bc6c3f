/* Plain C port of quad_att_env.kernel._advance_one + _deriv + _law for ONE configuration:
 * NFTSMC-LESO, LESO observer, RK4, continuous control law (evaluated at every stage),
 * no torque limit, sig = tanh with the gamma = 1.5, p = 0.5 sqrt fast path.
 *
 * Used only by quad_att_env.bench (speed baseline) and tests/test_c_loop.py (independent
 * implementation check). The arithmetic follows the kernel's order operation by operation
 * (gain-derived constants 3 w_o, 3 w_o^2, w_o^3, 1/(beta gamma), 1/b, 1/I hoisted out of the
 * loop, multiplications by reciprocals as in the kernel), so that, compiled without
 * floating-point contraction (-ffp-contract=off; numba does not fuse either), the results
 * equal the kernel's to rounding. sqrt is libm's (math.h); tanh is libm's as a C programmer
 * would write it (the speed baseline of `quadatt bench`), or, compiled with -DQUAD_OWN_TANH,
 * the kernel's own (kernel._tanh, operation by operation), with which the results equal the
 * kernel's to the last bit (tests/test_c_loop.py).
 *
 * Layouts (float64, C order), as in kernel.py:
 *   ref   (N, 3, 3, 3)  [step, point, channel, (r, r_dot, r_ddot)]
 *   gust  (N, 3, 3)     [step, point, channel] gust torque [N m] of one scenario
 *   gains (3, 4)        per channel (w_o, beta, k1, k2)
 *   b (3) nominal input gains, inertia (3) plant inertia
 *   x (15) state (in/out), acc (40) accumulators (in/out; NA = 12 per channel, then
 *   u_prev[3] at 36, t_div at 39).
 * Returns the status (0 running, 1 done, 2 diverged); *kout = step index reached.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#define NX 15
#define NA 12
#define NQ 9
#define A_ME 9
#define A_MAXU 10
#define A_TVU 11
#define A_UPREV 36
#define A_TDIV 39

typedef struct {
    const double *ref;
    const double *gust;
    double b[3], inv_b[3], inv_i[3], ixx, iyy, izz;
    /* per channel: w_o, 3 w_o, 3 w_o^2, w_o^3, beta, k1, k2, 1/(beta gamma) */
    double G[3][8];
} loop_t;

#define REF(L, k, pt, c, j) ((L)->ref[(((long)(k) * 3 + (pt)) * 3 + (c)) * 3 + (j)])
#define GUST(L, k, pt, c) ((L)->gust[((long)(k) * 3 + (pt)) * 3 + (c)])

#ifdef QUAD_OWN_TANH
/* kernel._tanh: tanh(x) = (e^y - 1) / (e^y + 1), y = 2|x|, e^y = 2^k e^r, e^r from fdlibm's
 * rational form; the constants and the order of operations are the kernel's. */
static inline double own_tanh(double x)
{
    double y = 2.0 * fabs(x);
    y = y > 40.0 ? 40.0 : y;
    double sh = y * 1.44269504088896338700e+00 + 6755399441055744.0;
    double kf = sh - 6755399441055744.0;
    double r = (y - kf * 6.93147180369123816490e-01) - kf * 1.90821492927058770002e-10;
    double t = r * r;
    double t2 = t * t;
    double rr = t * ((1.66666666666666019037e-01 + t * -2.77777777770155933842e-03)
                     + t2 * ((6.61375632143793436117e-05 + t * -1.65339022054652515390e-06)
                             + t2 * 4.13813679705723846039e-08));
    uint64_t bits;
    memcpy(&bits, &sh, sizeof bits);
    bits = (bits + 1023) << 52;
    double s;
    memcpy(&s, &bits, sizeof s);
    double sm = s - 1.0;
    double sp = s + 1.0;
    double num = 2.0 * sm + (r * sp + rr * sm);
    double den = 2.0 * sp + (r * sm + rr * sp);
    return copysign(num / den, x);
}
#define TANH own_tanh
#else
#define TANH tanh
#endif

/* _law, NFTSMC branch, fast sqrt path, tanh */
static inline double law(const loop_t *L, int c, double z1, double z2, double z3,
                         double r, double rd, double rdd)
{
    const double *G = L->G[c];
    double beta = G[4];
    double e = r - z1;
    double ed = rd - z2;
    double aed = fabs(ed);
    double sq = sqrt(aed);
    double th = TANH(ed);
    double sig_g = aed * sq * th;
    double sig_2g = sq * th;
    double s = e + beta * sig_g;
    double sig_p = sqrt(fabs(s)) * TANH(s);
    double u_e = sig_2g * G[7] + rdd - z3;
    double u_r = G[5] * s + G[6] * sig_p;
    return (u_e + u_r) * L->inv_b[c];
}

/* _deriv, continuous mode, LESO, no limit */
static inline void deriv(const loop_t *L, const double *x, double t, long kk, int pt,
                         double *dx, double *q, double *uo)
{
    for (int c = 0; c < 3; c++)
        uo[c] = law(L, c, x[6 + 3 * c], x[7 + 3 * c], x[8 + 3 * c], REF(L, kk, pt, c, 0),
                    REF(L, kk, pt, c, 1), REF(L, kk, pt, c, 2));
    double ixx = L->ixx, iyy = L->iyy, izz = L->izz;
    double a[3];
    a[0] = (uo[0] + x[4] * x[5] * (iyy - izz) + GUST(L, kk, pt, 0)) * L->inv_i[0];
    a[1] = (uo[1] + x[3] * x[5] * (izz - ixx) + GUST(L, kk, pt, 1)) * L->inv_i[1];
    a[2] = (uo[2] + x[3] * x[4] * (ixx - iyy) + GUST(L, kk, pt, 2)) * L->inv_i[2];
    for (int c = 0; c < 3; c++) {
        double acc = a[c];
        dx[c] = x[3 + c];
        dx[3 + c] = acc;
        double b = L->b[c];
        double f = acc - b * uo[c];
        double z1 = x[6 + 3 * c], z2 = x[7 + 3 * c], z3 = x[8 + 3 * c];
        const double *G = L->G[c];
        double ey = x[c] - z1;
        dx[6 + 3 * c] = z2 + G[1] * ey;
        dx[7 + 3 * c] = z3 + b * uo[c] + G[2] * ey;
        dx[8 + 3 * c] = G[3] * ey;
        double e = REF(L, kk, pt, c, 0) - x[c];
        double fh = z3;
        double *qq = q + NQ * c;
        qq[0] = t * e * e;
        qq[1] = e * e;
        qq[2] = e;
        qq[3] = fabs(e);
        qq[4] = f;
        qq[5] = fh;
        qq[6] = f * f;
        qq[7] = fh * fh;
        qq[8] = f * fh;
    }
}

static inline void sample(double *acc, long k, const double *uo, const double *e)
{
    for (int c = 0; c < 3; c++) {
        int o = NA * c;
        if (fabs(e[c]) > acc[o + A_ME]) acc[o + A_ME] = fabs(e[c]);
        if (fabs(uo[c]) > acc[o + A_MAXU]) acc[o + A_MAXU] = fabs(uo[c]);
        if (k > 0) acc[o + A_TVU] += fabs(uo[c] - acc[A_UPREV + c]);
        acc[A_UPREV + c] = uo[c];
    }
}

long quad_loop(long n, long kst, long nsteps, double dt, const double *ref, const double *gust,
               const double *gains, const double *b, const double *inertia, double gamma,
               double amax, double rmax, double *x, double *acc, long *kout)
{
    loop_t L;
    L.ref = ref;
    L.gust = gust;
    L.ixx = inertia[0];
    L.iyy = inertia[1];
    L.izz = inertia[2];
    for (int c = 0; c < 3; c++) {
        double wo = gains[4 * c], beta = gains[4 * c + 1];
        L.b[c] = b[c];
        L.inv_b[c] = 1.0 / b[c];
        L.inv_i[c] = 1.0 / inertia[c];
        L.G[c][0] = wo;
        L.G[c][1] = 3.0 * wo;              /* LESO gains L = (3 w_o, 3 w_o^2, w_o^3) */
        L.G[c][2] = 3.0 * (wo * wo);
        L.G[c][3] = wo * (wo * wo);
        L.G[c][4] = beta;
        L.G[c][5] = gains[4 * c + 2];
        L.G[c][6] = gains[4 * c + 3];
        L.G[c][7] = beta != 0.0 ? 1.0 / (beta * gamma) : 0.0;
    }
    double k1[NX], k2[NX], k3[NX], k4[NX], xs[NX];
    double q1[3 * NQ], q2[3 * NQ], q3[3 * NQ], q4[3 * NQ];
    double uo[3], ue[3];
    long k = kst;
    long kend = kst + nsteps < n ? kst + nsteps : n;
    while (k < kend) {
        double t = (double)k * dt;
        deriv(&L, x, t, k, 0, k1, q1, uo);
        for (int c = 0; c < 3; c++) ue[c] = REF(&L, k, 0, c, 0) - x[c];
        sample(acc, k, uo, ue);
        double h2 = 0.5 * dt;
        for (int i = 0; i < NX; i++) xs[i] = x[i] + h2 * k1[i];
        deriv(&L, xs, t + h2, k, 1, k2, q2, uo);
        for (int i = 0; i < NX; i++) xs[i] = x[i] + h2 * k2[i];
        deriv(&L, xs, t + h2, k, 1, k3, q3, uo);
        for (int i = 0; i < NX; i++) xs[i] = x[i] + dt * k3[i];
        deriv(&L, xs, t + dt, k, 2, k4, q4, uo);
        double w = dt / 6.0;
        for (int i = 0; i < NX; i++) x[i] += w * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        for (int c = 0; c < 3; c++)
            for (int j = 0; j < NQ; j++)
                acc[NA * c + j] += w * (q1[NQ * c + j] + 2.0 * q2[NQ * c + j]
                                        + 2.0 * q3[NQ * c + j] + q4[NQ * c + j]);
        k += 1;
        int ok = 1;
        for (int c = 0; c < 3; c++)
            if (!(fabs(x[c]) <= amax && fabs(x[3 + c]) <= rmax)) ok = 0;
        for (int i = 6; i < NX; i++)
            if (!(fabs(x[i]) < 1e200)) ok = 0;
        if (!ok) {
            acc[A_TDIV] = (double)k * dt;
            *kout = k;
            return 2;
        }
    }
    *kout = k;
    if (k >= n) {
        deriv(&L, x, (double)n * dt, n - 1, 2, k1, q1, uo);
        for (int c = 0; c < 3; c++) ue[c] = REF(&L, n - 1, 2, c, 0) - x[c];
        sample(acc, n, uo, ue);
        acc[A_TDIV] = (double)n * dt;
        return 1;
    }
    return 0;
}
