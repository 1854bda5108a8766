"""heli_report: the paper's figures 1-3 (PNG) and the metrics JSON from a rosbag2 bag of the heli stack.

The bag becomes the Trajectory the harness would have produced (heli_bags.stack.read_trajectory),
then goes through the same write_run_outputs as heli_offline and heli_run: same metrics, same figures.
The scenario (metrics window, titles) comes from the bag's custom_data.

    heli_report out/ros2-lockstep-paper-rise-500Hz/bag --out report/ --start 10 --end 60 --units rad
"""

import sys
from pathlib import Path

from heli_offline.run_outputs import CliParser, fail, guarded, report, write_run_outputs

from heli_bags.errors import BagError
from heli_bags.metadata import bag_scenario
from heli_bags.reader import open_bag
from heli_bags.stack import read_trajectory


def build_parser():
    parser = CliParser(prog='heli_report', description=__doc__)
    parser.add_argument('bag', help='bag folder (with metadata.yaml) or .mcap file')
    parser.add_argument('--out', help='output folder (default: <bag>_report next to the bag)')
    parser.add_argument('--start', type=float, help='first time kept, s (time axis of the run)')
    parser.add_argument('--end', type=float, help='last time kept, s')
    parser.add_argument('--units', choices=('deg', 'rad'), default='deg', help='figure units')
    parser.add_argument('--no-figures', action='store_true', help='metrics.json and trajectory.npz only')
    parser.add_argument('--recover', action='store_true',
                        help='read a bag whose recording was killed (no MCAP footer): its complete chunks')
    return parser


def bag_sibling(bag_path, suffix):
    """The path beside the bag named after it: the bag folder's (or .mcap file's stem's) name + `suffix`."""
    bag_path = Path(bag_path)
    base = bag_path.parent / bag_path.stem if bag_path.suffix == '.mcap' else bag_path
    return Path(str(base).rstrip('/') + suffix)


def default_out_dir(bag_path):
    return bag_sibling(bag_path, '_report')


def bag_outputs(bag_path, out_dir, start=None, end=None, units='deg', figures=True, recover=False):
    """Read the bag, write the run outputs; returns (metrics doc, bag note or None)."""
    with open_bag(bag_path, recover=recover) as bag:
        traj = read_trajectory(bag)
        scenario = bag_scenario(bag, traj)
        note = bag.note
    if start is not None or end is not None:
        if start is not None and end is not None and end < start:
            raise ValueError(f'--end {end:g} is before --start {start:g}')
        traj = traj.window(start, end)
        if len(traj.t) == 0:
            raise ValueError(f'{bag_path}: no control tick in the window [{start}, {end}] s')
        traj.meta['window'] = [start, end]
    doc = write_run_outputs(traj, scenario, out_dir, units=units, figures=figures)
    return doc, note


@guarded
def main(argv=None):
    args = build_parser().parse_args(argv)
    out_dir = Path(args.out) if args.out else default_out_dir(args.bag)
    try:
        doc, note = bag_outputs(args.bag, out_dir, args.start, args.end, args.units, not args.no_figures,
                                args.recover)
    except BagError as exc:
        fail(str(exc))
    if note:
        print(f'warning: {note}', file=sys.stderr)
    report(doc, out_dir, figures=not args.no_figures)
    return 0


if __name__ == '__main__':
    sys.exit(main())
