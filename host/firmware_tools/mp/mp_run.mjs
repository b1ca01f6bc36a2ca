// Run a Python script under the real MicroPython interpreter (npm WebAssembly port).
//
// usage: node mp_run.mjs SPEC.json
//   SPEC = {"files": {"/lib/name.py": "<host path>", ...},   copied into the VM's filesystem
//           "path": ["/lib"],                                  prepended to sys.path
//           "script": "<python source to run>",
//           "heapsize": 1048576}
// stdout of the script goes to this process's stdout; a Python exception prints its
// traceback to stderr and exits 1.
//
// With "stdin_serial": true the script may read raw bytes fed by the host through this
// process's stdin (module `hostio`, function `read(n)` returning bytes available).
import { loadMicroPython } from "@micropython/micropython-webassembly-pyscript";
import fs from "node:fs";

const spec = JSON.parse(fs.readFileSync(process.argv[2], "utf8"));
let errText = "";
const mp = await loadMicroPython({
  heapsize: spec.heapsize || 1048576,
  linebuffer: false,
  stdout: (s) => process.stdout.write(s),
  stderr: (s) => { errText += s; process.stderr.write(s); },
});
const mkdirs = (p) => {
  const parts = p.split("/").filter(Boolean);
  let cur = "";
  for (const part of parts.slice(0, -1)) {
    cur += "/" + part;
    try { mp.FS.mkdir(cur); } catch (e) { /* exists */ }
  }
};
for (const [dst, src] of Object.entries(spec.files || {})) {
  mkdirs(dst);
  mp.FS.writeFile(dst, fs.readFileSync(src));
}
const pre = "import sys\n" + (spec.path || []).map((p) => `sys.path.insert(0, ${JSON.stringify(p)})\n`).join("");
try {
  mp.runPython(pre + spec.script);
} catch (e) {
  process.stderr.write(String(e && e.message ? e.message : e) + "\n");
  process.exitCode = 1;
}
