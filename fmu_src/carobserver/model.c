/* FullVehicleObserver: the discrete a posteriori observer of the four damper forces on the
 * coupled 7-DOF car (cosim.fullcar.observer_model builds the same matrices; the tests check
 * the two against each other).
 * x = [z_def_c (4), dz_b, dtheta, dphi, t_def_c (4), dz_us_c (4), F_ER_c (4)], then per fitted
 * accelerometer its filter states (f, df) with sensor_filter 1 and its offset with
 * bias_states 1. Corners c: fl, fr, rl, rr; the body point above corner c is at (x_c, y_c)
 * from the centre of gravity and moves at dz_b - x_c dtheta + y_c dphi.
 * Each sample: M sub-steps x <- Ad x + Bd f(x) with f_c = f_c tanh(J_c x) u'_c, then
 * x += K (y - C x) (input_hold 1; 0: the correction first).
 * Work area: x^ [0..42], u' [43..46], h of the matrices [47] (0: none), their sub-steps [48],
 * time of the last sample [49], warned about the step [50], Ad [51..1899], Bd [1900..2071]. */
#include "model.h"
#include "numerics.h"

#define NCORNER 4
#define N0 19     /* the car's own states */
#define NACC 8    /* accelerometers: acc_s_fl ... acc_s_rr, acc_us_fl ... acc_us_rr */
#define NX 43     /* most states: 19 + 2 filter + 1 offset per accelerometer */
#define NM 15     /* measurement kinds: 8 accelerometers, 2 rates, 4 deflections, the warp */
#define NB (NX + NCORNER)
enum { IZ = 0, IB = 4, IT = 7, IU = 11, IE = 15 };
enum { M_RATE = 8, M_DEFL = 10, M_WARP = 14 };
#define W_X 0
#define W_UEFF 43
#define W_H 47
#define W_NSUB 48
#define W_TLAST 49
#define W_WARNED 50
#define W_AD 51
#define W_BD (W_AD + NX * NX)
/* Relative change of the step below which the matrices are reused. */
#define H_RTOL 1e-9
/* Most prediction sub-steps of one step (a bound on the work of one call). */
#define MAX_SUBSTEPS 10000
/* A sample is due at a step that ends within this fraction of design_step of its instant. */
#define SAMPLE_RTOL 1e-6
/* Closure tolerance of the corner positions, relative to the wheelbase and track. */
#define GEOMETRY_RTOL 1e-6
/* PBH test: relative singular value below which a mode is unobservable (cosim's
 * OBSERVABLE_RTOL), and the relative force component that makes it move a force. */
#define OBSERVABLE_RTOL 1e-8
#define FORCE_RTOL 1e-6

/* The gain parameter K_<state>_<measurement> of every state and measurement of the full
 * lists (the declaration's names), by X-macros. */
#define STATES(X) \
    X(z_def_fl) X(z_def_fr) X(z_def_rl) X(z_def_rr) X(dz_b) X(dtheta) X(dphi) \
    X(t_def_fl) X(t_def_fr) X(t_def_rl) X(t_def_rr) \
    X(dz_us_fl) X(dz_us_fr) X(dz_us_rl) X(dz_us_rr) \
    X(F_ER_fl) X(F_ER_fr) X(F_ER_rl) X(F_ER_rr) \
    X(f_acc_s_fl) X(df_acc_s_fl) X(f_acc_s_fr) X(df_acc_s_fr) \
    X(f_acc_s_rl) X(df_acc_s_rl) X(f_acc_s_rr) X(df_acc_s_rr) \
    X(f_acc_us_fl) X(df_acc_us_fl) X(f_acc_us_fr) X(df_acc_us_fr) \
    X(f_acc_us_rl) X(df_acc_us_rl) X(f_acc_us_rr) X(df_acc_us_rr) \
    X(b_acc_s_fl) X(b_acc_s_fr) X(b_acc_s_rl) X(b_acc_s_rr) \
    X(b_acc_us_fl) X(b_acc_us_fr) X(b_acc_us_rl) X(b_acc_us_rr)
#define MEASUREMENTS(X, s) \
    X(s, acc_s_fl) X(s, acc_s_fr) X(s, acc_s_rl) X(s, acc_s_rr) \
    X(s, acc_us_fl) X(s, acc_us_fr) X(s, acc_us_rl) X(s, acc_us_rr) \
    X(s, rate_pitch) X(s, rate_roll) \
    X(s, z_def_fl) X(s, z_def_fr) X(s, z_def_rl) X(s, z_def_rr) X(s, warp)
#define GAIN_CELL(s, m) R_K_##s##_##m,
#define GAIN_ROW(s) { MEASUREMENTS(GAIN_CELL, s) },
static const int K_INDEX[NX][NM] = { STATES(GAIN_ROW) };

static const char *const CORNER[NCORNER] = { "fl", "fr", "rl", "rr" };

/* The observer's model of the parameters: n states (full-list index state[]), m measurements
 * (kind meas[]), A, B (n x 4), C (m x n), cF and J (4 x n). */
typedef struct {
    int n, m, state[NX], meas[NM];
    double a[NX * NX], b[NX * NCORNER], c[NM * NX], cf[NCORNER * NX], j[NCORNER * NX];
    double tau_f;
} Car;

static int fitted(const ModelData *d, int k)
{
    return k < NCORNER ? d->i[I_acc_s_fitted_fl + k] == 1
                       : d->i[I_acc_us_fitted_fl + k - NCORNER] == 1;
}

/* The lists of states and measurements of the structure and sensors; `plain` leaves out the
 * filters and offsets (the observability test's model). */
static void lists(const ModelData *d, Car *m, int plain)
{
    int k, n = N0, nm = 0;
    for (k = 0; k < N0; k++) m->state[k] = k;
    for (k = 0; k < NACC; k++)
        if (!plain && d->i[I_sensor_filter] == 1 && fitted(d, k)) {
            m->state[n++] = N0 + 2 * k;
            m->state[n++] = N0 + 2 * k + 1;
        }
    for (k = 0; k < NACC; k++)
        if (!plain && d->i[I_bias_states] == 1 && fitted(d, k)) m->state[n++] = N0 + 2 * NACC + k;
    for (k = 0; k < NACC; k++)
        if (fitted(d, k)) m->meas[nm++] = k;
    if (d->i[I_imu] == 1) {
        m->meas[nm++] = M_RATE;
        m->meas[nm++] = M_RATE + 1;
    }
    if (d->i[I_deflection] == 1)
        for (k = 0; k < NCORNER; k++) m->meas[nm++] = M_DEFL + k;
    else if (d->i[I_warp_prior] == 1)
        m->meas[nm++] = M_WARP;
    m->n = n;
    m->m = nm;
}

/* Position (in the model's list) of the full-list state s, -1 if absent. */
static int position(const Car *m, int s)
{
    int k;
    for (k = 0; k < m->n; k++)
        if (m->state[k] == s) return k;
    return -1;
}

static void build(const ModelData *d, Car *m, int plain)
{
    const double *r = d->r;
    double ks0 = r[R_k_s] + r[R_k_0], mass = 0.0, dzs[NCORNER][N0], strut[NCORNER][N0];
    double rows[NM][N0], w = 2.0 * COSIM_PI * r[R_filter_cutoff], z = r[R_filter_damping];
    int n, c, k, q;
    lists(d, m, plain);
    n = m->n;
    m->tau_f = d->i[I_damper_lag] == 1 ? r[R_force_lag] : r[R_tau];
    memset(m->a, 0, sizeof(m->a));
    memset(m->b, 0, sizeof(m->b));
    memset(m->c, 0, sizeof(m->c));
    memset(m->cf, 0, sizeof(m->cf));
    memset(m->j, 0, sizeof(m->j));
    memset(dzs, 0, sizeof(dzs));
    memset(strut, 0, sizeof(strut));
    memset(rows, 0, sizeof(rows));
    for (c = 0; c < NCORNER; c++) mass += r[R_m_s_fl + c];
    for (c = 0; c < NCORNER; c++) {
        double x = r[R_x_fl + c], y = r[R_y_fl + c];
        /* dz_def_c = dz_b - x dtheta + y dphi - dz_us_c; the strut's force on the wheel */
        dzs[c][IB] = 1.0; dzs[c][IB + 1] = -x; dzs[c][IB + 2] = y; dzs[c][IU + c] = -1.0;
        for (k = 0; k < N0; k++) strut[c][k] = r[R_c_0] * dzs[c][k];
        strut[c][IZ + c] += ks0;
        strut[c][IE + c] += 1.0;
    }
    for (k = 0; k < N0; k++) {
        double fz = 0.0, my = 0.0, mx = 0.0;
        for (c = 0; c < NCORNER; c++) {
            fz -= strut[c][k];
            my += r[R_x_fl + c] * strut[c][k];
            mx -= r[R_y_fl + c] * strut[c][k];
        }
        m->a[IB * n + k] = fz / mass;
        m->a[(IB + 1) * n + k] = my / r[R_I_yy];
        m->a[(IB + 2) * n + k] = mx / r[R_I_xx];
    }
    for (c = 0; c < NCORNER; c++) {
        for (k = 0; k < N0; k++) {
            m->a[(IZ + c) * n + k] = dzs[c][k];
            m->a[(IU + c) * n + k] = strut[c][k] / r[R_m_us_fl + c];
        }
        m->a[(IU + c) * n + IT + c] -= r[R_k_t] / r[R_m_us_fl + c];
        m->a[(IT + c) * n + IU + c] = 1.0;
        m->a[(IE + c) * n + IE + c] = -1.0 / m->tau_f;
        m->b[(IE + c) * NCORNER + c] = 1.0 / m->tau_f;
        for (k = 0; k < N0; k++) {
            m->cf[c * n + k] = r[R_c_0] * dzs[c][k];
            m->j[c * n + k] = r[R_a_vel] * dzs[c][k];
        }
        m->cf[c * n + IZ + c] += r[R_k_0];
        m->cf[c * n + IE + c] += 1.0;
        m->j[c * n + IZ + c] += r[R_a_disp];
    }
    for (c = 0; c < NCORNER; c++)
        for (k = 0; k < N0; k++) {
            rows[c][k] = m->a[IB * n + k] - r[R_x_fl + c] * m->a[(IB + 1) * n + k]
                         + r[R_y_fl + c] * m->a[(IB + 2) * n + k];
            rows[NCORNER + c][k] = m->a[(IU + c) * n + k];
        }
    rows[M_RATE][IB + 1] = 1.0;
    rows[M_RATE + 1][IB + 2] = 1.0;
    for (c = 0; c < NCORNER; c++) rows[M_DEFL + c][IZ + c] = 1.0;
    rows[M_WARP][IZ] = rows[M_WARP][IZ + 3] = 0.25;
    rows[M_WARP][IZ + 1] = rows[M_WARP][IZ + 2] = -0.25;
    for (q = 0; q < m->m; q++) {
        int kind = m->meas[q], f = position(m, N0 + 2 * kind), b = position(m, N0 + 2 * NACC + kind);
        if (kind < NACC && f >= 0) {
            m->a[f * n + f + 1] = 1.0;
            for (k = 0; k < N0; k++) m->a[(f + 1) * n + k] = w * w * rows[kind][k];
            m->a[(f + 1) * n + f] = -w * w;
            m->a[(f + 1) * n + f + 1] = -2.0 * z * w;
            m->c[q * n + f] = 1.0;
        } else {
            for (k = 0; k < N0; k++) m->c[q * n + k] = rows[kind][k];
        }
        if (kind < NACC && b >= 0) m->c[q * n + b] = 1.0;
    }
}

/* The gain of the model's states and measurements (n x m, row-major). */
static void gain(const ModelData *d, const Car *m, double *k)
{
    int i, q;
    for (i = 0; i < m->n; i++)
        for (q = 0; q < m->m; q++) k[i * m->m + q] = d->r[K_INDEX[m->state[i]][m->meas[q]]];
}

/* The measurement q of the inputs (the warp prior's is 0). */
static double measured(const ModelData *d, int kind)
{
    const double *r = d->r;
    if (kind < NCORNER) return r[R_acc_s_fl + kind];
    if (kind < NACC) return r[R_acc_us_fl + kind - NCORNER];
    if (kind == M_RATE) return r[R_rate_pitch];
    if (kind == M_RATE + 1) return r[R_rate_roll];
    if (kind < M_WARP) return r[R_z_def_fl + kind - M_DEFL];
    return 0.0;
}

static int substeps(const ModelData *d, double h)
{
    double sub = d->r[R_predict_substep], need;
    if (!(sub > 0.0)) return 1;
    need = h / sub;
    if (!(need < (double)MAX_SUBSTEPS + 0.5)) return MAX_SUBSTEPS;
    return need > 1.0 ? (int)ceil(need - 1e-9) : 1;
}

/* Ad = e^(A d), Bd = int_0^d e^(A s) ds B over d = h / M into ad (n x n), bd (n x 4). */
static int discretise(const Car *m, double h, int ns, double *ad, double *bd)
{
    static const int nc = NCORNER;
    double big[NB * NB], e[NB * NB], hs = h / ns;
    int n = m->n, n1 = m->n + nc, i, j;
    for (i = 0; i < n1 * n1; i++) big[i] = 0.0;
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) big[i * n1 + j] = m->a[i * n + j] * hs;
        for (j = 0; j < nc; j++) big[i * n1 + n + j] = m->b[i * nc + j] * hs;
    }
    if (cosim_expm_balanced(n1, big, e) != 0) return -1;
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) ad[i * n + j] = e[i * n1 + j];
        for (j = 0; j < nc; j++) bd[i * nc + j] = e[i * n1 + n + j];
    }
    return 0;
}

/* 1 if M^k -> 0 for the n x n matrix M. */
static int decays(int n, const double *mat)
{
    double e[NX * NX], tmp[NX * NX];
    memcpy(e, mat, sizeof(double) * (size_t)(n * n));
    return cosim_decays(n, e, tmp);
}

/* The geometry closes: the corners on a rectangle of the wheelbase and track, the centre of
 * gravity (the corner loads' centre) at the origin. */
static void validate_geometry(const ModelData *d, void *ctx, ModelStatus *st)
{
    const double *r = d->r;
    double lw = r[R_wheelbase], tw = r[R_track], sx = 0.0, sy = 0.0, mass = 0.0;
    double tx = GEOMETRY_RTOL * lw, ty = GEOMETRY_RTOL * tw;
    int c;
    struct { const char *name; double value, want, tol; const char *rule; } checks[] = {
        { "x_fr", r[R_x_fr], r[R_x_fl], tx, "x_fl (both front corners on the front axle)" },
        { "x_rl", r[R_x_rl], r[R_x_fl] - lw, tx, "x_fl - wheelbase" },
        { "x_rr", r[R_x_rr], r[R_x_rl], tx, "x_rl (both rear corners on the rear axle)" },
        { "y_fr", r[R_y_fr], r[R_y_fl] - tw, ty, "y_fl - track" },
        { "y_rl", r[R_y_rl], r[R_y_fl], ty, "y_fl (both left corners on one side)" },
        { "y_rr", r[R_y_rr], r[R_y_fr], ty, "y_fr (both right corners on one side)" },
    };
    for (c = 0; c < (int)(sizeof(checks) / sizeof(checks[0])); c++) {
        if (fabs(checks[c].value - checks[c].want) <= checks[c].tol) continue;
        model_log(ctx, MODEL_ERROR, "invalid parameter %s = %g: the corner positions do not "
                  "close against the wheelbase %g m and track %g m: must equal %s = %g",
                  checks[c].name, checks[c].value, lw, tw, checks[c].rule, checks[c].want);
        *st = MODEL_ERROR;
        return;
    }
    for (c = 0; c < NCORNER; c++) {
        mass += r[R_m_s_fl + c];
        sx += r[R_m_s_fl + c] * r[R_x_fl + c];
        sy += r[R_m_s_fl + c] * r[R_y_fl + c];
    }
    if (fabs(sx / mass) > tx || fabs(sy / mass) > ty) {
        model_log(ctx, MODEL_ERROR, "invalid parameter x_fl = %g, y_fl = %g: the corner loads "
                  "m_s_* put the centre of gravity at (%g, %g) m from the origin of the corner "
                  "positions: it must be at the origin", r[R_x_fl], r[R_y_fl], sx / mass,
                  sy / mass);
        *st = MODEL_ERROR;
    }
}

/* Rotations of the one-sided Jacobi SVD (Hestenes): orthogonalise the columns of a (rows x
 * n), accumulating v (n x n); the singular values are the columns' norms. */
static void jacobi_svd(int rows, int n, double *a, double *v, double *sv)
{
    int i, j, k, sweep;
    for (i = 0; i < n * n; i++) v[i] = 0.0;
    for (i = 0; i < n; i++) v[i * n + i] = 1.0;
    for (sweep = 0; sweep < 60; sweep++) {
        int rotated = 0;
        for (i = 0; i < n - 1; i++)
            for (j = i + 1; j < n; j++) {
                double al = 0.0, be = 0.0, ga = 0.0, ze, t, cs, sn;
                for (k = 0; k < rows; k++) {
                    al += a[k * n + i] * a[k * n + i];
                    be += a[k * n + j] * a[k * n + j];
                    ga += a[k * n + i] * a[k * n + j];
                }
                if (fabs(ga) <= 1e-15 * sqrt(al * be) || ga == 0.0) continue;
                rotated = 1;
                ze = (be - al) / (2.0 * ga);
                t = (ze >= 0.0 ? 1.0 : -1.0) / (fabs(ze) + sqrt(1.0 + ze * ze));
                cs = 1.0 / sqrt(1.0 + t * t);
                sn = cs * t;
                for (k = 0; k < rows; k++) {
                    double x = a[k * n + i], y = a[k * n + j];
                    a[k * n + i] = cs * x - sn * y;
                    a[k * n + j] = sn * x + cs * y;
                }
                for (k = 0; k < n; k++) {
                    double x = v[k * n + i], y = v[k * n + j];
                    v[k * n + i] = cs * x - sn * y;
                    v[k * n + j] = sn * x + cs * y;
                }
            }
        if (!rotated) break;
    }
    for (j = 0; j < n; j++) {
        double s = 0.0;
        for (k = 0; k < rows; k++) s += a[k * n + j] * a[k * n + j];
        sv[j] = sqrt(s);
    }
}

/* Bit c of the result: an unobservable mode at the eigenvalue lam of the model without
 * filters and offsets moves the force of corner c (the PBH test on scaled states). */
static int unobservable(const ModelData *d, double lam)
{
    static const double size[N0] = { 1e-3, 1e-3, 1e-3, 1e-3, 1e-2, 1e-2, 1e-2, 1e-3, 1e-3,
                                      1e-3, 1e-3, 1e-2, 1e-2, 1e-2, 1e-2, 1.0, 1.0, 1.0, 1.0 };
    Car m;
    double a[(N0 + NM) * N0], v[N0 * N0], sv[N0], top = 0.0, fnorm[NCORNER];
    int rows, i, k, c, hit = 0;
    build(d, &m, 1);
    rows = N0 + m.m;
    for (i = 0; i < N0; i++)
        for (k = 0; k < N0; k++)
            a[i * N0 + k] = (m.a[i * N0 + k] - (i == k ? lam : 0.0)) * size[k] / size[i];
    for (i = 0; i < m.m; i++) {
        double s = 0.0;
        for (k = 0; k < N0; k++) s += m.c[i * N0 + k] * size[k] * m.c[i * N0 + k] * size[k];
        s = s > 0.0 ? 1.0 / sqrt(s) : 0.0;
        for (k = 0; k < N0; k++) a[(N0 + i) * N0 + k] = m.c[i * N0 + k] * size[k] * s;
    }
    jacobi_svd(rows, N0, a, v, sv);
    for (k = 0; k < N0; k++) top = sv[k] > top ? sv[k] : top;
    for (c = 0; c < NCORNER; c++) {
        double s = 0.0;
        for (k = 0; k < N0; k++) s += m.cf[c * N0 + k] * size[k] * m.cf[c * N0 + k] * size[k];
        fnorm[c] = sqrt(s);
    }
    for (k = 0; k < N0; k++) {
        if (!(sv[k] < OBSERVABLE_RTOL * top)) continue;
        for (c = 0; c < NCORNER; c++) {
            double s = 0.0;
            for (i = 0; i < N0; i++) s += m.cf[c * N0 + i] * size[i] * v[i * N0 + k];
            if (fabs(s) > FORCE_RTOL * fnorm[c]) hit |= 1 << c;
        }
    }
    return hit;
}

static void validate_observable(const ModelData *d, void *ctx, ModelStatus *st)
{
    double tau_f = d->i[I_damper_lag] == 1 ? d->r[R_force_lag] : d->r[R_tau];
    int hit = unobservable(d, 0.0) | unobservable(d, -1.0 / tau_f), c, k, nfit = 0;
    char forces[64] = "";
    if (!hit) return;
    for (c = 0; c < NCORNER; c++)
        if (hit & (1 << c)) {
            strcat(forces, forces[0] ? ", F_D_" : "F_D_");
            strcat(forces, CORNER[c]);
        }
    for (k = 0; k < NACC; k++) nfit += fitted(d, k);
    if (d->i[I_deflection] != 1 && d->i[I_warp_prior] != 1)
        model_log(ctx, MODEL_ERROR, "invalid parameter warp_prior = 0 with deflection = 0: the "
                  "sensor set leaves %s unobservable (the road's warp at rest moves no "
                  "accelerometer or rate sensor: set warp_prior = 1 or fit deflection sensors)",
                  forces);
    else
        model_log(ctx, MODEL_ERROR, "invalid parameters acc_s_fitted_*, acc_us_fitted_* (%d of "
                  "8 accelerometers fitted): the sensor set leaves %s unobservable (fit more "
                  "accelerometers)", nfit, forces);
    *st = MODEL_ERROR;
}

/* The gain makes the error decay at the nominal model: (I - K C) e^(A Ts). */
static void validate_gain(const ModelData *d, void *ctx, ModelStatus *st)
{
    Car m;
    double k[NX * NM], ad[NX * NX], bd[NX * NCORNER], err[NX * NX], kc[NX * NX];
    double ts = d->r[R_design_step];
    int n, i, j, q;
    build(d, &m, 0);
    n = m.n;
    gain(d, &m, k);
    for (i = 0; i < n * m.m; i++)
        if (!isfinite(k[i])) {
            model_log(ctx, MODEL_ERROR, "invalid gain K: entry %d of the %dx%d gain is not "
                      "finite", i, n, m.m);
            *st = MODEL_ERROR;
            return;
        }
    if (discretise(&m, ts, 1, ad, bd) != 0) {
        model_log(ctx, MODEL_ERROR, "invalid parameter design_step = %g: cannot discretise the "
                  "observer's model over it", ts);
        *st = MODEL_ERROR;
        return;
    }
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) {
            double s = 0.0;
            for (q = 0; q < m.m; q++) s += k[i * m.m + q] * m.c[q * n + j];
            kc[i * n + j] = (i == j ? 1.0 : 0.0) - s;
        }
    cosim_matmul(n, kc, ad, err);
    if (!decays(n, err)) {
        model_log(ctx, MODEL_ERROR, "invalid gain K_*: (I - K C) e^(A design_step) has an "
                  "eigenvalue outside the unit circle at the nominal model (design_step = %g "
                  "s, %d states, %d measurements): the gain is not this model's (a design "
                  "for other parameters, structure, sensors or sample time?)", ts, n, m.m);
        *st = MODEL_ERROR;
    }
}

ModelStatus model_validate(const ModelData *d, void *ctx)
{
    const double *r = d->r;
    ModelStatus st = MODEL_OK;
    int c;
#define POS(name) MODEL_POS(ctx, st, r, name)
#define NONNEG(name) MODEL_NONNEG(ctx, st, r, name)
    POS(k_s); POS(k_t); POS(tau); POS(force_lag); POS(filter_cutoff); POS(filter_damping);
    POS(wheelbase); POS(track); POS(I_xx); POS(I_yy); POS(design_step);
    NONNEG(k_0); NONNEG(c_0); NONNEG(f_c); NONNEG(a_vel); NONNEG(a_disp);
    NONNEG(predict_substep);
#undef POS
#undef NONNEG
    for (c = 0; c < NCORNER; c++) {
        if (!(r[R_m_s_fl + c] > 0.0)) {
            model_log(ctx, MODEL_ERROR, "invalid parameter m_s_%s = %g: must be > 0 (the "
                      "sprung mass the %s corner carries)", CORNER[c], r[R_m_s_fl + c],
                      CORNER[c]);
            st = MODEL_ERROR;
        }
        if (!(r[R_m_us_fl + c] > 0.0)) {
            model_log(ctx, MODEL_ERROR, "invalid parameter m_us_%s = %g: must be > 0",
                      CORNER[c], r[R_m_us_fl + c]);
            st = MODEL_ERROR;
        }
    }
    if (st == MODEL_OK && r[R_predict_substep] > 0.0
        && r[R_design_step] / r[R_predict_substep] > MAX_SUBSTEPS) {
        model_log(ctx, MODEL_ERROR, "invalid parameter predict_substep = %g: must be >= "
                  "design_step / %d", r[R_predict_substep], MAX_SUBSTEPS);
        st = MODEL_ERROR;
    }
    /* a restored state's matrices: their sub-steps bound the work of a step */
    if (!(d->w[W_NSUB] >= 0.0 && d->w[W_NSUB] <= MAX_SUBSTEPS) || !(d->w[W_H] >= 0.0)) {
        model_log(ctx, MODEL_ERROR, "invalid FMU state: prediction sub-steps %g, step %g",
                  d->w[W_NSUB], d->w[W_H]);
        st = MODEL_ERROR;
    }
    if (st == MODEL_OK) validate_geometry(d, ctx, &st);
    if (st == MODEL_OK) validate_observable(d, ctx, &st);
    if (st == MODEL_OK) validate_gain(d, ctx, &st);
    return st;
}

ModelStatus model_initialize(ModelData *d, void *ctx)
{
    double *w = d->w;
    int k, c;
    (void)ctx;
    for (k = 0; k < N_WORK_REAL; k++) w[k] = 0.0;
    for (c = 0; c < NCORNER; c++) {
        w[W_X + IZ + c] = d->r[R_xhat0_z_def];
        w[W_X + IE + c] = d->r[R_xhat0_F_ER];
        w[W_UEFF + c] = d->r[R_u_fl + c];
    }
    w[W_X + IB] = d->r[R_xhat0_dz_b];
    w[W_TLAST] = d->time;
    return MODEL_OK;
}

/* x += K (y - C x). */
static void correct(const ModelData *d, const Car *m, const double *k, double *x)
{
    double inn[NM];
    int n = m->n, i, j, q;
    for (q = 0; q < m->m; q++) {
        double s = measured(d, m->meas[q]);
        for (j = 0; j < n; j++) s -= m->c[q * n + j] * x[j];
        inn[q] = s;
    }
    for (i = 0; i < n; i++)
        for (q = 0; q < m->m; q++) x[i] += k[i * m->m + q] * inn[q];
}

/* One sample: the prediction from the last sample's time over h, the correction. */
static ModelStatus take_sample(ModelData *d, double t, double h, void *ctx)
{
    const double *r = d->r;
    double *x = d->w + W_X, *ad = d->w + W_AD, *bd = d->w + W_BD, k[NX * NM], xn[NX];
    double f[NCORNER], ts = r[R_design_step];
    int n, i, j, s, c, ns;
    Car m;
    build(d, &m, 0);
    n = m.n;
    gain(d, &m, k);
    if (fabs(d->w[W_H] - h) > H_RTOL * h) {
        ns = substeps(d, h);
        d->w[W_H] = 0.0;
        if (discretise(&m, h, ns, ad, bd) != 0) {
            model_log(ctx, MODEL_ERROR, "cannot discretise the observer for step %g at t=%.17g",
                      h, t);
            return MODEL_ERROR;
        }
        d->w[W_NSUB] = ns;
        d->w[W_H] = h;
        if (d->w[W_WARNED] == 0.0 && fabs(h - ts) > 1e-3 * ts) {
            d->w[W_WARNED] = 1.0;
            model_log(ctx, MODEL_WARNING, "step %g s at t=%.17g differs from the design step %g "
                      "s of the gain: the gain is optimal at the design step only (reported "
                      "once)", h, t, ts);
        }
    }
    ns = (int)d->w[W_NSUB];
    if (d->i[I_input_hold] == 0) correct(d, &m, k, x);
    for (s = 0; s < ns; s++) {
        for (c = 0; c < NCORNER; c++) {
            double arg = 0.0, u = d->i[I_damper_lag] == 1 ? d->w[W_UEFF + c] : r[R_u_fl + c];
            for (j = 0; j < N0; j++) arg += m.j[c * n + j] * x[j];
            f[c] = r[R_f_c] * cosim_tanh(arg) * u;
        }
        for (i = 0; i < n; i++) {
            double sm = 0.0;
            for (j = 0; j < n; j++) sm += ad[i * n + j] * x[j];
            for (c = 0; c < NCORNER; c++) sm += bd[i * NCORNER + c] * f[c];
            xn[i] = sm;
        }
        memcpy(x, xn, sizeof(double) * (size_t)n);
    }
    if (d->i[I_input_hold] == 1) correct(d, &m, k, x);
    if (d->i[I_damper_lag] == 1) /* exact for u held over the step */
        for (c = 0; c < NCORNER; c++)
            d->w[W_UEFF + c] += (r[R_u_fl + c] - d->w[W_UEFF + c]) * -expm1(-h / r[R_tau]);
    return MODEL_OK;
}

ModelStatus model_step(ModelData *d, double t, double h, void *ctx)
{
    double ts = d->r[R_design_step], t1 = t + h;
    ModelStatus st;
    if (d->i[I_sampling] != 1) {
        /* A sliver (a master's accumulated time just short of the stop time, SAMPLE_RTOL of
         * the design step) is no sample: the estimate holds, as on the own clock. */
        if (h < SAMPLE_RTOL * ts) return MODEL_OK;
        return take_sample(d, t, h, ctx);
    }
    if (t1 < d->w[W_TLAST] + ts * (1.0 - SAMPLE_RTOL)) return MODEL_OK;
    st = take_sample(d, d->w[W_TLAST], t1 - d->w[W_TLAST], ctx);
    if (st == MODEL_OK) d->w[W_TLAST] = t1;
    return st;
}

ModelStatus model_outputs(ModelData *d, void *ctx)
{
    double *r = d->r;
    const double *x = d->w + W_X;
    int c;
    (void)ctx;
    for (c = 0; c < NCORNER; c++) {
        double dzs = x[IB] - r[R_x_fl + c] * x[IB + 1] + r[R_y_fl + c] * x[IB + 2];
        double dzdef = dzs - x[IU + c];
        r[R_F_D_hat_fl + c] = r[R_k_0] * x[IZ + c] + r[R_c_0] * dzdef + x[IE + c];
        r[R_F_ER_hat_fl + c] = x[IE + c];
        r[R_z_def_hat_fl + c] = x[IZ + c];
        r[R_dz_def_hat_fl + c] = dzdef;
        r[R_dz_s_hat_fl + c] = dzs;
        r[R_dz_us_hat_fl + c] = x[IU + c];
        r[R_t_def_hat_fl + c] = x[IT + c];
    }
    r[R_dz_b_hat] = x[IB];
    r[R_dtheta_hat] = x[IB + 1];
    r[R_dphi_hat] = x[IB + 2];
    return MODEL_OK;
}
