/* The seeded noise generator of the native sensor FMUs (Gyro, WheelEncoder): xoshiro256**
 * (Blackman & Vigna) seeded with four splitmix64 outputs of the seed, uniforms from the top 53
 * bits, normals by Marsaglia's polar method with the second deviate of each pair kept. The
 * state lives in the instance's integer slots, so get/set FMU state resumes the sequence; the
 * same seed gives the same sequence on every platform. Not numpy's generator: the tests check
 * the statistics of the noise, not its values. */
#ifndef WMR_RNG_H
#define WMR_RNG_H

#include <math.h>
#include <stdint.h>

/* the generator's slots in an instance: st[4] state words, a kept normal and its flag */
typedef struct {
    int64_t *st;
    double *spare;
    int64_t *has_spare;
} WmrRng;

static uint64_t wmr_splitmix64(uint64_t *x) {
    uint64_t z = (*x += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static void wmr_rng_seed(WmrRng r, int64_t seed) {
    uint64_t x = (uint64_t)seed;
    int k;
    for (k = 0; k < 4; k++) r.st[k] = (int64_t)wmr_splitmix64(&x);
    *r.has_spare = 0;
}

static uint64_t wmr_rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

static uint64_t wmr_rng_next(WmrRng r) {
    uint64_t s[4], result, t;
    int k;
    for (k = 0; k < 4; k++) s[k] = (uint64_t)r.st[k];
    result = wmr_rotl(s[1] * 5, 7) * 9;
    t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = wmr_rotl(s[3], 45);
    for (k = 0; k < 4; k++) r.st[k] = (int64_t)s[k];
    return result;
}

/* uniform in [0, 1) */
static double wmr_rng_u01(WmrRng r) { return (wmr_rng_next(r) >> 11) * (1.0 / 9007199254740992.0); }

static double wmr_rng_normal(WmrRng r) {
    double u, v, s, f;
    if (*r.has_spare) {
        *r.has_spare = 0;
        return *r.spare;
    }
    do {
        u = 2.0 * wmr_rng_u01(r) - 1.0;
        v = 2.0 * wmr_rng_u01(r) - 1.0;
        s = u * u + v * v;
    } while (s >= 1.0 || s == 0.0);
    f = sqrt(-2.0 * log(s) / s);
    *r.spare = v * f;
    *r.has_spare = 1;
    return u * f;
}

#endif
