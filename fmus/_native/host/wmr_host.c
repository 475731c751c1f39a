/* Minimal FMI 2.0 / 3.0 Co-Simulation host in C: loads an extracted FMU's
 * shared library with dlopen, steps it, times doStep, reports outputs.
 *
 *   wmr_host 2|3 <unzipdir> <modelIdentifier> <guid|token> <n_steps> <h> [r<vr>=<value>|i<vr>=<value>|e<vr>=<value>]... [get=<vr>,<vr>...]
 *
 * r: Real/Float64 value set before initialisation ends and held; i: Integer/Int32;
 * e: Enumeration (FMI 2 Integer, FMI 3 Int64). Prints one line of key=value:
 * steps, seconds, ns_per_step, python_in_process (libpython mapped into this
 * process: 1/0), and the Real outputs requested with get=.
 * WMR_HOST_PRELOAD=<lib.so> is dlopen'ed with RTLD_GLOBAL first: pythonfmu
 * binaries expect the Python C API to be present in the process already.
 * Exit status: 0 on success, 1 when any FMI call fails. */
#define _POSIX_C_SOURCE 200809L
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#ifdef _WIN32
#include <windows.h>
#define PLATFORM2 "win64"
#define PLATFORM3 "x86_64-windows"
#define LIB_EXT ".dll"
#define RTLD_NOW 0
#define RTLD_LOCAL 0
#define RTLD_GLOBAL 0
static void *dlopen(const char *path, int flags) { (void)flags; return (void *)LoadLibraryA(path); }
static void *dlsym(void *lib, const char *name) { return (void *)GetProcAddress((HMODULE)lib, name); }
static const char *dlerror(void) {
    static char buf[64];
    snprintf(buf, sizeof buf, "Windows error %lu", (unsigned long)GetLastError());
    return buf;
}
#else
#include <dlfcn.h>
#define LIB_EXT ".so"
#if defined(__aarch64__)
#define PLATFORM2 "aarch64-linux"
#define PLATFORM3 "aarch64-linux"
#else
#define PLATFORM2 "linux64"
#define PLATFORM3 "x86_64-linux"
#endif
#endif

#include "fmi2Functions.h"
#include "fmi3Functions.h"

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                    fmi2String message, ...) {
    va_list ap;
    (void)env; (void)category;
    if (status == fmi2OK) return;
    fprintf(stderr, "[%s] ", name);
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env; (void)category;
    if (status != fmi3OK) fprintf(stderr, "%s\n", message);
}

static void *sym(void *lib, const char *name) {
    void *p = dlsym(lib, name);
    if (!p) {
        fprintf(stderr, "wmr_host: symbol %s missing: %s\n", name, dlerror());
        exit(1);
    }
    return p;
}

static int python_in_process(void) {
#ifdef _WIN32
    char dll[32];
    int minor;
    for (minor = 6; minor < 30; minor++) {
        snprintf(dll, sizeof dll, "python3%d.dll", minor);
        if (GetModuleHandleA(dll)) return 1;
    }
    return 0;
#else
    FILE *f = fopen("/proc/self/maps", "r");
    char line[1024];
    int found = 0;
    if (!f) return -1;
    while (fgets(line, sizeof line, f))
        if (strstr(line, "libpython")) found = 1;
    fclose(f);
    return found;
#endif
}

static double now(void) {
#ifdef _WIN32
    LARGE_INTEGER c, f;
    QueryPerformanceCounter(&c);
    QueryPerformanceFrequency(&f);
    return (double)c.QuadPart / (double)f.QuadPart;
#else
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
#endif
}

#define MAXV 64
#define FAIL(what) do { fprintf(stderr, "wmr_host: %s failed\n", what); return 1; } while (0)

/* Script mode, "wmr_host script <file>|-": many FMUs and runs in one process (one wine or qemu
 * start replays every FMU). One command a line:
 *   load 2|3 <unzipdir> <modelIdentifier> <guid|token>   load the FMU's library for this platform
 *   inst                 instantiate (Co-Simulation, logging on)
 *   init <t0>            (FMI 2: setupExperiment and) enterInitializationMode at t0
 *   set <tag><vr>=<value>...   tag r Real/Float64, i Integer/Int32, e Enumeration (FMI 3 Int64), b Boolean,
 *                              u UInt64 (FMI 3)
 *   exit                 exitInitializationMode
 *   step <t> <h>         doStep(t, h)
 *   get <tag><vr>...     prints "G <value>..." (%.17g)
 *   free                 terminate and freeInstance
 * Every FMI call that does not return OK prints "S <function> <status>", every log message
 * "M <status> <message>", in call order, on stdout. Exit status 0 unless the script is malformed
 * or a library or instance is missing (then "X <reason>" and 1). */

static void script_logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                           fmi2String message, ...) {
    va_list ap;
    (void)env; (void)name; (void)category;
    printf("M %d ", (int)status);
    va_start(ap, message);
    vprintf(message, ap);
    va_end(ap);
    putchar('\n');
}

static void script_logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env; (void)category;
    printf("M %d %s\n", (int)status, message);
}

#define SCRIPT_SYM(T, var, name) T *var = (T *)sym(lib, name)
#define ST(fn, call) do { int st_ = (int)(call); if (st_ != 0) printf("S %s %d\n", fn, st_); } while (0)

static int script(FILE *in) {
    char line[65536], dir[4096], id[512], token[512];
    void *lib = NULL, *c = NULL;
    int fmi = 0;
    static fmi2CallbackFunctions cb2 = {script_logger2, calloc, free, NULL, NULL};
    while (fgets(line, sizeof line, in)) {
        char *cmd = strtok(line, " \t\r\n"), *a;
        if (!cmd) continue;
        if (strcmp(cmd, "load") == 0) {
            char path[8192];
            if (sscanf(cmd + strlen(cmd) + 1, "%d %4095s %511s %511s", &fmi, dir, id, token) != 4) {
                printf("X malformed load line\n");
                return 1;
            }
            snprintf(path, sizeof path, "%s/binaries/%s/%s" LIB_EXT, dir, fmi == 2 ? PLATFORM2 : PLATFORM3, id);
            lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);   /* kept loaded: the process ends soon */
            if (!lib) {
                printf("X cannot load %s: %s\n", path, dlerror());
                return 1;
            }
            continue;
        }
        if (!lib) { printf("X %s before load\n", cmd); return 1; }
        if (strcmp(cmd, "inst") == 0) {
            char uri[4200], res[4200];
            if (fmi == 2) {
                SCRIPT_SYM(fmi2InstantiateTYPE, inst, "fmi2Instantiate");
                snprintf(uri, sizeof uri, "file://%s/resources", dir);
                c = inst(id, fmi2CoSimulation, token, uri, &cb2, fmi2False, fmi2True);
            } else {
                SCRIPT_SYM(fmi3InstantiateCoSimulationTYPE, inst, "fmi3InstantiateCoSimulation");
                snprintf(res, sizeof res, "%s/resources/", dir);
                c = inst(id, token, res, fmi3False, fmi3True, fmi3False, fmi3False, NULL, 0, NULL, script_logger3, NULL);
            }
            if (!c) { printf("X instantiate returned NULL\n"); return 1; }
        } else if (!c) {
            printf("X %s before inst\n", cmd);
            return 1;
        } else if (strcmp(cmd, "init") == 0) {
            double t0 = strtod(strtok(NULL, " \t\r\n"), NULL);
            if (fmi == 2) {
                SCRIPT_SYM(fmi2SetupExperimentTYPE, setup, "fmi2SetupExperiment");
                SCRIPT_SYM(fmi2EnterInitializationModeTYPE, enter, "fmi2EnterInitializationMode");
                ST("fmi2SetupExperiment", setup(c, fmi2False, 0.0, t0, fmi2False, 0.0));
                ST("fmi2EnterInitializationMode", enter(c));
            } else {
                SCRIPT_SYM(fmi3EnterInitializationModeTYPE, enter, "fmi3EnterInitializationMode");
                ST("fmi3EnterInitializationMode", enter(c, fmi3False, 0.0, t0, fmi3False, 0.0));
            }
        } else if (strcmp(cmd, "exit") == 0) {
            if (fmi == 2) { SCRIPT_SYM(fmi2ExitInitializationModeTYPE, f, "fmi2ExitInitializationMode"); ST("fmi2ExitInitializationMode", f(c)); }
            else { SCRIPT_SYM(fmi3ExitInitializationModeTYPE, f, "fmi3ExitInitializationMode"); ST("fmi3ExitInitializationMode", f(c)); }
        } else if (strcmp(cmd, "step") == 0) {
            double t = strtod(strtok(NULL, " \t\r\n"), NULL), h = strtod(strtok(NULL, " \t\r\n"), NULL);
            if (fmi == 2) { SCRIPT_SYM(fmi2DoStepTYPE, f, "fmi2DoStep"); ST("fmi2DoStep", f(c, t, h, fmi2True)); }
            else {
                fmi3Boolean ev, te, early;
                fmi3Float64 last;
                SCRIPT_SYM(fmi3DoStepTYPE, f, "fmi3DoStep");
                ST("fmi3DoStep", f(c, t, h, fmi3True, &ev, &te, &early, &last));
            }
        } else if (strcmp(cmd, "set") == 0 || strcmp(cmd, "get") == 0) {
            int get = cmd[0] == 'g';
            if (get) printf("G");
            while ((a = strtok(NULL, " \t\r\n")) != NULL) {
                char tag = a[0], *eq = strchr(a, '=');
                unsigned int vr = (unsigned)strtoul(a + 1, NULL, 10);
                if (!get && !eq) { printf("X malformed set %s\n", a); return 1; }
                if (tag == 'r') {
                    double v = get ? 0.0 : strtod(eq + 1, NULL);
                    if (fmi == 2) {
                        if (get) { SCRIPT_SYM(fmi2GetRealTYPE, f, "fmi2GetReal"); ST("fmi2GetReal", f(c, &vr, 1, &v)); }
                        else { SCRIPT_SYM(fmi2SetRealTYPE, f, "fmi2SetReal"); ST("fmi2SetReal", f(c, &vr, 1, &v)); }
                    } else {
                        if (get) { SCRIPT_SYM(fmi3GetFloat64TYPE, f, "fmi3GetFloat64"); ST("fmi3GetFloat64", f(c, &vr, 1, &v, 1)); }
                        else { SCRIPT_SYM(fmi3SetFloat64TYPE, f, "fmi3SetFloat64"); ST("fmi3SetFloat64", f(c, &vr, 1, &v, 1)); }
                    }
                    if (get) printf(" %.17g", v);
                } else if (tag == 'i' || (tag == 'e' && fmi == 2) || (tag == 'b' && fmi == 2)) {
                    int v = get ? 0 : atoi(eq + 1);
                    if (tag == 'b') {
                        if (get) { SCRIPT_SYM(fmi2GetBooleanTYPE, f, "fmi2GetBoolean"); ST("fmi2GetBoolean", f(c, &vr, 1, &v)); }
                        else { SCRIPT_SYM(fmi2SetBooleanTYPE, f, "fmi2SetBoolean"); ST("fmi2SetBoolean", f(c, &vr, 1, &v)); }
                    } else if (fmi == 2) {
                        if (get) { SCRIPT_SYM(fmi2GetIntegerTYPE, f, "fmi2GetInteger"); ST("fmi2GetInteger", f(c, &vr, 1, &v)); }
                        else { SCRIPT_SYM(fmi2SetIntegerTYPE, f, "fmi2SetInteger"); ST("fmi2SetInteger", f(c, &vr, 1, &v)); }
                    } else {
                        fmi3Int32 w = v;
                        if (get) { SCRIPT_SYM(fmi3GetInt32TYPE, f, "fmi3GetInt32"); ST("fmi3GetInt32", f(c, &vr, 1, &w, 1)); }
                        else { SCRIPT_SYM(fmi3SetInt32TYPE, f, "fmi3SetInt32"); ST("fmi3SetInt32", f(c, &vr, 1, &w, 1)); }
                        v = w;
                    }
                    if (get) printf(" %d", v);
                } else if (tag == 'e') {
                    fmi3Int64 v = get ? 0 : (fmi3Int64)atoll(eq + 1);
                    if (get) { SCRIPT_SYM(fmi3GetInt64TYPE, f, "fmi3GetInt64"); ST("fmi3GetInt64", f(c, &vr, 1, &v, 1)); }
                    else { SCRIPT_SYM(fmi3SetInt64TYPE, f, "fmi3SetInt64"); ST("fmi3SetInt64", f(c, &vr, 1, &v, 1)); }
                    if (get) printf(" %lld", (long long)v);
                } else if (tag == 'u' && fmi == 3) { /* UInt64: a counter, a signed value as its two's complement */
                    fmi3UInt64 v = get ? 0 : (eq[1] == '-' ? (fmi3UInt64)strtoll(eq + 1, NULL, 10)
                                                           : (fmi3UInt64)strtoull(eq + 1, NULL, 10));
                    if (get) { SCRIPT_SYM(fmi3GetUInt64TYPE, f, "fmi3GetUInt64"); ST("fmi3GetUInt64", f(c, &vr, 1, &v, 1)); }
                    else { SCRIPT_SYM(fmi3SetUInt64TYPE, f, "fmi3SetUInt64"); ST("fmi3SetUInt64", f(c, &vr, 1, &v, 1)); }
                    if (get) printf(" %llu", (unsigned long long)v);
                } else if (tag == 'b') {
                    fmi3Boolean v = get ? fmi3False : atoi(eq + 1) != 0;
                    if (get) { SCRIPT_SYM(fmi3GetBooleanTYPE, f, "fmi3GetBoolean"); ST("fmi3GetBoolean", f(c, &vr, 1, &v, 1)); }
                    else { SCRIPT_SYM(fmi3SetBooleanTYPE, f, "fmi3SetBoolean"); ST("fmi3SetBoolean", f(c, &vr, 1, &v, 1)); }
                    if (get) printf(" %d", (int)v);
                } else {
                    printf("X unknown tag in %s\n", a);
                    return 1;
                }
            }
            if (get) putchar('\n');
        } else if (strcmp(cmd, "free") == 0) {
            if (fmi == 2) {
                SCRIPT_SYM(fmi2TerminateTYPE, term, "fmi2Terminate");
                SCRIPT_SYM(fmi2FreeInstanceTYPE, fr, "fmi2FreeInstance");
                ST("fmi2Terminate", term(c));
                fr(c);
            } else {
                SCRIPT_SYM(fmi3TerminateTYPE, term, "fmi3Terminate");
                SCRIPT_SYM(fmi3FreeInstanceTYPE, fr, "fmi3FreeInstance");
                ST("fmi3Terminate", term(c));
                fr(c);
            }
            c = NULL;
        } else {
            printf("X unknown command %s\n", cmd);
            return 1;
        }
    }
    fflush(stdout);
    return 0;
}

int main(int argc, char **argv) {
    int fmi, k, nr = 0, ni = 0, ne = 0, ng = 0;
    long n, s;
    double h, t = 0.0, t0, t1;
    unsigned int rvr[MAXV], ivr[MAXV], evr[MAXV], gvr[MAXV];
    double rval[MAXV], gval[MAXV];
    int ival[MAXV];
    fmi3Int64 eval[MAXV];
    char path[4096], uri[4200];
    void *lib;
    if (argc == 3 && strcmp(argv[1], "script") == 0) {
        FILE *in = strcmp(argv[2], "-") == 0 ? stdin : fopen(argv[2], "r");
        if (!in) { fprintf(stderr, "wmr_host: cannot open %s\n", argv[2]); return 2; }
        return script(in);
    }
    if (argc < 7) {
        fprintf(stderr, "usage: %s 2|3 unzipdir modelIdentifier guid n_steps h [rVR=x|iVR=n|eVR=n]... [get=VR,...]\n", argv[0]);
        return 2;
    }
    fmi = atoi(argv[1]);
    n = atol(argv[5]);
    h = strtod(argv[6], NULL);
    for (k = 7; k < argc; k++) {
        char *a = argv[k], *eq = strchr(a, '=');
        if (!eq) return 2;
        if (strncmp(a, "get=", 4) == 0) {
            char *tok;
            for (tok = strtok(a + 4, ","); tok && ng < MAXV; tok = strtok(NULL, ",")) gvr[ng++] = (unsigned)atoi(tok);
        } else if (a[0] == 'r' && nr < MAXV) {
            rvr[nr] = (unsigned)atoi(a + 1); rval[nr++] = strtod(eq + 1, NULL);
        } else if (a[0] == 'i' && ni < MAXV) {
            ivr[ni] = (unsigned)atoi(a + 1); ival[ni++] = atoi(eq + 1);
        } else if (a[0] == 'e' && ne < MAXV) {
            evr[ne] = (unsigned)atoi(a + 1); eval[ne++] = (fmi3Int64)atoll(eq + 1);
        } else {
            return 2;
        }
    }
    snprintf(path, sizeof path, "%s/binaries/%s/%s" LIB_EXT, argv[2], fmi == 2 ? PLATFORM2 : PLATFORM3, argv[3]);
    snprintf(uri, sizeof uri, "file://%s/resources", argv[2]);
    if (getenv("WMR_HOST_PRELOAD") && !dlopen(getenv("WMR_HOST_PRELOAD"), RTLD_NOW | RTLD_GLOBAL)) {
        fprintf(stderr, "wmr_host: cannot preload %s: %s\n", getenv("WMR_HOST_PRELOAD"), dlerror());
        return 1;
    }
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "wmr_host: cannot load %s: %s\n", path, dlerror());
        return 1;
    }
    if (fmi == 2) {
        fmi2CallbackFunctions cb = {logger2, calloc, free, NULL, NULL};
        fmi2InstantiateTYPE *inst = (fmi2InstantiateTYPE *)sym(lib, "fmi2Instantiate");
        fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)sym(lib, "fmi2SetupExperiment");
        fmi2EnterInitializationModeTYPE *enter = (fmi2EnterInitializationModeTYPE *)sym(lib, "fmi2EnterInitializationMode");
        fmi2ExitInitializationModeTYPE *exit_ = (fmi2ExitInitializationModeTYPE *)sym(lib, "fmi2ExitInitializationMode");
        fmi2SetRealTYPE *setReal = (fmi2SetRealTYPE *)sym(lib, "fmi2SetReal");
        fmi2SetIntegerTYPE *setInt = (fmi2SetIntegerTYPE *)sym(lib, "fmi2SetInteger");
        fmi2GetRealTYPE *getReal = (fmi2GetRealTYPE *)sym(lib, "fmi2GetReal");
        fmi2DoStepTYPE *doStep = (fmi2DoStepTYPE *)sym(lib, "fmi2DoStep");
        fmi2TerminateTYPE *term = (fmi2TerminateTYPE *)sym(lib, "fmi2Terminate");
        fmi2FreeInstanceTYPE *freeI = (fmi2FreeInstanceTYPE *)sym(lib, "fmi2FreeInstance");
        fmi2Component c = inst("host", fmi2CoSimulation, argv[4], uri, &cb, fmi2False, fmi2False);
        if (!c) FAIL("fmi2Instantiate");
        if (setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning) FAIL("fmi2SetupExperiment");
        if (enter(c) > fmi2Warning) FAIL("fmi2EnterInitializationMode");
        for (k = 0; k < ne; k++) ival[ni + k] = (int)eval[k], ivr[ni + k] = evr[k];
        if (nr && setReal(c, rvr, (size_t)nr, rval) > fmi2Warning) FAIL("fmi2SetReal");
        if (ni + ne && setInt(c, ivr, (size_t)(ni + ne), ival) > fmi2Warning) FAIL("fmi2SetInteger");
        if (exit_(c) > fmi2Warning) FAIL("fmi2ExitInitializationMode");
        t0 = now();
        for (s = 0; s < n; s++) {
            if (doStep(c, t, h, fmi2True) > fmi2Warning) FAIL("fmi2DoStep");
            t += h;
        }
        t1 = now();
        if (ng && getReal(c, gvr, (size_t)ng, gval) > fmi2Warning) FAIL("fmi2GetReal");
        term(c);
        freeI(c);
    } else {
        fmi3InstantiateCoSimulationTYPE *inst = (fmi3InstantiateCoSimulationTYPE *)sym(lib, "fmi3InstantiateCoSimulation");
        fmi3EnterInitializationModeTYPE *enter = (fmi3EnterInitializationModeTYPE *)sym(lib, "fmi3EnterInitializationMode");
        fmi3ExitInitializationModeTYPE *exit_ = (fmi3ExitInitializationModeTYPE *)sym(lib, "fmi3ExitInitializationMode");
        fmi3SetFloat64TYPE *setF = (fmi3SetFloat64TYPE *)sym(lib, "fmi3SetFloat64");
        fmi3SetInt32TYPE *setI = (fmi3SetInt32TYPE *)sym(lib, "fmi3SetInt32");
        fmi3SetInt64TYPE *setE = (fmi3SetInt64TYPE *)sym(lib, "fmi3SetInt64");
        fmi3GetFloat64TYPE *getF = (fmi3GetFloat64TYPE *)sym(lib, "fmi3GetFloat64");
        fmi3DoStepTYPE *doStep = (fmi3DoStepTYPE *)sym(lib, "fmi3DoStep");
        fmi3TerminateTYPE *term = (fmi3TerminateTYPE *)sym(lib, "fmi3Terminate");
        fmi3FreeInstanceTYPE *freeI = (fmi3FreeInstanceTYPE *)sym(lib, "fmi3FreeInstance");
        fmi3Boolean ev, te, early;
        fmi3Float64 last;
        char res[4200];
        fmi3Instance c;
        snprintf(res, sizeof res, "%s/resources/", argv[2]);
        c = inst("host", argv[4], res, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL, logger3, NULL);
        if (!c) FAIL("fmi3InstantiateCoSimulation");
        if (enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0) > fmi3Warning) FAIL("fmi3EnterInitializationMode");
        if (nr && setF(c, rvr, (size_t)nr, rval, (size_t)nr) > fmi3Warning) FAIL("fmi3SetFloat64");
        if (ni && setI(c, ivr, (size_t)ni, ival, (size_t)ni) > fmi3Warning) FAIL("fmi3SetInt32");
        if (ne && setE(c, evr, (size_t)ne, eval, (size_t)ne) > fmi3Warning) FAIL("fmi3SetInt64");
        if (exit_(c) > fmi3Warning) FAIL("fmi3ExitInitializationMode");
        t0 = now();
        for (s = 0; s < n; s++) {
            if (doStep(c, t, h, fmi3True, &ev, &te, &early, &last) > fmi3Warning) FAIL("fmi3DoStep");
            t += h;
        }
        t1 = now();
        if (ng && getF(c, gvr, (size_t)ng, gval, (size_t)ng) > fmi3Warning) FAIL("fmi3GetFloat64");
        term(c);
        freeI(c);
    }
    printf("steps=%ld seconds=%.9g ns_per_step=%.6g python_in_process=%d", n, t1 - t0, 1e9 * (t1 - t0) / (n > 0 ? n : 1),
           python_in_process());
    for (k = 0; k < ng; k++) printf(" v%u=%.17g", gvr[k], gval[k]);
    printf("\n");
    return 0;
}
