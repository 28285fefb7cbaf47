"""Where the model files live, installed or in the source tree (no rclpy)."""
from pathlib import Path

PACKAGE = 'excavator_description'


def share_dir() -> Path:
    """Return the package's share directory, falling back to the source tree.

    The install space is preferred so that an installed workspace uses installed files; the
    source tree keeps plain pytest runs working before `colcon build`.
    """
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory(PACKAGE))
        if (share / 'mjcf').is_dir():
            return share
    except Exception:  # noqa: BLE001 - not installed or no AMENT_PREFIX_PATH: use the source
        pass
    return Path(__file__).resolve().parent.parent


def model_path(name: str = 'excavator.xml') -> Path:
    """Return the path of an MJCF file of this package (default: the machine alone)."""
    path = share_dir() / 'mjcf' / name
    if not path.is_file():
        raise FileNotFoundError(f'MJCF file {path} does not exist; is {PACKAGE} installed?')
    return path


def scene_path() -> Path:
    """Return the path of the simulated site (machine, truck, ground)."""
    return model_path('scene.xml')
