"""The learned skill scorer: it trains, saves and loads by weights only, refuses unlabelled or
mixed data, and its leave-one-subject-out keeps every subject out of its own training fold."""

from __future__ import annotations

import numpy as np
import pytest
from testing_helpers import synthetic

from roboscope_gym.assessment import scorer as SC
from roboscope_gym.assessment import scores as S
from roboscope_gym.assessment.episode import AssessmentError


def _subjects(n_subjects=6, per=2, seed=0):
    """Episodes whose speed and tremor follow the subject's level (a toy of the synthetic trainees)."""
    rng = np.random.default_rng(seed)
    eps = []
    for sub in range(n_subjects):
        lv = sub % 3
        for _ in range(per):
            ep = synthetic(n=int(500 - 120 * lv + rng.integers(0, 20)), speed=0.01 + 0.01 * lv)
            ep.tip += rng.normal(0, 0.0004 * (2 - lv), ep.tip.shape)
            ep.trainee = f"s{sub}"
            ep.labels = {"synthetic": True, "subject": f"s{sub}", "skill_level": SC.LEVELS[lv], "skill": 0.2 + 0.35 * lv}
            eps.append(ep)
    return eps


def test_train_save_load_predict(tmp_path):
    eps = _subjects()
    seen = []
    model = SC.train(eps, SC.ScorerConfig(epochs=30), progress=lambda e, loss: seen.append(loss))
    assert len(seen) == 30 and seen[-1] < seen[0]  # it learns
    assert model.card["synthetic"] and model.card["subjects"] == 6 and model.card["task"] == "target_touch"
    model.save(tmp_path / "m")
    again = SC.load_scorer(tmp_path / "m")
    a, b = model.predict(eps), again.predict(eps)
    assert [r["level"] for r in a] == [r["level"] for r in b]
    assert [r["score"] for r in a] == pytest.approx([r["score"] for r in b])
    for r in a:
        assert r["level"] in SC.LEVELS and 0 <= r["score"] <= 1 and sum(r["probs"].values()) == pytest.approx(1)
    # it ranks the toy subjects by skill on the data it was trained on
    from scipy.stats import spearmanr

    assert spearmanr([r["score"] for r in a], [e.labels["skill"] for e in eps]).statistic > 0.8


def test_refusals(tmp_path):
    eps = _subjects()
    bare = synthetic()
    with pytest.raises(AssessmentError, match="carries no skill labels"):
        SC.train([*eps, bare])
    other = synthetic(task="tissue_press")
    other.labels = eps[0].labels
    with pytest.raises(AssessmentError, match="trained per task"):
        SC.train([*eps, other])
    with pytest.raises(AssessmentError, match="not a skill scorer"):
        SC.load_scorer(tmp_path)
    model = SC.train(eps, SC.ScorerConfig(epochs=1))
    with pytest.raises(AssessmentError, match="trained on target_touch"):
        model.predict([other])


def test_loso_holds_each_subject_out_and_reports_both(monkeypatch):
    eps = _subjects(n_subjects=3, per=2)
    trained_on = []
    real_train = SC.train

    def spy(episodes, cfg=None, progress=None):
        trained_on.append({e.labels["subject"] for e in episodes})
        return real_train(episodes, cfg, progress)

    monkeypatch.setattr(SC, "train", spy)
    r = SC.loso(eps, S.load_reference("target_touch"), SC.ScorerConfig(epochs=2))
    assert trained_on == [{"s1", "s2"}, {"s0", "s2"}, {"s0", "s1"}]
    f = r.figures()
    assert f["episodes"] == 6 and f["subjects"] == 3
    for k in ("scorer", "baseline"):
        assert np.array(f[k]["confusion"]).sum() == 6 and 0 <= f[k]["accuracy"] <= 1
    with pytest.raises(AssessmentError, match="at least 3 subjects"):
        SC.loso(eps[:4], S.load_reference("target_touch"))


def test_baseline_thresholds_sort_separable_values():
    v = np.array([1.0, 2, 3, 10, 11, 12, 20, 21])
    lv = np.array([0, 0, 0, 1, 1, 1, 2, 2])
    a, b = SC.fit_thresholds(v, lv)
    assert 3 < a < 10 and 12 < b < 20


def _result(subject_of, true_level, pred_level, base_level, pred_score=None, base_score=None, skill=None):
    n = len(subject_of)
    skill = skill if skill is not None else [0.2 + 0.35 * lv for lv in true_level]
    return SC.LosoResult(task="target_touch", subjects=sorted(set(subject_of)), true_level=list(true_level),
                         true_skill=list(skill), subject_of=list(subject_of), pred_level=list(pred_level),
                         pred_score=list(pred_score if pred_score is not None else np.linspace(0, 1, n)),
                         base_level=list(base_level),
                         base_score=list(base_score if base_score is not None else np.linspace(0, 1, n)),
                         wall_s=0.0, seed=0, epochs=1)


def test_loso_intervals_resample_subjects_not_episodes():
    """Two subjects of 10 episodes each, the scorer right on every episode of one and wrong on every
    episode of the other: resampling subjects gives accuracies 0, 0.5 or 1 only, so its interval is
    [0, 1]; an interval over episodes (Wilson, or a bootstrap of episodes) would claim about 0.3-0.7."""
    subs = ["a"] * 10 + ["b"] * 10
    true = [0] * 10 + [2] * 10
    pred = [0] * 10 + [1] * 10
    f = _result(subs, true, pred, true).figures(n_boot=500)
    assert f["scorer"]["accuracy"] == 0.5
    lo, hi = f["scorer"]["accuracy_wilson95"]
    assert 0.25 < lo < 0.35 and 0.65 < hi < 0.75  # over episodes: too narrow for two subjects
    assert f["scorer"]["accuracy_boot95"] == [0.0, 1.0]
    assert f["baseline"]["accuracy"] == 1.0 and f["baseline"]["accuracy_boot95"] == [1.0, 1.0]
    # the lead is paired: the same resampled subjects for both, so it is -1, -0.5 or 0, never > 0
    d = f["scorer_minus_baseline"]
    assert d["accuracy"] == -0.5 and d["accuracy_boot95"] == [-1.0, 0.0]
    assert f["bootstrap"] == {"resamples": 500, "seed": 0, "unit": "subject"}


def test_loso_intervals_of_identical_predictions_and_the_json_round_trip():
    rng = np.random.default_rng(3)
    subs = [f"s{i // 3}" for i in range(18)]
    true = [(i // 3) % 3 for i in range(18)]
    pred = [t if rng.random() < 0.7 else (t + 1) % 3 for t in true]
    score = rng.random(18)
    f = _result(subs, true, pred, pred, score, score).figures(n_boot=300)
    assert f["scorer_minus_baseline"]["accuracy_boot95"] == [0.0, 0.0]
    assert f["scorer_minus_baseline"]["spearman_boot95"] == [0.0, 0.0]
    lo, hi = f["scorer"]["spearman_boot95"]
    assert lo <= f["scorer"]["spearman_vs_skill"] <= hi
    # the per-episode predictions rebuild the same figures from the JSON alone
    again = SC.LosoResult(task="target_touch", subjects=sorted(set(subs)), wall_s=0.0, seed=0, epochs=1,
                          **f["per_episode"]).figures(n_boot=300)
    assert again["scorer"] == f["scorer"] and again["scorer_minus_baseline"] == f["scorer_minus_baseline"]


def test_spearman_of_a_constant_score_is_nan_not_an_error():
    # a baseline that scores every episode 0 (none finished) ranks nothing
    assert np.isnan(SC._spearman([0.0, 0.0, 0.0], [0.1, 0.5, 0.9]))
    assert SC._spearman([1.0, 2.0, 3.0], [0.1, 0.5, 0.9]) == pytest.approx(1.0)


def test_score_summary_draws_every_tasks_loso_and_refuses_other_files(tmp_path):
    """`roboscope score summary`: the all-task figure of docs/assessment.md from loso.json files,
    with their table; a file that is not one is refused by name."""
    import json

    from PIL import Image
    from typer.testing import CliRunner

    from roboscope_gym.cli import app

    def loso(task, acc, base):
        f = tmp_path / f"{task}.json"
        side = lambda a: {"accuracy": a, "accuracy_boot95": [a - 0.1, min(a + 0.1, 1)],  # noqa: E731
                          "spearman_vs_skill": a - 0.05, "spearman_boot95": [a - 0.3, a]}
        f.write_text(json.dumps({"task": task, "subjects": 9, "episodes": 18, "scorer": side(acc),
                                 "baseline": side(base), "scorer_minus_baseline": {
                                     "accuracy": acc - base, "accuracy_boot95": [acc - base - 0.2, acc - base + 0.2]}}))
        return str(f)

    out = tmp_path / "all.png"
    r = CliRunner().invoke(app, ["score", "summary", loso("target_touch", 0.889, 0.833), loso("tissue_press", 0.8, 0.5),
                                 "--out", str(out)])
    assert r.exit_code == 0, r.output
    said = " ".join(r.output.split())
    assert "target_touch" in said and "tissue_press" in said and "+0.30 [0.10," in said and "0.800 [0.70," in said
    assert Image.open(out).size[0] > 600
    bad = tmp_path / "x.json"
    bad.write_text(json.dumps({"task": "target_touch"}))
    r = CliRunner().invoke(app, ["score", "summary", str(bad), "--out", str(tmp_path / "b.png")])
    assert r.exit_code != 0 and "is not a loso.json" in r.output and not (tmp_path / "b.png").exists()
