/* FMI 2 status shim around pythonfmu 0.7's export library (see shim.h). */
#define _GNU_SOURCE
#include "fmi2Functions.h"

#define SHIM_EXPORT FMI2_Export
#define SHIM_FATAL fmi2Fatal
#define SHIM_ERROR fmi2Error
#include "shim.h"

typedef struct {
    shim_core core;
    fmi2CallbackFunctions host;   /* as the host gave them */
    fmi2CallbackFunctions mine;   /* given to pythonfmu, which keeps the pointer: our logger and environment */
    char *name;
} shim2;

#include "forward2.inc"

static void shim2_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                         fmi2String category, fmi2String message, ...)
{
    shim2 *s = env;
    if (s->host.logger && shim_log_seen(&s->core, status, category) && shim_log_passes(&s->core, category, 1))
        s->host.logger(s->host.componentEnvironment, name, status, category, message);
}

static void shim2_step_finished(fmi2ComponentEnvironment env, fmi2Status status)
{
    shim2 *s = env;
    s->host.stepFinished(s->host.componentEnvironment, status);
}

static int shim_missing(shim_core *core, const char *function)
{
    shim2 *s = (shim2 *)core;
    if (s && s->host.logger && shim_log_passes(core, "logStatusError", 1))
        s->host.logger(s->host.componentEnvironment, s->name, fmi2Error, "logStatusError",
                       "%s is not provided by pythonfmu's library", function);
    return fmi2Error;
}

SHIM_EXPORT const char *fmi2GetTypesPlatform(void)
{
    return inner.fmi2GetTypesPlatform ? inner.fmi2GetTypesPlatform() : fmi2TypesPlatform;
}

SHIM_EXPORT const char *fmi2GetVersion(void)
{
    return inner.fmi2GetVersion ? inner.fmi2GetVersion() : fmi2Version;
}

/* The local path of a file: URI (file:///p, file://localhost/p, file:/p), percent-decoded;
 * 0 when it is not one. */
static int shim2_uri_path(const char *uri, char *path, size_t n)
{
    const char *p;
    if (!uri || strncmp(uri, "file:", 5) != 0)
        return 0;
    p = uri + 5;
    if (strncmp(p, "//localhost/", 12) == 0)
        p += 11;
    else if (strncmp(p, "///", 3) == 0)
        p += 2;
    else if (strncmp(p, "//", 2) == 0)
        return 0;
    size_t k = 0;
    for (; *p && k + 1 < n; p++) {
        unsigned hex;
        if (p[0] == '%' && p[1] && p[2] && sscanf(p + 1, "%2x", &hex) == 1) {
            path[k++] = (char)hex;
            p += 2;
        } else {
            path[k++] = *p;
        }
    }
    path[k] = 0;
    return !*p;
}

SHIM_EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation,
                                          const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    if (!functions)
        return NULL;
    if (!inner.fmi2Instantiate) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal, "logStatusFatal",
                              "%s", shim_lib ? "pythonfmu's library has no fmi2Instantiate" : shim_load_error);
        return NULL;
    }
    static char path[4096], message[4096];
    if (shim2_uri_path(fmuResourceLocation, path, sizeof path) &&
        !shim_check_imports(path, message, sizeof message)) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError", "%s",
                              message);
        return NULL;
    }
    shim2 *s = calloc(1, sizeof *s);
    if (!s || !(s->name = strdup(instanceName ? instanceName : ""))) {
        free(s);
        return NULL;
    }
    s->core.logging_on = loggingOn == fmi2True;
    s->host = *functions;
    s->mine = *functions;
    s->mine.logger = shim2_logger;
    s->mine.stepFinished = functions->stepFinished ? shim2_step_finished : NULL;
    s->mine.componentEnvironment = s;
    shim_enter(&s->core);
    s->core.inner = inner.fmi2Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, &s->mine,
                                          visible, fmi2True);
    if (s->core.inner && !shim_live_add(s)) {
        if (inner.fmi2FreeInstance)
            inner.fmi2FreeInstance(s->core.inner);
        s->core.inner = NULL;
    }
    if (!s->core.inner) {
        free(s->name);
        free(s);
        return NULL;
    }
    return s;
}

SHIM_EXPORT void fmi2FreeInstance(fmi2Component c)
{
    shim2 *s = c;
    if (!shim_live(s, 1))
        return;
    shim_enter(&s->core);
    if (inner.fmi2FreeInstance && !shim_exiting)
        inner.fmi2FreeInstance(s->core.inner);
    shim_free_categories(&s->core);
    free(s->name);
    free(s);
}

SHIM_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                           const fmi2String categories[])
{
    shim2 *s = c;
    if (shim_exiting || !shim_live(s, 0))
        return fmi2Error;
    return shim_set_logging(&s->core, loggingOn == fmi2True, nCategories, categories) ? fmi2OK : fmi2Error;
}
