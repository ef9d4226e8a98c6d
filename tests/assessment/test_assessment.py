"""The assessment library on episodes: metrics of whole episodes with known answers, the task
events and measurements the recorder stores, the loader's errors, and the task scores."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from roboscope_gym.assessment import metrics as M
from roboscope_gym.assessment import scores as S
from roboscope_gym.assessment.episode import AssessmentError, Episode, LiveEpisode, load_episodes, load_many
from roboscope_gym.teleop.devices.policy import expert_device
from roboscope_gym.recording.session import SessionConfig, make_env, record_session
from testing_helpers import synthetic

FPS = 25.0
DT = 1 / FPS


# --- metrics of whole episodes --------------------------------------------------------------------


def test_straight_lines_at_constant_speed():
    ep = synthetic(n=101, speed=0.02)  # 4 s at 20 mm/s
    m = M.episode_metrics(ep)
    assert m["completion_time_s"] == pytest.approx(101 * DT)
    for tool in ("left", "right"):
        assert m[f"path_length_m.{tool}"] == pytest.approx(0.08)
        assert m[f"economy_of_motion.{tool}"] == pytest.approx(1.0)
        assert m[f"mean_speed_m_s.{tool}"] == pytest.approx(0.08 / (101 * DT), rel=1e-9)
        assert m[f"idle_time_s.{tool}"] == 0.0
        assert m[f"submovements.{tool}"] == 1.0
        assert m[f"depth_m.{tool}"] == pytest.approx(0.0, abs=1e-12)  # across the shaft, never along it
    assert m["bimanual_moving_fraction"] == 1.0


def test_depth_counts_motion_along_the_shaft_in_and_out():
    n = 51
    p = np.zeros((n, 3))
    p[:26, 2] = -np.linspace(0, 0.01, 26)  # 10 mm in
    p[25:, 2] = -0.01 + np.linspace(0, 0.01, 26)  # and out again
    p[:, 0] = np.linspace(0, 0.03, n)  # while moving 30 mm across
    axis = np.tile([0.0, 0.0, -1.0], (n, 1))
    assert M.depth_along_axis_m(p, axis) == pytest.approx(0.02)


def test_economy_per_movement_a_square_with_pauses_is_straight_a_detour_is_not():
    # four straight sides, a pause at each corner: every movement is straight
    legs = [np.linspace(a, b, 26) for a, b in (([0, 0], [1, 0]), ([1, 0], [1, 1]), ([1, 1], [0, 1]), ([0, 1], [0, 0]))]
    pts = []
    for leg in legs:
        pts += [np.c_[leg, np.zeros(26)], np.tile(np.r_[leg[-1], 0.0], (10, 1))]
    p = 0.01 * np.vstack(pts)
    v = M.tip_speed(p, DT)
    assert M.movement_economy(p, v) == pytest.approx(1.0, abs=0.02)
    assert M.economy_of_motion(p) < 0.01  # the whole episode's start-to-end ratio: back where it began
    # one movement through a corner without a pause: chord sqrt(2) over path 2
    p2 = 0.01 * np.r_[np.c_[np.linspace(0, 1, 26), np.zeros(26), np.zeros(26)],
                      np.c_[np.ones(25), np.linspace(0, 1, 26)[1:], np.zeros(25)]]
    assert M.movement_economy(p2, M.tip_speed(p2, DT)) == pytest.approx(math.sqrt(2) / 2, rel=1e-6)


def test_a_pause_is_idle_time_and_splits_the_submovements():
    n = 150
    x = np.r_[np.linspace(0, 0.02, 50), np.full(50, 0.02), np.linspace(0.02, 0.04, 50)]
    tip = np.zeros((n, 2, 3))
    tip[:, 0, 0] = x
    ep = synthetic(n=n, tip=tip)
    m = M.episode_metrics(ep)
    # 52 samples at x = 0.02 (the ramps' ends and the pause): central differences are 0 at the 50 inside
    assert m["idle_time_s.left"] == pytest.approx(50 * DT)
    assert m["submovements.left"] == 2.0
    assert m["path_length_m.right"] == 0.0 and math.isnan(m["ldlj.right"]) and math.isnan(m["sparc.right"])
    assert m["bimanual_moving_fraction"] == 0.0


def test_tremor_makes_the_reach_less_smooth_by_both_measures():
    n = 100
    t = np.linspace(0, 1, n)
    s = 10 * t**3 - 15 * t**4 + 6 * t**5  # minimum jerk
    smooth = synthetic(n=n)
    smooth.tip[:, 0, 0] = 0.05 * s
    shaky = synthetic(n=n)
    shaky.tip[:, 0, 0] = 0.05 * s + 0.0005 * np.sin(2 * np.pi * 8 * t * n * DT)
    a, b = M.episode_metrics(smooth), M.episode_metrics(shaky)
    assert b["ldlj.left"] < a["ldlj.left"] - 1 and b["sparc.left"] < a["sparc.left"]
    assert b["path_length_m.left"] > a["path_length_m.left"]


def test_rcm_forces_and_time_over_threshold():
    n = 50
    rcm = np.zeros((n, 2))
    rcm[:, 0] = 0.0003
    rcm[10, 0] = 0.0009
    port = np.zeros((n, 2))
    port[20:30, 1] = 7.0  # 10 frames = 0.4 s over 5 N
    tissue = np.zeros((n, 2))
    tissue[5, 0] = 4.9
    tissue[40:45, 0] = [6, 8, 12, 8, 6]
    force_port_nan = np.full((n, 2), np.nan)
    m = M.episode_metrics(synthetic(n=n, rcm_error=rcm, force_port=port, force_tissue=tissue))
    assert m["rcm_error_max_m.left"] == pytest.approx(0.0009)
    assert m["rcm_error_rms_m.left"] == pytest.approx(math.sqrt((49 * 0.0003**2 + 0.0009**2) / 50))
    assert m["force_port_peak_N.right"] == 7.0 and m["force_port_over_s.right"] == pytest.approx(0.4)
    assert m["force_tissue_peak_N.left"] == 12.0 and m["force_tissue_over_s.left"] == pytest.approx(5 * DT)
    # a wrist sensor cannot tell the port's share: NaN, never a made-up zero
    m2 = M.episode_metrics(synthetic(n=n, force_port=force_port_nan))
    assert math.isnan(m2["force_port_peak_N.left"]) and m2["force_port_over_s.left"] == 0.0


def test_task_events_and_safety_events_are_counted_as_events():
    n = 40
    ev = {k: np.zeros((n, 2), np.int64) for k in ("grasp", "grasp_fail", "drop", "drop_outside_view", "place")}
    ev["grasp"][[3, 9], 0] = 1
    ev["grasp"][12, 1] = 1
    ev["grasp_fail"][6, 0] = 1
    ev["drop"][20, 1] = 1
    ev["drop_outside_view"][20, 1] = 1
    ev["place"][[15, 30], 1] = 1
    lv = np.zeros((n * 5, 2), np.uint8)
    lv[10:20, 0] = 1  # one warning lasting 10 ticks
    lv[30:32, 0] = 1  # another
    lv[50, 1] = 3  # a stop
    m = M.episode_metrics(synthetic(task="peg_transfer", n=n, task_events=ev, safety={"rcm_measured": lv}))
    assert m["grasp_attempts.left"] == 3 and m["failed_grasps.left"] == 1
    assert m["grasp_attempts.right"] == 1 and m["failed_grasps.right"] == 0
    assert m["grasp_attempts"] == 4 and m["failed_grasps"] == 1
    assert m["drops"] == 1 and m["drops_outside_view"] == 1 and m["placements"] == 2
    assert m["safety_warnings"] == 2 and m["safety_stops"] == 1 and m["safety_clips"] == 0


def test_every_metric_is_described_with_a_unit():
    m = M.episode_metrics(synthetic(task="peg_transfer", task_events={
        k: np.zeros((100, 2), np.int64) for k in ("grasp", "grasp_fail", "drop", "drop_outside_view", "place")}))
    for name in m:
        d = M.describe(name)
        assert d.unit and d.what, name


def test_a_one_frame_episode_is_refused():
    with pytest.raises(ValueError, match="at least 2"):
        M.episode_metrics(synthetic(n=1))


# --- scores ----------------------------------------------------------------------------------------


def _ref(task="target_touch", time_s=40.0, raw=20.0, **kw) -> S.Reference:
    return S.Reference(task=task, source="test", episodes=4, time_s=time_s, raw_score=raw, **kw)


def test_fls_raw_score_is_cutoff_minus_time_minus_penalties():
    ep = synthetic(task="peg_transfer", n=2500)  # 100 s
    ev = {k: np.zeros((2500, 2), np.int64) for k in ("grasp", "grasp_fail", "drop", "drop_outside_view", "place")}
    ev["drop"][100, 0] = 1
    ev["grasp_fail"][50, 1] = 1
    ep.task_events = ev
    raw, pen = S.raw_score(ep)
    assert pen == {"drops": 10.0, "failed_grasps": 2.0}
    assert raw == pytest.approx(300 - 100 - 12)
    s = S.score_episode(ep, _ref("peg_transfer", time_s=90.0, raw=200.0))
    assert s.normalised == pytest.approx(100 * 188 / 200)
    assert s.proficiency_time_s == pytest.approx(112.5) and s.passed  # 100 s <= 1.25 x 90 s, no failing error
    assert s.fls_hand == (300.0, 48.0)


def test_an_unfinished_task_scores_zero_and_a_drop_outside_the_view_fails():
    ep = synthetic(task="peg_transfer", n=500, success=False)
    assert S.raw_score(ep)[0] == 0.0
    ev = {k: np.zeros((500, 2), np.int64) for k in ("grasp", "grasp_fail", "drop", "drop_outside_view", "place")}
    ev["drop_outside_view"][10, 0] = 1
    ok = synthetic(task="peg_transfer", n=500, task_events=ev)
    s = S.score_episode(ok, _ref("peg_transfer", time_s=30.0, raw=250.0))
    assert not s.passed and s.failing_errors == ["drops_outside_view"]


def test_force_and_rcm_penalties():
    n = 250  # 10 s
    tissue = np.zeros((n, 2))
    tissue[:25, 0] = 8.0  # 1 s over 5 N
    lv = np.zeros((n * 5, 2), np.uint8)
    lv[100:110, 1] = 1
    ep = synthetic(n=n, force_tissue=tissue, safety={"rcm_measured": lv})
    raw, pen = S.raw_score(ep)
    assert pen == {"rcm_warnings": 10.0, "force_over_s": pytest.approx(10.0)}
    assert raw == pytest.approx(60 - 10 - 20)


def test_metric_bands_say_better_or_worse_in_the_metrics_direction():
    assert S.band_verdict("path_length_m.left", 0.5, (0.2, 0.3)) == "worse"
    assert S.band_verdict("path_length_m.left", 0.1, (0.2, 0.3)) == "better"
    assert S.band_verdict("sparc.left", -1.0, (-3.0, -2.0)) == "better"
    assert S.band_verdict("sparc.left", -2.5, (-3.0, -2.0)) == "in"
    assert S.band_verdict("sparc.left", float("nan"), (-3.0, -2.0)) == "n/a"


def test_reference_from_expert_episodes_and_json_round_trip(tmp_path):
    eps = S.expert_episodes("tissue_press", [0, 1, 2])
    assert all(e.success for e in eps)
    ref = S.reference_from_episodes(eps, "scripted experts", synthetic=True)
    assert ref.time_s == pytest.approx(np.median([e.duration_s for e in eps]))
    assert ref.seeds == [0, 1, 2] and ref.episodes == 3
    lo, hi = ref.bands["path_length_m.right"]
    assert lo <= ref.medians["path_length_m.right"] <= hi
    p = tmp_path / "ref.json"
    p.write_text(ref.to_json())
    again = S.load_reference("tissue_press", p)
    assert again == ref
    with pytest.raises(AssessmentError, match="reference of tissue_press, not peg_transfer"):
        S.load_reference("peg_transfer", p)


def test_the_shipped_references_are_what_the_command_computes():
    """The committed scripted-expert references are reproducible: recomputed here for the fast
    tasks with the seeds they record (the scripted experts are deterministic)."""
    for task in ("tissue_press", "target_reach"):
        ref = S.load_reference(task)
        again = S.reference_from_episodes(S.expert_episodes(task, ref.seeds), ref.source, synthetic=True)
        assert again.time_s == pytest.approx(ref.time_s) and again.raw_score == pytest.approx(ref.raw_score)
        assert again.bands.keys() == ref.bands.keys()


# --- recorded datasets ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> tuple[Path, list]:
    """Two TargetTouch expert episodes (10 s each) recorded by the recorder, and the same episodes
    collected live from the step infos."""
    root = tmp_path_factory.mktemp("assess") / "demo"
    cfg = SessionConfig(task="target_touch", root=root, episodes=2, device="expert", realtime=False,
                        episode_time_s=10.0, image_size=(48, 64), trainee="t07")
    env = make_env(cfg)
    live: list[LiveEpisode] = []

    def on_frame(k, n, f):
        if n == 1:
            live.append(LiveEpisode(env, "t07"))
        live[-1].add(f.action, f.info)

    record_session(cfg, expert_device(env), env=env, on_frame=on_frame)
    return root, [lv.episode() for lv in live]


@pytest.mark.xdist_group("assess_recorded")  # one worker records the module's `recorded` once
def test_recorded_measurements_load_and_equal_the_live_ones(recorded):
    root, live = recorded
    eps = load_episodes(root)
    assert [e.index for e in eps] == [0, 1] and {e.trainee for e in eps} == {"t07"}
    assert eps[0].recorded_at and eps[0].seed == 0
    for a, b in zip(eps, live):
        assert a.frames == b.frames == 250
        np.testing.assert_allclose(a.tip, b.tip, atol=1e-6)  # float32 in the dataset
        np.testing.assert_allclose(a.force_tissue, b.force_tissue, atol=1e-4)
        for k in a.task_events:
            np.testing.assert_array_equal(a.task_events[k], b.task_events[k])
        ma, mb = M.episode_metrics(a), M.episode_metrics(b)
        for k in ma:
            # the correlation of two speed profiles, one nearly still, feels float32's rounding most
            tol = 5e-3 if k == "bimanual_correlation" else 1e-5
            assert ma[k] == pytest.approx(mb[k], rel=1e-3, abs=tol, nan_ok=True), k
    assert eps[0].task_events["touch"].sum() >= 1  # the expert touched its first target within 10 s


@pytest.mark.xdist_group("assess_recorded")  # one worker records the module's `recorded` once
def test_lerobots_own_loader_reads_the_assessment_features(recorded):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from roboscope_gym.dataset.video import video_backend

    root, _ = recorded
    ds = LeRobotDataset("local/demo", root=root, video_backend=video_backend())
    item = ds[10]
    assert tuple(item["assess.tip"].shape) == (2, 3) and tuple(item["task_event.touch"].shape) == (2,)
    assert tuple(item["assess.force_tissue"].shape) == (2,)


@pytest.mark.xdist_group("assess_recorded")  # one worker records the module's `recorded` once
def test_bad_inputs_name_what_is_missing(recorded, tmp_path):
    root, _ = recorded
    with pytest.raises(AssessmentError, match="no episode of trainee 'nobody'; its trainees are t07"):
        load_episodes(root, trainee="nobody")
    with pytest.raises(AssessmentError, match="no episode of trainee 'nobody'"):
        load_many([root, root], trainee="nobody")
    (tmp_path / "empty").mkdir()
    with pytest.raises(AssessmentError):
        load_episodes(tmp_path / "empty")
    with pytest.raises(AssessmentError):
        load_episodes(tmp_path / "missing")
    with pytest.raises(AssessmentError, match="no dataset given"):
        load_many([])
    # an older recording: the assessment features are not in its info.json
    import shutil

    old = tmp_path / "old"
    shutil.copytree(root, old)
    info = json.loads((old / "meta/info.json").read_text())
    info["features"] = {k: v for k, v in info["features"].items() if not k.startswith("assess.")}
    (old / "meta/info.json").write_text(json.dumps(info))
    with pytest.raises(AssessmentError, match="recorded before the recorder stored what the skill metrics need"):
        load_episodes(old)


def test_docs_name_every_metric_and_every_task_event():
    from roboscope_gym.tasks import REGISTRY, task_class

    doc = (Path(__file__).parents[2] / "docs" / "assessment.md").read_text()
    missing = [k for k in M.METRICS if f"`{k}`" not in doc]
    assert not missing, missing
    kinds = {k for name in REGISTRY for k in task_class(name).event_kinds}
    assert kinds and not [k for k in kinds if f"`{k}`" not in doc]


def test_safety_stops_are_the_measured_rules_stops_and_refusals_the_others():
    from roboscope_gym.envs.base import RoboScopeEnv

    env = RoboScopeEnv("target_touch")
    assert set(M.MEASURED_RULES) == {r.name for r in env.runtime.system.measured.rules}
    env.close()
    n = 20
    measured = np.zeros((n * 5, 2), np.uint8)
    measured[40:45, 0] = 3
    command = np.zeros((n * 5, 2), np.uint8)
    command[10:30, 1] = 3  # one refusal lasting 20 ticks
    command[50, 1] = 3
    m = M.episode_metrics(synthetic(n=n, safety={"tool_force": measured, "collision": command}))
    assert m["safety_stops"] == 1 and m["commands_refused"] == 2


def test_episodes_compare_only_with_a_reference_of_the_same_task_options(tmp_path):
    reduced = {"n_objects": 1, "round_trip": False}
    eps = S.expert_episodes("peg_transfer", [0, 1], task_kwargs=reduced)
    assert all(e.success and e.task_kwargs == reduced for e in eps)
    with pytest.raises(AssessmentError, match="task options .*do not compare"):
        S.score_episode(eps[0], S.load_reference("peg_transfer"))  # the package's: the full task
    from roboscope_gym.assessment.reference import make_reference

    ref, path = make_reference("peg_transfer", [0, 1], tmp_path / "one.json", task_kwargs=reduced)
    assert S.load_reference("peg_transfer", path).task_kwargs == reduced
    assert S.score_episode(eps[1], ref).normalised > 0
    with pytest.raises(ValueError, match="give it a file"):
        make_reference("peg_transfer", [0], task_kwargs=reduced)


@pytest.mark.xdist_group("assess_recorded")  # one worker records the module's `recorded` once
def test_datasets_of_one_folder_name_keep_their_episode_keys_apart(recorded, tmp_path):
    import shutil

    root, _ = recorded
    for side in ("a", "b"):
        shutil.copytree(root, tmp_path / side / "alice")
    eps = load_many([tmp_path / "a" / "alice", tmp_path / "b" / "alice"])
    assert [e.key for e in eps] == ["a/alice#0", "a/alice#1", "b/alice#0", "b/alice#1"]
    assert [e.key for e in load_many([root])] == ["demo#0", "demo#1"]  # a name of its own stays short
