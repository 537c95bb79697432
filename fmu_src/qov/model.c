/* QoVPlant: nonlinear quarter-of-vehicle with the ER damper, eqs (1)-(6), and the rig's
 * realism options (damper model, where its lag acts, tyre lift-off), whose equations live in
 * shared/er_damper.h (FullVehiclePlant has the same dampers and tyres).
 * Work area: absolute state s = [z_s, dz_s, z_us, dz_us, z_road, F_ER, u_eff, z_bw, y_sp].
 * U is held over a step, scaled by the thermal fade 1 - fade min(t / fade_time, 1) at the step's
 * start (the controllable force falls with it); the road is z_r held (road_input 0) or the
 * state z_road integrated
 * from dz_r held (1). The last four are the damper's internal states (er_damper.h): u_eff the
 * lagged duty (damper_lag 1), z_bw the Bouc-Wen hysteretic variable and y_sp the internal
 * displacement of Spencer's model (damper_model 1, 2). */
#include "model.h"
#include "numerics.h"
#include "er_damper.h"

enum { S_ZS = 0, S_DZS = 1, S_ZUS = 2, S_DZUS = 3, S_ROAD = 4, S_DAMPER = 5, NS = 9 };

ModelStatus model_validate(const ModelData *d, void *ctx)
{
    const double *r = d->r;
    const int *i = d->i;
    ModelStatus st = MODEL_OK;
    ErDamper p = ER_DAMPER_OF(d);
#define POS(name) MODEL_POS(ctx, st, r, name)
#define NONNEG(name) MODEL_NONNEG(ctx, st, r, name)
    POS(m_s); POS(m_us); POS(k_s); POS(k_t); POS(noise_dt);
    NONNEG(noise_std_s); NONNEG(noise_std_us);
    POS(max_substep); POS(g);
#undef POS
#undef NONNEG
    er_validate(ctx, &st, &p, i[I_tyre_liftoff]);
    er_validate_integration(ctx, &st, i[I_n_substeps], i[I_road_input]);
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
    s[S_ROAD] = r[R_z_r];
    /* the field has settled to the initial duty, Spencer's internal spring k0 relaxed */
    er_initialize(s + S_DAMPER, r[R_x0_F_ER], r[R_u], r[R_x0_z_def]);
    return MODEL_OK;
}

/* Road height under the tire: the held input (road_input 0) or the road state (1). */
static double road(const ModelData *d, const double *s)
{
    return d->i[I_road_input] == 1 ? s[S_ROAD] : d->r[R_z_r];
}

/* Tyre force on the unsprung mass (er_tyre): the static load is (m_s + m_us) g. */
static double tyre(const ModelData *d, double t_def)
{
    const double *r = d->r;
    return er_tyre(r[R_k_t], t_def, (r[R_m_s] + r[R_m_us]) * r[R_g], d->i[I_tyre_liftoff]);
}

/* The duty the damper's field sees at time t: U times what the thermal fade leaves of it. */
static double faded_duty(const ModelData *d, double t)
{
    const double *r = d->r;
    double x = t / r[R_fade_time];
    return r[R_u] * (1.0 - r[R_fade] * (x < 0.0 ? 0.0 : (x > 1.0 ? 1.0 : x)));
}

/* Derivatives of the absolute state with the duty u held; returns the damper force F_D and
 * sets *f_er (see er_force). */
static double deriv(const ModelData *d, const ErDamper *p, const double *s, double u,
                    double *ds, double *f_er)
{
    const double *r = d->r;
    double z_def = s[S_ZS] - s[S_ZUS], dz_def = s[S_DZS] - s[S_DZUS];
    double f_d = er_force(p, s + S_DAMPER, u, z_def, dz_def, ds + S_DAMPER, f_er);
    ds[S_ZS] = s[S_DZS];
    ds[S_DZS] = (-r[R_k_s] * z_def - f_d) / r[R_m_s];
    ds[S_ZUS] = s[S_DZUS];
    ds[S_DZUS] = (r[R_k_s] * z_def + f_d + tyre(d, s[S_ZUS] - road(d, s))) / r[R_m_us];
    ds[S_ROAD] = d->i[I_road_input] == 1 ? r[R_dz_r] : 0.0;
    return f_d;
}

/* Sub-steps for the step h: at least n_substeps and h / max_substep, and what the damper asks
 * for (er_substep_need), at most ER_MAX_SUBSTEPS. */
static int substeps(const ModelData *d, const ErDamper *p, const double *s, double h)
{
    double need = er_substep_need(p, s + S_DAMPER, d->r[R_m_us], s[S_DZS] - s[S_DZUS], h,
                                  h / d->r[R_max_substep]);
    return er_substeps(need, d->i[I_n_substeps]);
}

ModelStatus model_step(ModelData *d, double t, double h, void *ctx)
{
    double *s = d->w;
    double k1[NS], k2[NS], k3[NS], k4[NS], tmp[NS], f_er;
    ErDamper p = ER_DAMPER_OF(d);
    int n = substeps(d, &p, s, h), j, k;
    double dt = h / n, u = faded_duty(d, t);
    for (j = 0; j < n; j++) {
        deriv(d, &p, s, u, k1, &f_er);
        for (k = 0; k < NS; k++) tmp[k] = s[k] + 0.5 * dt * k1[k];
        deriv(d, &p, tmp, u, k2, &f_er);
        for (k = 0; k < NS; k++) tmp[k] = s[k] + 0.5 * dt * k2[k];
        deriv(d, &p, tmp, u, k3, &f_er);
        for (k = 0; k < NS; k++) tmp[k] = s[k] + dt * k3[k];
        deriv(d, &p, tmp, u, k4, &f_er);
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
    ErDamper p = ER_DAMPER_OF(d);
    int64_t k;
    (void)ctx;
    r[R_F_D] = deriv(d, &p, s, faded_duty(d, d->time), ds, &f_er);
    r[R_z_s] = s[S_ZS];
    r[R_z_us] = s[S_ZUS];
    r[R_z_def] = s[S_ZS] - s[S_ZUS];
    r[R_dz_s] = s[S_DZS];
    r[R_dz_us] = s[S_DZUS];
    r[R_dz_def] = s[S_DZS] - s[S_DZUS];
    r[R_t_def] = s[S_ZUS] - road(d, s);
    r[R_F_ER] = f_er;
    r[R_F_tyre] = tyre(d, r[R_t_def]);
    r[R_u_eff] = er_duty(&p, s + S_DAMPER, faded_duty(d, d->time));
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
