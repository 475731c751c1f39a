/* Refusal of a parameter outside its declared bounds (Variable gt/ge/lt/le/finite, Integer
 * min/max, Enumeration items in fmus/<Name>/definition.py). model_vars.h lists the checks in
 * DECLARED_CHECKS (written by wmr_fmu.native.build); the message is the Python FMU's
 * (wmr_fmu.fmi.definition.Variable.check), the value printed as Python's repr. The layer
 * runs these before the model's own model_check. Included once, by layer_core.h. */
#ifndef WMR_PARAM_CHECK_H
#define WMR_PARAM_CHECK_H

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "wmr_fmu.h"

/* x as Python's repr(float): the shortest digits that read back as x, positional for
 * 1e-4 <= |x| < 1e16 (always with a '.'), else d[.ddd]e±XX; out needs 32 chars */
static const char *wmr_repr(double x, char *out) {
    char buf[40], digits[20], *o = out;
    int p, n = 0, e, k;
    if (isnan(x)) return strcpy(out, "nan");
    if (isinf(x)) return strcpy(out, x < 0 ? "-inf" : "inf");
    if (signbit(x)) *o++ = '-';
    x = fabs(x);
    if (x == 0.0) {
        strcpy(o, "0.0");
        return out;
    }
    for (p = 1; p < 17; p++) {
        snprintf(buf, sizeof buf, "%.*e", p - 1, x);
        if (strtod(buf, NULL) == x) break;
    }
    snprintf(buf, sizeof buf, "%.*e", p - 1, x);
    for (k = 0; buf[k] != 'e'; k++)
        if (buf[k] != '.') digits[n++] = buf[k];
    digits[n] = '\0';
    e = atoi(buf + k + 1);
    while (n > 1 && digits[n - 1] == '0') digits[--n] = '\0';
    if (e < -4 || e >= 16) {
        *o++ = digits[0];
        if (n > 1) o += sprintf(o, ".%s", digits + 1);
        sprintf(o, "e%c%02d", e < 0 ? '-' : '+', e < 0 ? -e : e);
    } else if (e < 0) {
        *o++ = '0';
        *o++ = '.';
        for (k = 0; k < -e - 1; k++) *o++ = '0';
        strcpy(o, digits);
    } else {
        for (k = 0; k <= e; k++) *o++ = k < n ? digits[k] : '0';
        *o++ = '.';
        strcpy(o, n > e + 1 ? digits + e + 1 : "0");
    }
    return out;
}

#define WMR_CHECK_REAL(name, ok, text) \
    if (!(ok)) return wmr_fail(inst, "%s, got %s", text, wmr_repr(V(name), repr));
#define WMR_CHECK_INT(name, ok, text) \
    if (!(ok)) return wmr_fail(inst, "%s, got %d", text, (int)I(name));

static WmrStatus wmr_check_declared(Instance *inst) {
    char repr[32];
    (void)inst;
    (void)repr;
    (void)wmr_repr; /* no Real parameter: no use */
    DECLARED_CHECKS
    return WMR_OK;
}

#endif
