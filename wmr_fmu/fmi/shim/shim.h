/* Status shim for the pythonfmu (FMI 2) and pythonfmu3 (FMI 3) FMUs: the part shim2.c and
 * shim3.c share.
 *
 * The FMU's binary <modelIdentifier>.so is this library; pythonfmu's export library lies beside
 * it as SHIM_INNER_NAME and is loaded with RTLD_LOCAL when this one is loaded (and never unloaded,
 * see below). Every FMI function is forwarded to it (forward<N>.inc, generated from the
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
 *
 * Host misuse and exit (shim_live, shim_forget_pystate): a call with an instance the shim did not
 * create or has freed (fmiNFreeInstance twice, a call after it) returns Error without touching
 * it. The shim is linked -z nodelete and loads the inner library RTLD_NODELETE, so a host that
 * unloads the FMU binary keeps valid function pointers and nothing is destroyed before exit.
 * At exit, pythonfmu's library destroys its static std::shared_ptr<PyState> pyState (a C++
 * exit handler) and then its ELF destructor assigns nullptr to the destroyed object, releasing
 * the control block a second time (heap corruption: "free(): corrupted unsorted chunks" or
 * "corrupted double-linked list" after all results are out). The shim registers an exit
 * handler before it loads the inner library, so it runs just after that C++ handler and empties
 * the destroyed shared_ptr (located through the library's symbol table at build time,
 * shim_pystate_offset), which makes the destructor's assignment a no-op. Calls made after exit
 * started (a host freeing instances from its own exit handlers) return Error, and
 * fmiNFreeInstance then leaves the inner instance alone (its interpreter may be finalised).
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
#include <link.h>
#include <pthread.h>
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
#define SHIM_SITE_FILE "wmr-fmu-site-packages.txt"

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

#ifndef _WIN32
static void **shim_pystate;            /* the inner library's pyState: {PyState *, control block *} */
#endif
static volatile int shim_exiting;      /* the process is running its exit handlers */

static void shim_resolve(void);        /* generated: fills the table of inner functions */
static const unsigned long shim_pystate_offset;   /* generated: 0 when unknown */
static int shim_missing(shim_core *s, const char *name);   /* per FMI version */

#ifdef _WIN32
static SRWLOCK shim_live_lock = SRWLOCK_INIT;
#define SHIM_LOCK() AcquireSRWLockExclusive(&shim_live_lock)
#define SHIM_UNLOCK() ReleaseSRWLockExclusive(&shim_live_lock)
#else
static pthread_mutex_t shim_live_lock = PTHREAD_MUTEX_INITIALIZER;
#define SHIM_LOCK() pthread_mutex_lock(&shim_live_lock)
#define SHIM_UNLOCK() pthread_mutex_unlock(&shim_live_lock)
#endif

/* The instances this library created and has not freed: a handle is used only if it is here. */
static void **shim_live_set;
static size_t shim_live_n, shim_live_cap;

static int shim_live_add(void *instance)
{
    int ok = 1;
    SHIM_LOCK();
    if (shim_live_n == shim_live_cap) {
        size_t cap = shim_live_cap ? 2 * shim_live_cap : 16;
        void **grown = realloc(shim_live_set, cap * sizeof *grown);
        if (grown) {
            shim_live_set = grown;
            shim_live_cap = cap;
        } else {
            ok = 0;
        }
    }
    if (ok)
        shim_live_set[shim_live_n++] = instance;
    SHIM_UNLOCK();
    return ok;
}

/* 1 when the instance is live; with remove, it is no longer afterwards */
static int shim_live(const void *instance, int remove)
{
    int found = 0;
    if (!instance)
        return 0;
    SHIM_LOCK();
    for (size_t i = 0; i < shim_live_n; i++) {
        if (shim_live_set[i] == instance) {
            found = 1;
            if (remove)
                shim_live_set[i] = shim_live_set[--shim_live_n];
            break;
        }
    }
    SHIM_UNLOCK();
    return found;
}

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

/* Exit handler registered before the inner library is loaded: runs after its C++ handler has
 * destroyed pyState, before its ELF destructor assigns to it (see the top of this file). */
static void shim_forget_pystate(void)
{
    shim_exiting = 1;
    if (shim_pystate)
        shim_pystate[0] = shim_pystate[1] = NULL;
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
    atexit(shim_forget_pystate);
    shim_lib = dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
    if (!shim_lib) {
        size_t n = strlen(shim_load_error);
        snprintf(shim_load_error + n, sizeof shim_load_error - n, "status shim: cannot load %s: %s", path, dlerror());
        return;
    }
    struct link_map *map = NULL;
    if (shim_pystate_offset && dlinfo(shim_lib, RTLD_DI_LINKMAP, &map) == 0 && map)
        shim_pystate = (void **)(map->l_addr + shim_pystate_offset);
    shim_resolve();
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

/* body of a generated forwarder: Error for a handle that is not a live instance */
#define SHIM_CALL(name, instance, args) do {                                          \
        shim_core *s_ = (shim_core *)(instance);                                      \
        if (shim_exiting || !shim_live(s_, 0))                                        \
            return SHIM_ERROR;                                                        \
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

/* Imports the FMU's slave module (resources/slavemodule.txt) in the process's interpreter, as
 * pythonfmu's findClass is about to, and writes why that fails (numpy missing, ...) to msg:
 * pythonfmu3 0.3.4 dereferences the NULL class it gets then (a segfault in PySlaveInstance);
 * pythonfmu 0.7 fails without telling the host why.
 * The module stays imported for pythonfmu. When a module is missing, the site-packages folder
 * that held numpy at build time (resources/SHIM_SITE_FILE, e.g. a virtual environment's) is
 * added with site.addsitedir and the import tried again. Starts the interpreter when nothing has (a C host);
 * returns 1 when the import works or cannot be tried here. */
static const char shim_import_check[] =
    "def _wmr_check(res):\n"
    "    import importlib, os, site, sys\n"
    "    def line(f):\n"
    "        try:\n"
    "            with open(os.path.join(res, f)) as h:\n"
    "                return h.readline().strip()\n"
    "        except OSError:\n"
    "            return ''\n"
    "    name, extra = line('slavemodule.txt'), line('" SHIM_SITE_FILE "')\n"
    "    if not name:\n"
    "        return ''\n"
    "    sys.path.insert(0, res)\n"
    "    try:\n"
    "        try:\n"
    "            importlib.import_module(name)\n"
    "        except ModuleNotFoundError:\n"
    "            if not extra or extra in sys.path or not os.path.isdir(extra):\n"
    "                raise\n"
    "            site.addsitedir(extra)\n"
    "            importlib.import_module(name)\n"
    "    except BaseException as e:\n"
    "        return ('the FMU\\'s Python code cannot be imported by the interpreter in this process ('\n"
    "                + type(e).__name__ + ': ' + str(e) + '); Python ' + sys.version.split()[0]\n"
    "                + ' with sys.prefix ' + sys.prefix + ': make the model\\'s packages (numpy) importable '\n"
    "                '(a virtual environment: PYTHONPATH=<venv>/lib/python' + '%d.%d' % sys.version_info[:2]\n"
    "                + '/site-packages)')\n"
    "    finally:\n"
    "        if res in sys.path:\n"
    "            sys.path.remove(res)\n"
    "    return ''\n"
    "_wmr_result = _wmr_check(_wmr_resources)\n";

static int shim_check_imports(const char *resources, char *msg, size_t n)
{
#ifdef _WIN32 /* the stable-ABI python3.dll, when the host or shim_load_python loaded one */
#define SHIM_PY(ret, name, params) ret(*name) params = (ret(*) params)(void *)GetProcAddress(GetModuleHandleA("python3.dll"), #name)
#else
#define SHIM_PY(ret, name, params) ret(*name) params = (ret(*) params)dlsym(RTLD_DEFAULT, #name)
#endif
    SHIM_PY(int, Py_IsInitialized, (void));
    SHIM_PY(void, Py_InitializeEx, (int));
    SHIM_PY(void *, PyEval_SaveThread, (void));
    SHIM_PY(int, PyGILState_Ensure, (void));
    SHIM_PY(void, PyGILState_Release, (int));
    SHIM_PY(void *, PyDict_New, (void));
    SHIM_PY(int, PyDict_SetItemString, (void *, const char *, void *));
    SHIM_PY(void *, PyDict_GetItemString, (void *, const char *));
    SHIM_PY(void *, PyEval_GetBuiltins, (void));
    SHIM_PY(void *, PyUnicode_FromString, (const char *));
    SHIM_PY(const char *, PyUnicode_AsUTF8, (void *));
    SHIM_PY(void *, PyRun_StringFlags, (const char *, int, void *, void *, void *));
    SHIM_PY(void, PyErr_Clear, (void));
    SHIM_PY(void, Py_DecRef, (void *));
#undef SHIM_PY
    if (!resources || !Py_IsInitialized || !Py_InitializeEx || !PyEval_SaveThread || !PyGILState_Ensure ||
        !PyGILState_Release || !PyDict_New || !PyDict_SetItemString || !PyDict_GetItemString ||
        !PyEval_GetBuiltins || !PyUnicode_FromString || !PyUnicode_AsUTF8 || !PyRun_StringFlags || !PyErr_Clear ||
        !Py_DecRef)
        return 1;
    if (!Py_IsInitialized()) {      /* as pythonfmu would: never finalised, so nobody else must */
        Py_InitializeEx(0);
        PyEval_SaveThread();
    }
    int ok = 1;
    int gil = PyGILState_Ensure();
    void *globals = PyDict_New();
    void *path = PyUnicode_FromString(resources);
    if (globals && path && PyDict_SetItemString(globals, "__builtins__", PyEval_GetBuiltins()) == 0 &&
        PyDict_SetItemString(globals, "_wmr_resources", path) == 0) {
        void *done = PyRun_StringFlags(shim_import_check, 257 /* Py_file_input */, globals, globals, NULL);
        void *result = done ? PyDict_GetItemString(globals, "_wmr_result") : NULL;
        const char *text = result ? PyUnicode_AsUTF8(result) : NULL;
        if (text && text[0]) {
            snprintf(msg, n, "%s", text);
            ok = 0;
        }
        if (done)
            Py_DecRef(done);
    }
    PyErr_Clear();
    if (path)
        Py_DecRef(path);
    if (globals)
        Py_DecRef(globals);
    PyGILState_Release(gil);
    return ok;
}

#endif
