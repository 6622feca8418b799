"""FMU ``Wind``: the gust torque of a Davenport-spectrum wind on the antenna (components.cores.wind)."""

from ...cores import wind
from ._base import TestbedSlave


class Wind(TestbedSlave):
    """Wind gusts on the array-antenna test bed: the torque about the azimuth axis of a wind whose gusts
    follow Davenport's spectrum, a sum of seeded random-phase sinusoids sampled every 5 ms (the same
    seed gives the same torque, bit for bit, in any host). No inputs; feeds Plant.disturbance_torque."""

    component = "Wind"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._output("disturbance_torque", "N.m", "Wind torque on the antenna about the azimuth axis "
                     "(feeds Plant.disturbance_torque)")
        self._output("wind_speed", "m/s", "Wind speed at the antenna, mean and gust")

    def make_core(self, params):
        return wind.Wind(**params)

    def compute_outputs(self):
        return (self._core or self.core()).output_values()

    def advance(self):
        (self._core or self.core()).advance()
