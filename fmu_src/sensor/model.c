/* SensorChain: one accelerometer channel between a plant and an observer.
 *   y = ADC( delay( lowpass( a + noise ) ) + bias )
 * noise: seeded white samples of std noise_std at noise_dt (counter-based, pure in time);
 * lowpass: 2nd-order anti-alias filter f'' = w^2 (x - f) - 2 zeta w f', w = 2 pi cutoff,
 *   discretised exactly over each step with the input linear between samples (input_hold 1)
 *   or held (0);
 * delay: the filtered signal at t - delay, interpolated linearly in a ring of past samples;
 * ADC: clipped to [-adc_range, adc_range] and rounded to 2^adc_bits levels (mid-tread).
 * Work area: filter state [0..1], previous input sample [2], h of the matrices [3] (0: none),
 * Phi [4..7], Gam b [8..9], Gam2 b [10..11], ring times [12..12+N) and values [12+N..12+2N).
 * Integer work: ring head (index of the newest sample) [0], ring count [1]. */
#include "model.h"
#include "numerics.h"

#define RING 1024
#define W_X 0
#define W_A0 2
#define W_H 3
#define W_PHI 4
#define W_G1 8
#define W_G2 10
#define W_T 12
#define W_V (12 + RING)
#define IW_HEAD 0
#define IW_COUNT 1
/* Relative change of the step below which the filter matrices are reused. */
#define H_RTOL 1e-9

ModelStatus model_validate(const ModelData *d, void *ctx)
{
    const double *r = d->r;
    const int *i = d->i;
    ModelStatus st = MODEL_OK;
    MODEL_POS(ctx, st, r, cutoff);
    MODEL_POS(ctx, st, r, damping);
    MODEL_NONNEG(ctx, st, r, delay);
    MODEL_NONNEG(ctx, st, r, noise_std);
    MODEL_POS(ctx, st, r, noise_dt);
    MODEL_POS(ctx, st, r, adc_range);
    model_require(ctx, &st, r[R_delay] <= 1.0, "delay", r[R_delay], "<= 1 s");
    if (d->iw[IW_HEAD] < 0 || d->iw[IW_HEAD] >= RING || d->iw[IW_COUNT] < 0 ||
        d->iw[IW_COUNT] > RING) { /* a restored state's ring indices */
        model_log(ctx, MODEL_ERROR, "invalid internal state: ring head %d, count %d (the ring "
                  "holds %d samples)", d->iw[IW_HEAD], d->iw[IW_COUNT], RING);
        st = MODEL_ERROR;
    }
    model_require(ctx, &st, r[R_cutoff] <= 1e6, "cutoff", r[R_cutoff], "<= 1e6 Hz");
    model_require_in(ctx, &st, "adc_bits", i[I_adc_bits], 1, 32);
    MODEL_SWITCH(ctx, st, i, filter,
                 "0 (no anti-alias filter) or 1 (2nd-order low-pass at cutoff)");
    MODEL_SWITCH(ctx, st, i, adc, "0 (ideal) or 1 (clip and quantise)");
    MODEL_SWITCH(ctx, st, i, input_hold, "0 (held) or 1 (linear between samples)");
    return st;
}

/* The sensor input at time t: the measured quantity times the scale factor plus the noise
 * sample of t. */
static double input(const ModelData *d, double t)
{
    const double *r = d->r;
    double n = 0.0;
    if (r[R_noise_std] > 0.0)
        n = r[R_noise_std] * cosim_gauss(cosim_key(d->i[I_noise_seed], 0,
                                                   cosim_counter(t, r[R_noise_dt])));
    return r[R_scale] * r[R_a] + n;
}

static void ring_push(ModelData *d, double t, double v)
{
    int head = (d->iw[IW_HEAD] + 1) % RING;
    d->iw[IW_HEAD] = head;
    if (d->iw[IW_COUNT] < RING) d->iw[IW_COUNT]++;
    d->w[W_T + head] = t;
    d->w[W_V + head] = v;
}

ModelStatus model_initialize(ModelData *d, void *ctx)
{
    double a = input(d, d->time);
    (void)ctx;
    d->w[W_X] = d->i[I_filter] == 1 ? a : 0.0; /* the filter has settled on the input */
    d->w[W_X + 1] = 0.0;
    d->w[W_A0] = a;
    d->w[W_H] = 0.0;
    d->iw[IW_HEAD] = RING - 1;
    d->iw[IW_COUNT] = 0;
    ring_push(d, d->time, a);
    return MODEL_OK;
}

/* Phi, Gam b and Gam2 b of the filter for step h, from expm([[A h, I h, 0], [0, 0, I], 0]). */
static int discretise(ModelData *d, double h)
{
    double w = 2.0 * COSIM_PI * d->r[R_cutoff], z = d->r[R_damping];
    double m[36], e[36], a[4];
    int i, j;
    a[0] = 0.0; a[1] = 1.0; a[2] = -w * w; a[3] = -2.0 * z * w;
    for (i = 0; i < 36; i++) m[i] = 0.0;
    for (i = 0; i < 2; i++) {
        for (j = 0; j < 2; j++) m[i * 6 + j] = a[i * 2 + j] * h;
        m[i * 6 + 2 + i] = h;
        m[(2 + i) * 6 + 4 + i] = 1.0;
    }
    if (cosim_expm(6, m, e) != 0) return -1;
    for (i = 0; i < 2; i++) {
        for (j = 0; j < 2; j++) d->w[W_PHI + i * 2 + j] = e[i * 6 + j];
        d->w[W_G1 + i] = e[i * 6 + 3] * w * w; /* input vector b = [0, w^2] */
        d->w[W_G2 + i] = e[i * 6 + 5] * w * w;
    }
    d->w[W_H] = h;
    return 0;
}

ModelStatus model_step(ModelData *d, double t, double h, void *ctx)
{
    int foh = d->i[I_input_hold] == 1;
    double a1 = input(d, foh ? t + h : t), a0 = foh ? d->w[W_A0] : a1;
    double *x = d->w + W_X, v;
    if (d->i[I_filter] == 1) {
        double x0, x1;
        if (fabs(d->w[W_H] - h) > H_RTOL * h && discretise(d, h) != 0) {
            model_log(ctx, MODEL_ERROR, "cannot discretise the filter for step %g at t=%.17g",
                      h, t);
            return MODEL_ERROR;
        }
        x0 = d->w[W_PHI] * x[0] + d->w[W_PHI + 1] * x[1] + d->w[W_G1] * a0
             + d->w[W_G2] * (a1 - a0);
        x1 = d->w[W_PHI + 2] * x[0] + d->w[W_PHI + 3] * x[1] + d->w[W_G1 + 1] * a0
             + d->w[W_G2 + 1] * (a1 - a0);
        x[0] = x0;
        x[1] = x1;
        v = x0;
    } else {
        v = a1;
    }
    d->w[W_A0] = a1;
    if (model_finite(ctx, &v, 1, "filter state", t + h) != MODEL_OK) return MODEL_ERROR;
    ring_push(d, t + h, v);
    if (d->iw[IW_COUNT] == RING && d->w[W_T + (d->iw[IW_HEAD] + 1) % RING] > t + h - d->r[R_delay]) {
        model_log(ctx, MODEL_ERROR, "delay %g s needs more than %d past samples at step %g s: "
                  "use a longer communication step or a shorter delay", d->r[R_delay], RING, h);
        return MODEL_ERROR;
    }
    return MODEL_OK;
}

/* The filtered signal at time t (t <= newest sample), linear between ring samples; before
 * the oldest sample, the oldest value. */
static double delayed(const ModelData *d, double t)
{
    int n = d->iw[IW_COUNT], k = d->iw[IW_HEAD], j;
    for (j = 0; j < n - 1; j++) {
        int prev = (k + RING - 1) % RING;
        double t1 = d->w[W_T + k], t0 = d->w[W_T + prev];
        if (t >= t0) {
            double f = t1 > t0 ? (t - t0) / (t1 - t0) : 1.0;
            if (f > 1.0) f = 1.0;
            return d->w[W_V + prev] + f * (d->w[W_V + k] - d->w[W_V + prev]);
        }
        k = prev;
    }
    return d->w[W_V + k];
}

ModelStatus model_outputs(ModelData *d, void *ctx)
{
    double *r = d->r, v;
    (void)ctx;
    if (d->iw[IW_COUNT] < 1) return MODEL_OK;
    v = r[R_delay] > 0.0 ? delayed(d, d->time - r[R_delay]) : d->w[W_V + d->iw[IW_HEAD]];
    if (d->i[I_filter] == 0 && r[R_delay] == 0.0) v = input(d, d->time); /* feedthrough */
    v += r[R_bias];
    r[R_y_analog] = v;
    if (d->i[I_adc] == 1) {
        double q = 2.0 * r[R_adc_range] / ldexp(1.0, d->i[I_adc_bits]);
        double top = ldexp(1.0, d->i[I_adc_bits] - 1), code = floor(v / q + 0.5);
        if (code > top - 1.0) code = top - 1.0;
        if (code < -top) code = -top;
        v = code * q;
    }
    r[R_y] = v;
    return MODEL_OK;
}
