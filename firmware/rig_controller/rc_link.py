"""Serial link of the rig controller: bytes in, frames to the protocol, one control
step per lockstep tick, frames out.  Pure logic: the caller moves the bytes (a UART
on a board, stdin/stdout of the virtual board, a pyserial port on CPython).

Lockstep (HIL with a virtual board): a ``HilSync`` frame (rig.dbc) means "the sensor
frames of step SyncStep have all been sent: run one control step of SyncDt now".
The link runs :meth:`step`, queues the controller's frames and then a
``HilSyncDone`` echo, so the HIL knows the step's output is complete.  Frames after
the tick belong to the next step, exactly as on a CAN bus sampled at the tick.

Free-running (a board on its own timer): the caller feeds what arrived and calls
:meth:`step` itself every control period; ``HilSync`` never arrives.

Output: ``out[0:n_out]`` holds the encoded bytes to send; the caller sends them and
sets ``n_out = 0``.  If the caller falls behind, frames that do not fit are dropped
and counted in ``tx_dropped`` (never an exception).  Allocation-free per byte and
per step.
"""
import rig_msgs as M
from canpack import getsig, setsig
from serial_frame import FrameCodec

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

FRAME_MAX = const(16)                 # MAX_ENCODED (15) + the 0x00 delimiter
OUT_FRAMES = const(32)                # room for two steps of output


class BoardLink:
    def __init__(self, ctrl, proto):
        self.ctrl = ctrl
        self.proto = proto
        self.rx = FrameCodec()
        self.tx = FrameCodec()
        self.wire = bytearray(FRAME_MAX)
        self.out = bytearray(FRAME_MAX * OUT_FRAMES)
        self.n_out = 0
        self.tx_dropped = 0
        self.ticks = 0
        self.last_frames = 0          # frames queued by the last step
        self.b_done = bytearray(M.DLC_HIL_SYNC_DONE)
        self.rx_errors = 0            # the decoder's errors already counted in proto.bad_frames

    def feed(self, buf, n):
        """Feed ``n`` received bytes of ``buf``; runs a step per HilSync tick."""
        rx = self.rx
        i = 0
        while i < n:
            if rx.feed(buf[i]):
                if rx.can_id == M.ID_HIL_SYNC and rx.dlc == M.DLC_HIL_SYNC:
                    self.ticks += 1
                    step = getsig(rx.data, M.SYNC_STEP)
                    self.step(getsig(rx.data, M.SYNC_DT))
                    setsig(self.b_done, M.DONE_STEP, step)
                    setsig(self.b_done, M.DONE_FRAMES, self.last_frames)
                    self._send(M.ID_HIL_SYNC_DONE, self.b_done, M.DLC_HIL_SYNC_DONE)
                else:
                    self.proto.on_frame(rx.can_id, rx.data, rx.dlc)
            i += 1
        # a frame the decoder refused (CRC, COBS, length - e.g. a 29-bit id or a DLC
        # beyond the data written as raw bytes) counts in CtrlDiag.BadFrames
        e = rx.errors()
        if e != self.rx_errors:
            p = self.proto
            if p.bad_frames < 0x3FFFFFFF:
                p.bad_frames += e - self.rx_errors
            self.rx_errors = e

    def step(self, dt_us):
        """One control period, then queue its frames."""
        self.ctrl.step(dt_us)       # never raises
        p = self.proto
        nq = p.collect()
        q = 0
        while q < nq:
            self._send(p.q_id[q], p.q_buf[q], p.q_dlc[q])
            q += 1
        self.last_frames = nq

    def _send(self, can_id, buf, dlc):
        k = self.tx.encode(can_id, buf, dlc, self.wire)
        o = self.n_out
        if o + k > len(self.out):
            self.tx_dropped += 1
            return
        out = self.out
        w = self.wire
        j = 0
        while j < k:
            out[o + j] = w[j]
            j += 1
        self.n_out = o + k
