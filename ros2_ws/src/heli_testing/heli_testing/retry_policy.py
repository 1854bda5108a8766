"""When a failed real-time flight is flown again, and when it fails or ends not judged (no ROS import).

A separate-process real-time test flies the stack up to a few times (`attempts`). After a failed attempt
`decide` says what happens next (`Decision.outcome`):
- 'fail': the test fails at once, with what was measured;
- 'retry': the flight is flown again; only with evidence of the failure's kind (`KINDS`) that the cause lies
  outside the code under test, and every retry is counted (heli_testing.verdicts);
- 'not judged': the last attempt failed with such evidence, of a kind that says the flight measured nothing
  of the code (a starved host, an observer that lost samples): neither passed nor failed, and counted;
- for the kinds that name a known defect outside the code (an unserved restart, a stuck clean-up), the last
  attempt fails the test: when every attempt has it, it is a failure whatever its cause.
No kind is flown again without its evidence: an empty `evidence` is a failure at once. A defect that shows in
half the flights then fails the test in the first that shows it, unless that flight also carries the kind's
evidence (a blind retry would let it pass three attempts 87.5 % of the time).

The evidence of each kind:
- 'starved': `host_starvation.judge` explains every failure of the attempt from the run-queue wait of the
  stack's processes and the host's steal in the failure's window, of its size (never from a test's observers);
- 'observer_loss': the stack's own publisher counted more messages published than the observer received
  over the same span (`observer_loss`): the observer lost them, and its stream counts measure nothing;
- 'unserved_restart': the restarted node itself reports, in every /diagnostics report from some seconds after
  its restart on, that it never received a stream its live peer publishes, or the plant reports that it
  went on applying the dead controller's last command after the restarted one had started stepping;
- 'stuck_clean_up': the node's own clean-up dump (heli_runtime.node_main.StallDump, written STOP_DUMP_S after
  the stop signal, the process then ended with status 1) in its log: its clean-up hung inside rclpy;
- 'deaf_recorder': the recorder's own bag, closed at its clean stop, counts at most the first
  DEAF_RECORDER_MESSAGES messages of every stream of its vehicle, while the test counted the whole flight's
  commands from the same publishers: after its first samples the recorder received nothing at all, as
  if its shared-memory port had been given up (docs/timing_and_qos.md, "A restarted process and Fast DDS's
  shared memory"); a recorder that loses part of a flight is no such case;
- 'held_above_horizon': the model, integrated from a state the plant published after a controller's kill with
  the command the plant holds, keeps the helicopter within the attitude limit past the test's horizon (a
  command that happens to sit near the trim): the flight cannot show the crash it waits for.
A pause while a node's main thread slept in the kernel (host_starvation.blocked: neither running nor
waiting for a CPU) is no kind of its own: no starvation explains it, so it fails at once, the block named.
"""

import collections

from heli_testing.host_starvation import judge

RETRY, FAIL, NOT_JUDGED = 'retry', 'fail', 'not judged'
OUTCOMES = (RETRY, FAIL, NOT_JUDGED)
# kind: (what its evidence is, the outcome when the last attempt has it)
KINDS = {
    'starved': ("starvation of the stack's processes or the host in the failure's window, of its size",
                NOT_JUDGED),
    'observer_loss': ("the stack's publisher's own count of messages the observer did not receive", NOT_JUDGED),
    'unserved_restart': ("the restarted node's own reports that it never received a stream its live peer "
                         "publishes, or the plant's report that it applied the dead controller's command",
                         FAIL),
    'stuck_clean_up': ("the node's own clean-up dump in its log (its clean-up hung inside rclpy)", FAIL),
    'deaf_recorder': ("the recorder's own bag: at most the first few messages of every stream, while the "
                      "flight's commands were counted from the same publishers", FAIL),
    'held_above_horizon': ("the model's prediction, from the plant's own published state and the command it holds, "
                           "that the helicopter stays up beyond the test's horizon", NOT_JUDGED),
}

# A recorder that took no more than this many messages of each stream, and nothing after them (deaf_recorder).
DEAF_RECORDER_MESSAGES = 2

# outcome, kind, text (what the test prints or fails with), evidence (what allowed a retry; '' without)
Decision = collections.namedtuple('Decision', 'outcome kind text evidence')


def decide(kind, evidence, attempt, attempts, what=''):
    """The Decision after attempt `attempt` (1-based) of `attempts` failed with a failure of `kind`: 'retry'
    with `evidence` (a non-empty text) before the last attempt, the kind's last outcome at the last, and
    'fail' at once without evidence. `what` describes the failure."""
    if kind not in KINDS:
        raise ValueError(f"retry kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    if not 1 <= attempt <= attempts:
        raise ValueError(f'attempt {attempt} of {attempts}')
    what = what or kind
    evidence = (evidence or '').strip()
    if not evidence:
        return Decision(FAIL, kind, f'{what}\n(attempt {attempt}: no evidence that the cause lies outside the code; '
                                    f'a retry of kind {kind} needs {KINDS[kind][0]})', '')
    told = what if evidence == what else f'{what}; evidence: {evidence}'
    if attempt < attempts:
        return Decision(RETRY, kind, f'attempt {attempt} of {attempts}, {kind}: {told}; flown again', evidence)
    if KINDS[kind][1] == NOT_JUDGED:
        return Decision(NOT_JUDGED, kind, f'all {attempts} attempts failed with evidence of kind {kind}; the last: '
                                          f'{told}', evidence)
    return Decision(FAIL, kind, f'{told}\n(of kind {kind} on the last of {attempts} attempts: a failure whatever its '
                                'cause)', evidence)


def decide_starved(failures, samples, steal_samples, attempt, attempts, **judging):
    """The Decision after an attempt with `failures` (host_starvation.Failure): explained by starvation
    (host_starvation.judge on the stack's run-queue `samples` and the host's `steal_samples`) or failed."""
    if not failures:
        raise ValueError('decide_starved: no failure to judge')
    explained, verdict = judge(failures, samples, steal_samples, **judging)
    if not explained:
        return Decision(FAIL, 'starved', f'{verdict}\n(attempt {attempt}: no starvation in its window explains it)',
                        '')
    return decide('starved', verdict, attempt, attempts, verdict)


def observer_loss(received, published, tolerance, what='references', observer='the observer'):
    """(evidence, share lost) when `observer` received fewer than `published` (the publisher's own count of
    what it published over the same span) by more than `tolerance` of them, else None."""
    if published <= 0 or received >= published * (1 - tolerance):
        return None
    lost = published - received
    return (f'{observer} received {received} of the {published} {what} their publisher counted as published over '
            f'the same span: it lost {lost} ({100 * lost / published:.1f} %)'), lost / published


def published_between(reports, name, key, start_ns, end_ns):
    """(first stamp, last stamp, count published between them) from the /diagnostics `reports` ((stamp ns,
    node name, {key: value}) in any order) of node `name`: its counter `key` in the last report stamped at
    or before `start_ns` and the first at or after `end_ns`; None when either is missing."""
    mine = sorted((stamp, values) for stamp, n, values in reports if n == name and str(values.get(key, '')).isdigit())
    before = [(stamp, int(values[key])) for stamp, values in mine if stamp <= start_ns]
    after = [(stamp, int(values[key])) for stamp, values in mine if stamp >= end_ns]
    if not before or not after:
        return None
    (t0, c0), (t1, c1) = before[-1], after[0]
    return t0, t1, c1 - c0


def deaf_recorder(counts, streams, commands, flight_commands):
    """The evidence, or None, that a recorder went deaf after its first samples: `counts` ({topic: messages},
    as its bag's metadata holds them) gives each of `streams` (topic names) at most DEAF_RECORDER_MESSAGES
    messages, while `commands` (counted by the test from the same publishers) reached `flight_commands`."""
    if commands < flight_commands or not streams or any(counts.get(t, 0) > DEAF_RECORDER_MESSAGES for t in streams):
        return None
    got = ', '.join(f'{topic} {counts.get(topic, 0)}' for topic in streams)
    return f'the recorder took {got} and nothing after them, while {commands} commands of the flight were counted'
