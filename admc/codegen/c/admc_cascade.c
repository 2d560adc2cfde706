/* admc: the PID, the vertical Kalman filter and the cascade sample; see admc_cascade.h. */
#include "admc_cascade.h"

#include <math.h>
#include <string.h>

static double py_max(double a, double b) { return b > a ? b : a; }
static double py_min(double a, double b) { return b < a ? b : a; }

size_t admc_cascade_size(void) { return sizeof(admc_cascade); }

/* ------------------------------------------------------------------ PID (models/pid.py) */
void admc_pid_configure(admc_pid *pid, const double *g) {
    memset(pid, 0, sizeof(*pid));
    pid->kp = g[0];
    pid->ki = g[1];
    pid->kd = g[2];
    pid->dt = g[3];
    pid->u_min = g[4];
    pid->u_max = g[5];
    pid->beta = g[6];
    pid->a_d = g[7];
    pid->b_d = g[8];
    pid->k_t = g[9];
    pid->u_offset = g[10];
    pid->anti_windup = g[11] != 0.0;
    admc_pid_reset(pid);
}

void admc_pid_reset(admc_pid *pid) { /* PID.reset */
    pid->offset = pid->u_offset;
    pid->gain_scale = 1.0;
    pid->integrate = 1;
    pid->integral = 0.0;
    pid->derivative = 0.0;
    pid->has_y_prev = 0;
    pid->y_prev = 0.0;
    pid->last_unsaturated = pid->u_offset;
    pid->last_output = py_min(py_max(pid->u_offset, pid->u_min), pid->u_max);
    pid->last_held = 0;
}

double admc_pid_step(admc_pid *pid, double y, double r) { /* PID.step */
    double e, y_prev, s, v, u;
    if (!(fabs(y) < ADMC_MAX_MAGNITUDE && fabs(r) < ADMC_MAX_MAGNITUDE)) {
        pid->last_held = 1;
        return pid->last_output;
    }
    pid->last_held = 0;
    e = r - y;
    y_prev = pid->has_y_prev ? pid->y_prev : y;
    s = pid->gain_scale;
    pid->derivative = pid->a_d * pid->derivative - s * pid->b_d * (y - y_prev);
    v = pid->offset + s * pid->kp * (pid->beta * r - y) + pid->integral + pid->derivative;
    u = py_min(py_max(v, pid->u_min), pid->u_max);
    if (pid->integrate) pid->integral += s * pid->ki * pid->dt * e;
    if (pid->anti_windup && pid->integrate) pid->integral += pid->k_t * (u - v);
    pid->y_prev = y;
    pid->has_y_prev = 1;
    pid->last_unsaturated = v;
    pid->last_output = u;
    return u;
}

void admc_pid_shift_origin(admc_pid *pid, double delta) { /* PID.shift_origin */
    if (fabs(delta) < ADMC_MAX_MAGNITUDE && pid->has_y_prev) pid->y_prev += delta;
}

void admc_pid_record_applied(admc_pid *pid, double u) { /* PID.record_applied */
    if (!isfinite(u)) return;
    if (pid->anti_windup && pid->integrate) pid->integral += pid->k_t * (u - pid->last_output);
    pid->last_output = u;
}

/* ------------------------------------------------------------------ Kalman (vertical.py) */
void admc_kalman_configure(admc_kalman *kf, const double *k) {
    memset(kf, 0, sizeof(*kf));
    admc_kalman_design(kf, k);
    admc_kalman_reset(kf, 0, 0.0);
}

void admc_kalman_design(admc_kalman *kf, const double *k) {
    int i;
    for (i = 0; i < 9; i++) kf->A[i] = k[i];
    for (i = 0; i < 3; i++) {
        kf->B[i] = k[9 + i];
        kf->K[0][i] = k[12 + i];
        kf->K[1][i] = k[15 + i];
    }
    kf->threshold[0] = k[18];
    kf->threshold[1] = k[19];
    kf->scale[0] = k[20];
    kf->scale[1] = k[21];
    kf->smooth = k[22];
    kf->hover = k[23];
    kf->stuck_tolerance = k[24];
    kf->stuck_samples = (int)k[25];
    kf->resync_samples = (int)k[26];
}

void admc_kalman_reset(admc_kalman *kf, int has_y, double y) { /* VerticalKalman.reset */
    kf->x[0] = has_y ? y : 0.0;
    kf->x[1] = kf->x[2] = 0.0;
    kf->started = has_y;
    kf->u_prev = kf->hover;
    kf->last_y = NAN;
    kf->repeats = 0;
    kf->outliers = 0;
    kf->fault = ADMC_KF_OK;
    memset(kf->counts, 0, sizeof(kf->counts));
    kf->fast = 0;
    kf->innovation = 0.0;
    kf->jump = 0;
    kf->nu_prev = NAN;
    kf->resync_shift = 0.0;
    kf->v_avg = 0.0;
    kf->f_avg = 0.0;
}

static int faulty(const admc_kalman *kf) {
    return kf->fault != ADMC_KF_OK && kf->fault != ADMC_KF_RESYNC;
}

static void mark(admc_kalman *kf, int fault) {
    kf->fault = fault;
    kf->counts[fault]++;
}

static double predict(admc_kalman *kf, double p0, double p1, double p2, int fault) {
    /* VerticalKalman._predict: entering an invalid or stuck fault, the slow averages */
    if (fault != ADMC_KF_OUTLIER && kf->fault != ADMC_KF_INVALID && kf->fault != ADMC_KF_STUCK) {
        p1 = kf->v_avg;
        p2 = kf->f_avg;
    }
    kf->x[0] = p0;
    kf->x[1] = p1;
    kf->x[2] = p2;
    mark(kf, fault);
    return p0;
}

double admc_kalman_update(admc_kalman *kf, double y) { /* VerticalKalman.update */
    double x0, x1, x2, du, p0, p1, p2, nu, threshold, nu_prev = kf->nu_prev;
    const double *A = kf->A, *B = kf->B, *k;
    int fast, fault;
    kf->resync_shift = 0.0;
    kf->nu_prev = NAN;
    if (!kf->started) {
        if (fabs(y) < ADMC_MAX_MAGNITUDE) {
            kf->x[0] = y;
            kf->x[1] = kf->x[2] = 0.0;
            kf->started = 1;
            kf->last_y = y;
            mark(kf, ADMC_KF_OK);
        } else {
            mark(kf, ADMC_KF_INVALID);
        }
        return kf->x[0];
    }
    x0 = kf->x[0];
    x1 = kf->x[1];
    x2 = kf->x[2];
    du = kf->u_prev - kf->hover;
    p0 = A[0] * x0 + A[1] * x1 + A[2] * x2 + B[0] * du;
    p1 = A[3] * x0 + A[4] * x1 + A[5] * x2 + B[1] * du;
    p2 = A[6] * x0 + A[7] * x1 + A[8] * x2 + B[2] * du;
    if (!(fabs(y) < ADMC_MAX_MAGNITUDE)) return predict(kf, p0, p1, p2, ADMC_KF_INVALID);
    if (y == kf->last_y) {
        kf->repeats++;
    } else {
        kf->repeats = 0;
        kf->last_y = y;
    }
    if (kf->repeats >= kf->stuck_samples - 1 && fabs(y - p0) > kf->stuck_tolerance)
        return predict(kf, p0, p1, p2, ADMC_KF_STUCK);
    nu = y - p0;
    fast = kf->fast ? 1 : 0;
    threshold = kf->threshold[fast];
    kf->innovation = nu / kf->scale[fast];
    fault = ADMC_KF_OK;
    if (fabs(nu) > threshold) {
        /* a jump: twice the gate, or the whole gate in one sample (NaN: False) */
        if (kf->outliers == 0)
            kf->jump = fabs(nu) > 2.0 * threshold || fabs(nu - nu_prev) > threshold;
        kf->outliers++;
        if (kf->outliers >= kf->resync_samples) {
            kf->x[0] = y;
            kf->x[1] = p1;
            kf->x[2] = p2;
            kf->outliers = 0;
            kf->resync_shift = nu;
            mark(kf, ADMC_KF_RESYNC);
            return y;
        }
        if (kf->jump) return predict(kf, p0, p1, p2, ADMC_KF_OUTLIER);
        kf->nu_prev = nu;
        nu = nu > 0 ? threshold : -threshold;
        fault = ADMC_KF_OUTLIER;
    } else {
        kf->outliers = 0;
        kf->nu_prev = nu;
    }
    k = kf->K[fast];
    x0 = p0 + k[0] * nu;
    x1 = p1 + k[1] * nu;
    x2 = p2 + k[2] * nu;
    kf->x[0] = x0;
    kf->x[1] = x1;
    kf->x[2] = x2;
    if (fault == ADMC_KF_OK) {
        double b = kf->smooth;
        kf->v_avg += b * (x1 - kf->v_avg);
        kf->f_avg += b * (x2 - kf->f_avg);
    }
    mark(kf, fault);
    return x0;
}

void admc_kalman_record_applied(admc_kalman *kf, double u) {
    if (fabs(u) < ADMC_MAX_MAGNITUDE) kf->u_prev = u;
}

/* ------------------------------------------------------------------ cascade (sim/cascade.py) */
/* flags: filter_pid | condition << 1 (Cascade's filter_pid and condition) */
void admc_cascade_configure(admc_cascade *c, int has_outer, int has_estimator, int flags) {
    c->has_outer = has_outer;
    c->has_estimator = has_estimator;
    c->filter_pid = flags & 1;
    c->condition = (flags >> 1) & 1;
    c->clamped = 0;
    c->command_before = NAN;
    c->n_faults = 0;
    c->last_command = NAN;
    c->request = 0;
    c->has_adapt = 0;
}

void admc_cascade_adapt_configure(admc_cascade *c, const double *v) {
    admc_adapt_configure(&c->adapt, v);
    c->has_adapt = c->has_estimator;
}

double admc_cascade_step(admc_cascade *c, double y, const double *setpoint, int n_setpoint) {
    double h, command, y_pid;
    int rejected;
    if (!c->has_estimator) {
        if (!c->has_outer) return admc_pid_step(&c->pid, y, setpoint[0]);
        command = admc_dmc_step(&c->dmc, y, setpoint, n_setpoint);
        c->last_command = command;
        return admc_pid_step(&c->pid, y, command);
    }
    if (c->has_adapt) admc_adapt_swap(&c->adapt, &c->kf); /* last sample's refresh */
    h = admc_kalman_update(&c->kf, y);
    rejected = faulty(&c->kf);
    c->pid.integrate = !rejected;
    if (rejected) c->n_faults++;
    if (c->has_adapt) admc_adapt_update(&c->adapt, &c->kf, &c->pid, &c->request);
    /* the PID on the raw sensor never sees a rejected sample: the filter's prediction then */
    y_pid = (c->filter_pid || rejected) ? h : y;
    if (!c->has_outer) return admc_pid_step(&c->pid, y_pid, setpoint[0]);
    /* Cascade.step: the thrust rows follow the PID's gains (the loop C_y G is unchanged) */
    if (c->pid.gain_scale != c->dmc.aux_scale) admc_dmc_set_output_scale(&c->dmc, c->pid.gain_scale);
    if (c->kf.resync_shift != 0.0) { /* Cascade.step: the loop re-referenced to the jump */
        admc_dmc_shift_origin(&c->dmc, c->kf.resync_shift);
        admc_pid_shift_origin(&c->pid, c->kf.resync_shift);
    }
    c->command_before = c->dmc.u_prev; /* for the conditioning */
    command = admc_dmc_step(&c->dmc, h, setpoint, n_setpoint);
    c->last_command = command;
    return admc_pid_step(&c->pid, y_pid, command);
}

void admc_cascade_record_applied(admc_cascade *c, double thrust) {
    const admc_pid *p = &c->pid;
    double gap, k;
    int side, run;
    admc_pid_record_applied(&c->pid, thrust);
    if (c->has_estimator) admc_kalman_record_applied(&c->kf, thrust);
    if (c->has_outer) admc_dmc_record_output(&c->dmc, thrust);
    /* Cascade._condition: once clamped on one side for ADMC_CONDITION_SAMPLES samples, the
     * effective command r - (v - u) / (s kp beta) to the DMC (the PID on the estimate), or the
     * command before this sample's move if the move deepens the clamp (the raw sensor) */
    if (!(c->condition && c->has_estimator)) return;
    gap = p->last_unsaturated - thrust;
    if (!c->has_outer || p->last_held || !(fabs(gap) < ADMC_MAX_MAGNITUDE)) {
        c->clamped = 0;
        return;
    }
    side = (gap > ADMC_CLAMP_TOL) - (gap < -ADMC_CLAMP_TOL);
    run = c->clamped;
    run = run * side > 0 ? run + side : side;
    c->clamped = run;
    if (!(run >= ADMC_CONDITION_SAMPLES || run <= -ADMC_CONDITION_SAMPLES) ||
        !isfinite(c->last_command))
        return;
    if (!c->filter_pid) {
        if (isfinite(c->command_before) && (c->last_command - c->command_before) * side > 0.0)
            admc_dmc_record_applied(&c->dmc, c->command_before);
        return;
    }
    k = p->gain_scale * p->kp * p->beta;
    if (k > 0.0) admc_dmc_record_applied(&c->dmc, c->last_command - gap / k);
}

/* Byte offsets of a cascade's parts and fields a binding reads (admc/codegen/binding.py). */
long admc_cascade_parts(int which) {
    switch (which) {
    case 0: return (long)offsetof(admc_cascade, pid);
    case 1: return (long)offsetof(admc_cascade, kf);
    case 2: return (long)offsetof(admc_cascade, n_faults);
    case 3: return (long)offsetof(admc_cascade, last_command);
    case 4: return (long)(offsetof(admc_cascade, kf) + offsetof(admc_kalman, x));
    case 5: return (long)(offsetof(admc_cascade, kf) + offsetof(admc_kalman, fault));
    case 6: return (long)(offsetof(admc_cascade, pid) + offsetof(admc_pid, last_output));
    case 7: return (long)(offsetof(admc_cascade, pid) + offsetof(admc_pid, integral));
    case 8: return (long)offsetof(admc_cascade, request);
    case 9: return (long)offsetof(admc_cascade, adapt);
    default: return -1;
    }
}
