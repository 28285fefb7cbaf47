"""Place upright cylinders in the simulator from a shell: /mujoco_sim/set_obstacles.

    set_obstacles X Y RADIUS HEIGHT [VX VY] [, X Y RADIUS HEIGHT [VX VY]]...
    set_obstacles --clear

Each cylinder stands on the ground in base_link: its centre X, Y [m], its RADIUS [m] and HEIGHT
[m], and a constant ground velocity VX, VY [m/s] (default 0: a fixed pole; about 1.4 m/s: a
person walking). Cylinders are separated by commas (a comma alone or at the end of a number).
The request replaces every obstacle; --clear removes them all. Prints the simulator's answer.

Exit status 0 when the simulator placed them, 1 when it refused (its message says why), 2 on a
bad command line or when the service could not be reached.
"""
import sys
from typing import List, Optional, Sequence

from excavator_common.spin import background_node
from excavator_interfaces.srv import SetObstacles

SERVICE = '/mujoco_sim/set_obstacles'
USAGE = ('usage: set_obstacles.sh X Y RADIUS HEIGHT [VX VY] [, X Y RADIUS HEIGHT [VX VY]]... | '
         '--clear  [--timeout S]')


def parse(args: Sequence[str]) -> List[List[float]]:
    """Split the arguments into cylinders of 6 values (x, y, radius, height, vx, vy).

    Raises ValueError with a sentence for the user.
    """
    groups, text = [], ' '.join(args)
    for k, part in enumerate(text.split(',')):
        words = part.split()
        if not words:
            raise ValueError(f'cylinder {k} is empty (two commas in a row, or one at the end?)')
        try:
            values = [float(w) for w in words]
        except ValueError:
            raise ValueError(f'cylinder {k}: {part.strip()!r} is not a list of numbers')
        if len(values) not in (4, 6):
            raise ValueError(f'cylinder {k}: {len(values)} numbers ({part.strip()}); give X Y '
                             'RADIUS HEIGHT and optionally VX VY (4 or 6)')
        groups.append(values + [0.0] * (6 - len(values)))
    return groups


def request_of(groups: List[List[float]]) -> SetObstacles.Request:
    req = SetObstacles.Request()
    columns = list(zip(*groups)) if groups else [()] * 6
    req.x, req.y, req.radius, req.height, req.vx, req.vy = (list(c) for c in columns)
    return req


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    timeout = 30.0
    if '-h' in args or '--help' in args:
        print(__doc__.strip())
        return 0
    if '--timeout' in args:
        i = args.index('--timeout')
        try:
            timeout = float(args[i + 1])
        except (IndexError, ValueError):
            print(f'set_obstacles: --timeout needs a number of seconds\n{USAGE}',
                  file=sys.stderr)
            return 2
        del args[i:i + 2]
    if args == ['--clear']:
        groups = []
    elif not args or '--clear' in args:
        print(f'set_obstacles: give cylinders or --clear alone\n{USAGE}', file=sys.stderr)
        return 2
    else:
        try:
            groups = parse(args)
        except ValueError as exc:
            print(f'set_obstacles: {exc}\n{USAGE}', file=sys.stderr)
            return 2
    # A client of the simulated graph only: sim time.
    with background_node('set_obstacles_cli', use_sim_time=True) as node:
        client = node.create_client(SetObstacles, SERVICE)
        if not client.wait_for_service(timeout_sec=timeout):
            print(f'{SERVICE} is not available after {timeout:.0f} s: is scripts/start_sim.sh '
                  'running on this ROS_DOMAIN_ID?', file=sys.stderr)
            return 2
        res = client.call(request_of(groups), timeout_sec=timeout)
    if res is None:
        print(f'{SERVICE} did not answer within {timeout:.0f} s', file=sys.stderr)
        return 2
    print(('OK: ' if res.success else 'REFUSED: ') + res.message)
    return 0 if res.success else 1


if __name__ == '__main__':
    sys.exit(main())
