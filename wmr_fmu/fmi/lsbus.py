"""Definitions shared by the FMI-LS-BUS CAN odometry nodes (``fmus/<Drive>OdometryCan``; FMI 3, native only).

``odometry_can(name, drive, description, drive_parameters, wheels, steer=False)`` gives the Definition of
the node of a drive whose ``<Drive>Odometry`` FMU has the same parameters: the estimator's parameters, the
gate of ``can_bridge.bridge``, one CAN terminal ``Can`` (20 ms time-based Tx_Clock for WMR_ODOM_POSE/TWIST),
the odometry outputs, the wheel travels and the frame counters; with ``steer`` the WMR_STEER steering angle
(output ``alpha``) and the ``waiting_aux`` counter (docs/lsbus_fmus.md)."""

from __future__ import annotations

from .adapters import odometry_outputs
from .definition import (Definition, NativeOnlyAdapter, Variable, can_terminal, int_output, int_parameter,
                         integrator_parameter, output, parameter, pose_parameters)

ENC_CYCLE = 0.01   # [s] GenMsgCycleTime of WMR_ENC_01/_23 (wmr.dbc)
POSE_CYCLE = 0.02  # [s] GenMsgCycleTime of WMR_ODOM_POSE / WMR_ODOM_TWIST


def counters(what="encoder"):
    """The frame counters of the odometry CAN nodes (the names of can_bridge.bridge.Counters); ``what``: the
    messages checked, in words."""
    return [
        int_output("frames_rx", "CAN Transmit operations received"),
        int_output("accepted", f"{what} frames accepted"),
        int_output("unknown_id", "frames of other ids or remote frames (ignored)"),
        int_output("bad_length", f"{what} frames of a length other than 8"),
        int_output("bad_checksum", f"{what} frames whose CRC-8 is wrong"),
        int_output("duplicate", "frames repeating the last counter at the same sensor time"),
        int_output("late", "frames whose sensor time is not newer than the last accepted one"),
        int_output("counter_gap", "frames missed according to the sensor-time steps and the DBC cycle"),
        int_output("implausible", "frames the plausibility gate rejected (time step or tick increment)"),
        int_output("clock_resync", "resynchronisations after resync_frames rejected frames in a row"),
        int_output("incomplete", "sensor times whose encoder frames never all arrived"),
        int_output("stale", f"transitions of an {what} message into the stale state"),
        Variable("is_stale", "output", type="Boolean", description=f"an {what} message has no accepted frame "
                 "for more than timeout"),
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


def encoder_messages(n_wheels):
    """The encoder messages carrying wheels 0..n_wheels-1 (wheel i: signal Ticks<i>), in words."""
    if n_wheels not in (1, 2, 3, 4):
        raise ValueError(f"an odometry CAN node takes 1 to 4 wheels, got {n_wheels}")
    used = ", ".join(f"Ticks{i}" for i in range(n_wheels))
    return f"WMR_ENC_01 ({used})" if n_wheels <= 2 else f"WMR_ENC_01 and WMR_ENC_23 ({used})"


def steer_variables():
    """The steering angle of a steered node: its output and the counter of samples taken before it."""
    return [
        output("alpha", "rad", "steering angle of the newest accepted WMR_STEER frame (Alpha)"),
        int_output("waiting_aux", "samples that found no steering angle yet (the estimator started later)"),
    ]


def odometry_can(name, drive, description, drive_parameters, wheels, lateral=False, steer=False,
                 tx_clock="constant"):
    """The Definition of the odometry CAN node ``name`` of ``drive``; ``wheels``: names of wheels 0.. (1 to 4,
    wheel i in signal Ticks<i>); ``steer``: the estimator takes the measured steering angle (WMR_STEER);
    ``tx_clock``: kind of Can.Tx_Clock, "constant" or "countdown" (definition.can_terminal)."""
    msgs = encoder_messages(len(wheels)) + (" and WMR_STEER (Alpha)" if steer else "")
    return Definition(**rx_feedthrough(dict(
        name=name,
        description=f"{drive} odometry CAN node (FMI-LS-BUS 1.0.0 CAN Low-Cut): {msgs} in (the CRC, counter, "
                    f"plausibility and stale checks of can_bridge), the estimator of {drive}Odometry "
                    f"({description}), pose outputs and WMR_ODOM_POSE/WMR_ODOM_TWIST frames out every 20 ms",
        variables=[
            *drive_parameters,
            int_parameter("cpr", 1024, "encoder counts per wheel revolution", gt=0),
            int_parameter("bits", 16, "encoder counter width (2..16: the Ticks signals are 16 bits)", min=2, max=16),
            parameter("k", 1e-4, "m", "odometry error growth: variance per metre travelled", ge=0.0),
            *pose_parameters(),
            integrator_parameter(),
            *gate_parameters(),
            *can_terminal("Can", tx=tx_clock, tx_interval=POSE_CYCLE),
            *odometry_outputs(lateral=lateral),
            *[output(f"distance_{i}", "m", f"travel of wheel {i} ({w}), from the cumulative counts")
              for i, w in enumerate(wheels)],
            *counters("encoder or steering" if steer else "encoder"),
            *(steer_variables() if steer else []),
        ],
        adapter=NativeOnlyAdapter,
        stop_time=1.0,
        step_size=ENC_CYCLE,
    )))


def rx_feedthrough(kw, rx="Can.Rx_Data"):
    """Definition keywords with every output (Tx_Data included, clocks not) depending on ``rx``: in Event
    Mode the operations set there change them at once (ModelStructure dependencies)."""
    for v in kw["variables"]:
        if v.causality == "output" and v.type != "Clock" and v.variability != "constant":
            v.depends = tuple(dict.fromkeys((*v.depends, rx)))
    return kw
