"""The stability controller (eqs. 28-31) as parameters of the controller node.

Declares ``k_ps``, ``k_ds``, ``k_ppsi``, ``k_dpsi``, ``zmp_des``, ``damping_washout`` on the
node, validates them (ZMP_des inside the support polygon with a margin, k_ds < k_ps), and
turns the observer's /zmp and /com into the whole-body controller's base command.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..core.base_stabilizer import stabilizing_base_command
from ..core.controller import BaseCommand, Reference
from ..core.stability import StabilityController, StabilityGains
from ..core.support_polygon import support_polygon_from_urdf
from ..ros.common import ParameterError, ParameterSpec, declare_parameters

_DESCRIPTIONS = {
    'k_ps': '[1/s] eq. 28: ZMP error -> forward velocity',
    'k_ds': '[1/s] eq. 28: (COM - ZMP) damping, < k_ps',
    'k_ppsi': '[1/s] eq. 29: ZMP angle -> heading rate',
    'k_dpsi': '[1/s] eq. 29: (psi_z - psi_c) damping',
    'damping_washout': '[s] high-pass time constant of the damping terms; 0 = paper form',
    'zmp_des': '[m] desired ZMP (x, y) in base_link; inside the support polygon',
}


class StabilityBinding:
    def __init__(self, node):
        self.polygon = support_polygon_from_urdf(node.model.urdf_text)
        defaults = StabilityGains()
        specs = []
        for name, description in _DESCRIPTIONS.items():
            default = getattr(defaults, name)
            if name == 'zmp_des':
                default = [float(v) for v in default]
            specs.append(ParameterSpec(name, default, description, self._checker(name)))
        values = declare_parameters(node, specs, on_change=None)
        self._values = dict(values)
        self.zmp_shaping = bool(declare_parameters(node, [ParameterSpec(
            'zmp_shaping', True, 'true: the base accelerations that hold the predicted ZMP at '
            'zmp_des (core/controller.py); false: eqs. 28-30 as published',
            lambda v: None if isinstance(v, bool) else 'must be a boolean', read_only=True)]
        )['zmp_shaping'])
        self.controller = StabilityController(self._gains(self._values), self.polygon)
        self._last_stamp = None

    def _gains(self, values: dict) -> StabilityGains:
        kwargs = {k: (tuple(float(x) for x in v) if k == 'zmp_des' else float(v))
                  for k, v in values.items()}
        return replace(StabilityGains(), **kwargs)

    def _checker(self, name):
        def check(value):
            trial = dict(getattr(self, '_values', {}) or {})
            trial[name] = value
            try:
                if name == 'zmp_des' and (isinstance(value, str) or not hasattr(value, '__len__')
                                         or len(value) != 2):  # list, or array('d') at run time
                    return 'must be [x, y] in metres'
                gains = replace(StabilityGains(), **{
                    k: (tuple(float(x) for x in v) if k == 'zmp_des' else float(v))
                    for k, v in trial.items()})
                gains.validate(self.polygon)
            except (ValueError, TypeError) as exc:
                return str(exc)
            return None
        return check

    def update_parameters(self, changed: dict) -> None:
        mine = {k: v for k, v in changed.items() if k in _DESCRIPTIONS}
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
                yaw: float, stamp_ns: int) -> BaseCommand:
        dt = None if self._last_stamp is None else max((stamp_ns - self._last_stamp) * 1e-9,
                                                        1e-9)
        self._last_stamp = stamp_ns
        return stabilizing_base_command(self.controller, zmp_base, com_base, reference, yaw,
                                        dt if dt is not None else 1e-3, self.zmp_shaping)
