/* Incremental wheel encoder (MODELS.md §11, wmr_fmu.models.sensors.WheelEncoder, signed):
 * count = floor(cpr theta/(2 pi)) wrapped to a bits-wide two's-complement counter,
 * ((n + 2^(bits-1)) mod 2^bits) - 2^(bits-1). */
#include <math.h>
#include <stdint.h>

#include "wmr_fmu.h"

#define WMR_TWO_PI (2.0 * 3.141592653589793)
#define LIMIT 4611686018427387904.0 /* 2^62 */

static double raw(const Instance *inst) { return floor(V(theta) * (I(cpr) / WMR_TWO_PI)); }

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}

void model_init(Instance *inst) { (void)inst; }

void model_outputs(Instance *inst) {
    double c = raw(inst);
    int64_t n, mod = (int64_t)1 << I(bits), half = (int64_t)1 << (I(bits) - 1), m;
    if (!(fabs(c) < LIMIT)) c = 0.0; /* refused at the step (model_step); keep the cast defined */
    n = (int64_t)c;
    m = (n + half) % mod;
    if (m < 0) m += mod;
    I(count) = (int32_t)(m - half);
}

WmrStatus model_step(Instance *inst, double h) {
    double c = raw(inst);
    (void)h;
    if (!(fabs(c) < LIMIT))
        return wmr_fail(inst, "theta too large for a count: |cpr·theta/(2 pi)| must be < 2^62, got %.17g", V(theta));
    return WMR_OK;
}
