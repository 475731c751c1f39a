/* MotorCommandCan: per message (CMD_01, CMD_23) the last counter, its time and whether one was accepted. */
typedef struct {
    int32_t seen[2], last_counter[2], stale[2];
    double last_rx[2];
} MotorCanState;
#define LS_MODEL_STATE MotorCanState
