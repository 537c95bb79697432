/* QoVPlant: nonlinear quarter-of-vehicle with the ER damper, eqs (1)-(6), and the rig's
 * realism options (damper model, where its lag acts, tyre lift-off), whose equations live in
 * shared/er_damper.h (FullVehiclePlant has the same dampers and tyres).
 * Work area: absolute state s = [z_s, dz_s, z_us, dz_us, z_road, F_ER, u_eff, z_bw, y_sp].
 * U is held over a step, scaled by the thermal fade 1 - fade min(t / fade_time, 1) at the step's
 * start (the controllable force falls with it); the road is z_r held (road_input 0) or the
 * state z_road integrated
 * from dz_r held (1). The last four are the damper's internal states (er_damper.h): u_eff the
 * lagged duty (damper_lag 1), z_bw the Bouc-Wen hysteretic variable and y_sp the internal
 * displacement of Spencer's model (damper_model 1, 2).
 *
 * Integration. The paper's damper (tanh, lag on the force, linear tyre) leaves the plant
 * linear but for the controllable force f_ctrl of eqs 3, 5, which drives F_ER through eq 4:
 * over a step s' = A s + c + e_F f_ctrl(s) / tau, c the held road's term (z_r held). Its sub-steps are
 * exponential RK4 (ETDRK4, Cox and Matthews 2002): the linear part exact, through e^(A d) and
 * phi_1..3(A d) of the sub-step d (kept in the cache per parameters and sub-step), and 4
 * evaluations of f_ctrl per sub-step. Its error against solve_ivp at sub-steps of
 * ETD_SUBSTEP_FACTOR max_substep is that of classical RK4 at max_substep (tests), at a quarter
 * of the work. Every other configuration (hysteresis, the lag on the field, tyre lift-off,
 * the integrated road) takes classical RK4 sub-steps of the whole state. rhs_evaluations counts the evaluations
 * of the right-hand side (or of f_ctrl) in the last step. */
#include "model.h"
#include "numerics.h"
#include "er_damper.h"

enum { S_ZS = 0, S_DZS = 1, S_ZUS = 2, S_DZUS = 3, S_ROAD = 4, S_DAMPER = 5, NS = 9 };

ModelStatus model_validate(const ModelData *d, void *ctx)
{
    ModelStatus st = MODEL_OK;
    MODEL_POS(ctx, st, d->r, m_s);
    MODEL_POS(ctx, st, d->r, m_us);
    ER_VALIDATE_PLANT(ctx, st, d);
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

#define ETD_SUBSTEP_FACTOR 1.25 /* exponential sub-step / max_substep: the same error (tests) */
#define NL 5 /* the states that move with the paper's damper and the road held */
static const int LIN[NL] = {S_ZS, S_DZS, S_ZUS, S_DZUS, S_DAMPER + ER_FER};
#define FER 4 /* F_ER's place among them */
/* The cache: the parameters' version and sub-step it holds (a negative sub-step: its
 * exponential could not be formed, RK4 then), then e^(A d), e^(A d / 2),
 * Q = (d / 2) phi_1(A d / 2) and F = d phi_1(A d) (NL x NL each), then the columns of Q and of
 * f1 = d (phi_1 - 3 phi_2 + 4 phi_3), f2 = d (phi_2 - 2 phi_3), f3 = d (4 phi_3 - phi_2) that
 * f_ctrl / tau drives (NL each). */
enum { C_VERSION = 0, C_D = 1, C_E = 2, C_E2 = C_E + NL * NL, C_Q = C_E2 + NL * NL,
       C_F = C_Q + NL * NL, C_QN = C_F + NL * NL, C_F1N = C_QN + NL, C_F2N = C_F1N + NL,
       C_F3N = C_F2N + NL, C_ETD = C_F3N + NL };
#if N_CACHE_REAL < C_ETD
#error "n_cache_real in qov/variables.toml is too small for the exponential sub-steps"
#endif

/* The paper's damper and tyre under the held road: what the exponential sub-steps integrate. */
static int exponential(const ModelData *d, const ErDamper *p)
{
    return p->model == ER_TANH && p->lag == ER_LAG_FORCE && d->i[I_tyre_liftoff] == 0
           && d->i[I_road_input] == 0;
}

/* y = m x for an NL x NL matrix m (NL = 5, each row written out). */
static inline void matvec(const double *m, const double *x, double *y)
{
    double x0 = x[0], x1 = x[1], x2 = x[2], x3 = x[3], x4 = x[4];
    int i;
    for (i = 0; i < NL; i++, m += NL)
        y[i] = m[0] * x0 + m[1] * x1 + m[2] * x2 + m[3] * x3 + m[4] * x4;
}
typedef char nl_is_5[NL == 5 ? 1 : -1];

/* A, column by column: deriv with U = 0 (f_ctrl = 0) and the road at 0 is linear in the
 * moving states (so A does not depend on the inputs when it is formed, to the bit). */
static void linear_part(const ModelData *d, const ErDamper *p, double *a)
{
    static const ModelData zero;
    ModelData at_rest = zero;
    double s[NS], ds[NS], f;
    int i, j;
    memcpy(at_rest.r, d->r, sizeof(at_rest.r));
    memcpy(at_rest.i, d->i, sizeof(at_rest.i));
    at_rest.r[R_z_r] = 0.0;
    at_rest.r[R_dz_r] = 0.0;
    memset(s, 0, sizeof(s));
    for (j = 0; j < NL; j++) {
        s[LIN[j]] = 1.0;
        deriv(&at_rest, p, s, 0.0, ds, &f);
        s[LIN[j]] = 0.0;
        for (i = 0; i < NL; i++) a[i * NL + j] = ds[LIN[i]];
    }
}

/* Fill the cache for the sub-step dt: e^(M) and phi_1..3(M) of M = A dt are the first block
 * row of e^[[M, I, 0, 0], [0, 0, I, 0], [0, 0, 0, I], [0, 0, 0, 0]] (and of M / 2 with one
 * phi). Returns -1 when the exponential cannot be formed (then RK4). */
static int etd_prepare(const ModelData *d, const ErDamper *p, double dt, double *c,
                       double version)
{
    enum { N4 = 4 * NL, N2 = 2 * NL };
    double a[NL * NL], z[N4 * N4], e[N4 * N4], z2[N2 * N2], e2[N2 * N2];
    double inv_tau = 1.0 / p->tau;
    int i, j, k;
    c[C_VERSION] = version; /* refused until complete: RK4, without forming it again */
    c[C_D] = -dt;
    linear_part(d, p, a);
    memset(z, 0, sizeof(z));
    memset(z2, 0, sizeof(z2));
    for (i = 0; i < NL; i++) {
        for (j = 0; j < NL; j++) {
            z[i * N4 + j] = a[i * NL + j] * dt;
            z2[i * N2 + j] = 0.5 * a[i * NL + j] * dt;
        }
        for (k = 0; k < 3; k++) z[(k * NL + i) * N4 + (k + 1) * NL + i] = 1.0;
        z2[i * N2 + NL + i] = 1.0;
    }
    if (cosim_expm_balanced(N4, z, e) != 0 || cosim_expm_balanced(N2, z2, e2) != 0) return -1;
    for (i = 0; i < NL; i++) {
        for (j = 0; j < NL; j++) {
            double p1 = e[i * N4 + NL + j], p2 = e[i * N4 + 2 * NL + j];
            double p3 = e[i * N4 + 3 * NL + j];
            c[C_E + i * NL + j] = e[i * N4 + j];
            c[C_E2 + i * NL + j] = e2[i * N2 + j];
            c[C_Q + i * NL + j] = 0.5 * dt * e2[i * N2 + NL + j];
            c[C_F + i * NL + j] = dt * p1; /* f1 + 4 f2 + f3: the held terms' */
            if (j == FER) {
                c[C_QN + i] = c[C_Q + i * NL + j] * inv_tau;
                c[C_F1N + i] = dt * (p1 - 3.0 * p2 + 4.0 * p3) * inv_tau;
                c[C_F2N + i] = dt * (p2 - 2.0 * p3) * inv_tau;
                c[C_F3N + i] = dt * (4.0 * p3 - p2) * inv_tau;
            }
        }
    }
    c[C_D] = dt;
    return 0;
}

/* f_ctrl at the moving states x. */
static inline double f_ctrl(const ErDamper *p, const double *x, double u)
{
    return er_tanh_force(p, x[0] - x[2], x[1] - x[3], u);
}

/* n ETDRK4 sub-steps of the cache's d with U = u held:
 *   a = E2 x + Q g(x),  b = E2 x + Q g(a),  c = E2 a + Q (2 g(b) - g(x)),
 *   x' = E x + f1 g(x) + 2 f2 (g(a) + g(b)) + f3 g(c),  g = c0 + e_F f_ctrl / tau. */
static void etd_steps(const ModelData *d, const ErDamper *p, const double *c, double *s,
                      double u, int n)
{
    double x[NL], e2x[NL], ya[NL], yb[NL], yc[NL], c0[NL], qc[NL], fc[NL], s0[NS], ds0[NS];
    const double *qn = c + C_QN, *f1 = c + C_F1N, *f2 = c + C_F2N, *f3 = c + C_F3N;
    double f, nx, na, nb, nc;
    int i, k;
    memset(s0, 0, sizeof(s0));
    deriv(d, p, s0, 0.0, ds0, &f); /* the held road's term: the rates at rest, U = 0 */
    for (i = 0; i < NL; i++) {
        c0[i] = ds0[LIN[i]];
        x[i] = s[LIN[i]];
    }
    matvec(c + C_Q, c0, qc);
    matvec(c + C_F, c0, fc);
    for (k = 0; k < n; k++) {
        nx = f_ctrl(p, x, u);
        matvec(c + C_E2, x, e2x);
        for (i = 0; i < NL; i++) e2x[i] += qc[i];
        for (i = 0; i < NL; i++) ya[i] = e2x[i] + qn[i] * nx;
        na = f_ctrl(p, ya, u);
        for (i = 0; i < NL; i++) yb[i] = e2x[i] + qn[i] * na;
        nb = f_ctrl(p, yb, u);
        matvec(c + C_E2, ya, yc);
        for (i = 0; i < NL; i++) yc[i] += qc[i] + qn[i] * (2.0 * nb - nx);
        nc = f_ctrl(p, yc, u);
        matvec(c + C_E, x, e2x);
        for (i = 0; i < NL; i++)
            x[i] = e2x[i] + fc[i] + f1[i] * nx + 2.0 * f2[i] * (na + nb) + f3[i] * nc;
    }
    for (i = 0; i < NL; i++) s[LIN[i]] = x[i];
}

/* Sub-steps for the step h: at least n_substeps and h / max_substep, and what the damper asks
 * for (er_substep_need), at most ER_MAX_SUBSTEPS. */
static int substeps(const ModelData *d, const ErDamper *p, const double *s, double h)
{
    double need = er_substep_need(p, s + S_DAMPER, d->r[R_m_us], s[S_DZS] - s[S_DZUS], h,
                                  h / d->r[R_max_substep]);
    return er_substeps(need, d->i[I_n_substeps]);
}

/* The exponential sub-steps of h, if the configuration and the cache allow them. */
static int etd_step(ModelData *d, const ErDamper *p, double h, double u, void *ctx)
{
    double *c = model_cache(ctx), version = model_parameters_version(ctx);
    int n = er_substeps(h / (ETD_SUBSTEP_FACTOR * d->r[R_max_substep]), d->i[I_n_substeps]);
    if (c == NULL || version == 0.0 || !exponential(d, p)) return 0;
    if (c[C_VERSION] == version && c[C_D] == -(h / n)) return 0; /* refused before */
    if ((c[C_VERSION] != version || c[C_D] != h / n)
        && etd_prepare(d, p, h / n, c, version) != 0)
        return 0;
    etd_steps(d, p, c, d->w, u, n);
    d->i[I_rhs_evaluations] = 4 * n + 1;
    return 1;
}

/* What the RK4 step's derivative needs beside the state. */
typedef struct {
    const ModelData *d;
    const ErDamper *p;
    double u;
} RateArgs;

static void rates(const double *s, double *ds, void *args)
{
    const RateArgs *a = (const RateArgs *)args;
    double f_er;
    deriv(a->d, a->p, s, a->u, ds, &f_er);
}

typedef char rk4_holds_the_state[(NS <= COSIM_RK4_MAX) ? 1 : -1];

ModelStatus model_step(ModelData *d, double t, double h, void *ctx)
{
    double *s = d->w;
    ErDamper p = ER_DAMPER_OF(d);
    int n = 0, j;
    double dt, u = faded_duty(d, t);
    RateArgs args;
    if (!etd_step(d, &p, h, u, ctx)) n = substeps(d, &p, s, h);
    dt = n > 0 ? h / n : h;
    if (n > 0) d->i[I_rhs_evaluations] = 4 * n;
    args.d = d;
    args.p = &p;
    args.u = u;
    for (j = 0; j < n; j++) cosim_rk4_step(s, NS, dt, rates, &args);
    return model_finite(ctx, s, NS, "state", t + h);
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
