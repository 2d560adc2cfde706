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
    a->n_refresh = a->n_refresh_rejected = a->n_refresh_dropped = 0;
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

/* PhysicalAdaptation._measure: the noise estimate and the design ladder */
static void measure(admc_adapt *a, const admc_kalman *kf, int *request) {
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
    a->kf_pending = *kf; /* the state redesigned carries over, now */
    a->requested_sigma = level;
    a->requested_rate = level > a->quiet_sigma ? a->quiet_rate : a->full_rate;
    a->requested_mass = a->kf_mass;
    a->pending_kind = ADMC_KIND_NOISE;
    a->pending = ADMC_PENDING_REQUESTED;
    *request |= ADMC_REQUEST_REFRESH;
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
    } else if (a->pending == ADMC_PENDING_REQUESTED) {
        a->n_refresh_dropped++; /* Python never answered the request: decided again later */
    }
    a->pending = ADMC_PENDING_NONE;
}

void admc_adapt_update(admc_adapt *a, admc_kalman *kf, admc_pid *pid, int *request) {
    int mode;
    double mass, tolerance, m, scale, force, u0;
    if (a->measured && a->adapt) measure(a, kf, request);
    if (kf->fault != ADMC_KF_OK && kf->fault != ADMC_KF_RESYNC) return; /* faulty: hold */
    mode = a->quiet ? ADMC_MODE_NOMINAL : supervise(a, kf->innovation, request);
    mass = estimate_mass(a, kf->u_prev, kf->x[1]);
    if (!a->adapt) return;
    kf->fast = mode == ADMC_MODE_DISTURBANCE;
    /* quiet: a refresh needs a large change; once the model has left m0 it follows finely */
    tolerance = (a->quiet && a->model_mass == a->m0) ? a->quiet_tolerance : a->tolerance;
    if (a->estimate_mass && a->pending == ADMC_PENDING_NONE && admc_adapt_trusted(a) &&
        fabs(mass / a->model_mass - 1.0) > tolerance) {
        a->kf_pending = *kf; /* the state with_mass carries over, now */
        a->requested_mass = mass;
        a->pending_kind = ADMC_KIND_MASS;
        a->pending = ADMC_PENDING_REQUESTED;
        *request |= ADMC_REQUEST_REFRESH;
    }
    m = a->model_mass;
    scale = m / a->m0; /* PID.set_gain_scale */
    if (0.0 < scale && scale < ADMC_MAX_MAGNITUDE) pid->gain_scale = scale;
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
        (long)offsetof(admc_adapt, n_refresh_dropped),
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
