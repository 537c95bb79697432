/* QoVPlant: nonlinear quarter-of-vehicle with the ER damper, eqs (1)-(6).
 * Work area: absolute state s = [z_s, dz_s, z_us, dz_us, F_ER, z_road]. U is held over a step;
 * the road is z_r held (road_input 0) or the state z_road integrated from dz_r held (1). */
#include "model.h"
#include "numerics.h"

enum { S_ZS = 0, S_DZS = 1, S_ZUS = 2, S_DZUS = 3, S_FER = 4, S_ROAD = 5, NS = 6 };

ModelStatus model_validate(const ModelData *d, void *ctx)
{
    const double *r = d->r;
    ModelStatus st = MODEL_OK;
#define POS(name) MODEL_POS(ctx, st, r, name)
#define NONNEG(name) MODEL_NONNEG(ctx, st, r, name)
    POS(m_s); POS(m_us); POS(k_s); POS(k_t); POS(tau); POS(noise_dt);
    NONNEG(k_0); NONNEG(c_0); NONNEG(f_c); NONNEG(noise_std_s); NONNEG(noise_std_us);
    POS(max_substep);
#undef POS
#undef NONNEG
    if (d->i[I_n_substeps] < 1 || d->i[I_n_substeps] > 100000) {
        model_log(ctx, MODEL_ERROR, "invalid parameter n_substeps = %d: must be in [1, 100000]",
                  d->i[I_n_substeps]);
        st = MODEL_ERROR;
    }
    if (d->i[I_road_input] != 0 && d->i[I_road_input] != 1) {
        model_log(ctx, MODEL_ERROR, "invalid parameter road_input = %d: must be 0 (z_r held) "
                  "or 1 (integrate dz_r)", d->i[I_road_input]);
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
    return MODEL_OK;
}

/* Road height under the tire: the held input (road_input 0) or the road state (1). */
static double road(const ModelData *d, const double *s)
{
    return d->i[I_road_input] == 1 ? s[S_ROAD] : d->r[R_z_r];
}

/* Derivatives of the absolute state with U held; the road height is s[S_ROAD] (mode 1,
 * rate dz_r) or the held z_r (mode 0, rate 0). */
static void deriv(const ModelData *d, const double *s, double *ds)
{
    const double *r = d->r;
    double z_def = s[S_ZS] - s[S_ZUS], dz_def = s[S_DZS] - s[S_DZUS];
    double f_d = r[R_k_0] * z_def + r[R_c_0] * dz_def + s[S_FER];
    double f_nl = r[R_f_c] * tanh(r[R_a_vel] * dz_def + r[R_a_disp] * z_def);
    int integrate = d->i[I_road_input] == 1;
    ds[S_ZS] = s[S_DZS];
    ds[S_DZS] = (-r[R_k_s] * z_def - f_d) / r[R_m_s];
    ds[S_ZUS] = s[S_DZUS];
    ds[S_DZUS] = (r[R_k_s] * z_def + f_d - r[R_k_t] * (s[S_ZUS] - road(d, s))) / r[R_m_us];
    ds[S_FER] = (f_nl * r[R_u] - s[S_FER]) / r[R_tau];
    ds[S_ROAD] = integrate ? r[R_dz_r] : 0.0;
}

ModelStatus model_step(ModelData *d, double t, double h, void *ctx)
{
    const double *r = d->r;
    double *s = d->w;
    double k1[NS], k2[NS], k3[NS], k4[NS], tmp[NS];
    int n = d->i[I_n_substeps], j, k;
    double dt, need = h / r[R_max_substep];
    if (need > 1e6) need = 1e6; /* a sane bound for absurd steps or sub-step limits */
    if (n > 100000) n = 100000; /* the validated limit of n_substeps, whatever the state */
    if (need > (double)n) n = (int)ceil(need - 1e-9);
    if (n < 1) n = 1;
    dt = h / n;
    for (j = 0; j < n; j++) {
        deriv(d, s, k1);
        for (k = 0; k < NS; k++) tmp[k] = s[k] + 0.5 * dt * k1[k];
        deriv(d, tmp, k2);
        for (k = 0; k < NS; k++) tmp[k] = s[k] + 0.5 * dt * k2[k];
        deriv(d, tmp, k3);
        for (k = 0; k < NS; k++) tmp[k] = s[k] + dt * k3[k];
        deriv(d, tmp, k4);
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
    double ds[NS];
    int64_t k;
    (void)ctx;
    deriv(d, s, ds);
    r[R_z_s] = s[S_ZS];
    r[R_z_us] = s[S_ZUS];
    r[R_z_def] = s[S_ZS] - s[S_ZUS];
    r[R_dz_s] = s[S_DZS];
    r[R_dz_us] = s[S_DZUS];
    r[R_dz_def] = s[S_DZS] - s[S_DZUS];
    r[R_t_def] = s[S_ZUS] - road(d, s);
    r[R_F_ER] = s[S_FER];
    r[R_F_D] = r[R_k_0] * r[R_z_def] + r[R_c_0] * r[R_dz_def] + s[S_FER];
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
