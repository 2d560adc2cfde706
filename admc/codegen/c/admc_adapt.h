/* admc: the default ADMC's per-sample adaptation in C99.
 *
 * Python references: admc/adaptive/physical.py (PhysicalAdaptation.swap, update),
 * admc/adaptive/change_supervisor.py (ChangeSupervisor.update) and
 * admc/estimation/effective_mass.py with admc/estimation/rls.py (EffectiveMassEstimator.update,
 * trusted; RLS._step for one parameter, Bierman's UD update unrolled). The arithmetic is the
 * Python's, in its order (compiled with -ffp-contract=off), so the results are equal.
 *
 * A refresh (the filter re-derived for a new effective mass or a measured noise level,
 * VerticalKalman.with_mass / redesigned) is designed here too, at the sample that decides it
 * (admc_adapt_design: the force model at the new mass and two Riccati equations by the
 * doubling algorithm of admc/estimation/riccati.py, in its order, so bitwise the Python's),
 * and swapped in at the start of the next sample, as PhysicalAdaptation.swap: no Python, no
 * malloc, a few microseconds. Static memory only. Part of admc (MIT).
 *
 * Included by admc_cascade.h after admc_pid and admc_kalman: include admc_cascade.h instead.
 */
#ifndef ADMC_ADAPT_H
#define ADMC_ADAPT_H

/* modes, as admc.adaptive.modes */
#define ADMC_MODE_NOMINAL 0
#define ADMC_MODE_DISTURBANCE 1
/* the switches kept until Python reads them (a request is raised at half of it) */
#define ADMC_SWITCHES 64
/* the refresh's state */
#define ADMC_PENDING_NONE 0
#define ADMC_PENDING_READY 2 /* designed: swapped in at the next sample */
/* what a pending refresh re-designs */
#define ADMC_KIND_MASS 0
#define ADMC_KIND_NOISE 1
/* the bit an adaptation sets in admc_cascade.request */
#define ADMC_REQUEST_SWITCHES 2
/* admc.estimation.riccati: MAX_ITERATIONS, TOLERANCE */
#define ADMC_RICCATI_ITERATIONS 100
#define ADMC_RICCATI_TOLERANCE 1e-14

typedef struct {
    /* PhysicalAdaptation: m0, g, tolerance, quiet_tolerance, the feed-forward low-pass factor
     * dt / (dt + tau(sigma_y)), and the flags */
    double m0, g, tolerance, quiet_tolerance, ff_beta;
    int quiet, adapt, feed_forward, estimate_mass;
    /* ChangeSupervisorConfig */
    double drift, threshold;
    long hold, sup_warmup;
    /* EffectiveMassEstimator and its RLS (one parameter) */
    double me_nominal, me_dt, me_g, me_beta, me_settled, me_low, me_high, lam, rho, trace_max;
    long me_warmup;
    /* the filter's model (VerticalKalman.params: mass, gravity) */
    double kf_mass, kf_g;
    /* the filter's design (VerticalKalman: dt, rate_noise, gate, min_gate, and the current
     * sigma_y, force_rate, force_rate_fast, which a noise re-design changes) */
    double kf_dt, kf_rate_noise, kf_gate, kf_min_gate, kf_sigma, kf_rate, kf_rate_fast;
    /* state: the supervisor */
    long sup_k, left;
    double g_pos, g_neg;
    int mode;
    /* switches Python has not read yet: the sample index and the mode entered */
    long switch_k[ADMC_SWITCHES];
    int switch_mode[ADMC_SWITCHES];
    int n_switches;
    long n_switches_total, n_switches_lost;
    /* state: the mass estimator (low-passed thrust and acceleration, previous rate) */
    double me_u, me_a, me_v_prev;
    long me_n;
    /* state: the RLS (theta, the UD factor d = P, trace) */
    double theta, d, trace;
    long rls_updates, rls_rejected, rls_bounded;
    /* state: the adaptation */
    double model_mass, force_ff, requested_mass, pending_mass;
    int pending;
    long n_refresh, n_refresh_rejected;
    admc_kalman kf_pending;
    /* noise="measured" (PhysicalAdaptation._measure, SensorNoiseEstimator): the settings */
    int measured;
    double nz_sigma0, nz_clip, nz_cap_floor, nz_per_sigma, nz_down, nz_up, nz_min_sigma;
    double quiet_sigma, quiet_rate, full_rate, ff_tau, dt;
    long nz_window;
    /* scale_filter: the PID's nominal T_f, scaled with its gains (0: off) */
    double pid_tf;
    /* its state: the mean |d|, the two readings before, the differences seen; the design */
    double nz_mean, nz_y1, nz_y2, nz_last, design_sigma, requested_sigma, requested_rate;
    long nz_n, n_redesign;
    int nz_suspect; /* after a rejected sample: a bitwise repeat is no evidence */
    int pending_kind; /* ADMC_KIND_MASS or ADMC_KIND_NOISE */
} admc_adapt;

/* v = [m0, g, tolerance, quiet_tolerance, ff_beta, quiet, adapt, feed_forward, estimate_mass,
 *      drift, threshold, hold, sup_warmup,
 *      me_nominal, me_dt, me_g, me_beta, me_settled, me_low, me_high, lam, rho, trace_max,
 *      me_warmup, kf_mass, kf_g,
 *      measured, sigma0 (the declared sigma_y), clip, cap_floor, per_sigma, down, up,
 *      min_sigma, quiet_sigma, quiet_rate, full_rate, ff_tau, dt, window,
 *      kf_dt, rate_noise, gate, min_gate, sigma_y, force_rate, force_rate_fast,
 *      pid_tf (scale_filter: the PID's T_f; 0: off)]
 * (ADMC_ADAPT_VALUES numbers); the state starts reset. */
#define ADMC_ADAPT_VALUES 48
void admc_adapt_configure(admc_adapt *a, const double *v);
void admc_adapt_reset(admc_adapt *a);
/* PhysicalAdaptation.swap: the prepared filter in, at the start of a sample */
void admc_adapt_swap(admc_adapt *a, admc_kalman *kf);
/* PhysicalAdaptation.update, after admc_kalman_update; ORs ADMC_REQUEST_* into *request */
void admc_adapt_update(admc_adapt *a, admc_kalman *kf, admc_pid *pid, int *request);
/* VerticalKalman(mass, sigma_y=sigma, force_rate=rate, force_rate_fast=max(the current
 * force_rate_fast, rate)) with a's design: the filter's design part of *out (A, B, K, K_fast,
 * thresholds, scales, hover; its state untouched); 0, or -1 where the Python constructor or
 * redesigned would raise (a mass, sigma_y or rate out of range, no converged Riccati
 * solution, a singular gain). */
int admc_adapt_design(const admc_adapt *a, double mass, double sigma, double rate,
                      admc_kalman *out);
/* The filter's DARE P = A P A' - A P C'(C P C' + r)^-1 C P A' + Q, C = [1 0 0],
 * Q = diag(q): admc.estimation.riccati.filter_riccati; 0, or -1 (not converged) */
int admc_filter_riccati(const double *A, const double *q, double r, double *P);
/* EffectiveMassEstimator.trusted */
int admc_adapt_trusted(const admc_adapt *a);
/* The byte offsets of the fields a binding reads, in the order of admc/codegen/binding.py's
 * _ADAPT_FIELDS; returns how many were written. */
int admc_adapt_offsets(long *out, int n);

#endif
