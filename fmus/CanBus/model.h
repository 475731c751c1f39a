/* CanBus: n = N_BIN / 2 terminals (Rx_Data, Tx_Data each; clocks Rx_Clock, Tx_Clock each, in that order). */
#define N_NODES (N_BIN / 2)
#define BUS_QCAP 32
typedef struct {
    uint32_t id;
    uint8_t ide, rtr, len, pad;
    uint8_t data[8];
} BusFrame;
typedef struct {
    BusFrame q[N_NODES][BUS_QCAP]; /* per-node FIFO of frames waiting for the bus */
    int32_t qh[N_NODES], qn[N_NODES];
    int32_t behavior[N_NODES];     /* 1 BUFFER_AND_RETRANSMIT, 2 DISCARD_AND_NOTIFY */
    int32_t lost_n[N_NODES];
    uint32_t lost_id[N_NODES][BUS_QCAP]; /* Arbitration Lost notices waiting for the node's next Tx tick */
    int32_t busy, cur_node;
    BusFrame cur;
    double t_start, t_end, t0;
    int64_t rng[4];
    double spare;
    int64_t has_spare;
} BusState;
#define LS_MODEL_STATE BusState
