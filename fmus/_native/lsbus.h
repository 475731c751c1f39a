/* FMI-LS-BUS CAN glue shared by the LS-BUS models (the model.c of WheelEncoderCan, DiffDriveOdometryCan, MotorCommandCan, CanBus):
 * variable access, reading bus operations from an Rx_Data buffer with the checks the header
 * macros leave out, writing operations with the fmi3LsBusUtilCan.h macros, the project's frame
 * layout (can_bridge/dbc/wmr.dbc: Intel signals, CRC-8/SAE-J1850 over bytes 1..7 and the id as
 * two little-endian bytes) and the worst-case length of a bit-stuffed classic CAN frame.
 * Bus operations follow FMI-LS-BUS 1.0.0 (third_party/fmi_ls_bus). */
#ifndef WMR_LSBUS_H
#define WMR_LSBUS_H

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "wmr_fmu.h"
#include "fmi3LsBusUtilCan.h"

#define BIN_IX(name) (BN_##name)
#define BLEN(name) (inst->s.bin_len[BN_##name])
#define CLK(name) (inst->s.clk[CK_##name])
#define CLK_DONE(name) (inst->s.clk_done[CK_##name])

#define LS_SENSOR_TICK 1e-5 /* SensorTime resolution [s] (wmr.dbc) */
#define LS_SENSOR_BITS 20
#define LS_INTERVAL_CHANGED 2 /* fmi3IntervalChanged (fmi3FunctionTypes.h) */

static inline void ls_warn(Instance *inst, const char *msg) {
    if (inst->log) inst->log(inst, WMR_WARNING, "logStatusWarning", msg);
}

/* --- frames of wmr.dbc ---------------------------------------------------------------- */

static inline uint8_t ls_crc8_j1850(const uint8_t *d, int n) {
    uint8_t reg = 0xFF;
    int i, b;
    for (i = 0; i < n; i++) {
        reg ^= d[i];
        for (b = 0; b < 8; b++) reg = (uint8_t)(reg & 0x80 ? (reg << 1) ^ 0x1D : reg << 1);
    }
    return (uint8_t)(reg ^ 0xFF);
}

/* the project's checksum of an 8-byte frame: bytes 1..7, then id & 0xFFFF little-endian */
static inline uint8_t ls_wmr_crc(const uint8_t d[8], uint32_t id) {
    uint8_t b[9];
    memcpy(b, d + 1, 7);
    b[7] = (uint8_t)(id & 0xFF);
    b[8] = (uint8_t)((id >> 8) & 0xFF);
    return ls_crc8_j1850(b, 9);
}

/* Intel (little-endian) signal: bits start..start+len-1 of the payload, LSB first */
static inline void ls_put(uint8_t *d, int start, int len, uint64_t v) {
    int i;
    for (i = 0; i < len; i++) {
        int bit = start + i;
        if ((v >> i) & 1u) d[bit / 8] |= (uint8_t)(1u << (bit % 8));
        else d[bit / 8] &= (uint8_t)~(1u << (bit % 8));
    }
}

static inline uint64_t ls_get(const uint8_t *d, int start, int len) {
    uint64_t v = 0;
    int i;
    for (i = 0; i < len; i++) {
        int bit = start + i;
        v |= (uint64_t)((d[bit / 8] >> (bit % 8)) & 1u) << i;
    }
    return v;
}

static inline int64_t ls_get_signed(const uint8_t *d, int start, int len) {
    uint64_t v = ls_get(d, start, len);
    return (v >> (len - 1)) & 1u ? (int64_t)v - ((int64_t)1 << len) : (int64_t)v;
}

/* round(x / scale) clipped to a len-bit signed field, as can_bridge.bridge._clip then cantools */
static inline uint64_t ls_signed_raw(double x, double scale, int len) {
    double r = nearbyint(x / scale), hi = (double)(((int64_t)1 << (len - 1)) - 1), lo = -hi - 1.0;
    if (!(r <= hi)) r = isnan(r) ? 0.0 : hi;
    if (r < lo) r = lo;
    return (uint64_t)(int64_t)r & ((((uint64_t)1) << len) - 1);
}

/* SensorTime raw value of time t [s]: round(t / 10 us) mod 2^20 */
static inline uint64_t ls_sensor_raw(double t) {
    double r = nearbyint(t / LS_SENSOR_TICK);
    int64_t n = fabs(r) < 4.0e18 ? (int64_t)r : 0;
    return (uint64_t)n & (((uint64_t)1 << LS_SENSOR_BITS) - 1);
}

/* Stale receive messages: message m < n_msg, received before (seen[m]) and silent for more than
 * timeout [s] at now [s], becomes stale once (counted in *count). Returns a bit mask of the
 * messages that became stale now; *any: whether one is stale. */
static inline unsigned ls_check_stale(int n_msg, const int32_t *seen, int32_t *stale, const double *last_rx,
                                      double now, double timeout, int32_t *count, int32_t *any) {
    unsigned now_stale = 0;
    int m;
    *any = 0;
    for (m = 0; m < n_msg; m++) {
        if (seen[m] && !stale[m] && now - last_rx[m] > timeout) {
            stale[m] = 1;
            (*count)++;
            now_stale |= 1u << m;
        }
        *any |= stale[m];
    }
    return now_stale;
}

/* worst-case bits of a bit-stuffed classic CAN data frame with an 11-bit id and n data bytes
 * (inter-frame space included): 8n + 47 + floor((34 + 8n - 1)/4); 29-bit id: 8n + 67 + floor((54 + 8n - 1)/4) */
static inline int ls_can_frame_bits(int n, int extended) {
    return extended ? 8 * n + 67 + (54 + 8 * n - 1) / 4 : 8 * n + 47 + (34 + 8 * n - 1) / 4;
}

/* --- writing operations --------------------------------------------------------------- */

/* a buffer info over Binary bn, positioned after what it already holds */
static inline void ls_tx_open(Instance *inst, int bn, fmi3LsBusUtilBufferInfo *bi) {
    FMI3_LS_BUS_BUFFER_INFO_INIT(bi, inst->s.bin[bn], (size_t)BIN_CAP);
    bi->writePos = bi->start + inst->s.bin_len[bn];
}

static inline WmrStatus ls_tx_close(Instance *inst, int bn, fmi3LsBusUtilBufferInfo *bi, const char *terminal) {
    if (!bi->status)
        return wmr_fail(inst, "%s.Tx_Data is full (%d bytes): bus operations not consumed by the importer", terminal,
                        BIN_CAP);
    inst->s.bin_len[bn] = (uint32_t)(bi->writePos - bi->start);
    return WMR_OK;
}

static inline WmrStatus ls_tx_frame(Instance *inst, int bn, const char *terminal, uint32_t id, const uint8_t *data, int n) {
    fmi3LsBusUtilBufferInfo bi;
    ls_tx_open(inst, bn, &bi);
    FMI3_LS_BUS_CAN_CREATE_OP_CAN_TRANSMIT(&bi, id, FMI3_LS_BUS_FALSE, FMI3_LS_BUS_FALSE, (fmi3LsBusCanDataLength)n, data);
    return ls_tx_close(inst, bn, &bi, terminal);
}

/* --- reading operations --------------------------------------------------------------- */

/* why an operation of valid framing is not a valid FMI-LS-BUS 1.0.0 CAN operation, or NULL */
static inline const char *ls_can_op_invalid(const fmi3LsBusOperationHeader *op) {
    const uint32_t L = op->length;
    switch (op->opCode) {
    case FMI3_LS_BUS_CAN_OP_CAN_TRANSMIT: {
        const fmi3LsBusCanOperationCanTransmit *t = (const fmi3LsBusCanOperationCanTransmit *)op;
        if (L < 16) return "a CAN Transmit needs at least 16 bytes";
        if (L != 16u + t->dataLength) return "CAN Transmit length differs from 16 + dataLength";
        if (t->dataLength > 8) return "CAN Transmit dataLength > 8";
        if (t->ide > 1 || t->rtr > 1) return "CAN Transmit ide/rtr must be 0 or 1";
        if (!t->ide && t->id > 0x7FF) return "CAN Transmit standard id > 0x7FF";
        if (t->id > 0x1FFFFFFF) return "CAN Transmit id > 29 bits";
        return NULL;
    }
    case FMI3_LS_BUS_CAN_OP_CANFD_TRANSMIT:
        return L < 17 ? "a CAN FD Transmit needs at least 17 bytes" : NULL;
    case FMI3_LS_BUS_CAN_OP_CANXL_TRANSMIT:
        return L < 22 ? "a CAN XL Transmit needs at least 22 bytes" : NULL;
    case FMI3_LS_BUS_CAN_OP_CONFIRM:
    case FMI3_LS_BUS_CAN_OP_ARBITRATION_LOST:
        return L != 12 ? "Confirm/Arbitration Lost must be 12 bytes" : NULL;
    case FMI3_LS_BUS_CAN_OP_BUS_ERROR:
        return L != 15 ? "Bus Error must be 15 bytes" : NULL;
    case FMI3_LS_BUS_CAN_OP_CONFIGURATION: {
        const fmi3LsBusCanOperationConfiguration *c = (const fmi3LsBusCanOperationConfiguration *)op;
        if (L < 9) return "Configuration needs at least 9 bytes";
        if (c->parameterType >= 1 && c->parameterType <= 3) return L != 13 ? "baud rate Configuration must be 13 bytes" : NULL;
        if (c->parameterType == 4) {
            if (L != 10) return "arbitration lost behavior Configuration must be 10 bytes";
            return c->arbitrationLostBehavior < 1 || c->arbitrationLostBehavior > 2 ? "unknown arbitration lost behavior" : NULL;
        }
        return "unknown Configuration parameterType";
    }
    case FMI3_LS_BUS_CAN_OP_STATUS: {
        const fmi3LsBusCanOperationStatus *s = (const fmi3LsBusCanOperationStatus *)op;
        if (L != 9) return "Status must be 9 bytes";
        return s->status < 1 || s->status > 3 ? "unknown Status kind" : NULL;
    }
    case FMI3_LS_BUS_CAN_OP_WAKEUP:
        return L != 8 ? "Wakeup must be 8 bytes" : NULL;
    case FMI3_LS_BUS_OP_FORMAT_ERROR: {
        const fmi3LsBusOperationFormatError *f = (const fmi3LsBusOperationFormatError *)op;
        return L < 10 || L != 10u + f->dataLength ? "Format Error length differs from 10 + dataLength" : NULL;
    }
    default:
        return "unknown operation code";
    }
}

typedef WmrStatus (*LsOpHandler)(Instance *inst, int node, const fmi3LsBusOperationHeader *op);

/* Read every operation of Binary rx (terminal `terminal`, node index passed to `handle`), then
 * empty it. A buffer whose framing is broken (a header cut short, a length < 8 or beyond the
 * data) is refused whole: Error naming the terminal, the byte offset and the length. An
 * operation of valid framing but invalid content (unknown op code, wrong size for its code) is
 * answered with a Format Error operation on Tx_Data (tx >= 0), logged and counted in
 * *format_errors; the others go to `handle`. */
static inline WmrStatus ls_rx_read(Instance *inst, int rx, int tx, int node, const char *terminal, LsOpHandler handle,
                            int32_t *format_errors) {
    uint32_t len = inst->s.bin_len[rx], pos = 0;
    const uint8_t *buf = inst->s.bin[rx];
    size_t rd = 0;
    fmi3LsBusOperationHeader *op = NULL;
    while (pos < len) {
        fmi3LsBusOperationHeader h;
        if (len - pos < sizeof h) {
            inst->s.bin_len[rx] = 0;
            return wmr_fail(inst, "%s.Rx_Data: operation at byte %u is cut short (%u bytes left, a header is 8)",
                            terminal, pos, len - pos);
        }
        memcpy(&h, buf + pos, sizeof h);
        if (h.length < sizeof h || h.length > len - pos) {
            inst->s.bin_len[rx] = 0;
            return wmr_fail(inst, "%s.Rx_Data: operation at byte %u (op code 0x%X) has length %u, expected 8..%u",
                            terminal, pos, h.opCode, h.length, len - pos);
        }
        pos += h.length;
    }
    while (FMI3_LS_BUS_READ_NEXT_OPERATION_DIRECT((fmi3UInt8 *)inst->s.bin[rx], (size_t)len, rd, op)) {
        const char *why = ls_can_op_invalid(op);
        if (why) {
            char msg[200];
            snprintf(msg, sizeof msg, "%s.Rx_Data: operation (op code 0x%X, %u bytes): %s; answered with Format Error",
                     terminal, op->opCode, op->length, why);
            ls_warn(inst, msg);
            if (format_errors) (*format_errors)++;
            if (tx >= 0 && op->length <= 1024) {
                fmi3LsBusUtilBufferInfo bi;
                ls_tx_open(inst, tx, &bi);
                FMI3_LS_BUS_CREATE_OP_FORMAT_ERROR(&bi, (fmi3LsBusDataLength)op->length, (const fmi3UInt8 *)op);
                if (ls_tx_close(inst, tx, &bi, terminal) != WMR_OK) return WMR_ERROR;
            }
            continue;
        }
        if (handle(inst, node, op) != WMR_OK) return WMR_ERROR;
    }
    inst->s.bin_len[rx] = 0;
    return WMR_OK;
}

#endif
