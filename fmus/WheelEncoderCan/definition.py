"""WheelEncoderCan: wheel angles in, the project's WMR_ENC_01 (and WMR_ENC_23) CAN frames out over an
FMI-LS-BUS CAN Low-Cut terminal, with ``steer`` also the steering angle as WMR_STEER (FMI 3, native only;
can_bridge/dbc/wmr.dbc, docs/lsbus_fmus.md)."""

from wmr_fmu.fmi.definition import (Definition, NativeOnlyAdapter, Variable, can_terminal, input_, int_output,
                                    int_parameter)

CYCLE = 0.01  # [s] GenMsgCycleTime of WMR_ENC_01/WMR_ENC_23 in wmr.dbc


def make(tx_clock="constant", name="WheelEncoderCan"):
    """The definition with Can.Tx_Clock of kind tx_clock: "constant" (the catalog's: intervalDecimal 10 ms, first
    frame at the start) or "countdown" (the FMU announces every tick, first frame 10 ms after the start: for
    importers that schedule only countdown clocks; wmr_fmu.fmi.definition.can_terminal)."""
    return Definition(
        name=name,
        description="Wheel encoders on CAN (FMI-LS-BUS 1.0.0 CAN Low-Cut): counts floor(cpr theta/2 pi) of 1 to 4 "
                    "wheels sent as WMR_ENC_01/WMR_ENC_23 frames (rolling counter, CRC-8/SAE-J1850, SensorTime) "
                    "each DBC cycle (10 ms, the time-based Tx_Clock); with steer also the steering angle as WMR_STEER",
        variables=[
            int_parameter("n_wheels", 2, "wheels sent, wheel i as Ticks<i>: 1 or 2 (WMR_ENC_01), 3 or 4 (WMR_ENC_01 "
                          "and WMR_ENC_23); unused slots send 0", min=1, max=4),
            int_parameter("cpr", 1024, "encoder counts per wheel revolution", min=1),
            input_("theta_0", 0.0, "rad", "angle of wheel 0 (differential drive: left)"),
            input_("theta_1", 0.0, "rad", "angle of wheel 1 (differential drive: right)"),
            input_("theta_2", 0.0, "rad", "angle of wheel 2 (n_wheels >= 3)"),
            input_("theta_3", 0.0, "rad", "angle of wheel 3 (n_wheels = 4)"),
            *can_terminal("Can", tx=tx_clock, tx_interval=CYCLE,
                          tx_depends=("theta_0", "theta_1", "theta_2", "theta_3", "alpha")),
            int_output("frames_sent", "CAN Transmit operations written to Can.Tx_Data"),
            int_output("confirmed", "Confirm operations received (frames the bus delivered)"),
            int_output("arbitration_lost", "Arbitration Lost operations received"),
            int_output("bus_errors", "Bus Error operations received"),
            int_output("format_errors", "invalid operations received (answered with Format Error)"),
            # after the original variables, so their value references stay
            Variable("steer", "parameter", type="Boolean", start=False,
                     description="also send the steering angle alpha as WMR_STEER (id 260, Alpha 0.0001 rad) "
                                 "each cycle"),
            input_("alpha", 0.0, "rad", "measured steering angle (steer), in [-3.2768, 3.2767]"),
        ],
        adapter=NativeOnlyAdapter,
        stop_time=1.0,
        step_size=CYCLE,
    )


DEFINITION = make()
