/* admc: one DMC sample in C99; see admc_dmc.h. The Python reference is admc/dmc/controller.py
 * (DMC.step, _violation, _solve_qp, _fallback, _apply) and solvers/daqp_.py (solve_trusted):
 * each branch here names the Python it mirrors. Part of admc (MIT). */
#include "admc_dmc.h"
#include "utils.h"

#include <math.h>
#include <string.h>

/* ------------------------------------------------------------------ the arena */
static admc_arena *admc_current_arena = NULL;

void admc_arena_use(admc_arena *arena) { admc_current_arena = arena; }

void *admc_arena_malloc(size_t n) {
    admc_arena *a = admc_current_arena;
    size_t start;
    if (a == NULL) return NULL;
    start = (a->used + 15u) & ~(size_t)15u;
    if (n > a->size || start > a->size - n) {
        a->failed++;
        return NULL;
    }
    a->used = start + n;
    return a->base + start;
}

void *admc_arena_calloc(size_t count, size_t n) {
    void *p;
    if (n != 0 && count > (size_t)-1 / n) return NULL;
    p = admc_arena_malloc(count * n);
    if (p != NULL) memset(p, 0, count * n);
    return p;
}

void admc_arena_free(void *p) { (void)p; }

/* ------------------------------------------------------------------ helpers */
static int finite_all(const double *v, int n) {
    int i;
    for (i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* Python's max(a, b): a unless b > a (so a NaN first argument survives). */
static double py_max(double a, double b) { return b > a ? b : a; }
static double py_min(double a, double b) { return b < a ? b : a; }

int admc_dmc_sizes(int *out, int n) {
    const int v[7] = {ADMC_P, ADMC_C, ADMC_M, ADMC_NZ, ADMC_HZ, ADMC_NROWS, ADMC_ARENA_BYTES};
    int i;
    for (i = 0; i < n && i < 7; i++) out[i] = v[i];
    return 7;
}

size_t admc_dmc_size(void) { return sizeof(admc_dmc); }

/* ------------------------------------------------------------------ DAQP (solvers/daqp_.py) */
static void daqp_default(admc_dmc *s, const double *d) {
    daqp_default_settings(&s->settings);
    s->settings.primal_tol = d[0];
    s->settings.dual_tol = d[1];
    s->settings.zero_tol = d[2];
    s->settings.pivot_tol = d[3];
    s->settings.progress_tol = d[4];
    s->settings.cycle_tol = (int)d[5];
    s->settings.iter_limit = (int)d[6];
    s->settings.eps_prox = d[7];
    s->settings.eta_prox = d[8];
    s->settings.time_limit = d[9];
}

/* DAQPSolver._setup_native on the current data: a fresh workspace from a rewound arena. */
static int daqp_setup(admc_dmc *s) {
    int flag;
    DAQPSettings keep = s->settings;
    s->arena.base = s->arena_buf;
    s->arena.size = sizeof(s->arena_buf);
    s->arena.used = 0;
    admc_arena_use(&s->arena);
    memset(&s->work, 0, sizeof(s->work));
    memset(s->sense, 0, sizeof(s->sense));
    s->settings = keep;
    s->work.settings = &s->settings;
    s->qp.n = ADMC_C;
    s->qp.m = ADMC_NROWS;
    s->qp.ms = s->prefix ? ADMC_C : 0; /* DAQPSolver "prefix" layout: first rows = identity */
    s->qp.H = s->P;
    s->qp.f = s->q;
    s->qp.A = s->prefix ? s->A + ADMC_C * ADMC_C : s->A;
    s->qp.bupper = s->upper;
    s->qp.blower = s->lower;
    s->qp.sense = s->sense;
    s->qp.break_points = NULL;
    s->qp.nh = 0;
    s->qp.problem_type = 0;
    flag = setup_daqp_main(&s->qp, &s->work, NULL, 0);
    admc_arena_use(NULL);
    if (flag == DAQP_EXIT_INFEASIBLE || flag == DAQP_EXIT_OVERDETERMINED_INITIAL || flag < 0) {
        s->model_ok = 0;
        s->refused = flag;
        return flag;
    }
    s->model_ok = 1;
    s->has_solved = 0;
    return flag;
}

/* solvers/_status.py KEEPS_X: OPTIMAL, SOFT_OPTIMAL, ITERLIMIT, TIMELIMIT */
static int keeps_x(int flag) { return flag == 1 || flag == 2 || flag == -4 || flag == -7; }
static int is_optimal(int flag) { return flag == 1 || flag == 2; }

/* One DAQP solve on the current model; x in s->x. Returns 1 if x is usable. */
static int daqp_run(admc_dmc *s, int *flag, int *iters) {
    DAQPResult res;
    memset(&res, 0, sizeof(res));
    res.x = s->x;
    res.lam = s->lam;
    admc_arena_use(&s->arena);
    daqp_solve(&res, &s->work);
    admc_arena_use(NULL);
    s->has_solved = 1;
    *flag = res.exitflag;
    *iters = res.iter;
    return keeps_x(res.exitflag);
}

/* DAQPSolver.solve_trusted (and, with no model, Solver.solve_trusted -> update -> rebuild ->
 * solve). Returns 1 with x in s->x, or 0; *status is ADMC_ST_DAQP (exitflag in *flag) or
 * ADMC_ST_ERROR. */
static int qp_solve(admc_dmc *s, int *status, int *flag, int *iters) {
    int f, ok;
    *status = ADMC_ST_DAQP;
    *iters = 0;
    if (!s->model_ok) { /* refused at set-up or the last update: build from scratch */
        if (daqp_setup(s) < 0) {
            *flag = s->refused;
            return 0;
        }
    } else {
        admc_arena_use(&s->arena);
        f = daqp_update_ldp(DAQP_UPDATE_v | DAQP_UPDATE_d, &s->work, &s->qp);
        admc_arena_use(NULL);
        if (f < 0) { /* _update_failed: no model kept */
            s->model_ok = 0;
            s->refused = f;
            if (f != DAQP_EXIT_INFEASIBLE && f != DAQP_EXIT_OVERDETERMINED_INITIAL) {
                *status = ADMC_ST_ERROR; /* SolverError, caught by DMC._solve_qp */
                return 0;
            }
            *flag = f;
            return 0;
        }
    }
    ok = daqp_run(s, flag, iters);
    if (!ok) return 0;
    if (!finite_all(s->x, ADMC_C)) { /* "optimal" with NaN x (PITFALLS): set up afresh */
        if (daqp_setup(s) < 0) {
            *flag = s->refused;
            *iters = 0;
            return 0;
        }
        ok = daqp_run(s, flag, iters);
        if (!ok) return 0;
        if (!finite_all(s->x, ADMC_C)) {
            if (is_optimal(*flag)) *status = ADMC_ST_ERROR;
            return 0;
        }
    }
    return 1;
}

/* ------------------------------------------------------------------ DMC (controller.py) */
static void write_bounds(admc_dmc *s) { /* DMC._step_bounds + AuxiliaryOutput.write_bounds */
    int i;
    for (i = 0; i < ADMC_C; i++) {
        s->lower[i] = s->u_min - s->u_prev;
        s->upper[i] = s->u_max - s->u_prev;
    }
#if ADMC_NZ > 0
    if (s->has_aux) {
        double corr = 0.0, z_prev, zf[ADMC_HZ];
        int k = 2 * ADMC_C;
        if (s->has_z_meas) corr = s->z_meas - s->z0[0];
        for (i = 0; i < ADMC_HZ; i++) zf[i] = s->has_z_meas ? s->z0[i + 1] + corr : s->z0[i + 1];
        z_prev = s->has_z_meas ? s->z_meas : s->z0[0];
        for (i = 0; i < ADMC_HZ; i++) {
            s->lower[k + i] = s->z_lower - zf[i];
            s->upper[k + i] = s->z_upper - zf[i];
        }
        if (s->aux_rate) {
            for (i = 0; i < ADMC_HZ; i++) {
                double dz = i == 0 ? zf[0] - z_prev : zf[i] - zf[i - 1];
                s->lower[k + ADMC_HZ + i] = s->zr_lower - dz;
                s->upper[k + ADMC_HZ + i] = s->zr_upper - dz;
            }
        }
    }
#endif
    s->bounds_step = s->n_steps;
}

static double violation(admc_dmc *s, const double *du) { /* DMC._violation */
    int i, j;
    double worst = 0.0;
    if (!finite_all(du, ADMC_C)) return INFINITY;
    if (s->all_rows) {
        double lo_worst = -INFINITY, hi_worst = -INFINITY;
        if (s->bounds_step != s->n_steps) write_bounds(s);
        for (i = 0; i < ADMC_NROWS; i++) {
            double w = 0.0;
            for (j = 0; j < ADMC_C; j++) w += s->A[i * ADMC_C + j] * du[j];
            lo_worst = py_max(lo_worst, s->lower[i] - w);
            hi_worst = py_max(hi_worst, w - s->upper[i]);
        }
        return py_max(py_max(0.0, lo_worst), hi_worst);
    } else {
        double u = s->u_prev;
        for (i = 0; i < ADMC_C; i++) {
            double d = du[i];
            u += d;
            worst = py_max(worst, s->du_min - d);
            worst = py_max(worst, d - s->du_max);
            worst = py_max(worst, s->u_min - u);
            worst = py_max(worst, u - s->u_max);
        }
        return worst;
    }
}

static void clip_moves(admc_dmc *s, const double *du, double *out, int n) { /* qp.clip_moves */
    int i;
    double u = s->u_prev;
    for (i = 0; i < n; i++) {
        double lo = py_max(s->du_min, s->u_min - u);
        double hi = py_min(s->du_max, s->u_max - u);
        double step;
        if (lo <= hi)
            step = py_min(py_max(du[i], lo), hi);
        else
            step = u < s->u_min ? s->du_max : s->du_min;
        out[i] = step;
        u += step;
    }
}

/* DMC._fallback / fallbacks.fallback_moves: the result into s->du */
static void fallback(admc_dmc *s, const double *du_unc) {
    double shifted[ADMC_C];
    int i;
    s->n_fallbacks++;
    for (i = 0; i + 1 < ADMC_C; i++) shifted[i] = s->plan[i + 1];
    shifted[ADMC_C - 1] = 0.0;
    if (finite_all(shifted, ADMC_C) && violation(s, shifted) <= ADMC_ITERATE_TOL) {
        memcpy(s->du, shifted, sizeof(shifted));
        s->last_fallback = ADMC_FB_SHIFTED;
        return;
    }
    if (finite_all(du_unc, ADMC_C)) {
        double c[ADMC_C];
        clip_moves(s, du_unc, c, ADMC_C);
        memcpy(s->du, c, sizeof(c));
        s->last_fallback = ADMC_FB_CLIPPED;
        return;
    }
    memset(s->du, 0, sizeof(s->du));
    s->last_fallback = ADMC_FB_HOLD;
}

static void solve_qp(admc_dmc *s) { /* DMC._solve_qp: s->du holds H e on entry */
    int i, j, status, flag = 0, iters = 0;
    double du_unc[ADMC_C];
    memcpy(du_unc, s->du, sizeof(du_unc));
    if (s->bounds_step != s->n_steps) write_bounds(s);
    s->last_fast_path = 0;
    s->n_solves++;
    for (i = 0; i < ADMC_C; i++) {
        double acc = 0.0;
        for (j = 0; j < ADMC_P; j++) acc += s->neg_Gt[i * ADMC_P + j] * s->e[j];
        s->q[i] = acc;
    }
    if (!finite_all(s->q, ADMC_C)) {
        s->last_status = ADMC_ST_ERROR;
        fallback(s, du_unc);
        return;
    }
    if (qp_solve(s, &status, &flag, &iters)) {
        s->last_status = status;
        s->last_exitflag = flag;
        s->last_iterations = iters;
        if (is_optimal(flag) || ((flag == -4 || flag == -7) && violation(s, s->x) <= ADMC_ITERATE_TOL)) {
            memcpy(s->du, s->x, sizeof(s->x));
            return;
        }
        fallback(s, du_unc);
        return;
    }
    s->last_status = status;
    s->last_exitflag = flag;
    s->last_iterations = iters;
    fallback(s, du_unc);
}

static void start(admc_dmc *s, double y) { /* DMC._start */
    int i;
    for (i = 0; i < ADMC_M; i++) s->y0[i] = y;
    if (s->d != 0.0 && s->has_sd)
        for (i = 0; i < ADMC_M; i++) s->y0[i] += s->sd[i] * s->d;
    s->started = 1;
}

static void apply_move(admc_dmc *s, double move) { /* DMC._apply */
    /* y0[:-1] = y0[1:]; y0 += s_ext * move: one pass, the same two roundings per element */
    int i, pos;
    double *y0 = s->y0;
    const double *se = s->s_ext;
    if (move != 0.0) {
        for (i = 0; i + 1 < ADMC_M; i++) y0[i] = y0[i + 1] + se[i] * move;
        y0[ADMC_M - 1] += se[ADMC_M - 1] * move;
    } else {
        for (i = 0; i + 1 < ADMC_M; i++) y0[i] = y0[i + 1];
    }
    pos = s->hpos + 1 < ADMC_M ? s->hpos + 1 : 0;
    s->hist_old += s->hist[pos];
    s->hist[pos] = move;
    s->hpos = pos;
#if ADMC_NZ > 0
    if (s->has_aux) {
        /* z0 += corr (the measured correction), z0[:-1] = z0[1:], z0 += g * move: one pass */
        double corr = s->has_z_meas ? s->z_meas - s->z0[0] : 0.0;
        double *z0 = s->z0;
        const double *g = s->g;
        int meas = s->has_z_meas;
        s->has_z_meas = 0;
        if (meas && move != 0.0) {
            for (i = 0; i + 1 < ADMC_NZ; i++) z0[i] = (z0[i + 1] + corr) + g[i] * move;
            z0[ADMC_NZ - 1] = (z0[ADMC_NZ - 1] + corr) + g[ADMC_NZ - 1] * move;
        } else if (meas) {
            for (i = 0; i + 1 < ADMC_NZ; i++) z0[i] = z0[i + 1] + corr;
            z0[ADMC_NZ - 1] += corr;
        } else if (move != 0.0) {
            for (i = 0; i + 1 < ADMC_NZ; i++) z0[i] = z0[i + 1] + g[i] * move;
            z0[ADMC_NZ - 1] += g[ADMC_NZ - 1] * move;
        } else {
            for (i = 0; i + 1 < ADMC_NZ; i++) z0[i] = z0[i + 1];
        }
    }
#endif
    s->u_prev += move;
}

static double hold(admc_dmc *s) {
    s->n_invalid++;
    s->last_status = ADMC_ST_INVALID;
    s->last_fallback = ADMC_FB_HOLD;
    apply_move(s, 0.0);
    return s->u_prev;
}

double admc_dmc_step(admc_dmc *s, double y, const double *setpoint, int n_setpoint) {
    int i, j;
    double move, *e = s->e, *y0 = s->y0;
    s->n_steps++;
    if (n_setpoint == 1) {
        double sp = setpoint[0];
        if (!(fabs(y) < ADMC_MAX_MAGNITUDE && fabs(sp) < ADMC_MAX_MAGNITUDE)) return hold(s);
        if (!s->started) start(s, y);
        {
            double shift = sp - (y - y0[0]);
            if (s->alpha == 0.0) {
                for (i = 0; i < ADMC_P; i++) e[i] = shift - y0[i + 1];
            } else {
                for (i = 0; i < ADMC_P; i++) e[i] = s->alpha_pow[i] * (y - sp) + shift - y0[i + 1];
            }
        }
    } else {
        double worst = 0.0, off;
        if (!(fabs(y) < ADMC_MAX_MAGNITUDE)) return hold(s);
        for (i = 0; i < ADMC_P; i++) {
            double a = fabs(setpoint[i]);
            if (!(a < ADMC_MAX_MAGNITUDE)) return hold(s); /* NaN fails too */
            worst = a > worst ? a : worst;
        }
        if (s->alpha == 0.0) {
            for (i = 0; i < ADMC_P; i++) s->yref[i] = setpoint[i];
        } else { /* eq. (16): scipy.signal.lfilter([1 - a], [1, -a], sp, zi=[a y]) */
            double z = s->alpha * y, b0 = 1.0 - s->alpha;
            for (i = 0; i < ADMC_P; i++) {
                s->yref[i] = b0 * setpoint[i] + z;
                z = s->alpha * s->yref[i];
            }
        }
        if (!s->started) start(s, y);
        off = y - y0[0];
        for (i = 0; i < ADMC_P; i++) e[i] = (s->yref[i] - y0[i + 1]) - off;
        if (!finite_all(e, ADMC_P)) return hold(s);
    }
    for (j = 0; j < ADMC_C; j++) { /* du = H e (eq. 20) */
        double acc = 0.0;
        for (i = 0; i < ADMC_P; i++) acc += s->H[j * ADMC_P + i] * e[i];
        s->du[j] = acc;
    }
    s->last_fallback = ADMC_FB_NONE;
    s->last_iterations = 0;
    if (!finite_all(s->du, ADMC_C)) {
        double du_unc[ADMC_C];
        memcpy(du_unc, s->du, sizeof(du_unc));
        s->n_invalid++;
        s->last_status = ADMC_ST_INVALID;
        fallback(s, du_unc);
        memcpy(s->plan, s->du, sizeof(s->plan));
        apply_move(s, s->plan[0]);
        return s->u_prev;
    }
    if (!s->bounded) {
        s->last_status = ADMC_ST_OPTIMAL;
        s->last_fast_path = 1;
    } else if (s->fast_path && violation(s, s->du) == 0.0) {
        s->last_status = ADMC_ST_OPTIMAL;
        s->last_fast_path = 1;
        s->n_fast_path++;
    } else {
        solve_qp(s);
    }
    memcpy(s->plan, s->du, sizeof(s->plan));
    move = s->du[0];
    if (s->bounded) { /* remove solver-tolerance violations from the move applied */
        double lo = py_max(s->du_min, s->u_min - s->u_prev);
        double hi = py_min(s->du_max, s->u_max - s->u_prev);
        if (lo <= hi) {
            move = py_min(py_max(move, lo), hi);
        } else {
            double c1;
            clip_moves(s, s->du, &c1, 1);
            move = c1;
        }
    }
    if (!isfinite(move)) {
        move = 0.0;
        s->last_fallback = ADMC_FB_HOLD;
    }
    apply_move(s, move);
    return s->u_prev;
}

/* ------------------------------------------------------------------ the rest of the DMC API */
void admc_dmc_reset(admc_dmc *s, int has_y, double y, double u) { /* DMC.reset */
    int i;
    s->u_prev = u;
    memset(s->y0, 0, sizeof(s->y0));
    s->started = has_y;
    if (has_y)
        for (i = 0; i < ADMC_M; i++) s->y0[i] = y;
    memset(s->plan, 0, sizeof(s->plan));
    memset(s->hist, 0, sizeof(s->hist));
    s->hpos = ADMC_M - 1;
    s->hist_old = 0.0;
    s->d = 0.0;
    s->aux_refused = 0.0; /* DMC.reset: a refused scale may be tried again */
#if ADMC_NZ > 0
    for (i = 0; i < ADMC_NZ; i++) s->z0[i] = s->z_init;
#endif
    s->has_z_meas = 0;
    s->z_meas = 0.0;
    s->last_status = ADMC_ST_RESET;
    s->last_exitflag = 0;
    s->last_fallback = ADMC_FB_NONE;
    s->last_fast_path = 0;
    s->last_iterations = 0;
    s->n_steps = 0;
    s->bounds_step = -1;
    s->n_solves = s->n_fast_path = s->n_fallbacks = s->n_invalid = 0;
}

void admc_dmc_feed_forward(admc_dmc *s, double d) { /* KnownInputs.feed_forward */
    int i;
    double delta;
    if (!s->has_sd) return;
    if (!(fabs(d) < ADMC_MAX_MAGNITUDE)) return;
    delta = d - s->d;
    if (delta != 0.0) {
        for (i = 0; i < ADMC_M; i++) s->y0[i] += s->sd[i] * delta;
#if ADMC_NZ > 0
        if (s->has_aux && s->has_sdz)
            for (i = 0; i < ADMC_NZ; i++) s->z0[i] += s->sdz[i] * delta;
#endif
        s->d = d;
    }
}

void admc_dmc_record_output(admc_dmc *s, double z) { /* DMC.record_output */
    if (s->has_aux && isfinite(z)) {
        s->z_meas = z;
        s->has_z_meas = 1;
    }
}

void admc_dmc_add_known_input(admc_dmc *s, double delta) { /* KnownInputs.add_known_input */
    int i;
    if (!(fabs(delta) < ADMC_MAX_MAGNITUDE) || delta == 0.0) return;
    for (i = 0; i < ADMC_M; i++) s->y0[i] += s->s_ext[i] * delta;
#if ADMC_NZ > 0
    if (s->has_aux)
        for (i = 0; i < ADMC_NZ; i++) s->z0[i] += s->g[i] * delta;
#endif
    s->hist[s->hpos] += delta;
}

void admc_dmc_shift_origin(admc_dmc *s, double delta) { /* KnownInputs.shift_origin */
    int i;
    if (!(fabs(delta) < ADMC_MAX_MAGNITUDE) || delta == 0.0 || !s->started) return;
    for (i = 0; i < ADMC_M; i++) s->y0[i] += delta;
    s->u_prev += delta;
}

void admc_dmc_record_applied(admc_dmc *s, double u) { /* KnownInputs.record_applied */
    int i;
    double corr;
    if (!isfinite(u)) return;
    corr = u - s->u_prev;
    if (corr != 0.0) {
        for (i = 0; i < ADMC_M; i++) s->y0[i] += s->s_ext[i] * corr;
        s->hist[s->hpos] += corr;
#if ADMC_NZ > 0
        if (s->has_aux)
            for (i = 0; i < ADMC_NZ; i++) s->z0[i] += s->g[i] * corr;
#endif
        s->u_prev = u;
    }
}

void admc_dmc_set_alpha(admc_dmc *s, double alpha) { /* DMC.set_alpha (validated by caller) */
    int i;
    s->alpha = alpha;
    for (i = 0; i < ADMC_P; i++) s->alpha_pow[i] = pow(alpha, (double)(i + 1));
}

int admc_dmc_set_model(admc_dmc *s, const double *s_ext, const double *H, const double *neg_Gt,
                       const double *P, int repredict) { /* ModelSwap.set_step_response */
    int i, j, flag = 1;
    double ds[ADMC_M];
    for (i = 0; i < ADMC_M; i++) ds[i] = s_ext[i] - s->s_ext[i];
    memcpy(s->P, P, sizeof(s->P));
    if (s->bounded) {
        if (!s->model_ok) {
            flag = daqp_setup(s);
        } else {
            admc_arena_use(&s->arena);
            /* daqp.Model.update(H=P): the working set of the last solve is kept */
            if (!s->has_solved) memset(s->sense, 0, sizeof(s->sense));
            s->qp.sense = s->has_solved ? s->work.sense : s->sense;
            flag = daqp_update_ldp(DAQP_UPDATE_Rinv | DAQP_UPDATE_sense, &s->work, &s->qp);
            s->qp.sense = s->sense;
            admc_arena_use(NULL);
            if (flag < 0) {
                s->model_ok = 0;
                s->refused = flag;
            }
        }
    }
    memcpy(s->s_ext, s_ext, sizeof(s->s_ext));
    memcpy(s->H, H, sizeof(s->H));
    memcpy(s->neg_Gt, neg_Gt, sizeof(s->neg_Gt));
    if (repredict) { /* free_response.input_part of the model change */
        for (i = 0; i < ADMC_M; i++) {
            double acc = 0.0;
            for (j = 0; j < ADMC_M; j++) {
                int k = i + j < ADMC_M ? i + j : ADMC_M - 1;
                int pos = s->hpos - j;
                if (pos < 0) pos += ADMC_M;
                acc += ds[k] * s->hist[pos];
            }
            s->y0[i] += acc + ds[ADMC_M - 1] * s->hist_old;
        }
    }
    return flag;
}

static void write_output_rows(admc_dmc *s, double scale) {
#if ADMC_NZ > 0
    int i, k = 2 * ADMC_C * ADMC_C, n = (ADMC_NROWS - 2 * ADMC_C) * ADMC_C;
    for (i = 0; i < ADMC_NZ; i++) s->g[i] = s->g_nom[i] * scale;
    for (i = 0; i < n; i++) s->A[k + i] = s->A_nom[i] * scale;
    s->aux_scale = scale;
#else
    (void)s;
    (void)scale;
#endif
}

int admc_dmc_set_output_scale(admc_dmc *s, double scale) {
    double old = s->aux_scale;
    int flag = 1;
    if (!s->has_aux || !(0.0 < scale && scale < ADMC_MAX_MAGNITUDE) || scale == old) return 1;
    if (scale == s->aux_refused) return 1; /* refused once: not retried on every sample */
    write_output_rows(s, scale);
    if (s->bounded && s->model_ok) { /* Solver.update(A=...): daqp.Model.update(A=general) */
        admc_arena_use(&s->arena);
        if (!s->has_solved) memset(s->sense, 0, sizeof(s->sense));
        s->qp.sense = s->has_solved ? s->work.sense : s->sense;
        flag = daqp_update_ldp(DAQP_UPDATE_M | DAQP_UPDATE_sense, &s->work, &s->qp);
        s->qp.sense = s->sense;
        admc_arena_use(NULL);
        if (flag < 0) { /* refused: the old rows, DAQP set up again on them */
            s->aux_refused = scale;
            write_output_rows(s, old);
            if (daqp_setup(s) < 0) s->model_ok = 0;
        }
    }
    return flag;
}

int admc_dmc_configure(admc_dmc *s, int flags, const double *scal, const double *daqp,
                       const double *A, const double *g, const double *sd, const double *sdz,
                       const double *s_ext, const double *H, const double *neg_Gt,
                       const double *P, const double *lower, const double *upper) {
    int i, flag = 1;
    memset(s, 0, sizeof(*s));
    s->bounded = flags & 1;
    s->fast_path = (flags >> 1) & 1;
    s->has_aux = (flags >> 2) & 1;
    s->aux_rate = (flags >> 3) & 1;
    s->has_sd = (flags >> 4) & 1;
    s->has_sdz = (flags >> 5) & 1;
    s->prefix = (flags >> 6) & 1;
    s->all_rows = s->bounded && s->has_aux;
    s->alpha = scal[0];
    s->u0 = scal[1];
    s->u_min = scal[2];
    s->u_max = scal[3];
    s->du_min = scal[4];
    s->du_max = scal[5];
    s->z_lower = scal[6];
    s->z_upper = scal[7];
    s->zr_lower = scal[8];
    s->zr_upper = scal[9];
    s->z_init = scal[10];
    admc_dmc_set_alpha(s, s->alpha);
    memcpy(s->A, A, sizeof(s->A));
    if (ADMC_NZ > 0 && g != NULL) {
        memcpy(s->g, g, sizeof(double) * ADMC_NZ);
        memcpy(s->g_nom, g, sizeof(double) * ADMC_NZ);
        if (ADMC_NROWS > 2 * ADMC_C)
            memcpy(s->A_nom, A + 2 * ADMC_C * ADMC_C,
                   sizeof(double) * (size_t)((ADMC_NROWS - 2 * ADMC_C) * ADMC_C));
    }
    s->aux_scale = 1.0;
    if (sd != NULL) memcpy(s->sd, sd, sizeof(s->sd));
    if (ADMC_NZ > 0 && sdz != NULL) memcpy(s->sdz, sdz, sizeof(double) * ADMC_NZ);
    memcpy(s->s_ext, s_ext, sizeof(s->s_ext));
    memcpy(s->H, H, sizeof(s->H));
    memcpy(s->neg_Gt, neg_Gt, sizeof(s->neg_Gt));
    memcpy(s->P, P, sizeof(s->P));
    for (i = 0; i < ADMC_NROWS; i++) {
        s->lower[i] = lower[i];
        s->upper[i] = upper[i];
    }
    memset(s->q, 0, sizeof(s->q));
    daqp_default(s, daqp);
    if (s->bounded) flag = daqp_setup(s);
    admc_dmc_reset(s, 0, 0.0, s->u0);
    return flag;
}

/* Byte offsets of the fields a binding reads (see admc/codegen/binding.py). */
int admc_dmc_offsets(long *out, int n) {
    const long v[18] = {
        (long)offsetof(admc_dmc, u_prev),         (long)offsetof(admc_dmc, n_steps),
        (long)offsetof(admc_dmc, n_solves),       (long)offsetof(admc_dmc, n_fast_path),
        (long)offsetof(admc_dmc, n_fallbacks),    (long)offsetof(admc_dmc, n_invalid),
        (long)offsetof(admc_dmc, last_status),    (long)offsetof(admc_dmc, last_exitflag),
        (long)offsetof(admc_dmc, last_fallback),  (long)offsetof(admc_dmc, last_fast_path),
        (long)offsetof(admc_dmc, last_iterations), (long)offsetof(admc_dmc, y0),
        (long)offsetof(admc_dmc, plan),           (long)offsetof(admc_dmc, d),
        (long)offsetof(admc_dmc, arena) + (long)offsetof(admc_arena, used),
        (long)offsetof(admc_dmc, arena) + (long)offsetof(admc_arena, failed),
        (long)offsetof(admc_dmc, model_ok),       (long)offsetof(admc_dmc, started)};
    int i;
    for (i = 0; i < n && i < 18; i++) out[i] = v[i];
    return 18;
}
