"""One source per parameter: the config dataclasses, the parameters the nodes declare and
config/*.yaml agree, and a YAML holds only what a deployment changes.

The nodes are built in-process (isolated domain, nothing spun) and their declared parameters
read back: a dataclass field must be declared with the dataclass's default and unit, every
YAML key must be a declared parameter that the node accepts, and no YAML value may repeat the
declared default (that is the same number written twice, which drifts).
"""
from dataclasses import fields

import pytest
import rclpy
import yaml
from rclpy.parameter import Parameter

from zmp_mm_control.core.controller import ControllerConfig
from zmp_mm_control.core.model import ARM_FRICTION
from zmp_mm_control.core.parameter_tables import CONTROLLER, STABILITY, ZMP_OBSERVER
from zmp_mm_control.core.parameters import field_params
from zmp_mm_control.core.stability import StabilityGains
from zmp_mm_control.core.zmp_dob import ZmpObserverParams
from zmp_mm_control.launch import DomainLease
from zmp_mm_control.nodes.controller import ControllerNode
from zmp_mm_control.nodes.plant import _NOT_PARAMETERS, PlantNode
from zmp_mm_control.nodes.trajectory_generator import TrajectoryGenerator
from zmp_mm_control.nodes.zmp_observer import ZmpObserverNode
from zmp_mm_control.paths import config_path
from zmp_mm_control.sim.world import PlantConfig

NODES = {'plant': PlantNode, 'controller': ControllerNode, 'zmp_observer': ZmpObserverNode,
         'trajectory_generator': TrajectoryGenerator}
# (node, dataclass, Param table, fields that are no parameter of that node)
SOURCES = [('plant', PlantConfig, None, _NOT_PARAMETERS),
           ('controller', ControllerConfig, CONTROLLER, ()),
           ('controller', StabilityGains, STABILITY, ()),
           ('zmp_observer', ZmpObserverParams, ZMP_OBSERVER, ())]
# rclpy's own parameters: a YAML may set them (use_sim_time: true is a deployment's choice)
RCLPY_PARAMETERS = {'use_sim_time', 'start_type_description_service'}


def _flatten(d: dict, prefix: str = '') -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f'{prefix}{k}.'))
        else:
            out[f'{prefix}{k}'] = v
    return out


def yaml_values(node: str) -> dict:
    doc = yaml.safe_load(config_path(f'{node}.yaml').read_text()) or {}
    return _flatten((doc.get(node) or {}).get('ros__parameters') or {})


# the controller declares the stability gains only when it steers the base (use_zmp)
BASE = {'controller': {'use_zmp': True}}


def _build(name: str, context, overrides: dict | None = None):
    overrides = {**BASE.get(name, {}), **(overrides or {})}
    params = [Parameter(k, value=v) for k, v in overrides.items()]
    node = NODES[name](context=context, parameter_overrides=params,
                       start_parameter_services=False)
    declared = {k: (p.value, node.describe_parameter(k).description)
                for k, p in node.get_parameters_by_prefix('').items()}
    close = getattr(node, 'close', None)
    if callable(close):
        close()
    node.destroy_node()
    return declared


@pytest.fixture(scope='module')
def context():
    lease = DomainLease()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=lease.domain_id)
    yield ctx
    rclpy.shutdown(context=ctx)
    lease.release()


@pytest.fixture(scope='module')
def declared(context):
    """{node: {parameter: (default value, description)}} as the nodes declare them."""
    return {name: _build(name, context) for name in NODES}


def _same(a, b) -> bool:
    """Equal values (a declared double array against a YAML list, 400 against 400.0)."""
    if isinstance(a, (list, tuple)) or hasattr(a, 'tolist'):
        return list(a) == list(b)
    return a == b


@pytest.mark.parametrize('node, cls, table, skip', SOURCES,
                         ids=[f'{n}-{c.__name__}' for n, c, _, _ in SOURCES])
def test_dataclass_fields_are_declared_with_their_default_and_unit(declared, node, cls, table,
                                                                   skip):
    defaults = cls()
    checked = 0
    for name, meta in field_params(cls, table).items():
        if meta is None or name in skip:
            continue
        ros_name = meta.ros_name or name
        assert ros_name in declared[node], f'{cls.__name__}.{name} not declared on {node}'
        value, description = declared[node][ros_name]
        default = getattr(defaults, name)
        default = list(default) if isinstance(default, tuple) else default
        assert _same(value, default), \
            f'{node} declares {ros_name} = {value!r}, {cls.__name__}.{name} = {default!r}'
        assert f'[{meta.unit}]' in description, (ros_name, description)
        checked += 1
    assert checked >= 6


def test_every_field_of_the_lead_and_observer_dataclasses_has_its_table_entry():
    """A new field of ControllerConfig, StabilityGains or ZmpObserverParams needs its unit,
    description and bounds in core/parameter_tables.py (field_params raises otherwise)."""
    for _node, cls, table, _skip in SOURCES:
        params = field_params(cls, table)
        assert set(params) == {f.name for f in fields(cls)}


@pytest.mark.parametrize('node', ['plant', 'controller', 'zmp_observer', 'trajectory_generator'])
def test_yaml_keys_are_declared_parameters_the_node_accepts(declared, context, node):
    values = yaml_values(node)
    unknown = sorted(set(values) - set(declared[node]) - RCLPY_PARAMETERS)
    assert not unknown, f'config/{node}.yaml sets undeclared parameters {unknown}'
    values = {**values, **BASE.get(node, {})}
    accepted = _build(node, context, values)        # a refused value raises, naming it
    for key, value in values.items():
        assert _same(accepted[key][0], value), key


@pytest.mark.parametrize('node', ['plant', 'zmp_observer', 'trajectory_generator',
                                  'controller'])
def test_yaml_holds_only_what_a_deployment_changes(declared, node):
    values = yaml_values(node)
    repeated = sorted(k for k, v in values.items()
                      if k in declared[node] and k not in RCLPY_PARAMETERS
                      and _same(declared[node][k][0], v))
    assert not repeated, f'config/{node}.yaml repeats the declared defaults of {repeated}'


def test_the_arm_friction_is_the_robots_everywhere():
    """The identified arm friction is written once (core/model.ARM_FRICTION)."""
    plant, observer, controller = PlantConfig(), ZmpObserverParams(), ControllerConfig()
    assert (plant.static_friction, plant.dynamic_friction, plant.stiction_velocity) == \
        (ARM_FRICTION.static, ARM_FRICTION.dynamic, ARM_FRICTION.stiction_velocity)
    assert observer.coulomb_friction == ARM_FRICTION.dynamic
    assert observer.static_friction_band == ARM_FRICTION.static
    assert observer.friction_velocity_threshold == ARM_FRICTION.stiction_velocity
    # core/controller.py writes these numbers itself: they must stay the robot's
    assert controller.breakaway_friction == ARM_FRICTION.dynamic
    assert controller.breakaway_velocity == ARM_FRICTION.stiction_velocity


def test_docs_parameters_md_is_what_the_nodes_declare():
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parents[2]
    run = subprocess.run([sys.executable, str(root / 'tools' / 'list_parameters.py'), '--check'],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
