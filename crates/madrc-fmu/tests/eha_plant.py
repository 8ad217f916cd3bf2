"""The EHA of eq. (1) with the valve-flow gain and the +-0.05 V dead-zone (the paper scenario's
plant, docs/MODEL.md's parameters) as a pythonfmu co-simulation slave: a plant FMU that madrc
did not write. doStep integrates with RK4, 10 substeps per 1 ms, the command held.

Built by the tests with `pythonfmu build -f eha_plant.py`.
"""
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status


class EhaPlant(Fmi2Slave):
    author = "madrc tests"
    description = "EHA of eq. (1), valve-flow gain, dead-zone; RK4 with 10 substeps per 1 ms"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.v = 0.0
        self.a = 0.0
        # Physical parameters [SI] of the paper scenario.
        self.bulk_modulus = 7.0e8
        self.volume = 4.0e-4
        self.leakage = 2.0e-12
        self.mass = 250.0
        self.spring = 500.0
        self.damper = 19932.5
        self.area = 7.4928e-4
        self.supply_pressure = 7.0e6
        self.valve_gain = 1.8e-9
        self.dead_zone = 0.05
        self.substep_dt = 1e-4
        # A step from this time on reports failure (the tests' FMU that fails mid-run) [s].
        self.fail_at = 1e300
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Real("v", causality=Fmi2Causality.output))
        self.register_variable(Real("a", causality=Fmi2Causality.output))
        for name in ("bulk_modulus", "volume", "leakage", "mass", "spring", "damper", "area",
                     "supply_pressure", "valve_gain", "dead_zone", "substep_dt", "fail_at"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))

    def _rhs(self, x, w):
        g4 = 4.0 * self.bulk_modulus / self.volume
        m, k, c, ar = self.mass, self.spring, self.damper, self.area
        a0 = g4 * self.leakage * k / m
        a1 = k / m + g4 * (ar * ar + self.leakage * c) / m
        a2 = c / m + g4 * self.leakage
        kvalve = 4.0 * self.bulk_modulus * ar * self.valve_gain / (self.volume * m)
        if w == 0.0:
            bw = 0.0
        else:
            pl = (k * x[0] + c * x[1] + m * x[2]) / ar
            dp = self.supply_pressure - pl if w > 0.0 else self.supply_pressure + pl
            bw = kvalve * w * math.sqrt(max(dp, 0.0))
        return (x[1], x[2], bw - (a0 * x[0] + a1 * x[1] + a2 * x[2]))

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_at:
            self.log(f"deliberate failure at t = {current_time} s", Fmi2Status.error)
            return False
        dz = self.dead_zone
        w = self.u - dz if self.u >= dz else (self.u + dz if self.u <= -dz else 0.0)
        n = max(1, int(round(step_size / self.substep_dt)))
        h = step_size / n
        x = [self.y, self.v, self.a]
        for _ in range(n):
            k1 = self._rhs(x, w)
            k2 = self._rhs([x[i] + 0.5 * h * k1[i] for i in range(3)], w)
            k3 = self._rhs([x[i] + 0.5 * h * k2[i] for i in range(3)], w)
            k4 = self._rhs([x[i] + h * k3[i] for i in range(3)], w)
            x = [x[i] + h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(3)]
        self.y, self.v, self.a = x
        return True
