"""The resident memory (RSS) of the graph's processes, from /proc, for the endurance runs.

The graph's supervisor (scripts/lib/procs.sh) writes each child's pid to $PROCS_LOG_DIR/NAME.pid
(a respawned child's new pid replaces it). A child is a start script and the processes it starts:
the simulator's is the physics, the lasers and the stereo camera. `sample` walks each tree and
names every process that is not a shell (a supervisor, a start script): 'sim/stereo_node'.
"""
from pathlib import Path
from typing import Dict, Iterable, List, Mapping, Optional

SHELLS = {'bash', 'sh', 'dash', 'sed', 'setsid', 'env', 'sleep', 'flock'}


def _children(proc: Path) -> Dict[int, List[int]]:
    kids: Dict[int, List[int]] = {}
    for d in proc.iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / 'stat').read_text()
        except OSError:
            continue                      # it ended meanwhile
        # pid (comm) state ppid ...: comm may hold spaces and parentheses
        ppid = int(stat[stat.rindex(')') + 2:].split()[1])
        kids.setdefault(ppid, []).append(int(d.name))
    return kids


def _name(proc: Path, pid: int) -> Optional[str]:
    """The program's name: a Python script's file name, else the executable's."""
    try:
        argv = (proc / str(pid) / 'cmdline').read_bytes().split(b'\0')
    except OSError:
        return None
    argv = [a.decode(errors='replace') for a in argv if a]
    if not argv:
        return None
    exe = Path(argv[0]).name
    if exe.startswith('python') and len(argv) > 1:
        exe = Path(argv[1]).name if argv[1] != '-m' or len(argv) < 3 else argv[2]
    return exe


def rss_mib(proc: Path, pid: int) -> Optional[float]:
    try:
        for line in (proc / str(pid) / 'status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None                           # a zombie has no VmRSS


def tree(pid: int, kids: Mapping[int, List[int]]) -> List[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo.extend(kids.get(p, ()))
    return out


def sample(log_dir: Path, extra: Iterable[int] = (), proc: Path = Path('/proc')
           ) -> Dict[str, float]:
    """{'child/program': RSS in MiB} for every supervised child in log_dir (its NAME.pid) and
    its descendants, shells left out, and for the pids in extra ('self/program'). Two processes
    of one name in a tree are 'name', 'name#2'."""
    kids = _children(proc)
    roots = [(f.stem, f) for f in sorted(Path(log_dir).glob('*.pid'))]
    out: Dict[str, float] = {}

    def add(tag: str, pids: Iterable[int]) -> None:
        for p in pids:
            name, rss = _name(proc, p), rss_mib(proc, p)
            if name is None or rss is None or name in SHELLS:
                continue
            key, k = f'{tag}/{name}', 2
            while key in out:
                key, k = f'{tag}/{name}#{k}', k + 1
            out[key] = rss

    for tag, f in roots:
        try:
            pid = int(f.read_text().split()[0])
        except (OSError, ValueError, IndexError):
            continue
        add(tag, tree(pid, kids))
    add('self', extra)
    return out


def flatness(series: Mapping[str, List[Optional[float]]], start: int) -> Dict[str, Dict]:
    """Per process: its RSS at sample `start` (the reference), the least and the most from then
    on, and the spread (most - least) over the reference. A process missing at some sample (it
    was restarted) is judged over what there is."""
    out = {}
    for name, values in series.items():
        v = [x for x in values[start:] if x is not None]
        if not v:
            continue
        ref = v[0]
        out[name] = {'ref_mib': ref, 'min_mib': min(v), 'max_mib': max(v),
                     'spread': (max(v) - min(v)) / ref if ref > 0 else float('inf'),
                     'n': len(v)}
    return out
