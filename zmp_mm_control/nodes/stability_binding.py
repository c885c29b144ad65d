"""The stability controller (eqs. 28-31) as parameters of the controller node.

Declares ``k_ps``, ``k_ds``, ``k_ppsi``, ``k_dpsi``, ``zmp_des``, ``damping_washout`` on the
node, validates them (ZMP_des inside the support polygon with a margin, k_ds < k_ps), and
turns the observer's /zmp and /com into the whole-body controller's base command.
"""
from __future__ import annotations

import numpy as np

from ..core.base_stabilizer import stabilizing_base_command
from ..core.controller import BaseCommand, Reference, ZmpShapingInput
from ..core.parameter_tables import STABILITY
from ..core.stability import StabilityController, StabilityGains
from ..core.support_polygon import support_polygon_from_urdf
from ..ros.common import (
    ParameterError,
    ParameterSpec,
    dataclass_specs,
    dataclass_values,
    declare_parameters,
    is_bool,
)


class StabilityBinding:
    def __init__(self, node):
        self.polygon = support_polygon_from_urdf(node.model.urdf_text)
        specs = dataclass_specs(StabilityGains, STABILITY, check=self._checker)
        self._names = tuple(spec.name for spec in specs)
        values = declare_parameters(node, specs, on_change=None)
        self._values = dict(values)
        self.zmp_shaping = bool(declare_parameters(node, [ParameterSpec(
            'zmp_shaping', True, 'true: the base accelerations that hold the predicted ZMP at '
            'zmp_des (core/zmp_shaping.py); false: eqs. 28-30 as published [-]', is_bool,
            read_only=True)])['zmp_shaping'])
        self.controller = StabilityController(self._gains(self._values), self.polygon)
        self._last_stamp = None

    def _gains(self, values: dict) -> StabilityGains:
        return dataclass_values(StabilityGains, values, STABILITY)

    def _checker(self, name):
        def check(value):
            trial = dict(getattr(self, '_values', {}) or {})
            trial[name] = value
            try:
                self._gains(trial).validate(self.polygon)
            except (ValueError, TypeError) as exc:
                return str(exc)
            return None
        return check

    def reset(self) -> None:
        """Forget the filters' state (the controller takes over afresh after a brake)."""
        self.controller.reset()
        self._last_stamp = None

    def update_parameters(self, changed: dict) -> None:
        mine = {k: v for k, v in changed.items() if k in self._names}
        if not mine:
            return
        values = {**self._values, **mine}
        try:
            gains = self._gains(values)
            self.controller = StabilityController(gains, self.polygon)
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        self._values = values

    def command(self, zmp_base: np.ndarray, com_base: np.ndarray, reference: Reference,
                yaw: float, stamp_ns: int) -> tuple[BaseCommand, ZmpShapingInput | None]:
        dt = None if self._last_stamp is None else max((stamp_ns - self._last_stamp) * 1e-9,
                                                        1e-9)
        self._last_stamp = stamp_ns
        return stabilizing_base_command(self.controller, zmp_base, com_base, reference, yaw,
                                        dt if dt is not None else 1e-3, self.zmp_shaping)
