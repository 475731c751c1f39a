/* co_sim's compiled stepping kernel: the master's plan as a list of operations on the
 * exchange vector z, run for many steps per call (co_sim/kernel.py builds the list).
 *
 * An operation is one FMI call through the function pointer of the loaded binary: set the
 * inputs of one value type from z (optionally u = z * factor + offset), do a step, or get the
 * outputs of one value type into z. Set and step are due at k % rate == 0, get at
 * (k + 1) % rate == 0, exactly as the Python loop of co_sim.system; the list order is the
 * algorithm's (Jacobi: every set, every step, every get; Gauss-Seidel: per instance).
 * No arithmetic but the copies, the optional affine map and t = t0 + k h, so results are
 * bit-identical to the Python loop. */
#include <math.h>
#include <stdint.h>
#include <stddef.h>
#include <stdbool.h>
#include <time.h>
#include <errno.h>

enum { OP_SET = 0, OP_GET = 1, OP_STEP2 = 2, OP_STEP3 = 3 };
/* value buffer types (numpy dtypes of co_sim.fmu._FMI2/_FMI3) */
enum { T_F64 = 0, T_F32, T_I8, T_U8, T_I16, T_U16, T_I32, T_U32, T_I64, T_U64, T_BOOL };

typedef int (*set_get2)(void *, const uint32_t *, size_t, void *);
typedef int (*set_get3)(void *, const uint32_t *, size_t, void *, size_t);
typedef int (*step2)(void *, double, double, int);
typedef int (*step3)(void *, double, double, bool, bool *, bool *, bool *, double *);

typedef struct {
    int32_t kind, rate, fmi3, type;
    void *fn, *comp;
    const uint32_t *vr;
    int64_t n;
    void *buf;              /* value buffer; NULL: the values live in z at idx[0] .. idx[0]+n-1 */
    const int64_t *idx;     /* z index of each value */
    const double *factor;   /* NULL: no transformation */
    const double *offset;
    double h;               /* the step of this instance: rate * base step */
} Op;

typedef struct {
    int64_t k;        /* in: first step; out: the step that failed, or the next one to run */
    int64_t n_steps;  /* total steps of the run */
    int64_t every;    /* record every n-th step (and the last) */
    int64_t row;      /* in/out: next free row of the record buffer */
    int64_t rows;     /* rows of the record buffer */
    int64_t failed_op;
    int32_t status;   /* of the failed call; 100: the FMU asked to terminate */
    int32_t realtime;
    double t0, h, rt_factor, wall0;
    int64_t misses;
    double late_max, peak;
    double *lateness;  /* optional, n_steps: wall-clock lateness of each step [s] (< 0: early) */
    double tolerance;  /* a step is a deadline miss when its lateness exceeds this [s] (>= 0) */
    double spin;       /* sleep to this long before each deadline, then spin to it [s] */
    double *wake;      /* optional, n_steps: when the next step started minus its start time [s] */
    int64_t bad;       /* status EXCHANGE: which value of the failed op is not exact */
} Run;

/* A value the float64 exchange cannot carry exactly (co_sim/exchange.py: the same rules):
 * into an integer input, a whole number inside the type's range; out of an Int64/UInt64
 * output, a magnitude below 2^53. */
enum { EXCHANGE = 101 };
#define FITS(v, lo, hi) ((v) >= (lo) && (v) <= (hi) && (v) == trunc(v))
#define FITS_BELOW(v, lo, hi) ((v) >= (lo) && (v) < (hi) && (v) == trunc(v))

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

double wmr_kernel_clock(void) { return now_s(); }

/* Sleep until the absolute CLOCK_MONOTONIC time t [s] (no drift: the deadline, not a duration). */
static void sleep_until(double t) {
    struct timespec ts;
    ts.tv_sec = (time_t)t;
    ts.tv_nsec = (long)((t - (double)ts.tv_sec) * 1e9);
    if (ts.tv_nsec >= 1000000000L) { ts.tv_sec++; ts.tv_nsec -= 1000000000L; }
    if (ts.tv_nsec < 0) ts.tv_nsec = 0;
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR) {}
}

/* Returns -1, or the index of the first value that does not fit its integer type. */
static int64_t to_buf(const Op *op, const double *z) {
    for (int64_t j = 0; j < op->n; j++) {
        double v = z[op->idx[j]];
        if (op->factor) { v = v * op->factor[j]; v = v + op->offset[j]; }
        switch (op->type) {
        case T_F64: ((double *)op->buf)[j] = v; break;
        case T_F32: ((float *)op->buf)[j] = (float)v; break;
        case T_I8: if (!FITS(v, -128.0, 127.0)) return j; ((int8_t *)op->buf)[j] = (int8_t)v; break;
        case T_U8: if (!FITS(v, 0.0, 255.0)) return j; ((uint8_t *)op->buf)[j] = (uint8_t)v; break;
        case T_I16: if (!FITS(v, -32768.0, 32767.0)) return j; ((int16_t *)op->buf)[j] = (int16_t)v; break;
        case T_U16: if (!FITS(v, 0.0, 65535.0)) return j; ((uint16_t *)op->buf)[j] = (uint16_t)v; break;
        case T_I32: if (!FITS(v, -2147483648.0, 2147483647.0)) return j; ((int32_t *)op->buf)[j] = (int32_t)v; break;
        case T_U32: if (!FITS(v, 0.0, 4294967295.0)) return j; ((uint32_t *)op->buf)[j] = (uint32_t)v; break;
        case T_I64: if (!FITS_BELOW(v, -9223372036854775808.0, 9223372036854775808.0)) return j;
            ((int64_t *)op->buf)[j] = (int64_t)v; break;
        case T_U64: if (!FITS_BELOW(v, 0.0, 18446744073709551616.0)) return j;
            ((uint64_t *)op->buf)[j] = (uint64_t)v; break;
        default: ((bool *)op->buf)[j] = v != 0.0; break;
        }
    }
    return -1;
}

/* Returns -1, or the index of the first Int64/UInt64 value of magnitude >= 2^53. */
static int64_t from_buf(const Op *op, double *z) {
    if (op->type == T_I64 || op->type == T_U64) {
        for (int64_t j = 0; j < op->n; j++) {
            if (op->type == T_U64 ? ((uint64_t *)op->buf)[j] >= (1ULL << 53)
                                  : ((int64_t *)op->buf)[j] >= (1LL << 53) || ((int64_t *)op->buf)[j] <= -(1LL << 53))
                return j;
        }
    }
    for (int64_t j = 0; j < op->n; j++) {
        double v;
        switch (op->type) {
        case T_F64: v = ((double *)op->buf)[j]; break;
        case T_F32: v = (double)((float *)op->buf)[j]; break;
        case T_I8: v = (double)((int8_t *)op->buf)[j]; break;
        case T_U8: v = (double)((uint8_t *)op->buf)[j]; break;
        case T_I16: v = (double)((int16_t *)op->buf)[j]; break;
        case T_U16: v = (double)((uint16_t *)op->buf)[j]; break;
        case T_I32: v = (double)((int32_t *)op->buf)[j]; break;
        case T_U32: v = (double)((uint32_t *)op->buf)[j]; break;
        case T_I64: v = (double)((int64_t *)op->buf)[j]; break;
        case T_U64: v = (double)((uint64_t *)op->buf)[j]; break;
        default: v = ((bool *)op->buf)[j] ? 1.0 : 0.0; break;
        }
        z[op->idx[j]] = v;
    }
    return -1;
}

static int call(const Op *op, double *z, double t, int64_t *bad) {
    bool event = false, term = false, early = false;
    double last = 0.0;
    int st;
    switch (op->kind) {
    case OP_SET: {
        void *p = op->buf ? op->buf : (void *)(z + op->idx[0]);
        if (op->buf && (*bad = to_buf(op, z)) >= 0) return EXCHANGE;
        st = op->fmi3 ? ((set_get3)op->fn)(op->comp, op->vr, (size_t)op->n, p, (size_t)op->n)
                      : ((set_get2)op->fn)(op->comp, op->vr, (size_t)op->n, p);
        return st;
    }
    case OP_GET: {
        void *p = op->buf ? op->buf : (void *)(z + op->idx[0]);
        st = op->fmi3 ? ((set_get3)op->fn)(op->comp, op->vr, (size_t)op->n, p, (size_t)op->n)
                      : ((set_get2)op->fn)(op->comp, op->vr, (size_t)op->n, p);
        if (st <= 1 && op->buf && (*bad = from_buf(op, z)) >= 0) return EXCHANGE;
        return st;
    }
    case OP_STEP2:
        return ((step2)op->fn)(op->comp, t, op->h, 1);
    default:
        st = ((step3)op->fn)(op->comp, t, op->h, true, &event, &term, &early, &last);
        if (st <= 1 && term) return 100;
        return st;
    }
}

/* Run steps run->k .. until the run ends, the record buffer is full (returns 1) or a call
 * fails (returns 2, run->failed_op/status/k say which). Returns 0 when the run is done. */
int wmr_kernel_run(const Op *ops, int64_t n_ops, double *z, double *rec, int64_t rec_width,
                   const int64_t *rec_idx, int64_t n_rec, const int64_t *watch_idx, int64_t n_watch, Run *run) {
    for (int64_t k = run->k; k < run->n_steps; k++) {
        if (run->row >= run->rows) { run->k = k; return 1; }
        double t = run->t0 + (double)k * run->h;
        for (int64_t i = 0; i < n_ops; i++) {
            const Op *op = &ops[i];
            int due = op->kind == OP_GET ? (k + 1) % op->rate == 0 : k % op->rate == 0;
            if (!due) continue;
            int st = call(op, z, t, &run->bad);
            if (st > 1) { run->k = k; run->failed_op = i; run->status = st; return 2; }
        }
        for (int64_t j = 0; j < n_watch; j++) {
            double m = fabs(z[watch_idx[j]]);
            if (!(m <= run->peak)) run->peak = m == m ? m : INFINITY;
        }
        if ((k + 1) % run->every == 0 || k + 1 == run->n_steps) {
            double *r = rec + run->row * rec_width;
            r[0] = run->t0 + (double)(k + 1) * run->h;
            for (int64_t j = 0; j < n_rec; j++) r[1 + j] = z[rec_idx[j]];
            run->row++;
        }
        if (run->realtime) {
            /* step k is due done at wall0 + (k + 1) h / rt_factor, when step k + 1 starts */
            double target = run->wall0 + (double)(k + 1) * run->h / run->rt_factor, t_now = now_s();
            double late = t_now - target;
            if (run->lateness) run->lateness[k] = late;
            if (late > run->tolerance) run->misses++;
            if (late > 0.0 && late > run->late_max) run->late_max = late;
            if (late < 0.0) {
                if (target - run->spin > t_now) sleep_until(target - run->spin);
                while ((t_now = now_s()) < target) {}
            }
            if (run->wake) run->wake[k] = t_now - target;
        }
    }
    run->k = run->n_steps;
    return 0;
}

/* -- a chunk of runs of one prepared system (co_sim/batch/prepared.py, PreparedSystem.run_chunk) --
 * Each run: every instance reset, set up (FMI 2 setupExperiment), given its parameters (one set
 * call per value type, the values of run r at vals + r * stride), put into initialisation mode;
 * then System.run's consistent initialisation (co_sim/system.py, _consistent_init, for a system
 * whose initialisation groups are single instances): every instance's outputs into z, the
 * exchange (per instance in initialisation order: inputs set from z, outputs read), every instance
 * leaves initialisation mode, the outputs again, and the exchange once more if z changed; row 0
 * recorded, the steps (wmr_kernel_run), every instance terminated. The first failing call stops
 * the chunk (returns 2; the batch says where); the caller runs that run again on the per-run path,
 * which reports it (the caller also terminates and frees the instances). */
typedef int (*fn_comp)(void *);
typedef int (*fn_setup2)(void *, int, double, double, int, double);
typedef int (*fn_enter3)(void *, bool, double, double, bool, double);

typedef struct {
    void *fn;
    const uint32_t *vr;
    int64_t n;
    const char *vals;    /* the values of run 0; run r's at vals + r * stride */
    int64_t stride;      /* [bytes] */
} ParSet;

typedef struct {
    int32_t fmi3, n_par;
    void *comp, *reset, *setup, *enter, *exit_init, *terminate;
    const ParSet *par;
} Inst;

typedef struct {
    int64_t n_runs;
    int64_t run;          /* in: first run; out: the failed run, or n_runs */
    int64_t n_inst;
    const Inst *inst;
    const int64_t *seq_all; int64_t n_all;   /* op indices: every instance's gets, in plan order */
    const int64_t *seq_x; int64_t n_x;       /* the initialisation exchange */
    double start, stop;
    int32_t stop_defined, fmi3;
    int64_t n_z;
    double *z, *before;
    int64_t rows;         /* rows per run: n_steps + 1 */
    double *rec;          /* n_runs x rows x (1 + n_rec) */
    /* out, of the failed run: phase (1 reset, 2 setupExperiment, 3 parameters, 4 enter, 5 the
     * exchange, 6 exit, 7 the steps), instance, op, status, step */
    int32_t phase, status;
    int64_t f_inst, f_op, f_k;
} Batch;

static int seq(const Op *ops, const int64_t *s, int64_t n, double *z, double t, Batch *b, int64_t *bad) {
    for (int64_t i = 0; i < n; i++) {
        int st = call(&ops[s[i]], z, t, bad);
        if (st > 1) { b->phase = 5; b->f_op = s[i]; b->status = st; return 1; }
    }
    return 0;
}

static void terminate_all(const Batch *b) {
    for (int64_t i = 0; i < b->n_inst; i++) ((fn_comp)b->inst[i].terminate)(b->inst[i].comp);
}

int wmr_kernel_batch(const Op *ops, int64_t n_ops, Batch *b, const int64_t *rec_idx, int64_t n_rec, Run *run) {
    int64_t width = 1 + n_rec, bad = -1;
    for (int64_t r = b->run; r < b->n_runs; r++) {
        b->run = r;
        double t = b->start;
        for (int64_t i = 0; i < b->n_inst; i++) {
            const Inst *in = &b->inst[i];
            int st;
            b->f_inst = i;
            if ((st = ((fn_comp)in->reset)(in->comp)) > 1) { b->phase = 1; b->status = st; return 2; }
            if (!in->fmi3 && (st = ((fn_setup2)in->setup)(in->comp, 0, 0.0, t, b->stop_defined,
                                                          b->stop_defined ? b->stop : 0.0)) > 1) {
                b->phase = 2; b->status = st; return 2;
            }
            for (int32_t j = 0; j < in->n_par; j++) {
                const ParSet *p = &in->par[j];
                void *v = (void *)(p->vals + r * p->stride);
                st = in->fmi3 ? ((set_get3)p->fn)(in->comp, p->vr, (size_t)p->n, v, (size_t)p->n)
                              : ((set_get2)p->fn)(in->comp, p->vr, (size_t)p->n, v);
                if (st > 1) { b->phase = 3; b->status = st; return 2; }
            }
            st = in->fmi3 ? ((fn_enter3)in->enter)(in->comp, false, 0.0, t, b->stop_defined != 0,
                                                   b->stop_defined ? b->stop : 0.0)
                          : ((fn_comp)in->enter)(in->comp);
            if (st > 1) { b->phase = 4; b->status = st; return 2; }
        }
        double *z = b->z;
        for (int64_t j = 0; j < b->n_z; j++) z[j] = 0.0;
        if (seq(ops, b->seq_all, b->n_all, z, t, b, &bad) || seq(ops, b->seq_x, b->n_x, z, t, b, &bad))
            return 2;
        for (int64_t j = 0; j < b->n_z; j++) b->before[j] = z[j];
        for (int64_t i = 0; i < b->n_inst; i++) {
            int st = ((fn_comp)b->inst[i].exit_init)(b->inst[i].comp);
            if (st > 1) { b->phase = 6; b->f_inst = i; b->status = st; return 2; }
        }
        if (seq(ops, b->seq_all, b->n_all, z, t, b, &bad)) return 2;
        int changed = 0;
        for (int64_t j = 0; j < b->n_z && !changed; j++)
            changed = !(z[j] == b->before[j] || (z[j] != z[j] && b->before[j] != b->before[j]));
        if (changed && seq(ops, b->seq_x, b->n_x, z, t, b, &bad)) return 2;
        double *rec = b->rec + r * b->rows * width;
        rec[0] = b->start;
        for (int64_t j = 0; j < n_rec; j++) rec[1 + j] = z[rec_idx[j]];
        run->k = 0;
        run->row = 1;
        run->rows = b->rows;
        int rc = wmr_kernel_run(ops, n_ops, z, rec, width, rec_idx, n_rec, NULL, 0, run);
        if (rc != 0) { b->phase = 7; b->f_op = run->failed_op; b->status = run->status; b->f_k = run->k; return 2; }
        terminate_all(b);
    }
    b->run = b->n_runs;
    return 0;
}
