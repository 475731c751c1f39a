/* Incremental wheel encoder (docs/models.md §11, wmr_fmu.models.sensors.WheelEncoder):
 * n = floor(cpr theta_e/(2 pi)) in a bits-wide counter register: FMI 3 outputs n mod 2^bits (UInt64),
 * FMI 2 the signed reading ((n + 2^(bits-1)) mod 2^bits) - 2^(bits-1) (docs/fmus_counters.md).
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
#include "wmr_rng.h"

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

#define RNG ((WmrRng){&inst->s.zi[5], &SPARE, &HAS_SPARE})

static double normal(Instance *inst) { return wmr_rng_normal(RNG); }

/* uniform in [0, 1) */
static double uniform01(Instance *inst) { return wmr_rng_u01(RNG); }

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

/* a count (modulo 2^64) in the bits-wide counter register: n mod 2^bits */
static uint64_t reg(const Instance *inst, uint64_t n) { return n & (((uint64_t)1 << I(bits)) - 1); }

/* a count (modulo 2^64) wrapped to the bits-wide two's-complement counter (the FMI 2 reading) */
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
    int k;
    wmr_rng_seed(RNG, (int64_t)I(seed));
    for (k = 0; k < 5; k++) inst->s.z[k] = 0.0;
    for (k = 0; k < 5; k++) inst->s.zi[k] = 0;
}

void model_outputs(Instance *inst) {
    double c;
    uint64_t n;
    if (!stateful(inst) || !STARTED) {
        c = V(radius_bias) == 0.0 ? raw(inst) : ideal(inst);
        if (!(fabs(c) < LIMIT)) c = 0.0; /* refused at the step (model_step); keep the cast defined */
        n = (uint64_t)(int64_t)c;
    } else {
        Advance a = advance(inst);
        n = (uint64_t)a.n - a.lost + (uint64_t)NOISE;
    }
    SET_COUNTER_count(reg(inst, n), wrap(inst, n));
}

WmrStatus model_step(Instance *inst, double h) {
    double c;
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
