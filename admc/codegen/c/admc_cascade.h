/* admc: the PID, the vertical Kalman filter and the whole DMC cascade sample in C99.
 *
 * Python references: admc/models/pid.py (PID.step, record_applied), admc/estimation/vertical.py
 * (VerticalKalman.update, _predict, record_applied) and admc/sim/cascade.py (Cascade.step,
 * record_applied); the default ADMC's adaptation is admc_adapt.h's. Static memory only; the
 * caller owns the objects. Part of admc (MIT).
 */
#ifndef ADMC_CASCADE_H
#define ADMC_CASCADE_H

#include "admc_dmc.h"

/* admc.sim.cascade.CONDITION_SAMPLES */
#define ADMC_CONDITION_SAMPLES 8
/* admc.sim.cascade.CLAMP_TOL (N) */
#define ADMC_CLAMP_TOL 1e-6

typedef struct {
    /* gains: kp, ki, kd, dt, u_min, u_max, setpoint_weight, a_d, b_d, k_t, u_offset */
    double kp, ki, kd, dt, u_min, u_max, beta, a_d, b_d, k_t, u_offset;
    int anti_windup;
    /* state */
    double offset, gain_scale, integral, derivative, y_prev, last_unsaturated, last_output;
    int integrate, has_y_prev, last_held;
} admc_pid;

/* fault codes, as admc.estimation.vertical.FAULTS */
#define ADMC_KF_OK 0
#define ADMC_KF_INVALID 1
#define ADMC_KF_STUCK 2
#define ADMC_KF_OUTLIER 3
#define ADMC_KF_RESYNC 4

typedef struct {
    double A[9], B[3], K[2][3], threshold[2], scale[2];
    double smooth, hover, stuck_tolerance;
    int stuck_samples, resync_samples;
    /* state */
    double x[3], u_prev, last_y, innovation, v_avg, f_avg, nu_prev, resync_shift;
    int started, repeats, outliers, fault, fast, jump;
    long counts[5];
} admc_kalman;

#include "admc_adapt.h"

typedef struct {
    admc_dmc dmc;
    admc_pid pid;
    admc_kalman kf;
    int has_outer, has_estimator, filter_pid, condition, clamped;
    long n_faults;
    double last_command, command_before; /* the DMC's command after / before this sample */
    /* nonzero after a step: Python has work to do before the next sample; a whole-run loop
     * (admc_run) pauses there and Python clears it before resuming. 0 unless a part sets it:
     * the adaptation ORs in ADMC_REQUEST_SWITCHES (its switch buffer half full: Python reads
     * the switches; a flight computer may ignore it: switches past the buffer's are then counted lost). */
    int request;
    /* the default ADMC's adaptation (admc_adapt.h), when has_adapt */
    int has_adapt;
    admc_adapt adapt;
} admc_cascade;

size_t admc_cascade_size(void);
long admc_cascade_parts(int which);
/* g = [kp, ki, kd, dt, u_min, u_max, setpoint_weight, a_d, b_d, k_t, u_offset, anti_windup] */
void admc_pid_configure(admc_pid *pid, const double *g);
void admc_pid_reset(admc_pid *pid);
double admc_pid_step(admc_pid *pid, double y, double r);
void admc_pid_record_applied(admc_pid *pid, double u);
void admc_pid_shift_origin(admc_pid *pid, double delta);
/* k = [A (9), B (3), K (3), K_fast (3), threshold, threshold_fast, scale, scale_fast, smooth,
 * hover, stuck_tolerance, stuck_samples, resync_samples] */
void admc_kalman_configure(admc_kalman *kf, const double *k);
/* the same numbers into the design only (the state kept): a refreshed filter's */
void admc_kalman_design(admc_kalman *kf, const double *k);
void admc_kalman_reset(admc_kalman *kf, int has_y, double y);
double admc_kalman_update(admc_kalman *kf, double y);
void admc_kalman_record_applied(admc_kalman *kf, double u);
/* The cascade: configure its parts first (admc_dmc_configure on &c->dmc, ...). */
void admc_cascade_configure(admc_cascade *c, int has_outer, int has_estimator, int filter_pid);
double admc_cascade_step(admc_cascade *c, double y, const double *setpoint, int n_setpoint);
void admc_cascade_record_applied(admc_cascade *c, double thrust);
/* The adaptation (after admc_cascade_configure, with an estimator): admc_adapt_configure's
 * numbers. */
void admc_cascade_adapt_configure(admc_cascade *c, const double *v);

#endif
