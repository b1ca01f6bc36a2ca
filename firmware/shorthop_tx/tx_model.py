"""In-firmware inference of the classifiers exported by ``rigloop.classifier.export``
(scikit-learn DecisionTree / RandomForest / ExtraTrees, MLP, LDA / LogisticRegression),
integer only and allocation-free per ``predict``.

Use (the tx application, once per feature window)::

    import tx_model, tx_model_params as P     # the generated module
    m = tx_model.Model(P, SCHEMA_HASH)        # refuses a model of another feature layout
    sm = tx_model.Smoother(5, m.n_classes)
    c = m.predict(fe.feat)                    # index into P.CLASSES; m.conf: Q8 0..255
    c = sm.push(c, m.conf)                    # majority of the last 5; sm.conf: mean Q8

``predict(feat)`` reads the full feature vector (``array('i')``, |v| < 2**30) at the
indices of ``P.FEATURES``; it returns the class index (ties go to the lowest index,
as numpy's argmax does) and leaves the confidence in ``conf`` (it returns no tuple,
so it can run under ``micropython.heap_lock()``).

Tables (``P.FORMAT == 1``; docs/classifier.md, "Classifier export and firmware inference")
-------------------------------------------------------------------------------------------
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
from array import array

FORMAT = 1
LIM = 1073741823  # 2**30 - 1: largest MicroPython small int on 32-bit ports

# 2**(-k/16) in Q15, k = 0..16 (round to nearest)
_EXP2 = (32768, 31379, 30048, 28774, 27554, 26386, 25268, 24196, 23170, 22188, 21247,
         20347, 19484, 18658, 17867, 17109, 16384)
_LOG2E_Q14 = 23637  # log2(e) in Q14 (1.442688)


def _schema_error(got, expected):
    return ValueError("model SCHEMA_HASH %r does not match the firmware's feature layout %r: "
                      "retrain or export for this feature layout" % (got, expected))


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
