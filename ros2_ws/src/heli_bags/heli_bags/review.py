"""heli_review: one self-contained HTML page reviewing a flight recorded in a bag.

The page holds, in order: a summary (scenario, law, duration, timing, RMS and max |e1| per axis computed
as `heli_report` computes them, divergence, seeds, git revision, whether the bag was closed or read with
--recover and what that kept, the command that replays the flight), the paper's figures 1-3 as interactive
plotly charts, the period and delay statistics of each stream, the diagnostics and failsafe timeline, the
parameter changes in flight and the refused commands. The plotly library is embedded in the page, so it
opens without a network.

    heli_review out/ros2-lockstep-paper-rise-500Hz/bag --out flight.html
"""

import math
import os
import shlex
import sys
from pathlib import Path

import numpy as np

from heli_offline.html_page import plotly_div, render_page
from heli_offline.metrics import AXES, SERVOS, compute_metrics
from heli_offline.run_outputs import CliParser, controller_label, fail, guarded
from heli_runtime.topics import SERVO_COMMAND
from heli_runtime.wire import WireFormatError, serialized_stamp_ns

from heli_bags.errors import BagError, one_line
from heli_bags.metadata import bag_scenario
from heli_bags.msgtypes import COMMAND_TYPE, DIAGNOSTICS, PARAMETER_EVENTS, typestore
from heli_bags.reader import open_bag
from heli_bags.report import bag_sibling
from heli_bags.stack import find_namespace, read_trajectory, stack_topic, stamp_ns

TEMPLATE = 'review.html.j2'
LEVELS = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}
MODES = {0: 'ACTIVE', 1: 'NEUTRAL'}
# The plant's counters of servo commands it refused, one key per reason ('refused commands: unsigned').
REFUSED = 'refused commands'
# A trace holds at most this many points; a longer flight is shown every n-th sample (said on the page).
MAX_POINTS = 20000


def build_parser():
    parser = CliParser(prog='heli_review', description=__doc__)
    parser.add_argument('bag', help='bag folder (with metadata.yaml) or .mcap file')
    parser.add_argument('--out', help='HTML file to write (default: <bag>_review.html next to the bag)')
    parser.add_argument('--recover', action='store_true',
                        help='read a bag whose recording was killed (no MCAP footer): its complete chunks')
    return parser


def default_out_file(bag_path):
    return bag_sibling(bag_path, '_review.html')


# ----- statistics of the streams -------------------------------------------------------------------

def _stats_ms(values_ns):
    """mean, p50, p99, max of integer-ns samples, in ms (None where there is no sample)."""
    if len(values_ns) == 0:
        return None
    a = np.asarray(values_ns, dtype=float) * 1e-6
    return {'mean': float(a.mean()), 'p50': float(np.percentile(a, 50)), 'p99': float(np.percentile(a, 99)),
            'max': float(a.max())}


def _has_header(msgtype):
    fields = typestore().fielddefs.get(msgtype, ((), ()))[1]
    return bool(fields) and fields[0][0] == 'header'


def stream_timing(bag, namespace):
    """Per stamped stream: message count, period of the header stamps and of the log times, and the lag of
    each log time behind its stamp; for servo_command also the delay from measurement_stamp to its stamp."""
    topics = sorted(t for t, info in bag.topics.items() if t != DIAGNOSTICS and _has_header(info.msgtype))
    stamps = {t: [] for t in topics}
    logs = {t: [] for t in topics}
    command_topic = stack_topic(namespace, SERVO_COMMAND)
    delays = []
    for topic, log_ns, data in bag.messages(topics=topics):
        try:
            stamps[topic].append(serialized_stamp_ns(data, topic))
        except WireFormatError as exc:
            raise BagError(f'{bag.mcap_path}: {one_line(exc)}') from None
        logs[topic].append(log_ns)
        if topic == command_topic and bag.topics[topic].msgtype == COMMAND_TYPE:
            cmd = bag.decode(topic, data)
            delays.append(stamp_ns(cmd.header.stamp) - stamp_ns(cmd.measurement_stamp))
    rows = []
    for t in topics:
        s, lg = np.asarray(stamps[t], dtype=np.int64), np.asarray(logs[t], dtype=np.int64)
        rows.append({'topic': t, 'count': len(s), 'stamp_period': _stats_ms(np.diff(s)),
                     'log_period': _stats_ms(np.diff(lg)), 'lag': _stats_ms(lg - s),
                     'delay': _stats_ms(delays) if t == command_topic else None})
    return rows


# ----- diagnostics, failsafe, refused commands -----------------------------------------------------

def diagnostics_review(bag, t0_ns, namespace):
    """(timeline, refused, final): each node's level changes with their messages and the servo_command
    mode changes, in time order; the refused-command counters by reason at their last report; and each
    node's last key/values."""
    timeline, last_level, final = [], {}, {}
    if DIAGNOSTICS in bag.topics:
        for _, log_ns, data in bag.messages(topics=[DIAGNOSTICS]):
            for status in bag.decode(DIAGNOSTICS, data).status:
                level = int.from_bytes(status.level, 'little') if isinstance(status.level, bytes) else int(
                    status.level)
                final[status.name] = {kv.key: kv.value for kv in status.values}
                if last_level.get(status.name) != (level, status.message):
                    last_level[status.name] = (level, status.message)
                    timeline.append({'t': (log_ns - t0_ns) * 1e-9, 'source': status.name,
                                     'level': LEVELS.get(level, str(level)), 'message': status.message})
    command_topic = stack_topic(namespace, SERVO_COMMAND)
    if command_topic in bag.topics and bag.topics[command_topic].msgtype == COMMAND_TYPE:
        mode = None
        for _, log_ns, data in bag.messages(topics=[command_topic]):
            cmd = bag.decode(command_topic, data)
            if cmd.mode != mode:
                mode = cmd.mode
                timeline.append({'t': (log_ns - t0_ns) * 1e-9, 'source': f'{command_topic} mode',
                                 'level': 'OK' if mode == 0 else 'WARN',
                                 'message': f'{MODES.get(mode, mode)} (link {cmd.link_id})'})
    timeline.sort(key=lambda row: row['t'])
    refused = [{'node': node, 'reason': key[len(REFUSED):].strip(' :()'), 'count': value}
               for node, values in sorted(final.items()) for key, value in values.items()
               if key.startswith(REFUSED)]
    return timeline, refused, final


# ----- parameters ----------------------------------------------------------------------------------

def parameter_text(value):
    """A rcl_interfaces/ParameterValue as text (its type decides the field)."""
    fields = {1: 'bool_value', 2: 'integer_value', 3: 'double_value', 4: 'string_value', 5: 'byte_array_value',
              6: 'bool_array_value', 7: 'integer_array_value', 8: 'double_array_value', 9: 'string_array_value'}
    name = fields.get(int(value.type))
    if name is None:
        return 'not set'
    v = getattr(value, name)
    if name.endswith('array_value'):
        return '[' + ', '.join(f'{x:.6g}' if isinstance(x, float) else str(x) for x in list(v)) + ']'
    return f'{v:.6g}' if isinstance(v, float) else repr(v) if isinstance(v, str) else str(v)


def parameter_changes(bag, t0_ns):
    """(changes, declared): each changed or deleted parameter in time order with its previous value where a
    declaration or an earlier change told it; the number of declarations seen."""
    if PARAMETER_EVENTS not in bag.topics:
        return [], 0
    known, changes, declared = {}, [], 0
    for _, log_ns, data in bag.messages(topics=[PARAMETER_EVENTS]):
        event = bag.decode(PARAMETER_EVENTS, data)
        for p in event.new_parameters:
            known[(event.node, p.name)] = parameter_text(p.value)
            declared += 1
        t = (log_ns - t0_ns) * 1e-9
        for p, new in [(p, parameter_text(p.value)) for p in event.changed_parameters] + [
                (p, 'deleted') for p in event.deleted_parameters]:
            changes.append({'t': t, 'node': event.node, 'name': p.name,
                            'old': known.get((event.node, p.name), 'unknown'), 'new': new})
            known[(event.node, p.name)] = new
    return changes, declared


# ----- figures -------------------------------------------------------------------------------------

def figures(traj):
    """The paper's figures 1-3 as HTML divs (plotly, its library not included), and the sample stride."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots
    stride = max(1, math.ceil(len(traj.t) / MAX_POINTS))
    t = traj.t[::stride]
    deg = 180.0 / math.pi
    specs = [
        ('Fig. 1: attitude and reference', [(traj.eta_r, 'reference', 'black', 'dash'),
                                            (traj.eta, 'actual', '#1f77b4', 'solid')], deg, 'deg', AXES),
        ('Fig. 2: tracking error e1 = eta_r - eta', [(traj.e1, 'e1', '#d62728', 'solid')], deg, 'deg', AXES),
        ('Fig. 3: servo inputs', [(traj.delta, 'delta', '#2ca02c', 'solid')], 1.0, 'servo units', SERVOS),
    ]
    divs = []
    for title, series, scale, unit, labels in specs:
        fig = make_subplots(rows=3, cols=1, shared_xaxes=True, vertical_spacing=0.04)
        for i, label in enumerate(labels):
            for values, name, color, dash in series:
                fig.add_trace(go.Scatter(x=t, y=values[::stride, i] * scale, name=name, legendgroup=name,
                                         showlegend=i == 0, mode='lines', line={'color': color, 'dash': dash,
                                                                                'width': 1.2}), row=i + 1, col=1)
            fig.update_yaxes(title_text=f'{label} [{unit}]', row=i + 1, col=1)
            if traj.divergence_time is not None:
                fig.add_vline(x=traj.divergence_time, line={'color': 'red', 'dash': 'dot'}, row=i + 1, col=1)
        fig.update_xaxes(title_text='t [s]', row=3, col=1)
        fig.update_layout(title=title, height=650, margin={'l': 70, 'r': 20, 't': 50, 'b': 40})
        divs.append(plotly_div(fig))
    return divs, stride


# ----- the page ------------------------------------------------------------------------------------

def replay_command(bag_path, timing):
    quoted = shlex.quote(str(bag_path))
    if timing == 'lockstep':
        return f'./heli regression {quoted}', 'recomputes every command of the flight: 0 difference expected'
    return (f'./heli regression {quoted}',
            'recomputes every command from the measurement and reference it names: 0 difference expected at '
            'the recorded gains (./heli replay republishes the recorded topics)')


def recovery_summary(bag):
    """None for a bag closed cleanly; for one read with --recover (no MCAP footer), what was kept: the
    messages of its complete chunks, and the bytes up to the end of the last complete record."""
    if not bag.recovered:
        return None
    return {'messages': bag.message_count, 'chunks': bag.recovered_chunks, 'bytes': bag.recovered_bytes,
            'size': bag.mcap_path.stat().st_size}


def review_context(bag_path, recover=False):
    """Everything the template shows, read from the bag (BagError if it cannot be used)."""
    with open_bag(bag_path, recover=recover) as bag:
        traj = read_trajectory(bag)
        scenario = bag_scenario(bag, traj)
        namespace = find_namespace(bag)
        timing = traj.meta['timing']
        t0_ns = bag.start_ns
        span_s = (bag.end_ns - bag.start_ns) * 1e-9
        streams = stream_timing(bag, namespace)
        timeline, refused, final = diagnostics_review(bag, t0_ns, namespace)
        changes, declared = parameter_changes(bag, t0_ns)
        seeds = bag.custom_json('seeds') or {}
        revision = bag.custom_data.get('git_revision', 'not recorded')
        note = bag.note
        recovery = recovery_summary(bag)
    metrics = compute_metrics(traj, scenario.metrics_window)
    axes = [{'name': a, 'rms': _fmt5(metrics['axes'][a]['rms_e1_deg']),
             'max': _fmt5(metrics['axes'][a]['max_abs_e1_deg'])} for a in AXES]
    divs, stride = figures(traj)
    command, command_note = replay_command(bag_path, timing)
    return {
        'bag': str(bag_path), 'scenario': scenario.name, 'law': getattr(scenario.law, 'name', '?'),
        'controller': controller_label(scenario), 'control_rate': scenario.control_rate,
        'duration': metrics['simulated_s'], 'span': span_s, 'timing': timing,
        'metrics': metrics, 'axes': axes, 'seeds': seeds, 'revision': revision,
        'replay': command, 'replay_note': command_note, 'note': note,
        'figures': divs, 'stride': stride, 'ticks': len(traj.t), 'drawn': len(traj.t[::stride]),
        'streams': streams, 'timeline': timeline, 'refused': refused, 'final': final, 'changes': changes,
        'declared': declared, 'recovery': recovery,
    }


def _fmt5(x):
    """A metric as `heli_report` prints it."""
    return 'n/a' if x is None else f'{x:.5f}'


def render(context):
    return render_page(Path(__file__).parent / 'templates', TEMPLATE, context,
                       filters={'ms': lambda x: '' if x is None else f'{x:.3f}'})


def write_review(bag_path, out_file, recover=False):
    """Read the bag and write the page; nothing is written when the bag cannot be used."""
    context = review_context(bag_path, recover)
    html = render(context)
    out_file = Path(out_file)
    out_file.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_file.with_name(out_file.name + '.tmp')
    tmp.write_text(html, encoding='utf-8')
    os.replace(tmp, out_file)
    return context


@guarded
def main(argv=None):
    args = build_parser().parse_args(argv)
    out_file = Path(args.out) if args.out else default_out_file(args.bag)
    try:
        context = write_review(args.bag, out_file, args.recover)
    except BagError as exc:
        fail(str(exc))
    if context['note']:
        print(f"warning: {context['note']}", file=sys.stderr)
    print(f'review: {out_file} ({out_file.stat().st_size / 1e6:.1f} MB)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
