/* admc: the whole closed loop in C; see admc_run.h. */
#define _POSIX_C_SOURCE 199309L /* clock_gettime; the rest is C99 */
#include "admc_run.h"

#include <math.h>
#include <time.h>

size_t admc_run_io_size(void) { return sizeof(admc_run_io); }

int admc_run_status(const admc_cascade *c) { /* CCascade.last_status as a number */
    const admc_dmc *d = &c->dmc;
    if (!c->has_outer) return 0;
    if (d->last_fallback) return 1000 + d->last_fallback;
    if (d->last_fast_path) return 1;
    if (d->last_status == ADMC_ST_DAQP) return 100 + d->last_exitflag;
    return 10 + d->last_status;
}

static double seconds(const struct timespec *a, const struct timespec *b) {
    /* perf_counter's difference: two clock readings in s, subtracted */
    return ((double)(b->tv_sec - a->tv_sec)) + (double)(b->tv_nsec - a->tv_nsec) * 1e-9;
}

long admc_run(admc_cascade *c, admc_run_io *io, long k0, long k1) {
    long k;
    double *w = io->w;
    struct timespec t0, t1;
    for (k = k0; k < k1; k++) {
        double h, y, thrust, elapsed, u, applied;
        const double *sp;
        int n_sp, phase = io->phase;
        /* the scenario's mass and rotor efficiency (Quadrotor.set_mass, set_thrust_efficiency) */
        if (io->mass[k] != w[ADMC_W_MASS]) w[ADMC_W_MASS] = io->mass[k];
        if (io->eta[k] != w[ADMC_W_ETA]) w[ADMC_W_ETA] = io->eta[k];
        h = -io->x[phase][ADMC_X_Z];
        y = h + io->noise[k];
        if (io->faulty) { /* Scenario.sensor_faults */
            if (io->hold_k[k]) {
                y = io->y_last;
            } else {
                if (io->replace[k] == io->replace[k])
                    y = io->replace[k];
                else
                    y += io->offset[k];
                io->y_last = y;
            }
        }
        if (io->p > 0) {
            sp = io->preview + (k - io->preview_start) * io->p;
            n_sp = io->p;
        } else {
            sp = io->setpoint + k;
            n_sp = 1;
        }
        clock_gettime(CLOCK_MONOTONIC, &t0);
        thrust = admc_cascade_step(c, y, sp, n_sp);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        elapsed = seconds(&t0, &t1);
        /* "hold": a late sample leaves the previous command on the motors */
        u = (io->hold && elapsed > io->dt) ? io->thrust_prev : thrust;
        if (!isfinite(u)) { /* Quadrotor.step refuses it: Python raises, naming u_cmd */
            io->error = ADMC_RUN_NONFINITE_THRUST;
            io->thrust_cmd[k] = u;
            return k - k0;
        }
        /* Quadrotor.step with a float thrust: zero torques, the slew limiter's previous thrust */
        w[ADMC_W_U1] = u;
        w[1] = w[2] = w[3] = 0.0;
        w[ADMC_W_PREV] = io->aux[0];
        w[ADMC_W_DIST] = io->force[k];
        w[ADMC_W_DT] = io->dt;
        io->arg[0] = io->x[phase];
        io->arg[1] = w;
        io->res[0] = io->x[1 - phase];
        io->res[1] = io->aux;
        if (io->plant(io->arg, io->res, io->iw, io->work, 0) != 0) {
            io->error = ADMC_RUN_PLANT_FAILED;
            return k - k0;
        }
        io->phase = 1 - phase;
        io->time += io->dt;
        applied = io->aux[0];
        admc_cascade_record_applied(c, applied);
        io->thrust_prev = thrust;
        io->altitude[k] = h;
        io->measured[k] = y;
        io->command[k] = io->bare_pid ? thrust : c->last_command;
        io->thrust_cmd[k] = thrust;
        io->thrust[k] = applied;
        io->compute_time[k] = elapsed;
        io->status[k] = admc_run_status(c);
        if (io->has_estimator) {
            io->altitude_estimate[k] = c->kf.x[0];
            io->force_estimate[k] = c->kf.x[2];
            io->fault[k] = c->kf.fault;
        }
        if (c->has_adapt) {
            io->mode[k] = c->adapt.mode;
            io->effective_mass[k] = c->adapt.model_mass;
        }
        if (c->request) return k + 1 - k0;
    }
    return k1 - k0;
}
