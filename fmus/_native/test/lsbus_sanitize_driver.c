/* Sanitizer driver of the FMI-LS-BUS FMUs, linked statically with one model and fmi3_layer.c under
 * -fsanitize=address,undefined (wmr_fmu.native.sanitize.build_lsbus_driver).
 *
 *   lsbus_driver n_events seed
 *
 * Event-Mode Co-Simulation for n_events events: each Rx_Data gets a deterministic random mix
 * (xorshift64*) of valid CAN operations, operations of unknown code or wrong size, and broken
 * framing (lengths 0..7, beyond the buffer, cut headers, random bytes); the time-based clocks
 * tick at random; every Tx_Data, clock and countdown interval is read; FMU state is saved,
 * serialised and restored now and then. An Error status must come with a log message; any
 * sanitizer report aborts. Exit 0 when everything held. */
#define _POSIX_C_SOURCE 200809L
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define WMR_LAYER
#include "model_vars.h"
#include "fmi3Functions.h"

static long n_messages = 0, n_errors = 0;
static uint64_t rng_state = 88172645463325252ull;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env; (void)status; (void)category; (void)message;
    n_messages++;
}

static uint64_t rnd(void) {
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return rng_state * 2685821657736338717ull;
}

static void put32(uint8_t *p, uint32_t v) { memcpy(p, &v, 4); }

/* one operation at p (room for cap bytes), returns its size */
static size_t one_op(uint8_t *p, size_t cap) {
    uint32_t kind = (uint32_t)(rnd() % 10), n = (uint32_t)(rnd() % 9), len;
    static const uint32_t codes[] = {0x10, 0x20, 0x30, 0x31, 0x40, 0x41, 0x42, 0x01, 0x77, 0x11};
    if (cap < 32) return 0;
    memset(p, 0, 32);
    if (kind < 5) { /* CAN Transmit, an id of wmr.dbc or another */
        static const uint32_t ids[] = {256, 257, 512, 513, 768, 769, 0x7FF, 0x800};
        len = 16 + n;
        put32(p, 0x10);
        put32(p + 4, len);
        put32(p + 8, ids[rnd() % 8]);
        p[12] = (uint8_t)(rnd() % 3);
        p[13] = (uint8_t)(rnd() % 2);
        p[14] = (uint8_t)n;
        p[15] = (uint8_t)(rnd() % 4 == 0 ? 9 : 0); /* dataLength high byte: sometimes inconsistent */
        {
            uint32_t k;
            for (k = 0; k < n; k++) p[16 + k] = (uint8_t)rnd();
        }
        return len;
    }
    len = 8 + (uint32_t)(rnd() % 16);
    put32(p, codes[rnd() % 10]);
    put32(p + 4, len);
    {
        uint32_t k;
        for (k = 8; k < len; k++) p[k] = (uint8_t)rnd();
    }
    return len;
}

static size_t fill_rx(uint8_t *buf, size_t cap) {
    size_t pos = 0;
    int k, n = (int)(rnd() % 5), broken = rnd() % 6 == 0;
    for (k = 0; k < n; k++) pos += one_op(buf + pos, cap - pos);
    if (broken && pos + 8 <= cap) { /* framing error: a length 0..7, beyond the data, or a cut header */
        uint32_t how = (uint32_t)(rnd() % 3);
        put32(buf + pos, 0x10);
        put32(buf + pos + 4, how == 0 ? (uint32_t)(rnd() % 8) : how == 1 ? 4096u : 16u);
        pos += how == 2 ? 3 : 8;
    }
    return pos;
}

#define EXPECT_OK(call)                                                                  \
    do {                                                                                  \
        long before_ = n_messages;                                                        \
        fmi3Status st_ = (call);                                                          \
        if (st_ == fmi3Error) {                                                           \
            n_errors++;                                                                   \
            if (n_messages == before_) {                                                  \
                fprintf(stderr, "%s returned Error without a log message\n", #call);     \
                return 1;                                                                 \
            }                                                                             \
        } else if (st_ != fmi3OK) {                                                       \
            fprintf(stderr, "%s returned %d\n", #call, (int)st_);                       \
            return 1;                                                                     \
        }                                                                                 \
    } while (0)

int main(int argc, char **argv) {
    long n = argc > 1 ? atol(argv[1]) : 2000, e;
    fmi3Instance c;
    double t = 0.0;
    static uint8_t buf[BIN_CAP];
    fmi3Boolean a, b, d, f, g;
    fmi3Float64 next;
    if (argc > 2) rng_state ^= (uint64_t)atoll(argv[2]) * 0x9E3779B97F4A7C15ull;
    c = fmi3InstantiateCoSimulation("lsbus", INSTANTIATION_TOKEN, "", fmi3False, fmi3True, fmi3True, fmi3False, NULL, 0,
                                    NULL, logger, NULL);
    if (!c) return 1;
    if (fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0) != fmi3OK) return 1;
    if (fmi3ExitInitializationMode(c) != fmi3OK) return 1;
    if (fmi3UpdateDiscreteStates(c, &a, &b, &d, &f, &g, &next) != fmi3OK) return 1;
    if (fmi3EnterStepMode(c) != fmi3OK) return 1;
    for (e = 0; e < n; e++) {
        int k;
        fmi3Boolean eh, term, early;
        fmi3Float64 last;
        double h = 1e-4 * (double)(1 + rnd() % 200);
        if (fmi3DoStep(c, t, h, fmi3True, &eh, &term, &early, &last) != fmi3OK) return 1;
        t += h;
        if (fmi3EnterEventMode(c) != fmi3OK) return 1;
        for (k = 0; k < N_CLK; k++) {
            fmi3ValueReference vr = VR_CLK[k];
            fmi3Clock on = fmi3True;
            if (KIND_CLK[k] == 'i' && IVAR_CLK[k] != 'g' && rnd() % 2) EXPECT_OK(fmi3SetClock(c, &vr, 1, &on));
        }
        for (k = 0; k < N_BIN; k++) {
            if (KIND_BIN[k] == 'i' && rnd() % 2) {
                fmi3ValueReference vr = VR_BIN[k], cvr = VR_CLK[CLK_OF_BIN[k]];
                fmi3Clock on = fmi3True;
                size_t size = fill_rx(buf, sizeof buf);
                fmi3Binary v = buf;
                EXPECT_OK(fmi3SetClock(c, &cvr, 1, &on));
                EXPECT_OK(fmi3SetBinary(c, &vr, 1, &size, &v, 1));
            }
        }
        for (k = 0; k < N_BIN; k++) {
            if (KIND_BIN[k] == 'o') {
                fmi3ValueReference vr = VR_BIN[k];
                size_t size = 0;
                fmi3Binary v = NULL;
                EXPECT_OK(fmi3GetBinary(c, &vr, 1, &size, &v, 1));
                if (size > BIN_CAP || (size && !v)) return 1;
                if (size) memcpy(buf, v, size);
            }
        }
        EXPECT_OK(fmi3UpdateDiscreteStates(c, &a, &b, &d, &f, &g, &next));
        for (k = 0; k < N_CLK; k++) {
            if (IVAR_CLK[k] == 'd') {
                fmi3ValueReference vr = VR_CLK[k];
                fmi3Float64 iv;
                fmi3IntervalQualifier q;
                EXPECT_OK(fmi3GetIntervalDecimal(c, &vr, 1, &iv, &q));
            }
        }
        if (fmi3EnterStepMode(c) != fmi3OK) return 1;
        if (e % 97 == 0) {
            fmi3FMUState s = NULL, s2 = NULL;
            size_t sz = 0;
            uint8_t *bytes;
            if (fmi3GetFMUState(c, &s) != fmi3OK || fmi3SerializedFMUStateSize(c, s, &sz) != fmi3OK) return 1;
            bytes = (uint8_t *)malloc(sz);
            if (!bytes || fmi3SerializeFMUState(c, s, bytes, sz) != fmi3OK) return 1;
            if (fmi3DeserializeFMUState(c, bytes, sz, &s2) != fmi3OK || fmi3SetFMUState(c, s2) != fmi3OK) return 1;
            free(bytes);
            fmi3FreeFMUState(c, &s);
            fmi3FreeFMUState(c, &s2);
        }
    }
    fmi3Terminate(c);
    fmi3FreeInstance(c);
    printf("events %ld errors %ld messages %ld\n", n, n_errors, n_messages);
    return 0;
}
