"""Run firmware code under the real MicroPython interpreter (npm WebAssembly port,
MicroPython 1.27, driven by Node) or under CPython in a clean subprocess, with the
same files and the same script, so outputs can be compared byte for byte."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from rigloop.firmware_tools import paths

RUNNER = Path(__file__).with_name("mp_run.mjs")


@dataclass
class RunResult:
    returncode: int
    stdout: str
    stderr: str


def node_exe() -> str:
    exe = shutil.which("node")
    if exe is None:
        raise FileNotFoundError("node not found on PATH: install Node.js 20+ (the MicroPython "
                                "WebAssembly port runs under Node)")
    return exe


def firmware_files(target: str) -> dict[str, Path]:
    """VM path -> host path of every module of ``target`` and firmware/lib, and of the
    target's data files (``*.bin``: model tables), laid out as on a board:
    /lib/<module>.py, /lib/<name>.bin (flat, names are unique across firmware)."""
    files: dict[str, Path] = {}
    for d in paths.target_dirs(target):
        for f in sorted(d.glob("*.py")) + sorted(d.glob("*.bin")):
            if f.name == "main.py":
                continue
            files[f"/lib/{f.name}"] = f
    return files


def run_micropython(target: str, script: str, timeout: float = 600.0,
                    heapsize: int = 2 * 1024 * 1024) -> RunResult:
    spec = {"files": {k: str(v) for k, v in firmware_files(target).items()},
            "path": ["/lib"], "script": script, "heapsize": heapsize}
    nm = paths.node_modules()
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as fh:
        json.dump(spec, fh)
        spec_path = fh.name
    try:
        # Node resolves the package from the runner's directory upwards, so the runner
        # is copied inside node_modules (never into the source tree).
        runner = nm / ".rigloop" / "mp_run.mjs"
        if not runner.exists() or runner.read_text() != RUNNER.read_text():
            runner.parent.mkdir(exist_ok=True)
            runner.write_text(RUNNER.read_text())
        p = subprocess.run([node_exe(), str(runner), spec_path], capture_output=True, text=True,
                           timeout=timeout)
        return RunResult(p.returncode, p.stdout, p.stderr)
    finally:
        os.unlink(spec_path)


def run_cpython(target: str, script: str, timeout: float = 600.0) -> RunResult:
    dirs = [str(d) for d in paths.target_dirs(target)]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(dirs)
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                       timeout=timeout, env=env, cwd=tempfile.gettempdir())
    return RunResult(p.returncode, p.stdout, p.stderr)
