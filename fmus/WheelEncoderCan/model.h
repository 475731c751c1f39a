/* WheelEncoderCan: the rolling counter of each message in the model's bus state. */
typedef struct {
    int32_t counter[3]; /* next rolling counter of WMR_ENC_01, WMR_ENC_23, WMR_STEER */
} EncCanState;
#define LS_MODEL_STATE EncCanState
