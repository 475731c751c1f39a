"""MotorCommandCan: WMR_MOTOR_CMD_01/_23 CAN frames in (FMI-LS-BUS CAN Low-Cut terminal), wheel-speed or
voltage set-points out, so a closed loop can run over CAN (FMI 3, native only; docs/lsbus_fmus.md)."""

from wmr_fmu.fmi.definition import (Definition, NativeOnlyAdapter, Variable, can_terminal, int_output,
                                    int_parameter, output, parameter)
from wmr_fmu.fmi.lsbus import rx_feedthrough

CYCLE = 0.01  # [s] GenMsgCycleTime of WMR_MOTOR_CMD_01/_23 (wmr.dbc)

DEFINITION = Definition(**rx_feedthrough(dict(
    name="MotorCommandCan",
    description="Motor-command CAN node (FMI-LS-BUS 1.0.0 CAN Low-Cut): WMR_MOTOR_CMD_01 (wheels 0, 1) and "
                "WMR_MOTOR_CMD_23 (wheels 2, 3) in, checked (length, CRC-8, rolling counter, Mode), the set-points "
                "out: wheel speed w_i (Mode 0) or armature voltage u_i (Mode 1); zero when stale",
    variables=[
        int_parameter("n_wheels", 2, "wheels commanded: 2 (WMR_MOTOR_CMD_01) or 4 (+ WMR_MOTOR_CMD_23)", min=2, max=4),
        parameter("timeout", 0.1, "s", "no accepted command of a message for longer: its set-points go to 0", gt=0.0),
        *can_terminal("Can", tx="constant", tx_interval=CYCLE),
        *[output(f"w_{i}", "rad/s", f"wheel-speed set-point of wheel {i} (Mode 0; else 0)") for i in range(4)],
        *[output(f"u_{i}", "V", f"voltage set-point of wheel {i} (Mode 1; else 0)") for i in range(4)],
        int_output("mode_01", "Mode of the last accepted WMR_MOTOR_CMD_01 (0 wheel speed, 1 voltage, -1 none)"),
        int_output("mode_23", "Mode of the last accepted WMR_MOTOR_CMD_23 (-1 none)"),
        int_output("frames_rx", "CAN Transmit operations received"),
        int_output("accepted", "command frames accepted"),
        int_output("unknown_id", "frames of other ids or remote frames (ignored)"),
        int_output("bad_length", "command frames of a length other than 8"),
        int_output("bad_checksum", "command frames whose CRC-8 is wrong"),
        int_output("counter_gap", "frames missed according to the rolling counter"),
        int_output("counter_stuck", "frames repeating the last rolling counter (dropped)"),
        int_output("implausible", "frames with an unknown Mode"),
        int_output("stale", "transitions of a message into the stale state"),
        Variable("is_stale", "output", type="Boolean", description="a commanded message is stale (set-points 0)"),
        int_output("bus_errors", "Bus Error operations received"),
        int_output("format_errors", "invalid operations received (answered with Format Error)"),
    ],
    adapter=NativeOnlyAdapter,
    stop_time=1.0,
    step_size=CYCLE,
)))
