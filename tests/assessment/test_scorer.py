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
