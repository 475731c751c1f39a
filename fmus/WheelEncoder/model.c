/* Incremental wheel encoder (docs/models.md §11, wmr_fmu.models.sensors.WheelEncoder, signed):
 * count = floor(cpr theta_e/(2 pi)) wrapped to a bits-wide two's-complement counter,
 * ((n + 2^(bits-1)) mod 2^bits) - 2^(bits-1).
 *
 * Error model (as the Python model): theta_e = theta/(1+radius_bias) without slip, noise or
 * missing counts (then the count follows theta directly). Otherwise the encoder keeps a
 * history committed at each step: the angle increment since the last commit is scaled by
 * (1 + kappa + slip_gain |dtheta|/h_last)/(1 + radius_bias), kappa ~ slip_sigma N(0, 1) drawn
 * per step; every miss_every-th count edge is lost and each other edge with probability
 * miss_prob (drawn at the commit); a reading adds round(count_noise N(0, 1)), drawn per step.
 * Noise generator: xoshiro256** seeded by splitmix64, polar normals (as fmus/Gyro), so the
 * seeded sequences are not numpy's: the tests check their statistics. */
#include <math.h>
#include <stdint.h>

#include "wmr_fmu.h"

#define WMR_TWO_PI (2.0 * 3.141592653589793)
#define LIMIT 4611686018427387904.0 /* 2^62 */

#define TH_PREV (inst->s.z[0])
#define TH_E (inst->s.z[1])
#define H_LAST (inst->s.z[2])
#define KAPPA (inst->s.z[3])
#define SPARE (inst->s.z[4])
#define STARTED (inst->s.zi[0])
#define N_PREV (inst->s.zi[1])
#define EDGES (inst->s.zi[2])
#define LOST (inst->s.zi[3])
#define NOISE (inst->s.zi[4])
#define HAS_SPARE (inst->s.zi[9])

static double raw(const Instance *inst) { return floor(V(theta) * (I(cpr) / WMR_TWO_PI)); }

static int stateful(const Instance *inst) {
    return V(slip_sigma) != 0.0 || V(slip_gain) != 0.0 || V(count_noise) != 0.0 || I(miss_every) != 0 ||
           V(miss_prob) != 0.0;
}

static int errors_ok(const Instance *inst) {
    return V(radius_bias) >= -0.5 && V(radius_bias) <= 0.5 && V(slip_sigma) >= 0.0 && V(slip_gain) >= 0.0 &&
           V(count_noise) >= 0.0 && I(miss_every) >= 0 && V(miss_prob) >= 0.0 && V(miss_prob) <= 1.0 &&
           I(seed) >= 0;
}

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
    for (k = 0; k < 4; k++) s[k] = (uint64_t)inst->s.zi[5 + k];
    result = rotl(s[1] * 5, 7) * 9;
    t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    for (k = 0; k < 4; k++) inst->s.zi[5 + k] = (int64_t)s[k];
    return result;
}

/* uniform in [0, 1) */
static double uniform01(Instance *inst) { return (next_u64(inst) >> 11) * (1.0 / 9007199254740992.0); }

static double normal(Instance *inst) {
    double u, v, s, f;
    if (HAS_SPARE) {
        HAS_SPARE = 0;
        return SPARE;
    }
    do {
        u = 2.0 * uniform01(inst) - 1.0;
        v = 2.0 * uniform01(inst) - 1.0;
        s = u * u + v * v;
    } while (s >= 1.0 || s == 0.0);
    f = sqrt(-2.0 * log(s) / s);
    SPARE = v * f;
    HAS_SPARE = 1;
    return u * f;
}

/* lost of n edges with probability p: one uniform per edge up to 4096, a normal approximation above */
static uint64_t binomial(Instance *inst, uint64_t n, double p) {
    uint64_t k = 0, i;
    double m, dn = (double)n;
    if (n <= 4096) {
        for (i = 0; i < n; i++) k += uniform01(inst) < p;
        return k;
    }
    m = nearbyint(dn * p + sqrt(dn * p * (1.0 - p)) * normal(inst));
    return !(m > 0.0) ? 0 : m >= dn ? n : (uint64_t)m;
}

/* a count (modulo 2^64) wrapped to the bits-wide two's-complement counter */
static int32_t wrap(const Instance *inst, uint64_t n) {
    uint64_t mask = ((uint64_t)1 << I(bits)) - 1, half = (uint64_t)1 << (I(bits) - 1);
    return (int32_t)((int64_t)((n + half) & mask) - (int64_t)half);
}

/* the history advanced to the current theta: effective angle, ideal count, edges, lost edges.
 * Only edges mod miss_every matter, and counts only modulo 2^bits: edges and lost edges are kept
 * in unsigned (wrapping) arithmetic, so no history length can overflow. */
typedef struct {
    double th_e, c;
    int64_t n, sign;
    uint64_t edges, lost, free_edges;
} Advance;

static Advance advance(const Instance *inst) {
    Advance a;
    double dth = V(theta) - TH_PREV, k = KAPPA + (H_LAST > 0.0 ? V(slip_gain) * fabs(dth) / H_LAST : 0.0);
    uint64_t adn, m = 0, e = (uint64_t)EDGES;
    a.th_e = TH_E + dth * (1.0 + k) / (1.0 + V(radius_bias));
    a.c = floor(a.th_e * (I(cpr) / WMR_TWO_PI));
    a.n = fabs(a.c) < LIMIT ? (int64_t)a.c : 0;
    a.sign = a.n > N_PREV ? 1 : -1;
    adn = a.n > N_PREV ? (uint64_t)a.n - (uint64_t)N_PREV : (uint64_t)N_PREV - (uint64_t)a.n; /* < 2^63 */
    if (I(miss_every) > 0) {
        uint64_t M = (uint64_t)I(miss_every);
        m = (e % M + adn % M) / M + adn / M; /* floor((e + adn)/M) - floor(e/M), e < M */
        a.edges = (e % M + adn % M) % M;
    } else {
        a.edges = 0;
    }
    a.lost = a.sign > 0 ? (uint64_t)LOST + m : (uint64_t)LOST - m;
    a.free_edges = adn - m;
    return a;
}

static double ideal(const Instance *inst) { return floor((V(theta) / (1.0 + V(radius_bias))) * (I(cpr) / WMR_TWO_PI)); }

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}

void model_init(Instance *inst) {
    uint64_t x = (uint64_t)(int64_t)I(seed);
    int k;
    for (k = 0; k < 4; k++) inst->s.zi[5 + k] = (int64_t)splitmix64(&x);
    for (k = 0; k < 5; k++) inst->s.z[k] = 0.0;
    for (k = 0; k < 5; k++) inst->s.zi[k] = 0;
    HAS_SPARE = 0;
}

void model_outputs(Instance *inst) {
    double c;
    uint64_t n;
    if (!errors_ok(inst)) {
        I(count) = 0; /* refused at the step (model_step) */
        return;
    }
    if (!stateful(inst) || !STARTED) {
        c = V(radius_bias) == 0.0 ? raw(inst) : ideal(inst);
        if (!(fabs(c) < LIMIT)) c = 0.0; /* refused at the step (model_step); keep the cast defined */
        n = (uint64_t)(int64_t)c;
    } else {
        Advance a = advance(inst);
        n = (uint64_t)a.n - a.lost + (uint64_t)NOISE;
    }
    I(count) = wrap(inst, n);
}

WmrStatus model_step(Instance *inst, double h) {
    double c;
    if (!errors_ok(inst))
        return wmr_fail(inst, "encoder errors out of range: radius_bias in [-0.5, 0.5], slip_sigma, slip_gain, "
                              "count_noise >= 0, miss_every >= 0, miss_prob in [0, 1], seed >= 0; got %.17g, %.17g, "
                              "%.17g, %.17g, %d, %.17g, %d", V(radius_bias), V(slip_sigma), V(slip_gain),
                        V(count_noise), (int)I(miss_every), V(miss_prob), (int)I(seed));
    c = V(radius_bias) == 0.0 ? raw(inst) : ideal(inst);
    if (!(fabs(c) < LIMIT))
        return wmr_fail(inst, "theta too large for a count: |cpr·theta/(2 pi)| must be < 2^62, got %.17g", V(theta));
    if (!stateful(inst)) return WMR_OK;
    if (!STARTED) {
        TH_PREV = V(theta);
        TH_E = V(theta) / (1.0 + V(radius_bias));
        N_PREV = (int64_t)floor(TH_E * (I(cpr) / WMR_TWO_PI));
        STARTED = 1;
    } else {
        Advance a = advance(inst);
        if (!(fabs(a.c) < LIMIT))
            return wmr_fail(inst, "theta too large for a count: |cpr·theta_e/(2 pi)| must be < 2^62, got %.17g",
                            a.th_e);
        if (V(miss_prob) > 0.0 && a.free_edges > 0) {
            uint64_t k = binomial(inst, a.free_edges, V(miss_prob));
            a.lost = a.sign > 0 ? a.lost + k : a.lost - k;
        }
        TH_PREV = V(theta);
        TH_E = a.th_e;
        N_PREV = a.n;
        EDGES = (int64_t)a.edges;
        LOST = (int64_t)a.lost;
    }
    H_LAST = h;
    KAPPA = V(slip_sigma) > 0.0 ? V(slip_sigma) * normal(inst) : 0.0;
    if (V(count_noise) > 0.0) {
        double e = nearbyint(V(count_noise) * normal(inst));
        NOISE = e > LIMIT ? (int64_t)LIMIT : e < -LIMIT ? -(int64_t)LIMIT : (int64_t)e;
    } else {
        NOISE = 0;
    }
    return WMR_OK;
}
