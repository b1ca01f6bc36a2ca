"""``rigloop fw check``: compile every firmware module with mpy-cross, run each target's
conformance vectors under MicroPython and CPython, compare, and report .mpy size,
parity, heap bytes per control step (under ``micropython.heap_lock()``) and µs/step.

Exit 0 when everything holds, 1 when a check fails, 2 on a usage/setup error.
"""
from __future__ import annotations

import hashlib
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from rigloop.firmware_tools import mp
from rigloop.firmware_tools import paths

# target -> conformance module (a firmware module with main(steps))
CONFORMANCE = {"rig_controller": "rc_conformance", "shorthop_tx": "tx_conformance",
               "shorthop_rx": "rx_conformance"}
DEFAULT_STEPS = 3000


def mpy_cross_exe() -> list[str]:
    exe = shutil.which("mpy-cross")
    if exe:
        return [exe]
    return [sys.executable, "-m", "mpy_cross"]


def mpy_cross_version() -> str:
    """mpy-cross's version line, e.g. 'MicroPython v1.27.0 ...; mpy-cross emitting mpy v6.3'."""
    p = subprocess.run(mpy_cross_exe() + ["--version"], capture_output=True, text=True)
    return (p.stdout or p.stderr).strip()


def compile_module(src: Path, out_dir: Path) -> tuple[int | None, str]:
    """Compile ``src`` to bytecode .mpy; returns (bytes or None, error text)."""
    out = out_dir / (src.stem + ".mpy")
    p = subprocess.run(mpy_cross_exe() + ["-o", str(out), str(src)], capture_output=True, text=True)
    if p.returncode != 0:
        return None, (p.stderr or p.stdout).strip()
    return out.stat().st_size, ""


def compile_target(target: str) -> dict:
    """.mpy bytes per module (``modules``, ``mpy_bytes``) and the data files shipped
    as they are (``data_files``, ``data_bytes``: model table .bin files)."""
    mods: dict[str, int | None] = {}
    data: dict[str, int] = {}
    errors: dict[str, str] = {}
    with tempfile.TemporaryDirectory() as td:
        for vm_path, src in firmware_sources(target).items():
            if src.suffix != ".py":
                data[vm_path] = src.stat().st_size
                continue
            n, err = compile_module(src, Path(td))
            mods[vm_path] = n
            if err:
                errors[vm_path] = err
    total = sum(v for v in mods.values() if v)
    return {"modules": mods, "mpy_bytes": total, "data_files": data, "data_bytes": sum(data.values()),
            "compile_errors": errors}


def firmware_sources(target: str) -> dict[str, Path]:
    files = mp.firmware_files(target)
    main = paths.firmware_root() / target / "main.py"
    if main.exists():
        files["/main.py"] = main
    return files


def _split(out: str) -> tuple[list[str], dict[str, str]]:
    lines, summary = [], {}
    for ln in out.splitlines():
        head = ln.split(" ", 1)
        if head[0] in ("HEAP", "LOCKED", "US", "UNIT", "SAMPLES", "HELD", "DIGEST", "IMPL", "MAC") and len(head) == 2:
            summary[head[0]] = head[1]
        else:
            lines.append(ln)
    return lines, summary


def conformance(target: str, steps: int) -> dict:
    mod = CONFORMANCE[target]
    script = f"import {mod}\n{mod}.main({int(steps)})\n"
    res: dict = {}
    r_mp = mp.run_micropython(target, script)
    r_cp = mp.run_cpython(target, script)
    l_mp, s_mp = _split(r_mp.stdout)
    l_cp, s_cp = _split(r_cp.stdout)
    res["vectors_steps"] = steps
    res["micropython_ok"] = r_mp.returncode == 0 and s_mp.get("IMPL") == "micropython"
    res["cpython_ok"] = r_cp.returncode == 0 and s_cp.get("IMPL") == "cpython"
    res["stream_sha256"] = hashlib.sha256("\n".join(l_mp).encode()).hexdigest()
    res["parity_ok"] = (res["micropython_ok"] and res["cpython_ok"] and len(l_mp) == steps
                        and l_mp == l_cp and s_mp.get("DIGEST") == s_cp.get("DIGEST"))
    if l_mp != l_cp:
        for i, (a, b) in enumerate(zip(l_mp, l_cp)):
            if a != b:
                res["first_mismatch"] = {"line": i, "micropython": a, "cpython": b}
                break
        else:
            res["first_mismatch"] = {"line": min(len(l_mp), len(l_cp)), "micropython_lines": len(l_mp),
                                     "cpython_lines": len(l_cp)}
    res["heap_bytes_per_step"] = int(s_mp["HEAP"]) if "HEAP" in s_mp else None
    res["heap_locked_ok"] = s_mp.get("LOCKED") == "ok"
    # the heap the application holds once built (model tables, buffers), MicroPython
    res["app_heap_bytes"] = int(s_mp["HELD"]) if "HELD" in s_mp else None
    res["step_us"] = int(s_mp["US"]) if "US" in s_mp else None
    res["cpython_step_us"] = int(s_cp["US"]) if "US" in s_cp else None
    res["step_unit"] = s_mp.get("UNIT", "10 ms control step")
    if "MAC" in s_mp:
        # receiving one authenticated frame (frame + auth frame, HMAC-SHA-256), MicroPython
        res["mac_us_per_frame"] = int(s_mp["MAC"])
        res["cpython_mac_us_per_frame"] = int(s_cp["MAC"]) if "MAC" in s_cp else None
    if "SAMPLES" in s_mp and res["step_us"] is not None:
        # targets whose step is a block of samples also report the cost per sample
        res["us_per_sample"] = round(res["step_us"] / int(s_mp["SAMPLES"]), 2)
    res["frames_digest"] = s_mp.get("DIGEST")
    if r_mp.returncode != 0:
        res["micropython_error"] = r_mp.stderr.strip()[-2000:]
    if r_cp.returncode != 0:
        res["cpython_error"] = r_cp.stderr.strip()[-2000:]
    return res


def check(targets: list[str], steps: int) -> dict:
    report: dict = {"targets": {}, "skipped": {}}
    for t in paths.TARGETS:
        if t not in targets:
            continue
        if t not in CONFORMANCE:
            report["skipped"][t] = "no firmware yet (no conformance vectors)"
            continue
        entry = compile_target(t)
        entry.update(conformance(t, steps))
        entry["ok"] = bool(not entry["compile_errors"] and entry["parity_ok"]
                           and entry["heap_bytes_per_step"] == 0 and entry["heap_locked_ok"])
        report["targets"][t] = entry
    report["ok"] = bool(report["targets"]) and all(v["ok"] for v in report["targets"].values())
    return report
