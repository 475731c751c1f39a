"""Backend-neutral FMU definitions: the variables of an FMU and an adapter that runs it.

A definition (one module per FMU in ``fmus/<Name>/definition.py``) declares its
variables and an adapter class. The adapter knows nothing about FMI libraries:
the pythonfmu/pythonfmu3 slaves, a native backend and a pure-Python
co-simulation component all drive it the same way::

    a = Adapter(); a.setup(params)           # ValueError names the parameter
    y = a.outputs(inputs)                    # outputs at the current time
    y = a.do_step(t, h, inputs)              # advance by h with inputs held
    s = a.get_state(); a.set_state(s); a.reset()

Values are plain Python floats/ints; enumerations are passed as their item
names (str). This module imports only the standard library and numpy: it is
copied into every FMU.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass, field

# SI base-unit exponents (FMI BaseUnit attributes) of every unit the catalog uses
UNITS = {
    "1": {},
    "s": {"s": 1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "m2": {"m": 2},
    "rad2": {"rad": 2},
    "m.rad": {"m": 1, "rad": 1},
    "1/m": {"m": -1},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m.s": {"kg": 1, "m": 2, "s": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.s/m": {"kg": 1, "s": -1},
    "A": {"A": 1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "V/rad": {"kg": 1, "m": 2, "s": -3, "A": -1, "rad": -1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "H": {"kg": 1, "m": 2, "s": -2, "A": -2},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "V.s/rad": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1},
    "V/(rad/s)": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1},
    "V.s/rad2": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -2},
    "rad2/s": {"rad": 2, "s": -1},
}
UNITS["rad2/s3"] = {"rad": 2, "s": -3}  # a gyro's bias random-walk PSD (DiffDriveGyroOdometry)
UNITS["rad2/s2"] = {"rad": 2, "s": -2}  # the variance of a gyro bias

CAUSALITIES = ("parameter", "input", "output", "local")
TYPES = ("Real", "Integer", "Boolean", "Enumeration")
# a raw wheel-encoder counter (docs/fmus_counters.md): FMI 3 UInt64; FMI 2 Integer, or Real with wide_counters
TYPES = TYPES + ("UInt64",)
COUNTER_FMI2_TYPES = ("Integer", "Real")
WIDE_COUNTER_LIMIT = 2 ** 53  # |n| below it: an FMI 2 Real carries the count exactly
LSBUS_TYPES = ("Binary", "Clock")  # FMI 3 native only (FMI-LS-BUS terminals): see _declare_lsbus
TYPES = TYPES + LSBUS_TYPES
CLOCK_KINDS = ("constant", "fixed", "tunable", "changing", "countdown", "triggered")
CAN_MIME = "application/org.fmi-standard.fmi-ls-bus.can"

INTEGRATOR = ("euler", "rk2", "exact")


@dataclass
class Variable:
    """One FMU variable. ``start`` is required for parameters and inputs.

    For an Enumeration, ``items`` are the item names (values 1, 2, ...),
    ``enum_type`` names the declared type and ``start`` is an item name.
    ``depends`` lists the inputs an output depends on directly (feedthrough);
    ``init_depends`` the parameters/inputs it depends on at initialisation
    (default: every parameter plus ``depends``).

    Bounds of a parameter are declared here once (docs/constraints.md): ``gt``/``ge``
    (> / >=) and ``lt``/``le`` (< / <=) for a Real or an Integer, ``finite`` (default
    True for a Real), ``min``/``max`` the inclusive FMI bounds (``min=`` alone means
    ``ge=``). From them come the modelDescription ``min``/``max`` (an open bound is
    written as its value: ``gt=0`` gives ``min="0"``), the Python FMU's refusal
    (``check``) and the native FMU's (``wmr_fmu.native.build``), with one message.
    """

    name: str
    causality: str
    type: str = "Real"
    unit: str | None = None
    description: str = ""
    start: object = None
    min: float | None = None
    max: float | None = None
    variability: str | None = None
    initial: str | None = None
    items: tuple[str, ...] = ()
    enum_type: str | None = None
    depends: tuple[str, ...] = ()
    init_depends: tuple[str, ...] | None = None
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    finite: bool | None = None
    fmi2_type: str | None = None
    mime_type: str | None = None          # Binary: MIME type (FMI-LS-BUS: CAN_MIME; version=...)
    max_size: int | None = None           # Binary: maxSize [bytes]
    clocks: tuple[str, ...] = ()          # Binary: names of the Clock variables that clock it
    interval_variability: str | None = None  # Clock: one of CLOCK_KINDS
    interval: float | None = None         # Clock: intervalDecimal [s] (constant/fixed/tunable)
    shift: float | None = None            # Clock: shiftDecimal [s]
    cycle: float | None = None            # Clock (countdown Tx_Clock of a node): the FMU's own send period [s];
    #                                       announced with fmi3GetIntervalDecimal, not in the modelDescription
    width: str | None = None

    def __post_init__(self):
        if self.type in LSBUS_TYPES:
            self._declare_lsbus()
            return
        if self.causality not in CAUSALITIES:
            raise ValueError(f"variable {self.name}: causality must be one of {CAUSALITIES}, got {self.causality!r}")
        if self.type not in TYPES:
            raise ValueError(f"variable {self.name}: type must be one of {TYPES}, got {self.type!r}")
        if self.type == "Real" and self.unit is None:
            raise ValueError(f"variable {self.name}: a Real needs a unit")
        if self.unit is not None and self.unit not in UNITS:
            raise ValueError(f"variable {self.name}: unit {self.unit!r} is not in wmr_fmu.fmi.definition.UNITS")
        if not self.description:
            raise ValueError(f"variable {self.name}: a description is required")
        if self.type == "Enumeration" and (not self.items or not self.enum_type):
            raise ValueError(f"variable {self.name}: an Enumeration needs items and enum_type")
        if self.causality in ("parameter", "input") and self.start is None:
            raise ValueError(f"variable {self.name}: a {self.causality} needs a start value")
        if self.variability is None:
            if self.causality == "parameter":
                self.variability = "fixed"
            elif self.type == "Real":
                self.variability = "continuous"
            else:
                self.variability = "discrete"
        if self.initial is None:
            self.initial = {"parameter": "exact", "input": None, "output": "calculated", "local": "calculated"}[self.causality]
        self._declare_counter()
        self._declare_bounds()

    def _declare_counter(self):
        """A UInt64 counter's FMI 2 type: Integer (default, 32 bits) or Real (wide_counters)."""
        if self.type != "UInt64":
            if self.fmi2_type is not None or self.width is not None:
                raise ValueError(f"variable {self.name}: fmi2_type/width are for a UInt64 counter, not a {self.type}")
            return
        self.fmi2_type = self.fmi2_type or "Integer"
        if self.causality == "output" and self.width is None:
            raise ValueError(f"variable {self.name}: a counter output needs width= (its bits parameter)")
        if self.fmi2_type not in COUNTER_FMI2_TYPES:
            raise ValueError(f"variable {self.name}: fmi2_type must be one of {COUNTER_FMI2_TYPES}, "
                             f"got {self.fmi2_type!r}")

    # --- declared bounds ----------------------------------------------------
    def _declare_bounds(self):
        given = {k: getattr(self, k) for k in ("gt", "ge", "lt", "le", "min", "max") if getattr(self, k) is not None}
        if self.type not in ("Real", "Integer"):
            if given or self.finite:
                raise ValueError(f"variable {self.name}: a {self.type} takes no bounds, got {sorted(given)}")
            return
        if self.type == "Real":
            self.finite = True if self.finite is None else bool(self.finite)
            num = (int, float)
        else:
            if self.finite is not None:
                raise ValueError(f"variable {self.name}: an Integer is always finite, finite= is for a Real")
            num = (int,)
        for k, x in given.items():
            if isinstance(x, bool) or not isinstance(x, num) or not math.isfinite(x):
                raise ValueError(f"variable {self.name}: bound {k}={x!r} must be a finite "
                                 f"{'number' if self.type == 'Real' else 'integer'}")
            if self.type == "Real":
                setattr(self, k, float(x))
        for open_, closed, fmi in (("gt", "ge", "min"), ("lt", "le", "max")):
            o, c, m = getattr(self, open_), getattr(self, closed), getattr(self, fmi)
            if o is not None and c is not None:
                raise ValueError(f"variable {self.name}: give {open_}= or {closed}=, not both")
            if c is None and o is None and m is not None:
                c = m
                setattr(self, closed, m)
            step = 0 if self.type == "Real" else (1 if open_ == "gt" else -1)
            emitted = c if o is None else o + step
            if m is not None and emitted != m:
                raise ValueError(f"variable {self.name}: {fmi}={m!r} contradicts "
                                 f"{open_ if o is not None else closed}={o if o is not None else c!r}")
            setattr(self, fmi, emitted)
        if self.min is not None and self.max is not None and not self.inside((self.min + self.max) / 2):
            raise ValueError(f"variable {self.name}: the declared bounds leave no value ({self.bound_text()})")
        if self.start is not None and self.causality == "parameter":
            try:
                self.check(self.start)
            except ValueError as e:
                raise ValueError(f"variable {self.name}: the start value breaks the declared bounds: {e}") from None

    # --- FMI-LS-BUS: Binary and Clock variables (FMI 3, native backend only) ---------
    def _declare_lsbus(self):
        """Checks of a Binary (clocked bus data) or Clock variable; no unit, no bounds."""
        if self.causality not in ("input", "output"):
            raise ValueError(f"variable {self.name}: a {self.type} must be an input or an output")
        if self.unit is not None or any(getattr(self, k) is not None for k in ("gt", "ge", "lt", "le", "min", "max")):
            raise ValueError(f"variable {self.name}: a {self.type} takes no unit and no bounds")
        if not self.description:
            raise ValueError(f"variable {self.name}: a description is required")
        self.variability = self.variability or "discrete"
        if self.type == "Binary":
            if not self.max_size or self.max_size <= 0:
                raise ValueError(f"variable {self.name}: a Binary needs max_size > 0 [bytes]")
            if self.causality == "input" and self.start is None:
                self.start = b""
            if self.start is not None and len(bytes(self.start)) > self.max_size:
                raise ValueError(f"variable {self.name}: start is longer than max_size={self.max_size}")
            if self.initial is None:
                self.initial = "exact" if self.causality == "input" else "calculated"
            if self.interval_variability is not None:
                raise ValueError(f"variable {self.name}: interval_variability is for a Clock")
            return
        if self.interval_variability not in CLOCK_KINDS:
            raise ValueError(f"variable {self.name}: a Clock needs interval_variability in {CLOCK_KINDS}, "
                             f"got {self.interval_variability!r}")
        if self.causality == "output" and self.interval_variability != "triggered":
            raise ValueError(f"variable {self.name}: an output Clock must be triggered (FMI 3: time-based "
                             f"clocks are inputs)")
        if self.interval_variability in ("constant", "fixed", "tunable"):
            if self.interval is None or not (math.isfinite(self.interval) and self.interval > 0):
                raise ValueError(f"variable {self.name}: a {self.interval_variability} Clock needs interval > 0 [s], "
                                 f"got {self.interval!r}")
        elif self.interval is not None:
            raise ValueError(f"variable {self.name}: a {self.interval_variability} Clock takes no interval")
        if self.cycle is not None and not (self.interval_variability == "countdown" and self.causality == "input"
                                           and math.isfinite(self.cycle) and self.cycle > 0):
            raise ValueError(f"variable {self.name}: cycle is the period > 0 [s] of a countdown input Clock, got "
                             f"{self.cycle!r} on a {self.interval_variability} {self.causality} Clock")
        if self.start is not None or self.clocks or self.mime_type or self.max_size:
            raise ValueError(f"variable {self.name}: a Clock takes no start, clocks, mime_type or max_size")
        self.initial = None

    def inside(self, x):
        """Whether x satisfies the declared gt/ge/lt/le (not the finite flag)."""
        return ((self.gt is None or x > self.gt) and (self.ge is None or x >= self.ge)
                and (self.lt is None or x < self.lt) and (self.le is None or x <= self.le))

    def bound_text(self):
        """What the refusal says a value must be: '> 0', '>= 0', 'in (0.0, 1.0]', 'in 1..inf'.

        A lone zero lower bound reads as _checks.positive/nonnegative, other Real bounds as
        _checks.in_range, Integer ones as _checks.integer (an Integer lone gt as '> n')."""
        if self.type == "Enumeration":
            return "one of " + ", ".join(f"{k + 1}={n}" for k, n in enumerate(self.items))
        upper = self.lt is None and self.le is None
        if self.type == "Integer":
            if self.gt is not None and upper:
                return f"> {self.gt}"
            return f"in {self.min if self.min is not None else '-inf'}..{self.max if self.max is not None else 'inf'}"
        if upper and self.gt is not None and self.gt == 0:
            return "> 0"
        if upper and self.ge is not None and self.ge == 0:
            return ">= 0"
        lo = self.gt if self.gt is not None else self.ge
        hi = self.lt if self.lt is not None else self.le
        return (f"in {'(' if self.gt is not None else '['}{float(-math.inf if lo is None else lo)}, "
                f"{float(math.inf if hi is None else hi)}{')' if self.lt is not None else ']'}")

    def check(self, value):
        """Refuse (ValueError naming the variable) a value outside the declared bounds."""
        if self.type == "Real":
            x = float(value)
            if self.finite and not math.isfinite(x):
                raise ValueError(f"{self.name} must be finite, got {value!r}")
        elif self.type == "Integer":
            x = int(value)
        else:
            return
        if not self.inside(x):
            raise ValueError(f"{self.name} must be {self.bound_text()}, got {value!r}")

    def to_value(self, raw):
        """FMI value (float, int, bool, enum index) -> adapter value (enum item name)."""
        if self.type == "UInt64":
            return self._counter_value(raw)
        if self.type in LSBUS_TYPES:
            return bytes(raw) if self.type == "Binary" else bool(raw)
        if self.type == "Enumeration":
            i = int(raw)
            if not 1 <= i <= len(self.items):
                raise ValueError(f"{self.name} must be one of "
                                 f"{', '.join(f'{k + 1}={n}' for k, n in enumerate(self.items))}, got {raw!r}")
            return self.items[i - 1]
        if self.type == "Real":
            return float(raw)
        if self.type == "Integer":
            return int(raw)
        return bool(raw)

    def _counter_value(self, raw):
        """A counter reading as an int in 0..2^64-1: a signed reading (FMI 2 Integer) as its two's
        complement; an FMI 2 wide counter (Real) must be a whole number of magnitude below 2^53."""
        if isinstance(raw, float):
            if not (math.isfinite(raw) and raw == math.floor(raw) and abs(raw) < WIDE_COUNTER_LIMIT):
                raise ValueError(f"input {self.name} must be a whole number of counts of magnitude below 2^53 "
                                 f"(an FMI 2 wide counter is a Real, exact only there), got {raw!r}")
        return int(raw) % (1 << 64)

    def to_raw(self, value):
        """Adapter value -> FMI value."""
        if self.type == "UInt64":
            return int(value)
        if self.type in LSBUS_TYPES:
            return bytes(value) if self.type == "Binary" else bool(value)
        if self.type == "Enumeration":
            return self.items.index(value) + 1
        if self.type == "Real":
            return float(value)
        if self.type == "Integer":
            return int(value)
        return bool(value)


def parameter(name, start, unit, description, **kw):
    return Variable(name, "parameter", unit=unit, description=description, start=start, **kw)


def int_parameter(name, start, description, **kw):
    return Variable(name, "parameter", type="Integer", description=description, start=start, **kw)


def enum_parameter(name, items, start, enum_type, description):
    return Variable(name, "parameter", type="Enumeration", description=description, start=start,
                    items=tuple(items), enum_type=enum_type)


def integrator_parameter(start="exact"):
    return enum_parameter("integrator", INTEGRATOR, start, "Integrator",
                          "pose integrator over a step (docs/models.md §3): euler, rk2 (midpoint heading) "
                          "or exact (SE(2) exponential)")


def input_(name, start, unit, description, **kw):
    return Variable(name, "input", unit=unit, description=description, start=start, **kw)


def int_input(name, start, description, **kw):
    return Variable(name, "input", type="Integer", description=description, start=start, **kw)


def counter_input(name, description, **kw):
    """A raw encoder counter reading: FMI 3 UInt64, FMI 2 Integer (Real with ``wide_counters``)."""
    return Variable(name, "input", type="UInt64", description=description, start=0, **kw)


def counter_output(name, description, width="bits", depends=()):
    """A counter register reading (docs/fmus_counters.md): the count modulo 2^bits of the parameter
    ``width`` as an FMI 3 UInt64; in FMI 2 the same register as a signed (two's-complement) Integer,
    or a Real with ``wide_counters``. The adapter gives the register value 0..2^bits-1."""
    return Variable(name, "output", type="UInt64", description=description, depends=tuple(depends), width=width)


def fmi2_counter(register, bits):
    """The FMI 2 value of a bits-wide counter register: its two's-complement signed reading,
    ((n + 2^(bits-1)) mod 2^bits) - 2^(bits-1)."""
    half = 1 << (int(bits) - 1)
    return (int(register) + half) % (1 << int(bits)) - half


def wide_counters(defn):
    """A copy of ``defn`` whose counter inputs are FMI 2 Reals (whole counts, exact below 2^53):
    the FMI 2 build option for counters wider than 32 bits (docs/fmus_counters.md)."""
    variables = [dataclasses.replace(v, fmi2_type="Real") if v.type == "UInt64" else v for v in defn.variables]
    wide = dataclasses.replace(defn, variables=variables)
    wide.adapter.definition = defn  # the adapter class is shared: keep the catalog's definition on it
    return wide


def output(name, unit, description, depends=(), **kw):
    return Variable(name, "output", unit=unit, description=description, depends=tuple(depends), **kw)


def int_output(name, description, depends=(), **kw):
    return Variable(name, "output", type="Integer", description=description, depends=tuple(depends), **kw)


def binary_input(name, description, clock, max_size=2048, mime_type=CAN_MIME):
    return Variable(name, "input", type="Binary", description=description, max_size=max_size,
                    mime_type=mime_type, clocks=(clock,))


def binary_output(name, description, clock, max_size=2048, mime_type=CAN_MIME, depends=()):
    return Variable(name, "output", type="Binary", description=description, max_size=max_size,
                    mime_type=mime_type, clocks=(clock,), depends=tuple(depends))


def clock(name, causality, interval_variability, description, interval=None, shift=None, cycle=None):
    return Variable(name, causality, type="Clock", description=description,
                    interval_variability=interval_variability, interval=interval, shift=shift, cycle=cycle)


LSBUS_VERSION = "1.0.0"  # the FMI-LS-BUS release whose CAN definitions the FMUs follow (third_party/fmi-ls-bus)
TX_CLOCKS = ("triggered", "constant", "countdown")  # Tx_Clock kinds of can_terminal


def can_terminal(terminal, tx="triggered", tx_interval=None, max_size=2048, tx_depends=()):
    """The four variables of one FMI-LS-BUS CAN Low-Cut terminal ``terminal``: ``<terminal>.Rx_Data``
    clocked by the triggered input ``Rx_Clock``, ``<terminal>.Tx_Data`` clocked by ``Tx_Clock``:
    tx="triggered" (output clock), "constant" (time-based input clock, period tx_interval [s] from the
    modelDescription, first tick at the start) or "countdown" (time-based input clock whose intervals the FMU
    announces: a bus simulation's frame times without tx_interval; a node's send period tx_interval [s], first
    tick one period after the start, announced with fmi3GetIntervalDecimal (fmi3IntervalChanged) at every event,
    FMI-LS-BUS 1.0.0 "Time-based Tx Clocks")."""
    if tx not in TX_CLOCKS:
        raise ValueError(f"{terminal}: tx must be one of {TX_CLOCKS}, got {tx!r}")
    mime = f'{CAN_MIME}; version="{LSBUS_VERSION}"'
    t = f"{terminal}."
    if tx == "triggered":
        txc = clock(t + "Tx_Clock", "output", "triggered", f"{terminal}: ticks when Tx_Data holds bus operations")
    elif tx == "countdown":
        txc = clock(t + "Tx_Clock", "input", tx, f"{terminal}: time-based clock of Tx_Data" + (
            f" (the FMU announces its ticks every {tx_interval:g} s)" if tx_interval else ""), cycle=tx_interval)
    else:
        txc = clock(t + "Tx_Clock", "input", tx, f"{terminal}: time-based clock of Tx_Data", interval=tx_interval)
    return [
        binary_input(t + "Rx_Data", f"{terminal}: bus operations received (FMI-LS-BUS CAN)", t + "Rx_Clock",
                     max_size, mime),
        binary_output(t + "Tx_Data", f"{terminal}: bus operations sent (FMI-LS-BUS CAN)", t + "Tx_Clock",
                      max_size, mime, depends=tx_depends),
        clock(t + "Rx_Clock", "input", "triggered", f"{terminal}: ticks when Rx_Data holds bus operations"),
        txc,
    ]


def pose_parameters():
    return [
        parameter("x0", 0.0, "m", "start position x of the reference point, global frame"),
        parameter("y0", 0.0, "m", "start position y of the reference point, global frame"),
        parameter("phi0", 0.0, "rad", "start heading, counter-clockwise from global x"),
    ]


def pose_outputs():
    return [
        output("x", "m", "position x of the reference point, global frame", init_depends=("x0",)),
        output("y", "m", "position y of the reference point, global frame", init_depends=("y0",)),
        output("phi", "rad", "heading, counter-clockwise from global x, never wrapped", init_depends=("phi0",)),
    ]


def piecewise(*segments):
    """A scripted input sequence: (t_start, {input: value}) segments, each held until the next."""
    segs = sorted(segments, key=lambda s: s[0])

    def script(t):
        u = segs[0][1]
        for t0, values in segs:
            if t >= t0 - 1e-12:
                u = values
        return dict(u)
    return script


class Adapter:
    """Runs one model behind an FMU interface; subclasses implement the four hooks.

    ``setup(params)`` builds the model (ValueError names the parameter) and the
    initial state; ``outputs(inputs)`` is side-effect free; ``advance(t, h,
    inputs)`` moves the state by h. The state is ``self.state``: a dict of
    floats, ints and lists of floats (JSON-serialisable, copied by get/set).
    """

    definition: "Definition"

    def __init__(self):
        self.params = None
        self.state = {}
        self._initial_state = None

    # --- hooks -----------------------------------------------------------
    def build(self, params):
        """Make the model from the parameters; return the initial state dict."""
        raise NotImplementedError

    def compute_outputs(self, inputs):
        raise NotImplementedError

    def advance(self, t, h, inputs):
        raise NotImplementedError

    # --- the interface ---------------------------------------------------
    def setup(self, params):
        """Check the parameters against their declared bounds, then through the model, and set
        the initial state."""
        self.params = dict(params)
        defn = getattr(self, "definition", None)
        if defn is not None:
            defn.check_parameters(self.params)
        self.state = self.build(self.params)
        self._initial_state = copy.deepcopy(self.state)

    def outputs(self, inputs):
        return self.compute_outputs(inputs)

    def do_step(self, t, h, inputs):
        """Advance from t by h [s] with the inputs held; outputs at t + h."""
        h = float(h)
        if not (math.isfinite(h) and h > 0.0):
            raise ValueError(f"step size must be finite and > 0, got {h!r}")
        for name, value in inputs.items():
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError(f"input {name} is not finite ({value!r}) at t={t!r}")
        self.advance(float(t), h, inputs)
        return self.compute_outputs(inputs)

    def get_state(self):
        return copy.deepcopy(self.state)

    def set_state(self, state):
        self.state = copy.deepcopy(dict(state))

    def reset(self):
        """Back to the state right after setup (same parameters)."""
        if self._initial_state is not None:
            self.state = copy.deepcopy(self._initial_state)


class NativeOnlyAdapter(Adapter):
    """The adapter of an FMU that only the native backend builds (FMI-LS-BUS): refuses to run."""

    def build(self, params):
        raise ValueError(f"{self.definition.name} is FMI 3 native only: it has no Python model")


@dataclass
class Definition:
    """An FMU: its name, variables, adapter class and default experiment.

    ``script(t) -> {input: value}`` is the scripted input sequence used for the
    reference result (piecewise constant, sampled at communication points);
    ``steps`` the communication step sizes of that run (variable on purpose).

    For the native (C) backend, beside ``model.c`` in the same folder:
    ``states`` are the variables that are the continuous states of the Model
    Exchange interface (empty: Co-Simulation only; their derivatives become
    ``der(<state>)`` locals); ``cases`` are parameter overrides for the golden
    vectors, in addition to the defaults and one case per integrator.
    """

    name: str
    description: str
    variables: list
    adapter: type
    start_time: float = 0.0
    stop_time: float = 10.0
    step_size: float = 0.01
    script: object = None
    steps: tuple = (0.1, 0.05, 0.2, 0.013, 0.137)
    n_steps: int = 60
    states: tuple = ()
    cases: tuple = ()
    path: str | None = field(default=None, repr=False)

    def __post_init__(self):
        names = [v.name for v in self.variables]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"{self.name}: duplicate variable names {sorted(dup)}")
        for v in self.variables:
            for d in v.depends:
                if d not in self.by_name or self.by_name[d].causality != "input":
                    raise ValueError(f"{self.name}.{v.name}: depends on {d!r}, which is not an input")
        for s in self.states:
            if s not in self.by_name:
                raise ValueError(f"{self.name}: state {s!r} is not a variable")
        for k, c in enumerate(self.cases, 1):
            bad = [n for n in c if n not in self.by_name or self.by_name[n].causality != "parameter"]
            if bad:
                raise ValueError(f"{self.name}: case {k} sets {bad}, which are not parameters")
        self._check_lsbus()
        self.adapter.definition = self

    # --- FMI-LS-BUS -----------------------------------------------------------
    @property
    def lsbus(self) -> bool:
        """True for an FMI-LS-BUS FMU (Binary/Clock variables): FMI 3, native backend only."""
        return any(v.type in LSBUS_TYPES for v in self.variables)

    def terminals(self):
        """{terminal name: {member name: variable name}} of the LS-BUS terminals (``<T>.Rx_Data`` ...)."""
        out = {}
        for v in self.variables:
            if v.type in LSBUS_TYPES and "." in v.name:
                term, member = v.name.rsplit(".", 1)
                out.setdefault(term, {})[member] = v.name
        for v in self.variables:  # e.g. <T>.BusNotifications: the terminal's Configuration terminal
            if v.type not in LSBUS_TYPES and "." in v.name and v.name.rsplit(".", 1)[0] in out:
                term, member = v.name.rsplit(".", 1)
                out[term][member] = v.name
        return out

    def _check_lsbus(self):
        by = {v.name: v for v in self.variables}
        for v in self.variables:
            for c in v.clocks:
                if c not in by or by[c].type != "Clock":
                    raise ValueError(f"{self.name}.{v.name}: clocked by {c!r}, which is not a Clock variable")
        for term, members in self.terminals().items():
            missing = {"Rx_Data", "Tx_Data", "Rx_Clock", "Tx_Clock"} - set(members)
            if missing:
                raise ValueError(f"{self.name}: terminal {term} lacks {sorted(missing)}")

    def refuse_lsbus(self, what):
        """ValueError for a backend/FMI version that cannot carry Binary/Clock variables."""
        if self.lsbus:
            raise ValueError(f"{self.name} is an FMI-LS-BUS FMU (Binary/Clock variables): {what} cannot build it; "
                             f"it is FMI 3 native only (wmr-fmu build --backend native --fmi 3 {self.name})")

    @property
    def by_name(self):
        return {v.name: v for v in self.variables}

    def of(self, causality):
        return [v for v in self.variables if v.causality == causality]

    @property
    def parameters(self):
        return self.of("parameter")

    @property
    def inputs(self):
        return self.of("input")

    @property
    def outputs(self):
        return self.of("output")

    def check_parameters(self, params):
        """ValueError naming the first parameter (declaration order) outside its declared bounds."""
        for v in self.parameters:
            if v.name in params:
                v.check(params[v.name])

    def defaults(self):
        """{parameter or input: start value} (enumerations by item name)."""
        return {v.name: v.start for v in self.variables if v.causality in ("parameter", "input")}

    def schedule(self, steps=None, n_steps=None):
        """(t_k, h_k, inputs_k) of the scripted run (step sizes cycled from ``steps``)."""
        steps = self.steps if steps is None else tuple(steps)
        t, out = self.start_time, []
        for k in range(self.n_steps if n_steps is None else n_steps):
            h = steps[k % len(steps)]
            out.append((t, h, self.script(t)))
            t += h
        return out

    def run(self, params=None, schedule=None):
        """The pure-Python run of the scripted sequence (or of ``schedule``, a list of
        (t, h, inputs)): rows of [t, inputs..., outputs...]."""
        p = self.defaults()
        p.update(params or {})
        a = self.adapter()
        a.setup({v.name: p[v.name] for v in self.parameters})
        sched = self.schedule() if schedule is None else schedule
        u0 = {**{v.name: p[v.name] for v in self.inputs}, **sched[0][2]}
        rows = [[self.start_time, *[u0[v.name] for v in self.inputs],
                 *self._out_row(a.outputs(u0))]]
        for t, h, u in sched:
            y = a.do_step(t, h, u)
            rows.append([t + h, *[u[v.name] for v in self.inputs], *self._out_row(y)])
        return rows

    def _out_row(self, y):
        return [self.by_name[v.name].to_raw(y[v.name]) for v in self.outputs]

    def columns(self):
        return ["time", *[v.name for v in self.inputs], *[v.name for v in self.outputs]]
