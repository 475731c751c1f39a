/* The odometry CAN node of a drive (FMI-LS-BUS): WMR_ENC_01 (wheels 0, 1) and, with N_WHEELS > 2,
 * WMR_ENC_23 (wheels 2, 3): wheel i is signal Ticks<i>, the slots past N_WHEELS are ignored; with
 * HAS_AUX 1 also WMR_STEER (260, Alpha [rad]). Each frame from Can.Rx_Data goes through the checks of
 * can_bridge.bridge (length, CRC-8, duplicate, late, plausibility gate, counter gaps from the sensor-time
 * steps, stale), the encoder frames of one sensor time are grouped into a sample, each sample one update
 * of the drive's estimator (encoder_odometry.h, the code of the <Drive>Odometry FMU) at the FMU time of
 * the event; pose frames WMR_ODOM_POSE/WMR_ODOM_TWIST out at each tick of the 20 ms Can.Tx_Clock.
 * Steering: the update of the interval (t_(k-1), t_k] takes the Alpha of the newest accepted WMR_STEER
 * frame whose SensorTime is not after t_(k-1) (the <Drive>Odometry FMU holds alpha over the interval),
 * so the result does not depend on the order or latency of the frames on the bus (none that old: the
 * nearest after; none at all: waiting_aux, the estimator starts again at the next sample).
 * The including model.c defines N_WHEELS (1..4), HAS_AUX (0 or 1: the estimator reads V(alpha)) and
 * body() as for encoder_odometry.h; model.h gives N_Z, N_ZI and LS_MODEL_STATE OdoCanState
 * (lsbus_odometry_state.h).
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
#define N_ENC ((N_WHEELS + 1) / 2) /* encoder messages */
#define STEER_M N_ENC              /* message index of WMR_STEER (HAS_AUX) */
#define N_MSG (N_ENC + HAS_AUX)
#define CYCLE_TICKS 1000.0 /* 10 ms DBC cycle of WMR_ENC_01/_23 and WMR_STEER in SensorTime ticks */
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
#if HAS_AUX
    I(waiting_aux) = 0;
    V(alpha) = 0.0;
#endif
}

void model_outputs(Instance *inst) {
    int m;
    eo_outputs(inst);
    for (m = 0; m < N_WHEELS; m++) {
        double d = V(r) * WMR_TWO_PI * (double)TOTAL(m) / (double)I(cpr);
        if (m == 0) V(distance_0) = d;
#if N_WHEELS > 1
        else if (m == 1) V(distance_1) = d;
#endif
#if N_WHEELS > 2
        else if (m == 2) V(distance_2) = d;
#endif
#if N_WHEELS > 3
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
        if (m < N_ENC) LATCHED = 0;
    }
}

static int plausible(const Instance *inst, int m, int64_t step, const int64_t n[2]) {
    double dt = (double)step * LS_SENSOR_TICK, bound = V(max_speed) * I(cpr) / WMR_TWO_PI * dt + V(tick_margin);
    int w;
    if ((double)step > V(max_time_step) * CYCLE_TICKS) return 0;
    if (m >= N_ENC) return 1; /* WMR_STEER: the time step only, as the bridge gates aux messages */
    for (w = 0; w < 2 && 2 * m + w < N_WHEELS; w++)
        if (fabs((double)wrap_delta(n[w], LS.ticks[2 * m + w], I(bits))) > bound) return 0;
    return 1;
}

/* signed difference a - b of two raw SensorTimes [10 us], modulo the 20-bit clock */
static int64_t sensor_diff(int64_t a, int64_t b) {
    int64_t half = (int64_t)1 << (LS_SENSOR_BITS - 1), mod = (int64_t)1 << LS_SENSOR_BITS;
    return ((a - b + half) % mod + mod) % mod - half;
}

#if HAS_AUX
/* the steering angle of the interval that starts at the last sample (raw SensorTime sample_raw): the newest
 * kept WMR_STEER frame not after it, else the oldest kept (the nearest after); returns 0 if none is kept */
static int steer_of_interval(const Instance *inst, double *alpha) {
    int j;
    if (LS.steer_n == 0) return 0;
    *alpha = LS.steer_alpha[0];
    for (j = LS.steer_n - 1; j >= 0; j--)
        if (sensor_diff(LS.steer_raw[j], LS.sample_raw) <= 0) {
            *alpha = LS.steer_alpha[j];
            break;
        }
    return 1;
}

static void keep_steer(Instance *inst, int64_t raw_t, double alpha) {
    if (LS.steer_n == LS_STEER_KEEP) {
        memmove(LS.steer_raw, LS.steer_raw + 1, sizeof LS.steer_raw[0] * (LS_STEER_KEEP - 1));
        memmove(LS.steer_alpha, LS.steer_alpha + 1, sizeof LS.steer_alpha[0] * (LS_STEER_KEEP - 1));
        LS.steer_n--;
    }
    LS.steer_raw[LS.steer_n] = raw_t;
    LS.steer_alpha[LS.steer_n] = alpha;
    LS.steer_n++;
}
#endif

/* one update of the estimator with the sample of raw SensorTime raw_t (the first after a latch latches) */
static WmrStatus take_sample(Instance *inst, int64_t raw_t) {
#if HAS_AUX
    if (LATCHED) {
        double alpha;
        if (steer_of_interval(inst, &alpha)) {
            AUX = alpha;
        } else { /* no steering angle yet: as the bridge, the estimator starts at the first sample with one */
            I(waiting_aux)++;
            LATCHED = 0;
        }
    }
#endif
    if (eo_step(inst, 0.0) != WMR_OK) return WMR_ERROR;
    LS.sample_raw = raw_t;
    LS.updates++;
    return WMR_OK;
}

/* a sample: every encoder message accepted at the same sensor time; an older partial one is incomplete */
static WmrStatus sample(Instance *inst, int m) {
    int j, all = 1;
    double now = inst->s.time;
    for (j = 0; j < N_ENC; j++) {
        if (j == m || !LS.pending[j]) continue;
        if (LS.last_t[j] < LS.last_t[m]) {
            LS.pending[j] = 0;
            I(incomplete)++;
        }
    }
    for (j = 0; j < N_ENC; j++) all &= LS.pending[j] && LS.last_t[j] == LS.last_t[m];
    if (!all) return WMR_OK;
    for (j = 0; j < N_ENC; j++) LS.pending[j] = 0;
    /* two samples at one instant: the later counts go into the next update */
    if ((!LATCHED || now > T_LAST) && take_sample(inst, LS.raw_ref[m]) != WMR_OK) return WMR_ERROR;
    return WMR_OK;
}

/* the message index of a frame id: 0 WMR_ENC_01, 1 WMR_ENC_23 (N_WHEELS > 2), STEER_M WMR_STEER
 * (HAS_AUX); -1 for the others */
static int msg_of(uint32_t id) {
    if (id == 256u) return 0;
    if (id == 257u && N_ENC == 2) return 1;
#if HAS_AUX
    if (id == 260u) return STEER_M;
#endif
    return -1;
}

static WmrStatus on_frame(Instance *inst, const fmi3LsBusCanOperationCanTransmit *f) {
    const uint8_t *d = f->data;
    int64_t k, raw_t, t, n[2] = {0, 0};
    int m = msg_of(f->id);
    I(frames_rx)++;
    if (f->ide || f->rtr || m < 0) {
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
    if (m < N_ENC) {
        n[0] = (int64_t)ls_get(d, 32, 16);
        n[1] = (int64_t)ls_get(d, 48, 16);
    }
    if (LS.has_last[m]) {
        double gaps;
        t = LS.last_t[m] + sensor_diff(raw_t, LS.raw_ref[m]);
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
        gaps = nearbyint((double)(t - LS.last_t[m]) / CYCLE_TICKS) - 1.0;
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
    I(accepted)++;
    if (m < N_ENC) {
        LS.ticks[2 * m] = n[0];
        LS.ticks[2 * m + 1] = n[1];
        LS.pending[m] = 1;
        LS.twist_sensor = raw_t;
        if (sample(inst, m) != WMR_OK) return WMR_ERROR;
    }
#if HAS_AUX
    else {
        V(alpha) = (double)ls_get_signed(d, 32, 16) * 0.0001;
        keep_steer(inst, raw_t, V(alpha));
    }
#endif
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
