/* PwmSignal: fixed duty, the held random sequence of section 4.1, or random on/off switching
 * between two levels. A pure function of time. */
#include "model.h"
#include "numerics.h"

static double clamp(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

ModelStatus model_validate(const ModelData *d, void *ctx)
{
    const double *r = d->r;
    ModelStatus st = MODEL_OK;
    int mode = d->i[I_mode];
    if (mode < 0 || mode > 2) {
        model_log(ctx, MODEL_ERROR, "invalid parameter mode = %d: must be 0 (fixed), 1 "
                  "(random sequence) or 2 (random on/off)", mode);
        st = MODEL_ERROR;
    }
    if (!(r[R_duty] >= 0.0 && r[R_duty] <= 1.0)) {
        model_log(ctx, MODEL_ERROR, "invalid parameter duty = %g: must be in [0, 1]",
                  r[R_duty]);
        st = MODEL_ERROR;
    }
    if (!(r[R_rand_low] >= 0.0 && r[R_rand_low] <= r[R_rand_high] && r[R_rand_high] <= 1.0)) {
        model_log(ctx, MODEL_ERROR, "invalid parameters rand_low = %g, rand_high = %g: need "
                  "0 <= rand_low <= rand_high <= 1", r[R_rand_low], r[R_rand_high]);
        st = MODEL_ERROR;
    }
    if (!(r[R_sat_low] >= 0.0 && r[R_sat_low] <= r[R_sat_high] && r[R_sat_high] <= 1.0)) {
        model_log(ctx, MODEL_ERROR, "invalid parameters sat_low = %g, sat_high = %g: need "
                  "0 <= sat_low <= sat_high <= 1", r[R_sat_low], r[R_sat_high]);
        st = MODEL_ERROR;
    }
    MODEL_POS(ctx, st, r, hold);
    return st;
}

ModelStatus model_initialize(ModelData *d, void *ctx)
{
    (void)d;
    (void)ctx;
    return MODEL_OK;
}

MODEL_STEP_NONE

ModelStatus model_outputs(ModelData *d, void *ctx)
{
    double *r = d->r;
    (void)ctx;
    if ((d->i[I_mode] == 1 || d->i[I_mode] == 2) && r[R_hold] > 0.0) {
        int64_t k = cosim_counter(d->time, r[R_hold]);
        double x = cosim_uniform(cosim_key(d->i[I_seed], 0, k), 0);
        double v = r[R_rand_low] + (r[R_rand_high] - r[R_rand_low]) * x;
        if (d->i[I_mode] == 2) /* on or off with equal probability */
            r[R_u] = clamp(x < 0.5 ? r[R_sat_low] : r[R_sat_high], 0.0, 1.0);
        else
            r[R_u] = clamp(v, r[R_sat_low], r[R_sat_high]);
    } else {
        r[R_u] = clamp(r[R_duty], 0.0, 1.0);
    }
    return MODEL_OK;
}
