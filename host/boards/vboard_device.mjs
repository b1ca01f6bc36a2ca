// Virtual MicroPython board for real tools: the MicroPython 1.27 interpreter (npm
// WebAssembly port) with a persistent filesystem, its REPL and its firmware UART on
// loopback TCP sockets (pyserial / mpremote URL socket://127.0.0.1:PORT).
//
// usage: node vboard_device.mjs SPEC.json
//   SPEC = {"flash_dir": "<host dir holding the board's filesystem>",
//           "heapsize": 2097152, "repl_port": 0, "uart_port": 0,
//           "clock": "lockstep" | "free"}
// clock: "lockstep" (default) - the attached firmware steps only on the HIL's
// HilSync ticks, like a board halted between ticks by an emulator, so runs are
// deterministic; "free" - it also steps on its own timer every control period
// (board.tick()), like a real board, for real-time use (rigloop hil serve).
// Prints "socket://127.0.0.1:<repl>" as the first stdout line and
// "uart socket://127.0.0.1:<uart>" as the second, then serves until killed.
//
// REPL: the friendly prompt and MicroPython's raw REPL as mpremote speaks it
// (Ctrl-A raw, Ctrl-B friendly, Ctrl-C interrupt, Ctrl-D execute / soft reboot).
// Two things the WebAssembly port does not do by itself are done here: Ctrl-D on an
// empty raw buffer soft-reboots (a fresh interpreter, "MPY: soft reboot", back to
// the raw prompt), and raw-paste (Ctrl-E A Ctrl-A) is declined with "R\x00" so
// mpremote falls back to plain raw mode.  A soft reboot from the friendly REPL runs
// boot.py and main.py, as on a board (from the raw REPL only boot.py).
//
// The filesystem lives in flash_dir on the host: loaded at every boot, written back
// after every command, so files survive reboots and restarts of this process.
//
// UART: main.py may call hostio.attach(board), where board.feed(bytes) returns the
// reply as a hex string (rc_virtual_board.py); bytes from the UART socket go to it.
import { loadMicroPython } from "@micropython/micropython-webassembly-pyscript";
import fs from "node:fs";
import net from "node:net";
import path from "node:path";

const spec = JSON.parse(fs.readFileSync(process.argv[2], "utf8"));
const flash = spec.flash_dir;
fs.mkdirSync(flash, { recursive: true });

let mp = null;
let sink = (s) => {};              // where the interpreter's stdout goes now
let board = null;                  // attached firmware (UART)
let replSock = null;
let uartSock = null;

const enc = new TextEncoder();
const out = (s) => { if (replSock) replSock.write(typeof s === "string" ? Buffer.from(s, "latin1") : s); };

function walk(mpdir, fn) {
  for (const name of mp.FS.readdir(mpdir)) {
    if (name === "." || name === "..") continue;
    const p = (mpdir === "/" ? "" : mpdir) + "/" + name;
    if (["/dev", "/proc", "/tmp", "/home"].includes(p)) continue;
    const st = mp.FS.stat(p);
    fn(p, mp.FS.isDir(st.mode));
    if (mp.FS.isDir(st.mode)) walk(p, fn);
  }
}

function loadFlash() {
  const copy = (hostDir, mpDir) => {
    for (const name of fs.readdirSync(hostDir)) {
      const h = path.join(hostDir, name);
      const m = (mpDir === "/" ? "" : mpDir) + "/" + name;
      if (fs.statSync(h).isDirectory()) {
        try { mp.FS.mkdir(m); } catch (e) { /* exists */ }
        copy(h, m);
      } else {
        mp.FS.writeFile(m, fs.readFileSync(h));
      }
    }
  };
  copy(flash, "/");
}

// what was last written to flash_dir: MEMFS path -> "mtime:size" (skip unchanged files)
let synced = new Map();

function saveFlash() {
  const seen = new Set();
  walk("/", (p, isDir) => {
    const h = path.join(flash, p);
    seen.add(h);
    if (isDir) { if (!synced.has(p)) { fs.mkdirSync(h, { recursive: true }); synced.set(p, "dir"); } return; }
    const st = mp.FS.stat(p);
    const key = `${st.mtime.getTime()}:${st.size}`;
    if (synced.get(p) === key && fs.existsSync(h)) return;
    fs.writeFileSync(h, Buffer.from(mp.FS.readFile(p)));
    synced.set(p, key);
  });
  const prune = (dir) => {
    for (const name of fs.readdirSync(dir)) {
      const h = path.join(dir, name);
      if (fs.statSync(h).isDirectory()) {
        prune(h);
        if (!seen.has(h)) fs.rmSync(h, { recursive: true });
      } else if (!seen.has(h)) fs.unlinkSync(h);
    }
  };
  prune(flash);
  for (const k of [...synced.keys()]) if (!seen.has(path.join(flash, k))) synced.delete(k);
}

async function boot(runMain) {
  board = null;
  process.stderr.write(`boot: ${runMain ? "boot.py and main.py" : "boot.py only (raw REPL)"}\n`);
  mp = await loadMicroPython({
    heapsize: spec.heapsize || 2 * 1024 * 1024,
    linebuffer: false,
    stdout: (b) => sink(b),
    stderr: (b) => sink(b),
  });
  mp.registerJsModule("hostio", { attach: (b) => { board = b; } });
  // the usual board sys.path: current dir, then /lib
  mp.runPython("import sys\nsys.path.clear()\nsys.path.append('')\nsys.path.append('/lib')\n");
  loadFlash();
  synced = new Map();
  for (const f of runMain ? ["boot.py", "main.py"] : ["boot.py"]) {
    if (fs.existsSync(path.join(flash, f))) exec(`exec(open('${f}').read(), {'__name__': '__main__'})`, true);
  }
}

// The WebAssembly port raises OSError with Emscripten errno numbers (ENOENT is 44);
// a board reports MicroPython's numbers and names, which tools such as mpremote parse.
const ERRNO = { 44: [2, "ENOENT"], 20: [17, "EEXIST"], 54: [20, "ENOTDIR"], 31: [21, "EISDIR"],
  28: [22, "EINVAL"], 55: [39, "ENOTEMPTY"], 51: [28, "ENOSPC"], 2: [13, "EACCES"], 8: [9, "EBADF"],
  29: [5, "EIO"], 43: [19, "ENODEV"], 63: [1, "EPERM"] };
const boardErrno = (text) => text.replace(/OSError: (\d+)$/m, (m, n) =>
  ERRNO[n] ? `OSError: [Errno ${ERRNO[n][0]}] ${ERRNO[n][1]}` : m);

function exec(code, friendly) {
  // run code; stdout to the REPL; returns the error text ("" when none)
  sink = (b) => out(Buffer.from(b));
  let err = "";
  try {
    mp.runPython(code);
  } catch (e) {
    err = boardErrno(e && e.message ? e.message : String(e)).replace(/\n/g, "\r\n");
    if (friendly) out(err);
  }
  sink = () => {};
  try { saveFlash(); } catch (e) { process.stderr.write("flash sync failed: " + e + "\n"); }
  return err;
}

const BANNER = "MicroPython v1.27.0 on 2025-12-10; rigloop virtual board (WebAssembly) with webassembly\r\n" +
  "Type \"help()\" for more information.\r\n";
let mode = "friendly";   // friendly | raw
let rawBuf = [];
let line = "";
let pasteState = 0;      // raw mode: 1 after Ctrl-E, 2 after Ctrl-E A

async function onReplByte(c) {
  if (mode === "raw") {
    if (pasteState === 1) { pasteState = c === 0x41 ? 2 : 0; if (pasteState) return; }
    else if (pasteState === 2) {
      pasteState = 0;
      if (c === 0x01) { out("R\x00"); return; }   // raw-paste declined: plain raw mode
    }
    if (c === 0x05) { pasteState = 1; return; }
    if (c === 0x01) { rawBuf = []; out("raw REPL; CTRL-B to exit\r\n>"); return; }
    if (c === 0x02) { mode = "friendly"; out("\r\n" + BANNER + ">>> "); return; }
    if (c === 0x03) { rawBuf = []; return; }
    if (c === 0x04) {
      if (rawBuf.length === 0) {
        out("OK\r\nMPY: soft reboot\r\n");
        await boot(false);
        out("raw REPL; CTRL-B to exit\r\n>");
        return;
      }
      const code = Buffer.from(rawBuf).toString("utf8");
      rawBuf = [];
      out("OK");
      const err = exec(code, false);
      out("\x04" + err + "\x04>");
      return;
    }
    rawBuf.push(c);
    return;
  }
  // friendly REPL (line at a time, enough for a human and for tools' probes)
  if (c === 0x01) { mode = "raw"; rawBuf = []; line = ""; out("raw REPL; CTRL-B to exit\r\n>"); return; }
  if (c === 0x03) { line = ""; out("\r\nKeyboardInterrupt\r\n>>> "); return; }
  if (c === 0x04) {
    if (line !== "") return;     // as on a board: Ctrl-D soft-resets only on an empty line
    out("MPY: soft reboot\r\n");
    await boot(true);
    out(BANNER + ">>> ");
    return;
  }
  if (c === 0x0d || c === 0x0a) {
    if (c === 0x0a) return;
    out("\r\n");
    if (line.trim()) exec(line, true);
    line = "";
    out(">>> ");
    return;
  }
  if (c === 0x08 || c === 0x7f) { if (line) { line = line.slice(0, -1); out("\b \b"); } return; }
  if (c === 0x02) return;
  line += String.fromCharCode(c);
  out(String.fromCharCode(c));
}

// serialise REPL input: bytes are processed strictly in order, even across awaits
let chain = Promise.resolve();
function replServer() {
  return net.createServer((sock) => {
    if (replSock) replSock.destroy();    // one client at a time, the newest wins
    replSock = sock;
    sock.setNoDelay(true);
    sock.on("data", (data) => {
      chain = chain.then(async () => { for (const c of data) await onReplByte(c); });
    });
    sock.on("close", () => { if (replSock === sock) replSock = null; });
    sock.on("error", () => {});
  });
}

function uartServer() {
  return net.createServer((sock) => {
    if (uartSock) uartSock.destroy();
    uartSock = sock;
    sock.setNoDelay(true);
    process.stderr.write(`uart: client connected, firmware ${board ? "attached" : "none"}\n`);
    sock.on("data", (data) => {
      if (!board) {                    // no firmware running: bytes are lost, like a real UART
        process.stderr.write(`uart: ${data.length} bytes dropped: no firmware attached (flash it; soft-reset from the friendly REPL runs main.py)\n`);
        return;
      }
      try {
        const hex = board.feed(data);
        if (hex) sock.write(Buffer.from(hex, "hex"));
      } catch (e) { process.stderr.write("uart feed error: " + e + "\n"); }
    });
    sock.on("close", () => { if (uartSock === sock) uartSock = null; });
    sock.on("error", () => {});
  });
}

// free-running clock: the board's own timer, at the flashed firmware's control period
let timer = null;
function startTimer() {
  if (spec.clock !== "free" || timer) return;
  let dt = spec.dt_ms || 10;
  try { if (board && board.dt_us) dt = board.dt_us / 1000; } catch (e) { /* keep the default */ }
  timer = setInterval(() => {
    if (!board) return;
    try {
      const hex = board.tick();
      if (hex && uartSock) uartSock.write(Buffer.from(hex, "hex"));
    } catch (e) { process.stderr.write("tick error: " + e + "\n"); }
  }, dt);
}

await boot(true);
startTimer();
process.stderr.write(`vboard ready, clock ${spec.clock || "lockstep"}, firmware ${board ? "attached" : "none"}\n`);
const rs = replServer();
const us = uartServer();
rs.listen(spec.repl_port || 0, "127.0.0.1", () => {
  us.listen(spec.uart_port || 0, "127.0.0.1", () => {
    process.stdout.write(`socket://127.0.0.1:${rs.address().port}\n`);
    process.stdout.write(`uart socket://127.0.0.1:${us.address().port}\n`);
  });
});
