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
 * design_step Ts > 0: discrete a posteriori gain K designed at Ts: x^- = Ad x^ + Bd F_NL U',
 * x^ = x^- + Ts L (y - C x^-) (input_hold 1: y is the sample at t+h; 0: y is the sample at t and
 * corrects x^(t) before the prediction). Ad = e^(A h), Bd = int_0^h e^(A s) ds B.
 * Work area: x^ [0..10], y0 [11..12], u_eff [13], h of the matrices [14] (0: none), Phi (Ad)
 * [15..135], Gam (Bd in its first column) [136..256], Gam2 [257..377], warned [378]. */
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
/* Relative change of the step below which the matrices are reused. */
#define H_RTOL 1e-9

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

/* The gain (n x 2, row-major): L_11..L_52, then the rows of the filter and bias states. */
static void gain(const ModelData *d, const Lin *m, double *l)
{
    const double *r = d->r;
    int k = 10;
    l[0] = r[R_L_11]; l[1] = r[R_L_12];
    l[2] = r[R_L_21]; l[3] = r[R_L_22];
    l[4] = r[R_L_31]; l[5] = r[R_L_32];
    l[6] = r[R_L_41]; l[7] = r[R_L_42];
    l[8] = r[R_L_51]; l[9] = r[R_L_52];
    if (m->filter) {
        l[k++] = r[R_L_fs_1]; l[k++] = r[R_L_fs_2];
        l[k++] = r[R_L_dfs_1]; l[k++] = r[R_L_dfs_2];
        l[k++] = r[R_L_fus_1]; l[k++] = r[R_L_fus_2];
        l[k++] = r[R_L_dfus_1]; l[k++] = r[R_L_dfus_2];
    }
    if (m->bias) {
        l[k++] = r[R_L_bs_1]; l[k++] = r[R_L_bs_2];
        l[k++] = r[R_L_bus_1]; l[k++] = r[R_L_bus_2];
    }
}

/* out = A - L C (continuous design, ts = 0) or (I - ts L C) e^(A ts) (discrete, ts > 0). */
static int error_matrix(const Lin *m, const double *l, double ts, double *out)
{
    double h = ts;
    int n = m->n, i, j, k;
    if (h <= 0.0) {
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++)
                out[i * n + j] = m->a[i * n + j] - l[i * 2] * m->c[j] - l[i * 2 + 1] * m->c[n + j];
    } else {
        double ah[NX * NX], e[NX * NX], ce[2 * NX];
        for (i = 0; i < n * n; i++) ah[i] = m->a[i] * h;
        if (cosim_expm_balanced(n, ah, e) != 0) return -1;
        for (k = 0; k < 2; k++) /* C e^(A h) */
            for (j = 0; j < n; j++) {
                double s = 0.0;
                for (i = 0; i < n; i++) s += m->c[k * n + i] * e[i * n + j];
                ce[k * n + j] = s;
            }
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++)
                out[i * n + j] = e[i * n + j] - ts * (l[i * 2] * ce[j] + l[i * 2 + 1] * ce[n + j]);
    }
    return 0;
}

/* 1 if the error dynamics decay: e^(N T) -> 0 (continuous) or M^k -> 0 (discrete), tested by
 * repeated squaring. */
static int decays(int n, const double *mat, int continuous)
{
    double e[NX * NX], tmp[NX * NX], s[NX * NX], nrm;
    int j, k;
    if (continuous) {
        nrm = cosim_norm1(n, mat);
        if (!(nrm > 0.0) || !(nrm < 1e200)) return 0;
        for (k = 0; k < n * n; k++) s[k] = mat[k] / nrm;
        if (cosim_expm(n, s, e) != 0) return 0;
    } else {
        memcpy(e, mat, sizeof(double) * (size_t)(n * n));
    }
    for (j = 0; j < 200; j++) {
        nrm = cosim_norm1(n, e);
        if (nrm < 1e-8) return 1;
        if (!(nrm < 1e100)) return 0;
        cosim_matmul(n, e, e, tmp);
        for (k = 0; k < n * n; k++) e[k] = tmp[k];
    }
    return 0;
}

ModelStatus model_validate(const ModelData *d, void *ctx)
{
    const double *r = d->r;
    const int *i = d->i;
    double mat[NX * NX], l[2 * NX];
    Lin m;
    ModelStatus st = MODEL_OK;
#define POS(name) MODEL_POS(ctx, st, r, name)
#define NONNEG(name) MODEL_NONNEG(ctx, st, r, name)
    POS(m_s); POS(m_us); POS(k_s); POS(k_t); POS(tau);
    NONNEG(k_0); NONNEG(c_0); NONNEG(f_c);
    POS(force_lag); POS(filter_cutoff); POS(filter_damping); NONNEG(design_step);
#undef POS
#undef NONNEG
    if (i[I_input_hold] != 0 && i[I_input_hold] != 1) {
        model_log(ctx, MODEL_ERROR, "invalid parameter input_hold = %d: must be 0 (zero-order "
                  "hold) or 1 (first-order hold)", i[I_input_hold]);
        st = MODEL_ERROR;
    }
    if (i[I_damper_lag] != 0 && i[I_damper_lag] != 1) {
        model_log(ctx, MODEL_ERROR, "invalid parameter damper_lag = %d: must be 0 (lag on the "
                  "force, eq 4) or 1 (lag on the field)", i[I_damper_lag]);
        st = MODEL_ERROR;
    }
    if (i[I_sensor_filter] != 0 && i[I_sensor_filter] != 1) {
        model_log(ctx, MODEL_ERROR, "invalid parameter sensor_filter = %d: must be 0 or 1",
                  i[I_sensor_filter]);
        st = MODEL_ERROR;
    }
    if (i[I_bias_states] != 0 && i[I_bias_states] != 1) {
        model_log(ctx, MODEL_ERROR, "invalid parameter bias_states = %d: must be 0 or 1",
                  i[I_bias_states]);
        st = MODEL_ERROR;
    }
    if (st != MODEL_OK) return st;
    build_lin(d, &m);
    gain(d, &m, l);
    if (error_matrix(&m, l, r[R_design_step], mat) != 0
        || !decays(m.n, mat, r[R_design_step] <= 0.0)) {
        if (r[R_design_step] > 0.0)
            model_log(ctx, MODEL_ERROR, "invalid observer gain: (I - Ts L C) e^(A Ts) at the "
                      "design step Ts = %g s has an eigenvalue outside the unit circle (the "
                      "error would not decay)", r[R_design_step]);
        else
            model_log(ctx, MODEL_ERROR, "invalid observer gain L_11..L_52: A - L C is not "
                      "Hurwitz (the observer error would not decay)");
        st = MODEL_ERROR;
    }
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
    return MODEL_OK;
}

/* Continuous design: Phi, Gam, Gam2 of N = A - L C for step h from
 * expm([[N h, I h, 0], [0, 0, I], [0, 0, 0]]). Discrete design: Ad = e^(A h) and
 * Bd = int_0^h e^(A s) ds b from expm([[A h, b h], [0, 0]]). */
static int discretise(ModelData *d, const Lin *m, const double *l, double h)
{
    double big[9 * NX * NX], e[9 * NX * NX], nmat[NX * NX];
    int n = m->n, i, j;
    if (d->r[R_design_step] > 0.0) {
        int n1 = n + 1;
        for (i = 0; i < n1 * n1; i++) big[i] = 0.0;
        for (i = 0; i < n; i++) {
            for (j = 0; j < n; j++) big[i * n1 + j] = m->a[i * n + j] * h;
            big[i * n1 + n] = m->b[i] * h;
        }
        if (cosim_expm_balanced(n1, big, e) != 0) return -1;
        for (i = 0; i < n; i++) {
            for (j = 0; j < n; j++) d->w[W_PHI + i * n + j] = e[i * n1 + j];
            d->w[W_GAM + i * n] = e[i * n1 + n];
        }
        d->w[W_H] = h;
        return 0;
    }
    error_matrix(m, l, 0.0, nmat);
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
    return r[R_f_c] * tanh(r[R_a_vel] * (x[1] - x[3]) + r[R_a_disp] * x[0]) * u;
}

/* x += Ts L (y - C x) for the measurements y of the inputs (the discrete gain K = Ts L). */
static void correct(const ModelData *d, const Lin *m, const double *l, double *x)
{
    double ts = d->r[R_design_step];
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

static void step_discrete(ModelData *d, const Lin *m, const double *l)
{
    double *x = d->w + W_X, xn[NX], f;
    int n = m->n, i, j;
    if (d->i[I_input_hold] == 0) correct(d, m, l, x);
    f = f_nl_u(d, x);
    for (i = 0; i < n; i++) {
        double s = d->w[W_GAM + i * n] * f;
        for (j = 0; j < n; j++) s += d->w[W_PHI + i * n + j] * x[j];
        xn[i] = s;
    }
    for (i = 0; i < n; i++) x[i] = xn[i];
    if (d->i[I_input_hold] == 1) correct(d, m, l, x);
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

ModelStatus model_step(ModelData *d, double t, double h, void *ctx)
{
    const double *r = d->r;
    double l[2 * NX];
    Lin m;
    build_lin(d, &m);
    gain(d, &m, l);
    if (fabs(d->w[W_H] - h) > H_RTOL * h) {
        if (discretise(d, &m, l, h) != 0) {
            model_log(ctx, MODEL_ERROR, "cannot discretise the observer for step %g at t=%.17g",
                      h, t);
            return MODEL_ERROR;
        }
        if (r[R_design_step] > 0.0 && d->w[W_WARNED] == 0.0
            && fabs(h - r[R_design_step]) > 1e-3 * r[R_design_step]) {
            d->w[W_WARNED] = 1.0;
            model_log(ctx, MODEL_WARNING, "step %g s at t=%.17g differs from the design step "
                      "%g s of the discrete gain: the gain is optimal at the design step only "
                      "(reported once)", h, t, r[R_design_step]);
        }
    }
    if (r[R_design_step] > 0.0) step_discrete(d, &m, l);
    else step_continuous(d, &m, l);
    if (d->i[I_damper_lag] == 1) /* exact for u held over the step */
        d->w[W_UEFF] += (r[R_u] - d->w[W_UEFF]) * -expm1(-h / r[R_tau]);
    d->w[W_Y0] = r[R_acc_s];
    d->w[W_Y0 + 1] = r[R_acc_us];
    return MODEL_OK;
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
