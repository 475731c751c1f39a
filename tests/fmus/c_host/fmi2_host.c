/* A minimal FMI 2.0 co-simulation host with no Python in it: dlopen the FMU's binary,
 * instantiate, set Reals, step, print Reals. Used by tests/test_fmus_c_host.py.
 *
 *   fmi2_host <unzipped FMU dir> <modelIdentifier> <guid> <n_steps> <h> [set:VR=VALUE ...] [get:VR ...]
 *
 * Prints one line "t v1 v2 ..." (%.17g) of the "get" variables after every step, FMU log
 * messages to stderr as "LOG <status> <message>", and exits 2 when the library cannot be
 * loaded (dlerror() on stderr), 3 when an FMI call fails (the status on stderr).
 *
 * Environment:
 *   FMI2_HOST_LIBPYTHON=path  dlopen this libpython with RTLD_GLOBAL and start the interpreter
 *                             before loading the FMU (instead of LD_PRELOAD=libpython...).
 *   FMI2_HOST_QUICK_EXIT=1    leave with _exit() (after fmi2FreeInstance, or on a failed call)
 *                             instead of exit(): no exit handlers run.
 *   FMI2_HOST_NO_FREE=1       exit without fmi2Terminate and fmi2FreeInstance (a host that
 *                             leaves the instance to the process exit).
 *   FMI2_HOST_FREE_TWICE=1    call fmi2FreeInstance twice, then fmi2DoStep with the freed
 *                             instance (prints "after free: <status>").
 * pythonfmu 0.7's library destructor assigns to its static shared_ptr after the C++ exit
 * handlers destroyed it; the FMU's status shim makes that harmless (wmr_fmu/fmi/shim/shim.h).
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;

typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                     const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
typedef fmi2Status (*Simple)(fmi2Component);
typedef fmi2Status (*SetReal)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]);
typedef fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
typedef fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef void (*FreeInstance)(fmi2Component);

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    va_list args;
    (void)env; (void)name; (void)category;
    fprintf(stderr, "LOG %d ", (int)status);
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static void *sym(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (!f) { fprintf(stderr, "missing %s: %s\n", name, dlerror()); exit(2); }
    return f;
}

static int finish(int code) {
    if (getenv("FMI2_HOST_QUICK_EXIT")) { fflush(NULL); _exit(code); }
    return code;
}

#define CHECK(call, what) do { fmi2Status s_ = (call); \
    if (s_ > fmi2Warning) { fprintf(stderr, "%s failed with status %d\n", what, (int)s_); return finish(3); } } while (0)

int main(int argc, char **argv) {
    if (argc < 6) {
        fprintf(stderr, "usage: %s DIR ID GUID N_STEPS H [set:VR=VALUE ...] [get:VR ...]\n", argv[0]);
        return 1;
    }
    const char *dir = argv[1], *id = argv[2], *guid = argv[3];
    int n_steps = atoi(argv[4]);
    double h = atof(argv[5]);
    fmi2ValueReference set_vr[64], get_vr[64];
    fmi2Real set_v[64], get_v[64];
    size_t n_set = 0, n_get = 0;
    for (int i = 6; i < argc; i++) {
        if (!strncmp(argv[i], "set:", 4) && n_set < 64) {
            set_vr[n_set] = (fmi2ValueReference)strtoul(argv[i] + 4, NULL, 10);
            set_v[n_set++] = atof(strchr(argv[i], '=') + 1);
        } else if (!strncmp(argv[i], "get:", 4) && n_get < 64) {
            get_vr[n_get++] = (fmi2ValueReference)strtoul(argv[i] + 4, NULL, 10);
        }
    }
    const char *libpython = getenv("FMI2_HOST_LIBPYTHON");
    if (libpython) {
        void *py = dlopen(libpython, RTLD_NOW | RTLD_GLOBAL);
        if (!py) { fprintf(stderr, "dlopen libpython failed: %s\n", dlerror()); return 2; }
        ((void (*)(int))sym(py, "Py_InitializeEx"))(0);
        ((void *(*)(void))sym(py, "PyEval_SaveThread"))();  /* the FMU takes the GIL itself */
    }
    char path[4096], uri[4200];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, id);
    snprintf(uri, sizeof uri, "file://%s/resources", dir);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen failed: %s\n", dlerror()); return 2; }

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = ((Instantiate)sym(lib, "fmi2Instantiate"))("c_host", fmi2CoSimulation, guid, uri, &cb, 0, 1);
    if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); return 3; }
    CHECK(((SetupExperiment)sym(lib, "fmi2SetupExperiment"))(c, 0, 0.0, 0.0, 0, 0.0), "fmi2SetupExperiment");
    CHECK(((Simple)sym(lib, "fmi2EnterInitializationMode"))(c), "fmi2EnterInitializationMode");
    if (n_set) CHECK(((SetReal)sym(lib, "fmi2SetReal"))(c, set_vr, n_set, set_v), "fmi2SetReal");
    CHECK(((Simple)sym(lib, "fmi2ExitInitializationMode"))(c), "fmi2ExitInitializationMode");
    DoStep step = (DoStep)sym(lib, "fmi2DoStep");
    GetReal get = (GetReal)sym(lib, "fmi2GetReal");
    double t = 0.0;
    for (int k = 0; k < n_steps; k++) {
        CHECK(step(c, t, h, 1), "fmi2DoStep");
        t += h;
        if (n_get) CHECK(get(c, get_vr, n_get, get_v), "fmi2GetReal");
        printf("%.17g", t);
        for (size_t i = 0; i < n_get; i++) printf(" %.17g", get_v[i]);
        printf("\n");
    }
    if (getenv("FMI2_HOST_NO_FREE")) return finish(0);
    CHECK(((Simple)sym(lib, "fmi2Terminate"))(c), "fmi2Terminate");
    ((FreeInstance)sym(lib, "fmi2FreeInstance"))(c);
    if (getenv("FMI2_HOST_FREE_TWICE")) {
        ((FreeInstance)sym(lib, "fmi2FreeInstance"))(c);
        fprintf(stderr, "after free: %d\n", (int)step(c, t, h, 1));
    }
    return finish(0);
}
