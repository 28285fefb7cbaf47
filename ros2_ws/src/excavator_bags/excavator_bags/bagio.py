"""rosbag2 bags without rosbag2: open, check, read, recover and write them with rosbags.

A pure module (no rclpy). Messages travel as raw CDR bytes, exactly as they were on the wire.

    bag = open_bag('demo_1')               # a directory with metadata.yaml + .mcap or .db3
    for m in bag.messages(['/joint_states']):
        m.topic, m.msgtype, m.timestamp, m.data    # time order; data: CDR bytes

    with BagWriter('demo_2', zstd=True) as out:    # MCAP, zstd-compressed chunks
        out.add_topic('/joint_states', 'sensor_msgs/msg/JointState', qos=[RELIABLE_QOS])
        out.write('/joint_states', t_ns, raw)

    bag_info BAG [--strict] [--json]       # the `ros2 bag info` of this project
    bag_repair BAG [--out DIR] [--json]    # `ros2 bag reindex` / `mcap recover` for a killed bag

Problems raise BagError (a ValueError) with the file and what is wrong with it.

Crash safety. rosbags' MCAP writer keeps the open chunk in memory and writes the index, the
summary and the footer only at close; metadata.yaml is also written only at close. BagWriter
therefore (1) writes a provisional metadata.yaml at open and whenever a topic is added, and
(2) has flush(), which closes the open chunk and hands the bytes to the OS (a later SIGKILL then
loses nothing that was flushed; a power cut may still lose what the OS had not written to disk).
A reader that finds an MCAP file without its footer (the writer was killed) recovers it by
scanning its records from the start: every complete chunk is read, and the first incomplete
record, which is where the writer stopped, ends the scan. `Bag.notes` says what was recovered.
Such a bag reads here and in Foxglove's stream reader, but not in readers that need the footer
(the `mcap` package's make_reader, rosbags' Reader): repair() rewrites it as a closed bag
(every message byte for byte, with its timestamp; a true metadata.yaml).

Compression. rosbags 0.11.9 compresses MCAP chunks with zstd (its CompressionMode.STORAGE, as
rosbag2's MCAP plugin does with `compression: Zstd`): that is what `zstd=True` does. It writes the
chunk CRCs as 0 (no checksum). It reads zstd and lz4 chunks. It cannot write lz4 chunks.
"""
import argparse
from dataclasses import dataclass, field
import hashlib
import heapq
import io
import json
import mmap
import os
from pathlib import Path
import shutil
import struct
import sys
import tempfile
from typing import Dict, Iterable, Iterator, List, NamedTuple, Optional, Sequence, Tuple

from rosbags.interfaces import Qos
from rosbags.rosbag2 import CompressionFormat, CompressionMode, Reader
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.rosbag2.storage_mcap import decompress as mcap_decompress
from rosbags.rosbag2.storage_mcap import get_qos as mcap_channel_qos
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
from rosbags.typesys.base import TypesysError
import yaml

MCAP_MAGIC = b'\x89MCAP0\r\n'
STORAGE_SUFFIXES = {'.mcap': 'mcap', '.db3': 'sqlite3'}
BAG_VERSION = 9  # rosbag2 metadata version written (Jazzy reads 9)
PROVISIONAL_KEY = 'bagio_provisional'


class BagError(ValueError):
    """A bag that cannot be read or written; the message names the file and the problem."""


class BagMessage(NamedTuple):
    topic: str
    msgtype: str
    timestamp: int  # [ns] the bag's time axis (receive time)
    data: bytes     # serialized CDR, as on the wire


@dataclass
class TopicInfo:
    name: str
    msgtype: str
    count: int
    qos: List[dict] = field(default_factory=list)  # rosbag2 v9 offered_qos_profiles dicts


# --- QoS as plain dicts (the rosbag2 v9 metadata form) -------------------------------------------
def qos_dict(reliability: str = 'reliable', durability: str = 'volatile', depth: int = 10,
             history: str = 'keep_last') -> dict:
    """A QoS profile in the form rosbag2 v9 writes into offered_qos_profiles."""
    zero = {'sec': 0, 'nsec': 0}
    return {'history': history, 'depth': int(depth), 'reliability': reliability,
            'durability': durability, 'deadline': dict(zero), 'lifespan': dict(zero),
            'liveliness': 'automatic', 'liveliness_lease_duration': dict(zero),
            'avoid_ros_namespace_conventions': False}


def _to_rosbags_qos(d: dict) -> Qos:
    return parse_qos([{**qos_dict(), **d}])[0]


def _from_rosbags_qos(q: Qos) -> dict:
    return dump_qos_v9([q])[0]


# --- message types -------------------------------------------------------------------------------
def normalize_type(msgtype: str) -> str:
    """'pkg/Name' or 'pkg/msg/Name' -> 'pkg/msg/Name'."""
    parts = msgtype.strip().split('/')
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    return '/'.join(parts)


def _definition_dirs(package: str) -> List[Path]:
    """Where a package's .msg files can be: the ament prefixes, then this source tree."""
    dirs = []
    for prefix in filter(None, os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)):
        dirs.append(Path(prefix) / 'share' / package / 'msg')
    dirs.append(Path(__file__).resolve().parents[2] / package / 'msg')  # ros2_ws/src/<pkg>/msg
    return dirs


def _nested_names(fielddefs) -> Iterator[str]:
    """Type names that a rosbags field definition list refers to."""
    def walk(desc):
        kind, rest = desc
        if kind.name == 'NAME':
            yield rest
        elif kind.name in ('ARRAY', 'SEQUENCE'):
            yield from walk(rest[0])
    for _, desc in fielddefs[1]:
        yield from walk(desc)


def _split_concatenated(msgtype: str, text: str) -> Dict[str, str]:
    """A rosbag2 'ros2msg' schema: the type's .msg, then '====' lines and 'MSG: pkg/Name'."""
    out, name, lines = {}, msgtype, []
    for line in text.splitlines():
        if line.startswith('=' * 10):
            out[name] = '\n'.join(lines)
            name, lines = None, []
        elif name is None and line.startswith('MSG: '):
            name = normalize_type(line[5:].strip())
        elif name is not None:
            lines.append(line)
    if name is not None:
        out[name] = '\n'.join(lines)
    return out


class Types:
    """The ROS 2 Jazzy typestore of rosbags, grown on demand from .msg files.

    A type that the Jazzy store lacks (our excavator_interfaces, any other package) is
    registered from `share/<pkg>/msg/<Name>.msg` under AMENT_PREFIX_PATH, from the source tree,
    or from a definition a bag carries; its nested types likewise.
    """

    def __init__(self):
        self.store = get_typestore(Stores.ROS2_JAZZY)
        self.extra: Dict[str, str] = {}  # definitions found in bags

    def known(self, msgtype: str) -> bool:
        return normalize_type(msgtype) in self.store.fielddefs

    def ensure(self, msgtype: str, where: str = '') -> str:
        """Register `msgtype` and everything it refers to; raise BagError if one is unknown."""
        msgtype = normalize_type(msgtype)
        todo, seen = [msgtype], set()
        while todo:
            name = todo.pop()
            if name in seen:
                continue
            seen.add(name)
            if len(name.split('/')) != 3 or not all(name.split('/')):
                raise BagError(f'{where}{name!r} is not a ROS 2 message type name '
                               '(package/msg/Name)')
            if name not in self.store.fielddefs:
                text = self._definition(name)
                if text is None:
                    pkg = name.split('/')[0]
                    refs = '' if name == msgtype else f' (used by {msgtype})'
                    raise BagError(
                        f'{where}unknown message type {name}{refs}: it is not in the ROS 2 Jazzy '
                        f'typestore, there is no {name.split("/")[-1]}.msg in share/{pkg}/msg/ '
                        'of AMENT_PREFIX_PATH, and the bag holds no definition of it; source the '
                        'workspace that provides the package (scripts/env.sh)')
                try:
                    self.store.register(get_types_from_msg(text, name))
                except (TypesysError, ValueError) as exc:
                    raise BagError(
                        f'{where}cannot parse the definition of {name}: {exc}') from None
            todo.extend(_nested_names(self.store.fielddefs[name]))
        return msgtype

    def _definition(self, name: str) -> Optional[str]:
        if name in self.extra:
            return self.extra[name]
        pkg, _, short = name.split('/')  # checked by ensure()
        for d in _definition_dirs(pkg):
            f = d / f'{short}.msg'
            if f.is_file():
                return f.read_text()
        return None

    def learn(self, msgtype: str, schema: str) -> None:
        """Remember the definitions a bag carries for its types (used only if needed)."""
        if schema:
            for name, text in _split_concatenated(normalize_type(msgtype), schema).items():
                self.extra.setdefault(name, text)

    def msgdef(self, msgtype: str) -> Tuple[str, str]:
        """(concatenated ros2msg definition, RIHS01 hash) of a registered type."""
        text, _ = self.store.generate_msgdef(msgtype, ros_version=2)
        return text, self.store.hash_rihs01(msgtype)

    def deserialize(self, raw: bytes, msgtype: str):
        return self.store.deserialize_cdr(bytes(raw), normalize_type(msgtype))


# --- a minimal MCAP record scanner, for files without a footer -----------------------------------
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')


class _Rec:
    """Cursor over bytes with MCAP primitive readers."""

    def __init__(self, data: bytes):
        self.data, self.pos = data, 0

    def u16(self) -> int:
        v = _U16.unpack_from(self.data, self.pos)[0]
        self.pos += 2
        return v

    def u32(self) -> int:
        v = _U32.unpack_from(self.data, self.pos)[0]
        self.pos += 4
        return v

    def u64(self) -> int:
        v = _U64.unpack_from(self.data, self.pos)[0]
        self.pos += 8
        return v

    def raw(self, n: int) -> bytes:
        if self.pos + n > len(self.data):
            raise struct.error('field runs past its record')
        v = self.data[self.pos:self.pos + n]
        self.pos += n
        return v

    def string(self) -> str:
        return self.raw(self.u32()).decode()


@dataclass
class _Chunk:
    offset: int           # of the chunk record's content in the file
    length: int           # content length
    start: int
    end: int
    counts: Dict[int, int]


@dataclass
class _Scan:
    schemas: Dict[int, Tuple[str, str, str]] = field(default_factory=dict)  # id: name, enc, data
    channels: Dict[int, Tuple[str, int, str, Qos]] = field(default_factory=dict)
    chunks: List[_Chunk] = field(default_factory=list)
    loose: List[Tuple[int, int, bytes]] = field(default_factory=list)  # t, channel, data
    counts: Dict[int, int] = field(default_factory=dict)
    stop_reason: str = ''
    valid_end: int = 0
    size: int = 0
    clean_end: bool = False


def _records(data, start: int = 0) -> Iterator[Tuple[int, int, bytes]]:
    """(opcode, offset of the content, content) of each complete record in `data` from `start`.

    Raises EOFError(offset) at a record that does not fit (a cut file or chunk).
    """
    pos, size = start, len(data)
    while pos < size:
        if pos + 9 > size:
            raise EOFError(pos)
        op = data[pos]
        (n,) = _U64.unpack_from(data, pos + 1)
        if pos + 9 + n > size:
            raise EOFError(pos)
        yield op, pos + 9, data[pos + 9:pos + 9 + n]
        pos += 9 + n


def _scan_records(scan: _Scan, records, chunk: Optional[_Chunk]) -> None:
    for op, _, content in records:
        r = _Rec(content)
        if op == 0x03:
            sid = r.u16()
            scan.schemas[sid] = (r.string(), r.string(), r.raw(r.u32()).decode())
        elif op == 0x04:
            cid, sid = r.u16(), r.u16()
            topic, encoding = r.string(), r.string()
            meta = content[r.pos + 4:]  # the metadata map without its byte length
            scan.channels[cid] = (topic, sid, encoding, mcap_channel_qos(meta) if meta else [])
        elif op == 0x05:
            cid = r.u16()
            r.u32()
            t = r.u64()
            scan.counts[cid] = scan.counts.get(cid, 0) + 1
            if chunk is not None:
                chunk.counts[cid] = chunk.counts.get(cid, 0) + 1
            else:
                scan.loose.append((t, cid, content[22:]))


def _chunk_records(data: bytes, offset: int) -> Tuple[int, int, bytes]:
    """(start, end, decompressed records) of a chunk record's content."""
    r = _Rec(data)
    start, end, size, crc = r.u64(), r.u64(), r.u64(), r.u32()
    compression = r.string()
    n = r.u64()
    payload = r.raw(n)
    try:
        return start, end, mcap_decompress(payload, compression, size, crc)
    except Exception as exc:  # noqa: BLE001 - any decoder error means a corrupt chunk
        raise ValueError(f'the chunk at byte {offset} does not decompress '
                         f'({compression or "uncompressed"}): {exc}') from None


def scan_mcap(path: Path) -> _Scan:
    """Read an MCAP file record by record, up to its end or its first incomplete record."""
    with open(path, 'rb') as f:
        if os.fstat(f.fileno()).st_size == 0:
            raise BagError(f'{path}: is empty')
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as data:
            return _scan_mapped(path, data)


def _scan_mapped(path: Path, data) -> _Scan:
    scan = _Scan(size=len(data))
    if len(data) < len(MCAP_MAGIC) or data[:8] != MCAP_MAGIC:
        if MCAP_MAGIC.startswith(data[:8]):
            what = f'is truncated inside the MCAP magic ({len(data)} bytes)'
        else:
            what = 'does not start with the MCAP magic: not an MCAP file'
        raise BagError(f'{path}: {what}')
    pos = 8
    try:
        for op, off, content in _records(data, 8):
            pos = off + len(content)
            if op == 0x01:
                profile = _Rec(content).string()
                if profile != 'ros2':
                    raise BagError(f'{path}: MCAP profile is {profile!r}, not ros2')
            elif op == 0x06:
                start, end, records = _chunk_records(content, off - 9)
                chunk = _Chunk(off, len(content), start, end, {})
                try:
                    _scan_records(scan, _records(records), chunk)
                except EOFError:
                    raise ValueError(f'the chunk at byte {off - 9} holds a cut record') from None
                scan.chunks.append(chunk)
            elif op in (0x03, 0x04, 0x05):
                _scan_records(scan, [(op, off, content)], None)
            elif op in (0x0F, 0x02):  # DataEnd or Footer: a closed file
                scan.clean_end = True
                break
            elif op == 0x00 or op > 0x0F:
                raise ValueError(f'invalid record opcode 0x{op:02x} at byte {off - 9}')
            scan.valid_end = pos
    except EOFError as exc:
        scan.valid_end = exc.args[0]
        scan.stop_reason = (f'the last {len(data) - exc.args[0]} bytes (from byte {exc.args[0]}) '
                            'are an incomplete record and were skipped')
    except (ValueError, struct.error, UnicodeDecodeError) as exc:
        raise BagError(f'{path}: corrupt MCAP: {exc}') from None
    if scan.valid_end == 0:
        scan.valid_end = pos
    if scan.valid_end <= 8:
        raise BagError(f'{path}: truncated inside the MCAP header ({len(data)} bytes): '
                       'nothing to read')
    return scan


class _ScanReader:
    """Messages of a scanned (footerless) MCAP file, in time order."""

    def __init__(self, path: Path, scan: _Scan):
        self.path, self.scan = path, scan

    def messages(self, channels: Sequence[int]) -> Iterator[Tuple[int, int, bytes]]:
        """(timestamp, channel id, data), time-ordered across chunks."""
        want = set(channels)

        def from_chunk(chunk: _Chunk):
            yield chunk.start, -1, b''  # decompress lazily, when the merge gets here
            with open(self.path, 'rb') as f:
                f.seek(chunk.offset)
                content = f.read(chunk.length)
            _, _, records = _chunk_records(content, chunk.offset - 9)
            out = []
            for op, _, rec in _records(records):
                if op == 0x05:
                    cid = _U16.unpack_from(rec, 0)[0]
                    if cid in want:
                        out.append((_U64.unpack_from(rec, 6)[0], cid, rec[22:]))
            out.sort(key=lambda m: m[0])
            yield from out

        sources = [from_chunk(c) for c in self.scan.chunks if any(
            c.counts.get(cid) for cid in want)]
        sources.append(iter(sorted((m for m in self.scan.loose if m[1] in want),
                                   key=lambda m: m[0])))
        for t, cid, data in heapq.merge(*sources, key=lambda m: m[0]):
            if cid >= 0:
                yield t, cid, data


# --- reading -------------------------------------------------------------------------------------
def _storage_files(path: Path) -> List[Path]:
    return sorted(p for p in path.iterdir() if p.suffix in STORAGE_SUFFIXES and p.is_file())


class Bag:
    """An open bag. Use open_bag()."""

    def __init__(self, path, recover: bool = True):
        self.path = Path(path)
        self.recover = recover
        self.notes: List[str] = []       # what recovery did; empty for an intact bag
        self.storage = ''
        self.files: List[Path] = []
        self.compression = ''
        self.topics: Dict[str, TopicInfo] = {}
        self.start_ns = 0
        self.end_ns = 0
        self.types = Types()
        self._reader: Optional[Reader] = None
        self._scans: List[Tuple[_ScanReader, Dict[int, str]]] = []
        self._open()

    # -- opening --
    def _open(self) -> None:
        p = self.path
        if not p.exists():
            raise BagError(f'{p}: no such bag directory')
        if p.is_file():
            if p.suffix not in STORAGE_SUFFIXES:
                raise BagError(f'{p}: a file, not a bag directory (nor a .mcap or .db3 file)')
            self._open_files([p])
            return
        entries = list(p.iterdir())
        if not entries:
            raise BagError(f'{p}: the directory is empty, not a bag (a rosbag2 bag holds '
                           'metadata.yaml and a .mcap or .db3 file)')
        meta = p / 'metadata.yaml'
        files = _storage_files(p)
        if not meta.is_file():
            if not files:
                raise BagError(f'{meta}: missing, and {p} holds no .mcap or .db3 file: '
                               'not a rosbag2 bag')
            if not self.recover:
                raise BagError(f'{meta}: missing (was the recorder killed?); open with '
                               f'recovery to read {", ".join(f.name for f in files)} directly')
            self.notes.append(f'{meta}: missing; read {", ".join(f.name for f in files)} '
                              'directly')
            self._open_files(files)
            return
        info = self._read_metadata(meta)
        listed = [p / Path(str(f)).name for f in info.get('relative_file_paths') or []]
        if not listed:
            raise BagError(f'{meta}: lists no storage file (relative_file_paths is empty)')
        missing = [f for f in listed if not f.exists()]
        if missing:
            raise BagError(f'{meta}: lists {", ".join(str(f) for f in missing)}, which does '
                           'not exist') from None
        provisional = PROVISIONAL_KEY in (info.get('custom_data') or {})
        plain_mcap = (info.get('storage_identifier') == 'mcap'
                      and info.get('compression_mode', '') in ('', 'none', None))
        if provisional and plain_mcap:
            # Written while recording: its counts are 0. Read the MCAP files themselves.
            self.notes.append(f'{meta}: provisional (written while recording: the recorder '
                              'did not close the bag); counts come from the MCAP file')
            self._open_files(listed)
            return
        try:
            reader = Reader(p)
            reader.open()
        except Exception as exc:  # noqa: BLE001 - rosbags raises many kinds on bad files
            text = f'{exc}'.rstrip('.')
            if any(w in text for w in ('metadata', 'version', 'plugin', 'Compression format',
                                       'Serialization format')):
                raise BagError(f'{meta}: {text}') from None
            if not plain_mcap:
                raise BagError(f'{listed[0]}: {text}') from None
            self._recover_mcap(listed, text)
            return
        self._adopt_reader(reader)
        self.compression = (reader.compression_format or '') if reader.compression_mode else ''
        if not self.compression and self.storage == 'mcap':
            self.compression = self._mcap_chunk_compression()

    def _read_metadata(self, meta: Path) -> dict:
        try:
            dct = yaml.safe_load(meta.read_text())
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise BagError(f'{meta}: not readable YAML: {exc}') from None
        info = dct.get('rosbag2_bagfile_information') if isinstance(dct, dict) else None
        if not isinstance(info, dict):
            raise BagError(f'{meta}: no rosbag2_bagfile_information: not rosbag2 metadata')
        return info

    def _open_files(self, files: List[Path]) -> None:
        kinds = {STORAGE_SUFFIXES[f.suffix] for f in files}
        if len(kinds) > 1 or (kinds == {'sqlite3'} and len(files) > 1):
            raise BagError(f'{self.path}: holds {", ".join(f.name for f in files)} and no '
                           'metadata.yaml to say which belong to the bag')
        if kinds == {'sqlite3'}:
            try:
                reader = Reader(files[0])
                reader.open()
            except Exception as exc:  # noqa: BLE001 - sqlite3 and rosbags raise many kinds
                raise BagError(f'{files[0]}: not a readable rosbag2 sqlite3 file: {exc}') from None
            self._adopt_reader(reader)
            return
        if len(files) == 1:
            try:
                reader = Reader(files[0])
                reader.open()
            except Exception as exc:  # noqa: BLE001 - rosbags raises many kinds on bad files
                reason = f'{exc}'.rstrip('.')
            else:
                self._adopt_reader(reader)
                self.compression = self._mcap_chunk_compression()
                return
        else:
            reason = 'several files without metadata.yaml'
        self._recover_mcap(files, reason)

    def _adopt_reader(self, reader: Reader) -> None:
        self._reader = reader
        self.storage = 'sqlite3' if any(
            str(getattr(s, 'path', '')).endswith('.db3')
            for s in getattr(reader.storage, 'storages', [reader.storage])) else 'mcap'
        self.files = [Path(getattr(s, 'path', self.path)) for s in
                      getattr(reader.storage, 'storages', [reader.storage])]
        for name, t in reader.topics.items():
            qos = []
            for c in t.connections:
                qos.extend(_from_rosbags_qos(q) for q in c.ext.offered_qos_profiles)
            msgtype = t.msgtype or t.connections[0].msgtype
            self.topics[name] = TopicInfo(name, msgtype, t.msgcount, qos)
            for c in t.connections:
                self.types.learn(c.msgtype, c.msgdef.data)
        count = sum(t.count for t in self.topics.values())
        self.start_ns = reader.start_time if count else 0
        self.end_ns = reader.end_time - 1 if count else 0

    def _mcap_chunk_compression(self) -> str:
        """The compression of the first chunk of the first MCAP file ('' if none)."""
        try:
            with open(self.files[0], 'rb') as f:
                f.seek(8)
                for _ in range(64):  # the first chunk follows the header within a few records
                    head = f.read(9)
                    if len(head) < 9:
                        break
                    (n,) = _U64.unpack_from(head, 1)
                    if head[0] == 0x06:
                        f.seek(28, 1)
                        (k,) = _U32.unpack(f.read(4))
                        return f.read(k).decode()
                    f.seek(n, 1)
        except (struct.error, OSError, UnicodeDecodeError):
            pass
        return ''

    def _recover_mcap(self, files: List[Path], reason: str) -> None:
        scans = [scan_mcap(f) for f in files]  # BagError if a file is not a readable MCAP
        if not self.recover:
            raise BagError(f'{files[0]}: {reason}: the file has no footer (its writer did not '
                           'close it: was it killed?); open with recovery to read its '
                           'complete chunks')
        self.storage, self.files = 'mcap', list(files)
        starts, ends = [], []
        compressions = set()
        for f, scan in zip(files, scans):
            ids = {}
            for cid, (topic, sid, _, qos) in scan.channels.items():
                name, enc, data = scan.schemas.get(sid, ('', '', ''))
                ids[cid] = topic
                t = self.topics.setdefault(topic, TopicInfo(topic, name, 0, []))
                t.count += scan.counts.get(cid, 0)
                t.qos.extend(_from_rosbags_qos(q) for q in qos)
                self.types.learn(name, data if enc == 'ros2msg' else '')
            for c in scan.chunks:
                if c.counts:
                    starts.append(c.start)
                    ends.append(c.end)
            starts.extend(m[0] for m in scan.loose)
            ends.extend(m[0] for m in scan.loose)
            compressions.update(self._chunk_compression_of(f, scan))
            self._scans.append((_ScanReader(f, scan), ids))
            n = sum(scan.counts.values())
            if scan.clean_end:
                self.notes.append(f'{f}: {reason}; its records end cleanly; read {n} messages')
            else:
                self.notes.append(f'{f}: {reason}: the file has no footer (the writer did not '
                                  f'close it); recovered {n} messages in {len(scan.chunks)} '
                                  f'complete chunks; {scan.stop_reason or "no partial record"}')
        self.compression = ','.join(sorted(compressions - {''}))
        self.start_ns = min(starts) if starts else 0
        self.end_ns = max(ends) if ends else 0

    @staticmethod
    def _chunk_compression_of(path: Path, scan: _Scan) -> set:
        out = set()
        with open(path, 'rb') as f:
            for c in scan.chunks[:1]:
                f.seek(c.offset + 28)
                (n,) = _U32.unpack(f.read(4))
                out.add(f.read(n).decode(errors='replace'))
        return out

    # -- queries --
    @property
    def recovered(self) -> bool:
        return bool(self.notes)

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    @property
    def duration_ns(self) -> int:
        return max(0, self.end_ns - self.start_ns)

    def check_topics(self, topics: Optional[Iterable[str]]) -> List[str]:
        if topics is None:
            return list(self.topics)
        topics = list(topics)
        missing = [t for t in topics if t not in self.topics]
        if missing:
            raise BagError(f'{self.path}: topic {", ".join(missing)} is not in the bag; it has '
                           f'{", ".join(sorted(self.topics)) or "no topics"}')
        return topics

    def messages(self, topics: Optional[Iterable[str]] = None,
                 start_ns: Optional[int] = None,
                 stop_ns: Optional[int] = None) -> Iterator[BagMessage]:
        """Messages of `topics` (all if None) in time order, as raw CDR bytes.

        Raises BagError at once (not lazily) if a topic is not in the bag.
        """
        wanted = set(self.check_topics(topics))
        return self._iter(wanted, start_ns, stop_ns)

    def _iter(self, wanted, start_ns, stop_ns) -> Iterator[BagMessage]:
        lo = -1 if start_ns is None else start_ns
        hi = 1 << 63 if stop_ns is None else stop_ns
        if self._reader is not None:
            conns = [c for c in self._reader.connections if c.topic in wanted]
            if not conns:
                return
            try:
                for conn, t, data in self._reader.messages(conns, start_ns, stop_ns):
                    yield BagMessage(conn.topic, conn.msgtype, t, bytes(data))
            except Exception as exc:  # noqa: BLE001 - rosbags and its decoders raise many kinds
                raise BagError(f'{self.files[0] if self.files else self.path}: cannot read a '
                               f'message: {exc}') from None
            return
        sources = []
        for scan_reader, ids in self._scans:
            cids = [cid for cid, topic in ids.items() if topic in wanted]
            if cids:
                sources.append(((t, ids[cid], data) for t, cid, data in
                                scan_reader.messages(cids)))
        try:
            for t, topic, data in heapq.merge(*sources, key=lambda m: m[0]):
                if lo <= t < hi:
                    yield BagMessage(topic, self.topics[topic].msgtype, t, bytes(data))
        except (ValueError, EOFError, OSError, struct.error) as exc:
            raise BagError(f'{self.files[0]}: cannot read a message: {exc}') from None

    def deserialize(self, msg: BagMessage):
        """A rosbags message object (for tests and tools; nodes use rclpy's own)."""
        self.types.ensure(msg.msgtype, f'{self.path}: topic {msg.topic}: ')
        try:
            return self.types.deserialize(msg.data, msg.msgtype)
        except Exception as exc:  # noqa: BLE001 - rosbags raises several kinds on bad CDR
            raise BagError(f'{self.path}: a {msg.msgtype} message of {msg.topic} at '
                           f'{msg.timestamp} ns does not deserialize: {exc}') from None

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def __enter__(self) -> 'Bag':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_bag(path, recover: bool = True) -> Bag:
    """Open a bag directory (or a single .mcap/.db3 file).

    recover: read a bag whose recorder was killed (metadata.yaml missing or provisional, MCAP
    without footer) from its complete chunks, and say so in `Bag.notes`. With recover=False
    such a bag raises BagError.
    """
    return Bag(path, recover)


def list_topics(path) -> Dict[str, TopicInfo]:
    with open_bag(path) as bag:
        return dict(bag.topics)


# --- writing -------------------------------------------------------------------------------------
class BagWriter:
    """A rosbag2 bag, written with rosbags: MCAP (the ROS 2 default) or sqlite3.

    Types are registered from their names (`sensor_msgs/msg/JointState`): the ROS 2 Jazzy
    typestore, then .msg files (see Types). Writes take raw CDR bytes.
    """

    def __init__(self, path, zstd: bool = False, storage: str = 'mcap',
                 chunk_bytes: int = 1 << 20, custom_data: Optional[Dict[str, str]] = None):
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'{self.path}: already exists; a bag is never overwritten, '
                           'choose a new directory')
        if not self.path.parent.is_dir():
            raise BagError(f'{self.path.parent}: no such directory to create the bag in')
        if storage not in ('mcap', 'sqlite3'):
            raise BagError(f'{self.path}: storage must be mcap or sqlite3, not {storage!r}')
        if zstd and storage != 'mcap':
            raise BagError(f'{self.path}: zstd is offered for MCAP chunks only')
        self.storage = storage
        self.zstd = zstd
        self.chunk_bytes = chunk_bytes
        self.types = Types()
        self.counts: Dict[str, int] = {}
        self.topics: Dict[str, TopicInfo] = {}
        self._conns = {}
        self._min = 1 << 63
        self._max = 0
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=(
            StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3))
        if zstd:
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        for key, value in self.custom_data.items():
            self._writer.set_custom_data(key, value)
        try:
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f'{self.path}: cannot create the bag: {exc}') from None
        self.file = self.path / f'{self.path.name}.{"mcap" if storage == "mcap" else "db3"}'
        self._provisional()

    def add_topic(self, topic: str, msgtype: str, qos: Optional[Sequence[dict]] = None) -> None:
        """Register a topic; its type must be known (see Types). Raises BagError."""
        msgtype = self.types.ensure(msgtype, f'{self.path}: topic {topic}: ')
        if topic in self._conns:
            if self.topics[topic].msgtype != msgtype:
                raise BagError(f'{self.path}: topic {topic} is already recorded as '
                               f'{self.topics[topic].msgtype}, not {msgtype}')
            return
        msgdef, digest = self.types.msgdef(msgtype)
        profiles = [_to_rosbags_qos(q) for q in (qos or [])]
        self._conns[topic] = self._writer.add_connection(
            topic, msgtype, msgdef=msgdef, rihs01=digest, offered_qos_profiles=profiles)
        self.topics[topic] = TopicInfo(topic, msgtype, 0, [_from_rosbags_qos(q)
                                                           for q in profiles])
        self.counts[topic] = 0
        self._provisional()

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        conn = self._conns.get(topic)
        if conn is None:
            raise BagError(f'{self.path}: topic {topic} was not added (add_topic) before writing')
        self._writer.write(conn, int(timestamp_ns), data)
        self.counts[topic] += 1
        self._min = min(self._min, timestamp_ns)
        self._max = max(self._max, timestamp_ns)
        storage = self._writer.storage
        if self.storage == 'mcap' and storage.chunk.bio.tell() >= self.chunk_bytes:
            storage.close_chunk()

    def flush(self) -> None:
        """Close the open MCAP chunk and hand everything written so far to the OS.

        After this, a SIGKILL loses nothing written before the call (see the module doc).
        Relies on rosbags 0.11's McapWriter (close_chunk, chunk.bio, bio), pinned in
        requirements.txt.
        """
        storage = self._writer.storage
        if storage is None:
            return
        if self.storage == 'mcap':
            if storage.chunk.bio.tell():
                storage.close_chunk()
            storage.bio.flush()
        else:
            storage.conn.commit()

    def close(self) -> None:
        """Write the index, the summary and the final metadata.yaml."""
        if self._writer.storage is not None:
            self._writer.close()

    def abort(self) -> None:
        self._writer.abort()

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, exc_type, *exc) -> None:
        if exc_type is None:
            self.close()
        else:
            self.flush()
            self.abort()

    def _provisional(self) -> None:
        """metadata.yaml for a bag that is still open: topics listed, counts 0."""
        topics = [{'topic_metadata': {'name': t.name, 'type': t.msgtype,
                                      'serialization_format': 'cdr',
                                      'offered_qos_profiles': t.qos,
                                      'type_description_hash': self._conns[t.name].digest},
                   'message_count': 0} for t in self.topics.values()]
        info = {'version': BAG_VERSION, 'storage_identifier': self.storage,
                'relative_file_paths': [self.file.name],
                'duration': {'nanoseconds': 0}, 'starting_time': {'nanoseconds_since_epoch': 0},
                'message_count': 0, 'topics_with_message_count': topics,
                'compression_format': '', 'compression_mode': '',
                'files': [{'path': self.file.name, 'starting_time':
                           {'nanoseconds_since_epoch': 0}, 'duration': {'nanoseconds': 0},
                           'message_count': 0}],
                # The writer's custom data too: a killed writer leaves only this file.
                'custom_data': {**self.custom_data, PROVISIONAL_KEY: 'the bag is being written '
                                'or its writer was killed; bag_info recovers the counts from the '
                                'MCAP file, bag_repair rewrites it as a closed bag'},
                'ros_distro': 'jazzy'}
        tmp = self.path / 'metadata.yaml.tmp'
        tmp.write_text(yaml.safe_dump({'rosbag2_bagfile_information': info}, sort_keys=False))
        tmp.replace(self.path / 'metadata.yaml')


# --- bag_info ------------------------------------------------------------------------------------
def _qos_word(profiles: List[dict]) -> str:
    if not profiles:
        return '-'
    words = sorted({f'{q.get("reliability", "?")}/{q.get("durability", "?")}'
                    for q in profiles})
    return ','.join(words)


def describe(bag: Bag) -> dict:
    return {
        'path': str(bag.path), 'storage': bag.storage,
        'files': [{'path': str(f), 'bytes': f.stat().st_size if f.exists() else 0}
                  for f in bag.files],
        'compression': bag.compression, 'start_ns': bag.start_ns, 'end_ns': bag.end_ns,
        'duration_s': bag.duration_ns * 1e-9, 'message_count': bag.message_count,
        'topics': [{'name': t.name, 'type': t.msgtype, 'count': t.count, 'qos': t.qos}
                   for t in sorted(bag.topics.values(), key=lambda t: t.name)],
        'notes': list(bag.notes),
    }


def main(argv: Optional[List[str]] = None) -> int:
    parser = argparse.ArgumentParser(
        prog='bag_info', description='Topics, types, counts and duration of a rosbag2 bag '
        '(MCAP or sqlite3), like `ros2 bag info`. A bag whose recorder was killed is recovered '
        'from its complete chunks, with a note.')
    parser.add_argument('bag', help='bag directory (or a .mcap / .db3 file)')
    parser.add_argument('--strict', action='store_true',
                        help='refuse a bag that was not closed instead of recovering it')
    parser.add_argument('--json', action='store_true', help='print JSON instead of a table')
    ns = parser.parse_args(argv)
    try:
        with open_bag(ns.bag, recover=not ns.strict) as bag:
            d = describe(bag)
    except BagError as exc:
        print(f'bag_info: {exc}', file=sys.stderr)
        return 1
    if ns.json:
        print(json.dumps(d, indent=1))
        return 0
    out = io.StringIO()
    size = sum(f['bytes'] for f in d['files'])
    out.write(f'Bag:          {d["path"]}\n')
    out.write(f'Storage:      {d["storage"]}, {len(d["files"])} file(s), {size / 1024:.1f} KiB'
              f'{", " + d["compression"] + " chunks" if d["compression"] else ""}\n')
    out.write(f'Files:        {", ".join(Path(f["path"]).name for f in d["files"])}\n')
    out.write(f'Duration:     {d["duration_s"]:.3f} s\n')
    out.write(f'Start:        {d["start_ns"] * 1e-9:.3f} s   End: {d["end_ns"] * 1e-9:.3f} s\n')
    out.write(f'Messages:     {d["message_count"]}\n')
    width = max([len(t['name']) for t in d['topics']] + [5])
    twidth = max([len(t['type']) for t in d['topics']] + [4])
    out.write(f'{"topic":{width}s}  {"type":{twidth}s}  {"count":>8s}  qos\n')
    for t in d['topics']:
        out.write(f'{t["name"]:{width}s}  {t["type"]:{twidth}s}  {t["count"]:8d}  '
                  f'{_qos_word(t["qos"])}\n')
    for note in d['notes']:
        out.write(f'note: {note}\n')
    print(out.getvalue(), end='')
    return 0


# --- bag_repair ----------------------------------------------------------------------------------
_FOOTER_TAIL = 1 + 8 + 20 + len(MCAP_MAGIC)  # footer record: opcode, length, 3 fields; magic
_FINGERPRINT_MOD = 1 << 128


def mcap_has_footer(path: Path) -> bool:
    """Whether an MCAP file ends with its footer record and the closing magic (was closed)."""
    try:
        size = path.stat().st_size
        if size < len(MCAP_MAGIC) + _FOOTER_TAIL:
            return False
        with open(path, 'rb') as f:
            f.seek(size - _FOOTER_TAIL)
            tail = f.read(_FOOTER_TAIL)
    except OSError:
        return False
    return tail[-8:] == MCAP_MAGIC and tail[0] == 0x02 and _U64.unpack_from(tail, 1)[0] == 20


def _fingerprint(topic: str, timestamp: int, data: bytes) -> int:
    """One message's share of an order-free fingerprint of a bag (summed mod 2**128)."""
    h = hashlib.blake2b(digest_size=16)
    h.update(topic.encode() + b'\0' + timestamp.to_bytes(8, 'little', signed=True))
    h.update(data)
    return int.from_bytes(h.digest(), 'little')


def _unique(profiles: List[dict]) -> List[dict]:
    out = []
    for q in profiles:
        if q not in out:
            out.append(q)
    return out


def _diagnose(bag: Bag, info: Optional[dict]) -> Tuple[List[str], List[dict]]:
    """(what is wrong with an open bag, one line each; its files with footer and cut bytes)."""
    problems = []
    if info is None:
        problems.append('metadata.yaml is missing')
    elif PROVISIONAL_KEY in (info.get('custom_data') or {}):
        problems.append('metadata.yaml is provisional (written while recording: message '
                        'counts 0)')
    if bag.storage != 'mcap':
        if problems:
            raise BagError(f'{bag.path}: a {bag.storage} bag whose {problems[0]}: bag_repair '
                           f'rewrites MCAP bags only (`ros2 bag reindex {bag.path}` rebuilds '
                           'the metadata.yaml of a sqlite3 bag)')
        return problems, [{'path': str(f), 'bytes': f.stat().st_size, 'footer': None,
                           'truncated_bytes': 0} for f in bag.files]
    scans = {sr.path: sr.scan for sr, _ in bag._scans}
    files = []
    for f in bag.files:
        footer = mcap_has_footer(f)
        scan = scans.get(f)
        cut = scan.size - scan.valid_end if scan is not None and scan.stop_reason else 0
        if not footer:
            problems.append(f'{f.name}: no footer, summary or index (its writer did not close '
                            'it)')
        elif scan is not None:
            problems.append(f'{f.name}: its summary or index does not read (read record by '
                            'record)')
        if cut:
            problems.append(f'{f.name}: truncated last record of {cut} bytes (from byte '
                            f'{scan.valid_end}), dropped')
        files.append({'path': str(f), 'bytes': f.stat().st_size, 'footer': footer,
                      'truncated_bytes': cut})
    return problems, files


def _listed_qos(info: Optional[dict]) -> Dict[str, List[dict]]:
    """The offered QoS profiles that a (provisional) metadata.yaml lists per topic."""
    out = {}
    for entry in (info or {}).get('topics_with_message_count') or []:
        md = entry.get('topic_metadata') if isinstance(entry, dict) else None
        profiles = md.get('offered_qos_profiles') if isinstance(md, dict) else None
        if isinstance(profiles, list) and all(isinstance(q, dict) for q in profiles):
            out[md.get('name')] = profiles
    return out


def _rewrite(bag: Bag, info: Optional[dict], problems: List[str],
             target: Path) -> Tuple[Dict[str, int], int]:
    """Write every message of `bag` into a new closed zstd MCAP bag at `target`.

    Returns (messages per topic, fingerprint). Types, QoS profiles and custom_data are kept.
    """
    custom = {str(k): str(v) for k, v in ((info or {}).get('custom_data') or {}).items()
              if k != PROVISIONAL_KEY}
    custom['bag_repair'] = 'rewritten by bag_repair: ' + '; '.join(problems)
    listed = _listed_qos(info)
    counts = {name: 0 for name in bag.topics}
    fingerprint = 0
    with BagWriter(target, zstd=True, custom_data=custom) as out:
        # A type the bag defines is written with the bag's definition, not today's .msg file.
        out.types.extra.update(bag.types.extra)
        for name, t in bag.topics.items():
            out.add_topic(name, t.msgtype, qos=listed.get(name) or _unique(t.qos))
        for m in bag.messages():
            out.write(m.topic, m.timestamp, m.data)
            counts[m.topic] += 1
            fingerprint = (fingerprint + _fingerprint(m.topic, m.timestamp, m.data)) \
                % _FINGERPRINT_MOD
    for f in target.iterdir():  # on disk before the original is moved aside
        with open(f, 'rb') as fh:
            os.fsync(fh.fileno())
    return counts, fingerprint


def _verify(target: Path, counts: Dict[str, int], fingerprint: int) -> Bag:
    """Re-open the rewritten bag strictly and read it all: the same messages, or BagError."""
    with open_bag(target, recover=False) as check:
        listed = {name: t.count for name, t in check.topics.items()}
        read = {name: 0 for name in check.topics}
        got = 0
        for m in check.messages():
            read[m.topic] += 1
            got = (got + _fingerprint(m.topic, m.timestamp, m.data)) % _FINGERPRINT_MOD
    footers = all(mcap_has_footer(f) for f in check.files)
    if check.notes or not footers or listed != counts or read != counts or got != fingerprint:
        raise BagError(f'{target}: the rewritten bag does not read back as written (metadata '
                       f'counts {listed}, read {read}, written {counts}, same bytes and times: '
                       f'{got == fingerprint}, footer: {footers}, notes: {check.notes})')
    return check


def repair(path, out=None) -> dict:
    """Rewrite a bag whose recorder was killed as a closed bag, like `ros2 bag reindex`.

    The bag is opened with recovery (see the module doc); every message is written again, byte
    for byte with its timestamp, into a closed, indexed, zstd MCAP file with a true
    metadata.yaml (counts per topic, duration, start; types, QoS profiles and custom_data as
    the original had them). The result is re-opened strictly and read back: the same messages
    per topic, bytes and times (a fingerprint), or nothing is changed.

    out=None: repair in place. The new bag is written to a temporary sibling directory and
    verified; then BAG is renamed to BAG.orig (refused if that exists) and the new bag to BAG.
    out=DIR: write the new bag to DIR (which must not exist); BAG is not touched.
    A bag that needs no repair (its MCAP files have their footers, metadata.yaml is final) is
    left alone and nothing is written. Returns a report (see repair_main); raises BagError.
    """
    src = Path(os.path.abspath(path))
    if not src.exists():
        raise BagError(f'{path}: no such bag directory')
    if not src.is_dir():
        raise BagError(f'{path}: a file, not a bag directory; bag_repair repairs a bag '
                       'directory (metadata.yaml and its .mcap file): put a lone .mcap file '
                       'into a directory of its own, then repair that')
    dest = Path(os.path.abspath(out)) if out is not None else None
    if dest is not None and os.path.lexists(dest):
        raise BagError(f'{out}: already exists; --out must name a new directory')
    orig = src.with_name(src.name + '.orig')
    meta = src / 'metadata.yaml'
    try:
        bag = open_bag(src)
    except BagError as exc:
        raise BagError(f'{exc}; bag_repair changed nothing') from None
    scratch = made = None  # made: the directory this call creates, removed if it fails
    try:
        info = bag._read_metadata(meta) if meta.is_file() else None
        problems, files = _diagnose(bag, info)
        report = {'bag': str(src), 'repaired': False, 'problems': problems, 'files': files,
                  'out': None if dest is None else str(dest), 'result': str(src),
                  'original': None,
                  'topics': {name: t.count for name, t in bag.topics.items()},
                  'message_count': bag.message_count, 'start_ns': bag.start_ns,
                  'end_ns': bag.end_ns, 'duration_s': bag.duration_ns * 1e-9,
                  'notes': list(bag.notes)}
        if not problems:
            return report
        if dest is None and os.path.lexists(orig):
            raise BagError(f'{orig}: already exists (left by an earlier repair?), so {src} '
                           f'cannot be moved aside; nothing was changed. Delete or move {orig}, '
                           f'or write the repaired bag elsewhere: bag_repair {path} --out NEW_DIR')
        if dest is None:
            try:
                scratch = Path(tempfile.mkdtemp(prefix=f'.{src.name}.repair-', dir=src.parent))
            except OSError as exc:
                raise BagError(f'{src.parent}: cannot create a directory for the repaired bag '
                               f'({exc}); nothing was changed; try --out DIR elsewhere') from None
        target = dest or scratch / src.name  # in place, the MCAP file keeps the bag's name
        made = scratch or dest
        try:
            counts, fingerprint = _rewrite(bag, info, problems, target)
            check = _verify(target, counts, fingerprint)
        except OSError as exc:
            raise BagError(f'{target}: writing the repaired bag failed ({exc}); {src} was left '
                           'as it was') from None
        except BagError as exc:
            raise BagError(f'{exc}; {src} cannot be repaired and was left as it was') from None
        bag.close()
        if dest is None:
            _swap(src, orig, target)
            scratch.rmdir()
            for f in files:  # the files the report describes are now the original's
                f['path'] = str(orig / Path(f['path']).name)
    except BaseException:
        if made is not None:
            shutil.rmtree(made, ignore_errors=True)
        raise
    finally:
        bag.close()
    report.update(repaired=True, result=str(dest or src),
                  original=str(orig if dest is None else src),
                  topics=counts, message_count=sum(counts.values()), start_ns=check.start_ns,
                  end_ns=check.end_ns, duration_s=check.duration_ns * 1e-9)
    return report


def _swap(src: Path, orig: Path, new: Path) -> None:
    """src -> orig, then new -> src; undone if the second rename fails."""
    if os.path.lexists(orig):
        raise BagError(f'{orig}: appeared during the repair; nothing was changed')
    try:
        os.rename(src, orig)
    except OSError as exc:
        raise BagError(f'{src}: cannot be renamed to {orig.name} ({exc}); nothing was '
                       'changed') from None
    try:
        os.rename(new, src)
    except OSError as exc:
        os.rename(orig, src)
        raise BagError(f'{src}: the repaired bag cannot be put in its place ({exc}); nothing '
                       'was changed') from None


def format_repair(report: dict) -> str:
    """The short text report of bag_repair."""
    out = io.StringIO()
    bag = report['bag']
    if not report['repaired']:
        out.write(f'bag_repair: {bag}: nothing to repair (its MCAP files have their footers and '
                  'metadata.yaml is final); left as it is'
                  f'{", nothing written to " + report["out"] if report["out"] else ""}\n')
    else:
        out.write(f'bag_repair: {bag}: repaired\n')
        for problem in report['problems']:
            out.write(f'  was wrong: {problem}\n')
    out.write(f'  {report["message_count"]} messages, {report["duration_s"]:.3f} s from '
              f'{report["start_ns"] * 1e-9:.3f} s\n')
    width = max([len(t) for t in report['topics']] + [5])
    for topic, n in sorted(report['topics'].items()):
        out.write(f'    {topic:{width}s}  {n:8d}\n')
    if report['repaired']:
        out.write(f'  result:   {report["result"]} (closed, indexed, zstd MCAP; metadata.yaml '
                  'with the true counts)\n')
        out.write(f'  original: {report["original"]}'
                  f'{" (untouched)" if report["original"] == bag else ""}\n')
    return out.getvalue()


def repair_main(argv: Optional[List[str]] = None) -> int:
    parser = argparse.ArgumentParser(
        prog='bag_repair', description='Rewrite a bag whose recorder was killed (MCAP without '
        'footer, provisional or missing metadata.yaml) as a closed, indexed, zstd MCAP bag with '
        'a true metadata.yaml, every message byte for byte, like `ros2 bag reindex`. In place: '
        'the original is kept as BAG.orig. Exit status: 0 repaired or nothing to repair, '
        '1 the bag cannot be repaired, 2 usage.')
    parser.add_argument('bag', help='bag directory (metadata.yaml and .mcap)')
    parser.add_argument('--out', metavar='DIR',
                        help='write the repaired bag to DIR (new) and leave BAG untouched')
    parser.add_argument('--json', action='store_true', help='print the report as JSON')
    ns = parser.parse_args(argv)
    try:
        report = repair(ns.bag, ns.out)
    except BagError as exc:
        print(f'bag_repair: {exc}', file=sys.stderr)
        return 1
    if ns.json:
        print(json.dumps(report, indent=1))
    else:
        print(format_repair(report), end='')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
