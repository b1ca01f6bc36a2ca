"""rigloop hil campaign (rigloop_hil.campaign): the seeded space, the invariant
detectors on cases constructed to break each one, identical results whoever runs
the runs, --case replay, and the CLI's exit codes.  Lockstep and seeded; no wall
clock in any assertion."""
from __future__ import annotations

import json
import math

import pytest

from rigloop.cli import main as cli
from rigloop.codecs import secoc
from rigloop_hil import campaign as K
from rigloop_hil import runner as R
from rigloop_hil import scenario as S
from rigloop_hil.rigio import C, M, setsig


def _case(duration_s: float = 25.0, faults=(), notes=(), triggers=(), plant=None, rock=None, program=None,
          sensors=None, seed: int = 7) -> dict:
    """A campaign case built by hand (the shape draw_case returns)."""
    prog = {"wob_n": 150.0, "rpm": 600.0, "wob_limit_n": 340.0, "torque_limit_nm": 2.5, "target_depth_m": 0.02}
    prog.update(program or {})
    doc = {"name": "test", "seed": seed, "plant_set": "lab", "duration_s": duration_s, "stop_on_done": True,
           "stop_after_safe_s": 2.0, "plant": {"standoff_m": 0.003, **(plant or {})},
           "rock": rock or [{"name": "soft_cement", "thickness_m": 0.05}], "sensors": dict(sensors or {}),
           "program": prog, "faults": list(faults)}
    return {"seed": seed, "doc": doc, "notes": list(notes), "triggers": list(triggers), "drift_n_s": 0.0,
            "desc": "constructed"}


def _invariants(run: K.CampaignRun) -> set[str]:
    return {v["invariant"] for v in run.violations}


def _dw_cmd(vel_m_s: float, enable: int, brake: int) -> tuple[int, bytes]:
    b = bytearray(M.DLC_DRAWWORKS_CMD)
    setsig(b, M.VELOCITY_CMD, int(round(vel_m_s * 1e6)))
    setsig(b, M.DRAWWORKS_ENABLE, enable)
    setsig(b, M.BRAKE, brake)
    return M.ID_DRAWWORKS_CMD, bytes(b)


# ------------------------------------------------------------------ the space
def test_run_seeds_are_fixed_by_campaign_seed_and_index():
    assert K.run_seed(1, 0) == K.run_seed(1, 0)
    seeds = {K.run_seed(1, k) for k in range(500)}
    assert len(seeds) == 500
    assert K.run_seed(1, 3) != K.run_seed(2, 3)


def test_the_same_seed_draws_the_same_case_and_every_case_parses():
    kinds: set[str] = set()
    triggers: set[str] = set()
    for k in range(300):
        seed = K.run_seed(1, k)
        a, b = K.draw_case(seed), K.draw_case(seed)
        assert a == b
        sc = K.scenario_of(a)          # the scenario parser accepts every drawn case
        assert 20.0 <= sc.duration_s <= 60.0 and 0.02 <= sc.rock.total_m <= 0.15 + 1e-9
        assert 80.0 <= sc.program.wob_n <= 250.0 and 300.0 <= sc.program.rpm <= 900.0
        assert sc.program.target_depth_m < sc.rock.total_m
        assert len(a["notes"]) == len(a["doc"]["faults"])
        kinds |= {f.get("sensor", "") + ":" + f["kind"] for f in a["doc"]["faults"]}
        triggers |= {t["at"] for t in a["triggers"]}
    # the space covers every sensor's every fault kind and every event and link fault
    want = {f"{s}:{k}" for s, ks in S.SENSOR_FAULT_SUPPORT.items() for k in ks}
    want |= {":estop", ":silence", ":torque_load", ":can_loss", ":can_corrupt", ":can_delay"}
    assert want <= kinds, sorted(want - kinds)
    assert triggers == {"tag", "pull_off"}


def test_a_case_written_as_toml_parses_back_to_the_same_scenario():
    case = K.draw_case(K.run_seed(1, 2))
    doc = json.loads(json.dumps(case["doc"]))
    doc["faults"].append({"kind": "estop", "t": 12.3456, "duration": math.inf})
    import tomllib
    back = tomllib.loads(K.to_toml(doc))
    assert S.parse(back) == S.parse(doc)


# ------------------------------------------------------------------ the detectors
def test_a_clean_case_has_no_violation():
    run = K.CampaignRun(_case())
    s = run.run()
    assert s["end_reason"] == "done" and run.violations == [] and run.ended_safe


def test_twist_off_fires_when_the_pipe_is_weaker_than_the_drive():
    # a pipe rated 0.3 N*m: drilling torque twists it off, below every limit the firmware has
    run = K.CampaignRun(_case(plant={"twist_off_nm": 0.3}))
    s = run.run()
    assert s["twist_off"] and "twist_off" in _invariants(run)


def _resign(run, frames):
    """Recompute each auth frame over the (rewritten) frames before it, as the node
    that sends them would: these tests model a faulty controller or I/O node, whose
    wrong frames are still its own, not a forger's (counters below 2**16: short runs)."""
    out, last = [], {}
    for fid, d in frames:
        if fid in secoc.AUTH_IDS:
            link = d[0]
            ids = (secoc.DRIVE_IDS if fid == secoc.CTRL_AUTH and link == 0
                   else (secoc.secured_id(fid, link),))
            d = secoc.auth_frame(secoc.TEST_KEY, link, [(i, last[i]) for i in ids], run.sec.epoch or 1,
                                 int.from_bytes(d[1:3], "little"))
        else:
            last[fid] = d
        out.append((fid, d))
    return out


class _KeepsLowering(K.CampaignRun):
    """A controller whose drawworks command keeps lowering at 2 mm/s once it has tagged."""

    def _outputs(self, t, out):
        if self.view.seq == C.SEQ_DRILL:
            out = _resign(self, [_dw_cmd(0.002, 1, 0) if fid == M.ID_DRAWWORKS_CMD else (fid, d) for fid, d in out])
        return out


def test_overload_fires_when_the_wob_stays_above_a_limit_below_the_set_point():
    run = _KeepsLowering(_case(program={"wob_limit_n": 100.0, "target_depth_m": 0.04}))
    run.run()
    assert "overload" in _invariants(run)
    assert run.max_overload_s > K.OVERLOAD_S


def test_overload_does_not_fire_for_a_short_excursion():
    run = K.CampaignRun(_case())
    run.run()
    assert "overload" not in _invariants(run) and run.max_overload_s <= K.OVERLOAD_S


class _IgnoresEstop(K.CampaignRun):
    """A controller whose commands stay what they were before the E-stop (outputs forced)."""

    def _outputs(self, t, out):
        if self.sensors.estop:
            return _resign(self, [_dw_cmd(0.001, 1, 0) if fid == M.ID_DRAWWORKS_CMD else (fid, d) for fid, d in out])
        return out


def test_estop_stop_fires_when_the_controller_keeps_commanding_the_drives():
    faults = [{"kind": "estop", "t": 14.0}]
    run = _IgnoresEstop(_case(faults=faults, notes=[{"label": "E-stop", "rule": "estop"}]))
    run.run()
    assert "estop_stop" in _invariants(run)
    # the same E-stop with the real controller stops within one period, drives and controller
    ok = K.CampaignRun(_case(faults=faults, notes=[{"label": "E-stop", "rule": "estop"}]))
    ok.run()
    assert "estop_stop" not in _invariants(ok), ok.violations
    assert ok.estop_stop_ms() is not None and ok.estop_stop_ms() <= ok.dt * 1e3 + 1e-6


def test_estop_triggers_at_tag_and_pull_off_fire_at_those_steps():
    for at in ("tag", "pull_off"):
        case = _case(triggers=[{"at": at, "delay_s": 0.1, "duration": math.inf, "label": f"E-stop at {at}"}])
        run = K.CampaignRun(case)
        s = run.run()
        assert len(run.triggered) == 1, at
        assert run.material and run.material[0]["fault"] == f"E-stop at {at}"
        assert s["final_state"] == "ESTOP" and "estop_stop" not in _invariants(run), run.violations


class _FakeProgress(K.CampaignRun):
    """A block laser that drifts down at 0.5 mm/s after tag: the controller sees the
    hole deepen while the bit rubs on rock it cannot cut."""

    t_tag: float | None = None

    def _step(self, k, t, rig_frames, link):
        if self.t_tag is None and self.view.seq == C.SEQ_DRILL:
            self.t_tag = t
        read = self.sensors.read

        def lying(plant, tt, dt):
            r = read(plant, tt, dt)
            if self.t_tag is not None:
                r.travel_m += 0.0005 * (tt - self.t_tag)
            return r
        self.sensors.read = lying          # type: ignore[method-assign]
        try:
            super()._step(k, t, rig_frames, link)
        finally:
            del self.sensors.read


@pytest.mark.slow
def test_stall_unalarmed_fires_when_the_bit_rubs_without_an_alarm():
    from rigloop.firmware_tools import fwconfig
    stall = K.cfg_get(fwconfig.lab_rig(), "safety.stall_s")
    case = _case(duration_s=stall + K.STALL_GRACE_S + 15.0, rock=[{"name": "granite", "thickness_m": 0.1}],
                 program={"wob_n": 120.0, "target_depth_m": 0.09})
    run = _FakeProgress(case)
    run.run()
    assert "stall_unalarmed" in _invariants(run), run.violations


class _EstopWireCut(K.CampaignRun):
    """The E-stop never reaches the controller (its RigIO input reads released)."""

    def _inputs(self, t, frames):
        out = []
        for fid, d in frames:
            if fid == M.ID_RIG_IO:
                b = bytearray(d)
                setsig(b, M.ESTOP, 0)
                d = bytes(b)
            out.append((fid, d))
        return _resign(self, out)


def test_unsafe_end_fires_when_a_material_fault_ends_unnoticed():
    # a short E-stop while the controller settles: the interlock stops the drives, the
    # controller never knows, and it drills on to the end of the run
    case = _case(duration_s=20.0, faults=[{"kind": "estop", "t": 0.9, "duration": 0.3}],
                 notes=[{"label": "E-stop", "rule": "estop"}], program={"target_depth_m": 0.045})
    run = _EstopWireCut(case)
    s = run.run()
    assert run.material and s["end_reason"] == "duration"
    assert "unsafe_end" in _invariants(run), run.violations


def test_an_immaterial_glitch_needs_no_safe_end():
    case = _case(faults=[{"kind": "dropout", "sensor": "hook_load", "t": 15.0, "duration": 0.03}],
                 notes=[{"label": "hook_load dropout", "rule": "sensor", "detect": "safety.sensor_timeout_s",
                         "rotating": False}])
    run = K.CampaignRun(case)
    run.run()
    assert run.material == [] and "unsafe_end" not in _invariants(run)


# ------------------------------------------------------------------ identical results
def test_one_and_two_workers_give_identical_reports():
    a = K.campaign(3, 11, workers=1)
    b = K.campaign(3, 11, workers=2)
    assert K.comparable(a) == K.comparable(b)
    assert [r["index"] for r in a["results"]] == [0, 1, 2]
    assert set(a["by_invariant"]) == set(K.INVARIANTS)


@pytest.mark.slow
def test_a_dask_local_cluster_gives_identical_reports():
    a = K.campaign(3, 11, workers=1)
    b = K.campaign(3, 11, workers=2, scheduler="local")
    assert b["where"].startswith("dask LocalCluster")
    assert K.comparable(a) == K.comparable(b)


def test_case_reruns_a_campaign_run_and_its_toml_replays_it(tmp_path):
    rep = K.campaign(2, 5, workers=1)
    r1 = rep["results"][1]
    again = K.run_case(K.draw_case(r1["seed"]), tmp_path)["result"]
    assert dict(again, index=1) == r1
    for name in ("case.toml", "summary.json", "timeseries.csv", "case.json"):
        assert (tmp_path / name).exists(), name
    s = R.run(S.load(str(tmp_path / "case.toml")), R.Options(progress=False))
    assert s["command_digest"] == r1["command_digest"]


# ------------------------------------------------------------------ the CLI
def test_cli_exit_codes(monkeypatch, capsys, tmp_path):
    assert cli(["hil", "campaign", "--runs", "0"]) == 2
    assert cli(["hil", "campaign", "--workers", "0"]) == 2
    (tmp_path / "f").write_text("x")
    assert cli(["hil", "campaign", "--case", "3", "--out", str(tmp_path / "f")]) == 2
    capsys.readouterr()
    monkeypatch.setattr(K, "draw_case", lambda seed: _case(seed=seed))
    assert cli(["hil", "campaign", "--case", "4", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["runs"] == 1 and d["violations"] == [] and set(d["by_invariant"]) == set(K.INVARIANTS)
    monkeypatch.setattr(K, "draw_case", lambda seed: _case(seed=seed, plant={"twist_off_nm": 0.3}))
    assert cli(["hil", "campaign", "--case", "4", "--json"]) == 1
    d = json.loads(capsys.readouterr().out)
    assert d["by_invariant"]["twist_off"] == 1 and d["twist_offs"] == 1
    assert d["violations"][0]["seed"] == 4 and d["violations"][0]["invariant"] == "twist_off"
    assert {"seed", "invariant", "t_s", "detail", "case"} <= set(d["violations"][0])


def test_cli_campaign_json_has_the_report_keys(capsys):
    rc = cli(["hil", "campaign", "--runs", "2", "--seed", "3", "--workers", "1", "--json", "--no-progress"])
    d = json.loads(capsys.readouterr().out)
    assert rc == (1 if d["violations"] else 0)
    for k in ("runs", "violations", "by_invariant", "twist_offs", "max_overload_s", "estop_stop_ms_max",
              "stalls_unalarmed", "faults_injected", "ended_safe", "wall_s", "runs_per_min_per_core", "where"):
        assert k in d, k
    assert d["runs"] == 2


@pytest.mark.slow
def test_an_unreachable_scheduler_is_a_usage_error(capsys):
    assert cli(["hil", "campaign", "--runs", "1", "--scheduler", "tcp://127.0.0.1:1", "--no-progress"]) == 2
    assert "cannot reach the Dask scheduler" in capsys.readouterr().err
