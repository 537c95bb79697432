/* SemiActiveController: skyhook, groundhook or force tracking of the ER damper's duty, fed by
 * a measured or estimated damper force, sampled on its own clock with a zero-order hold.
 * Work area: the duty held [0], the desired force of the last sample [1], the time of the
 * last sample [2]. */
#include <math.h>

#include "model.h"
#include "numerics.h"

enum { W_U = 0, W_FDES = 1, W_TLAST = 2 };
enum { LAW_FIXED = 0, LAW_SKYHOOK = 1, LAW_GROUNDHOOK = 2, LAW_TRACKING = 3 };
/* A sample is due at a step that ends within this fraction of sample_time of its instant. */
#define SAMPLE_RTOL 1e-6

static double clamp(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

ModelStatus model_validate(const ModelData *d, void *ctx)
{
    const double *r = d->r;
    ModelStatus st = MODEL_OK;
#define NONNEG(name) MODEL_NONNEG(ctx, st, r, name)
    NONNEG(c_sky); NONNEG(c_gnd); NONNEG(k_f); NONNEG(sample_time);
    NONNEG(f_full_sky); NONNEG(f_full_gnd);
    NONNEG(k_0); NONNEG(c_0); NONNEG(a_vel); NONNEG(a_disp);
#undef NONNEG
    MODEL_POS(ctx, st, r, f_c);
    model_require(ctx, &st, r[R_u_min] >= 0.0 && r[R_u_min] <= r[R_u_max], "u_min", r[R_u_min],
                  "in [0, u_max]");
    model_require(ctx, &st, r[R_u_max] <= 1.0, "u_max", r[R_u_max], "<= 1");
    model_require(ctx, &st, r[R_duty] >= 0.0 && r[R_duty] <= 1.0, "duty", r[R_duty],
                  "in [0, 1]");
    model_require(ctx, &st, r[R_tanh_min] >= 0.0 && r[R_tanh_min] <= 1.0, "tanh_min",
                  r[R_tanh_min], "in [0, 1]");
    if (d->i[I_law] < LAW_FIXED || d->i[I_law] > LAW_TRACKING) {
        model_log(ctx, MODEL_ERROR, "invalid parameter law = %d: must be 0 (fixed duty), 1 "
                  "(skyhook), 2 (groundhook) or 3 (force tracking)", d->i[I_law]);
        st = MODEL_ERROR;
    }
    return st;
}

/* The desired force F_des of the law at the inputs (N). */
static double desired(const ModelData *d)
{
    const double *r = d->r;
    switch (d->i[I_law]) {
    case LAW_SKYHOOK:
    case LAW_TRACKING: return r[R_c_sky] * r[R_dz_s];
    case LAW_GROUNDHOOK: return -r[R_c_gnd] * r[R_dz_us];
    default: return 0.0;
    }
}

/* The duty of the law at the inputs, with F_des its desired force. */
static double duty(const ModelData *d, double f_des)
{
    const double *r = d->r;
    double f = r[R_F], lo = r[R_u_min], hi = r[R_u_max], full;
    if (d->i[I_law] == LAW_FIXED) return r[R_duty];
    if (d->i[I_law] == LAW_TRACKING) {
        /* eqs 2-5 inverted at the measured deflection: F_D = k_0 z + c_0 dz + f_c tanh u */
        double th = cosim_tanh(r[R_a_vel] * r[R_dz_def] + r[R_a_disp] * r[R_z_def]);
        double passive = r[R_k_0] * r[R_z_def] + r[R_c_0] * r[R_dz_def];
        double sgn = th > 0.0 ? 1.0 : (th < 0.0 ? -1.0 : 0.0), u_ff;
        if (fabs(th) < 1e-9) return lo; /* no controllable force at rest */
        /* not trusted where the slope is below tanh_min */
        u_ff = (f_des - passive) / (r[R_f_c] * sgn * fmax(fabs(th), r[R_tanh_min]));
        return clamp(u_ff + r[R_k_f] * (f_des - f) * sgn / r[R_f_c], lo, hi);
    }
    /* clipped optimal (Dyke et al. 1996), modulated: while the force has the desired sign and
     * is too small, the field in proportion to the shortfall, full from f_full on; else none.
     * f_full = 0: full field at any shortfall. */
    if ((f_des - f) * f <= 0.0) return lo;
    full = d->i[I_law] == LAW_SKYHOOK ? r[R_f_full_sky] : r[R_f_full_gnd];
    if (full <= 0.0 || fabs(f_des - f) >= full) return hi;
    return lo + (hi - lo) * fabs(f_des - f) / full;
}

static void sample(ModelData *d)
{
    double f_des = desired(d);
    d->w[W_FDES] = f_des;
    d->w[W_U] = duty(d, f_des);
}

ModelStatus model_initialize(ModelData *d, void *ctx)
{
    (void)ctx;
    sample(d);
    d->w[W_TLAST] = d->time;
    return MODEL_OK;
}

/* The inputs given before a step are the values at its start t: a sample is taken at the
 * step that starts at or after the next sample instant. */
ModelStatus model_step(ModelData *d, double t, double h, void *ctx)
{
    double ts = d->r[R_sample_time];
    (void)ctx;
    (void)h;
    if (ts > 0.0 && t < d->w[W_TLAST] + ts * (1.0 - SAMPLE_RTOL)) return MODEL_OK;
    sample(d);
    d->w[W_TLAST] = t;
    return MODEL_OK;
}

ModelStatus model_outputs(ModelData *d, void *ctx)
{
    (void)ctx;
    d->r[R_u] = d->w[W_U];
    d->r[R_F_des] = d->w[W_FDES];
    return MODEL_OK;
}
