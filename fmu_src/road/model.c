/* RoadProfile: bumps, ISO 8608 random road (sum of sinusoids), chirp. A function of time (the
 * ISO road's, to the bit, of time and the step that reached it: below); the work area only
 * holds the sinusoid coefficients, themselves a pure function of the parameters, and the last
 * step's size.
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
 * wheel, wheelbase / speed behind the front one).
 *
 * ISO road at a fixed step, O(1) per step. A master steps at one step h, so the outputs are
 * asked on a grid t_a + j h. For a block of J = ISO_FFT - terms + 1 grid times the lanes'
 * sums are the chirp z-transform of each lane's coefficients (Bluestein: m j = (m^2 + j^2 -
 * (j - m)^2) / 2 turns the sum into a convolution), one FFT convolution per lane and output:
 *     Z_r(j) = e^(j pi th j^2) sum_m y_m g(j - m),  th = L dn speed h, phi_r = nu_r h,
 *     y_m = c_k e^(j 2 pi ((nu_r + m L dn speed) tau_a + th m^2 / 2 + phi_r m)),
 *     g(k) = e^(j 2 pi (phi_r k - th k^2 / 2)),  tau_a = t_a - delay,
 * the lanes summed in the frequency domain (6 FFTs of ISO_FFT points per block: about 1 500
 * instructions per step instead of 19 000 for 1 000 sinusoids). Every phase is reduced in
 * cycles with its product's rounding kept (cosim_cycles_of), so a block value differs from the
 * term-by-term sum by rounding only (tests: 1e-12 of the peak).
 *
 * Which value a time gets is a function of the FMU state and that time, never of the cache
 * (reruns, FMU states, workers give the same bits). The grid's step h is the first step's
 * size since initialization (w[W_GRID]). After a step within GRID_RTOL of h, a time t within
 * 4 eps |t| of a multiple k h takes block floor(k / J)'s value (anchored at t_a = floor(k / J)
 * J h) moved to t to first order (z + (t - t_j) dz); any other time (another step, the start,
 * a master whose accumulated time drifted off the grid) is summed by Horner as above. The
 * blocks live in the FMU's cache (model_cache), keyed on the parameters, h and the block. */
#include "model.h"
#include "numerics.h"

#include <float.h>

#define ISO_MAX 2000 /* sinusoids at most */
#define ISO_N0 0.1   /* cycles/m, ISO 8608 reference spatial frequency */
#define ISO_LANES 4  /* L, lanes (sub-grids); cosim/reference.py ISO_LANES */
/* w: lane base frequencies nu_r = (n_min + (r + s_r) dn) speed [Hz] (L), the lane spacing
 * L dn speed [Hz] (1), then per term m the L real parts and the L imaginary parts of c_k.
 * iw[0]: the number of terms per lane (0 unless the ISO road is initialized). */
#define ISO_TERMS ((ISO_MAX + ISO_LANES - 1) / ISO_LANES)
#define ISO_HEAD (ISO_LANES + 1)
#define W_STEP (ISO_HEAD + 2 * ISO_LANES * ISO_TERMS) /* the last step's size (0: none) */
#define W_GRID (W_STEP + 1) /* the blocks' step: the first step's size (0: none yet) */
#define GRID_RTOL 1e-9      /* a step this close to the grid's is the grid's (a master's h */
                            /* computed as t_k+1 - t_k differs from it in the last bits) */
#define ISO_WORK (W_GRID + 1)
#if N_WORK_REAL < ISO_WORK
#error "n_work_real in road/variables.toml is too small for ISO_MAX sinusoids"
#endif
#define BUMP_OVERLAP 1000 /* bumps under the tire at once, at most (bump_length / spacing) */

#define ISO_FFT 2048 /* FFT length of a block: ISO_FFT - terms + 1 >= 1549 grid times */
/* The cache (model_cache): the key (the parameters the blocks come from), the kernels' step,
 * the block of those kernels (number, length; length 0: none), then the arrays. */
enum { C_KEY = 0, C_NKEY = 13, C_HB = C_NKEY, C_BLOCK, C_J, C_HEAD };
#define C_TW C_HEAD                              /* twiddles, ISO_FFT */
#define C_G (C_TW + ISO_FFT)                     /* spectra of g_r, per lane 2 ISO_FFT */
#define C_H (C_G + ISO_LANES * 2 * ISO_FFT)      /* spectra of h_r, per lane 2 ISO_FFT */
#define C_SZ (C_H + ISO_LANES * 2 * ISO_FFT)     /* conj sum_r Y_r G_r, 2 ISO_FFT */
#define C_SD (C_SZ + 2 * ISO_FFT)                /* conj sum_r Y_r H_r, 2 ISO_FFT */
#define C_Y (C_SD + 2 * ISO_FFT)                 /* a lane's y_m, then Y_r, 2 ISO_FFT */
#define C_TZ (C_Y + 2 * ISO_FFT)                 /* the block's z_r, ISO_FFT */
#define C_TDZ (C_TZ + ISO_FFT)                   /* the block's dz_r, ISO_FFT */
#define ISO_CACHE (C_TDZ + ISO_FFT)
#if N_CACHE_REAL < ISO_CACHE
#error "n_cache_real in road/variables.toml is too small for the ISO road's blocks"
#endif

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
    d->w[W_STEP] = 0.0;
    d->w[W_GRID] = 0.0;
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

/* The parameters the ISO road's coefficients come from, as the cache's key. */
static void iso_key(const ModelData *d, double *key)
{
    const double *r = d->r;
    const int *i = d->i;
    double k[C_NKEY] = {i[I_profile], i[I_iso_class], i[I_iso_count], i[I_iso_seed],
                        i[I_track], r[R_speed], r[R_iso_scale], r[R_n_min], r[R_n_max],
                        r[R_coherence_decay], r[R_track_width], r[R_delay], d->iw[0]};
    memcpy(key, k, sizeof(k));
}

/* The kernels of the step h: the spectra of g_r(k) and h_r(k) = (nu_r - k Omega) g_r(k),
 * k = 0 .. J - 1 at index k and k = -(terms - 1) .. -1 at index ISO_FFT + k. */
static void iso_kernels(const double *w, int terms, double h, double *c)
{
    double th2 = 0.5 * w[ISO_LANES] * h;
    int lane, k;
    for (lane = 0; lane < ISO_LANES; lane++) {
        double *g = c + C_G + 2 * ISO_FFT * lane, *hk = c + C_H + 2 * ISO_FFT * lane;
        double phi = w[lane] * h;
        for (k = 0; k < ISO_FFT; k++) {
            double kk = k < ISO_FFT - terms + 1 ? (double)k : (double)(k - ISO_FFT);
            double f = w[lane] - kk * w[ISO_LANES];
            cosim_cis_cycles(cosim_cycles_of(phi, kk) - cosim_cycles_of(th2, kk * kk),
                             g + 2 * k, g + 2 * k + 1);
            hk[2 * k] = f * g[2 * k];
            hk[2 * k + 1] = f * g[2 * k + 1];
        }
        cosim_fft(ISO_FFT, g, c + C_TW);
        cosim_fft(ISO_FFT, hk, c + C_TW);
    }
    c[C_HB] = h;
    c[C_J] = 0.0; /* the block was of other kernels */
}

/* Block b of z_r, dz_r at the model times t_a + j h, t_a = b J h, j < J, from the kernels of
 * h. With
 * Z_j = sum_r (y_r * g_r)_j and (nu_r + m Omega) = (nu_r + j Omega) - (j - m) Omega, the
 * derivative's sum is j Omega Z_j + sum_r (y_r * h_r)_j: one forward FFT per lane, two
 * inverse ones (conj(FFT(conj S)), the conj taken when S is summed). */
static void iso_block(const ModelData *d, int terms, double b, double *c)
{
    const double *w = d->w, *cf = d->w + ISO_HEAD;
    int n = ISO_FFT - terms + 1;
    double h = c[C_HB], th2 = 0.5 * w[ISO_LANES] * h, tau = b * n * h - d->r[R_delay];
    double *sz = c + C_SZ, *sd = c + C_SD, *y = c + C_Y;
    double om_tau = cosim_cycles_of(w[ISO_LANES], tau), scale = 1.0 / ISO_FFT;
    int lane, m, k, j;
    memset(sz, 0, 4 * ISO_FFT * sizeof(double));
    for (lane = 0; lane < ISO_LANES; lane++) {
        const double *g = c + C_G + 2 * ISO_FFT * lane, *hk = c + C_H + 2 * ISO_FFT * lane;
        double base = cosim_cycles_of(w[lane], tau), phi = w[lane] * h;
        memset(y, 0, 2 * ISO_FFT * sizeof(double));
        for (m = 0; m < terms; m++) {
            double cr, ci, re = cf[2 * ISO_LANES * m + lane];
            double im = cf[2 * ISO_LANES * m + ISO_LANES + lane], dm = (double)m;
            cosim_cis_cycles(base + cosim_cycles_of(om_tau, dm) + cosim_cycles_of(th2, dm * dm)
                             + cosim_cycles_of(phi, dm), &cr, &ci);
            y[2 * m] = re * cr - im * ci;
            y[2 * m + 1] = re * ci + im * cr;
        }
        cosim_fft(ISO_FFT, y, c + C_TW);
        for (k = 0; k < 2 * ISO_FFT; k += 2) { /* conj(Y G), conj(Y H) summed */
            sz[k] += y[k] * g[k] - y[k + 1] * g[k + 1];
            sz[k + 1] -= y[k] * g[k + 1] + y[k + 1] * g[k];
            sd[k] += y[k] * hk[k] - y[k + 1] * hk[k + 1];
            sd[k + 1] -= y[k] * hk[k + 1] + y[k + 1] * hk[k];
        }
    }
    cosim_fft(ISO_FFT, sz, c + C_TW); /* conj of N times the convolutions */
    cosim_fft(ISO_FFT, sd, c + C_TW);
    for (j = 0; j < n; j++) {
        /* p = e^(j pi th j^2); Z = conj(sz) / N, D = j Omega Z + conj(sd) / N;
         * z = Re(p Z), dz = Re(j 2 pi p D) = -2 pi Im(p D) */
        double pr, pi, dj = (double)j, zr, zi, dr, di;
        cosim_cis_cycles(cosim_cycles_of(th2, dj * dj), &pr, &pi);
        zr = sz[2 * j] * scale;
        zi = -sz[2 * j + 1] * scale;
        dr = sd[2 * j] * scale + dj * w[ISO_LANES] * zr;
        di = -sd[2 * j + 1] * scale + dj * w[ISO_LANES] * zi;
        c[C_TZ + j] = pr * zr - pi * zi;
        c[C_TDZ + j] = -2.0 * COSIM_PI * (pr * di + pi * dr);
    }
    c[C_BLOCK] = b;
    c[C_J] = n;
}

/* z_r, dz_r at the model time t from its block of the grid step h (built if the cache does
 * not hold it); 0 when there is no grid (h 0) or t is not on it (Horner then). */
static int iso_from_block(const ModelData *d, int terms, double t, double h, double *c,
                          double *z, double *dz)
{
    double key[C_NKEY], k, b, tj, dt;
    int n = ISO_FFT - terms + 1, j;
    if (!(h > 0.0)) return 0;
    k = floor(t / h + 0.5);
    if (!(fabs(k) < 4503599627370496.0)) return 0; /* 2^52: k h no grid any more */
    b = floor(k / n);
    j = (int)(k - b * n);
    tj = b * n * h + j * h;
    dt = t - tj;
    if (j < 0 || j >= n || !(fabs(dt) <= 4.0 * DBL_EPSILON * fabs(t))) return 0;
    iso_key(d, key);
    if (memcmp(key, c + C_KEY, sizeof(key)) != 0) { /* new parameters: an empty cache */
        memset(c, 0, C_HEAD * sizeof(double));
        memcpy(c + C_KEY, key, sizeof(key));
        cosim_fft_twiddles(ISO_FFT, c + C_TW);
    }
    if (c[C_HB] != h) iso_kernels(d->w, terms, h, c);
    if (c[C_J] != n || c[C_BLOCK] != b) iso_block(d, terms, b, c);
    *z = c[C_TZ + j] + dt * c[C_TDZ + j];
    *dz = c[C_TDZ + j];
    return 1;
}

/* The step's size, and the first one's as the grid's: the FMU state's. */
ModelStatus model_step(ModelData *d, double t, double h, void *ctx)
{
    (void)t;
    (void)ctx;
    d->w[W_STEP] = h;
    if (d->w[W_GRID] == 0.0) d->w[W_GRID] = h;
    return MODEL_OK;
}

/* The blocks' step for the outputs after the last step: the grid's, if that step was it. */
static double grid_step(const ModelData *d)
{
    double h = d->w[W_STEP], g = d->w[W_GRID];
    return g > 0.0 && fabs(h - g) <= GRID_RTOL * g ? g : 0.0;
}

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
    double *r = d->r, *c = model_cache(ctx);
    double t = d->time - r[R_delay], z = 0.0, dz = 0.0;
    if (d->i[I_profile] == 1 && r[R_bump_length] > 0.0) {
        bumps(r, d->i[I_bump_count], t, &z, &dz);
    } else if (d->i[I_profile] == 2) {
        int terms = d->iw[0];
        if (terms > 0 && terms <= ISO_TERMS
            && (c == NULL || !iso_from_block(d, terms, d->time, grid_step(d), c, &z, &dz)))
            iso_road(d->w, terms, t, &z, &dz);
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
