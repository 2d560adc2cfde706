/* admc: one DMC sample in C99 (eqs 15-20 of Chikasha & Dube 2017), static memory only.
 *
 * The sizes come from the generated admc_sizes.h; a controller is one admc_dmc object that
 * the caller owns (declare it static). admc_dmc_configure() loads the configuration and the
 * prepared model, admc_dmc_set_model() swaps in a new prepared model (s, H, -G', P) keeping
 * the QP workspace, and admc_dmc_step() is one sample, exactly as admc.DMC.step in Python
 * (the reference implementation): free response (eq. 19) with the disturbance term (eq. 17),
 * reference (eq. 16), the unconstrained move (eq. 20) when it breaks no bound, otherwise the
 * warm-started condensed QP (eq. 15) with DAQP, then the documented fallbacks.
 */
#ifndef ADMC_DMC_H
#define ADMC_DMC_H

#include "admc_arena.h"
#include "admc_sizes.h"
#include "api.h"

#define ADMC_MAX_MAGNITUDE 1e100
#define ADMC_ITERATE_TOL 1e-6

/* last_status */
#define ADMC_ST_RESET 0
#define ADMC_ST_OPTIMAL 1      /* fast path or unconstrained */
#define ADMC_ST_INVALID 2      /* invalid input: held */
#define ADMC_ST_ERROR 3        /* non-finite q, or DAQP failed */
#define ADMC_ST_DAQP 4         /* the QP was solved: see last_exitflag */
/* last_fallback */
#define ADMC_FB_NONE 0
#define ADMC_FB_SHIFTED 1
#define ADMC_FB_CLIPPED 2
#define ADMC_FB_HOLD 3

#define ADMC_ONE(n) ((n) > 0 ? (n) : 1)

typedef struct {
    /* configuration (admc_dmc_configure) */
    double alpha, u0;
    double u_min, u_max, du_min, du_max;
    int bounded, fast_path, has_aux, aux_rate, has_sd, has_sdz, all_rows, prefix;
    double z_lower, z_upper, zr_lower, zr_upper, z_init;
    double alpha_pow[ADMC_P];
    double A[ADMC_NROWS * ADMC_C]; /* QP rows, row-major: [L; I; Gz; dGz] */
    double g[ADMC_ONE(ADMC_NZ)];   /* the auxiliary output's step response (extended) */
    /* the auxiliary rows as configured, and the scale g and A's auxiliary rows are them times
     * (admc_dmc_set_output_scale: DMC.set_output_scale) */
    double g_nom[ADMC_ONE(ADMC_NZ)];
    double A_nom[ADMC_ONE((ADMC_NROWS - 2 * ADMC_C) * ADMC_C)];
    double aux_scale, aux_refused; /* the scale in use; the last one DAQP refused (0: none) */
    double sd[ADMC_M];
    double sdz[ADMC_ONE(ADMC_NZ)];
    /* the prepared model (admc_dmc_set_model) */
    double s_ext[ADMC_M];
    double H[ADMC_C * ADMC_P];
    double neg_Gt[ADMC_C * ADMC_P];
    double P[ADMC_C * ADMC_C];
    /* state */
    double y0[ADMC_M];
    double hist[ADMC_M];
    int hpos;
    double hist_old;
    int started;
    double d;
    double z0[ADMC_ONE(ADMC_NZ)];
    double z_meas;
    int has_z_meas;
    double plan[ADMC_C];
    double u_prev;
    double lower[ADMC_NROWS], upper[ADMC_NROWS];
    long bounds_step;
    /* counters and the last sample's outcome */
    long n_steps, n_solves, n_fast_path, n_fallbacks, n_invalid;
    int last_status, last_exitflag, last_fallback, last_fast_path, last_iterations;
    /* scratch */
    double e[ADMC_P], du[ADMC_C], q[ADMC_C], w[ADMC_NROWS], yref[ADMC_P], tmp[ADMC_C];
    /* DAQP */
    DAQPWorkspace work;
    DAQPProblem qp;
    DAQPSettings settings;
    int sense[ADMC_NROWS];
    double x[ADMC_C], lam[ADMC_NROWS];
    int model_ok, refused, has_solved;
    admc_arena arena;
    unsigned char arena_buf[ADMC_ARENA_BYTES];
} admc_dmc;

/* Sizes, so that a binding can check it was built for the data it loads. */
int admc_dmc_sizes(int *out, int n);
int admc_dmc_offsets(long *out, int n);
size_t admc_dmc_size(void);

/* Configuration: flags = bounded | fast_path<<1 | has_aux<<2 | aux_rate<<3 | has_sd<<4 |
 * has_sdz<<5 | prefix<<6 (the first c rows of A are the identity: DAQP simple bounds); scal = [alpha, u0, u_min, u_max, du_min, du_max, z_lower, z_upper, zr_lower,
 * zr_upper, z_init]; daqp = [primal_tol, dual_tol, zero_tol, pivot_tol, progress_tol,
 * cycle_tol, iter_limit, eps_prox, eta_prox, time_limit]. Returns DAQP's set-up flag (> 0:
 * ready; < 0: refused, every QP then answers the refusal until the data changes). */
int admc_dmc_configure(admc_dmc *s, int flags, const double *scal, const double *daqp,
                       const double *A, const double *g, const double *sd, const double *sdz,
                       const double *s_ext, const double *H, const double *neg_Gt,
                       const double *P, const double *lower, const double *upper);
int admc_dmc_set_model(admc_dmc *s, const double *s_ext, const double *H, const double *neg_Gt,
                       const double *P, int repredict);
void admc_dmc_reset(admc_dmc *s, int has_y, double y, double u);
double admc_dmc_step(admc_dmc *s, double y, const double *setpoint, int n_setpoint);
void admc_dmc_feed_forward(admc_dmc *s, double d);
void admc_dmc_record_output(admc_dmc *s, double z);
void admc_dmc_record_applied(admc_dmc *s, double u);
void admc_dmc_add_known_input(admc_dmc *s, double delta);
/* The output's origin moved by delta (a re-referenced sensor): y0 and u_prev move with it. */
void admc_dmc_shift_origin(admc_dmc *s, double delta);
void admc_dmc_set_alpha(admc_dmc *s, double alpha);
/* DMC.set_output_scale: the auxiliary output's step response and QP rows times scale (> 0,
 * finite; else, or unchanged, nothing happens), DAQP's M updated keeping the working set.
 * Returns DAQP's flag (> 0 ready), 1 if nothing was done; a refusal (< 0) restores the old
 * rows and sets DAQP up again on them. */
int admc_dmc_set_output_scale(admc_dmc *s, double scale);

#endif
