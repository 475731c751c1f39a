/* Status shim for the pythonfmu (FMI 2) and pythonfmu3 (FMI 3) FMUs: the part shim2.c and
 * shim3.c share.
 *
 * The FMU's binary <modelIdentifier>.so is this library; pythonfmu's export library lies beside
 * it as SHIM_INNER_NAME and is loaded with RTLD_LOCAL when this one is loaded (and closed when
 * this one is). Every FMI function is forwarded to it (forward<N>.inc, generated from the
 * standard header by forward.py) with one change: a call that returns Fatal after the model
 * refused a value during that same call returns Error. A refusal is a log message with status
 * Error and category SHIM_REFUSAL_CATEGORY, which the wmr-fmu slaves write just before they raise
 * (wmr_fmu/fmi/core.py); pythonfmu's follow-up "Fatal py exception encountered" message for it
 * is dropped. Any other Fatal (an unexpected Python exception) stays Fatal.
 *
 * Before it loads the inner library, the shim loads the build machine's libpython with RTLD_GLOBAL
 * when Python's symbols are not global in the process yet (shim_load_python).
 *
 * To see every message the shim gives the inner library logging on for all categories and
 * applies the host's logging settings itself, with the inner library's own rule (see
 * shim_log_passes).
 */
#ifndef WMR_SHIM_H
#define WMR_SHIM_H

#ifdef _WIN32
/* Windows: LoadLibrary/GetProcAddress; pythonfmu's export library is "pythonfmu-export.dll" and
 * needs python3.dll (stable ABI) and the MSVC runtime: see shim_load below. */
#include <windows.h>
#define dlsym(lib, name) ((void *)GetProcAddress((HMODULE)(lib), (name)))
#else
#include <dlfcn.h>
#endif
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#define SHIM_INNER_NAME "pythonfmu-export.dll"
#else
#define SHIM_INNER_NAME "libpythonfmu-export.so"
#endif
#define SHIM_REFUSAL_CATEGORY "logStatusError"
#define SHIM_LIBPYTHON_FILE "wmr-fmu-libpython.txt"

/* first member of every instance struct */
typedef struct {
    void *inner;             /* the inner library's instance */
    int refused;             /* a refusal was logged during the running call */
    int logging_on;          /* the host's loggingOn / fmiNSetDebugLogging settings */
    size_t n_categories;
    char **categories;
} shim_core;

static void *shim_lib;                 /* the inner library */
static char shim_load_error[12500];     /* why it could not be loaded */

static void shim_resolve(void);        /* generated: fills the table of inner functions */
static int shim_missing(shim_core *s, const char *name);   /* per FMI version */

#ifdef _WIN32
/* Windows Python layout: python3.dll and python3X.dll in the installation folder. Unless a
 * python3.dll is loaded already (a host with Python), load it from %WMR_FMU_PYTHON% or
 * %PYTHONHOME% (the folder), else from the file resources/SHIM_LIBPYTHON_FILE names when that is
 * a .dll; otherwise pythonfmu's library finds python3.dll on the DLL search path (PATH). Loading
 * it by full path with LOAD_WITH_ALTERED_SEARCH_PATH finds python3X.dll beside it. */
static int shim_try_python_dir(const char *dir)
{
    char lib[4096];
    if (!dir || !dir[0])
        return 0;
    snprintf(lib, sizeof lib, "%s\\python3.dll", dir);
    return LoadLibraryExA(lib, NULL, LOAD_WITH_ALTERED_SEARCH_PATH) != NULL;
}

static void shim_load_python(const char *dir, int dir_len)
{
    char file[4096], lib[4096];
    size_t n;
    FILE *f;
    if (GetModuleHandleA("python3.dll"))
        return;
    if (shim_try_python_dir(getenv("WMR_FMU_PYTHON")) || shim_try_python_dir(getenv("PYTHONHOME")))
        return;
    snprintf(file, sizeof file, "%.*s\\..\\..\\resources\\%s", dir_len, dir, SHIM_LIBPYTHON_FILE);
    f = fopen(file, "r");
    if (!f)
        return;
    n = fgets(lib, sizeof lib, f) ? strcspn(lib, "\r\n") : 0;
    fclose(f);
    lib[n] = 0;
    if (n > 4 && _stricmp(lib + n - 4, ".dll") == 0 && !LoadLibraryExA(lib, NULL, LOAD_WITH_ALTERED_SEARCH_PATH))
        snprintf(shim_load_error, sizeof shim_load_error,
                 "cannot load the Python DLL recorded at build time (%s, Windows error %lu); ", lib,
                 (unsigned long)GetLastError());
}

/* Runs from the DLL's initialisation, as the ELF constructor below; the inner library stays loaded
 * until the process ends (no FreeLibrary while the loader lock is held). */
__attribute__((constructor)) static void shim_load(void)
{
    HMODULE self;
    char path[4096], inner_path[4200];
    if (!GetModuleHandleExA(GET_MODULE_HANDLE_EX_FLAG_FROM_ADDRESS | GET_MODULE_HANDLE_EX_FLAG_UNCHANGED_REFCOUNT,
                            (LPCSTR)(void *)&shim_load, &self) || !GetModuleFileNameA(self, path, sizeof path)) {
        snprintf(shim_load_error, sizeof shim_load_error, "the status shim cannot find its own file");
        return;
    }
    char *slash = strrchr(path, '\\');
    if (!slash)
        slash = strrchr(path, '/');
    int dir_len = slash ? (int)(slash - path) : 1;
    const char *dir = slash ? path : ".";
    shim_load_python(dir, dir_len);
    snprintf(inner_path, sizeof inner_path, "%.*s\\%s", dir_len, dir, SHIM_INNER_NAME);
    shim_lib = LoadLibraryExA(inner_path, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
    if (!shim_lib) {
        size_t n = strlen(shim_load_error);
        DWORD err = GetLastError();
        snprintf(shim_load_error + n, sizeof shim_load_error - n,
                 "status shim: cannot load %s (Windows error %lu%s)", inner_path, (unsigned long)err,
                 err == ERROR_MOD_NOT_FOUND ? ": it or a DLL it needs, python3.dll or the MSVC runtime, is missing" : "");
        return;
    }
    shim_resolve();
}
#else
/* When Python's C API is not global in the process yet (a host without Python and without
 * LD_PRELOAD), load the libpython the FMU was built with, whose path the build wrote to
 * resources/SHIM_LIBPYTHON_FILE, with RTLD_GLOBAL: pythonfmu's library needs its symbols.
 * Leaves a note in shim_load_error when that fails; never unloaded. */
static void shim_load_python(const char *dir, int dir_len)
{
    char file[4096], lib[4096];
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized"))
        return;
    snprintf(file, sizeof file, "%.*s/../../resources/%s", dir_len, dir, SHIM_LIBPYTHON_FILE);
    FILE *f = fopen(file, "r");
    if (!f)
        return;
    int ok = fgets(lib, sizeof lib, f) != NULL;
    fclose(f);
    lib[strcspn(lib, "\r\n")] = 0;
    if (ok && lib[0] && !dlopen(lib, RTLD_NOW | RTLD_GLOBAL))
        snprintf(shim_load_error, sizeof shim_load_error, "cannot load the libpython recorded at build time (%s); ",
                 dlerror());
}

__attribute__((constructor)) static void shim_load(void)
{
    Dl_info self;
    char path[4096];
    if (!dladdr((void *)&shim_load, &self) || !self.dli_fname) {
        snprintf(shim_load_error, sizeof shim_load_error, "the status shim cannot find its own file");
        return;
    }
    const char *slash = strrchr(self.dli_fname, '/');
    const char *dir = slash ? self.dli_fname : ".";
    int dir_len = slash ? (int)(slash - self.dli_fname) : 1;
    shim_load_python(dir, dir_len);
    snprintf(path, sizeof path, "%.*s/%s", dir_len, dir, SHIM_INNER_NAME);
    shim_lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!shim_lib) {
        size_t n = strlen(shim_load_error);
        snprintf(shim_load_error + n, sizeof shim_load_error - n, "status shim: cannot load %s: %s", path, dlerror());
        return;
    }
    shim_resolve();
}

__attribute__((destructor)) static void shim_unload(void)
{
    if (shim_lib)
        dlclose(shim_lib);
}
#endif

static void shim_enter(shim_core *s)
{
    if (s)
        s->refused = 0;
}

static int shim_leave(const shim_core *s, int status)
{
    return (s && status == SHIM_FATAL && s->refused) ? SHIM_ERROR : status;
}

#define SHIM_INNER(instance) ((instance) ? ((shim_core *)(instance))->inner : NULL)

/* body of a generated forwarder */
#define SHIM_CALL(name, instance, args) do {                                          \
        shim_core *s_ = (shim_core *)(instance);                                      \
        shim_enter(s_);                                                               \
        return shim_leave(s_, inner.name ? (int)inner.name args : shim_missing(s_, #name)); \
    } while (0)

/* Sees a message from the inner library: notes a refusal; 0 when the message must not reach
 * the host (pythonfmu's Fatal follow-up to a refusal). */
static int shim_log_seen(shim_core *s, int status, const char *category)
{
    if (status == SHIM_ERROR && category && strcmp(category, SHIM_REFUSAL_CATEGORY) == 0) {
        s->refused = 1;
        return 1;
    }
    return !(status == SHIM_FATAL && s->refused);
}

/* The host's logging settings applied as the inner library applies them to ordinary messages:
 * pythonfmu 0.7 (need_on=1) logs when logging is on and the category is listed (or none are);
 * pythonfmu3 0.3.4 (need_on=0) when the category is listed (or none are), whatever loggingOn. */
static int shim_log_passes(const shim_core *s, const char *category, int need_on)
{
    if (need_on && !s->logging_on)
        return 0;
    if (s->n_categories == 0)
        return 1;
    for (size_t i = 0; i < s->n_categories; i++)
        if (strcmp(s->categories[i], category ? category : "") == 0)
            return 1;
    return 0;
}

static void shim_free_categories(shim_core *s)
{
    for (size_t i = 0; i < s->n_categories; i++)
        free(s->categories[i]);
    free(s->categories);
    s->categories = NULL;
    s->n_categories = 0;
}

/* fmiNSetDebugLogging: the settings are kept here, the inner library keeps logging everything */
static int shim_set_logging(shim_core *s, int on, size_t n, const char *const categories[])
{
    shim_free_categories(s);
    s->logging_on = on;
    if (n == 0)
        return 1;
    s->categories = calloc(n, sizeof *s->categories);
    if (!s->categories)
        return 0;
    for (size_t i = 0; i < n; i++) {
        s->categories[i] = strdup(categories[i] ? categories[i] : "");
        if (!s->categories[i]) {
            s->n_categories = i;
            shim_free_categories(s);
            return 0;
        }
    }
    s->n_categories = n;
    return 1;
}

#endif
