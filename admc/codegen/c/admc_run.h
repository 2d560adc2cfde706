/* admc: a whole closed loop in C: the generated plant and the cascade, sample after sample.
 *
 * Python reference: the sample loop of admc/sim/simulate.py (simulate), which this repeats
 * operation for operation (same order, same roundings: build with -ffp-contract=off), so that
 * its trace equals the per-sample engine's bitwise. The caller (admc/sim/c_run.py) owns every
 * array: the scenario's per-sample inputs, the trace, the plant's state and work arrays.
 * Static memory only. Part of admc (MIT).
 */
#ifndef ADMC_RUN_H
#define ADMC_RUN_H

#include "admc_cascade.h"

/* The CasADi-generated plant step (admc.models.quadrotor.plant.plant_step_function):
 * (x[12], w[9]) -> (x_next[12], aux[8]); casadi_int is long long in CasADi's C. */
typedef int (*admc_plant_fn)(const double **arg, double **res, long long *iw, double *w,
                             int mem);

/* The layout of the plant's w and x (admc.models.quadrotor.plant.STEP_INPUT_NAMES, params.IZ) */
#define ADMC_W_U1 0
#define ADMC_W_PREV 4
#define ADMC_W_MASS 5
#define ADMC_W_DIST 6
#define ADMC_W_ETA 7
#define ADMC_W_DT 8
#define ADMC_X_Z 2

/* error codes (admc_run_io.error) */
#define ADMC_RUN_OK 0
#define ADMC_RUN_NONFINITE_THRUST 1 /* the thrust to apply was not finite: sample not flown */
#define ADMC_RUN_PLANT_FAILED 2     /* the plant function returned nonzero: sample not flown */

typedef struct {
    /* the plant: its function, work arrays and its own state arrays (ping-pong: phase i reads
     * x[i] and writes x[1 - i], as admc.Quadrotor's two buffers) */
    admc_plant_fn plant;
    const double **arg;
    double **res;
    long long *iw;
    double *work;
    double *x[2];
    double *w;
    double *aux;
    int phase;
    /* options: the scenario has a sensor fault, deadline "hold", a bare PID (command =
     * thrust), an estimator (its columns are written), the preview's horizon (0: scalar) */
    int faulty, hold, bare_pid, has_estimator, p;
    double dt;
    /* per-sample inputs, indexed by k (preview: rows of p, row k at preview[(k - start) p]) */
    const double *noise, *force, *mass, *eta, *offset, *replace, *setpoint, *preview;
    const unsigned char *hold_k;
    long preview_start;
    /* the loop's state between calls: the last thrust command, the last good reading, the
     * plant's clock */
    double thrust_prev, y_last, time;
    /* the trace, indexed by k */
    double *altitude, *measured, *command, *thrust_cmd, *thrust, *compute_time;
    double *altitude_estimate, *force_estimate;
    int *status, *fault;
    /* the default ADMC's columns (written when the cascade has its adaptation): the
     * supervisor's mode and the model's effective mass */
    int *mode;
    double *effective_mass;
    int error;
} admc_run_io;

size_t admc_run_io_size(void);
/* Samples k0 .. k1-1 (fewer when a step leaves c->request nonzero: the run stops right after
 * that sample, or when io->error is set: the run stops before the sample). Returns the samples
 * flown. */
long admc_run(admc_cascade *c, admc_run_io *io, long k0, long k1);
/* The per-sample status code of admc_run: 0 without a DMC; else 1000 + last_fallback,
 * 1 (fast path), 100 + last_exitflag (a solved QP) or 10 + last_status. */
int admc_run_status(const admc_cascade *c);

#endif
