"""Boot-time checks of the rig controller: the rig key, the boot epoch, and the
signed firmware bundle and config files (issue 21).

Boot time only: this module allocates freely (file reads, ``hashlib``, JSON) and is
never called from the control step.  Pure: every path is ``root`` + the board path,
so the tests run it under CPython on a directory (``root="/tmp/x"``); on a board
``root`` is ``""``.  ``rigloop flash`` also runs this very source over the raw REPL
to check the staged ``NAME.new`` files before it swaps them in (``staged_report``).

Files on the board::

    /rig_key.bin        the rig key, 36 bytes: b"RK", format 1, key id (0..255,
                        +1 mod 256 at each rotation), then the 32 key bytes
    /boot_count         the boot epoch as decimal text, 1..65535; +1 at every boot,
                        65535 wraps to 1 (a missing or unreadable file restarts at 1)
    /manifest.json      what ``rigloop build`` built: every file's SHA-256
    /manifest.sig       the manifest's signature
    /NAME.sig           the signature of each config file NAME (CONFIGS)
    /NAME.bak, /NAME.sig.bak   the previous config and its signature (kept by rigloop flash)

Signature file (JSON, one object)::

    {"format": "rigloop-sig", "version": 1, "alg": "hmac-sha256", "key_id": K,
     "file": "/manifest.json", "mac": "<64 hex digits>"}

``mac`` = HMAC-SHA-256(rig key, file + b"\\x00" + the file's bytes), ``file`` the
board path it signs (so a signature cannot be moved to another file; a ``.bak``
carries the signature of its original name).  Symmetric: whoever holds the rig key
can sign (the host's key store, the board); Ed25519 would let the board verify
without being able to sign - not done yet.

Policy (docs/security.md "Keys and signed firmware"):

- a board with a key runs only a bundle whose manifest is signed with that key id
  and whose every listed code file matches the manifest's SHA-256; each config file
  present must carry a valid ``.sig``.  A config that fails falls back to its
  ``.bak`` when that verifies; anything else refuses: the controller is not started
  (no commands go out, the rig stays stopped) and the boot line says why;
- a board without a key still checks every listed file's hash (corruption), boots an
  unsigned or a signed bundle, and says ``no rig key``: the controller then refuses
  to arm (rc_protocol), so nothing moves until a key is provisioned;
- config entries of the manifest are what the build included; configs are checked by
  their own ``.sig`` (a ``--config-only`` push leaves the manifest as it is);
- a module that would shadow a bundle module (``/NAME.py``, ``/NAME.mpy``,
  ``/lib/NAME.py`` beside ``/lib/NAME.mpy``) is refused.
"""
import binascii
import hashlib
import json
import os

KEY_PATH = "/rig_key.bin"
KEY_MAGIC = b"RK"
KEY_FORMAT = 1
KEY_LEN = 32
KEY_FILE_LEN = 36          # magic 2 + format 1 + key id 1 + key 32
EPOCH_PATH = "/boot_count"
EPOCH_MAX = 65535
MANIFEST = "/manifest.json"
MANIFEST_SIG = "/manifest.sig"
CONFIGS = ("/rig_config.json", "/wob_schedule.json")
SIG_FORMAT = "rigloop-sig"
SIG_VERSION = 1
SIG_ALG = "hmac-sha256"
STAGED = ".new"            # rigloop flash's temporary names
CHUNK = 1024
NO_KEY = "no rig key: provision one with rigloop flash --rig NAME"


def _exists(p):
    try:
        os.stat(p)
        return True
    except OSError:
        return False


def _pick(root, path, staged):
    """The file to check for board ``path``: its staged ``.new`` copy when there is
    one and ``staged``, else the installed file."""
    if staged and _exists(root + path + STAGED):
        return root + path + STAGED
    return root + path


class Hmac:
    """HMAC-SHA-256 (RFC 2104) over ``hashlib.sha256``, fed in pieces."""

    def __init__(self, key):
        if len(key) > 64:
            key = hashlib.sha256(key).digest()
        ip = bytearray(64)
        op = bytearray(64)
        for i in range(64):
            b = key[i] if i < len(key) else 0
            ip[i] = b ^ 0x36
            op[i] = b ^ 0x5C
        self._op = op
        self._h = hashlib.sha256(ip)

    def update(self, data):
        self._h.update(data)

    def digest(self):
        h = hashlib.sha256(self._op)
        h.update(self._h.digest())
        return h.digest()


def hmac_sha256(key, data):
    m = Hmac(key)
    m.update(data)
    return m.digest()


def _feed(h, path):
    f = open(path, "rb")
    try:
        while True:
            b = f.read(CHUNK)
            if not b:
                break
            h.update(b)
    finally:
        f.close()


def sha256_file(path):
    """Hex SHA-256 of a file; raises OSError when it cannot be read."""
    h = hashlib.sha256()
    _feed(h, path)
    return binascii.hexlify(h.digest()).decode()


def mac_file(key, name, path):
    """HMAC of ``name`` + NUL + the bytes of the file at ``path``."""
    m = Hmac(key)
    m.update(name.encode())
    m.update(b"\x00")
    _feed(m, path)
    return m.digest()


def eq_const(a, b):
    """Equal bytes, compared in time independent of where they differ."""
    if len(a) != len(b):
        return False
    d = 0
    for i in range(len(a)):
        d |= a[i] ^ b[i]
    return d == 0


def read_key(root="", staged=False):
    """(key bytes, key id, problem): (None, -1, None) without a key file; a file that
    is not a key gives (None, -1, why)."""
    p = _pick(root, KEY_PATH, staged)
    try:
        f = open(p, "rb")
    except OSError:
        return None, -1, None
    try:
        data = f.read()
    finally:
        f.close()
    if len(data) != KEY_FILE_LEN or data[0:2] != KEY_MAGIC or data[2] != KEY_FORMAT:
        return None, -1, ("%s is not a rig key (%d bytes: b'RK', format 1, id, key): provision the key "
                          "again with rigloop flash --rig NAME" % (KEY_PATH, KEY_FILE_LEN))
    return bytes(data[4:]), data[3], None


def next_epoch(root=""):
    """Advance the boot counter: (epoch 1..65535, problem or None).  Read, +1
    (65535 -> 1; missing/unreadable -> 1), written back before it is used."""
    p = root + EPOCH_PATH
    n = 0
    try:
        f = open(p)
        try:
            n = int(f.read().strip())
        finally:
            f.close()
    except (OSError, ValueError):
        n = 0
    if n < 1 or n >= EPOCH_MAX:
        n = 0
    n += 1
    try:
        f = open(p, "w")
        try:
            f.write("%d\n" % n)
        finally:
            f.close()
    except OSError as e:
        return n, "%s not written (%s): frames from before this boot may be replayable" % (EPOCH_PATH, e)
    return n, None


def check_sig(name, sig_path, file_path, key, key_id):
    """None when ``sig_path`` holds a valid signature of ``file_path`` as ``name``
    for this key, else the reason."""
    try:
        f = open(sig_path)
    except OSError:
        return "%s is not signed (no %s): a keyed board takes signed files only: flash with rigloop flash " \
               "--rig NAME" % (name, name + ".sig" if name != MANIFEST else MANIFEST_SIG)
    try:
        try:
            s = json.load(f)
        finally:
            f.close()
    except ValueError:
        s = None
    if (not isinstance(s, dict) or s.get("format") != SIG_FORMAT or s.get("version") != SIG_VERSION
            or s.get("alg") != SIG_ALG):
        return "%s: its signature file is not a rigloop-sig v1 hmac-sha256 signature: flash again" % name
    if s.get("file") != name:
        return "%s: the signature is for %s: flash again" % (name, s.get("file"))
    if s.get("key_id") != key_id:
        return ("%s is signed with key id %s, the board holds key id %d: flash again with this rig's "
                "current key (rigloop flash --rig NAME)" % (name, s.get("key_id"), key_id))
    mac = s.get("mac")
    try:
        want = binascii.unhexlify(mac.encode()) if isinstance(mac, str) else b""
    except (ValueError, TypeError):
        want = b""
    try:
        got = mac_file(key, name, file_path)
    except OSError:
        return "%s is missing: flash again" % name
    if not eq_const(want, got):
        return ("%s: the signature does not match (changed after it was signed, or signed with another "
                "key): flash again with rigloop flash" % name)
    return None


class Verdict:
    """The outcome of :func:`verify`.  ``ok``: the controller may start; ``reason``
    and ``path`` say why not.  ``configs``: board path -> the file to load (the
    config itself, or its verified ``.bak``); a config not on the board is absent."""

    def __init__(self):
        self.ok = False
        self.keyed = False
        self.key_id = -1
        self.key_problem = None
        self.signed = False
        self.has_manifest = False
        self.files = 0
        self.reason = None
        self.path = None
        self.configs = {}
        self.config_state = {}    # board path -> "signed" | "unverified" | "previous"
        self.notes = []
        self.key = None           # boot only (never reported)
        self.epoch = 0
        self.epoch_problem = None

    def as_dict(self):
        return {"ok": self.ok, "keyed": self.keyed, "key_id": self.key_id if self.keyed else None,
                "key_problem": self.key_problem, "signed": self.signed, "manifest": self.has_manifest,
                "files_verified": self.files, "configs": self.config_state, "refused": self.reason,
                "refused_path": self.path, "notes": self.notes}


def _verify_bundle(v, root, staged, key, kid):
    mpath = _pick(root, MANIFEST, staged)
    if not _exists(mpath):
        if key is None:
            v.notes.append("no manifest: bundle not verified")
            return None
        v.path = MANIFEST
        return "no %s: a keyed board runs signed bundles only: flash with rigloop flash --rig NAME" % MANIFEST
    v.has_manifest = True
    if key is not None:
        why = check_sig(MANIFEST, _pick(root, MANIFEST_SIG, staged), mpath, key, kid)
        if why:
            v.path = MANIFEST
            return why
        v.signed = True
    elif _exists(_pick(root, MANIFEST_SIG, staged)):
        v.notes.append("signature not checked")
    try:
        f = open(mpath)
        try:
            man = json.load(f)
        finally:
            f.close()
        entries = man["files"]
    except (OSError, ValueError, KeyError, TypeError):
        v.path = MANIFEST
        return "%s is not a rigloop manifest: flash again" % MANIFEST
    mods = []
    for e in entries:
        p = e["path"]
        if p in CONFIGS:
            continue
        try:
            h = sha256_file(_pick(root, p, staged))
        except OSError:
            v.path = p
            return "%s is missing (the manifest lists it): flash again with rigloop flash" % p
        if h != e["sha256"]:
            v.path = p
            return ("%s does not match the %smanifest's SHA-256 (changed on the board since it was "
                    "built): flash again with rigloop flash" % (p, "signed " if v.signed else ""))
        v.files += 1
        if p.startswith("/lib/") and p.endswith(".mpy"):
            mods.append(p[5:-4])
    for m in mods:
        for s in ("/lib/" + m + ".py", "/" + m + ".py", "/" + m + ".mpy"):
            if _exists(root + s):
                v.path = s
                return "%s would be imported in place of /lib/%s.mpy: remove it (rigloop flash does)" % (s, m)
    return None


def _verify_config(v, root, name, staged, key, kid):
    fp = _pick(root, name, staged)
    if not _exists(fp):
        return None
    if key is None:
        v.configs[name] = fp
        v.config_state[name] = "unverified"
        return None
    why = check_sig(name, _pick(root, name + ".sig", staged), fp, key, kid)
    if why is None:
        v.configs[name] = fp
        v.config_state[name] = "signed"
        return None
    v.path = name
    if staged:
        return why
    bak = root + name + ".bak"
    if _exists(bak) and check_sig(name, root + name + ".sig.bak", bak, key, kid) is None:
        v.configs[name] = bak
        v.config_state[name] = "previous"
        v.notes.append("%s REFUSED (%s), the previous %s.bak used" % (name, why, name))
        v.path = None
        return None
    return why + " (no verified %s.bak to fall back to)" % name


def verify(root="", staged=False):
    """Check the key, the bundle and the config files (``staged``: each file's ``.new``
    copy where there is one, as rigloop flash leaves them before the swap)."""
    v = Verdict()
    key, kid, problem = read_key(root, staged)
    v.keyed = key is not None
    v.key_id = kid
    v.key_problem = problem
    why = _verify_bundle(v, root, staged, key, kid)
    if why is None:
        for name in CONFIGS:
            why = _verify_config(v, root, name, staged, key, kid)
            if why:
                break
    if why:
        v.reason = why
        return v
    v.ok = True
    v.key = key
    return v


def boot(root=""):
    """What a board layer runs at boot: verify the installed files, then advance the
    boot epoch.  The Verdict carries ``key``/``key_id`` (when ok and keyed) and
    ``epoch``."""
    v = verify(root, False)
    v.epoch, v.epoch_problem = next_epoch(root)
    return v


def describe(v):
    """The boot line's part about the bundle, the key and the epoch."""
    if not v.ok:
        return "REFUSED: %s; controller not started (the rig stays stopped)" % v.reason
    if v.signed:
        s = "bundle signed key %d (%d files)" % (v.key_id, v.files)
    elif v.has_manifest:
        s = "bundle unsigned (%d files)" % v.files
    else:
        s = "bundle not verified (no manifest)"
    for n in v.notes:
        s += ", " + n
    if not v.keyed:
        s += ", " + (v.key_problem or NO_KEY)
    s += ", epoch %d" % v.epoch
    if v.epoch_problem:
        s += " (" + v.epoch_problem + ")"
    return s


def staged_report(root=""):
    """JSON of :func:`verify` over the staged files: rigloop flash's check before the swap."""
    return json.dumps(verify(root, True).as_dict())
