"""ROS 2 launch file of the node graph for colcon users: the nodes and parameters of
``scripts/start``, generated from ``zmp_mm_control/graph.py`` (``node_specs``), so both run the
same graph.

    ros2 launch zmp_mm_control zmp_mm_control.launch.py
    ros2 launch zmp_mm_control zmp_mm_control.launch.py scenario:=tipover stability:=false
    ros2 launch zmp_mm_control zmp_mm_control.launch.py record:=bags/run1 duration:=30
    ros2 launch zmp_mm_control zmp_mm_control.launch.py realtime:=true respawn:=true

A node that exits is reported and the others run on (ros2 launch's default); with
``respawn:=true`` the controller, ZMP observer and trajectory generator are restarted (unlike
``scripts/start --respawn``, a respawned controller does not come with a new generator: in
realtime it tracks the generator's reference from where the plant braked). The plant's exit
shuts the launch down. ``--duration`` brakes the plant at that sim time (Ctrl-C ends the launch).
"""
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription
from zmp_mm_control.graph import RESPAWNABLE, RT_PRIORITY, GraphOptions, node_specs
from zmp_mm_control.paths import scenario_path
from zmp_mm_control.scheduling import RT_PRIORITY_ENV

PACKAGE = 'zmp_mm_control'
# name, default, description: the options of scripts/start
ARGUMENTS = (
    ('scenario', 'paper', "scenario for the plant conditions (config/scenarios/ name or path); "
                          "'none' for none"),
    ('realtime', 'false', 'the plant steps on the wall clock (default: lockstep)'),
    ('realtime_factor', '', "realtime: the plant's realtime_factor ('' = its default, 1.0)"),
    ('rt_priority', str(RT_PRIORITY), 'realtime: SCHED_FIFO priority of the plant, ZMP observer '
                                      'and controller (0: normal scheduling)'),
    ('stability', 'true', 'the stability controller (false: --no-stability)'),
    ('dob', 'true', 'the DOB-corrected ZMP (false: --no-dob, the classic ZMP)'),
    ('shaping', 'true', "the ZMP shaping (false: --no-shaping, the paper's eqs. 28-30)"),
    ('record', '', "bag folder to record to ('' = no recorder)"),
    ('duration', '', "the plant stops stepping at this sim time [s] ('' = forever)"),
    ('gui', 'false', 'PyBullet GUI'),
    ('respawn', 'false', 'restart the controller, ZMP observer, trajectory generator on exit'),
)


def _flag(value: str, name: str) -> bool:
    if value.lower() in ('true', '1', 'yes'):
        return True
    if value.lower() in ('false', '0', 'no'):
        return False
    raise ValueError(f"launch argument {name}:={value!r}: expected true or false")


def graph_options(values: dict) -> GraphOptions:
    """The GraphOptions scripts/start would build from the same choices."""
    scenario = values['scenario']
    scenario = '' if scenario.lower() in ('', 'none') else str(scenario_path(scenario))
    extra = {}
    if values['realtime_factor']:
        extra['plant'] = {'realtime_factor': float(values['realtime_factor'])}
    return GraphOptions(scenario=scenario, realtime=_flag(values['realtime'], 'realtime'),
                        gui=_flag(values['gui'], 'gui'),
                        stability=_flag(values['stability'], 'stability'),
                        dob=_flag(values['dob'], 'dob'),
                        zmp_shaping=_flag(values['shaping'], 'shaping'),
                        duration=float(values['duration']) if values['duration'] else None,
                        record=values['record'] or None, extra=extra,
                        rt_priority=int(values['rt_priority']))


def _nodes(context):
    values = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    respawn = _flag(values['respawn'], 'respawn')
    actions = []
    for spec in node_specs(graph_options(values)):
        node = Node(package=PACKAGE, executable=spec.executable, name=spec.executable,
                    output='screen',
                    parameters=[*(str(p) for p in spec.params_files), dict(spec.params)],
                    respawn=respawn and spec.executable in RESPAWNABLE, respawn_delay=1.0,
                    additional_env=({RT_PRIORITY_ENV: str(spec.rt_priority)}
                                    if spec.rt_priority else None))
        actions.append(node)
        if spec.executable == 'plant':
            actions.append(RegisterEventHandler(OnProcessExit(
                target_action=node,
                on_exit=[EmitEvent(event=Shutdown(reason='the plant exited'))])))
    return actions


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, default, text in ARGUMENTS]
        + [OpaqueFunction(function=_nodes)])
