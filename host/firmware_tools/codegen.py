"""Generate the firmware's message modules (message ids, lengths, signal specs and value
tables) from the DBC files, so the firmware packs exactly what cantools decodes:

- ``firmware/lib/rig.dbc`` -> ``rig_msgs.py`` (the rig bus, CAN and serial)
- ``firmware/lib/toolbus.dbc`` -> ``tool_msgs.py`` (the downhole tool bus)
- ``firmware/lib/shorthop.dbc`` -> ``sh_msgs.py`` (the short-hop payloads, up to 64
  bytes: *wide* signal specs, see ``canpack``)

``rigloop gen msgs`` writes them; ``rigloop gen msgs --check`` exits 1 if a checked-in
file differs from what its DBC gives (CI runs this through the tests).
"""
from __future__ import annotations

import re
from pathlib import Path

from rigloop.firmware_tools import paths

MAX_BITS = 29


def _snake(name: str) -> str:
    s = re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", name)
    return re.sub(r"[^A-Za-z0-9]+", "_", s).upper().strip("_")


# DBC file name -> generated module name, and whether it needs wide signal specs
GENERATED = {"rig.dbc": ("rig_msgs.py", False), "toolbus.dbc": ("tool_msgs.py", False),
             "shorthop.dbc": ("sh_msgs.py", True)}


def render(dbc: Path, wide: bool | None = None) -> str:
    if wide is None:
        wide = GENERATED.get(dbc.name, ("", False))[1]
    import cantools          # imported here: the CLI starts without it
    db = cantools.database.load_file(str(dbc))
    if not isinstance(db, cantools.database.can.Database):
        raise ValueError(f"{dbc}: not a CAN database")
    layout = ("0x8000 | start | length << 9 | signed << 14" if wide
              else "start | length << 6 | signed << 11")
    out = [
        f'"""GENERATED from {dbc.name} by `rigloop gen msgs` - do not edit.',
        "",
        "Message ids (ID_*), lengths (DLC_*), signal specs for canpack.getsig/setsig",
        f"({layout}) and the DBC value tables.",
        '"""',
        "try:",
        "    from micropython import const",
        "except ImportError:",
        "    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const",
        "        return x",
        "",
    ]
    dlc_items = []
    emitted: dict[str, int] = {}      # signal constant -> spec (MicroPython's const() cannot be reassigned)
    for m in sorted(db.messages, key=lambda m: m.frame_id):
        if m.is_extended_frame or m.frame_id > 0x7FF:
            raise ValueError(f"{dbc}: message {m.name}: only 11-bit ids are supported")
        mn = _snake(m.name)
        out.append(f"# {m.name} ({m.senders[0] if m.senders else '?'} -> {', '.join(sorted({r for s in m.signals for r in s.receivers}))})")
        out.append(f"ID_{mn} = const(0x{m.frame_id:03X})")
        out.append(f"DLC_{mn} = const({m.length})")
        dlc_items.append(f"ID_{mn}: DLC_{mn}")
        for s in m.signals:
            if s.byte_order != "little_endian":
                raise ValueError(f"{dbc}: {m.name}.{s.name}: signals must be little-endian (@1)")
            if s.length > MAX_BITS:
                raise ValueError(f"{dbc}: {m.name}.{s.name}: {s.length} bits > {MAX_BITS} (small-int limit)")
            if wide:
                if s.start + s.length > 512:
                    raise ValueError(f"{dbc}: {m.name}.{s.name}: ends beyond bit 511")
                spec = 0x8000 | s.start | (s.length << 9) | ((1 if s.is_signed else 0) << 14)
            elif s.start + s.length > 64:
                raise ValueError(f"{dbc}: {m.name}.{s.name}: ends beyond bit 63 of a CAN frame")
            else:
                spec = s.start | (s.length << 6) | ((1 if s.is_signed else 0) << 11)
            unit = f" {s.unit}" if s.unit else ""
            name = _snake(s.name)
            if name in emitted:
                # the same signal in several messages (the *Auth frames): one constant
                if emitted[name] != spec:
                    raise ValueError(f"{dbc}: {m.name}.{s.name}: the name is used with another layout "
                                     f"in an earlier message: rename one")
                out.append(f"# {name}: as above")
                continue
            emitted[name] = spec
            out.append(f"{name} = const({spec})  # bits {s.start}+{s.length}, "
                       f"{'signed' if s.is_signed else 'unsigned'}, scale {s.scale:g}{unit}")
            if s.choices:
                for val, label in sorted(s.choices.items()):
                    out.append(f"{_snake(s.name)}_{_snake(str(label))} = const({int(val)})")
        out.append("")
    out.append("# id -> expected data length, for rejecting frames of the wrong size")
    out.append("DLC = {" + ", ".join(dlc_items) + "}")
    out.append("")
    return "\n".join(out)


def target_file(dbc_name: str = "rig.dbc") -> Path:
    return paths.firmware_root() / "lib" / GENERATED[dbc_name][0]
