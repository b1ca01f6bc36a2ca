"""In-firmware inference of the classifiers exported by ``rigloop.classifier.export``
(scikit-learn DecisionTree / RandomForest / ExtraTrees, MLP, LDA / LogisticRegression),
integer only and allocation-free per ``predict``, and the loader of their table files.

Use (the tx application, once at start, then once per feature window)::

    import tx_model
    m = tx_model.load_model("tx_model_formation.bin", SCHEMA_HASH)  # ValueError: see below
    sm = tx_model.Smoother(5, m.n_classes)
    c = m.predict(fe.feat)                    # index into m.classes; m.conf: Q8 0..255
    c = sm.push(c, m.conf)                    # majority of the last 5; sm.conf: mean Q8

``load_model(name, schema_hash, n_features)`` finds ``name`` beside this module or on
``sys.path`` (a board: ``/lib``), reads it with ``readinto`` into ``array``/``bytearray``
buffers allocated once at their final size (no per-element allocation, no
intermediate copy of a table), checks it and returns a ``Model``.  A missing,
truncated, corrupt (either CRC), malformed (a table of the wrong type or size, a child
or leaf index out of range, a feature index >= ``n_features``), too large (MemoryError)
or schema-mismatched file raises ValueError naming the file and what to do, and
nothing else: the caller abstains (tx_app sets status bit 4 and ``classifier_error``).

``predict(feat)`` reads the full feature vector (``array('i')``, |v| < 2**30) at the
indices of ``FEATURES``; it returns the class index (ties go to the lowest index,
as numpy's argmax does) and leaves the confidence in ``conf`` (it returns no tuple,
so it can run under ``micropython.heap_lock()``).

Model table file (``FORMAT`` 1; docs/classifier.md "Model table file"; the host's
``rigloop.codecs.model_table`` declares the same header with construct)
------------------------------------------------------------------------------------
All integers little-endian (the loader refuses a big-endian machine).  Header, 160 B:

====  ====  =====  ============================================================
off   size  type   field
====  ====  =====  ============================================================
0     4     4s     magic ``b"RLTM"``
4     2     u16    format version, 1 (``FORMAT``)
6     2     u16    header bytes, 160
8     4     u32    file bytes (the whole file; anything else is truncated/over-long)
12    4     u32    body CRC-32 (``binascii.crc32``) of bytes 160 .. file bytes
16    1     u8     kind: 1 tree, 2 forest, 3 mlp, 4 linear
17    1     u8     N_CLASSES (2..255)
18    2     u16    n_inputs: entries of FEATURES
20    2     u16    feat width: max(FEATURES) + 1 (``feat`` holds at least this many)
22    2     u16    n_tables: descriptors that follow the header
24    2     u16    N_TREES (tree kinds, 1..32767; 0 dense)
26    2     u16    N_LAYERS (dense; 0 trees)
28    4     u32    n_nodes: internal nodes of all trees
32    4     u32    n_rows: distinct leaf rows
36    1     u8     VAL_Q, leaf probabilities' Q (15: 1.0 = 32768)
37    1     u8     Q_IN, standardised inputs' Q (10), dense
38    1     i8     Q_OUT, the logits' Q, dense
39    1     -      0
40    4     i32    H_MAX, hidden activations' saturation (32767), dense
44    32    ascii  SCHEMA_HASH, the feature layout's hash, NUL-padded
76    32    ascii  dataset hash (the training data set; empty: unknown), NUL-padded
108   48    ascii  git commit of the export (40 hex, "-dirty" if changed; empty: unknown)
156   4     u32    header CRC-32 of bytes 0..155
====  ====  =====  ============================================================

Then n_tables descriptors of 8 bytes (u8 typecode as ASCII ``b B h H i``, 3 zero
bytes, u32 element count), then the tables' elements in descriptor order, packed
(no padding), each ``count * itemsize`` bytes (b/B 1, h/H 2, i 4; signed types
two's complement).  The table order is fixed by the kind:

- every kind: ``NAMES`` B (UTF-8 of NAME then each class name, each ended by NUL:
  N_CLASSES + 1 strings), ``FEATURES`` H (n_inputs);
- tree, forest: ``ROOTS`` h|i (N_TREES), ``NF`` B|H, ``THR`` i, ``LEFT``, ``RIGHT``
  (the ROOTS type) (n_nodes each), ``VAL`` H (n_rows * N_CLASSES, every value <= 32768);
- mlp, linear: ``IN_A`` B, ``IN_LO``, ``IN_HI``, ``IN_C``, ``IN_M``, ``IN_K`` i,
  ``IN_R`` B (n_inputs each), ``LAYERS`` h (4 * N_LAYERS), then per layer k ``Wk``
  b|h (n_in * n_out) and ``Bk`` i (n_out).

Tables (docs/classifier.md, "Classifier export and firmware inference")
-----------------------------------------------------------------------
Tree ensembles (``KIND`` "tree" or "forest"), internal nodes only, all trees in one
table: ``NF[n]`` index into ``feat``, ``THR[n]`` integer threshold (go left iff
``feat[NF[n]] <= THR[n]``, exactly scikit-learn's float32 rule for integer inputs),
``LEFT[n]`` / ``RIGHT[n]`` child codes: ``>= 0`` an internal node, ``< 0`` a leaf
whose probability row is ``r = ~code`` in ``VAL[r * N_CLASSES + c]`` (Q15: 1.0 =
32768, ``array('H')``, rows deduplicated).  ``ROOTS[t]`` is tree t's root code.  The
per-class sums over the trees stay <= N_TREES * 32768 < 2**30 (N_TREES < 32768).
``conf`` = round(sum_win / N_TREES * 256 / 32768) clamped to 255: the averaged
probability of the winning class in Q8.

Dense networks (``KIND`` "mlp" or "linear"): an input stage standardises each used
feature j: ``v = feat[FEATURES[j]] >> IN_A[j]`` (floor), clamped to
``[IN_LO[j], IN_HI[j]]``, ``z = ((v - IN_C[j]) * IN_M[j] + IN_K[j]) >> IN_R[j]``
(IN_K: the rounding half 2**(IN_R - 1) minus the mean's fraction times IN_M, so
the rounding is to nearest): z is (x - mean) / scale in Q``Q_IN``, clamped at +-32
standard deviations.  Layer l (``LAYERS[4l:4l+4]`` = n_in, n_out, shift,
relu): ``acc = B_l[i] + sum_j W_l[i * n_in + j] * src[j]`` with int16 (default) or int8
weights ``W_l`` at a power-of-two scale; the exporter proves |acc| (every partial
sum) < 2**29 from the weights and the input bounds.  Hidden layers: relu, then
``(acc + 2**(shift - 1)) >> shift`` (round half up), saturated at ``H_MAX``.  The
last layer gives logits in Q``Q_OUT``; the class is their argmax.  ``conf`` is the
softmax probability of the winner in Q8, from a base-2 exponential: exp(-t) =
2**(-t log2 e), a 17-entry Q15 table of 2**(-k/16) with linear interpolation
(error < 3e-4 absolute per term), terms beyond exp(-16) dropped; conf =
round(2**23 / sum), clamped to 255.
"""
import binascii
import struct
import sys
from array import array

FORMAT = 1                  # model table file format version (header bytes 4..5)
LIM = 1073741823  # 2**30 - 1: largest MicroPython small int on 32-bit ports
MAGIC = b"RLTM"
HEADER_BYTES = 160          # header, its CRC-32 included
DESC_BYTES = 8              # one table descriptor
_HEAD = "<4sHHIIBBHHHHHIIBBbBi"   # header bytes 0..43 (the table above)
_KINDS = ("", "tree", "forest", "mlp", "linear")
_ITEM = {"b": 1, "B": 1, "h": 2, "H": 2, "i": 4}
_COMMON = (("NAMES", "B"), ("FEATURES", "H"))
_TREE_TABLES = (("ROOTS", "hi"), ("NF", "BH"), ("THR", "i"), ("LEFT", "hi"), ("RIGHT", "hi"), ("VAL", "H"))
_DENSE_TABLES = (("IN_A", "B"), ("IN_LO", "i"), ("IN_HI", "i"), ("IN_C", "i"), ("IN_M", "i"), ("IN_K", "i"),
                 ("IN_R", "B"), ("LAYERS", "h"))
_EXPORT_HINT = "export it again (rigloop train --export) and copy it to the board"
_MISSING_HINT = "export it (rigloop train --export) and copy it to the board (/lib)"

# 2**(-k/16) in Q15, k = 0..16 (round to nearest)
_EXP2 = (32768, 31379, 30048, 28774, 27554, 26386, 25268, 24196, 23170, 22188, 21247,
         20347, 19484, 18658, 17867, 17109, 16384)
_LOG2E_Q14 = 23637  # log2(e) in Q14 (1.442688)


def _schema_error(got, expected):
    return ValueError("model SCHEMA_HASH %r does not match the firmware's feature layout %r: "
                      "retrain or export for this feature layout" % (got, expected))


class Tables:
    """The contents of one model table file, as the attributes ``Model`` reads:
    FORMAT, KIND, NAME, SCHEMA_HASH, DATASET_HASH, GIT_COMMIT, CLASSES (tuple of str),
    N_CLASSES, FEATURES (``array('H')``), N_TREES and VAL_Q (trees) or Q_IN, Q_OUT,
    H_MAX, N_LAYERS (dense), and each table of the file under its name."""


def _alloc(tc, n):
    """``array(tc)`` of n elements in one allocation (readinto overwrites them)."""
    try:
        return array(tc, range(n))      # MicroPython: sized once from len(range), truncating values
    except OverflowError:               # CPython range-checks b/B/h/H
        return array(tc, bytes(n * _ITEM[tc]))


def _ascii(buf, off, n):
    b = bytes(buf[off:off + n])
    i = b.find(b"\0")
    return (b[:i] if i >= 0 else b).decode()


def _bad(where, what):
    return ValueError("%s: %s; %s" % (where, what, _EXPORT_HINT))


def find(name):
    """Path of the model table file ``name``: beside this module, then on ``sys.path``
    (a board: ``/lib``); None when it is nowhere.  A name with a ``/`` is returned as is."""
    if "/" in name or "\\" in name:
        return name
    import os
    dirs = []
    here = globals().get("__file__")
    if here:
        i = max(here.rfind("/"), here.rfind("\\"))
        dirs.append(here[:i] if i >= 0 else "")
    dirs.extend(sys.path)
    for d in dirs:
        p = (d + "/" + name) if d else name
        try:
            os.stat(p)
            return p
        except OSError:
            pass
    return None


def load(path, schema_hash=None, n_features=None):
    """Read and check the model table file ``path`` (format in the module docstring).

    ``schema_hash``: the firmware's feature-layout hash (None: not checked);
    ``n_features``: length of the feature vector the model will be given (None: not
    checked).  Returns a :class:`Tables`.  Raises ValueError, naming the file, for a
    missing, truncated, over-long or corrupt file, a format it does not read, tables of
    the wrong type or size, indices out of range, a schema mismatch, or tables that
    do not fit in RAM."""
    if sys.byteorder != "little":
        raise ValueError("%s: model tables are little-endian, this machine is not" % path)
    try:
        f = open(path, "rb")
    except OSError:
        raise ValueError("%s: no such model table file: %s" % (path, _MISSING_HINT))
    try:
        return _read(f, path, schema_hash, n_features)
    except MemoryError:
        raise ValueError("%s: the tables do not fit in RAM: export a smaller model (--trees, --depth, "
                         "--min-leaf)" % path)
    except OSError as e:
        raise ValueError("%s: read error (%s)" % (path, e))
    finally:
        f.close()


def load_model(name, schema_hash=None, n_features=None):
    """``Model`` of the model table file ``name`` (see :func:`find`, :func:`load`);
    ValueError naming the file when it is missing or unusable."""
    p = find(name)
    if p is None:
        raise ValueError("%s: no such model table file beside tx_model or on sys.path: %s" % (name, _MISSING_HINT))
    return Model(load(p, schema_hash, n_features))        # load checked the schema


def _read(f, where, schema_hash, n_features):
    hdr = bytearray(HEADER_BYTES)
    if f.readinto(hdr) != HEADER_BYTES:
        raise _bad(where, "shorter than the %d-byte header (truncated)" % HEADER_BYTES)
    if hdr[0:4] != MAGIC:
        raise _bad(where, "not a model table file (magic %r)" % bytes(hdr[0:4]))
    if binascii.crc32(memoryview(hdr)[0:HEADER_BYTES - 4]) != struct.unpack_from("<I", hdr, HEADER_BYTES - 4)[0]:
        raise _bad(where, "header CRC mismatch (corrupt file)")
    (_, ver, hb, file_bytes, body_crc, kind, nc, n_in, width, n_tab, n_trees, n_layers, n_nodes, n_rows,
     val_q, q_in, q_out, _, h_max) = struct.unpack_from(_HEAD, hdr, 0)
    if ver != FORMAT or hb != HEADER_BYTES:
        raise _bad(where, "table format version %d (header %d B), this runtime reads version %d" % (ver, hb, FORMAT))
    if kind < 1 or kind >= len(_KINDS) or nc < 2:
        raise _bad(where, "model kind %d with %d classes is not one this runtime runs" % (kind, nc))
    schema = _ascii(hdr, 44, 32)
    if schema_hash is not None and schema != schema_hash:
        e = _schema_error(schema, schema_hash)
        raise ValueError("%s: %s" % (where, e.args[0]))
    if n_features is not None and width > n_features:
        raise _bad(where, "the model reads feature %d, the feature vector has %d" % (width - 1, n_features))
    trees = kind <= 2
    if trees and (n_trees < 1 or n_trees >= 32768 or val_q != 15):
        raise _bad(where, "%d trees with Q%d leaves: 1..32767 trees, Q15 leaves" % (n_trees, val_q))
    layout = list(_COMMON) + list(_TREE_TABLES if trees else _DENSE_TABLES)
    if not trees:
        for k in range(n_layers):
            layout.append(("W%d" % k, "bh"))
            layout.append(("B%d" % k, "i"))
    if n_tab != len(layout):
        raise _bad(where, "%d tables, a %s model has %d" % (n_tab, _KINDS[kind], len(layout)))
    desc = bytearray(DESC_BYTES * n_tab)
    if f.readinto(desc) != len(desc):
        raise _bad(where, "truncated in the table descriptors")
    crc = binascii.crc32(desc)
    total = HEADER_BYTES + len(desc)
    for i in range(n_tab):
        tc = chr(desc[DESC_BYTES * i])
        if tc not in layout[i][1]:
            raise _bad(where, "table %s has type %r, expected %s" % (layout[i][0], tc, " or ".join(layout[i][1])))
        total += struct.unpack_from("<I", desc, DESC_BYTES * i + 4)[0] * _ITEM[tc]
    if total != file_bytes:   # bounds every allocation below by the (header-CRC'd) file size
        raise _bad(where, "its tables add up to %d bytes, the header says %d" % (total, file_bytes))
    t = Tables()
    lay = None
    for i in range(n_tab):
        name = layout[i][0]
        tc = chr(desc[DESC_BYTES * i])
        n = struct.unpack_from("<I", desc, DESC_BYTES * i + 4)[0]
        want = -1                            # expected element count (-1: any)
        if name == "FEATURES" or name.startswith("IN_"):
            want = n_in
        elif name == "ROOTS":
            want = n_trees
        elif name in ("NF", "THR", "LEFT", "RIGHT"):
            want = n_nodes
        elif name == "VAL":
            want = n_rows * nc
        elif name == "LAYERS":
            want = 4 * n_layers
        elif lay is not None:                # Wk, Bk: sizes from LAYERS (read before them)
            k = int(name[1:])
            want = lay[4 * k] * lay[4 * k + 1] if name[0] == "W" else lay[4 * k + 1]
        if want >= 0 and n != want:
            raise _bad(where, "table %s has %d entries, expected %d" % (name, n, want))
        buf = _alloc(tc, n)
        if n and f.readinto(buf) != n * _ITEM[tc]:
            raise _bad(where, "truncated in table %s" % name)
        crc = binascii.crc32(buf, crc)
        setattr(t, name, buf)
        if name == "LAYERS":
            lay = buf
    if f.readinto(bytearray(1)):
        raise _bad(where, "trailing bytes after the last table")
    if crc != body_crc:
        raise _bad(where, "table CRC mismatch (corrupt file)")
    names = bytes(getattr(t, "NAMES")).split(b"\0")
    if len(names) != nc + 2 or names[-1] != b"":
        raise _bad(where, "NAMES holds %d names, expected 1 + %d classes" % (len(names) - 1, nc))
    feats = getattr(t, "FEATURES")
    fmax = 0
    for j in range(n_in):
        if feats[j] > fmax:
            fmax = feats[j]
    if n_in and fmax + 1 != width:
        raise _bad(where, "FEATURES reach index %d, the header says width %d" % (fmax, width))
    scal = {"FORMAT": ver, "KIND": _KINDS[kind], "NAME": names[0].decode(), "SCHEMA_HASH": schema,
            "DATASET_HASH": _ascii(hdr, 76, 32), "GIT_COMMIT": _ascii(hdr, 108, 48),
            "CLASSES": tuple(s.decode() for s in names[1:-1]), "N_CLASSES": nc}
    if trees:
        scal["N_TREES"] = n_trees
        scal["VAL_Q"] = val_q
        _check_trees(t, width, n_rows, where)
    else:
        scal["Q_IN"] = q_in
        scal["Q_OUT"] = q_out
        scal["H_MAX"] = h_max
        scal["N_LAYERS"] = n_layers
        _check_dense(t, n_in, nc, n_layers, where)
    for key in scal:
        setattr(t, key, scal[key])
    return t


def _child_bad(c, n, nn, n_rows):
    """A LEFT/RIGHT code of node ``n`` that is neither a later node nor a leaf row in range."""
    return (c >= 0 and (c <= n or c >= nn)) or (c < 0 and ~c >= n_rows)


def _check_trees(t, width, n_rows, where):
    """Every path ends at a leaf row in range (a child's index is above its parent's),
    every feature index is below ``width`` and every leaf value at most 1.0 (Q15)."""
    nf = getattr(t, "NF")
    left = getattr(t, "LEFT")
    right = getattr(t, "RIGHT")
    nn = len(nf)
    for n in range(nn):
        if nf[n] >= width:
            raise _bad(where, "node %d reads feature %d, beyond the width %d" % (n, nf[n], width))
        # (no tuple here: the loop runs once per node and must not allocate)
        if _child_bad(left[n], n, nn, n_rows):
            raise _bad(where, "node %d has child code %d out of range" % (n, left[n]))
        if _child_bad(right[n], n, nn, n_rows):
            raise _bad(where, "node %d has child code %d out of range" % (n, right[n]))
    for c in getattr(t, "ROOTS"):
        if c >= nn or (c < 0 and ~c >= n_rows):
            raise _bad(where, "root code %d out of range" % c)
    for v in getattr(t, "VAL"):
        if v > 32768:
            raise _bad(where, "leaf value %d above 1.0 (Q15)" % v)


def _check_dense(t, n_in, nc, n_layers, where):
    """Layer shapes chain from the inputs to the classes; shifts within 0..30."""
    lay = getattr(t, "LAYERS")
    prev = n_in
    for k in range(n_layers):
        if lay[4 * k] != prev or lay[4 * k + 1] < 1 or not 0 <= lay[4 * k + 2] <= 30 or lay[4 * k + 3] not in (0, 1):
            raise _bad(where, "layer %d shape (%d, %d, %d, %d) does not chain" % (
                k, lay[4 * k], lay[4 * k + 1], lay[4 * k + 2], lay[4 * k + 3]))
        prev = lay[4 * k + 1]
    if n_layers < 1 or prev != nc:
        raise _bad(where, "the last layer gives %d outputs for %d classes" % (prev, nc))
    for a in (getattr(t, "IN_A"), getattr(t, "IN_R")):
        for v in a:
            if v > 30:
                raise _bad(where, "input shift %d above 30" % v)


class Model:
    """An exported classifier.  ``params``: the generated module (or any object with
    its attributes); ``schema_hash``: the firmware's feature-layout hash, or None to
    skip the check.  Raises ValueError on a hash or format mismatch."""

    def __init__(self, params, schema_hash=None):
        p = params
        if schema_hash is not None and p.SCHEMA_HASH != schema_hash:
            raise _schema_error(p.SCHEMA_HASH, schema_hash)
        if p.FORMAT != FORMAT:
            raise ValueError("model table FORMAT %d, this runtime reads %d: export again" % (p.FORMAT, FORMAT))
        self.kind = p.KIND
        self.classes = p.CLASSES
        self.n_classes = p.N_CLASSES
        self.cls = 0
        self.conf = 0   # Q8, 0..255
        self.acc = array("i", [0] * self.n_classes)   # per-class sums (trees) / logits (dense)
        self.trees = p.KIND in ("tree", "forest")
        if self.trees:
            self.n_trees = p.N_TREES
            self.roots = p.ROOTS
            self.nf = p.NF
            self.thr = p.THR
            self.left = p.LEFT
            self.right = p.RIGHT
            self.val = p.VAL
            self.conf_div = p.N_TREES * 128         # sum / (N_TREES * 2**15) * 2**8
            self.conf_half = p.N_TREES * 64
        else:
            n = len(p.FEATURES)
            self.n_in = n
            self.fmap = array("H", p.FEATURES)
            self.in_a = p.IN_A
            self.in_lo = p.IN_LO
            self.in_hi = p.IN_HI
            self.in_c = p.IN_C
            self.in_m = p.IN_M
            self.in_r = p.IN_R
            self.in_k = p.IN_K
            self.h_max = p.H_MAX
            self.q_out = p.Q_OUT
            self.n_layers = p.N_LAYERS
            self.layers = p.LAYERS
            self.w = [getattr(p, "W%d" % k) for k in range(p.N_LAYERS)]
            self.b = [getattr(p, "B%d" % k) for k in range(p.N_LAYERS)]
            # buffers: bufs[0] the standardised input, bufs[k + 1] the output of layer k
            self.bufs = [array("i", [0] * n)]
            for k in range(p.N_LAYERS):
                self.bufs.append(array("i", [0] * p.LAYERS[4 * k + 1]))
            # softmax: differences of logits at or above tcap (16 in real units) give 0
            q = p.Q_OUT
            self.tcap = (16 << q) if q <= 24 else LIM
            self.exp2 = array("H", _EXP2)

    def predict(self, feat):
        """Class index for the feature vector ``feat``; the confidence (Q8) in ``conf``."""
        if self.trees:
            c = self._trees(feat)
        else:
            c = self._dense(feat)
        self.cls = c
        return c

    # ---- trees ----
    def node_left(self, node, x):
        """Decision of internal node ``node`` for feature value ``x``: True = left."""
        return x <= self.thr[node]

    def leaf_row(self, t, feat):
        """Row of ``VAL`` reached by tree ``t`` for ``feat``."""
        n = self.roots[t]
        nf = self.nf
        thr = self.thr
        while n >= 0:
            if feat[nf[n]] <= thr[n]:
                n = self.left[n]
            else:
                n = self.right[n]
        return ~n

    def _trees(self, feat):
        acc = self.acc
        nc = self.n_classes
        for c in range(nc):
            acc[c] = 0
        roots = self.roots
        nf = self.nf
        thr = self.thr
        left = self.left
        right = self.right
        val = self.val
        for t in range(self.n_trees):
            n = roots[t]
            while n >= 0:
                if feat[nf[n]] <= thr[n]:
                    n = left[n]
                else:
                    n = right[n]
            o = (~n) * nc
            for c in range(nc):
                acc[c] += val[o + c]
        best = 0
        bv = acc[0]
        for c in range(1, nc):
            if acc[c] > bv:
                best = c
                bv = acc[c]
        q = (bv + self.conf_half) // self.conf_div
        self.conf = 255 if q > 255 else q
        return best

    # ---- dense (MLP, linear) ----
    def _dense(self, feat):
        bufs = self.bufs
        z = bufs[0]
        fmap = self.fmap
        ia = self.in_a
        lo = self.in_lo
        hi = self.in_hi
        ic = self.in_c
        im = self.in_m
        ir = self.in_r
        ik = self.in_k
        for j in range(self.n_in):
            v = feat[fmap[j]] >> ia[j]
            if v < lo[j]:
                v = lo[j]
            elif v > hi[j]:
                v = hi[j]
            z[j] = ((v - ic[j]) * im[j] + ik[j]) >> ir[j]
        lay = self.layers
        hmax = self.h_max
        nl = self.n_layers
        for k in range(nl):
            src = bufs[k]
            dst = bufs[k + 1]
            w = self.w[k]
            b = self.b[k]
            n_in = lay[4 * k]
            n_out = lay[4 * k + 1]
            sh = lay[4 * k + 2]
            relu = lay[4 * k + 3]
            half = (1 << (sh - 1)) if sh > 0 else 0
            wi = 0
            for i in range(n_out):
                a = b[i]
                for j in range(n_in):
                    a += w[wi + j] * src[j]
                wi += n_in
                if relu:
                    if a <= 0:
                        a = 0
                    else:
                        a = (a + half) >> sh
                        if a > hmax:
                            a = hmax
                dst[i] = a
        out = bufs[nl]
        nc = self.n_classes
        best = 0
        bv = out[0]
        for c in range(1, nc):
            if out[c] > bv:
                best = c
                bv = out[c]
        # softmax of the winner: 1 / sum_k 2**(-(bv - out[k]) log2 e), Q15 terms
        q = self.q_out
        cap = self.tcap
        e2 = self.exp2
        s = 0
        for c in range(nc):
            t = bv - out[c]              # >= 0, < 2**30 (|logits| < 2**29)
            if t >= cap:
                continue
            if q >= 8:
                t = t >> (q - 8)         # Q8, floor
            else:
                t = t << (8 - q)
            u = (t * _LOG2E_Q14 + 8192) >> 14   # base-2 exponent, Q8; t < 4096
            i = u >> 8
            if i >= 16:
                continue
            f = u & 255
            k = f >> 4
            e = e2[k] - (((e2[k] - e2[k + 1]) * (f & 15)) >> 4)
            s += e >> i
        c8 = (8388608 + (s >> 1)) // s   # 2**23 / s, s >= 32768 (the winner's term)
        self.conf = 255 if c8 > 255 else c8
        return best


class Smoother:
    """Majority vote over the last ``n`` decisions (preallocated ring buffer).

    ``push(cls, conf_q8)`` returns the most frequent class among the buffered
    decisions; ties go to the tied class decided most recently.  ``conf`` is the
    mean confidence (Q8, floor) of the buffered decisions, ``count`` how many
    are buffered (< n until the buffer has filled).  Classes are 0..n_classes-1.
    """

    def __init__(self, n, n_classes=16):
        if n < 1 or n > 255:
            raise ValueError("Smoother length must be 1..255")
        self.n = n
        self.n_classes = n_classes
        self.hist = bytearray(n)
        self.hconf = bytearray(n)
        self.votes = array("B", [0] * n_classes)
        self.count = 0
        self.head = 0     # index of the next write
        self.sum = 0
        self.cls = 0
        self.conf = 0

    def reset(self):
        self.count = 0
        self.head = 0
        self.sum = 0
        self.cls = 0
        self.conf = 0
        for c in range(self.n_classes):
            self.votes[c] = 0

    def push(self, cls, conf):
        if cls < 0 or cls >= self.n_classes:
            raise ValueError("class index out of range")
        n = self.n
        h = self.head
        hist = self.hist
        hc = self.hconf
        votes = self.votes
        if self.count == n:
            votes[hist[h]] -= 1
            self.sum -= hc[h]
        else:
            self.count += 1
        conf = 0 if conf < 0 else (255 if conf > 255 else conf)
        hist[h] = cls
        hc[h] = conf
        votes[cls] += 1
        self.sum += conf
        h += 1
        if h == n:
            h = 0
        self.head = h
        best = 0
        for c in range(self.n_classes):
            if votes[c] > best:
                best = votes[c]
        # newest first: the first class holding the best count
        i = h
        win = cls
        for _ in range(self.count):
            i -= 1
            if i < 0:
                i = n - 1
            if votes[hist[i]] == best:
                win = hist[i]
                break
        self.cls = win
        self.conf = self.sum // self.count
        return win
