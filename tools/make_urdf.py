#!/usr/bin/env python3
"""Generate urdf/mobile_manipulator.urdf: the nominal robot, inertias computed from geometry.

Run from the repository root: ``python3 tools/make_urdf.py``. The URDF is committed; this
script makes it, so that every inertia tensor is the one of its link's solid shape
(positive definite, triangle inequality) and a change of a dimension changes them all.

Geometry (REP 103: x forward, y left, z up; metres, kilograms, radians):
- base_link: origin in the middle of the wheel axle on the ground plane. Chassis box from
  x = -0.20 to 0.50, |y| <= 0.20, z = 0.10 to 0.30. Two driven wheels (radius R = 0.10, gauge
  W = 0.50) on the axle; two passive casters (spheres, r = 0.05) at x = 0.45, y = +-0.15.
  The support polygon is (0, +-0.25), (0.45, +-0.15): it holds ZMP_des = (0.2, 0) with about
  0.2 m to every edge.
- The arm: 7 revolute joints z-y-z-y-z-y-z (anthropomorphic, iiwa-like), mounted on a pedestal
  at (0.20, 0, 0.30); shoulder at 0.60 m above the ground, upper arm 0.40 m, forearm 0.40 m,
  wrist to tool point 0.15 m. The arm and pedestal weigh about as much as the chassis: the robot
  is top-heavy when the arm is extended.
"""
import math
from pathlib import Path

R_WHEEL = 0.10      # [m]
GAUGE = 0.50        # [m] distance between the wheel contact points
WHEEL_WIDTH = 0.05  # [m]
WHEEL_MASS = 2.0    # [kg]
CHASSIS = dict(mass=20.0, size=(0.70, 0.40, 0.20), center=(0.15, 0.0, 0.20))
CASTER_RADIUS = 0.05
CASTER_MASS = 0.5
CASTER_XY = [(0.45, 0.15), (0.45, -0.15)]
MOUNT_XYZ = (0.20, 0.0, 0.30)
PEDESTAL = dict(mass=2.0, radius=0.08, length=0.10)

# name, axis, joint offset along z from the previous joint [m], link length [m], radius [m],
# mass [kg], lower, upper [rad], velocity [rad/s], effort [N m]
ARM = [
    ('arm_joint_1', 'z', 0.10, 0.20, 0.07, 4.0, -2.9, 2.9, 2.0, 200.0),
    ('arm_joint_2', 'y', 0.20, 0.20, 0.065, 4.0, -2.0, 2.0, 2.0, 200.0),
    ('arm_joint_3', 'z', 0.20, 0.20, 0.06, 3.0, -2.9, 2.9, 2.0, 100.0),
    ('arm_joint_4', 'y', 0.20, 0.20, 0.055, 2.5, -2.6, 2.6, 2.0, 100.0),
    ('arm_joint_5', 'z', 0.20, 0.20, 0.05, 2.0, -2.9, 2.9, 2.5, 50.0),
    ('arm_joint_6', 'y', 0.20, 0.08, 0.045, 1.2, -2.6, 2.6, 2.5, 30.0),
    ('arm_joint_7', 'z', 0.08, 0.05, 0.04, 0.5, -3.0, 3.0, 2.5, 20.0),
]
EE_OFFSET = 0.07    # [m] from arm_joint_7 to the tool point (ee_link origin)
EE_MASS = 0.2       # [kg] a small tool
WHEEL_EFFORT = 60.0     # [N m]
WHEEL_VELOCITY = 30.0   # [rad/s] (3 m/s)


def fmt(*values):
    return ' '.join(f'{v:.10g}' for v in values)


def box_inertia(m, sx, sy, sz):
    return (m * (sy**2 + sz**2) / 12, m * (sx**2 + sz**2) / 12, m * (sx**2 + sy**2) / 12)


def cylinder_inertia(m, r, h, axis):
    """Solid cylinder of radius r, length h along `axis`: (Ixx, Iyy, Izz) [kg m^2]."""
    radial = m * (3 * r**2 + h**2) / 12
    axial = m * r**2 / 2
    return {'x': (axial, radial, radial), 'y': (radial, axial, radial),
            'z': (radial, radial, axial)}[axis]


def sphere_inertia(m, r):
    i = 2 * m * r**2 / 5
    return (i, i, i)


def inertial(m, com, diag):
    return (f'    <inertial>\n      <origin xyz="{fmt(*com)}" rpy="0 0 0"/>\n'
            f'      <mass value="{m:.10g}"/>\n'
            f'      <inertia ixx="{diag[0]:.10g}" ixy="0" ixz="0" iyy="{diag[1]:.10g}" iyz="0" '
            f'izz="{diag[2]:.10g}"/>\n    </inertial>\n')


def shape(kind, dims, xyz=(0, 0, 0), rpy=(0, 0, 0), material=None):
    geom = {'box': lambda d: f'<box size="{fmt(*d)}"/>',
            'cylinder': lambda d: f'<cylinder radius="{d[0]:.10g}" length="{d[1]:.10g}"/>',
            'sphere': lambda d: f'<sphere radius="{d[0]:.10g}"/>'}[kind](dims)
    origin = f'<origin xyz="{fmt(*xyz)}" rpy="{fmt(*rpy)}"/>'
    return origin, geom, material


def link(name, m=None, com=None, diag=None, visual=None, collision=None):
    s = f'  <link name="{name}">\n'
    if m is not None:
        s += inertial(m, com, diag)
    if visual is not None:
        origin, geom, material = visual
        mat = f'\n      <material name="{material}"/>' if material else ''
        s += (f'    <visual>\n      {origin}\n      <geometry>{geom}</geometry>{mat}\n'
              '    </visual>\n')
    if collision is not None:
        origin, geom, _ = collision
        s += (f'    <collision>\n      {origin}\n      <geometry>{geom}</geometry>\n'
              '    </collision>\n')
    return s + '  </link>\n'


def joint(name, kind, parent, child, xyz, axis=None, limits=None, rpy=(0, 0, 0)):
    s = (f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/>\n'
         f'    <child link="{child}"/>\n    <origin xyz="{fmt(*xyz)}" rpy="{fmt(*rpy)}"/>\n')
    if axis is not None:
        s += f'    <axis xyz="{fmt(*axis)}"/>\n'
    if limits is not None:
        lower, upper, velocity, effort = limits
        s += (f'    <limit lower="{lower:.10g}" upper="{upper:.10g}" velocity="{velocity:.10g}" '
              f'effort="{effort:.10g}"/>\n')
    return s + '  </joint>\n'


def build() -> str:
    out = ['<?xml version="1.0"?>\n',
           '<!-- Generated by tools/make_urdf.py: edit that, not this file. -->\n',
           '<robot name="zmp_mobile_manipulator">\n',
           '  <material name="grey"><color rgba="0.6 0.6 0.6 1"/></material>\n',
           '  <material name="dark"><color rgba="0.15 0.15 0.15 1"/></material>\n',
           '  <material name="orange"><color rgba="1.0 0.5 0.1 1"/></material>\n']
    sx, sy, sz = CHASSIS['size']
    c = CHASSIS['center']
    box = shape('box', (sx, sy, sz), c, material='grey')
    out.append(link('base_link', CHASSIS['mass'], c, box_inertia(CHASSIS['mass'], sx, sy, sz),
                    visual=box, collision=box))
    # Wheels: a sphere for collision gives one clean rolling contact point per wheel.
    for side, y in (('left', GAUGE / 2), ('right', -GAUGE / 2)):
        out.append(link(f'{side}_wheel_link', WHEEL_MASS, (0, 0, 0),
                        cylinder_inertia(WHEEL_MASS, R_WHEEL, WHEEL_WIDTH, 'y'),
                        visual=shape('cylinder', (R_WHEEL, WHEEL_WIDTH), rpy=(math.pi / 2, 0, 0),
                                     material='dark'),
                        collision=shape('sphere', (R_WHEEL,))))
        out.append(joint(f'{side}_wheel_joint', 'continuous', 'base_link', f'{side}_wheel_link',
                         (0, y, R_WHEEL), axis=(0, 1, 0),
                         limits=(-1e9, 1e9, WHEEL_VELOCITY, WHEEL_EFFORT)))
    for i, (x, y) in enumerate(CASTER_XY):
        name = f'caster_{i + 1}_link'
        sph = shape('sphere', (CASTER_RADIUS,), material='dark')
        out.append(link(name, CASTER_MASS, (0, 0, 0), sphere_inertia(CASTER_MASS, CASTER_RADIUS),
                        visual=sph, collision=sph))
        out.append(joint(f'caster_{i + 1}_joint', 'fixed', 'base_link', name,
                         (x, y, CASTER_RADIUS)))
    pm, pr, pl = PEDESTAL['mass'], PEDESTAL['radius'], PEDESTAL['length']
    cyl = shape('cylinder', (pr, pl), (0, 0, pl / 2), material='orange')
    out.append(link('arm_base_link', pm, (0, 0, pl / 2), cylinder_inertia(pm, pr, pl, 'z'),
                    visual=cyl, collision=cyl))
    out.append(joint('arm_mount_joint', 'fixed', 'base_link', 'arm_base_link', MOUNT_XYZ))
    parent = 'arm_base_link'
    for k, (name, axis, offset, length, radius, mass, lo, hi, vel, eff) in enumerate(ARM):
        child = f'arm_link_{k + 1}'
        cyl = shape('cylinder', (radius, length), (0, 0, length / 2),
                    material='orange' if k % 2 == 0 else 'grey')
        out.append(link(child, mass, (0, 0, length / 2),
                        cylinder_inertia(mass, radius, length, 'z'), visual=cyl, collision=cyl))
        axis_vec = {'y': (0, 1, 0), 'z': (0, 0, 1)}[axis]
        out.append(joint(name, 'revolute', parent, child, (0, 0, offset), axis=axis_vec,
                         limits=(lo, hi, vel, eff)))
        parent = child
    tool = shape('sphere', (0.03,), material='dark')
    out.append(link('ee_link', EE_MASS, (0, 0, 0), sphere_inertia(EE_MASS, 0.03), visual=tool))
    out.append(joint('ee_joint', 'fixed', parent, 'ee_link', (0, 0, EE_OFFSET)))
    out.append('</robot>\n')
    return ''.join(out)


if __name__ == '__main__':
    import argparse
    argparse.ArgumentParser(description='Write urdf/mobile_manipulator.urdf from the geometry '
                            'in this script (inertias of the link shapes).').parse_args()
    target = Path(__file__).resolve().parent.parent / 'urdf' / 'mobile_manipulator.urdf'
    target.write_text(build())
    print(f'wrote {target}')
