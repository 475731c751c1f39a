/* The state of an odometry CAN node (lsbus_odometry.h), per received message (WMR_ENC_01, WMR_ENC_23,
 * WMR_STEER) and the steering frames kept for pairing with the samples by sensor time. */
#ifndef WMR_LSBUS_ODOMETRY_STATE_H
#define WMR_LSBUS_ODOMETRY_STATE_H
#define LS_STEER_KEEP 16      /* accepted WMR_STEER frames kept (newest first overwrite the oldest) */
typedef struct {
    int64_t ticks[4];         /* raw Ticks of the last accepted frames, by wheel slot */
    int64_t last_t[3];        /* unwrapped SensorTime of the last accepted frame [10 us], by message */
    int64_t raw_ref[3];       /* its raw SensorTime */
    int32_t has_last[3];      /* accepted since the start or the last resync */
    int32_t seen[3], stale[3], pending[3];
    int32_t last_counter[3];
    int32_t rejected_run[3];  /* late/implausible frames in a row */
    double last_rx[3];        /* FMU time of the last accepted frame [s] */
    int32_t updates;          /* estimator updates (twist is defined from the second) */
    int32_t twist_counter;
    int64_t twist_sensor;     /* raw SensorTime of the last accepted encoder frame, for WMR_ODOM_TWIST */
    int64_t sample_raw;       /* raw SensorTime of the sample the estimator last took */
    int64_t steer_raw[LS_STEER_KEEP]; /* raw SensorTime of the kept WMR_STEER frames, oldest first */
    double steer_alpha[LS_STEER_KEEP]; /* their Alpha [rad] */
    int32_t steer_n;          /* frames kept */
} OdoCanState;
#define LS_MODEL_STATE OdoCanState
#endif
