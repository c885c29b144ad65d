"""The names the nodes import from one place; each lives in the module of its concept.

qos.py (QoS profiles), stamps.py (stamps <-> ns), params.py (declared parameters),
runtime.py (executor, main runner), profiling.py (opt-in timing), qos_events.py (rclpy's QoS
event handlers), time_source.py (one /clock subscription a process), diagnostics.py
(/diagnostics).
"""
from .params import (
                     ParameterError,
                     ParameterSpec,
                     dataclass_specs,
                     dataclass_values,
                     declare_parameters,
                     finite,
                     in_range,
                     is_bool,
                     mode_spec,
                     non_negative,
                     one_of,
                     positive,
                     realtime_period_spec,
)
from .profiling import CallbackTiming, attach_timing, spin_profiled
from .qos import CLOCK_QOS, LATCHED_QOS, STATE_QOS, input_qos
from .qos_events import drop_qos_event_handlers, restore_qos_event_handlers
from .runtime import default_executor, make_executor, run_node
from .stamps import ns_to_stamp, seconds_to_ns, stamp_to_ns

__all__ = ['CLOCK_QOS', 'LATCHED_QOS', 'STATE_QOS', 'CallbackTiming', 'ParameterError',
           'ParameterSpec', 'attach_timing', 'dataclass_specs', 'dataclass_values',
           'declare_parameters', 'default_executor', 'drop_qos_event_handlers', 'finite',
           'in_range', 'input_qos', 'is_bool', 'make_executor', 'mode_spec', 'non_negative',
           'ns_to_stamp', 'one_of', 'positive', 'realtime_period_spec',
           'restore_qos_event_handlers', 'run_node', 'seconds_to_ns', 'spin_profiled',
           'stamp_to_ns']
