/*
 * The ER damper and the tyre, as QoVPlant and FullVehiclePlant share them: the paper's damper
 * (eqs 2-6) and the rig's realism options (Bouc-Wen and Spencer's modified Bouc-Wen
 * hysteresis, the time constant on the force or on the field, a tyre that cannot pull).
 * Header-only, no state: each model keeps the damper's internal states in its own work area
 * and fills an ErDamper from its parameters (the same names in both models: k_0, c_0, ...).
 *
 * Internal states of one damper, contiguous in this order (ER_NS of them):
 *   F_ER  the controllable force of eq 4 (damper_lag 0, tanh or Bouc-Wen),
 *   u_eff the lagged duty (damper_lag 1),
 *   z_bw  the Bouc-Wen hysteretic variable (damper_model 1, 2),
 *   y_sp  the internal displacement of Spencer's model (damper_model 2).
 */
#ifndef COSIM_ER_DAMPER_H
#define COSIM_ER_DAMPER_H

#include <math.h>
#include <stddef.h>

#include "model.h"
#include "numerics.h"

enum { ER_TANH = 0, ER_BOUC_WEN = 1, ER_SPENCER = 2 };
enum { ER_LAG_FORCE = 0, ER_LAG_FIELD = 1 };
enum { ER_FER = 0, ER_UEFF = 1, ER_ZBW = 2, ER_YSP = 3, ER_NS = 4 };

/* Most RK4 sub-steps one communication step may take (a bound on the work of one call). */
#define ER_MAX_SUBSTEPS 100000

/* The damper's parameters (the models' variables of the same names). */
typedef struct {
    double k_0, c_0, a_vel, a_disp, f_c, tau;
    double bw_alpha, bw_A, bw_beta, bw_gamma;
    double sp_c0a, sp_c0b, sp_k0, sp_c1a, sp_c1b, sp_k1, sp_alpha_a, sp_alpha_b;
    double sp_A, sp_beta, sp_gamma;
    int model, lag; /* damper_model (ER_TANH ...), damper_lag (ER_LAG_...) */
} ErDamper;

/* The ErDamper of a model whose variables.h declares the damper's parameters by these names
 * (R_k_0 ... R_sp_gamma, I_damper_model, I_damper_lag). */
#define ER_DAMPER_OF(d)                                                                   \
    {                                                                                     \
        .k_0 = (d)->r[R_k_0], .c_0 = (d)->r[R_c_0], .a_vel = (d)->r[R_a_vel],             \
        .a_disp = (d)->r[R_a_disp], .f_c = (d)->r[R_f_c], .tau = (d)->r[R_tau],           \
        .bw_alpha = (d)->r[R_bw_alpha], .bw_A = (d)->r[R_bw_A],                           \
        .bw_beta = (d)->r[R_bw_beta], .bw_gamma = (d)->r[R_bw_gamma],                     \
        .sp_c0a = (d)->r[R_sp_c0a], .sp_c0b = (d)->r[R_sp_c0b], .sp_k0 = (d)->r[R_sp_k0], \
        .sp_c1a = (d)->r[R_sp_c1a], .sp_c1b = (d)->r[R_sp_c1b], .sp_k1 = (d)->r[R_sp_k1], \
        .sp_alpha_a = (d)->r[R_sp_alpha_a], .sp_alpha_b = (d)->r[R_sp_alpha_b],           \
        .sp_A = (d)->r[R_sp_A], .sp_beta = (d)->r[R_sp_beta],                             \
        .sp_gamma = (d)->r[R_sp_gamma], .model = (d)->i[I_damper_model],                  \
        .lag = (d)->i[I_damper_lag]                                                       \
    }

/* Check the damper's parameters and the tyre switch (fmi2ExitInitializationMode); log each
 * wrong one by name and set *st to MODEL_ERROR. */
static inline void er_validate(void *ctx, ModelStatus *st, const ErDamper *p, int liftoff)
{
    /* The sign rules of the Real parameters, in the order they are reported. */
#define ER_LIMIT(name, rule) { #name, offsetof(ErDamper, name), rule }
    enum { ER_NONNEG = 0, ER_POS = 1 };
    static const struct { const char *name; size_t at; int rule; } limits[] = {
        ER_LIMIT(tau, ER_POS),
        ER_LIMIT(k_0, ER_NONNEG),
        ER_LIMIT(c_0, ER_NONNEG),
        ER_LIMIT(f_c, ER_NONNEG),
        ER_LIMIT(bw_alpha, ER_NONNEG),
        ER_LIMIT(bw_A, ER_POS),
        ER_LIMIT(bw_beta, ER_NONNEG),
        ER_LIMIT(sp_c0a, ER_NONNEG),
        ER_LIMIT(sp_c0b, ER_NONNEG),
        ER_LIMIT(sp_k0, ER_NONNEG),
        ER_LIMIT(sp_c1a, ER_POS),
        ER_LIMIT(sp_c1b, ER_NONNEG),
        ER_LIMIT(sp_k1, ER_NONNEG),
        ER_LIMIT(sp_alpha_a, ER_NONNEG),
        ER_LIMIT(sp_alpha_b, ER_NONNEG),
        ER_LIMIT(sp_A, ER_POS),
        ER_LIMIT(sp_beta, ER_NONNEG),
    };
#undef ER_LIMIT
    size_t k;
    for (k = 0; k < sizeof limits / sizeof limits[0]; k++) {
        double v = *(const double *)(const void *)((const char *)p + limits[k].at);
        model_require(ctx, st, limits[k].rule == ER_POS ? v > 0.0 : v >= 0.0, limits[k].name, v,
                      limits[k].rule == ER_POS ? "> 0" : ">= 0");
    }
    /* Bouc-Wen with n = 2 stays bounded for beta + gamma > 0 and |gamma| <= beta. */
    model_require(ctx, st, p->bw_beta + p->bw_gamma > 0.0 && fabs(p->bw_gamma) <= p->bw_beta,
                  "bw_gamma", p->bw_gamma,
                  "in [-bw_beta, bw_beta] with bw_beta + bw_gamma > 0 (bounded hysteresis)");
    model_require(ctx, st, p->sp_beta + p->sp_gamma > 0.0 && fabs(p->sp_gamma) <= p->sp_beta,
                  "sp_gamma", p->sp_gamma,
                  "in [-sp_beta, sp_beta] with sp_beta + sp_gamma > 0 (bounded hysteresis)");
    if (p->model < ER_TANH || p->model > ER_SPENCER) {
        model_log(ctx, MODEL_ERROR, "invalid parameter damper_model = %d: must be 0 (tanh, "
                  "eqs 3-6), 1 (Bouc-Wen) or 2 (Spencer's modified Bouc-Wen)", p->model);
        *st = MODEL_ERROR;
    }
    if (p->lag != ER_LAG_FORCE && p->lag != ER_LAG_FIELD) {
        model_log(ctx, MODEL_ERROR, "invalid parameter damper_lag = %d: must be 0 (lag on the "
                  "force, eq 4) or 1 (lag on the field: the duty)", p->lag);
        *st = MODEL_ERROR;
    } else if (p->model == ER_SPENCER && p->lag != ER_LAG_FIELD) {
        model_log(ctx, MODEL_ERROR, "invalid parameter damper_lag = %d: Spencer's model lags "
                  "the field (its first-order filter on the command), so damper_lag must be 1",
                  p->lag);
        *st = MODEL_ERROR;
    }
    model_require_int(ctx, st, liftoff == 0 || liftoff == 1, "tyre_liftoff", liftoff,
                      "0 (linear tyre) or 1 (no tensile tyre force)");
}

/* The integration settings both plants share: the RK4 sub-step count within its bound and
 * the road input mode (0: z_r held over the step, 1: dz_r integrated). */
static inline void er_validate_integration(void *ctx, ModelStatus *st, int n_substeps,
                                           int road_input)
{
    model_require_in(ctx, st, "n_substeps", n_substeps, 1, ER_MAX_SUBSTEPS);
    model_require_int(ctx, st, road_input == 0 || road_input == 1, "road_input", road_input,
                      "0 (z_r held) or 1 (integrate dz_r)");
}

/* The checks of what both plants (QoVPlant, FullVehiclePlant) declare by the same names, in this
 * order: the suspension and tyre stiffness, the sensor noise, the sub-step and gravity, then the
 * damper, the tyre switch and the integration settings. d is the model's ModelData, st its
 * ModelStatus variable. */
#define ER_VALIDATE_PLANT(ctx, st, d)                                                          \
    do {                                                                                       \
        const ErDamper er_damper_ = ER_DAMPER_OF(d);                                           \
        MODEL_POS(ctx, st, (d)->r, k_s);                                                       \
        MODEL_POS(ctx, st, (d)->r, k_t);                                                       \
        MODEL_POS(ctx, st, (d)->r, noise_dt);                                                  \
        MODEL_NONNEG(ctx, st, (d)->r, noise_std_s);                                            \
        MODEL_NONNEG(ctx, st, (d)->r, noise_std_us);                                           \
        MODEL_POS(ctx, st, (d)->r, max_substep);                                               \
        MODEL_POS(ctx, st, (d)->r, g);                                                         \
        er_validate((ctx), &(st), &er_damper_, (d)->i[I_tyre_liftoff]);                        \
        er_validate_integration((ctx), &(st), (d)->i[I_n_substeps], (d)->i[I_road_input]);     \
    } while (0)

/* Bouc-Wen rate with n = 2 (Spencer et al. 1997, eq 2): dz = -gamma |v| z |z| - beta v z^2
 * + A v, for the velocity v across the hysteretic element. */
static inline double er_bouc_wen(double z, double v, double A, double beta, double gamma)
{
    return -gamma * fabs(v) * z * fabs(z) - beta * v * z * z + A * v;
}

/* The controllable force of the paper's damper, f_c tanh(a_vel dz_def + a_disp z_def) u
 * (eqs 3, 5): the target of F_ER's lag (eq 4). */
static inline double er_tanh_force(const ErDamper *p, double z_def, double dz_def, double u)
{
    return p->f_c * cosim_tanh(p->a_vel * dz_def + p->a_disp * z_def) * u;
}

/* Damper force F_D at deflection z_def, dz_def with the duty u held, from the internal states
 * x[ER_NS]; their rates go to dx[ER_NS] and *f_er is the force beyond Table 1's passive part
 * k_0 z_def + c_0 dz_def. */
static inline double er_force(const ErDamper *p, const double *x, double u, double z_def,
                              double dz_def, double *dx, double *f_er)
{
    int lag_field = p->lag == ER_LAG_FIELD;
    double ue = lag_field ? x[ER_UEFF] : u, f_ctrl, f_d;
    dx[ER_UEFF] = lag_field ? (u - x[ER_UEFF]) / p->tau : 0.0;
    dx[ER_ZBW] = 0.0;
    dx[ER_YSP] = 0.0;
    if (p->model == ER_SPENCER) {
        /* Spencer et al. 1997, eqs 3-6: F = c1 dy + k1 x, coefficients linear in the field. */
        double c0 = p->sp_c0a + p->sp_c0b * ue, c1 = p->sp_c1a + p->sp_c1b * ue;
        double alpha = p->sp_alpha_a + p->sp_alpha_b * ue;
        double dy = (alpha * x[ER_ZBW] + c0 * dz_def + p->sp_k0 * (z_def - x[ER_YSP]))
                    / (c0 + c1);
        dx[ER_YSP] = dy;
        dx[ER_ZBW] = er_bouc_wen(x[ER_ZBW], dz_def - dy, p->sp_A, p->sp_beta, p->sp_gamma);
        dx[ER_FER] = 0.0;
        f_d = c1 * dy + p->sp_k1 * z_def;
        *f_er = f_d - p->k_0 * z_def - p->c_0 * dz_def;
        return f_d;
    }
    if (p->model == ER_BOUC_WEN) {
        dx[ER_ZBW] = er_bouc_wen(x[ER_ZBW], dz_def, p->bw_A, p->bw_beta, p->bw_gamma);
        f_ctrl = p->bw_alpha * ue * x[ER_ZBW];
    } else {
        f_ctrl = er_tanh_force(p, z_def, dz_def, ue);
    }
    f_d = p->k_0 * z_def + p->c_0 * dz_def;
    if (lag_field) {
        dx[ER_FER] = 0.0;
        *f_er = f_ctrl;
        return f_d + f_ctrl;
    }
    dx[ER_FER] = (f_ctrl - x[ER_FER]) / p->tau; /* eq 4 (eq 6) */
    *f_er = x[ER_FER];
    return f_d + x[ER_FER];
}

/* The duty the damper sees: the lagged duty with damper_lag 1, else u. */
static inline double er_duty(const ErDamper *p, const double *x, double u)
{
    return p->lag == ER_LAG_FIELD ? x[ER_UEFF] : u;
}

/* Initial internal states: the field settled to the duty u, no hysteresis, Spencer's internal
 * spring relaxed at the deflection z_def. */
static inline void er_initialize(double *x, double f_er0, double u, double z_def)
{
    x[ER_FER] = f_er0;
    x[ER_UEFF] = u;
    x[ER_ZBW] = 0.0;
    x[ER_YSP] = z_def;
}

/* Tyre force on the unsprung mass, N (deviation from the static load): -k_t t_def, and with
 * lift-off never below -load, the static load, which is a contact force of zero. */
static inline double er_tyre(double k_t, double t_def, double load, int liftoff)
{
    double f = -k_t * t_def, floor_ = -load;
    return liftoff == 1 && f < floor_ ? floor_ : f;
}

/* Sub-steps one damper asks for over the step h, beside the need given: the damping rate on
 * the unsprung mass m_us at |rate dt| <= 0.1 and, for the hysteretic models, the stiff
 * Bouc-Wen rate (slope about 2 (beta + gamma) |v| |z|) at |slope dt| <= 0.25, well inside
 * RK4's stability region. */
static inline double er_substep_need(const ErDamper *p, const double *x, double m_us,
                                     double dz_def, double h, double need)
{
    /* with the lag on the field the tanh's slope f_c a_vel u acts at once, a stiff viscous
     * term */
    double visc = p->c_0 + (p->lag == ER_LAG_FIELD && p->model == ER_TANH
                            ? p->f_c * p->a_vel * fabs(x[ER_UEFF]) : 0.0);
    if (p->model == ER_SPENCER) visc = p->sp_c0a + p->sp_c0b * fabs(x[ER_UEFF]);
    if (h * visc / m_us / 0.1 > need) need = h * visc / m_us / 0.1;
    if (p->model != ER_TANH) {
        int sp = p->model == ER_SPENCER;
        double A = sp ? p->sp_A : p->bw_A;
        double bg = sp ? p->sp_beta + p->sp_gamma : p->bw_beta + p->bw_gamma;
        double zmax = sqrt(A / bg), z = fabs(x[ER_ZBW]) > zmax ? fabs(x[ER_ZBW]) : zmax;
        double v = fabs(dz_def) + 0.1; /* m/s, margin for the step's change */
        double slope = 2.0 * ((sp ? p->sp_beta : p->bw_beta)
                              + fabs(sp ? p->sp_gamma : p->bw_gamma)) * v * z;
        if (h * slope / 0.25 > need) need = h * slope / 0.25;
    }
    return need;
}

/* The sub-step count for a need: at least n_min, at most ER_MAX_SUBSTEPS. */
static inline int er_substeps(double need, int n_min)
{
    int n = n_min;
    if (need > (double)ER_MAX_SUBSTEPS) need = ER_MAX_SUBSTEPS;
    if (n > ER_MAX_SUBSTEPS) n = ER_MAX_SUBSTEPS; /* the validated limit, whatever the state holds */
    if (need > (double)n) n = (int)ceil(need - 1e-9);
    return n < 1 ? 1 : n;
}

#endif
