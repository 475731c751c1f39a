/* The state of an odometry CAN node (lsbus_odometry.h), per encoder message (WMR_ENC_01, WMR_ENC_23):
 * included by the node's model.h after it defines N_WHEELS_STATE (2 or 4). */
#ifndef WMR_LSBUS_ODOMETRY_STATE_H
#define WMR_LSBUS_ODOMETRY_STATE_H
typedef struct {
    int64_t ticks[4];         /* raw Ticks of the last accepted frames, by wheel */
    int64_t last_t[2];        /* unwrapped SensorTime of the last accepted frame [10 us], by message */
    int64_t raw_ref[2];       /* its raw SensorTime */
    int32_t has_last[2];      /* accepted since the start or the last resync */
    int32_t seen[2], stale[2], pending[2];
    int32_t last_counter[2];
    int32_t rejected_run[2];  /* late/implausible frames in a row */
    double last_rx[2];        /* FMU time of the last accepted frame [s] */
    int32_t updates;          /* estimator updates (twist is defined from the second) */
    int32_t twist_counter;
    int64_t twist_sensor;     /* raw SensorTime of the last accepted frame, for WMR_ODOM_TWIST */
} OdoCanState;
#define LS_MODEL_STATE OdoCanState
#endif
