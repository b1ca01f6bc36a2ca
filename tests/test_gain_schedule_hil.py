"""examples/gain_schedule.py's building blocks on the HIL: the set-point step that
``rigloop tune --step-n`` predicts on an identified model agrees with the HIL's
(the issue asks for agreement within 20 %), and the split of a run's WOB IAE into
the parts no gain changes.  One identification run and one step run in soft
cement: about 10 s."""
from __future__ import annotations

import csv
import importlib.util
import io
import json
import contextlib
from pathlib import Path

import pytest

from rigloop import cli

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "gain_schedule.py"


@pytest.fixture(scope="module")
def ex():
    spec = importlib.util.spec_from_file_location("gain_schedule", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_predicted_step_overshoot_agrees_with_the_hil(ex, tmp_path):
    model, m, rc = ex.identify_layer(tmp_path, "soft_cement")
    assert rc == 0 and m["fit_percent"] >= ex.MIN_FIT
    assert 1.5e4 < m["params"]["K"] / m["params"]["tau"] < 2.2e4       # the line: ~18 kN/m near the top
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert cli.main(["tune", str(model), "--ms-target", str(ex.MS_TARGET), "--json"]) == 0
    p = json.loads(buf.getvalue())["points"][0]
    r = ex.compare_step(model, p, "soft_cement", tmp_path)
    assert r["same_gains"] and r["other_loops"] == [] and r["repeats"] == ex.STEP_REPEATS
    got, pred, lin = (r["measured_overshoot_reported_pct"], r["predicted_overshoot_pct"],
                      r["predicted_linear_overshoot_pct"])
    assert got > 3.0                                    # a real overshoot, not noise
    assert r["agreement_pct"] <= 20.0, r
    assert abs(lin - got) > abs(pred - got) + 2.0       # the slew limit is what makes them agree


def _write_run(path: Path, rows: list[dict]) -> None:
    path.mkdir(parents=True, exist_ok=True)
    with open(path / "timeseries.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def test_iae_parts_match_an_ideal_loop_with_a_lagging_measurement(ex, tmp_path):
    """A loop that tracks its reference perfectly, constructed: the measured WOB
    follows the set-point ramp from 10 N at the rig's rate and then holds 150 N
    exactly.  The true WOB leads it by the estimate filter's lag during the ramp
    (true = measured + L * d(measured)/dt) and sits 0.2 N above it in layer 0 and
    0.1 N below it in layer 1 (the measurement bias).  iae_parts' ideal estimate
    must be this loop's actual IAE, and must not exceed it: it is meant as what a
    perfect tracker still has, and an over-count would overstate the floor."""
    dt, rate, lag = 0.01, ex.RAMP_N_S, ex.HOOK_LAG_S
    rows = []
    for k in range(2000):
        t = k * dt
        layer = 0 if t < 10 else 1
        ramping = 10.0 + rate * t < 150.0
        meas = 10.0 + rate * t if ramping else 150.0
        true = meas + (rate * lag if ramping else 0.0) + (0.2 if layer == 0 else -0.1)
        rows.append({"t_s": f"{t:.2f}", "wob_n": true, "wob_meas_n": meas, "wob_sp_n": 150.0, "layer": layer,
                     "seq": 5, "state": 2, "selected": 1})
    rows.append(dict(rows[-1], seq=6))                  # pulled off: not DRILL, not counted
    _write_run(tmp_path / "run", rows)
    parts = ex.iae_parts(tmp_path / "run")
    actual = sum(abs(r["wob_sp_n"] - r["wob_n"]) * dt for r in rows[:-1])
    assert parts["ideal_n_s"] == pytest.approx(actual, abs=1.0)
    assert parts["ideal_n_s"] <= actual + 0.2
    assert parts["bias_signed_n"] == {"soft_cement": pytest.approx(-0.2), "sandstone": pytest.approx(0.1)}
    assert parts["measurement_bias_n_s"] == pytest.approx(0.2 * (10 - 1.4) + 0.1 * 10, abs=0.05)
    assert parts["ramp_n_s"] == pytest.approx((140.0 - rate * lag) ** 2 / (2 * rate), abs=0.2)
    assert parts["per_layer_n_s"]["sandstone"] == pytest.approx(0.1 * 10, abs=0.05)


def test_iae_parts_leave_out_time_another_loop_drove(ex, tmp_path):
    """The bias counts only while the WOB loop drives: the same run with layer 1
    torque-limited (selected = 3) has no bias there."""
    rows = []
    for k in range(2000):
        t = k * 0.01
        layer = 0 if t < 10 else 1
        rows.append({"t_s": f"{t:.2f}", "wob_n": 150.3, "wob_meas_n": 150.0, "wob_sp_n": 150.0, "layer": layer,
                     "seq": 5, "state": 2, "selected": 1 if layer == 0 else 3})
    _write_run(tmp_path / "run", rows)
    parts = ex.iae_parts(tmp_path / "run")
    assert parts["bias_signed_n"] == {"soft_cement": pytest.approx(-0.3)}
    assert parts["measurement_bias_n_s"] == pytest.approx(0.3 * 10, abs=0.05)
