/* QoVPlant: nonlinear quarter-of-vehicle with the ER damper, eqs (1)-(6), and the rig's
 * realism options (damper model, where its lag acts, tyre lift-off).
 * Work area: absolute state s = [z_s, dz_s, z_us, dz_us, F_ER, z_road, u_eff, z_bw, y_sp].
 * U is held over a step; the road is z_r held (road_input 0) or the state z_road integrated
 * from dz_r held (1). u_eff is the lagged duty (damper_lag 1), z_bw the Bouc-Wen hysteretic
 * variable and y_sp the internal displacement of Spencer's model (damper_model 1, 2). */
#include "model.h"
#include "numerics.h"

enum {
    S_ZS = 0, S_DZS = 1, S_ZUS = 2, S_DZUS = 3, S_FER = 4, S_ROAD = 5, S_UEFF = 6, S_ZBW = 7,
    S_YSP = 8, NS = 9
};
enum { DM_TANH = 0, DM_BOUC_WEN = 1, DM_SPENCER = 2 };
enum { LAG_FORCE = 0, LAG_FIELD = 1 };

/* Most RK4 sub-steps one communication step may take (a bound on the work of one call). */
#define MAX_SUBSTEPS 100000

ModelStatus model_validate(const ModelData *d, void *ctx)
{
    const double *r = d->r;
    const int *i = d->i;
    ModelStatus st = MODEL_OK;
#define POS(name) MODEL_POS(ctx, st, r, name)
#define NONNEG(name) MODEL_NONNEG(ctx, st, r, name)
    POS(m_s); POS(m_us); POS(k_s); POS(k_t); POS(tau); POS(noise_dt);
    NONNEG(k_0); NONNEG(c_0); NONNEG(f_c); NONNEG(noise_std_s); NONNEG(noise_std_us);
    POS(max_substep); POS(g);
    NONNEG(bw_alpha); POS(bw_A); NONNEG(bw_beta);
    NONNEG(sp_c0a); NONNEG(sp_c0b); NONNEG(sp_k0); POS(sp_c1a); NONNEG(sp_c1b); NONNEG(sp_k1);
    NONNEG(sp_alpha_a); NONNEG(sp_alpha_b); POS(sp_A); NONNEG(sp_beta);
#undef POS
#undef NONNEG
    /* Bouc-Wen with n = 2 stays bounded for beta + gamma > 0 and |gamma| <= beta. */
    model_require(ctx, &st, r[R_bw_beta] + r[R_bw_gamma] > 0.0
                  && fabs(r[R_bw_gamma]) <= r[R_bw_beta], "bw_gamma", r[R_bw_gamma],
                  "in [-bw_beta, bw_beta] with bw_beta + bw_gamma > 0 (bounded hysteresis)");
    model_require(ctx, &st, r[R_sp_beta] + r[R_sp_gamma] > 0.0
                  && fabs(r[R_sp_gamma]) <= r[R_sp_beta], "sp_gamma", r[R_sp_gamma],
                  "in [-sp_beta, sp_beta] with sp_beta + sp_gamma > 0 (bounded hysteresis)");
    if (i[I_n_substeps] < 1 || i[I_n_substeps] > MAX_SUBSTEPS) {
        model_log(ctx, MODEL_ERROR, "invalid parameter n_substeps = %d: must be in [1, %d]",
                  i[I_n_substeps], MAX_SUBSTEPS);
        st = MODEL_ERROR;
    }
    if (i[I_road_input] != 0 && i[I_road_input] != 1) {
        model_log(ctx, MODEL_ERROR, "invalid parameter road_input = %d: must be 0 (z_r held) "
                  "or 1 (integrate dz_r)", i[I_road_input]);
        st = MODEL_ERROR;
    }
    if (i[I_damper_model] < DM_TANH || i[I_damper_model] > DM_SPENCER) {
        model_log(ctx, MODEL_ERROR, "invalid parameter damper_model = %d: must be 0 (tanh, "
                  "eqs 3-6), 1 (Bouc-Wen) or 2 (Spencer's modified Bouc-Wen)",
                  i[I_damper_model]);
        st = MODEL_ERROR;
    }
    if (i[I_damper_lag] != LAG_FORCE && i[I_damper_lag] != LAG_FIELD) {
        model_log(ctx, MODEL_ERROR, "invalid parameter damper_lag = %d: must be 0 (lag on the "
                  "force, eq 4) or 1 (lag on the field: the duty)", i[I_damper_lag]);
        st = MODEL_ERROR;
    } else if (i[I_damper_model] == DM_SPENCER && i[I_damper_lag] != LAG_FIELD) {
        model_log(ctx, MODEL_ERROR, "invalid parameter damper_lag = %d: Spencer's model lags "
                  "the field (its first-order filter on the command), so damper_lag must be 1",
                  i[I_damper_lag]);
        st = MODEL_ERROR;
    }
    if (i[I_tyre_liftoff] != 0 && i[I_tyre_liftoff] != 1) {
        model_log(ctx, MODEL_ERROR, "invalid parameter tyre_liftoff = %d: must be 0 (linear "
                  "tyre) or 1 (no tensile tyre force)", i[I_tyre_liftoff]);
        st = MODEL_ERROR;
    }
    return st;
}

ModelStatus model_initialize(ModelData *d, void *ctx)
{
    double *r = d->r, *s = d->w;
    (void)ctx;
    s[S_ZUS] = r[R_x0_t_def] + r[R_z_r];
    s[S_ZS] = s[S_ZUS] + r[R_x0_z_def];
    s[S_DZS] = r[R_x0_dz_s];
    s[S_DZUS] = r[R_x0_dz_us];
    s[S_FER] = r[R_x0_F_ER];
    s[S_ROAD] = r[R_z_r];
    s[S_UEFF] = r[R_u]; /* the field has settled to the initial duty */
    s[S_ZBW] = 0.0;
    s[S_YSP] = r[R_x0_z_def]; /* Spencer's internal spring k0 relaxed */
    return MODEL_OK;
}

/* Road height under the tire: the held input (road_input 0) or the road state (1). */
static double road(const ModelData *d, const double *s)
{
    return d->i[I_road_input] == 1 ? s[S_ROAD] : d->r[R_z_r];
}

/* Bouc-Wen rate with n = 2 (Spencer et al. 1997, eq 2): dz = -gamma |v| z |z| - beta v z^2
 * + A v, for the velocity v across the hysteretic element. */
static double bouc_wen(double z, double v, double A, double beta, double gamma)
{
    return -gamma * fabs(v) * z * fabs(z) - beta * v * z * z + A * v;
}

/* Damper force F_D and the rates of the damper's internal states (F_ER, u_eff, z_bw, y_sp);
 * *f_er is the force beyond Table 1's passive part k_0 z_def + c_0 dz_def. */
static double damper(const ModelData *d, const double *s, double z_def, double dz_def,
                     double *ds, double *f_er)
{
    const double *r = d->r;
    int lag_field = d->i[I_damper_lag] == LAG_FIELD;
    double u = lag_field ? s[S_UEFF] : r[R_u], f_ctrl, f_d;
    ds[S_UEFF] = lag_field ? (r[R_u] - s[S_UEFF]) / r[R_tau] : 0.0;
    ds[S_ZBW] = 0.0;
    ds[S_YSP] = 0.0;
    if (d->i[I_damper_model] == DM_SPENCER) {
        /* Spencer et al. 1997, eqs 3-6: F = c1 dy + k1 x, coefficients linear in the field. */
        double c0 = r[R_sp_c0a] + r[R_sp_c0b] * u, c1 = r[R_sp_c1a] + r[R_sp_c1b] * u;
        double alpha = r[R_sp_alpha_a] + r[R_sp_alpha_b] * u;
        double dy = (alpha * s[S_ZBW] + c0 * dz_def + r[R_sp_k0] * (z_def - s[S_YSP]))
                    / (c0 + c1);
        ds[S_YSP] = dy;
        ds[S_ZBW] = bouc_wen(s[S_ZBW], dz_def - dy, r[R_sp_A], r[R_sp_beta], r[R_sp_gamma]);
        ds[S_FER] = 0.0;
        f_d = c1 * dy + r[R_sp_k1] * z_def;
        *f_er = f_d - r[R_k_0] * z_def - r[R_c_0] * dz_def;
        return f_d;
    }
    if (d->i[I_damper_model] == DM_BOUC_WEN) {
        ds[S_ZBW] = bouc_wen(s[S_ZBW], dz_def, r[R_bw_A], r[R_bw_beta], r[R_bw_gamma]);
        f_ctrl = r[R_bw_alpha] * u * s[S_ZBW];
    } else {
        f_ctrl = r[R_f_c] * tanh(r[R_a_vel] * dz_def + r[R_a_disp] * z_def) * u; /* eqs 3, 5 */
    }
    f_d = r[R_k_0] * z_def + r[R_c_0] * dz_def;
    if (lag_field) {
        ds[S_FER] = 0.0;
        *f_er = f_ctrl;
        return f_d + f_ctrl;
    }
    ds[S_FER] = (f_ctrl - s[S_FER]) / r[R_tau]; /* eq 4 (eq 6) */
    *f_er = s[S_FER];
    return f_d + s[S_FER];
}

/* Tyre force on the unsprung mass, N (deviation from the static load): -k_t t_def, and with
 * lift-off never below -(m_s + m_us) g, which is a contact force of zero. */
static double tyre(const ModelData *d, double t_def)
{
    const double *r = d->r;
    double f = -r[R_k_t] * t_def, floor_ = -(r[R_m_s] + r[R_m_us]) * r[R_g];
    return d->i[I_tyre_liftoff] == 1 && f < floor_ ? floor_ : f;
}

/* Derivatives of the absolute state with U held; returns the damper force F_D and sets
 * *f_er (see damper). */
static double deriv(const ModelData *d, const double *s, double *ds, double *f_er)
{
    const double *r = d->r;
    double z_def = s[S_ZS] - s[S_ZUS], dz_def = s[S_DZS] - s[S_DZUS];
    double f_d = damper(d, s, z_def, dz_def, ds, f_er);
    ds[S_ZS] = s[S_DZS];
    ds[S_DZS] = (-r[R_k_s] * z_def - f_d) / r[R_m_s];
    ds[S_ZUS] = s[S_DZUS];
    ds[S_DZUS] = (r[R_k_s] * z_def + f_d + tyre(d, s[S_ZUS] - road(d, s))) / r[R_m_us];
    ds[S_ROAD] = d->i[I_road_input] == 1 ? r[R_dz_r] : 0.0;
    return f_d;
}

/* Sub-steps for the step h: at least n_substeps and h / max_substep, the damping rate on the
 * unsprung mass at |rate dt| <= 0.1, and for the hysteretic models enough that the stiff Bouc-Wen rate (slope about 2 (beta + gamma) |v| |z|) stays at
 * |slope dt| <= 0.25, well inside RK4's stability region. Bounded by MAX_SUBSTEPS. */
static int substeps(const ModelData *d, const double *s, double h)
{
    const double *r = d->r;
    double need = h / r[R_max_substep], visc;
    int n = d->i[I_n_substeps];
    /* the damping rate on the unsprung mass at |rate dt| <= 0.1: with the lag on the field
     * the tanh's slope f_c a_vel u acts at once, a stiff viscous term */
    visc = r[R_c_0] + (d->i[I_damper_lag] == LAG_FIELD && d->i[I_damper_model] == DM_TANH
                       ? r[R_f_c] * r[R_a_vel] * fabs(s[S_UEFF]) : 0.0);
    if (d->i[I_damper_model] == DM_SPENCER)
        visc = r[R_sp_c0a] + r[R_sp_c0b] * fabs(s[S_UEFF]);
    if (h * visc / r[R_m_us] / 0.1 > need) need = h * visc / r[R_m_us] / 0.1;
    if (d->i[I_damper_model] != DM_TANH) {
        int sp = d->i[I_damper_model] == DM_SPENCER;
        double A = sp ? r[R_sp_A] : r[R_bw_A];
        double bg = sp ? r[R_sp_beta] + r[R_sp_gamma] : r[R_bw_beta] + r[R_bw_gamma];
        double zmax = sqrt(A / bg), z = fabs(s[S_ZBW]) > zmax ? fabs(s[S_ZBW]) : zmax;
        double v = fabs(s[S_DZS] - s[S_DZUS]) + 0.1; /* m/s, margin for the step's change */
        double slope = 2.0 * (r[sp ? R_sp_beta : R_bw_beta] + fabs(r[sp ? R_sp_gamma
                                                                      : R_bw_gamma])) * v * z;
        if (h * slope / 0.25 > need) need = h * slope / 0.25;
    }
    if (need > (double)MAX_SUBSTEPS) need = MAX_SUBSTEPS;
    if (n > MAX_SUBSTEPS) n = MAX_SUBSTEPS; /* the validated limit, whatever the state holds */
    if (need > (double)n) n = (int)ceil(need - 1e-9);
    return n < 1 ? 1 : n;
}

ModelStatus model_step(ModelData *d, double t, double h, void *ctx)
{
    double *s = d->w;
    double k1[NS], k2[NS], k3[NS], k4[NS], tmp[NS], f_er;
    int n = substeps(d, s, h), j, k;
    double dt = h / n;
    for (j = 0; j < n; j++) {
        deriv(d, s, k1, &f_er);
        for (k = 0; k < NS; k++) tmp[k] = s[k] + 0.5 * dt * k1[k];
        deriv(d, tmp, k2, &f_er);
        for (k = 0; k < NS; k++) tmp[k] = s[k] + 0.5 * dt * k2[k];
        deriv(d, tmp, k3, &f_er);
        for (k = 0; k < NS; k++) tmp[k] = s[k] + dt * k3[k];
        deriv(d, tmp, k4, &f_er);
        for (k = 0; k < NS; k++) s[k] += dt / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k]);
    }
    for (k = 0; k < NS; k++) {
        if (!isfinite(s[k])) {
            model_log(ctx, MODEL_ERROR, "state diverged (non-finite) in the step to t=%.17g",
                      t + h);
            return MODEL_ERROR;
        }
    }
    return MODEL_OK;
}

ModelStatus model_outputs(ModelData *d, void *ctx)
{
    double *r = d->r;
    const double *s = d->w;
    double ds[NS], f_er;
    int64_t k;
    (void)ctx;
    r[R_F_D] = deriv(d, s, ds, &f_er);
    r[R_z_s] = s[S_ZS];
    r[R_z_us] = s[S_ZUS];
    r[R_z_def] = s[S_ZS] - s[S_ZUS];
    r[R_dz_s] = s[S_DZS];
    r[R_dz_us] = s[S_DZUS];
    r[R_dz_def] = s[S_DZS] - s[S_DZUS];
    r[R_t_def] = s[S_ZUS] - road(d, s);
    r[R_F_ER] = f_er;
    r[R_F_tyre] = tyre(d, r[R_t_def]);
    r[R_u_eff] = d->i[I_damper_lag] == LAG_FIELD ? s[S_UEFF] : r[R_u];
    r[R_acc_s_clean] = ds[S_DZS];
    r[R_acc_us_clean] = ds[S_DZUS];
    if (r[R_noise_dt] > 0.0) {
        k = cosim_counter(d->time, r[R_noise_dt]);
        r[R_acc_s] = ds[S_DZS] + r[R_noise_std_s] * cosim_gauss(cosim_key(d->i[I_noise_seed], 0, k));
        r[R_acc_us] = ds[S_DZUS]
                      + r[R_noise_std_us] * cosim_gauss(cosim_key(d->i[I_noise_seed], 1, k));
    } else {
        r[R_acc_s] = ds[S_DZS];
        r[R_acc_us] = ds[S_DZUS];
    }
    return MODEL_OK;
}
