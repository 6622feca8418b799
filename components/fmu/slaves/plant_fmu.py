"""FMU ``Plant``: amplifiers, motors, gears with backlash, antenna, encoder (components.cores.plant)."""

from ...cores import plant
from ._base import TestbedSlave


class Plant(TestbedSlave):
    """Amplifiers with current feedback, two azimuth motors, reducers and bull gear with
    backlash, antenna inertia and encoder of the array-antenna test bed (IPN PR 42-157).
    No output depends directly on an input; any communication step is integrated exactly."""

    component = "Plant"
    feedthrough = False

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._input("torque_command_1", "N.m", "Torque command of motor 1 (motor side)")
        self._input("torque_command_2", "N.m", "Torque command of motor 2 (motor side)")
        self._input("disturbance_torque", "N.m", "Disturbance torque on the antenna (e.g. wind)")
        declared = []
        for name, unit, disp, desc in (
            ("encoder_position", "rad", "deg", "Antenna position read by the encoder (quantized)"),
            ("antenna_position", "rad", "deg", "True antenna azimuth position"),
            ("antenna_rate", "rad/s", "deg/s", "Antenna azimuth rate"),
            ("antenna_acceleration", "rad/s2", "deg/s2", "Antenna azimuth acceleration"),
            ("motor_rate", "rad/s", "deg/s", "Mean rate of the two motors divided by N_g (rate feedback)"),
            ("motor_position_1", "rad", "deg", "Motor 1 shaft angle divided by N_g"),
            ("motor_position_2", "rad", "deg", "Motor 2 shaft angle divided by N_g"),
            ("motor_current_1", "A", None, "Armature current of motor 1"),
            ("motor_current_2", "A", None, "Armature current of motor 2"),
            ("mesh_torque_1", "N.m", None, "Torque of pinion 1 on the bull gear (antenna side)"),
            ("mesh_torque_2", "N.m", None, "Torque of pinion 2 on the bull gear (antenna side)"),
        ):
            self._output(name, unit, desc, display_unit=disp)
            declared.append(name)
        assert tuple(declared) == plant.OUTPUTS, "outputs must be declared in the order of plant.OUTPUTS"

    def make_core(self, params):
        return plant.Plant(**params)

    def compute_outputs(self):
        return (self._core or self.core()).output_values()

    def step_time(self, t, h):
        # continuous in time: any step, integrated exactly (components.cores.plant.Plant.advance)
        (self._core or self.core()).advance(self.torque_command_1, self.torque_command_2, self.disturbance_torque, h)
        self._values = None
