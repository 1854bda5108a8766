"""Topic and service names (relative, so that a namespace or a remap places the whole stack) and QoS.

QoS choices, one per stream:
- state, reference, servo command, controller state: RELIABLE, VOLATILE, KEEP_LAST; publishers keep 100
  samples (PUBLISH_QOS), subscribers 50 (STREAM_QOS). Reliable because the lockstep mode must not lose a
  sample (a lost one stalls the loop until the retransmit) and the regression replay compares every
  command. A reliable writer can resend only what its history still holds: 100 samples (200 ms at
  500 Hz) let a recorder in another process, on a loaded machine, catch up without losing any. A
  subscriber's 50 (100 ms at 500 Hz) hold the burst of a realtime publisher catching up after a stall
  (up to 10 plant or 25 reference grid ticks, heli_runtime.schedule) on top of ordinary traffic, so that
  no sample is overwritten unseen: the controller checks and counts every measurement it is sent (and
  steps on each, or on the newest when it is behind, see rise_controller_node). Volatile because a late
  joiner wants the current sample, not history.
- /clock: RELIABLE, KEEP_LAST 10 from the plant; rclpy's time source subscribes BEST_EFFORT depth 1,
  which is compatible, and lockstep peers that act on every tick subscribe RELIABLE.
- The node parameter `stream_reliability: best_effort` makes the data streams (not /clock) BEST_EFFORT
  on both ends, same depths (`stream_qos`): a lost sample is not resent, so a slow or lossy link delays
  nothing behind it. Every node of one stack takes the same value, since a reliable subscriber does not
  match a best-effort publisher (the recorder adapts to what the publishers offer). In lockstep a lost
  sample then waits for the plant's retransmit timer.
- rclpy's standard QoS override parameters work on every data stream, for each end of it:
  `qos_overrides./<topic>.publisher.<policy>` and `qos_overrides./<topic>.subscription.<policy>` with
  policy reliability, history or depth (STREAM_QOS_OVERRIDES), set at start-up (they are read-only), e.g.
  `-p qos_overrides./servo_command.publisher.reliability:=best_effort`. They apply over the profile the
  node chose (with `stream_reliability`), one end at a time, so the same compatibility rules hold.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions

TRUE_STATE = 'true_state'            # heli_msgs/AttitudeState, plant -> noise injection (and recorders)
MEASURED_STATE = 'measured_state'    # heli_msgs/AttitudeState, noise injection -> controller
REFERENCE = 'reference'              # heli_msgs/AttitudeReference, reference generator -> controller
SERVO_COMMAND = 'servo_command'      # heli_msgs/ServoCommand, controller -> plant
CONTROLLER_STATE = 'rise_state'      # heli_msgs/RiseControllerState, controller -> recorders
CLOCK = '/clock'                     # rosgraph_msgs/Clock, plant -> everyone in lockstep
RESET_SERVICE = '~/reset'            # std_srvs/Trigger on the controller: restart t0

STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
PUBLISH_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)

STREAM_RELIABILITY = ('reliable', 'best_effort')
# The data streams' rclpy QoS override parameters (the policies a user may set per topic and end).
STREAM_QOS_OVERRIDES = QoSOverridingOptions.with_default_policies()


def stream_qos(reliability='reliable'):
    """(publisher QoS, subscriber QoS) of the data streams for `reliability`, one of STREAM_RELIABILITY: new
    profiles, one entity each (rclpy writes the QoS override parameters into the profile it is given)."""
    if reliability not in STREAM_RELIABILITY:
        raise ValueError(f'stream_reliability {reliability!r}: expected one of {", ".join(STREAM_RELIABILITY)}')
    policy = ReliabilityPolicy.RELIABLE if reliability == 'reliable' else ReliabilityPolicy.BEST_EFFORT
    return tuple(QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=profile.depth, reliability=policy,
                            durability=DurabilityPolicy.VOLATILE) for profile in (PUBLISH_QOS, STREAM_QOS))


TIMING_MODES = ('lockstep', 'realtime')
