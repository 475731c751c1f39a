/* Test driver linked statically with one model and one FMI layer, built with
 * -fsanitize=address,undefined by tests/test_native_sanitize.py.
 *
 *   driver vectors.csv [n_fuzz]
 *
 * 1. Replays the test vectors (same protocol as wmr_fmu.native.replay) and
 *    fails if any output differs from the Python reference by more than
 *    1e-12 relative to the column's scale (as replay.rel_error).
 * 2. Drives a deterministic fuzzed sequence (xorshift64*): inputs from
 *    {NaN, ±inf, 0, -0, ±1e308, denormal, random}, step sizes from
 *    {0, negative, NaN, inf, 1e-300, random}, get/set/serialise state, reset,
 *    bad parameters. Every call must return the status its arguments call for; a step
 *    with finite inputs and h > 0 may be refused only by the model, with a log message.
 * Exit status 0 when everything held; the sanitizers abort on any report. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define WMR_LAYER
#include "model_vars.h"

#if WMR_FMI == 3
#include "fmi3Functions.h"
typedef fmi3Instance Comp;
#define ST_OK fmi3OK
#else
#include "fmi2Functions.h"
typedef fmi2Component Comp;
#define ST_OK fmi2OK
#endif

static int quiet = 0;
static long n_messages = 0;

#if WMR_FMI == 3
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env; (void)status; (void)category;
    n_messages++;
    if (!quiet) fprintf(stderr, "log: %s\n", message);
}
#else
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)status; (void)category;
    n_messages++;
    if (!quiet) fprintf(stderr, "log: %s\n", message);
}
static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
#endif

static Comp instantiate(void) {
#if WMR_FMI == 3
    return fmi3InstantiateCoSimulation("driver", INSTANTIATION_TOKEN, "", fmi3False, fmi3True, fmi3False, fmi3False,
                                       NULL, 0, NULL, logger, NULL);
#else
    return fmi2Instantiate("driver", fmi2CoSimulation, INSTANTIATION_TOKEN, "", &callbacks, fmi2False, fmi2True);
#endif
}

static int enter_init(Comp c, double t0) {
#if WMR_FMI == 3
    return fmi3EnterInitializationMode(c, fmi3False, 0.0, t0, fmi3False, 0.0);
#else
    fmi2Status st = fmi2SetupExperiment(c, fmi2False, 0.0, t0, fmi2False, 0.0);
    return st != fmi2OK ? st : fmi2EnterInitializationMode(c);
#endif
}

static int exit_init(Comp c) {
#if WMR_FMI == 3
    return fmi3ExitInitializationMode(c);
#else
    return fmi2ExitInitializationMode(c);
#endif
}

static int do_step(Comp c, double t, double h) {
#if WMR_FMI == 3
    fmi3Boolean ev, term, early;
    fmi3Float64 last;
    return fmi3DoStep(c, t, h, fmi3True, &ev, &term, &early, &last);
#else
    return fmi2DoStep(c, t, h, fmi2True);
#endif
}

static void free_inst(Comp c) {
#if WMR_FMI == 3
    fmi3FreeInstance(c);
#else
    fmi2FreeInstance(c);
#endif
}

static int do_reset(Comp c) {
#if WMR_FMI == 3
    return fmi3Reset(c);
#else
    return fmi2Reset(c);
#endif
}

/* by name: set/get a value of any type (reals, integers incl. enumerations, booleans) */
static int find_name(const char *const *names, int n, const char *name) {
    int k;
    for (k = 0; k < n; k++)
        if (strcmp(names[k], name) == 0) return k;
    return -1;
}

static int set_value(Comp c, const char *name, double value) {
    int k = find_name(NAME_REAL, N_REAL, name);
    if (k >= 0) {
        unsigned int vr = VR_REAL[k];
#if WMR_FMI == 3
        return fmi3SetFloat64(c, &vr, 1, &value, 1);
#else
        return fmi2SetReal(c, &vr, 1, &value);
#endif
    }
    k = find_name(NAME_INT, N_INT, name);
    if (k >= 0) {
        unsigned int vr = VR_INT[k];
#if WMR_FMI == 3
        if (ENUM_INT[k]) {
            fmi3Int64 v = (fmi3Int64)value;
            return fmi3SetInt64(c, &vr, 1, &v, 1);
        } else {
            fmi3Int32 v = (fmi3Int32)value;
            return fmi3SetInt32(c, &vr, 1, &v, 1);
        }
#else
        fmi2Integer v = (fmi2Integer)value;
        return fmi2SetInteger(c, &vr, 1, &v);
#endif
    }
#if WMR_FMI == 3
    k = find_name(NAME_U64, N_U64, name);
    if (k >= 0) { /* a counter: a signed reading as its two's complement */
        unsigned int vr = VR_U64[k];
        fmi3UInt64 v = (fmi3UInt64)(int64_t)value;
        return fmi3SetUInt64(c, &vr, 1, &v, 1);
    }
#endif
    k = find_name(NAME_BOOL, N_BOOL, name);
    if (k >= 0) {
        unsigned int vr = VR_BOOL[k];
#if WMR_FMI == 3
        fmi3Boolean v = value != 0.0;
        return fmi3SetBoolean(c, &vr, 1, &v, 1);
#else
        fmi2Boolean v = value != 0.0;
        return fmi2SetBoolean(c, &vr, 1, &v);
#endif
    }
    fprintf(stderr, "driver: no variable %s\n", name);
    exit(2);
}

static double get_value(Comp c, const char *name) {
    int k = find_name(NAME_REAL, N_REAL, name);
    int st;
    if (k >= 0) {
        unsigned int vr = VR_REAL[k];
        double v;
#if WMR_FMI == 3
        st = fmi3GetFloat64(c, &vr, 1, &v, 1);
#else
        st = fmi2GetReal(c, &vr, 1, &v);
#endif
        if (st != ST_OK) { fprintf(stderr, "driver: get %s failed\n", name); exit(1); }
        return v;
    }
    k = find_name(NAME_INT, N_INT, name);
    if (k >= 0) {
        unsigned int vr = VR_INT[k];
#if WMR_FMI == 3
        if (ENUM_INT[k]) {
            fmi3Int64 v;
            st = fmi3GetInt64(c, &vr, 1, &v, 1);
            if (st != ST_OK) exit(1);
            return (double)v;
        } else {
            fmi3Int32 v;
            st = fmi3GetInt32(c, &vr, 1, &v, 1);
            if (st != ST_OK) exit(1);
            return (double)v;
        }
#else
        fmi2Integer v;
        st = fmi2GetInteger(c, &vr, 1, &v);
        if (st != ST_OK) exit(1);
        return (double)v;
#endif
    }
#if WMR_FMI == 3
    k = find_name(NAME_U64, N_U64, name);
    if (k >= 0) {
        unsigned int vr = VR_U64[k];
        fmi3UInt64 v;
        st = fmi3GetUInt64(c, &vr, 1, &v, 1);
        if (st != ST_OK) exit(1);
        return (double)v;
    }
#endif
    k = find_name(NAME_BOOL, N_BOOL, name);
    if (k >= 0) {
        unsigned int vr = VR_BOOL[k];
#if WMR_FMI == 3
        fmi3Boolean v;
        st = fmi3GetBoolean(c, &vr, 1, &v, 1);
#else
        fmi2Boolean v;
        st = fmi2GetBoolean(c, &vr, 1, &v);
#endif
        if (st != ST_OK) exit(1);
        return v ? 1.0 : 0.0;
    }
    fprintf(stderr, "driver: no variable %s\n", name);
    exit(2);
}

static char kind_of(const char *name) {
    int k = find_name(NAME_REAL, N_REAL, name);
    if (k >= 0) return KIND_REAL[k];
    k = find_name(NAME_INT, N_INT, name);
    if (k >= 0) return KIND_INT[k];
    k = find_name(NAME_BOOL, N_BOOL, name);
    if (k >= 0) return KIND_BOOL[k];
#if WMR_FMI == 3
    k = find_name(NAME_U64, N_U64, name);
    if (k >= 0) return KIND_U64[k];
#endif
    return 0;
}

/* ---- CSV ---- */
#define MAX_COLS 128
#define MAX_ROWS 20000

typedef struct {
    int ncol, nrow;
    char *names[MAX_COLS];
    char (*cases)[64];
    double *v; /* nrow x ncol, column 0 unused (case) */
} Table;

static void read_csv(const char *path, Table *t) {
    FILE *f = fopen(path, "r");
    static char line[65536];
    char *tok;
    if (!f) { fprintf(stderr, "driver: cannot open %s\n", path); exit(2); }
    if (!fgets(line, sizeof line, f)) exit(2);
    line[strcspn(line, "\r\n")] = 0;
    t->ncol = 0;
    for (tok = strtok(line, ","); tok && t->ncol < MAX_COLS; tok = strtok(NULL, ","))
        t->names[t->ncol++] = strdup(tok);
    t->v = (double *)calloc((size_t)MAX_ROWS * t->ncol, sizeof(double));
    t->cases = calloc(MAX_ROWS, sizeof *t->cases);
    t->nrow = 0;
    while (t->nrow < MAX_ROWS && fgets(line, sizeof line, f)) {
        int col = 0;
        line[strcspn(line, "\r\n")] = 0;
        for (tok = strtok(line, ","); tok && col < t->ncol; tok = strtok(NULL, ","), col++) {
            if (col == 0) snprintf(t->cases[t->nrow], 64, "%s", tok);
            else t->v[(size_t)t->nrow * t->ncol + col] = strtod(tok, NULL);
        }
        t->nrow++;
    }
    fclose(f);
}

static double cell(const Table *t, int row, int col) { return t->v[(size_t)row * t->ncol + col]; }

static int col_of(const Table *t, const char *name) {
    int k;
    for (k = 0; k < t->ncol; k++)
        if (strcmp(t->names[k], name) == 0) return k;
    return -1;
}

static int replay(const Table *t) {
    int icase = 0, r0 = 0, failures = 0, k, ti = col_of(t, "time"), hi = col_of(t, "h");
    double *scale = calloc((size_t)t->ncol, sizeof(double));
    for (k = 0; k < t->ncol; k++) {
        int r;
        for (r = 0; r < t->nrow; r++) {
            double a = fabs(cell(t, r, k));
            if (a > scale[k]) scale[k] = a;
        }
        scale[k] = scale[k] > 1e-300 ? scale[k] : 1e-300;
    }
    while (r0 < t->nrow) {
        int r1 = r0, r;
        Comp c;
        while (r1 < t->nrow && strcmp(t->cases[r1], t->cases[r0]) == 0) r1++;
        c = instantiate();
        if (!c || enter_init(c, cell(t, r0, ti)) != ST_OK) return 1;
        for (k = 1; k < t->ncol; k++) {
            char kind = kind_of(t->names[k]);
            if (kind == 'p' || kind == 't' || kind == 'i')
                if (set_value(c, t->names[k], cell(t, r0, k)) != ST_OK) return 1;
        }
        if (exit_init(c) != ST_OK) return 1;
        for (r = r0; r < r1; r++) {
            if (r > r0) {
                for (k = 1; k < t->ncol; k++)
                    if (kind_of(t->names[k]) == 'i') set_value(c, t->names[k], cell(t, r, k));
                if (do_step(c, cell(t, r - 1, ti), cell(t, r, hi)) != ST_OK) return 1;
            }
            for (k = 1; k < t->ncol; k++) {
                if (kind_of(t->names[k]) == 'o') {
                    double ref = cell(t, r, k), got = get_value(c, t->names[k]);
                    double den;
#if WMR_FMI == 2 && defined(WMR_COUNTER_OUT)
                    if (strcmp(t->names[k], WMR_COUNTER_OUT) == 0) { /* the register as its FMI 2 signed reading */
                        int64_t bits = (int64_t)cell(t, r, col_of(t, WMR_COUNTER_OUT_WIDTH));
                        int64_t half = (int64_t)1 << (bits - 1), n = (int64_t)ref;
                        ref = (double)((n + half) % ((int64_t)1 << bits) - half);
                    }
#endif
                    den = fabs(ref) > scale[k] ? fabs(ref) : scale[k];
                    if (!(fabs(got - ref) / den <= 1e-12)) {
                        if (failures++ < 10)
                            fprintf(stderr, "mismatch case %s row %d %s: got %.17g expected %.17g\n",
                                    t->cases[r0], r - r0, t->names[k], got, ref);
                    }
                }
            }
        }
        free_inst(c);
        icase++;
        r0 = r1;
    }
    free(scale);
    printf("replayed %d cases, %d rows, %d mismatches\n", icase, t->nrow, failures);
    return failures != 0;
}

/* ---- fuzz ---- */
static uint64_t rng = 0x9E3779B97F4A7C15ull;
static uint64_t next_u64(void) {
    rng ^= rng >> 12; rng ^= rng << 25; rng ^= rng >> 27;
    return rng * 0x2545F4914F6CDD1Dull;
}
static double uniform(void) { return (double)(next_u64() >> 11) * (1.0 / 9007199254740992.0); }

static double fuzz_value(int *finite) {
    static const double specials[] = {0.0, -0.0, 1e308, -1e308, 5e-324, 1.0, -1.0, 1e-300};
    uint64_t k = next_u64() % 16;
    *finite = 1;
    if (k == 0) { *finite = 0; return NAN; }
    if (k == 1) { *finite = 0; return INFINITY; }
    if (k == 2) { *finite = 0; return -INFINITY; }
    if (k < 8) return specials[next_u64() % 8];
    return (uniform() - 0.5) * 20.0;
}

static double fuzz_h(int *good) {
    uint64_t k = next_u64() % 10;
    *good = 0;
    if (k == 0) return 0.0;
    if (k == 1) return -uniform();
    if (k == 2) return NAN;
    if (k == 3) return INFINITY;
    *good = 1;
    if (k == 4) return 1e-300;
    if (k == 5) return uniform() + 1e-9;
    return 0.2 * uniform() + 1e-6;
}

static int get_real_value(Comp c, int k, double *v) {
    unsigned int vr = VR_REAL[k];
#if WMR_FMI == 3
    return fmi3GetFloat64(c, &vr, 1, v, 1);
#else
    return fmi2GetReal(c, &vr, 1, v);
#endif
}

/* the status of a getter of real k, or OK when k < 0 (no such variable) */
static int get_real(Comp c, int k) {
    double v;
    return k < 0 ? ST_OK : get_real_value(c, k, &v);
}

static int expect(int ok, const char *what, long it) {
    if (!ok) fprintf(stderr, "fuzz iteration %ld: unexpected status for %s\n", it, what);
    return ok ? 0 : 1;
}

#if WMR_FMI == 3
#define GETSTATE fmi3GetFMUState
#define SETSTATE fmi3SetFMUState
#define FREESTATE fmi3FreeFMUState
#define SERSIZE fmi3SerializedFMUStateSize
#define SERIALIZE fmi3SerializeFMUState
#define DESERIALIZE fmi3DeserializeFMUState
typedef fmi3FMUState State;
typedef fmi3Byte Byte;
#else
#define GETSTATE fmi2GetFMUstate
#define SETSTATE fmi2SetFMUstate
#define FREESTATE fmi2FreeFMUstate
#define SERSIZE fmi2SerializedFMUstateSize
#define SERIALIZE fmi2SerializeFMUstate
#define DESERIALIZE fmi2DeSerializeFMUstate
typedef fmi2FMUstate State;
typedef fmi2Byte Byte;
#endif

static int fuzz(long n) {
    Comp c = instantiate();
    int bad = 0, k, n_inputs = 0, inputs[N_REAL > 0 ? N_REAL : 1];
    double t = 0.0;
    long it, m0, refused = 0;
    int errored, first_param = -1;
    State saved = NULL;
    if (!c) return 1;
    for (k = 0; k < N_REAL; k++) {
        if (KIND_REAL[k] == 'i') inputs[n_inputs++] = k;
        if (KIND_REAL[k] == 'p' && first_param < 0) first_param = k;
    }
    bad += expect(enter_init(c, 0.0) == ST_OK, "enterInitializationMode", -1);
    bad += expect(exit_init(c) == ST_OK, "exitInitializationMode", -1);
    for (it = 0; it < n; it++) {
        uint64_t op = next_u64() % 20;
        int all_finite = 1, good_h, j;
        double h;
        for (j = 0; j < n_inputs; j++) {
            int fin;
            double v = fuzz_value(&fin);
            unsigned int vr = VR_REAL[inputs[j]];
            all_finite &= fin;
#if WMR_FMI == 3
            bad += expect(fmi3SetFloat64(c, &vr, 1, &v, 1) == ST_OK, "set input", it);
#else
            bad += expect(fmi2SetReal(c, &vr, 1, &v) == ST_OK, "set input", it);
#endif
        }
        h = fuzz_h(&good_h);
        m0 = n_messages;
        j = do_step(c, t, h);
        if (good_h && all_finite) {
            /* accepted, or refused by the model itself (theta past the counter range, t + h == t
             * for the odometry's dt, ...) with a log message saying why */
            bad += expect(j == ST_OK || n_messages > m0, "doStep with finite inputs and h > 0", it);
            if (j == ST_OK) t += h;
            else refused++;
        } else {
            bad += expect(j != ST_OK, "doStep with a non-finite input or h <= 0", it);
        }
        /* a step whose outputs became non-finite (extreme but finite inputs) leaves the instance in
         * the error state: every call but reset and free is refused there (a parameter's getter
         * tells); otherwise a getter refuses exactly the non-finite outputs */
        errored = j != ST_OK && get_real(c, first_param) != ST_OK;
        for (k = 0; k < N_REAL; k++) {
            double v = 0.0;
            int st = get_real_value(c, k, &v);
            if (errored)
                bad += expect(st != ST_OK, "get in the error state", it);
            else if ((KIND_REAL[k] == 'o' || KIND_REAL[k] == 'l') && !isfinite(v))
                bad += expect(st != ST_OK, "get of a non-finite output", it);
            else
                bad += expect(st == ST_OK, "get", it);
        }
        if (errored) {
            bad += expect(do_reset(c) == ST_OK, "reset from the error state", it);
            bad += expect(enter_init(c, 0.0) == ST_OK, "enterInitializationMode after reset", it);
            bad += expect(exit_init(c) == ST_OK, "exitInitializationMode after reset", it);
            t = 0.0;
            continue;
        }
        if (op == 0) {
            bad += expect(GETSTATE(c, &saved) == ST_OK, "getFMUState", it);
        } else if (op == 1 && saved) {
            bad += expect(SETSTATE(c, saved) == ST_OK, "setFMUState", it);
        } else if (op == 2 && saved) {
            size_t size = 0;
            Byte *buf;
            State back = NULL;
            bad += expect(SERSIZE(c, saved, &size) == ST_OK, "serializedSize", it);
            buf = (Byte *)malloc(size);
            bad += expect(SERIALIZE(c, saved, buf, size) == ST_OK, "serialize", it);
            bad += expect(DESERIALIZE(c, buf, size, &back) == ST_OK, "deserialize", it);
            bad += expect(DESERIALIZE(c, buf, size - 1, &back) != ST_OK, "deserialize short", it);
            buf[0] ^= 0xFF;
            {
                State junk = NULL;
                bad += expect(DESERIALIZE(c, buf, size, &junk) != ST_OK, "deserialize corrupt", it);
            }
            bad += expect(SETSTATE(c, back) == ST_OK, "setFMUState(deserialized)", it);
            FREESTATE(c, &back);
            free(buf);
        } else if (op == 3) {
            /* reset, then a bad value for every real parameter in turn must fail exit init or pass model checks */
            bad += expect(do_reset(c) == ST_OK, "reset", it);
            bad += expect(enter_init(c, 0.0) == ST_OK, "enterInitializationMode after reset", it);
            for (k = 0; k < N_REAL; k++)
                if (KIND_REAL[k] == 'p' && next_u64() % 4 == 0) {
                    int fin;
                    double v = fuzz_value(&fin);
                    unsigned int vr = VR_REAL[k];
#if WMR_FMI == 3
                    fmi3SetFloat64(c, &vr, 1, &v, 1);
#else
                    fmi2SetReal(c, &vr, 1, &v);
#endif
                }
            if (exit_init(c) != ST_OK) {
                /* refused: start again from the defaults */
                if (saved) FREESTATE(c, &saved);
                free_inst(c);
                c = instantiate();
                bad += expect(c != NULL, "instantiate", it);
                bad += expect(enter_init(c, 0.0) == ST_OK, "enterInitializationMode", it);
                bad += expect(exit_init(c) == ST_OK, "exitInitializationMode (defaults)", it);
            }
            t = 0.0;
        }
    }
    if (saved) FREESTATE(c, &saved);
    free_inst(c);
    printf("fuzzed %ld iterations, %ld log messages, %ld steps refused by the model, %d unexpected statuses\n", n,
           n_messages, refused, bad);
    return bad != 0;
}

int main(int argc, char **argv) {
    Table t;
    int rc = 0, k;
    long n = argc > 2 ? atol(argv[2]) : 20000;
    if (argc < 2) { fprintf(stderr, "usage: %s vectors.csv [n_fuzz]\n", argv[0]); return 2; }
    read_csv(argv[1], &t);
    rc |= replay(&t);
    quiet = 1;
    rc |= fuzz(n);
    for (k = 0; k < t.ncol; k++) free(t.names[k]);
    free(t.v);
    free(t.cases);
    return rc;
}
