/* MotorCommandCan: WMR_MOTOR_CMD_01 (id 512: Setpoint0, Setpoint1) and WMR_MOTOR_CMD_23 (513:
 * Setpoint2, Setpoint3) from Can.Rx_Data: length 8, CRC-8/SAE-J1850 (bytes 1..7 + id), rolling
 * counter (a repeat is dropped as stuck, a jump counted as a gap), Mode 0 (wheel speed [rad/s])
 * or 1 (voltage [V]); Setpoint i: 16-bit signed, 0.001 per bit. A message without an accepted
 * frame for `timeout` is stale: its set-points go to 0 until the next accepted frame. */
#include "lsbus.h"

#define LS (inst->s.ls)

static double *w_of(Instance *inst, int i) {
    return i == 0 ? &V(w_0) : i == 1 ? &V(w_1) : i == 2 ? &V(w_2) : &V(w_3);
}

static double *u_of(Instance *inst, int i) {
    return i == 0 ? &V(u_0) : i == 1 ? &V(u_1) : i == 2 ? &V(u_2) : &V(u_3);
}

WmrStatus model_check(Instance *inst) {
    if (I(n_wheels) != 2 && I(n_wheels) != 4) return wmr_fail(inst, "n_wheels must be 2 or 4, got %d", I(n_wheels));
    return WMR_OK;
}

void model_init(Instance *inst) {
    int i;
    memset(&LS, 0, sizeof LS);
    for (i = 0; i < 4; i++) *w_of(inst, i) = *u_of(inst, i) = 0.0;
    I(mode_01) = I(mode_23) = -1;
    I(frames_rx) = I(accepted) = I(unknown_id) = I(bad_length) = I(bad_checksum) = I(counter_gap) = 0;
    I(counter_stuck) = I(implausible) = I(stale) = I(bus_errors) = I(format_errors) = 0;
    B(is_stale) = 0;
}

void model_outputs(Instance *inst) { (void)inst; }

static void check_stale(Instance *inst, double now) {
    int m;
    unsigned gone = ls_check_stale(I(n_wheels) / 2, LS.seen, LS.stale, LS.last_rx, now, V(timeout), &I(stale),
                                   &B(is_stale));
    for (m = 0; m < I(n_wheels) / 2; m++)
        if (gone & (1u << m))
            *w_of(inst, 2 * m) = *w_of(inst, 2 * m + 1) = *u_of(inst, 2 * m) = *u_of(inst, 2 * m + 1) = 0.0;
}

WmrStatus model_step(Instance *inst, double h) {
    check_stale(inst, inst->s.time + h);
    return WMR_OK;
}

static WmrStatus on_rx(Instance *inst, int node, const fmi3LsBusOperationHeader *op) {
    const fmi3LsBusCanOperationCanTransmit *f = (const fmi3LsBusCanOperationCanTransmit *)op;
    int m, w;
    int32_t k, mode;
    (void)node;
    if (op->opCode == FMI3_LS_BUS_CAN_OP_BUS_ERROR) I(bus_errors)++;
    if (op->opCode != FMI3_LS_BUS_CAN_OP_CAN_TRANSMIT) return WMR_OK;
    I(frames_rx)++;
    m = f->id == 512u ? 0 : f->id == 513u ? 1 : -1;
    if (f->ide || f->rtr || m < 0 || m >= I(n_wheels) / 2) {
        I(unknown_id)++;
        return WMR_OK;
    }
    if (f->dataLength != 8) {
        I(bad_length)++;
        return WMR_OK;
    }
    if (ls_wmr_crc(f->data, f->id) != f->data[0]) {
        I(bad_checksum)++;
        return WMR_OK;
    }
    k = (int32_t)ls_get(f->data, 8, 4);
    mode = (int32_t)ls_get(f->data, 12, 4);
    if (LS.seen[m] && k == LS.last_counter[m]) {
        I(counter_stuck)++;
        return WMR_OK;
    }
    if (mode > 1) {
        I(implausible)++;
        return WMR_OK;
    }
    if (LS.seen[m]) I(counter_gap) += (k - LS.last_counter[m] - 1 + 16) % 16;
    LS.seen[m] = 1;
    LS.last_counter[m] = k;
    LS.last_rx[m] = inst->s.time;
    LS.stale[m] = 0;
    for (w = 0; w < 2; w++) {
        double sp = 0.001 * (double)ls_get_signed(f->data, 16 + 16 * w, 16);
        *w_of(inst, 2 * m + w) = mode == 0 ? sp : 0.0;
        *u_of(inst, 2 * m + w) = mode == 1 ? sp : 0.0;
    }
    if (m == 0) I(mode_01) = mode;
    else I(mode_23) = mode;
    I(accepted)++;
    return WMR_OK;
}

WmrStatus model_ls_event(Instance *inst) {
    if (CLK(Can_Rx_Clock) &&
        ls_rx_read(inst, BIN_IX(Can_Rx_Data), BIN_IX(Can_Tx_Data), 0, "Can", on_rx, &I(format_errors)) != WMR_OK)
        return WMR_ERROR;
    check_stale(inst, inst->s.time);
    if (CLK(Can_Tx_Clock)) CLK_DONE(Can_Tx_Clock) = 1; /* the node sends only Format Error answers */
    return WMR_OK;
}

WmrStatus model_ls_end_event(Instance *inst, double *next_time, int *defined) {
    (void)inst; (void)next_time; (void)defined;
    return WMR_OK;
}
