"""The classifier model table file (``tx_model_<task>.bin``): the host side of the one
format that ``firmware/shorthop_tx/tx_model.py`` reads on the board.

The layout (byte offsets, types, Q formats) is stated once, in the docstring of
``tx_model`` and in docs/classifier.md ("Model table file"); this module declares the
header with ``construct`` (:data:`HEADER`), builds whole files (:func:`build`) and parses
them back (:func:`parse`, :func:`read`, :func:`read_classes`).  Golden bytes in
tests/test_model_export.py hold both sides to the same bytes.

    from rigloop.codecs import model_table as MT
    raw = MT.build(header_fields, tables)          # bytes of a whole file
    t = MT.parse(raw)                              # ModelTables: .header, .tables, .classes, ...
    t = MT.read(Path("tx_model_formation.bin"))    # same, from a file; errors name the file

All integers little-endian.  Errors: :class:`ModelTableError` (a ``ValueError``) names
what is wrong (bad magic or version, header or body CRC, truncated or over-long file,
a table of the wrong type or count) and what to do (export again).
"""
from __future__ import annotations

import array
import binascii
import sys
from dataclasses import dataclass, field
from pathlib import Path

from construct import (Checksum, ChecksumError, Const, ConstructError, Enum, Int8sl, Int8ul,
                       Int16ul, Int32sl, Int32ul, PaddedString, Padding, RawCopy, Struct, this)

MAGIC = b"RLTM"              # rigloop table model
VERSION = 1                  # file format version (tx_model.FORMAT)
HEADER_BYTES = 160           # header including its CRC
DESC_BYTES = 8               # one table descriptor
KINDS = {"tree": 1, "forest": 2, "mlp": 3, "linear": 4}
STRING_BYTES = {"schema_hash": 32, "dataset_hash": 32, "git_commit": 48}
ITEM_BYTES = {"b": 1, "B": 1, "h": 2, "H": 2, "i": 4}
RANGES = {"b": (-128, 127), "B": (0, 255), "h": (-32768, 32767), "H": (0, 65535),
          "i": (-(1 << 31), (1 << 31) - 1)}

# ---------------------------------------------------------------------------- header
#: Header fields, bytes 0..155 (offsets in docs/classifier.md and tx_model's docstring).
HEADER_FIELDS = Struct(
    "magic" / Const(MAGIC),                   # 0   4s
    "version" / Int16ul,                      # 4   u16  VERSION
    "header_bytes" / Int16ul,                 # 6   u16  HEADER_BYTES
    "file_bytes" / Int32ul,                   # 8   u32  whole file
    "body_crc32" / Int32ul,                   # 12  u32  CRC-32 of bytes header_bytes..file_bytes
    "kind" / Enum(Int8ul, **KINDS),           # 16  u8
    "n_classes" / Int8ul,                     # 17  u8   2..255
    "n_inputs" / Int16ul,                     # 18  u16  entries of FEATURES
    "feat_width" / Int16ul,                   # 20  u16  max(FEATURES) + 1: feat needs this many
    "n_tables" / Int16ul,                     # 22  u16  descriptors after the header
    "n_trees" / Int16ul,                      # 24  u16  trees (tree kinds), else 0
    "n_layers" / Int16ul,                     # 26  u16  dense layers (mlp, linear), else 0
    "n_nodes" / Int32ul,                      # 28  u32  internal nodes, all trees
    "n_rows" / Int32ul,                       # 32  u32  distinct leaf rows
    "val_q" / Int8ul,                         # 36  u8   leaf probabilities Q (15), trees
    "q_in" / Int8ul,                          # 37  u8   standardised input Q (10), dense
    "q_out" / Int8sl,                         # 38  i8   logits Q, dense
    Padding(1),                               # 39       0
    "h_max" / Int32sl,                        # 40  i32  hidden saturation (32767), dense
    "schema_hash" / PaddedString(32, "ascii"),    # 44   feature-layout hash, NUL-padded
    "dataset_hash" / PaddedString(32, "ascii"),   # 76   training data set's hash ("" unknown)
    "git_commit" / PaddedString(48, "ascii"),     # 108  commit of the export ("" unknown)
)
#: The whole header: the fields and their CRC-32 (bytes 156..159).
HEADER = Struct(
    "fields" / RawCopy(HEADER_FIELDS),
    "header_crc32" / Checksum(Int32ul, lambda data: binascii.crc32(data), this.fields.data),
)
#: One table descriptor (8 bytes): element type (array typecode, ASCII) and count.
DESCRIPTOR = Struct(
    "typecode" / PaddedString(1, "ascii"),
    Padding(3),
    "count" / Int32ul,
)
assert HEADER.sizeof() == HEADER_BYTES and DESCRIPTOR.sizeof() == DESC_BYTES

# table order and allowed typecodes per kind (the firmware checks the same)
COMMON = (("NAMES", "B"), ("FEATURES", "H"))
TREE_TABLES = COMMON + (("ROOTS", "hi"), ("NF", "BH"), ("THR", "i"), ("LEFT", "hi"), ("RIGHT", "hi"),
                        ("VAL", "H"))
DENSE_STAGE = COMMON + (("IN_A", "B"), ("IN_LO", "i"), ("IN_HI", "i"), ("IN_C", "i"), ("IN_M", "i"),
                        ("IN_K", "i"), ("IN_R", "B"), ("LAYERS", "h"))


class ModelTableError(ValueError):
    """A model table file that cannot be read or built; the message says why."""


def table_layout(kind: str, n_layers: int = 0) -> list[tuple[str, str]]:
    """(name, allowed typecodes) of every table of a ``kind`` file, in file order."""
    if kind in ("tree", "forest"):
        return list(TREE_TABLES)
    if kind in ("mlp", "linear"):
        out = list(DENSE_STAGE)
        for k in range(n_layers):
            out += [(f"W{k}", "bh"), (f"B{k}", "i")]
        return out
    raise ModelTableError(f"unknown model kind {kind!r}; choose one of {', '.join(KINDS)}")


def names_table(name: str, classes: list[str]) -> bytes:
    """The NAMES table: UTF-8 ``name`` and each class name, each ended by a NUL."""
    out = b""
    for s in [name, *classes]:
        b = str(s).encode("utf-8")
        if b"\0" in b:
            raise ModelTableError(f"name {s!r} holds a NUL byte")
        out += b + b"\0"
    return out


def _le_bytes(name: str, tc: str, values) -> bytes:
    if isinstance(values, (bytes, bytearray)):
        if tc != "B":
            raise ModelTableError(f"{name}: raw bytes are a 'B' table, not {tc!r}")
        return bytes(values)
    lo, hi = RANGES[tc]
    vals = [int(v) for v in values]
    for v in vals:
        if not lo <= v <= hi:
            raise ModelTableError(f"{name}: {v} does not fit array typecode {tc!r}")
    a = array.array(tc, vals)
    if sys.byteorder != "little":
        a.byteswap()
    return a.tobytes()


def build(fields: dict, tables: list[tuple[str, str, object]]) -> bytes:
    """Bytes of a whole model table file.

    ``fields``: the header fields of :data:`HEADER_FIELDS` except ``magic``,
    ``version``, ``header_bytes``, ``file_bytes``, ``body_crc32`` and ``n_tables``
    (computed here); ``tables``: (name, typecode, values or raw bytes) in the file
    order of :func:`table_layout` for ``fields["kind"]``.  Deterministic: the same
    arguments give the same bytes.  Raises ModelTableError on a table out of order,
    of a type the runtime does not read, or a value that does not fit its type.
    """
    layout = table_layout(fields["kind"], int(fields.get("n_layers", 0)))
    if [n for n, _ in layout] != [t[0] for t in tables]:
        raise ModelTableError(f"tables {[t[0] for t in tables]} are not the {fields['kind']} layout "
                              f"{[n for n, _ in layout]}")
    desc, data = b"", b""
    for (name, allowed), (_, tc, values) in zip(layout, tables):
        if tc not in allowed:
            raise ModelTableError(f"{name}: typecode {tc!r}, the runtime reads {' or '.join(allowed)}")
        raw = _le_bytes(name, tc, values)
        desc += DESCRIPTOR.build({"typecode": tc, "count": len(raw) // ITEM_BYTES[tc]})
        data += raw
    body = desc + data
    f = dict(fields)
    for k in ("schema_hash", "dataset_hash", "git_commit"):
        s = str(f.get(k) or "")
        width = STRING_BYTES[k]
        if len(s) > width or not s.isascii() or "\0" in s:
            raise ModelTableError(f"{k} {s!r}: at most {width} ASCII characters")
        f[k] = s
    f.update(version=VERSION, header_bytes=HEADER_BYTES, file_bytes=HEADER_BYTES + len(body),
             body_crc32=binascii.crc32(body), n_tables=len(tables))
    for k in ("n_trees", "n_layers", "n_nodes", "n_rows", "val_q", "q_in", "q_out", "h_max"):
        f.setdefault(k, 0)
    try:
        head = HEADER.build({"fields": {"value": f}})
    except ConstructError as e:
        raise ModelTableError(f"header: {e}") from None
    return head + body


# ---------------------------------------------------------------------------- reading
@dataclass
class ModelTables:
    """A parsed model table file: ``header`` (dict of :data:`HEADER_FIELDS` plus
    ``header_crc32``), ``tables`` (name -> ``array.array`` in the file's typecode, or
    ``bytes`` for NAMES), ``name`` and ``classes`` (from NAMES)."""
    header: dict
    tables: dict = field(default_factory=dict)
    name: str = ""
    classes: tuple = ()

    def params(self):
        """An object with the attributes ``tx_model.Model`` reads (FORMAT, KIND, NAME,
        SCHEMA_HASH, CLASSES, N_CLASSES, FEATURES, the tables and the scalars of its
        kind), as the generated module had them."""
        h = self.header
        p = ModelParams()
        p.FORMAT = h["version"]
        p.KIND = str(h["kind"])
        p.NAME = self.name
        p.SCHEMA_HASH = h["schema_hash"]
        p.DATASET_HASH = h["dataset_hash"]
        p.GIT_COMMIT = h["git_commit"]
        p.CLASSES = self.classes
        p.N_CLASSES = h["n_classes"]
        p.FEATURES = tuple(self.tables["FEATURES"])
        for k, v in self.tables.items():
            if k not in ("NAMES", "FEATURES"):
                setattr(p, k, v)
        if p.KIND in ("tree", "forest"):
            p.N_TREES, p.VAL_Q = h["n_trees"], h["val_q"]
        else:
            p.Q_IN, p.Q_OUT, p.H_MAX, p.N_LAYERS = h["q_in"], h["q_out"], h["h_max"], h["n_layers"]
        return p


class ModelParams:
    """Attribute holder standing in for the generated module."""

    def __repr__(self):
        return f"<model tables {getattr(self, 'NAME', '')!r}, {getattr(self, 'KIND', '')}>"


def parse_header(raw: bytes, where: str = "model table") -> dict:
    """The header of ``raw`` (at least HEADER_BYTES) as a dict; ModelTableError on a
    bad magic, version, header size or CRC."""
    if len(raw) < HEADER_BYTES:
        raise ModelTableError(f"{where}: {len(raw)} bytes, shorter than the {HEADER_BYTES}-byte header: "
                              "truncated; export it again")
    if raw[:4] != MAGIC:
        raise ModelTableError(f"{where}: not a model table file (magic {bytes(raw[:4])!r}, expected {MAGIC!r})")
    try:
        h = HEADER.parse(raw[:HEADER_BYTES])
    except ChecksumError:
        raise ModelTableError(f"{where}: header CRC mismatch: the file is corrupt; export it again") from None
    except ConstructError as e:
        raise ModelTableError(f"{where}: bad header ({e})") from None
    f = h.fields.value
    if f.version != VERSION or f.header_bytes != HEADER_BYTES:
        raise ModelTableError(f"{where}: table format version {f.version} (header {f.header_bytes} B), this "
                              f"reader reads version {VERSION}: export it again")
    out = {k: v for k, v in f.items() if not k.startswith("_")}
    out["kind"] = str(out["kind"])
    out["header_crc32"] = h.header_crc32
    return out


def parse(raw: bytes, where: str = "model table") -> ModelTables:
    """Parse a whole file's bytes; ModelTableError names what is wrong."""
    h = parse_header(raw, where)
    if len(raw) != h["file_bytes"]:
        raise ModelTableError(f"{where}: {len(raw)} bytes, the header says {h['file_bytes']}: "
                              f"{'truncated' if len(raw) < h['file_bytes'] else 'trailing bytes'}; export it again")
    if binascii.crc32(raw[HEADER_BYTES:]) != h["body_crc32"]:
        raise ModelTableError(f"{where}: table CRC mismatch: the file is corrupt; export it again")
    layout = table_layout(h["kind"], h["n_layers"])
    if h["n_tables"] != len(layout):
        raise ModelTableError(f"{where}: {h['n_tables']} tables, a {h['kind']} file has {len(layout)}")
    off = HEADER_BYTES + DESC_BYTES * len(layout)
    out = ModelTables(h)
    for i, (name, allowed) in enumerate(layout):
        d = DESCRIPTOR.parse(raw[HEADER_BYTES + DESC_BYTES * i:HEADER_BYTES + DESC_BYTES * (i + 1)])
        if d.typecode not in allowed:
            raise ModelTableError(f"{where}: table {name} has typecode {d.typecode!r}, expected "
                                  f"{' or '.join(allowed)}")
        n = d.count * ITEM_BYTES[d.typecode]
        chunk = raw[off:off + n]
        if len(chunk) != n:
            raise ModelTableError(f"{where}: table {name} runs past the end of the file")
        if name == "NAMES":
            out.tables[name] = bytes(chunk)
        else:
            a = array.array(d.typecode)
            a.frombytes(chunk)
            if sys.byteorder != "little":
                a.byteswap()
            out.tables[name] = a
        off += n
    if off != len(raw):
        raise ModelTableError(f"{where}: {len(raw) - off} bytes after the last table")
    names = out.tables["NAMES"].split(b"\0")
    if len(names) != h["n_classes"] + 2 or names[-1] != b"":
        raise ModelTableError(f"{where}: NAMES holds {len(names) - 1} names, expected 1 + {h['n_classes']} classes")
    out.name = names[0].decode("utf-8")
    out.classes = tuple(s.decode("utf-8") for s in names[1:-1])
    return out


def read(path: Path | str) -> ModelTables:
    """Read and check the model table file ``path`` (errors name it)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise ModelTableError(f"{path}: cannot read ({e.strerror or e})") from None
    return parse(raw, str(path))


def read_classes(path: Path | str) -> tuple:
    """The class names of the model table file ``path``, in the order of its ids."""
    return read(path).classes
