"""DiffDriveOdometryCan: the DiffDriveOdometry estimator fed by WMR_ENC_01 frames from an FMI-LS-BUS CAN
Low-Cut terminal, with the bridge's frame checks; pose out as outputs and WMR_ODOM_POSE/WMR_ODOM_TWIST frames
(FMI 3, native only; docs/lsbus_fmus.md)."""

from wmr_fmu.fmi.adapters import odometry_outputs
from wmr_fmu.fmi.definition import (Definition, NativeOnlyAdapter, Variable, can_terminal, int_output,
                                    int_parameter, integrator_parameter, output, parameter, pose_parameters)

ENC_CYCLE = 0.01   # [s] GenMsgCycleTime of WMR_ENC_01 (wmr.dbc)
POSE_CYCLE = 0.02  # [s] GenMsgCycleTime of WMR_ODOM_POSE / WMR_ODOM_TWIST


def counters():
    """The frame counters of the odometry CAN nodes (the names of can_bridge.bridge.Counters)."""
    return [
        int_output("frames_rx", "CAN Transmit operations received"),
        int_output("accepted", "encoder frames accepted"),
        int_output("unknown_id", "frames of other ids or remote frames (ignored)"),
        int_output("bad_length", "encoder frames of a length other than 8"),
        int_output("bad_checksum", "encoder frames whose CRC-8 is wrong"),
        int_output("duplicate", "frames repeating the last counter at the same sensor time"),
        int_output("late", "frames whose sensor time is not newer than the last accepted one"),
        int_output("counter_gap", "frames missed according to the sensor-time steps and the DBC cycle"),
        int_output("implausible", "frames the plausibility gate rejected (time step or tick increment)"),
        int_output("clock_resync", "resynchronisations after resync_frames rejected frames in a row"),
        int_output("stale", "transitions into the stale state (no accepted frame for timeout)"),
        Variable("is_stale", "output", type="Boolean", description="no accepted frame for more than timeout"),
        int_output("bus_errors", "Bus Error operations received"),
        int_output("format_errors", "invalid operations received (answered with Format Error)"),
        int_output("frames_tx", "CAN Transmit operations written to Can.Tx_Data"),
    ]


def gate_parameters():
    return [
        parameter("max_speed", 200.0, "rad/s", "largest plausible wheel speed (tick gate)", gt=0.0),
        parameter("tick_margin", 2.0, "1", "counts allowed above the speed bound", ge=0.0),
        parameter("max_time_step", 50.0, "1", "largest plausible sensor-time step [DBC cycles]", gt=0.0),
        int_parameter("resync_frames", 3, "rejected frames in a row after which the node resynchronises", min=1),
        parameter("timeout", 0.1, "s", "no accepted frame for longer: stale", gt=0.0),
    ]


DEFINITION = Definition(
    name="DiffDriveOdometryCan",
    description="Differential-drive odometry CAN node (FMI-LS-BUS 1.0.0 CAN Low-Cut): WMR_ENC_01 frames in "
                "(CRC, counter, plausibility and stale checks of can_bridge), the estimator of DiffDriveOdometry "
                "(docs/models.md §4), pose outputs and WMR_ODOM_POSE/WMR_ODOM_TWIST frames out every 20 ms",
    variables=[
        parameter("r", 0.05, "m", "wheel radius", gt=0.0),
        parameter("L", 0.3, "m", "wheel separation", gt=0.0),
        int_parameter("cpr", 1024, "encoder counts per wheel revolution", gt=0),
        int_parameter("bits", 16, "encoder counter width (2..16: the Ticks signals are 16 bits)", min=2, max=16),
        parameter("k", 1e-4, "m", "odometry error growth: variance per metre travelled", ge=0.0),
        *pose_parameters(),
        integrator_parameter(),
        *gate_parameters(),
        *can_terminal("Can", tx="constant", tx_interval=POSE_CYCLE),
        *odometry_outputs(),
        output("distance_L", "m", "left wheel travel, from the cumulative counts"),
        output("distance_R", "m", "right wheel travel, from the cumulative counts"),
        *counters(),
    ],
    adapter=NativeOnlyAdapter,
    stop_time=1.0,
    step_size=ENC_CYCLE,
)
