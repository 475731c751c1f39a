/* WheelEncoderCan: at each tick of the time-based Can.Tx_Clock (10 ms, wmr.dbc) the counts
 * floor(cpr theta_i / 2 pi) (as fmus/WheelEncoder without errors) are sent as WMR_ENC_01 (wheels
 * 0, 1) and, with n_wheels > 2, WMR_ENC_23 (wheels 2, 3): CRC byte 0, Counter 8|4, SensorTime
 * 12|20 (10 us, wrapping), Ticks 32|16 and 48|16 (the count mod 2^16; a slot past n_wheels 0);
 * with steer then WMR_STEER (260): CRC, Counter, SensorTime, Alpha 32|16 signed, 0.0001 rad.
 * Operations received on Can.Rx_Data (Confirm, Arbitration Lost, Bus Error) are counted. */
#include "lsbus.h"

#define WMR_TWO_PI (2.0 * 3.141592653589793)
#define LIMIT 4611686018427387904.0 /* 2^62 */
#define ALPHA_SCALE 0.0001              /* Alpha [rad] per bit (wmr.dbc) */

static double theta_of(const Instance *inst, int i) {
    return i == 0 ? V(theta_0) : i == 1 ? V(theta_1) : i == 2 ? V(theta_2) : V(theta_3);
}

WmrStatus model_check(Instance *inst) {
    if (I(n_wheels) < 1 || I(n_wheels) > 4) return wmr_fail(inst, "n_wheels must be 1..4, got %d", I(n_wheels));
    return WMR_OK;
}

void model_init(Instance *inst) {
    memset(&inst->s.ls, 0, sizeof inst->s.ls);
    I(frames_sent) = I(confirmed) = I(arbitration_lost) = I(bus_errors) = I(format_errors) = 0;
}

void model_outputs(Instance *inst) { (void)inst; }

WmrStatus model_step(Instance *inst, double h) {
    (void)inst; (void)h;
    return WMR_OK;
}

static WmrStatus on_rx(Instance *inst, int node, const fmi3LsBusOperationHeader *op) {
    (void)node;
    if (op->opCode == FMI3_LS_BUS_CAN_OP_CONFIRM) I(confirmed)++;
    else if (op->opCode == FMI3_LS_BUS_CAN_OP_ARBITRATION_LOST) I(arbitration_lost)++;
    else if (op->opCode == FMI3_LS_BUS_CAN_OP_BUS_ERROR) I(bus_errors)++;
    return WMR_OK;
}

static WmrStatus send_message(Instance *inst, int m) {
    uint8_t d[8] = {0};
    uint32_t id = m == 0 ? 256u : 257u;
    int w;
    for (w = 0; w < 2 && 2 * m + w < I(n_wheels); w++) {
        double c = floor(theta_of(inst, 2 * m + w) * (I(cpr) / WMR_TWO_PI));
        if (!(fabs(c) < LIMIT))
            return wmr_fail(inst, "theta_%d too large for a count: |cpr theta/(2 pi)| must be < 2^62, got %.17g",
                            2 * m + w, theta_of(inst, 2 * m + w));
        ls_put(d, 32 + 16 * w, 16, (uint64_t)(int64_t)c & 0xFFFFu);
    }
    ls_put(d, 8, 4, (uint64_t)inst->s.ls.counter[m]);
    ls_put(d, 12, 20, ls_sensor_raw(inst->s.time));
    d[0] = ls_wmr_crc(d, id);
    inst->s.ls.counter[m] = (inst->s.ls.counter[m] + 1) & 0xF;
    if (ls_tx_frame(inst, BIN_IX(Can_Tx_Data), "Can", id, d, 8) != WMR_OK) return WMR_ERROR;
    I(frames_sent)++;
    return WMR_OK;
}

static WmrStatus send_steer(Instance *inst) {
    uint8_t d[8] = {0};
    double a = V(alpha), raw = nearbyint(a / ALPHA_SCALE);
    if (!(raw >= -32768.0 && raw <= 32767.0))
        return wmr_fail(inst, "alpha must be finite and within the WMR_STEER Alpha range [-3.2768, 3.2767] rad, got %.17g",
                        a);
    ls_put(d, 8, 4, (uint64_t)inst->s.ls.counter[2]);
    ls_put(d, 12, 20, ls_sensor_raw(inst->s.time));
    ls_put(d, 32, 16, ls_signed_raw(a, ALPHA_SCALE, 16));
    d[0] = ls_wmr_crc(d, 260u);
    inst->s.ls.counter[2] = (inst->s.ls.counter[2] + 1) & 0xF;
    if (ls_tx_frame(inst, BIN_IX(Can_Tx_Data), "Can", 260u, d, 8) != WMR_OK) return WMR_ERROR;
    I(frames_sent)++;
    return WMR_OK;
}

WmrStatus model_ls_event(Instance *inst) {
    int m;
    if (CLK(Can_Rx_Clock) &&
        ls_rx_read(inst, BIN_IX(Can_Rx_Data), BIN_IX(Can_Tx_Data), 0, "Can", on_rx, &I(format_errors)) != WMR_OK)
        return WMR_ERROR;
    if (CLK(Can_Tx_Clock) && !CLK_DONE(Can_Tx_Clock)) {
        CLK_DONE(Can_Tx_Clock) = 1;
        for (m = 0; m < (I(n_wheels) + 1) / 2; m++)
            if (send_message(inst, m) != WMR_OK) return WMR_ERROR;
        if (B(steer) && send_steer(inst) != WMR_OK) return WMR_ERROR;
    }
    return WMR_OK;
}

WmrStatus model_ls_end_event(Instance *inst, double *next_time, int *defined) {
    (void)inst; (void)next_time; (void)defined;
    return WMR_OK;
}
