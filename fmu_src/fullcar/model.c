/* FullVehiclePlant: the 7-DOF vertical full vehicle (body heave, pitch, roll; four wheels) with
 * four ER dampers whose equations are QoVPlant's (shared/er_damper.h).
 * Work area: the body [z_b, dz_b, theta, dtheta, phi, dphi], then per corner (fl, fr, rl, rr)
 * [z_us, dz_us, z_road, F_ER, u_eff, z_bw, y_sp]: absolute wheel position and velocity, the
 * road state (road_input 1) and the damper's internal states (er_damper.h). Axes ISO 8855:
 * the body point above corner i, at (x_i, y_i) from the centre of gravity, is at
 * z_b - x_i theta + y_i phi (small angles). */
#include "model.h"
#include "numerics.h"
#include "er_damper.h"

enum { B_Z = 0, B_DZ = 1, B_TH = 2, B_DTH = 3, B_PH = 4, B_DPH = 5, NB = 6 };
enum { C_ZUS = 0, C_DZUS = 1, C_ROAD = 2, C_DAMPER = 3, NC = 3 + ER_NS };
enum { NCORNER = 4, NS = NB + NCORNER * NC };

/* Per-corner variables, in corner order fl, fr, rl, rr. */
static const int R_M_S[NCORNER] = { R_m_s_fl, R_m_s_fr, R_m_s_rl, R_m_s_rr };
static const int R_M_US[NCORNER] = { R_m_us_fl, R_m_us_fr, R_m_us_rl, R_m_us_rr };
static const int R_Z_R[NCORNER] = { R_z_r_fl, R_z_r_fr, R_z_r_rl, R_z_r_rr };
static const int R_DZ_R[NCORNER] = { R_dz_r_fl, R_dz_r_fr, R_dz_r_rl, R_dz_r_rr };
static const int R_U[NCORNER] = { R_u_fl, R_u_fr, R_u_rl, R_u_rr };
static const char *const CORNER[NCORNER] = { "fl", "fr", "rl", "rr" };

/* Where the corners are, from the parameters: x_i, y_i from the centre of gravity, the body
 * mass and the inverse inertias. */
typedef struct {
    double x[NCORNER], y[NCORNER], mass, inv_m, inv_ixx, inv_iyy;
} Geometry;

static Geometry geometry(const ModelData *d)
{
    const double *r = d->r;
    Geometry g;
    double m[NCORNER], a, ycg;
    int c;
    g.mass = 0.0;
    for (c = 0; c < NCORNER; c++) {
        m[c] = r[R_M_S[c]];
        g.mass += m[c];
    }
    /* the static loads place the centre of gravity: a behind the front axle, ycg left */
    a = r[R_wheelbase] * (m[2] + m[3]) / g.mass;
    ycg = 0.5 * r[R_track] * (m[0] + m[2] - m[1] - m[3]) / g.mass;
    for (c = 0; c < NCORNER; c++) {
        g.x[c] = c < 2 ? a : a - r[R_wheelbase];
        g.y[c] = (c % 2 == 0 ? 0.5 : -0.5) * r[R_track] - ycg;
    }
    g.inv_m = 1.0 / g.mass;
    g.inv_ixx = 1.0 / r[R_I_xx];
    g.inv_iyy = 1.0 / r[R_I_yy];
    return g;
}

ModelStatus model_validate(const ModelData *d, void *ctx)
{
    const double *r = d->r;
    ModelStatus st = MODEL_OK;
    int c;
    for (c = 0; c < NCORNER; c++) {
        if (!(r[R_M_S[c]] > 0.0)) {
            model_log(ctx, MODEL_ERROR, "invalid parameter m_s_%s = %g: must be > 0 (the "
                      "sprung mass the %s corner carries)", CORNER[c], r[R_M_S[c]], CORNER[c]);
            st = MODEL_ERROR;
        }
        if (!(r[R_M_US[c]] > 0.0)) {
            model_log(ctx, MODEL_ERROR, "invalid parameter m_us_%s = %g: must be > 0",
                      CORNER[c], r[R_M_US[c]]);
            st = MODEL_ERROR;
        }
    }
    MODEL_POS(ctx, st, r, wheelbase);
    MODEL_POS(ctx, st, r, track);
    MODEL_POS(ctx, st, r, I_xx);
    MODEL_POS(ctx, st, r, I_yy);
    ER_VALIDATE_PLANT(ctx, st, d);
    return st;
}

/* The body at rest on the least-squares plane z = z_b - x theta + y phi through the road
 * heights zr under the corners (exact, 0, on a level road). Leaves the body at 0 when the
 * geometry is degenerate (it runs before validation too). */
static void rest_plane(const Geometry *g, const double *zr, double *body)
{
    double n[3][4] = { { 0.0 } }, f;
    int c, j, k, col;
    for (c = 0; c < NCORNER; c++) {
        double row[3] = { 1.0, -g->x[c], g->y[c] };
        for (j = 0; j < 3; j++) {
            for (k = 0; k < 3; k++) n[j][k] += row[j] * row[k];
            n[j][3] += row[j] * zr[c];
        }
    }
    for (col = 0; col < 3; col++) { /* Gauss-Jordan on the 3x3 normal equations */
        if (!(fabs(n[col][col]) > 1e-300) || !isfinite(n[col][col])) return;
        for (j = 0; j < 3; j++) {
            if (j == col) continue;
            f = n[j][col] / n[col][col];
            for (k = col; k < 4; k++) n[j][k] -= f * n[col][k];
        }
    }
    body[B_Z] = n[0][3] / n[0][0];
    body[B_TH] = n[1][3] / n[1][1];
    body[B_PH] = n[2][3] / n[2][2];
}

ModelStatus model_initialize(ModelData *d, void *ctx)
{
    double *r = d->r, *s = d->w, zr[NCORNER];
    Geometry g = geometry(d);
    int c, k;
    (void)ctx;
    for (k = 0; k < NS; k++) s[k] = 0.0;
    for (c = 0; c < NCORNER; c++) zr[c] = r[R_Z_R[c]];
    rest_plane(&g, zr, s);
    for (c = 0; c < NCORNER; c++) {
        double *w = s + NB + NC * c;
        double z_def = s[B_Z] - g.x[c] * s[B_TH] + g.y[c] * s[B_PH] - zr[c];
        w[C_ZUS] = zr[c];
        w[C_ROAD] = zr[c];
        if (!isfinite(z_def)) z_def = 0.0;
        er_initialize(w + C_DAMPER, 0.0, r[R_U[c]], z_def);
    }
    return MODEL_OK;
}

/* What the derivatives yield beside the rates: per corner the damper force, F_ER, the
 * deflection and its rate, the tyre deflection and force, and the body's accelerations. */
typedef struct {
    double f_d[NCORNER], f_er[NCORNER], z_def[NCORNER], dz_def[NCORNER], t_def[NCORNER];
    double f_tyre[NCORNER], acc_s[NCORNER];
} Forces;

/* Derivatives of the absolute state with the inputs held. */
static void deriv(const ModelData *d, const ErDamper *p, const Geometry *g, const double *s,
                  double *ds, Forces *out)
{
    const double *r = d->r;
    double sum_f = 0.0, sum_mx = 0.0, sum_my = 0.0;
    int c, road1 = d->i[I_road_input] == 1;
    for (c = 0; c < NCORNER; c++) {
        const double *w = s + NB + NC * c;
        double *dw = ds + NB + NC * c;
        double z_s = s[B_Z] - g->x[c] * s[B_TH] + g->y[c] * s[B_PH];
        double dz_s = s[B_DZ] - g->x[c] * s[B_DTH] + g->y[c] * s[B_DPH];
        double z_def = z_s - w[C_ZUS], dz_def = dz_s - w[C_DZUS];
        double f_d = er_force(p, w + C_DAMPER, r[R_U[c]], z_def, dz_def, dw + C_DAMPER,
                              &out->f_er[c]);
        double f_body = -r[R_k_s] * z_def - f_d; /* the suspension's force on the body, up */
        double t_def = w[C_ZUS] - (road1 ? w[C_ROAD] : r[R_Z_R[c]]);
        double f_t = er_tyre(r[R_k_t], t_def, (r[R_M_S[c]] + r[R_M_US[c]]) * r[R_g],
                             d->i[I_tyre_liftoff]);
        dw[C_ZUS] = w[C_DZUS];
        dw[C_DZUS] = (-f_body + f_t) / r[R_M_US[c]];
        dw[C_ROAD] = road1 ? r[R_DZ_R[c]] : 0.0;
        sum_f += f_body;
        sum_mx -= g->x[c] * f_body; /* pitch moment about the lateral axis */
        sum_my += g->y[c] * f_body; /* roll moment about the longitudinal axis */
        out->f_d[c] = f_d;
        out->z_def[c] = z_def;
        out->dz_def[c] = dz_def;
        out->t_def[c] = t_def;
        out->f_tyre[c] = f_t;
    }
    ds[B_Z] = s[B_DZ];
    ds[B_DZ] = sum_f * g->inv_m;
    ds[B_TH] = s[B_DTH];
    ds[B_DTH] = sum_mx * g->inv_iyy;
    ds[B_PH] = s[B_DPH];
    ds[B_DPH] = sum_my * g->inv_ixx;
    for (c = 0; c < NCORNER; c++)
        out->acc_s[c] = ds[B_DZ] - g->x[c] * ds[B_DTH] + g->y[c] * ds[B_DPH];
}

/* Sub-steps for the step h: at least n_substeps and h / max_substep, and the most any
 * damper asks for (er_substep_need), at most ER_MAX_SUBSTEPS. */
static int substeps(const ModelData *d, const ErDamper *p, const Geometry *g, const double *s,
                    double h)
{
    double need = h / d->r[R_max_substep];
    int c;
    for (c = 0; c < NCORNER; c++) {
        const double *w = s + NB + NC * c;
        double dz_def = s[B_DZ] - g->x[c] * s[B_DTH] + g->y[c] * s[B_DPH] - w[C_DZUS];
        need = er_substep_need(p, w + C_DAMPER, d->r[R_M_US[c]], dz_def, h, need);
    }
    return er_substeps(need, d->i[I_n_substeps]);
}

/* What the RK4 step's derivative needs beside the state. */
typedef struct {
    const ModelData *d;
    const ErDamper *p;
    const Geometry *g;
} RateArgs;

static void rates(const double *s, double *ds, void *args)
{
    const RateArgs *a = (const RateArgs *)args;
    Forces f;
    deriv(a->d, a->p, a->g, s, ds, &f);
}

typedef char rk4_holds_the_state[(NS <= COSIM_RK4_MAX) ? 1 : -1];

ModelStatus model_step(ModelData *d, double t, double h, void *ctx)
{
    double *s = d->w;
    ErDamper p = ER_DAMPER_OF(d);
    Geometry g = geometry(d);
    int n = substeps(d, &p, &g, s, h), j;
    double dt = h / n;
    RateArgs args;
    args.d = d;
    args.p = &p;
    args.g = &g;
    for (j = 0; j < n; j++) cosim_rk4_step(s, NS, dt, rates, &args);
    return model_finite(ctx, s, NS, "state", t + h);
}

/* Output value references of one corner, in the order model_outputs fills them. */
enum { O_ACC_S, O_ACC_US, O_ACC_S_CLEAN, O_ACC_US_CLEAN, O_F_D, O_F_ER, O_Z_DEF, O_DZ_DEF,
       O_T_DEF, O_F_TYRE, O_U_EFF, NO };
static const int R_OUT[NCORNER][NO] = {
    { R_acc_s_fl, R_acc_us_fl, R_acc_s_clean_fl, R_acc_us_clean_fl, R_F_D_fl, R_F_ER_fl,
      R_z_def_fl, R_dz_def_fl, R_t_def_fl, R_F_tyre_fl, R_u_eff_fl },
    { R_acc_s_fr, R_acc_us_fr, R_acc_s_clean_fr, R_acc_us_clean_fr, R_F_D_fr, R_F_ER_fr,
      R_z_def_fr, R_dz_def_fr, R_t_def_fr, R_F_tyre_fr, R_u_eff_fr },
    { R_acc_s_rl, R_acc_us_rl, R_acc_s_clean_rl, R_acc_us_clean_rl, R_F_D_rl, R_F_ER_rl,
      R_z_def_rl, R_dz_def_rl, R_t_def_rl, R_F_tyre_rl, R_u_eff_rl },
    { R_acc_s_rr, R_acc_us_rr, R_acc_s_clean_rr, R_acc_us_clean_rr, R_F_D_rr, R_F_ER_rr,
      R_z_def_rr, R_dz_def_rr, R_t_def_rr, R_F_tyre_rr, R_u_eff_rr },
};

ModelStatus model_outputs(ModelData *d, void *ctx)
{
    double *r = d->r;
    const double *s = d->w;
    double ds[NS];
    Forces f;
    ErDamper p = ER_DAMPER_OF(d);
    Geometry g = geometry(d);
    int64_t k = 0;
    int c, noisy = r[R_noise_dt] > 0.0;
    (void)ctx;
    deriv(d, &p, &g, s, ds, &f);
    if (noisy) k = cosim_counter(d->time, r[R_noise_dt]);
    for (c = 0; c < NCORNER; c++) {
        const int *o = R_OUT[c];
        const double *w = s + NB + NC * c;
        double acc_us = ds[NB + NC * c + C_DZUS];
        /* corner c has the noise of a QoVPlant seeded noise_seed + c */
        int64_t seed = (int64_t)d->i[I_noise_seed] + c;
        r[o[O_ACC_S_CLEAN]] = f.acc_s[c];
        r[o[O_ACC_US_CLEAN]] = acc_us;
        r[o[O_ACC_S]] = noisy ? f.acc_s[c] + r[R_noise_std_s] * cosim_gauss(cosim_key(seed, 0, k))
                              : f.acc_s[c];
        r[o[O_ACC_US]] = noisy ? acc_us + r[R_noise_std_us] * cosim_gauss(cosim_key(seed, 1, k))
                               : acc_us;
        r[o[O_F_D]] = f.f_d[c];
        r[o[O_F_ER]] = f.f_er[c];
        r[o[O_Z_DEF]] = f.z_def[c];
        r[o[O_DZ_DEF]] = f.dz_def[c];
        r[o[O_T_DEF]] = f.t_def[c];
        r[o[O_F_TYRE]] = f.f_tyre[c];
        r[o[O_U_EFF]] = er_duty(&p, w + C_DAMPER, r[R_U[c]]);
    }
    r[R_z_b] = s[B_Z];
    r[R_dz_b] = s[B_DZ];
    r[R_theta] = s[B_TH];
    r[R_dtheta] = s[B_DTH];
    r[R_phi] = s[B_PH];
    r[R_dphi] = s[B_DPH];
    r[R_acc_b] = ds[B_DZ];
    r[R_ddtheta] = ds[B_DTH];
    r[R_ddphi] = ds[B_DPH];
    return MODEL_OK;
}
