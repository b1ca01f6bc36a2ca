"""Benchmark: lockstep real-time factor of the HIL (prints figures, asserts nothing).

    python tests/benchmarks/bench_hil.py [SCENARIO] [--skip-micropython] [--max-steps N]

Runs the scenario (default: the main job's default scenario) in lockstep with the
rig controller on CPython over the python-can virtual bus, on CPython behind the
serial framing, and on the MicroPython virtual board (Node, pty, pyserial), and
prints simulated seconds per wall second, µs per control step and whether the
command streams agree.  Targets from the HIL issue: >= 20 on CPython, >= 2 on the
MicroPython virtual board.
"""
import argparse

from rigloop_hil import runner, scenario

ap = argparse.ArgumentParser()
ap.add_argument("scenario", nargs="?", default="default")
ap.add_argument("--skip-micropython", action="store_true")
ap.add_argument("--max-steps", type=int, default=None)
a = ap.parse_args()
cases = [("cpython", "can"), ("cpython", "serial")]
if not a.skip_micropython:
    cases.append(("micropython", "serial"))
digests = set()
print(f"HIL lockstep benchmark, scenario {a.scenario!r}")
for fw, tr in cases:
    s = runner.run(scenario.load(a.scenario), runner.Options(firmware=fw, transport=tr, progress=False,
                                                             max_steps=a.max_steps))
    digests.add(s["command_digest"])
    us = s["wall_time_s"] / max(s["steps"], 1) * 1e6
    print(f"  {s['link']:20s} {s['sim_time_s']:8.1f} sim s in {s['wall_time_s']:7.2f} s: "
          f"real-time factor {s['realtime_factor']:6.1f}  ({us:6.0f} us per 10 ms step), "
          f"end {s['end_reason']}, depth {s['final_depth_m']} m")
print(f"  command streams: {'identical' if len(digests) == 1 else 'DIFFER'} ({len(cases)} runs)")
