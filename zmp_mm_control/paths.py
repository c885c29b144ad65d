"""Where the package's installed files (urdf/, config/) are.

Found the same way in a colcon workspace and in a pip venv: through the ament index
(``share/zmp_mm_control``). The PyPI ROS wheels keep their index under the venv prefix, so that
prefix is searched too. A development checkout (editable install) falls back to the source tree.
"""
import os
import sys
from pathlib import Path

PACKAGE = 'zmp_mm_control'


def share_directory() -> Path:
    """The package's share directory: contains ``urdf/`` and ``config/``."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    for prefix in prefixes:
        candidate = Path(prefix) / 'share' / PACKAGE
        marker = Path(prefix) / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
        if marker.exists() and (candidate / 'urdf').is_dir():
            return candidate
    source_root = Path(__file__).resolve().parent.parent
    if (source_root / 'package.xml').exists() and (source_root / 'urdf').is_dir():
        return source_root
    raise FileNotFoundError(
        f"cannot find the share directory of '{PACKAGE}': not in the ament index under "
        f"{prefixes} and not a source checkout")


def urdf_path(name: str = 'mobile_manipulator.urdf') -> Path:
    return share_directory() / 'urdf' / name


def config_path(name: str) -> Path:
    return share_directory() / 'config' / name


def scenario_path(name_or_path: str) -> Path:
    """A scenario by name (``paper`` -> config/scenarios/paper.yaml) or by path."""
    p = Path(name_or_path)
    if p.suffix in ('.yaml', '.yml') and p.exists():
        return p
    candidate = share_directory() / 'config' / 'scenarios' / f'{name_or_path}.yaml'
    if candidate.exists():
        return candidate
    raise FileNotFoundError(f"scenario '{name_or_path}': no such file and no "
                            f"config/scenarios/{name_or_path}.yaml")
