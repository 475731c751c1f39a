/* The odometry CAN node of a drive (FMI-LS-BUS): WMR_ENC_01 (wheels 0, 1) and, with N_WHEELS = 4,
 * WMR_ENC_23 (wheels 2, 3) from Can.Rx_Data through the checks of can_bridge.bridge (length, CRC-8,
 * duplicate, late, plausibility gate, counter gaps from the sensor-time steps, stale), the frames of
 * one sensor time grouped into a sample, each sample one update of the drive's estimator
 * (encoder_odometry.h, the code of the <Drive>Odometry FMU) at the FMU time of the event; pose frames
 * WMR_ODOM_POSE/WMR_ODOM_TWIST out at each tick of the 20 ms Can.Tx_Clock.
 * The including model.c defines N_WHEELS (2 or 4), HAS_AUX 0 and body() as for encoder_odometry.h;
 * model.h gives N_Z, N_ZI and LS_MODEL_STATE OdoCanState (LSBUS_ODOMETRY_STATE).
 * Simplified against the bridge: after resync_frames rejected frames in a row a message restarts its
 * sensor clock and the estimator re-latches the counts (the rejected span's travel is not applied). */
#ifndef WMR_LSBUS_ODOMETRY_H
#define WMR_LSBUS_ODOMETRY_H

#include "wmr_fmu.h"
#include "kinematics.h"
#include "lsbus.h"

#define model_check eo_check
#define model_init eo_init
#define model_outputs eo_outputs
#define model_step eo_step
#include "encoder_odometry.h"
#undef model_check
#undef model_init
#undef model_outputs
#undef model_step

#define LS (inst->s.ls)
#define N_MSG (N_WHEELS / 2)
#define ENC_CYCLE_TICKS 1000.0 /* 10 ms DBC cycle in SensorTime ticks */
#define PI_ 3.141592653589793

static uint64_t count_in(const Instance *inst, int i) { return (uint64_t)LS.ticks[i]; }

WmrStatus model_check(Instance *inst) { return eo_check(inst); }

void model_init(Instance *inst) {
    eo_init(inst);
    memset(&LS, 0, sizeof LS);
    I(frames_rx) = I(accepted) = I(unknown_id) = I(bad_length) = I(bad_checksum) = I(duplicate) = I(late) = 0;
    I(counter_gap) = I(implausible) = I(clock_resync) = I(stale) = I(bus_errors) = I(format_errors) = I(frames_tx) = 0;
    I(incomplete) = 0;
    B(is_stale) = 0;
}

void model_outputs(Instance *inst) {
    int m;
    eo_outputs(inst);
    for (m = 0; m < N_WHEELS; m++) {
        double d = V(r) * WMR_TWO_PI * (double)TOTAL(m) / (double)I(cpr);
        if (m == 0) V(distance_0) = d;
        else if (m == 1) V(distance_1) = d;
#if N_WHEELS == 4
        else if (m == 2) V(distance_2) = d;
        else V(distance_3) = d;
#endif
    }
}

static void check_stale(Instance *inst, double now) {
    ls_check_stale(N_MSG, LS.seen, LS.stale, LS.last_rx, now, V(timeout), &I(stale), &B(is_stale));
}

WmrStatus model_step(Instance *inst, double h) {
    check_stale(inst, inst->s.time + h);
    return WMR_OK;
}

static void rejected(Instance *inst, int m) {
    if (++LS.rejected_run[m] >= I(resync_frames)) {
        I(clock_resync)++;
        LS.has_last[m] = 0;
        LS.rejected_run[m] = 0;
        LATCHED = 0;
    }
}

static int plausible(const Instance *inst, int m, int64_t step, const int64_t n[2]) {
    double dt = (double)step * LS_SENSOR_TICK, bound = V(max_speed) * I(cpr) / WMR_TWO_PI * dt + V(tick_margin);
    int w;
    if ((double)step > V(max_time_step) * ENC_CYCLE_TICKS) return 0;
    for (w = 0; w < 2; w++)
        if (fabs((double)wrap_delta(n[w], LS.ticks[2 * m + w], I(bits))) > bound) return 0;
    return 1;
}

/* a sample: every message accepted at the same sensor time; an older partial one is incomplete */
static WmrStatus sample(Instance *inst, int m) {
    int j, all = 1;
    double now = inst->s.time;
    for (j = 0; j < N_MSG; j++) {
        if (j == m || !LS.pending[j]) continue;
        if (LS.last_t[j] < LS.last_t[m]) {
            LS.pending[j] = 0;
            I(incomplete)++;
        }
    }
    for (j = 0; j < N_MSG; j++) all &= LS.pending[j] && LS.last_t[j] == LS.last_t[m];
    if (!all) return WMR_OK;
    for (j = 0; j < N_MSG; j++) LS.pending[j] = 0;
    if (!LATCHED || now > T_LAST) { /* two samples at one instant: the later counts go into the next update */
        if (eo_step(inst, 0.0) != WMR_OK) return WMR_ERROR;
        LS.updates++;
    }
    return WMR_OK;
}

static WmrStatus on_frame(Instance *inst, const fmi3LsBusCanOperationCanTransmit *f) {
    const uint8_t *d = f->data;
    int64_t k, raw_t, t, n[2];
    int m = f->id == 256u ? 0 : f->id == 257u ? 1 : -1;
    I(frames_rx)++;
    if (f->ide || f->rtr || m < 0 || m >= N_MSG) {
        I(unknown_id)++;
        return WMR_OK;
    }
    if (f->dataLength != 8) {
        I(bad_length)++;
        return WMR_OK;
    }
    if (ls_wmr_crc(d, f->id) != d[0]) {
        I(bad_checksum)++;
        return WMR_OK;
    }
    k = (int64_t)ls_get(d, 8, 4);
    raw_t = (int64_t)ls_get(d, 12, 20);
    n[0] = (int64_t)ls_get(d, 32, 16);
    n[1] = (int64_t)ls_get(d, 48, 16);
    if (LS.has_last[m]) {
        int64_t half = (int64_t)1 << (LS_SENSOR_BITS - 1), mod = (int64_t)1 << LS_SENSOR_BITS;
        int64_t dd = ((raw_t - LS.raw_ref[m] + half) % mod + mod) % mod - half;
        double gaps;
        t = LS.last_t[m] + dd;
        if (k == LS.last_counter[m] && t == LS.last_t[m]) {
            I(duplicate)++;
            return WMR_OK;
        }
        if (t <= LS.last_t[m]) {
            I(late)++;
            rejected(inst, m);
            return WMR_OK;
        }
        if (!plausible(inst, m, t - LS.last_t[m], n)) {
            I(implausible)++;
            rejected(inst, m);
            return WMR_OK;
        }
        gaps = nearbyint((double)(t - LS.last_t[m]) / ENC_CYCLE_TICKS) - 1.0;
        if (gaps > 0) I(counter_gap) += (int32_t)gaps;
    } else {
        t = raw_t;
    }
    if (LS.pending[m]) I(incomplete)++; /* its previous frame's sample never completed */
    LS.has_last[m] = 1;
    LS.seen[m] = 1;
    LS.last_t[m] = t;
    LS.raw_ref[m] = raw_t;
    LS.last_counter[m] = (int32_t)k;
    LS.rejected_run[m] = 0;
    LS.last_rx[m] = inst->s.time;
    LS.stale[m] = 0;
    LS.ticks[2 * m] = n[0];
    LS.ticks[2 * m + 1] = n[1];
    LS.pending[m] = 1;
    LS.twist_sensor = raw_t;
    I(accepted)++;
    if (sample(inst, m) != WMR_OK) return WMR_ERROR;
    check_stale(inst, inst->s.time);
    model_outputs(inst);
    return WMR_OK;
}

static WmrStatus on_rx(Instance *inst, int node, const fmi3LsBusOperationHeader *op) {
    (void)node;
    if (op->opCode == FMI3_LS_BUS_CAN_OP_BUS_ERROR) I(bus_errors)++;
    if (op->opCode == FMI3_LS_BUS_CAN_OP_CAN_TRANSMIT) return on_frame(inst, (const fmi3LsBusCanOperationCanTransmit *)op);
    return WMR_OK;
}

static double wrap_pi(double a) { return a - 2.0 * PI_ * floor((a + PI_) / (2.0 * PI_)); }

static WmrStatus send_pose(Instance *inst) {
    uint8_t d[8] = {0};
    int bn = BIN_IX(Can_Tx_Data);
    ls_put(d, 0, 24, ls_signed_raw(V(x), 0.001, 24));
    ls_put(d, 24, 24, ls_signed_raw(V(y), 0.001, 24));
    ls_put(d, 48, 16, ls_signed_raw(wrap_pi(V(phi)), 0.0001, 16));
    if (ls_tx_frame(inst, bn, "Can", 768u, d, 8) != WMR_OK) return WMR_ERROR;
    I(frames_tx)++;
    if (LS.updates < 2) return WMR_OK;
    memset(d, 0, sizeof d);
    ls_put(d, 8, 4, (uint64_t)LS.twist_counter);
    ls_put(d, 12, 20, (uint64_t)LS.twist_sensor);
    ls_put(d, 32, 16, ls_signed_raw(V(v), 0.001, 16));
    ls_put(d, 48, 16, ls_signed_raw(V(omega), 0.001, 16));
    d[0] = ls_wmr_crc(d, 769u);
    LS.twist_counter = (LS.twist_counter + 1) & 0xF;
    if (ls_tx_frame(inst, bn, "Can", 769u, d, 8) != WMR_OK) return WMR_ERROR;
    I(frames_tx)++;
    return WMR_OK;
}

WmrStatus model_ls_event(Instance *inst) {
    if (CLK(Can_Rx_Clock) &&
        ls_rx_read(inst, BIN_IX(Can_Rx_Data), BIN_IX(Can_Tx_Data), 0, "Can", on_rx, &I(format_errors)) != WMR_OK)
        return WMR_ERROR;
    check_stale(inst, inst->s.time);
    if (CLK(Can_Tx_Clock) && !CLK_DONE(Can_Tx_Clock)) {
        CLK_DONE(Can_Tx_Clock) = 1;
        if (LS.updates > 0 && send_pose(inst) != WMR_OK) return WMR_ERROR;
    }
    return WMR_OK;
}

WmrStatus model_ls_end_event(Instance *inst, double *next_time, int *defined) {
    (void)inst; (void)next_time; (void)defined;
    return WMR_OK;
}

#endif
