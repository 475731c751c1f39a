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

#define Y_LAST (inst->s.z[0])
#define SPARE (inst->s.z[1])
#define HAS_Y (inst->s.zi[0])
#define HAS_SPARE (inst->s.zi[5])

static uint64_t splitmix64(uint64_t *x) {
    uint64_t z = (*x += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

static uint64_t next_u64(Instance *inst) {
    uint64_t s[4], result, t;
    int k;
    for (k = 0; k < 4; k++) s[k] = (uint64_t)inst->s.zi[1 + k];
    result = rotl(s[1] * 5, 7) * 9;
    t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    for (k = 0; k < 4; k++) inst->s.zi[1 + k] = (int64_t)s[k];
    return result;
}

/* uniform in (-1, 1) */
static double uniform_pm1(Instance *inst) { return 2.0 * ((next_u64(inst) >> 11) * (1.0 / 9007199254740992.0)) - 1.0; }

static double normal(Instance *inst) {
    double u, v, s, f;
    if (HAS_SPARE) {
        HAS_SPARE = 0;
        return SPARE;
    }
    do {
        u = uniform_pm1(inst);
        v = uniform_pm1(inst);
        s = u * u + v * v;
    } while (s >= 1.0 || s == 0.0);
    f = sqrt(-2.0 * log(s) / s);
    SPARE = v * f;
    HAS_SPARE = 1;
    return u * f;
}

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}

void model_init(Instance *inst) {
    uint64_t x = (uint64_t)(int64_t)I(seed);
    int k;
    for (k = 0; k < 4; k++) inst->s.zi[1 + k] = (int64_t)splitmix64(&x);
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
