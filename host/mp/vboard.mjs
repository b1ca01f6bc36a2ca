// Virtual board: the rig controller firmware under the real MicroPython interpreter
// (npm WebAssembly port), with this process's stdin/stdout as its serial port.
//
// usage: node vboard.mjs SPEC.json
//   SPEC = {"files": {"/lib/name.py": "<host path>", ...},   copied into the VM
//           "mode": "lockstep" | "free",                      free = own 100 Hz timer
//           "dt_ms": 10, "heapsize": 1048576}
// stdin/stdout carry COBS + CRC-16 frames (firmware/README.md); stdin is normally a
// pty that the HIL opens with pyserial.  Diagnostics go to stderr.  Exits when stdin
// closes.
import { loadMicroPython } from "@micropython/micropython-webassembly-pyscript";
import fs from "node:fs";

const spec = JSON.parse(fs.readFileSync(process.argv[2], "utf8"));
const mp = await loadMicroPython({
  heapsize: spec.heapsize || 1048576,
  linebuffer: true,
  stdout: (s) => process.stderr.write("[mp] " + s + "\n"),
  stderr: (s) => process.stderr.write("[mp] " + s + "\n"),
});
const mkdirs = (p) => {
  let cur = "";
  for (const part of p.split("/").filter(Boolean).slice(0, -1)) {
    cur += "/" + part;
    try { mp.FS.mkdir(cur); } catch (e) { /* exists */ }
  }
};
for (const [dst, src] of Object.entries(spec.files || {})) {
  mkdirs(dst);
  mp.FS.writeFile(dst, fs.readFileSync(src));
}
mp.runPython("import sys\nsys.path.insert(0, '/lib')\n");
const vb = mp.pyimport("rc_virtual_board");
const board = vb.make();
process.stderr.write("vboard ready " + (spec.mode || "lockstep") + "\n");

const send = (hex) => { if (hex) fs.writeSync(1, Buffer.from(hex, "hex")); };
const input = fs.createReadStream(null, { fd: 0, highWaterMark: 4096 });
input.on("data", (chunk) => {
  try { send(board.feed(chunk)); } catch (e) { process.stderr.write("feed error: " + e + "\n"); }
});
let timer = null;
if (spec.mode === "free") {
  timer = setInterval(() => {
    try { send(board.tick()); } catch (e) { process.stderr.write("tick error: " + e + "\n"); }
  }, spec.dt_ms || 10);
}
const stop = () => { if (timer) clearInterval(timer); process.exit(0); };
input.on("end", stop);
input.on("error", stop);   // EIO when the pty's other side closes
