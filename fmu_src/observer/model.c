/* HinfObserver: the observer of eq (8) without the unknown road term, on the model of eq (7)
 * optionally extended for a rig (the structure is set by parameters, the gain by the design):
 *   - damper_lag 1: the time constant tau lags the field (the duty: u_eff' = (u - u_eff)/tau)
 *     and the ER force follows with the short lag force_lag (0: the paper's eq 4);
 *   - sensor_filter 1: each accelerometer is seen through the 2nd-order anti-alias filter
 *     f'' = w^2 (C_i x - f) - 2 zeta w f' (two states per channel);
 *   - bias_states 1: a constant offset per accelerometer (one state per channel).
 * x = [z_def, dz_s, t_def, dz_us, F_ER, (f_s, df_s, f_us, df_us), (b_s, b_us)], y = C x + dC w2.
 *
 * design_step 0: continuous-time gain L, dx^ = A x^ + L (y - C x^) + B F_NL(x^) U', discretised
 * exactly over each step with N = A - L C:
 *   x^(t+h) = Phi x^ + Gam (L y0 + B F_NL U') + Gam2 L (y - y0),
 * y held (input_hold 0: y0 = y) or linear from the previous sample y0 (input_hold 1).
 * design_step Ts > 0: discrete a posteriori gain K designed at Ts. The prediction takes M
 * sub-steps of d = h / M (M = ceil(h / predict_substep), 1 when predict_substep is 0), each
 * x^ <- Ad x^ + Bd F_NL(x^) U' with Ad = e^(A d), Bd = int_0^d e^(A s) ds B, so the damper's
 * nonlinear force is evaluated anew every sub-step; then x^ = x^- + Ts L(U') (y - C x^-)
 * (input_hold 1: y is the sample at t+h; 0: y is the sample at t and corrects x^(t) before
 * the prediction). L(U') is the gain of the duty schedule at the duty U' (the lagged duty with
 * damper_lag 1, else U), interpolated linearly between its points; with one point, L.
 * sampling 1: the FMU samples on its own clock every design_step; the steps between samples
 * hold the estimate.
 * bank_size N >= 2: designs 2 ... N (prefix b<b>_) for other sample times; every step takes
 * the design whose sample time is its step (within 0.1 %), else the nearest, warned once.
 * Work area: x^ [0..10], y0 [11..12], u_eff [13], h of the matrices [14] (0: none), Phi (Ad)
 * [15..135], Gam (Bd in its first column) [136..256], Gam2 [257..377], warned [378], time of
 * the last sample [379], sub-steps of the matrices [380], the bank's design of the matrices
 * [381] (1-based; 0: none), warned about the bank [382]. */
#include "model.h"
#include "numerics.h"

#define NX 11
#define W_X 0
#define W_Y0 11
#define W_UEFF 13
#define W_H 14
#define W_PHI 15
#define W_GAM (15 + NX * NX)
#define W_GAM2 (15 + 2 * NX * NX)
#define W_WARNED (15 + 3 * NX * NX)
#define W_TLAST (W_WARNED + 1)
#define W_NSUB (W_WARNED + 2)
#define W_ENTRY (W_WARNED + 3)
#define W_BANKWARN (W_WARNED + 4)
/* Relative change of the step below which the matrices are reused. */
#define H_RTOL 1e-9
/* Most prediction sub-steps of one step (a bound on the work of one call). */
#define MAX_SUBSTEPS 10000
/* Most points of the duty schedule (the declaration's schedule_u1 ... schedule_u9). */
#define MAX_POINTS 9
/* A sample is due at a step that ends within this fraction of design_step of its instant. */
#define SAMPLE_RTOL 1e-6
/* Most designs of the bank (the declaration's b2 ... b4). */
#define MAX_BANK 4
/* A step takes the bank's design of a sample time within this fraction of it. */
#define BANK_RTOL 1e-3

/* The observer's linear model: dx = A x + b F_NL(x) U', y = C x; n states. */
typedef struct {
    int n, filter, bias;
    double a[NX * NX], b[NX], c[2 * NX], tau_f;
} Lin;

/* Rows 2 and 4 of the physical A of eq (7) (the accelerations), 5 entries each. */
static void accel_rows(const double *r, double *rs, double *rus)
{
    double ks0 = r[R_k_s] + r[R_k_0];
    rs[0] = -ks0 / r[R_m_s]; rs[1] = -r[R_c_0] / r[R_m_s]; rs[2] = 0.0;
    rs[3] = r[R_c_0] / r[R_m_s]; rs[4] = -1.0 / r[R_m_s];
    rus[0] = ks0 / r[R_m_us]; rus[1] = r[R_c_0] / r[R_m_us]; rus[2] = -r[R_k_t] / r[R_m_us];
    rus[3] = -r[R_c_0] / r[R_m_us]; rus[4] = 1.0 / r[R_m_us];
}

static void build_lin(const ModelData *d, Lin *m)
{
    const double *r = d->r;
    double rs[5], rus[5], w = 2.0 * COSIM_PI * r[R_filter_cutoff], z = r[R_filter_damping];
    int n, j, ch;
    m->filter = d->i[I_sensor_filter] == 1;
    m->bias = d->i[I_bias_states] == 1;
    m->n = n = 5 + 4 * m->filter + 2 * m->bias;
    m->tau_f = d->i[I_damper_lag] == 1 ? r[R_force_lag] : r[R_tau];
    memset(m->a, 0, sizeof(m->a));
    memset(m->b, 0, sizeof(m->b));
    memset(m->c, 0, sizeof(m->c));
    accel_rows(r, rs, rus);
    m->a[0 * n + 1] = 1.0;
    m->a[0 * n + 3] = -1.0;
    m->a[2 * n + 3] = 1.0;
    for (j = 0; j < 5; j++) {
        m->a[1 * n + j] = rs[j];
        m->a[3 * n + j] = rus[j];
    }
    m->a[4 * n + 4] = -1.0 / m->tau_f;
    m->b[4] = 1.0 / m->tau_f;
    for (ch = 0; ch < 2; ch++) {
        const double *acc = ch == 0 ? rs : rus;
        if (m->filter) {
            int f = 5 + 2 * ch;
            m->a[f * n + f + 1] = 1.0;
            for (j = 0; j < 5; j++) m->a[(f + 1) * n + j] = w * w * acc[j];
            m->a[(f + 1) * n + f] = -w * w;
            m->a[(f + 1) * n + f + 1] = -2.0 * z * w;
            m->c[ch * n + f] = 1.0;
        } else {
            for (j = 0; j < 5; j++) m->c[ch * n + j] = acc[j];
        }
        if (m->bias) m->c[ch * n + 5 + 4 * m->filter + ch] = 1.0;
    }
}

/* Indices of the gain of schedule point 2 (L2_11 ...), in the order of gain(); point k >= 2
 * is at index + k - 2 (the declaration's repeated entries are adjacent). */
static const int POINT2[2 * NX] = {
    R_L2_11, R_L2_12, R_L2_21, R_L2_22, R_L2_31, R_L2_32, R_L2_41, R_L2_42, R_L2_51, R_L2_52,
    R_L2_fs_1, R_L2_fs_2, R_L2_dfs_1, R_L2_dfs_2, R_L2_fus_1, R_L2_fus_2, R_L2_dfus_1,
    R_L2_dfus_2, R_L2_bs_1, R_L2_bs_2, R_L2_bus_1, R_L2_bus_2};
static const int POINT1[2 * NX] = {
    R_L_11, R_L_12, R_L_21, R_L_22, R_L_31, R_L_32, R_L_41, R_L_42, R_L_51, R_L_52,
    R_L_fs_1, R_L_fs_2, R_L_dfs_1, R_L_dfs_2, R_L_fus_1, R_L_fus_2, R_L_dfus_1,
    R_L_dfus_2, R_L_bs_1, R_L_bs_2, R_L_bus_1, R_L_bus_2};
/* The gains of the bank's designs b >= 2 at point k: index + (b - 2) * MAX_POINTS + k - 1. */
static const int BANK2[2 * NX] = {
    R_b2_L1_11, R_b2_L1_12, R_b2_L1_21, R_b2_L1_22, R_b2_L1_31, R_b2_L1_32, R_b2_L1_41,
    R_b2_L1_42, R_b2_L1_51, R_b2_L1_52, R_b2_L1_fs_1, R_b2_L1_fs_2, R_b2_L1_dfs_1,
    R_b2_L1_dfs_2, R_b2_L1_fus_1, R_b2_L1_fus_2, R_b2_L1_dfus_1, R_b2_L1_dfus_2,
    R_b2_L1_bs_1, R_b2_L1_bs_2, R_b2_L1_bus_1, R_b2_L1_bus_2};

/* Design e of the bank (1-based; 1 is design_step's): its sample time, its schedule points,
 * the duty of its point k. */
static double entry_ts(const ModelData *d, int e)
{
    return e == 1 ? d->r[R_design_step] : d->r[R_b2_design_step + e - 2];
}

static int entry_points(const ModelData *d, int e)
{
    return e == 1 ? d->i[I_schedule_points] : d->i[I_b2_schedule_points + e - 2];
}

static double entry_u(const ModelData *d, int e, int k)
{
    return e == 1 ? d->r[R_schedule_u1 + k - 1]
                  : d->r[R_b2_schedule_u1 + (e - 2) * MAX_POINTS + k - 1];
}

/* The gain of point k (1-based) of design e (n x 2, row-major): the rows of eq (7)'s states,
 * then those of the filter and bias states the structure has. */
static void gain_point(const ModelData *d, const Lin *m, int e, int k, double *l)
{
    int row = 0, j, c, idx;
    for (j = 0; j < NX; j++) {
        int present = j < 5 || (j < 9 ? m->filter : m->bias);
        if (!present) continue;
        for (c = 0; c < 2; c++) {
            if (e == 1)
                idx = k == 1 ? POINT1[2 * j + c] : POINT2[2 * j + c] + k - 2;
            else
                idx = BANK2[2 * j + c] + (e - 2) * MAX_POINTS + k - 1;
            l[2 * row + c] = d->r[idx];
        }
        row++;
    }
}

/* The duty of the schedule: the lagged duty with damper_lag 1, else U, within [0, 1]. */
static double schedule_duty(const ModelData *d)
{
    double u = d->i[I_damper_lag] == 1 ? d->w[W_UEFF] : d->r[R_u];
    return u < 0.0 ? 0.0 : (u > 1.0 ? 1.0 : u);
}

/* The gains of design e's schedule points (its one gain, else each point's), pts[k - 1] at
 * 2 NX doubles apart. */
static void entry_gains(const ModelData *d, const Lin *m, int e, double *pts)
{
    int np = entry_points(d, e), k;
    if (np < 2 || np > MAX_POINTS) np = 1;
    for (k = 1; k <= np; k++) gain_point(d, m, e, k, pts + (k - 1) * 2 * NX);
}

/* The gain of design e at duty u from its points' gains (entry_gains): its one gain, else
 * interpolated linearly between the two schedule points around u. */
static void gain(const ModelData *d, const Lin *m, int e, const double *pts, double u,
                 double *l)
{
    int np = entry_points(d, e), k = 1, j;
    double a;
    const double *lo, *hi;
    if (np < 2 || np > MAX_POINTS) {
        memcpy(l, pts, 2 * (size_t)m->n * sizeof(double));
        return;
    }
    while (k < np - 1 && u > entry_u(d, e, k + 1)) k++;
    a = (u - entry_u(d, e, k)) / (entry_u(d, e, k + 1) - entry_u(d, e, k));
    a = a < 0.0 ? 0.0 : (a > 1.0 ? 1.0 : a);
    lo = pts + (k - 1) * 2 * NX;
    hi = lo + 2 * NX;
    for (j = 0; j < 2 * m->n; j++) l[j] = lo[j] + a * (hi[j] - lo[j]);
}

/* The cache (model_cache): the parameters' version it was computed for, the structure (Lin)
 * and every design's points' gains, all functions of the parameters alone. */
#define C_VERSION 0
#define C_LIN 1
#define C_LIN_SIZE ((sizeof(Lin) + sizeof(double) - 1) / sizeof(double))
#define C_GAINS (C_LIN + C_LIN_SIZE)
#define C_ENTRY (MAX_POINTS * 2 * NX)
typedef char cache_fits[N_CACHE_REAL >= C_GAINS + MAX_BANK * C_ENTRY ? 1 : -1];

/* The structure and design e's points' gains: from the cache when the parameters have not
 * changed since it was filled, else computed (into the cache, or into own and pts without
 * one). The cache's Lin is read in place (memcpy gave that region Lin's type). */
static const double *prepared(const ModelData *d, void *ctx, int e, const Lin **m, Lin *own,
                              double *pts)
{
    double *c = model_cache(ctx), version = model_parameters_version(ctx);
    int k, nb = d->i[I_bank_size] >= 2 && d->i[I_bank_size] <= MAX_BANK ? d->i[I_bank_size] : 1;
    if (c == NULL || version == 0.0) {
        build_lin(d, own);
        entry_gains(d, own, e, pts);
        *m = own;
        return pts;
    }
    if (c[C_VERSION] != version) {
        build_lin(d, own);
        memcpy(c + C_LIN, own, sizeof(*own));
        for (k = 1; k <= nb; k++) entry_gains(d, own, k, c + C_GAINS + (k - 1) * C_ENTRY);
        c[C_VERSION] = version;
    }
    *m = (const Lin *)(const void *)(c + C_LIN);
    return c + C_GAINS + (e - 1) * C_ENTRY;
}

/* The bank's design for a step h: the one whose sample time is h (within BANK_RTOL), else the
 * nearest in ratio; *exact is 0 for the nearest. */
static int entry_for(const ModelData *d, double h, int *exact)
{
    int nb = d->i[I_bank_size], e, best = 1;
    double dist = HUGE_VAL;
    *exact = 1;
    if (nb < 2 || nb > MAX_BANK) return 1;
    for (e = 1; e <= nb; e++) {
        double ts = entry_ts(d, e), q = fabs(log(h / ts));
        if (fabs(h - ts) <= BANK_RTOL * ts) return e;
        if (q < dist) {
            dist = q;
            best = e;
        }
    }
    *exact = 0;
    return best;
}

/* Prediction sub-steps over a step h. */
static int substeps(const ModelData *d, double h)
{
    double sub = d->r[R_predict_substep], need;
    if (!(sub > 0.0)) return 1;
    need = h / sub;
    if (!(need < (double)MAX_SUBSTEPS)) return MAX_SUBSTEPS;
    return need > 1.0 ? (int)ceil(need - 1e-9) : 1;
}

/* out = A - L C (continuous design, ts = 0) or (I - ts L C) M^s (discrete, ts > 0), with M the
 * prediction's sub-step map e^(A d) + rho Bd J linearised where the slope of F_NL U' is rho
 * (J x = a_vel dz_def + a_disp z_def; s = substeps(ts) sub-steps of d = ts / s). */
static int error_matrix(const ModelData *d, const Lin *m, const double *l, double ts,
                        double rho, double *out)
{
    int n = m->n, i, j, k;
    if (ts <= 0.0) {
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++)
                out[i * n + j] = m->a[i * n + j] - l[i * 2] * m->c[j] - l[i * 2 + 1] * m->c[n + j];
    } else {
        int ns = substeps(d, ts), n1 = n + 1;
        double big[(NX + 1) * (NX + 1)], e[(NX + 1) * (NX + 1)], mp[NX * NX], pw[NX * NX];
        double tmp[NX * NX], ce[2 * NX], jrow[NX], h = ts / ns;
        for (i = 0; i < n1 * n1; i++) big[i] = 0.0;
        for (i = 0; i < n; i++) {
            for (j = 0; j < n; j++) big[i * n1 + j] = m->a[i * n + j] * h;
            big[i * n1 + n] = m->b[i] * h;
        }
        if (cosim_expm_balanced(n1, big, e) != 0) return -1;
        for (j = 0; j < n; j++) jrow[j] = 0.0;
        jrow[0] = d->r[R_a_disp];
        jrow[1] = d->r[R_a_vel];
        jrow[3] = -d->r[R_a_vel];
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) mp[i * n + j] = e[i * n1 + j] + rho * e[i * n1 + n] * jrow[j];
        /* pw = mp^ns by repeated squaring */
        for (i = 0; i < n * n; i++) pw[i] = 0.0;
        for (i = 0; i < n; i++) pw[i * n + i] = 1.0;
        for (k = ns; k > 0; k >>= 1) {
            if (k & 1) {
                cosim_matmul(n, pw, mp, tmp);
                memcpy(pw, tmp, sizeof(double) * (size_t)(n * n));
            }
            if (k > 1) {
                cosim_matmul(n, mp, mp, tmp);
                memcpy(mp, tmp, sizeof(double) * (size_t)(n * n));
            }
        }
        for (k = 0; k < 2; k++) /* C M^s */
            for (j = 0; j < n; j++) {
                double sm = 0.0;
                for (i = 0; i < n; i++) sm += m->c[k * n + i] * pw[i * n + j];
                ce[k * n + j] = sm;
            }
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++)
                out[i * n + j] = pw[i * n + j] - ts * (l[i * 2] * ce[j] + l[i * 2 + 1] * ce[n + j]);
    }
    return 0;
}

/* 1 if the error dynamics decay: e^(N T) -> 0 (continuous) or M^k -> 0 (discrete), tested by
 * repeated squaring. */
static int decays(int n, const double *mat, int continuous)
{
    double e[NX * NX], tmp[NX * NX], s[NX * NX], nrm;
    int k;
    if (continuous) {
        nrm = cosim_norm1(n, mat);
        if (!(nrm > 0.0) || !(nrm < 1e200)) return 0;
        for (k = 0; k < n * n; k++) s[k] = mat[k] / nrm;
        if (cosim_expm(n, s, e) != 0) return 0;
    } else {
        memcpy(e, mat, sizeof(double) * (size_t)(n * n));
    }
    return cosim_decays(n, e, tmp);
}

/* The settings of a discrete design e: prediction sub-steps, the duty schedule and the own
 * clock need design_step > 0; the schedule covers [0, 1] in increasing duties. Names are the
 * parameters' (prefix b<e>_ for the bank's designs 2 ... 4). */
static void validate_discrete(const ModelData *d, void *ctx, ModelStatus *st, int e)
{
    const double *r = d->r;
    int np = entry_points(d, e), k;
    double ts = entry_ts(d, e);
    static const char *const PREFIX[MAX_BANK + 1] = {"", "", "b2_", "b3_", "b4_"};
    const char *pre = PREFIX[e];
    if (ts <= 0.0) {
        if (e > 1 || np != 1 || r[R_predict_substep] > 0.0 || d->i[I_sampling] != 0
            || d->i[I_bank_size] != 1) {
            model_log(ctx, MODEL_ERROR, "invalid parameters %sdesign_step = %g, "
                      "%sschedule_points = %d, predict_substep = %g, sampling = %d, "
                      "bank_size = %d: a duty schedule, prediction sub-steps, the own clock "
                      "and a bank need discrete gains (design_step > 0)", pre, ts, pre, np,
                      r[R_predict_substep], d->i[I_sampling], d->i[I_bank_size]);
            *st = MODEL_ERROR;
        }
        return;
    }
    if (r[R_predict_substep] > 0.0 && !(ts / r[R_predict_substep] <= MAX_SUBSTEPS)) {
        model_log(ctx, MODEL_ERROR, "invalid parameter predict_substep = %g: must be 0 or at "
                  "least %sdesign_step / 10000", r[R_predict_substep], pre);
        *st = MODEL_ERROR;
    }
    if (np < 2) return;
    if (entry_u(d, e, 1) != 0.0 || entry_u(d, e, np) != 1.0) {
        model_log(ctx, MODEL_ERROR, "invalid parameters %sschedule_u1 = %g, %sschedule_u%d = "
                  "%g: the duty schedule must cover [0, 1] (%sschedule_u1 = 0, "
                  "%sschedule_u%d = 1)", pre, entry_u(d, e, 1), pre, np, entry_u(d, e, np),
                  pre, pre, np);
        *st = MODEL_ERROR;
    }
    for (k = 1; k < np; k++) {
        if (!(entry_u(d, e, k + 1) > entry_u(d, e, k))) {
            model_log(ctx, MODEL_ERROR, "invalid parameter %sschedule_u%d = %g: the points of "
                      "the duty schedule must increase (%sschedule_u%d = %g)", pre, k + 1,
                      entry_u(d, e, k + 1), pre, k, entry_u(d, e, k));
            *st = MODEL_ERROR;
        }
    }
}

/* Every gain of design e must make the error decay: the continuous gain A - L C Hurwitz;
 * each discrete gain of the schedule at its own duty U' where the damper's slope is 0 and
 * where it is the largest, f_c U' (eq 5's tanh at its steepest), through the prediction the
 * FMU computes. */
static void validate_gains(const ModelData *d, void *ctx, ModelStatus *st, int e)
{
    const double *r = d->r;
    double mat[NX * NX], l[2 * NX], ts = entry_ts(d, e);
    int np = entry_points(d, e) < 2 ? 1 : entry_points(d, e), k, v;
    Lin m;
    build_lin(d, &m);
    for (k = 1; k <= np; k++) {
        double u = np == 1 ? 0.0 : entry_u(d, e, k);
        gain_point(d, &m, e, k, l);
        for (v = 0; v < (ts > 0.0 && u > 0.0 ? 2 : 1); v++) {
            if (error_matrix(d, &m, l, ts, v * r[R_f_c] * u, mat) == 0
                && decays(m.n, mat, ts <= 0.0))
                continue;
            if (ts <= 0.0)
                model_log(ctx, MODEL_ERROR, "invalid observer gain L_11..L_52: A - L C is not "
                          "Hurwitz (the observer error would not decay)");
            else if (np == 1 && e == 1)
                model_log(ctx, MODEL_ERROR, "invalid observer gain: (I - Ts L C) e^(A Ts) at the "
                          "design step Ts = %g s has an eigenvalue outside the unit circle (the "
                          "error would not decay)", ts);
            else
                model_log(ctx, MODEL_ERROR, "invalid observer gain of design %d of the bank, "
                          "schedule point %d (duty %g): the error would not decay at its "
                          "sample time Ts = %g s where the damper's slope is %s", e, k, u, ts,
                          v == 0 ? "0" : "f_c U'");
            *st = MODEL_ERROR;
            return;
        }
    }
}

/* The bank: distinct sample times, each design valid. */
static void validate_bank(const ModelData *d, void *ctx, ModelStatus *st)
{
    int nb = d->i[I_bank_size], e, f;
    for (e = 1; e <= nb && *st == MODEL_OK; e++) {
        validate_discrete(d, ctx, st, e);
        for (f = 1; f < e && *st == MODEL_OK; f++) {
            if (fabs(entry_ts(d, e) - entry_ts(d, f)) <= BANK_RTOL * entry_ts(d, f)) {
                model_log(ctx, MODEL_ERROR, "invalid parameter b%d_design_step = %g: the "
                          "bank's designs need distinct sample times (design %d has %g)", e,
                          entry_ts(d, e), f, entry_ts(d, f));
                *st = MODEL_ERROR;
            }
        }
        if (*st == MODEL_OK) validate_gains(d, ctx, st, e);
    }
}

ModelStatus model_validate(const ModelData *d, void *ctx)
{
    const double *r = d->r;
    const int *i = d->i;
    ModelStatus st = MODEL_OK;
    int k;
#define POS(name) MODEL_POS(ctx, st, r, name)
#define NONNEG(name) MODEL_NONNEG(ctx, st, r, name)
    POS(m_s); POS(m_us); POS(k_s); POS(k_t); POS(tau);
    NONNEG(k_0); NONNEG(c_0); NONNEG(f_c);
    POS(force_lag); POS(filter_cutoff); POS(filter_damping); NONNEG(design_step);
#undef POS
#undef NONNEG
    MODEL_SWITCH(ctx, st, i, input_hold, "0 (zero-order hold) or 1 (first-order hold)");
    MODEL_SWITCH(ctx, st, i, damper_lag, "0 (lag on the force, eq 4) or 1 (lag on the field)");
    MODEL_SWITCH(ctx, st, i, sensor_filter, "0 or 1");
    MODEL_SWITCH(ctx, st, i, bias_states, "0 or 1");
    /* schedule_points and bank_size: min/max, and restored states */
    model_require_in(ctx, &st, "schedule_points", i[I_schedule_points], 1, MAX_POINTS);
    MODEL_SWITCH(ctx, st, i, sampling, "0 or 1");
    model_require_in(ctx, &st, "bank_size", i[I_bank_size], 1, MAX_BANK);
    for (k = 2; k <= MAX_BANK; k++) {
        if (i[I_b2_schedule_points + k - 2] < 1 || i[I_b2_schedule_points + k - 2] > MAX_POINTS) {
            model_log(ctx, MODEL_ERROR, "invalid parameter b%d_schedule_points = %d: must be "
                      "in [1, %d]", k, i[I_b2_schedule_points + k - 2], MAX_POINTS);
            st = MODEL_ERROR;
        }
    }
    if (!(d->w[W_NSUB] >= 0.0 && d->w[W_NSUB] <= MAX_SUBSTEPS)
        || !(d->w[W_ENTRY] >= 0.0 && d->w[W_ENTRY] <= MAX_BANK)) { /* a restored state */
        model_log(ctx, MODEL_ERROR, "invalid state: %g prediction sub-steps (at most %d), "
                  "bank design %g (at most %d)", d->w[W_NSUB], MAX_SUBSTEPS, d->w[W_ENTRY],
                  MAX_BANK);
        st = MODEL_ERROR;
    }
    if (st != MODEL_OK) return st;
    validate_bank(d, ctx, &st);
    return st;
}

ModelStatus model_initialize(ModelData *d, void *ctx)
{
    const double *r = d->r;
    double *x = d->w + W_X;
    Lin m;
    int j;
    (void)ctx;
    for (j = 0; j < NX; j++) x[j] = 0.0;
    x[0] = r[R_xhat0_z_def];
    x[1] = r[R_xhat0_dz_s];
    x[2] = r[R_xhat0_t_def];
    x[3] = r[R_xhat0_dz_us];
    x[4] = r[R_xhat0_F_ER];
    build_lin(d, &m);
    if (m.filter) { /* the filters have settled on the first samples */
        x[5] = r[R_acc_s];
        x[7] = r[R_acc_us];
    }
    d->w[W_H] = 0.0;
    d->w[W_Y0] = r[R_acc_s];
    d->w[W_Y0 + 1] = r[R_acc_us];
    d->w[W_UEFF] = r[R_u]; /* the field has settled on the first duty */
    d->w[W_WARNED] = 0.0;
    d->w[W_TLAST] = d->time;
    d->w[W_NSUB] = 0.0;
    d->w[W_ENTRY] = 0.0;
    d->w[W_BANKWARN] = 0.0;
    return MODEL_OK;
}

/* Continuous design: Phi, Gam, Gam2 of N = A - L C for step h from
 * expm([[N h, I h, 0], [0, 0, I], [0, 0, 0]]). Discrete design: Ad = e^(A d) and
 * Bd = int_0^d e^(A s) ds b of one prediction sub-step d = h / substeps(h) from
 * expm([[A d, b d], [0, 0]]). */
static int discretise(ModelData *d, const Lin *m, const double *l, double h, double ts)
{
    double big[9 * NX * NX], e[9 * NX * NX], nmat[NX * NX];
    int n = m->n, i, j;
    d->w[W_H] = 0.0; /* no matrices until they are complete */
    if (ts > 0.0) {
        int n1 = n + 1, ns = substeps(d, h);
        double hs = h / ns;
        for (i = 0; i < n1 * n1; i++) big[i] = 0.0;
        for (i = 0; i < n; i++) {
            for (j = 0; j < n; j++) big[i * n1 + j] = m->a[i * n + j] * hs;
            big[i * n1 + n] = m->b[i] * hs;
        }
        if (cosim_expm_balanced(n1, big, e) != 0) return -1;
        for (i = 0; i < n; i++) {
            for (j = 0; j < n; j++) d->w[W_PHI + i * n + j] = e[i * n1 + j];
            d->w[W_GAM + i * n] = e[i * n1 + n];
        }
        d->w[W_NSUB] = ns;
        d->w[W_H] = h;
        return 0;
    }
    error_matrix(d, m, l, 0.0, 0.0, nmat);
    {
        int n3 = 3 * n;
        for (i = 0; i < n3 * n3; i++) big[i] = 0.0;
        for (i = 0; i < n; i++) {
            for (j = 0; j < n; j++) big[i * n3 + j] = nmat[i * n + j] * h;
            big[i * n3 + n + i] = h;
            big[(n + i) * n3 + 2 * n + i] = 1.0;
        }
        if (cosim_expm_balanced(n3, big, e) != 0) return -1;
        for (i = 0; i < n; i++) {
            for (j = 0; j < n; j++) {
                d->w[W_PHI + i * n + j] = e[i * n3 + j];
                d->w[W_GAM + i * n + j] = e[i * n3 + n + j];
                d->w[W_GAM2 + i * n + j] = e[i * n3 + 2 * n + j];
            }
        }
    }
    d->w[W_H] = h;
    return 0;
}

/* The nonlinear input F_NL(x^) U' of the F_ER equation (eq 5 at the estimate). */
static double f_nl_u(const ModelData *d, const double *x)
{
    const double *r = d->r;
    double u = d->i[I_damper_lag] == 1 ? d->w[W_UEFF] : r[R_u];
    return r[R_f_c] * cosim_tanh(r[R_a_vel] * (x[1] - x[3]) + r[R_a_disp] * x[0]) * u;
}

/* x += Ts L (y - C x) for the measurements y of the inputs (the discrete gain K = Ts L). */
static void correct(const ModelData *d, const Lin *m, const double *l, double ts, double *x)
{
    const double y[2] = {d->r[R_acc_s], d->r[R_acc_us]};
    double inn[2];
    int n = m->n, i, j, ch;
    for (ch = 0; ch < 2; ch++) {
        double s = y[ch];
        for (j = 0; j < n; j++) s -= m->c[ch * n + j] * x[j];
        inn[ch] = s;
    }
    for (i = 0; i < n; i++) x[i] += ts * (l[2 * i] * inn[0] + l[2 * i + 1] * inn[1]);
}

/* ns prediction sub-steps x <- Phi x + Gam F_NL(x) U' of n states (inlined per n: the loops
 * of a constant n unroll; the same operations in the same order). */
static inline void predict(const ModelData *d, double *x, int ns, const int n)
{
    const double *phi = d->w + W_PHI, *gam = d->w + W_GAM;
    double xn[NX], f;
    int i, j, k;
    for (k = 0; k < ns; k++) {
        f = f_nl_u(d, x);
        for (i = 0; i < n; i++) {
            double s = gam[i * n] * f;
            for (j = 0; j < n; j++) s += phi[i * n + j] * x[j];
            xn[i] = s;
        }
        for (i = 0; i < n; i++) x[i] = xn[i];
    }
}

static void step_discrete(ModelData *d, const Lin *m, const double *l, double ts)
{
    double *x = d->w + W_X;
    int ns = (int)d->w[W_NSUB];
    if (d->i[I_input_hold] == 0) correct(d, m, l, ts, x);
    switch (m->n) { /* the structures' sizes: 5 + 4 filter + 2 offset states */
    case 5: predict(d, x, ns, 5); break;
    case 7: predict(d, x, ns, 7); break;
    case 9: predict(d, x, ns, 9); break;
    case 11: predict(d, x, ns, 11); break;
    default: predict(d, x, ns, m->n);
    }
    if (d->i[I_input_hold] == 1) correct(d, m, l, ts, x);
}

static void step_continuous(ModelData *d, const Lin *m, const double *l)
{
    const double *r = d->r;
    double *x = d->w + W_X;
    double v[NX], dv[NX], xn[NX], y0[2], fnl;
    int n = m->n, i, j, foh = d->i[I_input_hold] == 1;
    y0[0] = foh ? d->w[W_Y0] : r[R_acc_s];
    y0[1] = foh ? d->w[W_Y0 + 1] : r[R_acc_us];
    fnl = f_nl_u(d, x);
    for (i = 0; i < n; i++) {
        v[i] = l[2 * i] * y0[0] + l[2 * i + 1] * y0[1];
        dv[i] = l[2 * i] * (r[R_acc_s] - y0[0]) + l[2 * i + 1] * (r[R_acc_us] - y0[1]);
    }
    v[4] += fnl / m->tau_f;
    for (i = 0; i < n; i++) {
        double s = 0.0;
        for (j = 0; j < n; j++)
            s += d->w[W_PHI + i * n + j] * x[j] + d->w[W_GAM + i * n + j] * v[j]
                 + d->w[W_GAM2 + i * n + j] * dv[j];
        xn[i] = s;
    }
    for (i = 0; i < n; i++) x[i] = xn[i];
}

/* The bank's design of a step h (the matrices' when they are h's); a new one is warned about
 * once when h has no design of its own. */
static int design_of_step(ModelData *d, double h, double t, void *ctx)
{
    int e = (int)d->w[W_ENTRY], exact;
    if (fabs(d->w[W_H] - h) <= H_RTOL * h && e >= 1 && e <= d->i[I_bank_size]) return e;
    e = entry_for(d, h, &exact);
    if (!exact && d->w[W_BANKWARN] == 0.0) {
        d->w[W_BANKWARN] = 1.0;
        model_log(ctx, MODEL_WARNING, "step %g s at t=%.17g: the bank has no design for it; "
                  "taking the one for %g s, the nearest (reported once)", h, t,
                  entry_ts(d, e));
    }
    return e;
}

/* One sample: the observer from the last sample's time over h with the inputs given. */
static ModelStatus take_sample(ModelData *d, double t, double h, void *ctx)
{
    const double *r = d->r, *pts;
    double l[2 * NX], ts, own_pts[C_ENTRY];
    int e = design_of_step(d, h, t, ctx);
    const Lin *m;
    Lin own;
    pts = prepared(d, ctx, e, &m, &own, own_pts);
    ts = entry_ts(d, e);
    gain(d, m, e, pts, schedule_duty(d), l);
    if (fabs(d->w[W_H] - h) > H_RTOL * h || (int)d->w[W_ENTRY] != e) {
        if (discretise(d, m, l, h, ts) != 0) {
            model_log(ctx, MODEL_ERROR, "cannot discretise the observer for step %g at t=%.17g",
                      h, t);
            return MODEL_ERROR;
        }
        d->w[W_ENTRY] = e;
        if (ts > 0.0 && d->i[I_bank_size] == 1 && d->w[W_WARNED] == 0.0
            && fabs(h - ts) > BANK_RTOL * ts) {
            d->w[W_WARNED] = 1.0;
            model_log(ctx, MODEL_WARNING, "step %g s at t=%.17g differs from the design step "
                      "%g s of the discrete gain: the gain is optimal at the design step only "
                      "(reported once)", h, t, ts);
        }
    }
    if (ts > 0.0) step_discrete(d, m, l, ts);
    else step_continuous(d, m, l);
    if (d->i[I_damper_lag] == 1) /* exact for u held over the step */
        d->w[W_UEFF] += (r[R_u] - d->w[W_UEFF]) * -expm1(-h / r[R_tau]);
    d->w[W_Y0] = r[R_acc_s];
    d->w[W_Y0 + 1] = r[R_acc_us];
    return MODEL_OK;
}

/* The shortest sample time of the bank's discrete designs (0: a continuous gain). */
static double shortest_design_step(const ModelData *d)
{
    double least = 0.0;
    int e;
    for (e = 1; e <= d->i[I_bank_size]; e++) {
        double ts = entry_ts(d, e);
        if (ts > 0.0 && (least == 0.0 || ts < least)) least = ts;
    }
    return least;
}

ModelStatus model_step(ModelData *d, double t, double h, void *ctx)
{
    double ts = d->r[R_design_step], t1 = t + h, due;
    ModelStatus st;
    if (d->i[I_sampling] != 1) {
        /* A sliver (a master's accumulated time just short of the stop time, SAMPLE_RTOL of
         * the design step) is no sample: the estimate holds, as on the own clock. */
        if ((!(ts > 0.0) || h < SAMPLE_RTOL * ts) /* cheap first: the bank's shortest */
            && h < SAMPLE_RTOL * shortest_design_step(d)) /* is at most design_step */
            return MODEL_OK;
        return take_sample(d, t, h, ctx);
    }
    /* the own clock: a sample at the step that reaches the next instant */
    due = d->w[W_TLAST] + ts * (1.0 - SAMPLE_RTOL);
    if (t1 < due) return MODEL_OK;
    st = take_sample(d, d->w[W_TLAST], t1 - d->w[W_TLAST], ctx);
    if (st == MODEL_OK) d->w[W_TLAST] = t1;
    return st;
}

ModelStatus model_outputs(ModelData *d, void *ctx)
{
    double *r = d->r, rs[5], rus[5];
    const double *x = d->w + W_X;
    int j, nb;
    (void)ctx;
    r[R_xhat_z_def] = x[0];
    r[R_xhat_dz_s] = x[1];
    r[R_xhat_t_def] = x[2];
    r[R_xhat_dz_us] = x[3];
    r[R_xhat_F_ER] = x[4];
    r[R_F_D_hat] = r[R_k_0] * x[0] + r[R_c_0] * (x[1] - x[3]) + x[4];
    accel_rows(r, rs, rus);
    r[R_acc_s_hat] = 0.0;
    r[R_acc_us_hat] = 0.0;
    for (j = 0; j < 5; j++) {
        r[R_acc_s_hat] += rs[j] * x[j];
        r[R_acc_us_hat] += rus[j] * x[j];
    }
    nb = 5 + 4 * (d->i[I_sensor_filter] == 1);
    r[R_bias_s_hat] = d->i[I_bias_states] == 1 ? x[nb] : 0.0;
    r[R_bias_us_hat] = d->i[I_bias_states] == 1 ? x[nb + 1] : 0.0;
    return MODEL_OK;
}
