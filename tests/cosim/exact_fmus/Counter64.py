"""FMI 3 test FMU: 64-bit counters. Outputs n (UInt64) = n0 + dn * steps, m (Int64) = m0 - steps,
neg (Int32) = k0 (a parameter, may be negative); input cnt (UInt64) echoed as the Float64 output
seen (exact below 2^53) and as the UInt64 output echo."""

from pythonfmu3 import Fmi3Causality, Fmi3Slave, Fmi3Variability, Float64, Int32, Int64, UInt64


class Counter64(Fmi3Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.n0, self.dn, self.m0, self.k0 = 0, 1, 0, 0
        self.n, self.m, self.neg, self.cnt, self.echo, self.seen = 0, 0, 0, 0, 0, 0.0
        fixed = dict(causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed)
        out = dict(causality=Fmi3Causality.output, variability=Fmi3Variability.discrete)
        self.register_variable(UInt64("n0", start=0, **fixed))
        self.register_variable(UInt64("dn", start=1, **fixed))
        self.register_variable(Int64("m0", start=0, **fixed))
        self.register_variable(Int32("k0", start=0, **fixed))
        self.register_variable(UInt64("n", start=0, **out))
        self.register_variable(Int64("m", start=0, **out))
        self.register_variable(Int32("neg", start=0, **out))
        self.register_variable(UInt64("cnt", start=0, causality=Fmi3Causality.input,
                                      variability=Fmi3Variability.discrete))
        self.register_variable(UInt64("echo", start=0, **out))
        self.register_variable(Float64("seen", causality=Fmi3Causality.output))
        self.steps = 0

    def enter_initialization_mode(self):
        # outputs answered in initialisation mode, as the project's FMUs do (docs/cosim.md, Initialisation)
        self.n, self.m, self.neg = self.n0, self.m0, self.k0

    def exit_initialization_mode(self):
        self.n, self.m, self.neg = self.n0, self.m0, self.k0
        self.echo, self.seen = self.cnt, float(self.cnt)

    def do_step(self, current_time, step_size):
        self.steps += 1
        self.n, self.m, self.neg = self.n0 + self.dn * self.steps, self.m0 - self.steps, self.k0
        self.echo, self.seen = self.cnt, float(self.cnt)
        return True
