/* RoadProfile: bumps, ISO 8608 random road (sum of sinusoids), chirp. A pure function of time;
 * the work area only caches the sinusoid coefficients, themselves a pure function of the
 * parameters.
 *
 * ISO road, fast and exact. Sinusoid k = m L + r (lane r < L, term m) has the spatial frequency
 * n_k = n_min + (k + s_r) dn, dn = (n_max - n_min) / iso_count: one sinusoid per bin, placed
 * at the lane's random offset s_r in [0, 1). Each lane is a uniform grid of spacing L dn, so with
 * x = speed t, E_r = exp(j 2 pi (n_min + (r + s_r) dn) x), W = exp(j 2 pi L dn x) and
 * c_k = a_k exp(j phi_k):
 *     z  = sum_k a_k cos(2 pi n_k x + phi_k) = Re sum_r E_r P_r(W),  P_r(W) = sum_m c_k W^m
 *     dz = Re sum_r j E_r (omega_r P_r(W) + Omega W P_r'(W)),  omega_r, Omega = 2 pi speed *
 *          (lane base frequency, L dn)
 * P_r and P_r' by Horner in complex arithmetic (|W| = 1: no growth, error ~ terms * eps * sum
 * |c_k|), the L lanes side by side (independent chains, vectorizable). Per output: L + 1
 * cos/sin pairs and 16 flops per sinusoid instead of one cos and one sin per sinusoid (terms
 * past iso_count have c_k = 0). A single uniform grid would repeat the road every 1/dn metres;
 * the L random offsets break that exact repetition (a partial self-similarity remains at
 * multiples of 1/(L dn)). cosim/reference.py evaluates the same sum term by term.
 *
 * Two tracks (a car's left and right wheels): track 1 mixes into each coefficient an
 * independent phase psi_k, c_k = a_k (g_k e^(j phi_k) + sqrt(1 - g_k^2) e^(j psi_k)), with
 * g_k^2 = exp(-coherence_decay n_k track_width) the squared coherence with track 0 (the same
 * seed). Every profile can be delayed: the output at t is the profile at t - delay (a rear
 * wheel, wheelbase / speed behind the front one). */
#include "model.h"
#include "numerics.h"

#define ISO_MAX 2000 /* sinusoids at most */
#define ISO_N0 0.1   /* cycles/m, ISO 8608 reference spatial frequency */
#define ISO_LANES 4  /* L, lanes (sub-grids); cosim/reference.py ISO_LANES */
/* w: lane base frequencies nu_r = (n_min + (r + s_r) dn) speed [Hz] (L), the lane spacing
 * L dn speed [Hz] (1), then per term m the L real parts and the L imaginary parts of c_k.
 * iw[0]: the number of terms per lane (0 unless the ISO road is initialized). */
#define ISO_TERMS ((ISO_MAX + ISO_LANES - 1) / ISO_LANES)
#define ISO_HEAD (ISO_LANES + 1)
#define ISO_WORK (ISO_HEAD + 2 * ISO_LANES * ISO_TERMS)
#if N_WORK_REAL < ISO_WORK
#error "n_work_real in road/variables.toml is too small for ISO_MAX sinusoids"
#endif
#define BUMP_OVERLAP 1000 /* bumps under the tire at once, at most (bump_length / spacing) */

ModelStatus model_validate(const ModelData *d, void *ctx)
{
    const double *r = d->r;
    const int *i = d->i;
    ModelStatus st = MODEL_OK;
#define BAD(...) do { model_log(ctx, MODEL_ERROR, __VA_ARGS__); st = MODEL_ERROR; } while (0)
    if (d->iw[0] < 0 || d->iw[0] > ISO_TERMS) /* a restored state's term count */
        BAD("invalid internal state: %d ISO terms per lane, at most %d", d->iw[0], ISO_TERMS);
    switch (i[I_profile]) {
    case 1:
        MODEL_POS(ctx, st, r, bump_length);
        if (i[I_bump_count] < 0 || i[I_bump_count] > 1000000)
            BAD("invalid parameter bump_count = %d: must be in [0, 1000000]", i[I_bump_count]);
        MODEL_NONNEG(ctx, st, r, bump_spacing);
        if (r[R_bump_spacing] > 0.0 && r[R_bump_length] / r[R_bump_spacing] > BUMP_OVERLAP)
            BAD("invalid parameter bump_spacing = %g: must be 0 or at least bump_length / %d "
                "(= %g): more bumps would overlap", r[R_bump_spacing], BUMP_OVERLAP,
                r[R_bump_length] / BUMP_OVERLAP);
        break;
    case 2:
        if (i[I_iso_class] < 1 || i[I_iso_class] > 8)
            BAD("invalid parameter iso_class = %d: unknown ISO 8608 road class, must be 1..8 "
                "(A..H)", i[I_iso_class]);
        MODEL_POS(ctx, st, r, speed);
        MODEL_NONNEG(ctx, st, r, iso_scale);
        MODEL_POS(ctx, st, r, n_min);
        if (!(r[R_n_min] < r[R_n_max]))
            BAD("invalid parameters n_min = %g, n_max = %g: need n_min < n_max", r[R_n_min],
                r[R_n_max]);
        if (i[I_iso_count] < 1 || i[I_iso_count] > ISO_MAX)
            BAD("invalid parameter iso_count = %d: must be in [1, %d]", i[I_iso_count],
                ISO_MAX);
        break;
    case 3:
        MODEL_POS(ctx, st, r, chirp_duration);
        if (!(r[R_chirp_f0] >= 0.0 && r[R_chirp_f1] >= 0.0))
            BAD("invalid parameters chirp_f0 = %g, chirp_f1 = %g: must be >= 0", r[R_chirp_f0],
                r[R_chirp_f1]);
        break;
    default:
        BAD("invalid parameter profile = %d: must be 1 (bumps), 2 (ISO 8608) or 3 (chirp)",
            i[I_profile]);
    }
    MODEL_NONNEG(ctx, st, r, delay);
    if (i[I_track] != 0 && i[I_track] != 1)
        BAD("invalid parameter track = %d: must be 0 (left: the road of the seed) or 1 (right: "
            "coherent with it by coherence_decay)", i[I_track]);
    MODEL_NONNEG(ctx, st, r, coherence_decay);
    MODEL_NONNEG(ctx, st, r, track_width);
#undef BAD
    return st;
}

ModelStatus model_initialize(ModelData *d, void *ctx)
{
    const double *r = d->r;
    int k, m, lane, n = d->i[I_iso_count], seed = d->i[I_iso_seed], terms;
    double dn, gd0, off[ISO_LANES];
    double *c = d->w + ISO_HEAD;
    (void)ctx;
    d->iw[0] = 0;
    if (d->i[I_profile] != 2 || n < 1 || n > ISO_MAX || !(r[R_n_max] > r[R_n_min])
        || !(r[R_n_min] > 0.0) || d->i[I_iso_class] < 1 || d->i[I_iso_class] > 8)
        return MODEL_OK;
    dn = (r[R_n_max] - r[R_n_min]) / n;
    gd0 = 16e-6 * ldexp(1.0, 2 * (d->i[I_iso_class] - 1)); /* 16e-6 * 4^(class-1) m^3 */
    terms = (n + ISO_LANES - 1) / ISO_LANES;
    for (lane = 0; lane < ISO_LANES; lane++) {
        off[lane] = cosim_uniform(cosim_key(seed, 1, lane), 0);
        d->w[lane] = (r[R_n_min] + ((double)lane + off[lane]) * dn) * r[R_speed];
    }
    d->w[ISO_LANES] = ISO_LANES * dn * r[R_speed];
    for (m = 0; m < terms; m++) {
        for (lane = 0; lane < ISO_LANES; lane++) {
            double re = 0.0, im = 0.0;
            k = m * ISO_LANES + lane;
            if (k < n) {
                double phi = 2.0 * COSIM_PI * cosim_uniform(cosim_key(seed, 2, k), 0);
                double nk = r[R_n_min] + ((double)k + off[lane]) * dn;
                double gd = gd0 * (ISO_N0 / nk) * (ISO_N0 / nk);
                double a = r[R_iso_scale] * sqrt(2.0 * gd * dn);
                re = a * cos(phi);
                im = a * sin(phi);
                if (d->i[I_track] == 1) {
                    /* the right track: coherence g with the left, the rest independent */
                    double g = exp(-0.5 * r[R_coherence_decay] * nk * r[R_track_width]);
                    double psi = 2.0 * COSIM_PI * cosim_uniform(cosim_key(seed, 3, k), 0);
                    double q = sqrt(1.0 - g * g);
                    re = a * (g * cos(phi) + q * cos(psi));
                    im = a * (g * sin(phi) + q * sin(psi));
                }
            }
            c[2 * ISO_LANES * m + lane] = re;
            c[2 * ISO_LANES * m + ISO_LANES + lane] = im;
        }
    }
    d->iw[0] = terms;
    return MODEL_OK;
}

/* z_r and dz_r of the ISO road at time t from the coefficients of model_initialize. */
static void iso_road(const double *w, int terms, double t, double *z, double *dz)
{
    double pr[ISO_LANES], pi[ISO_LANES], qr[ISO_LANES], qi[ISO_LANES];
    const double *c = w + ISO_HEAD;
    double wr, wi, om = 2.0 * COSIM_PI * w[ISO_LANES], zs = 0.0, dzs = 0.0;
    int m, lane;
    cosim_cis_cycles(w[ISO_LANES] * t, &wr, &wi);
    for (lane = 0; lane < ISO_LANES; lane++) pr[lane] = pi[lane] = qr[lane] = qi[lane] = 0.0;
    for (m = terms - 1; m >= 0; m--) {
        const double *cm = c + 2 * ISO_LANES * m;
        for (lane = 0; lane < ISO_LANES; lane++) { /* q = q W + p; p = p W + c */
            double a = qr[lane] * wr - qi[lane] * wi + pr[lane];
            double b = qr[lane] * wi + qi[lane] * wr + pi[lane];
            qr[lane] = a;
            qi[lane] = b;
            a = pr[lane] * wr - pi[lane] * wi + cm[lane];
            b = pr[lane] * wi + pi[lane] * wr + cm[ISO_LANES + lane];
            pr[lane] = a;
            pi[lane] = b;
        }
    }
    for (lane = 0; lane < ISO_LANES; lane++) {
        double er, ei, omr = 2.0 * COSIM_PI * w[lane];
        /* D = omega_r P + Omega W P' */
        double dr = omr * pr[lane] + om * (wr * qr[lane] - wi * qi[lane]);
        double di = omr * pi[lane] + om * (wr * qi[lane] + wi * qr[lane]);
        cosim_cis_cycles(w[lane] * t, &er, &ei);
        zs += er * pr[lane] - ei * pi[lane]; /* Re(E P) */
        dzs -= er * di + ei * dr;            /* Re(j E D) = -Im(E D) */
    }
    *z = zs;
    *dz = dzs;
}

MODEL_STEP_NONE

/* z_r and dz_r of the bumps under the tire at t: only bumps k whose interval
 * [t_k, t_k + length] can hold t are visited (at most BUMP_OVERLAP + 2 of them, whatever
 * bump_count), in increasing k as the test t_k <= t <= t_k + length of each one decides. */
static void bumps(const double *r, int count, double t, double *z, double *dz)
{
    double len = r[R_bump_length], sp = r[R_bump_spacing], w = 2.0 * COSIM_PI / len;
    double lo = 0.0, hi = (double)count - 1.0;
    int k;
    if (count < 1) return;
    if (sp == 0.0) { /* every bump at bump_start */
        double tk = r[R_bump_start];
        if (t >= tk && t <= tk + len) {
            *z = count * (0.5 * r[R_bump_height] * (1.0 - cos(w * (t - tk))));
            *dz = count * (0.5 * r[R_bump_height] * w * sin(w * (t - tk)));
        }
        return;
    }
    if (ceil((t - r[R_bump_start] - len) / sp) - 1.0 > lo)
        lo = ceil((t - r[R_bump_start] - len) / sp) - 1.0;
    if (floor((t - r[R_bump_start]) / sp) + 1.0 < hi)
        hi = floor((t - r[R_bump_start]) / sp) + 1.0;
    if (!(lo <= hi)) return;
    for (k = (int)lo; k <= (int)hi; k++) {
        double tk = r[R_bump_start] + k * sp;
        if (t < tk) break; /* bump starts are increasing */
        if (t <= tk + len) {
            *z += 0.5 * r[R_bump_height] * (1.0 - cos(w * (t - tk)));
            *dz += 0.5 * r[R_bump_height] * w * sin(w * (t - tk));
        }
    }
}

ModelStatus model_outputs(ModelData *d, void *ctx)
{
    double *r = d->r;
    double t = d->time - r[R_delay], z = 0.0, dz = 0.0;
    (void)ctx;
    if (d->i[I_profile] == 1 && r[R_bump_length] > 0.0) {
        bumps(r, d->i[I_bump_count], t, &z, &dz);
    } else if (d->i[I_profile] == 2) {
        int terms = d->iw[0];
        if (terms > 0 && terms <= ISO_TERMS) iso_road(d->w, terms, t, &z, &dz);
    } else if (d->i[I_profile] == 3 && r[R_chirp_duration] > 0.0) {
        double tau = t - r[R_chirp_start], T = r[R_chirp_duration];
        if (tau >= 0.0 && tau <= T) {
            double f0 = r[R_chirp_f0], f1 = r[R_chirp_f1], A = r[R_chirp_amplitude];
            double ph = 2.0 * COSIM_PI * (f0 * tau + (f1 - f0) * tau * tau / (2.0 * T));
            z = A * sin(ph);
            dz = A * cos(ph) * 2.0 * COSIM_PI * (f0 + (f1 - f0) * tau / T);
        }
    }
    r[R_z_r] = z;
    r[R_dz_r] = dz;
    return MODEL_OK;
}
