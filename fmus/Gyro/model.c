/* Yaw-rate gyro (docs/models.md §11, wmr_fmu.models.sensors.Gyro): over a step h,
 * omega_meas = omega + bias + sqrt(noise_psd/h) n, n ~ N(0, 1), then rounded to a multiple of
 * quantum (half to even, as numpy.round) when quantum > 0; omega + bias before the first step.
 *
 * Noise generator: the Python model draws n from numpy's PCG64 + ziggurat, which this C code
 * does not reproduce; it uses a documented portable one instead: xoshiro256** (Blackman &
 * Vigna) seeded with four splitmix64 outputs of `seed`, uniforms from the top 53 bits, and
 * Marsaglia's polar method for the normals (the second deviate of each pair kept in the
 * state). Same seed, same sequence, on every platform; get/set FMU state resumes it.
 * Without noise the output is bit-identical to the Python FMU; with noise the tests check
 * its statistics (mean, variance noise_psd/h, whiteness). */
#include <math.h>
#include <stdint.h>

#include "wmr_fmu.h"
#include "wmr_rng.h"

#define Y_LAST (inst->s.z[0])
#define SPARE (inst->s.z[1])
#define HAS_Y (inst->s.zi[0])
#define HAS_SPARE (inst->s.zi[5])

#define RNG ((WmrRng){&inst->s.zi[1], &SPARE, &HAS_SPARE})

static double normal(Instance *inst) { return wmr_rng_normal(RNG); }

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}

void model_init(Instance *inst) {
    wmr_rng_seed(RNG, (int64_t)I(seed));
    HAS_Y = 0;
    HAS_SPARE = 0;
    Y_LAST = 0.0;
    SPARE = 0.0;
}

void model_outputs(Instance *inst) { V(omega_meas) = HAS_Y ? Y_LAST : V(omega) + V(bias); }

WmrStatus model_step(Instance *inst, double h) {
    double sigma = sqrt(V(noise_psd)) / sqrt(h), y = V(omega) + V(bias) + sigma * normal(inst);
    if (V(quantum) > 0.0) y = nearbyint(y / V(quantum)) * V(quantum);
    Y_LAST = y;
    HAS_Y = 1;
    return WMR_OK;
}
