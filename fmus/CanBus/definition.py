"""CanBus: an FMI-LS-BUS CAN bus-simulation FMU for n nodes (FMI 3, native only; docs/lsbus_fmus.md).

``make(n)`` gives the definition for n terminals Node1..Node<n> (the catalog's CanBus has N_NODES); the
C model takes n from the number of terminals, so another n is only another definition."""

from wmr_fmu.fmi.definition import (Definition, NativeOnlyAdapter, Variable, can_terminal, int_output,
                                    int_parameter, output, parameter)

N_NODES = 4


def make(n=N_NODES, name="CanBus"):
    if not 2 <= int(n) <= 16:
        raise ValueError(f"CanBus: n must be 2..16 nodes, got {n!r}")
    terminals = []
    for k in range(1, int(n) + 1):
        terminals += can_terminal(f"Node{k}", tx="countdown")
        terminals.append(Variable(f"Node{k}.BusNotifications", "output", type="Boolean", variability="constant",
                                  initial="exact", start=True,
                                  description=f"Node{k}: the bus sends Confirm, Arbitration Lost and Bus Error "
                                              "operations (FMI-LS-BUS CAN BusNotifications)"))
    return Definition(
        name=name,
        description=f"Classic CAN bus simulation for {n} nodes (FMI-LS-BUS 1.0.0 CAN Low-Cut, bus-simulation FMU): "
                    "arbitration by identifier, worst-case bit-stuffed frame times at bit_rate, Confirm to the "
                    "sender, Arbitration Lost (DISCARD_AND_NOTIFY), bus load, seeded drop and corruption injection",
        variables=[
            int_parameter("bit_rate", 500000, "bit rate [bit/s]", min=1000, max=1000000),
            parameter("drop_rate", 0.0, "1", "probability that a frame is destroyed on the bus (Bus Error to every "
                      "node, not retransmitted)", min=0.0, max=1.0),
            parameter("corrupt_rate", 0.0, "1", "probability that a frame is delivered with one payload bit flipped "
                      "(the receivers' checksum sees it)", min=0.0, max=1.0),
            int_parameter("seed", 0, "error-injection generator seed (same seed, same errors)", min=0),
            Variable("discard_on_loss", "parameter", type="Boolean", start=False,
                     description="default arbitration lost behavior: false BUFFER_AND_RETRANSMIT, true "
                                 "DISCARD_AND_NOTIFY (a node may change its own with a Configuration operation)"),
            *terminals,
            output("bus_load", "1", "busy time of completed frames over the elapsed time"),
            output("busy_time", "s", "bus time of the completed frames"),
            int_output("frames_delivered", "frames delivered to the receivers (Confirm to the sender)"),
            int_output("frames_dropped", "frames destroyed by drop_rate (Bus Error to every node)"),
            int_output("frames_corrupted", "frames delivered with a flipped bit by corrupt_rate"),
            int_output("arbitration_lost", "frames that lost an arbitration round"),
            int_output("queue_overflow", "frames refused because a node's queue was full"),
            int_output("format_errors", "invalid operations received (answered with Format Error)"),
            int_output("last_id", "identifier of the last frame that completed"),
            output("last_start", "s", "start time of the last frame that completed"),
            output("last_end", "s", "end time of the last frame that completed"),
        ],
        adapter=NativeOnlyAdapter,
        stop_time=1.0,
        step_size=0.001,
    )


DEFINITION = make()
