/* DiffDriveOdometryCan: z/zi as DiffDriveOdometry (encoder_odometry.h); the frame checks' state in ls. */
#define N_Z 11
#define N_ZI (2 * 2 + 1)
typedef struct {
    int64_t ticks[2];      /* raw Ticks0/Ticks1 of the last accepted frame */
    int64_t last_t;        /* unwrapped SensorTime of the last accepted frame [10 us] */
    int64_t raw_ref;       /* its raw SensorTime */
    int32_t has_last;      /* a frame was accepted since the start or the last resync */
    int32_t last_counter;
    int32_t rejected_run;  /* late/implausible frames in a row */
    int32_t updates;       /* estimator updates (twist is defined from the second) */
    double last_rx;        /* FMU time of the last accepted frame [s] */
    int32_t twist_counter;
    int64_t twist_sensor;  /* raw SensorTime of the last accepted frame, for WMR_ODOM_TWIST */
} OdoCanState;
#define LS_MODEL_STATE OdoCanState
