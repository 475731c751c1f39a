/* CanBus: a classic CAN bus between n terminals (FMI-LS-BUS bus-simulation FMU).
 * Transmit operations from Node<k>.Rx_Data wait in the node's FIFO. At the end of an event
 * (fmi3UpdateDiscreteStates) an idle bus starts the frame with the lowest identifier among
 * the heads of the FIFOs (arbitration; ties by node); the other heads lost arbitration: they
 * stay queued (BUFFER_AND_RETRANSMIT) or are discarded with an Arbitration Lost notice
 * (DISCARD_AND_NOTIFY). The frame lasts ls_can_frame_bits(len)/bit_rate (worst-case bit
 * stuffing, 11-bit id: 8n + 47 + floor((34 + 8n - 1)/4) bits); every Tx_Clock (countdown)
 * announces that interval. When they tick, the frame goes to every other node (Transmit) and a
 * Confirm to the sender; drop_rate destroys it (Bus Error to all, isSender for the sender),
 * corrupt_rate flips one payload bit. The errors come from the seeded generator of wmr_rng.h. */
#include "lsbus.h"
#include "wmr_rng.h"

#define LS (inst->s.ls)
#define RX_BN(k) (2 * (k))
#define TX_BN(k) (2 * (k) + 1)
#define RX_CK(k) (2 * (k))
#define TX_CK(k) (2 * (k) + 1)
#define RNG ((WmrRng){LS.rng, &LS.spare, &LS.has_spare})

static const char *node_name(int k) {
    static const char *const names[16] = {"Node1", "Node2", "Node3", "Node4", "Node5", "Node6", "Node7", "Node8",
                                          "Node9", "Node10", "Node11", "Node12", "Node13", "Node14", "Node15", "Node16"};
    return k >= 0 && k < 16 ? names[k] : "Node?";
}

WmrStatus model_check(Instance *inst) {
    (void)inst;
    (void)wmr_rng_normal; /* the bus draws uniforms only */
    return WMR_OK;
}

void model_init(Instance *inst) {
    int k;
    memset(&LS, 0, sizeof LS);
    wmr_rng_seed(RNG, (int64_t)I(seed));
    for (k = 0; k < N_NODES; k++) LS.behavior[k] = B(discard_on_loss) ? 2 : 1;
    LS.t0 = inst->s.time;
    V(busy_time) = V(bus_load) = V(last_start) = V(last_end) = 0.0;
    I(frames_delivered) = I(frames_dropped) = I(frames_corrupted) = I(arbitration_lost) = 0;
    I(queue_overflow) = I(format_errors) = 0;
    I(last_id) = -1;
}

void model_outputs(Instance *inst) {
    double el = inst->s.time - LS.t0;
    V(bus_load) = el > 0.0 ? V(busy_time) / el : 0.0;
}

WmrStatus model_step(Instance *inst, double h) {
    (void)inst; (void)h;
    return WMR_OK;
}

static WmrStatus on_rx(Instance *inst, int node, const fmi3LsBusOperationHeader *op) {
    if (op->opCode == FMI3_LS_BUS_CAN_OP_CAN_TRANSMIT) {
        const fmi3LsBusCanOperationCanTransmit *t = (const fmi3LsBusCanOperationCanTransmit *)op;
        BusFrame *f;
        if (LS.qn[node] >= BUS_QCAP) {
            char msg[120];
            snprintf(msg, sizeof msg, "%s: queue full (%d frames), frame 0x%X refused", node_name(node), BUS_QCAP, t->id);
            ls_warn(inst, msg);
            I(queue_overflow)++;
            return WMR_OK;
        }
        f = &LS.q[node][(LS.qh[node] + LS.qn[node]) % BUS_QCAP];
        memset(f, 0, sizeof *f);
        f->id = t->id;
        f->ide = t->ide;
        f->rtr = t->rtr;
        f->len = (uint8_t)t->dataLength;
        memcpy(f->data, t->data, t->dataLength);
        LS.qn[node]++;
    } else if (op->opCode == FMI3_LS_BUS_CAN_OP_CONFIGURATION) {
        const fmi3LsBusCanOperationConfiguration *c = (const fmi3LsBusCanOperationConfiguration *)op;
        if (c->parameterType == FMI3_LS_BUS_CAN_CONFIG_PARAM_TYPE_ARBITRATION_LOST_BEHAVIOR)
            LS.behavior[node] = c->arbitrationLostBehavior;
        else if (c->parameterType == FMI3_LS_BUS_CAN_CONFIG_PARAM_TYPE_CAN_BAUDRATE && c->baudrate != (uint32_t)I(bit_rate)) {
            char msg[160];
            snprintf(msg, sizeof msg, "%s configured %u bit/s; the bus runs at bit_rate = %d bit/s", node_name(node),
                     c->baudrate, I(bit_rate));
            ls_warn(inst, msg);
        }
    }
    return WMR_OK;
}

/* the frame that completed goes out on every terminal whose Tx_Clock ticks now */
static WmrStatus complete(Instance *inst) {
    fmi3LsBusUtilBufferInfo bi;
    BusFrame f = LS.cur;
    int k, j, s = LS.cur_node, drop = wmr_rng_u01(RNG) < V(drop_rate), corrupt = 0;
    if (!drop && wmr_rng_u01(RNG) < V(corrupt_rate) && f.len > 0) {
        int bit = (int)(wmr_rng_u01(RNG) * 8.0 * f.len);
        f.data[bit / 8] ^= (uint8_t)(1u << (bit % 8));
        corrupt = 1;
    }
    for (k = 0; k < N_NODES; k++) {
        if (!inst->s.clk[TX_CK(k)]) continue;
        inst->s.clk_done[TX_CK(k)] = 1;
        ls_tx_open(inst, TX_BN(k), &bi);
        for (j = 0; j < LS.lost_n[k]; j++) FMI3_LS_BUS_CAN_CREATE_OP_ARBITRATION_LOST(&bi, LS.lost_id[k][j]);
        LS.lost_n[k] = 0;
        if (drop)
            FMI3_LS_BUS_CAN_CREATE_OP_BUS_ERROR(&bi, f.id, FMI3_LS_BUS_CAN_BUSERROR_PARAM_ERROR_CODE_CRC_ERROR,
                                                k == s ? FMI3_LS_BUS_CAN_BUSERROR_PARAM_ERROR_FLAG_SECONDARY_ERROR_FLAG
                                                       : FMI3_LS_BUS_CAN_BUSERROR_PARAM_ERROR_FLAG_PRIMARY_ERROR_FLAG,
                                                k == s ? FMI3_LS_BUS_TRUE : FMI3_LS_BUS_FALSE);
        else if (k == s)
            FMI3_LS_BUS_CAN_CREATE_OP_CONFIRM(&bi, f.id);
        else
            FMI3_LS_BUS_CAN_CREATE_OP_CAN_TRANSMIT(&bi, f.id, f.ide, f.rtr, f.len, f.data);
        if (ls_tx_close(inst, TX_BN(k), &bi, node_name(k)) != WMR_OK) return WMR_ERROR;
    }
    if (fabs(inst->s.time - LS.t_end) > 1e-9 * (1.0 + fabs(LS.t_end))) {
        char msg[160];
        snprintf(msg, sizeof msg, "frame 0x%X completed at t=%.9g, its end was announced for %.9g", f.id,
                 inst->s.time, LS.t_end);
        ls_warn(inst, msg);
    }
    if (drop) I(frames_dropped)++;
    else I(frames_delivered)++;
    I(frames_corrupted) += corrupt;
    V(busy_time) += LS.t_end - LS.t_start;
    I(last_id) = (int32_t)f.id;
    V(last_start) = LS.t_start;
    V(last_end) = LS.t_end;
    LS.busy = 0;
    return WMR_OK;
}

WmrStatus model_ls_event(Instance *inst) {
    int k, tick = 0;
    for (k = 0; k < N_NODES; k++)
        if (inst->s.clk[RX_CK(k)] && ls_rx_read(inst, RX_BN(k), TX_BN(k), k, node_name(k), on_rx, &I(format_errors)) != WMR_OK)
            return WMR_ERROR;
    for (k = 0; k < N_NODES; k++) tick |= inst->s.clk[TX_CK(k)] && !inst->s.clk_done[TX_CK(k)];
    if (tick && LS.busy) return complete(inst);
    return WMR_OK;
}

/* an idle bus starts the next frame: arbitration among the heads of the queues */
WmrStatus model_ls_end_event(Instance *inst, double *next_time, int *defined) {
    int k, win = -1;
    double now = inst->s.time;
    if (!LS.busy) {
        for (k = 0; k < N_NODES; k++)
            if (LS.qn[k] > 0 && (win < 0 || LS.q[k][LS.qh[k]].id < LS.q[win][LS.qh[win]].id)) win = k;
        if (win >= 0) {
            BusFrame *f = &LS.q[win][LS.qh[win]];
            LS.cur = *f;
            LS.cur_node = win;
            LS.qh[win] = (LS.qh[win] + 1) % BUS_QCAP;
            LS.qn[win]--;
            for (k = 0; k < N_NODES; k++) {
                if (k == win || LS.qn[k] == 0) continue;
                I(arbitration_lost)++;
                if (LS.behavior[k] == 2) {
                    if (LS.lost_n[k] < BUS_QCAP) LS.lost_id[k][LS.lost_n[k]++] = LS.q[k][LS.qh[k]].id;
                    LS.qh[k] = (LS.qh[k] + 1) % BUS_QCAP;
                    LS.qn[k]--;
                }
            }
            LS.busy = 1;
            LS.t_start = now;
            LS.t_end = now + (double)ls_can_frame_bits(LS.cur.rtr ? 0 : LS.cur.len, LS.cur.ide) / (double)I(bit_rate);
            for (k = 0; k < N_NODES; k++) {
                inst->s.clk_interval[TX_CK(k)] = LS.t_end - now;
                inst->s.clk_qualifier[TX_CK(k)] = LS_INTERVAL_CHANGED;
            }
        }
    }
    if (LS.busy) {
        *next_time = LS.t_end;
        *defined = 1;
    }
    model_outputs(inst);
    return WMR_OK;
}
