/* admc example: the exported controller flying the exported plant, in C only.
 *
 * Build it against a folder written by `admc export --plant FOLDER` (docs/codegen.md):
 *   cc -std=c99 -O3 -ffp-contract=off -D_POSIX_C_SOURCE=199309L -IFOLDER -IFOLDER/daqp/include -include admc_arena.h \
 *      examples/codegen_closed_loop.c FOLDER/admc_*.c FOLDER/quadrotor_plant.c FOLDER/daqp/src/*.c \
 *      -lm -o closed_loop
 *   ./closed_loop [samples [print_every]]
 * It flies admc's "step" scenario (hover at 1 m, +1 m at t = 1 s, no noise), giving the DMC
 * the set-point over its horizon as admc.simulate does, and prints the trace as CSV
 * (k, t, altitude, command, thrust_cmd, thrust) on stdout and the controller's compute time
 * per sample (median, p99, max, in ns) and its memory on stderr. (_POSIX_C_SOURCE: for
 * clock_gettime; the rest is C99.)
 */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "admc_controller.h"
#include "quadrotor_plant.h"
#include "quadrotor_params.h"

#define MAX_SAMPLES 1000000

static admc_cascade ctl;  /* the whole controller: static memory */
static long elapsed[MAX_SAMPLES];
static casadi_real plant_w[4096];
static casadi_int plant_iw[256];

static double setpoint(double t) { return t < 1.0 ? 1.0 : 2.0; }

static int by_value(const void *a, const void *b) {
    long x = *(const long *)a, y = *(const long *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv) {
    int n = argc > 1 ? atoi(argv[1]) : 600;
    int every = argc > 2 ? atoi(argv[2]) : 1;
    double dt = ADMC_DT, x[12] = {0}, x_next[12], aux[8], w[9], sp[ADMC_PREVIEW];
    double prev, hover = ADMC_PLANT_MASS * ADMC_PLANT_GRAVITY;
    const casadi_real *arg[16];
    casadi_real *res[16];
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    struct timespec t0, t1;
    int k, i;
    if (n < 1 || n > MAX_SAMPLES || every < 1) {
        fprintf(stderr, "usage: %s [samples 1..%d [print_every]]\n", argv[0], MAX_SAMPLES);
        return 2;
    }
    admc_quadrotor_plant_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    if (sz_arg > 16 || sz_res > 16 || sz_iw > 256 || sz_w > 4096) {
        fprintf(stderr, "plant work arrays too small\n");
        return 1;
    }
    if (admc_controller_init(&ctl) < 0) {
        fprintf(stderr, "DAQP refused the exported model\n");
        return 1;
    }
    x[2] = -1.0; /* hover at 1 m (z points down) */
    prev = hover < ADMC_PLANT_MAX_THRUST ? hover : ADMC_PLANT_MAX_THRUST;
    printf("k,t,altitude,command,thrust_cmd,thrust\n");
    for (k = 0; k < n; k++) {
        double t = (double)k * dt, h = -x[2], u;
        for (i = 0; i < ADMC_PREVIEW; i++) sp[i] = setpoint(t + (double)(i + 1) * dt);
        clock_gettime(CLOCK_MONOTONIC, &t0);
        u = admc_cascade_step(&ctl, h, sp, ADMC_PREVIEW);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        elapsed[k] = (t1.tv_sec - t0.tv_sec) * 1000000000L + (t1.tv_nsec - t0.tv_nsec);
        w[0] = u;
        w[1] = w[2] = w[3] = 0.0;
        w[4] = prev;              /* the slew limiter's previous thrust */
        w[5] = ADMC_PLANT_MASS;   /* mass */
        w[6] = 0.0;               /* disturbance force */
        w[7] = 1.0;               /* rotor efficiency */
        w[8] = dt;
        arg[0] = x;
        arg[1] = w;
        res[0] = x_next;
        res[1] = aux;
        admc_quadrotor_plant(arg, res, plant_iw, plant_w, 0);
        admc_cascade_record_applied(&ctl, aux[0]);
        if (k % every == 0)
            printf("%d,%.17g,%.17g,%.17g,%.17g,%.17g\n", k, t, h, ctl.last_command, u, aux[0]);
        prev = aux[0];
        for (i = 0; i < 12; i++) x[i] = x_next[i];
    }
    qsort(elapsed, (size_t)n, sizeof(long), by_value);
    fprintf(stderr, "controller step: median %ld ns, p99 %ld ns, max %ld ns over %d samples\n",
            elapsed[n / 2], elapsed[(long)(0.99 * (n - 1))], elapsed[n - 1], n);
    fprintf(stderr, "memory: sizeof(admc_cascade) = %lu bytes (static), DAQP arena used %lu\n",
            (unsigned long)sizeof(admc_cascade), (unsigned long)ctl.dmc.arena.used);
    return 0;
}
