"""The plant's "true" robot: the nominal URDF plus model errors the controller does not know.

Built programmatically from the nominal URDF text (never a second hand-edited copy): per-link
centre-of-mass offsets, mass and inertia scaling, and an unknown payload rigidly fixed to the
end-effector.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

PAYLOAD_LINK = 'payload_link'


@dataclass(frozen=True)
class ModelErrors:
    """What the true robot has that the nominal one does not.

    com_offsets: link name -> offset [m] of its centre of mass, in the link frame.
    mass_scale: link name -> factor on its mass (the inertia tensor scales with it).
    inertia_scale: link name -> extra factor on its rotational inertia.
    payload_mass [kg], payload_offset [m] in the ee_link frame, payload_radius [m] (a solid
    sphere's inertia).
    """
    com_offsets: dict = field(default_factory=dict)
    mass_scale: dict = field(default_factory=dict)
    inertia_scale: dict = field(default_factory=dict)
    payload_mass: float = 0.0
    payload_offset: tuple = (0.0, 0.0, 0.0)
    payload_radius: float = 0.05

    @classmethod
    def none(cls) -> ModelErrors:
        return cls()

    @classmethod
    def default(cls) -> ModelErrors:
        """Errors that matter: ~1-2 cm COM offsets, +-10 % masses, +20 % inertias, a 1.5 kg
        payload 5 cm beyond the tool point (all on the arm: the base's own errors cannot be seen
        by joint observers and the paper's DOB does not claim them)."""
        return cls(
            com_offsets={'arm_link_2': (0.01, 0.0, 0.02), 'arm_link_3': (0.0, 0.01, 0.01),
                         'arm_link_4': (0.015, 0.0, 0.0), 'arm_link_5': (0.0, -0.01, 0.015),
                         'arm_link_6': (0.01, 0.01, 0.0)},
            mass_scale={'arm_link_2': 1.10, 'arm_link_3': 0.92, 'arm_link_4': 1.10,
                        'arm_link_5': 1.08, 'arm_link_6': 0.90},
            inertia_scale={f'arm_link_{i}': 1.2 for i in range(1, 8)},
            payload_mass=1.5, payload_offset=(0.0, 0.0, 0.05), payload_radius=0.05)

    @classmethod
    def from_dict(cls, d: dict | None) -> ModelErrors:
        """From a scenario's ``plant: model_errors:`` section (``default``/``none`` allowed)."""
        if d is None or d == 'default':
            return cls.default()
        if d == 'none':
            return cls.none()
        unknown = set(d) - {'com_offsets', 'mass_scale', 'inertia_scale', 'payload_mass',
                            'payload_offset', 'payload_radius'}
        if unknown:
            raise ValueError(f'model_errors: unknown keys {sorted(unknown)}')
        errors = cls(com_offsets={k: tuple(map(float, v))
                                  for k, v in (d.get('com_offsets') or {}).items()},
                     mass_scale={k: float(v) for k, v in (d.get('mass_scale') or {}).items()},
                     inertia_scale={k: float(v)
                                    for k, v in (d.get('inertia_scale') or {}).items()},
                     payload_mass=float(d.get('payload_mass', 0.0)),
                     payload_offset=tuple(map(float, d.get('payload_offset', (0, 0, 0)))),
                     payload_radius=float(d.get('payload_radius', 0.05)))
        errors.validate()
        return errors

    def validate(self) -> None:
        for name, v in self.com_offsets.items():
            if len(v) != 3 or not all(math.isfinite(x) for x in v):
                raise ValueError(f'model_errors.com_offsets[{name}] must be 3 finite numbers [m]')
        for label, table in (('mass_scale', self.mass_scale),
                             ('inertia_scale', self.inertia_scale)):
            for name, s in table.items():
                if not (math.isfinite(s) and s > 0):
                    raise ValueError(f'model_errors.{label}[{name}] must be > 0, got {s}')
        if not (math.isfinite(self.payload_mass) and self.payload_mass >= 0):
            raise ValueError('model_errors.payload_mass must be >= 0 [kg], '
                             f'got {self.payload_mass}')
        if not (self.payload_radius > 0):
            raise ValueError('model_errors.payload_radius must be > 0 [m]')


def _floats(text: str) -> np.ndarray:
    return np.array([float(x) for x in text.split()])


def _fmt(values) -> str:
    return ' '.join(f'{v:.12g}' for v in values)


def apply_model_errors(nominal_urdf: str, errors: ModelErrors) -> str:
    """The true robot's URDF text: `nominal_urdf` with `errors` applied."""
    errors.validate()
    root = ET.fromstring(nominal_urdf)
    links = {link.get('name'): link for link in root.findall('link')}
    named = set(errors.com_offsets) | set(errors.mass_scale) | set(errors.inertia_scale)
    missing = named - set(links)
    if missing:
        raise ValueError(f'model_errors name links the URDF does not have: {sorted(missing)}')
    for name in named:
        inertial = links[name].find('inertial')
        if inertial is None:
            raise ValueError(f'model_errors: link {name} has no <inertial>')
        origin = inertial.find('origin')
        mass = inertial.find('mass')
        inertia = inertial.find('inertia')
        xyz = _floats(origin.get('xyz', '0 0 0')) + np.asarray(errors.com_offsets.get(name,
                                                                                    (0, 0, 0)))
        origin.set('xyz', _fmt(xyz))
        s_mass = errors.mass_scale.get(name, 1.0)
        mass.set('value', f'{float(mass.get("value")) * s_mass:.12g}')
        s_inertia = s_mass * errors.inertia_scale.get(name, 1.0)
        for key in ('ixx', 'ixy', 'ixz', 'iyy', 'iyz', 'izz'):
            inertia.set(key, f'{float(inertia.get(key, "0")) * s_inertia:.12g}')
    if errors.payload_mass > 0:
        m, r = errors.payload_mass, errors.payload_radius
        i = 2.0 * m * r * r / 5.0
        link = ET.SubElement(root, 'link', name=PAYLOAD_LINK)
        inertial = ET.SubElement(link, 'inertial')
        ET.SubElement(inertial, 'origin', xyz='0 0 0', rpy='0 0 0')
        ET.SubElement(inertial, 'mass', value=f'{m:.12g}')
        ET.SubElement(inertial, 'inertia', ixx=f'{i:.12g}', ixy='0', ixz='0', iyy=f'{i:.12g}',
                      iyz='0', izz=f'{i:.12g}')
        visual = ET.SubElement(link, 'visual')
        geometry = ET.SubElement(visual, 'geometry')
        ET.SubElement(geometry, 'sphere', radius=f'{r:.12g}')
        joint = ET.SubElement(root, 'joint', name='payload_joint', type='fixed')
        ET.SubElement(joint, 'parent', link='ee_link')
        ET.SubElement(joint, 'child', link=PAYLOAD_LINK)
        ET.SubElement(joint, 'origin', xyz=_fmt(errors.payload_offset), rpy='0 0 0')
    return ET.tostring(root, encoding='unicode')
