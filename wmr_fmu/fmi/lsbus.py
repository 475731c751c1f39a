"""Definitions shared by the FMI-LS-BUS CAN odometry nodes (``fmus/<Drive>OdometryCan``; FMI 3, native only).

``odometry_can(name, drive, description, drive_parameters, wheels)`` gives the Definition of the node of a
drive whose ``<Drive>Odometry`` FMU has the same parameters: the estimator's parameters, the gate of
``can_bridge.bridge``, one CAN terminal ``Can`` (20 ms time-based Tx_Clock for WMR_ODOM_POSE/TWIST), the
odometry outputs, the wheel travels and the frame counters (docs/lsbus_fmus.md)."""

from __future__ import annotations

from .adapters import odometry_outputs
from .definition import (Definition, NativeOnlyAdapter, Variable, can_terminal, int_output, int_parameter,
                         integrator_parameter, output, parameter, pose_parameters)

ENC_CYCLE = 0.01   # [s] GenMsgCycleTime of WMR_ENC_01/_23 (wmr.dbc)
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
        int_output("incomplete", "sensor times whose encoder frames never all arrived"),
        int_output("stale", "transitions of an encoder message into the stale state"),
        Variable("is_stale", "output", type="Boolean", description="an encoder message has no accepted frame "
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


def odometry_can(name, drive, description, drive_parameters, wheels, lateral=False, tx_clock="constant"):
    """The Definition of the odometry CAN node ``name`` of ``drive``; ``wheels``: names of wheels 0.. (2 or 4);
    ``tx_clock``: kind of Can.Tx_Clock, "constant" or "countdown" (definition.can_terminal)."""
    msgs = "WMR_ENC_01" if len(wheels) == 2 else "WMR_ENC_01 and WMR_ENC_23"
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
            *counters(),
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
