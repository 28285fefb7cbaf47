"""On-disk library of learned primitives: one readable JSON file per primitive.

A library is a directory holding ``<name>.json`` files.  Each file has:

    format_version  int, currently 1
    name            the primitive's name (equal to the file name without .json)
    dims            dimension names, e.g. ["x", "y", "z", "q"]
    weights         n_dims x n_basis
    K, D, alpha     transformation and canonical system constants
    centers, widths kernel centres c_i and widths h_i (n_basis each)
    tau             mean demonstration duration [s]
    x0, g           start and goal of the first demonstration
    demo_x0s, demo_gs  starts and goals of all demonstrations
    sources         where the demonstrations came from (e.g. rosbag paths)
    fit_rms         per-dimension RMS reproduction error of the first demo (null if unknown)
    n_samples       samples used by the regression
    created         ISO 8601 time (UTC) of writing
    metadata        free-form JSON object

Floats are written with Python's shortest round-trip repr, so a saved and reloaded
primitive plans bit-for-bit identically.
"""

from datetime import datetime, timezone
import json
import os
from pathlib import Path
import re
import tempfile
from typing import Dict, Iterable, List, Optional, Tuple, Union

import numpy as np

from .dmp import DMP

FORMAT_VERSION = 1
NAME_PATTERN = re.compile(r'^[A-Za-z][A-Za-z0-9_]{0,63}$')
REQUIRED_FIELDS = ('format_version', 'name', 'dims', 'weights', 'K', 'D', 'alpha',
                   'centers', 'widths', 'tau', 'x0', 'g', 'demo_x0s', 'demo_gs',
                   'sources', 'fit_rms', 'n_samples', 'created', 'metadata')
PathLike = Union[str, os.PathLike]


def validate_name(name: str) -> str:
    """Return name if it is a safe primitive name, else raise ValueError.

    Names become file names, so only letters, digits and '_' are allowed (starting with
    a letter, at most 64 characters): no path separators, dots or traversal.
    """
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        raise ValueError(f'invalid primitive name {name!r}: use 1-64 characters, letters, '
                         f'digits and "_", starting with a letter (e.g. "load_truck_left").')
    return name


def primitive_to_dict(name: str, dmp: DMP, sources: Iterable[str] = (),
                      metadata: Optional[dict] = None) -> dict:
    """Return the JSON-ready content of one primitive file."""
    validate_name(name)
    sources = list(sources)
    if not all(isinstance(item, str) for item in sources):
        raise ValueError('sources must be a list of strings (e.g. rosbag paths).')
    metadata = {} if metadata is None else metadata
    if not isinstance(metadata, dict):
        raise ValueError(f'metadata must be a dict, got {type(metadata).__name__}.')
    fit_rms = dmp.fit_rms.tolist() if np.all(np.isfinite(dmp.fit_rms)) else None
    return {
        'format_version': FORMAT_VERSION,
        'name': name,
        'dims': list(dmp.dims),
        'weights': dmp.weights.tolist(),
        'K': dmp.K,
        'D': dmp.D,
        'alpha': dmp.alpha,
        'centers': dmp.centers.tolist(),
        'widths': dmp.widths.tolist(),
        'tau': dmp.tau,
        'x0': dmp.x0.tolist(),
        'g': dmp.g.tolist(),
        'demo_x0s': [v.tolist() for v in dmp.demo_x0s],
        'demo_gs': [v.tolist() for v in dmp.demo_gs],
        'sources': sources,
        'fit_rms': fit_rms,
        'n_samples': int(dmp.n_samples),
        'created': datetime.now(timezone.utc).isoformat(timespec='seconds'),
        'metadata': metadata,
    }


def _to_json_text(content: dict) -> str:
    """JSON with one top-level field per line and one weight row per line."""
    lines = []
    for key, value in content.items():
        if key == 'weights':
            rows = ',\n'.join('    ' + json.dumps(row, allow_nan=False) for row in value)
            text = '[\n' + rows + '\n  ]'
        else:
            text = json.dumps(value, allow_nan=False, sort_keys=True)
        lines.append(f'  {json.dumps(key)}: {text}')
    return '{\n' + ',\n'.join(lines) + '\n}\n'


def save_primitive(directory: PathLike, name: str, dmp: DMP,
                   sources: Optional[Iterable[str]] = None,
                   metadata: Optional[dict] = None) -> Path:
    """Write <directory>/<name>.json atomically and return its path.

    The file is written to a temporary file in the same directory, flushed to disk and
    renamed over the target, so readers never see a half-written primitive.
    """
    content = primitive_to_dict(name, dmp, sources or (), metadata)
    try:
        text = _to_json_text(content)
    except (TypeError, ValueError) as error:
        raise ValueError(f'primitive {name!r} cannot be saved: {error} (metadata must be '
                         f'JSON-serialisable and all numbers finite).') from None
    folder = Path(directory)
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f'{name}.json'
    handle, tmp_name = tempfile.mkstemp(dir=folder, prefix=f'.{name}.', suffix='.tmp')
    try:
        with os.fdopen(handle, 'w', encoding='utf-8') as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp_name, target)
    except BaseException:
        if os.path.exists(tmp_name):
            os.unlink(tmp_name)
        raise
    return target


def primitive_from_dict(content: dict, source: str = '<dict>') -> DMP:
    """Build a DMP from file content; ValueError names the problem."""
    if not isinstance(content, dict):
        raise ValueError(f'{source}: top level must be a JSON object.')
    version = content.get('format_version')
    if version != FORMAT_VERSION or isinstance(version, bool):
        raise ValueError(f'{source}: unsupported format_version {version!r} '
                         f'(this library reads version {FORMAT_VERSION}).')
    missing = [key for key in REQUIRED_FIELDS if key not in content]
    if missing:
        raise ValueError(f'{source}: missing field(s) {", ".join(missing)}.')
    try:
        dmp = DMP(content['weights'], content['centers'], content['widths'], content['K'],
                  content['D'], content['alpha'], content['tau'], content['x0'],
                  content['g'], content['dims'], content['demo_x0s'], content['demo_gs'],
                  content['fit_rms'], content['n_samples'])
    except (TypeError, ValueError) as error:
        raise ValueError(f'{source}: {error}') from None
    dmp.name = str(content['name'])
    dmp.info = {key: content[key] for key in ('sources', 'created', 'metadata')}
    dmp.info.update(format_version=version, path=source)
    return dmp


def load_primitive(path: PathLike) -> DMP:
    """Load one primitive file; ValueError names the file and the problem."""
    file = Path(path)
    try:
        text = file.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as error:
        raise ValueError(f'{file}: cannot be read ({error}).') from None
    try:
        content = json.loads(text)
    except json.JSONDecodeError as error:
        raise ValueError(f'{file}: not valid JSON ({error.msg} at line {error.lineno}, '
                         f'column {error.colno}).') from None
    dmp = primitive_from_dict(content, str(file))
    if dmp.name != file.stem:
        raise ValueError(f'{file}: field name {dmp.name!r} does not match the file name.')
    return dmp


def load_library(directory: PathLike) -> Tuple[Dict[str, DMP], List[str]]:
    """Load every <name>.json in directory.

    Returns (primitives, errors): primitives maps name -> DMP (with dmp.name and dmp.info
    holding sources, created, metadata, format_version and path); errors has one sentence
    per skipped file (corrupt JSON, missing field, NaN, unknown format_version, bad name).
    """
    folder = Path(directory)
    if not folder.is_dir():
        return {}, [f'library directory {folder} does not exist or is not a directory.']
    primitives: Dict[str, DMP] = {}
    errors: List[str] = []
    for file in sorted(folder.glob('*.json')):
        if file.name.startswith('.'):
            continue
        if not NAME_PATTERN.match(file.stem):
            errors.append(f'{file}: skipped, {file.stem!r} is not a valid primitive name.')
            continue
        try:
            primitives[file.stem] = load_primitive(file)
        except ValueError as error:
            errors.append(f'{error} Skipped.')
    return primitives, errors
