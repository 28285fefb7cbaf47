"""Parameter defaults from config/control.yaml, the one place that holds their values (no rclpy).

The nodes declare each parameter with the value that control.yaml gives it, read from the copy
installed in share/excavator_control/config (ament_index), so that a node started without
--params-file gets the same values as one started by scripts/start_control.sh, and a value
changes in one place. The code keeps what a value means: description, unit, range, checks.

    d = Defaults('joint_controller')
    d.numbers('kp', 4)     # [4000000.0, ...], or ValueError naming the file and the key

Outside an installed workspace (a source checkout on PYTHONPATH) it reads the package's own
config/control.yaml.
"""
import math
from pathlib import Path
from typing import Any, Dict, List, Optional

import yaml

PACKAGE = 'excavator_control'
FILE = 'control.yaml'


def config_path() -> Path:
    """The control.yaml that the nodes' defaults come from."""
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory(PACKAGE))
        path = share / 'config' / FILE
        if path.is_file():
            return path
    except (ImportError, LookupError, ValueError):
        pass  # not installed in an ament prefix: the source tree's copy
    return Path(__file__).resolve().parents[1] / 'config' / FILE


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) \
        and math.isfinite(float(value))


class Defaults:
    """The ros__parameters of one node in control.yaml, with typed, checked reads."""

    def __init__(self, node: str, path: Optional[Path] = None):
        self.node = node
        self.path = Path(path) if path is not None else config_path()
        try:
            data = yaml.safe_load(self.path.read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise ValueError(f'cannot read the parameter defaults in {self.path}: {exc}') \
                from None
        section = (data or {}).get(node, {}) if isinstance(data, dict) else {}
        values = section.get('ros__parameters') if isinstance(section, dict) else None
        if not isinstance(values, dict):
            raise ValueError(f'{self.path} has no {node}: ros__parameters: section')
        self.values: Dict[str, Any] = values

    def _get(self, name: str) -> Any:
        if name not in self.values:
            raise ValueError(f'{self.path} gives no default for {self.node}.{name}')
        return self.values[name]

    def _bad(self, name: str, what: str) -> ValueError:
        return ValueError(f'{self.path}: {self.node}.{name} must be {what}, got '
                          f'{self.values[name]!r}')

    def number(self, name: str) -> float:
        value = self._get(name)
        if not _number(value):
            raise self._bad(name, 'a finite number')
        return float(value)

    def numbers(self, name: str, n: Optional[int] = None) -> List[float]:
        value = self._get(name)
        if not isinstance(value, list) or not all(_number(v) for v in value) or \
                (n is not None and len(value) != n):
            raise self._bad(name, f'a list of {n if n is not None else "some"} finite numbers')
        return [float(v) for v in value]

    def flag(self, name: str) -> bool:
        value = self._get(name)
        if not isinstance(value, bool):
            raise self._bad(name, 'true or false')
        return value

    def string(self, name: str) -> str:
        value = self._get(name)
        if not isinstance(value, str):
            raise self._bad(name, 'a string')
        return value

    def strings(self, name: str) -> List[str]:
        value = self._get(name)
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise self._bad(name, 'a list of strings')
        return list(value)
