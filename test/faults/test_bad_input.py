"""Bad controller parameters, at start and at run time through /controller/set_parameters:
refused with the parameter named, the node keeps answering (plant + controller in lockstep)."""
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from zmp_mm_control.paths import config_path

BAD = [('kp_position', -5.0), ('torque_rate_limit', 0.0), ('watchdog_timeout', -0.01),
       ('status_period', -0.1), ('zmp_des', [2.0, 0.0]), ('k_ds', 10.0),
       ('stop_angular_deceleration', 0.0), ('base_stop_deceleration', -1.0),
       ('tip_response', 'fall')]


@pytest.mark.parametrize('name,value', [('dt', -0.001), ('status_period', -0.1),
                                        ('zmp_des', [2.0, 0.0]),
                                        ('stop_angular_deceleration', -1.0)])
def test_bad_controller_parameter_at_start_exits_naming_it(graph, name, value):
    node = graph.start('controller', params={'use_zmp': True, name: value})
    assert node.popen.wait(timeout=60) != 0
    assert f"'{name}'" in node.log_text() and 'Traceback' not in node.log_text()


def test_bad_controller_parameters_at_run_time_are_refused_naming_them(graph, probe):
    graph.start('plant', params={'scenario': 'paper'})
    graph.start('controller', params_files=[config_path('controller.yaml')],
                params={'use_reference': False, 'use_zmp': True})
    graph.start('zmp_observer', params={'use_sim_time': True})
    probe.subscribe('/joint_commands', JointState)
    client = probe.node.create_client(SetParameters, '/controller/set_parameters')
    assert probe.spin_until(client.service_is_ready, 30.0)
    cases = [(n, v, False) for n, v in BAD] + [('kp_position', 1500.0, True),
                                               ('zmp_des', [0.15, 0.0], True)]
    for name, value, ok in cases:
        kind = (Parameter.Type.DOUBLE_ARRAY if isinstance(value, list) else
                Parameter.Type.STRING if isinstance(value, str) else Parameter.Type.DOUBLE)
        req = SetParameters.Request()
        req.parameters = [Parameter(name, kind, value).to_parameter_msg()]
        fut = client.call_async(req)
        assert probe.spin_until(fut.done, 10.0)
        res = fut.result().results[0]
        print(f'{name} = {value}: successful={res.successful} {res.reason!r}')
        assert res.successful == ok, (name, res.reason)
        if not ok:
            assert f"'{name}'" in res.reason or name in res.reason
    n = len(probe.messages['/joint_commands'])
    assert probe.spin_until(lambda: len(probe.messages['/joint_commands']) > n + 100, 30)
    assert not graph.dead()
