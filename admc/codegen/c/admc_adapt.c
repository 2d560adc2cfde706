/* admc: the default ADMC's per-sample adaptation; see admc_adapt.h. */
#include "admc_cascade.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

static double py_max(double a, double b) { return b > a ? b : a; }
static double py_min(double a, double b) { return b < a ? b : a; }

void admc_adapt_configure(admc_adapt *a, const double *v) {
    memset(a, 0, sizeof(*a));
    a->m0 = v[0];
    a->g = v[1];
    a->tolerance = v[2];
    a->quiet_tolerance = v[3];
    a->ff_beta = v[4];
    a->quiet = v[5] != 0.0;
    a->adapt = v[6] != 0.0;
    a->feed_forward = v[7] != 0.0;
    a->estimate_mass = v[8] != 0.0;
    a->drift = v[9];
    a->threshold = v[10];
    a->hold = (long)v[11];
    a->sup_warmup = (long)v[12];
    a->me_nominal = v[13];
    a->me_dt = v[14];
    a->me_g = v[15];
    a->me_beta = v[16];
    a->me_settled = v[17];
    a->me_low = v[18];
    a->me_high = v[19];
    a->lam = v[20];
    a->rho = v[21];
    a->trace_max = v[22];
    a->me_warmup = (long)v[23];
    a->kf_mass = v[24];
    a->kf_g = v[25];
    a->measured = v[26] != 0.0;
    a->nz_sigma0 = v[27];
    a->nz_clip = v[28];
    a->nz_cap_floor = v[29];
    a->nz_per_sigma = v[30];
    a->nz_down = v[31];
    a->nz_up = v[32];
    a->nz_min_sigma = v[33];
    a->quiet_sigma = v[34];
    a->quiet_rate = v[35];
    a->full_rate = v[36];
    a->ff_tau = v[37];
    a->dt = v[38];
    a->nz_window = (long)v[39];
    a->kf_dt = v[40];
    a->kf_rate_noise = v[41];
    a->kf_gate = v[42];
    a->kf_min_gate = v[43];
    a->kf_sigma = v[44];
    a->kf_rate = v[45];
    a->kf_rate_fast = v[46];
    a->pid_tf = v[47];
    admc_adapt_reset(a);
}

void admc_adapt_reset(admc_adapt *a) { /* PhysicalAdaptation.reset */
    /* ChangeSupervisor.reset */
    a->mode = ADMC_MODE_NOMINAL;
    a->sup_k = 0;
    a->g_pos = a->g_neg = 0.0;
    a->left = 0;
    a->n_switches = 0;
    a->n_switches_total = a->n_switches_lost = 0;
    /* EffectiveMassEstimator.reset: RLS(1, lam, rho, theta0=[m0]) */
    a->theta = a->me_nominal;
    a->d = a->rho;
    a->trace = 1.0 * a->rho;
    a->rls_updates = a->rls_rejected = a->rls_bounded = 0;
    a->me_u = NAN;
    a->me_a = 0.0;
    a->me_v_prev = NAN;
    a->me_n = 0;
    a->model_mass = a->m0;
    a->pending = ADMC_PENDING_NONE;
    a->force_ff = 0.0;
    a->requested_mass = a->pending_mass = NAN;
    a->n_refresh = a->n_refresh_rejected = 0;
    /* SensorNoiseEstimator.reset, and the design at the declared noise */
    a->nz_mean = a->nz_sigma0 * a->nz_per_sigma;
    a->nz_y1 = a->nz_y2 = NAN;
    a->nz_last = NAN;
    a->nz_suspect = 0;
    a->nz_n = 0;
    a->design_sigma = a->nz_sigma0;
    a->requested_sigma = a->requested_rate = NAN;
    a->n_redesign = 0;
    a->pending_kind = ADMC_KIND_MASS;
}

/* ------------------------------------------------------------ ChangeSupervisor.update */
static void record_switch(admc_adapt *a, int *request) {
    a->n_switches_total++;
    if (a->n_switches < ADMC_SWITCHES) {
        a->switch_k[a->n_switches] = a->sup_k - 1;
        a->switch_mode[a->n_switches] = a->mode;
        a->n_switches++;
    } else {
        a->n_switches_lost++; /* only if Python never answered a request */
    }
    if (a->n_switches >= ADMC_SWITCHES / 2) *request |= ADMC_REQUEST_SWITCHES;
}

static int supervise(admc_adapt *a, double z, int *request) {
    a->sup_k++;
    if (a->sup_k <= a->sup_warmup || !(fabs(z) < 1e100)) return a->mode;
    a->g_pos = py_max(0.0, a->g_pos + z - a->drift);
    a->g_neg = py_max(0.0, a->g_neg - z - a->drift);
    if (a->g_pos > a->threshold || a->g_neg > a->threshold) {
        a->g_pos = a->g_neg = 0.0;
        a->left = a->hold;
        if (a->mode == ADMC_MODE_NOMINAL) {
            a->mode = ADMC_MODE_DISTURBANCE;
            record_switch(a, request);
        }
    } else if (a->left) {
        a->left--;
        if (!a->left) {
            a->mode = ADMC_MODE_NOMINAL;
            record_switch(a, request);
        }
    }
    return a->mode;
}

/* ------------------------------------------------------------ RLS._step, n = 1 */
static void rls_step(admc_adapt *a, double h0, double y) {
    double s, lam, ratio, inv_lam, d0, f0, al, v0, an, b0, gg, th, tr, norm2;
    int bounded;
    s = y;
    s += h0 * h0;
    if (!isfinite(s)) {
        a->rls_rejected++;
        return;
    }
    lam = a->lam;
    ratio = a->trace / a->trace_max;
    bounded = ratio > lam;
    if (bounded) lam = py_min(1.0, ratio);
    inv_lam = 1.0 / lam;
    /* Bierman's UD update, as admc.estimation.rls._bierman(1) writes it */
    d0 = a->d * inv_lam;
    f0 = h0;
    al = 1.0;
    v0 = d0 * f0;
    an = al + f0 * v0;
    d0 *= al / an;
    b0 = v0;
    al = an;
    gg = (y - h0 * a->theta) / al;
    th = a->theta + b0 * gg;
    tr = d0;
    norm2 = 0.0;
    norm2 += th * th;
    if (!(isfinite(al + tr) && norm2 < ADMC_MAX_MAGNITUDE * ADMC_MAX_MAGNITUDE)) {
        a->rls_rejected++;
        return;
    }
    a->d = d0;
    a->theta = th;
    a->trace = tr;
    a->rls_updates++;
    if (bounded) a->rls_bounded++;
}

/* ------------------------------------------------------------ EffectiveMassEstimator */
static double estimate_mass(admc_adapt *a, double thrust, double rate) {
    double accel, b;
    if (!(fabs(thrust) < ADMC_MAX_MAGNITUDE && fabs(rate) < ADMC_MAX_MAGNITUDE)) return a->theta;
    if (isnan(a->me_u)) {
        a->me_u = thrust;
        a->me_v_prev = rate;
        return a->theta;
    }
    accel = (rate - a->me_v_prev) / a->me_dt;
    a->me_v_prev = rate;
    b = a->me_beta;
    a->me_u += b * (thrust - a->me_u);
    a->me_a += b * (accel - a->me_a);
    rls_step(a, a->me_a + a->me_g, a->me_u);
    a->me_n++;
    return a->theta;
}

int admc_adapt_trusted(const admc_adapt *a) {
    double ratio = a->theta / a->me_nominal;
    return a->me_n >= a->me_warmup && a->trace < a->me_settled && a->me_low <= ratio &&
           ratio <= a->me_high;
}

/* ------------------------------------------------------------ SensorNoiseEstimator */
static double noise_update(admc_adapt *a, double y) {
    double y1, y2, d, m, cap;
    long w;
    if (a->nz_suspect) { /* after a rejected sample: a repeat is a frozen sensor's, perhaps */
        if (y == a->nz_last) return a->nz_mean / a->nz_per_sigma;
        a->nz_suspect = 0;
    }
    a->nz_last = y;
    y1 = a->nz_y1;
    y2 = a->nz_y2;
    a->nz_y2 = y1;
    a->nz_y1 = y;
    if (y1 == y1 && y2 == y2) { /* two valid readings before this one (NaN fails) */
        d = fabs(y - 2.0 * y1 + y2);
        m = a->nz_mean;
        cap = py_max(a->nz_clip * m, a->nz_cap_floor);
        if (d > cap) d = cap;
        a->nz_n++;
        w = a->nz_n < a->nz_window ? a->nz_n : a->nz_window;
        a->nz_mean = m + (d - m) / (double)w;
    }
    return a->nz_mean / a->nz_per_sigma;
}

/* ------------------------------------------------------------ the refreshed filter */
/* admc.estimation.riccati._solve3: w = [W | B] (3 x 9, rows), w[:, 3:] <- W^-1 B */
static int solve3(double w[3][9]) {
    int col, i, j, k, pivot;
    double p, f, s, tmp;
    for (col = 0; col < 3; col++) {
        pivot = col;
        for (i = col + 1; i < 3; i++)
            if (fabs(w[i][col]) > fabs(w[pivot][col])) pivot = i;
        if (pivot != col)
            for (j = 0; j < 9; j++) {
                tmp = w[col][j];
                w[col][j] = w[pivot][j];
                w[pivot][j] = tmp;
            }
        p = w[col][col];
        if (!(p != 0.0 && isfinite(p))) return -1;
        for (i = col + 1; i < 3; i++) {
            f = w[i][col] / p;
            for (j = col; j < 9; j++) w[i][j] = w[i][j] - f * w[col][j];
        }
    }
    for (col = 2; col >= 0; col--) {
        p = w[col][col];
        for (j = 3; j < 9; j++) {
            s = w[col][j];
            for (k = col + 1; k < 3; k++) s = s - w[col][k] * w[k][j];
            w[col][j] = s / p;
        }
    }
    return 0;
}

static void mul3(const double x[3][3], const double y[3][3], double out[3][3]) {
    int i, j, k;
    double s;
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) {
            s = 0.0;
            for (k = 0; k < 3; k++) s += x[i][k] * y[k][j];
            out[i][j] = s;
        }
}

static void transpose3(const double x[3][3], double out[3][3]) {
    int i, j;
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) out[i][j] = x[j][i];
}

/* out = x + (y + y') / 2 */
static void sym_add3(const double x[3][3], const double y[3][3], double out[3][3]) {
    int i, j;
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) out[i][j] = x[i][j] + 0.5 * (y[i][j] + y[j][i]);
}

int admc_filter_riccati(const double *A, const double *q, double r, double *P) {
    double a[3][3], g[3][3], h[3][3], w[3][9], m1[3][3], m2[3][3];
    double t1[3][3], t2[3][3], at[3][3], a_next[3][3], g_next[3][3], h_next[3][3];
    double s, change, size, d, e;
    int it, i, j, k;
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) {
            a[i][j] = A[3 * j + i]; /* A_0 = A' */
            g[i][j] = 0.0;
            h[i][j] = 0.0;
        }
    g[0][0] = 1.0 / r;
    for (i = 0; i < 3; i++) h[i][i] = q[i];
    for (it = 0; it < ADMC_RICCATI_ITERATIONS; it++) {
        for (i = 0; i < 3; i++) {
            for (j = 0; j < 3; j++) {
                s = 0.0;
                for (k = 0; k < 3; k++) s += g[i][k] * h[k][j];
                w[i][j] = i == j ? s + 1.0 : s;
            }
            for (j = 0; j < 3; j++) {
                w[i][3 + j] = a[i][j];
                w[i][6 + j] = g[i][j];
            }
        }
        if (solve3(w) != 0) return -1;
        for (i = 0; i < 3; i++)
            for (j = 0; j < 3; j++) {
                m1[i][j] = w[i][3 + j];
                m2[i][j] = w[i][6 + j];
            }
        mul3(a, m1, a_next);
        transpose3(a, at);
        mul3(a, m2, t1);
        mul3(t1, at, t2);
        sym_add3(g, t2, g_next);
        mul3(at, h, t1);
        mul3(t1, m1, t2);
        sym_add3(h, t2, h_next);
        change = 0.0;
        size = 0.0;
        for (i = 0; i < 3; i++)
            for (j = 0; j < 3; j++) {
                d = fabs(h_next[i][j] - h[i][j]);
                if (d > change) change = d;
                e = fabs(h_next[i][j]);
                if (!(e < HUGE_VAL)) return -1; /* NaN or inf: no solution */
                if (e > size) size = e;
            }
        memcpy(a, a_next, sizeof(a));
        memcpy(g, g_next, sizeof(g));
        memcpy(h, h_next, sizeof(h));
        if (change <= ADMC_RICCATI_TOLERANCE * size) {
            for (i = 0; i < 3; i++)
                for (j = 0; j < 3; j++) P[3 * i + j] = h[i][j];
            return 0;
        }
    }
    return -1;
}

/* VerticalKalman._design for one force_rate: the gain and the innovation variance */
static int design_gain(const double *A, double rate_noise, double rate, double sigma, double *K,
                       double *S) {
    double q[3], P[9], r;
    int i;
    r = sigma * sigma;
    q[0] = 0.0;
    q[1] = rate_noise * rate_noise;
    q[2] = rate * rate;
    if (admc_filter_riccati(A, q, r, P) != 0) return -1;
    *S = P[0] + r;
    for (i = 0; i < 3; i++) K[i] = P[3 * i] / *S;
    for (i = 0; i < 3; i++)
        if (!isfinite(K[i])) return -1;
    if (!(*S > 0 && isfinite(*S))) return -1;
    return 0;
}

/* admc._validate.real(name, v, low=low, max_abs=max_abs) accepts v */
static int in_range(double v, double low, double max_abs) {
    return v == v && isfinite(v) && !(v < low) && !(fabs(v) >= max_abs);
}

int admc_adapt_design(const admc_adapt *a, double mass, double sigma, double rate,
                      admc_kalman *out) {
    double A[9], B[3], K[3], K_fast[3], S, S_fast, h, m, half, fast, t, t_fast, scale;
    int i;
    fast = py_max(a->kf_rate_fast, rate); /* redesigned: force_rate_fast=max(fast, rate) */
    /* redesigned's real("mass", ...), VerticalKalman's real("sigma_y"/"force_rate"/...) */
    if (!in_range(mass, 1e-100, 1e6) || !in_range(sigma, 1e-100, 1e3) ||
        !in_range(rate, 1e-100, 1e6) || !in_range(fast, rate, 1e6))
        return -1;
    /* admc.estimation.kalman.force_model */
    m = mass;
    h = a->kf_dt;
    half = h * h / (2.0 * m);
    A[0] = 1.0, A[1] = h, A[2] = half;
    A[3] = 0.0, A[4] = 1.0, A[5] = h / m;
    A[6] = 0.0, A[7] = 0.0, A[8] = 1.0;
    B[0] = half, B[1] = h / m, B[2] = 0.0;
    if (design_gain(A, a->kf_rate_noise, rate, sigma, K, &S) != 0) return -1;
    if (design_gain(A, a->kf_rate_noise, fast, sigma, K_fast, &S_fast) != 0) return -1;
    scale = sqrt(S);
    t = py_max(a->kf_gate * scale, a->kf_min_gate);
    t_fast = py_max(a->kf_gate * sqrt(S_fast), a->kf_min_gate);
    for (i = 0; i < 9; i++) out->A[i] = A[i];
    for (i = 0; i < 3; i++) {
        out->B[i] = B[i];
        out->K[0][i] = K[i];
        out->K[1][i] = K_fast[i];
    }
    out->threshold[0] = t;
    out->threshold[1] = t_fast;
    out->scale[0] = scale;
    out->scale[1] = sqrt(S_fast);
    out->hover = mass * a->kf_g; /* QuadrotorParams.hover_thrust */
    return 0;
}

/* A refresh decided at this sample (PhysicalAdaptation.update / _measure): the filter for
 * (mass, sigma, rate) designed now, the state snapshot carried over as
 * VerticalKalman.redesigned does (F' = F + (m' - m) g), swapped in at the next sample; a
 * design that fails is counted and the last model kept (decided again later, as Python). */
static void prepare(admc_adapt *a, const admc_kalman *kf, double mass, double sigma,
                    double rate) {
    admc_kalman *p = &a->kf_pending;
    double shift;
    *p = *kf; /* the state redesigned carries over, now */
    if (admc_adapt_design(a, mass, sigma, rate, p) != 0) {
        /* with_mass's ValueError is counted; redesigned's for a noise level is not */
        if (a->pending_kind == ADMC_KIND_MASS) a->n_refresh_rejected++;
        a->pending = ADMC_PENDING_NONE;
        return;
    }
    shift = (mass - a->kf_mass) * a->kf_g;
    p->x[2] = p->x[2] + shift;
    p->f_avg = p->f_avg + shift;
    a->pending_mass = mass;
    a->pending = ADMC_PENDING_READY;
    if (a->pending_kind == ADMC_KIND_NOISE) { /* PhysicalAdaptation._measure's success */
        a->design_sigma = sigma;
        a->n_redesign++;
    }
    /* the design later refreshes start from (the pending filter's) */
    a->kf_sigma = sigma;
    a->kf_rate = rate;
    a->kf_rate_fast = py_max(a->kf_rate_fast, rate);
}

/* PhysicalAdaptation._measure: the noise estimate and the design ladder */
static void measure(admc_adapt *a, const admc_kalman *kf) {
    double sigma, level;
    if (kf->fault != ADMC_KF_OK && kf->fault != ADMC_KF_RESYNC) { /* skip() */
        a->nz_y1 = a->nz_y2 = NAN;
        a->nz_suspect = 1;
        return;
    }
    sigma = noise_update(a, kf->last_y);
    if (2 * a->nz_n < a->nz_window || a->pending != ADMC_PENDING_NONE) return;
    level = a->design_sigma;
    while (sigma > a->nz_up * level && level < ADMC_MAX_MAGNITUDE) level *= 2.0;
    while (sigma < a->nz_down * level && level / 2.0 >= a->nz_min_sigma) level /= 2.0;
    if (level == a->design_sigma) return;
    a->requested_sigma = level;
    a->requested_rate = level > a->quiet_sigma ? a->quiet_rate : a->full_rate;
    a->requested_mass = a->kf_mass;
    a->pending_kind = ADMC_KIND_NOISE;
    prepare(a, kf, a->kf_mass, level, a->requested_rate);
}

/* ------------------------------------------------------------ PhysicalAdaptation */
void admc_adapt_swap(admc_adapt *a, admc_kalman *kf) {
    if (a->pending == ADMC_PENDING_READY) {
        a->kf_pending.u_prev = kf->u_prev; /* the thrust applied since the snapshot */
        *kf = a->kf_pending;
        if (a->pending_kind == ADMC_KIND_NOISE) { /* the schedule follows the level in use */
            a->quiet = a->design_sigma > a->quiet_sigma;
            a->ff_beta = a->dt / (a->dt + a->ff_tau * a->design_sigma / 0.02);
        } else {
            a->kf_mass = a->pending_mass;
            a->model_mass = a->pending_mass;
            a->n_refresh++;
        }
    }
    a->pending = ADMC_PENDING_NONE;
}

void admc_adapt_update(admc_adapt *a, admc_kalman *kf, admc_pid *pid, int *request) {
    int mode;
    double mass, tolerance, m, scale, force, u0, tf;
    if (a->measured && a->adapt) measure(a, kf);
    if (kf->fault != ADMC_KF_OK && kf->fault != ADMC_KF_RESYNC) return; /* faulty: hold */
    mode = a->quiet ? ADMC_MODE_NOMINAL : supervise(a, kf->innovation, request);
    mass = estimate_mass(a, kf->u_prev, kf->x[1]);
    if (!a->adapt) return;
    kf->fast = mode == ADMC_MODE_DISTURBANCE;
    /* quiet: a refresh needs a large change; once the model has left m0 it follows finely */
    tolerance = (a->quiet && a->model_mass == a->m0) ? a->quiet_tolerance : a->tolerance;
    if (a->estimate_mass && a->pending == ADMC_PENDING_NONE && admc_adapt_trusted(a) &&
        fabs(mass / a->model_mass - 1.0) > tolerance) {
        a->requested_mass = mass;
        a->pending_kind = ADMC_KIND_MASS;
        prepare(a, kf, mass, a->kf_sigma, a->kf_rate);
    }
    m = a->model_mass;
    scale = m / a->m0; /* PID.set_gain_scale */
    if (0.0 < scale && scale < ADMC_MAX_MAGNITUDE) pid->gain_scale = scale;
    if (a->pid_tf > 0.0 && 0.0 < scale && scale < ADMC_MAX_MAGNITUDE) { /* set_filter_scale */
        tf = a->pid_tf * scale;
        pid->a_d = tf / (tf + pid->dt);
        pid->b_d = pid->kd / (tf + pid->dt);
    }
    if (a->feed_forward && !a->quiet) {
        force = kf->x[2];
        if (mode == ADMC_MODE_DISTURBANCE) {
            a->force_ff = force;
        } else {
            a->force_ff += a->ff_beta * (force - a->force_ff);
        }
        u0 = m * a->g - a->force_ff;
        if (isfinite(u0) && fabs(u0) < ADMC_MAX_MAGNITUDE) pid->offset = u0; /* set_feed_forward */
    }
}

int admc_adapt_offsets(long *out, int n) {
    const long off[] = {
        (long)offsetof(admc_adapt, mode),
        (long)offsetof(admc_adapt, model_mass),
        (long)offsetof(admc_adapt, theta),
        (long)offsetof(admc_adapt, requested_mass),
        (long)offsetof(admc_adapt, pending),
        (long)offsetof(admc_adapt, n_refresh),
        (long)offsetof(admc_adapt, n_refresh_rejected),
        (long)offsetof(admc_adapt, switch_k),
        (long)offsetof(admc_adapt, switch_mode),
        (long)offsetof(admc_adapt, n_switches),
        (long)offsetof(admc_adapt, n_switches_total),
        (long)offsetof(admc_adapt, n_switches_lost),
        (long)offsetof(admc_adapt, force_ff),
        (long)offsetof(admc_adapt, me_n),
        (long)offsetof(admc_adapt, trace),
        (long)offsetof(admc_adapt, g_pos),
        (long)offsetof(admc_adapt, g_neg),
        (long)offsetof(admc_adapt, pending_kind),
        (long)offsetof(admc_adapt, requested_sigma),
        (long)offsetof(admc_adapt, requested_rate),
        (long)offsetof(admc_adapt, design_sigma),
        (long)offsetof(admc_adapt, n_redesign),
        (long)offsetof(admc_adapt, nz_mean),
    };
    int count = (int)(sizeof(off) / sizeof(off[0])), i;
    if (n < count) count = n;
    for (i = 0; i < count; i++) out[i] = off[i];
    return count;
}
