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
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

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
    FILE *f = fopen("/proc/self/maps", "r");
    char line[1024];
    int found = 0;
    if (!f) return -1;
    while (fgets(line, sizeof line, f))
        if (strstr(line, "libpython")) found = 1;
    fclose(f);
    return found;
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

#define MAXV 64
#define FAIL(what) do { fprintf(stderr, "wmr_host: %s failed\n", what); return 1; } while (0)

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
    snprintf(path, sizeof path, "%s/binaries/%s/%s.so", argv[2], fmi == 2 ? "linux64" : "x86_64-linux", argv[3]);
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
