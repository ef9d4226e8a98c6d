"""A learned skill scorer: a small torch model that reads an episode's kinematics and predicts a
skill level (novice / intermediate / expert) and a continuous score (0..1).

- **Input**: per frame (25 Hz), each tool's tip speed, acceleration, motion along the shaft, jaw
  angle, tissue force and RCM error, and the recorded 10-D command (22 channels, `CHANNELS`), from
  an `Episode` (a recording or live); and per episode (`SUMMARY`) its skill metrics, the FLS-style
  raw score and success, the counts of its events, and the command's tremor-band power and pause
  fraction. Not the endoscope images (a named omission: the kinematic channels carry what the
  skill factors change; an image encoder would need the GPU this project cannot require).
- **Model**: a 1-D convolutional network over time (three dilated convolution blocks), average
  and max pooled over the episode, so episodes of any length fit, joined with the episode-level
  inputs; two heads: the level's logits and the score (sigmoid). Loss: cross-entropy + 4 x the
  mean squared error of the score.
- **Labels**: the episodes' ``labels`` in ``meta/roboscope_episodes.jsonl`` (``skill_level``,
  ``skill``); the synthetic trainees of `assessment.synthetic` carry them, and so can real
  recordings (the same command trains on them).
- **Evaluation**: leave-one-subject-out (`loso`): for each subject, a model trained on every
  other subject's episodes predicts that subject's; against the metric-based baseline (the
  normalised task score of `assessment.scores`, cut into levels at thresholds fitted on the same
  training folds).

Checkpoints are a folder: ``model.safetensors`` (weights only: loading never runs code),
``config.json`` (channels, normalisation, levels) and ``card.json`` (the model card: training
data, whether it is synthetic, the LOSO figures).
"""

from __future__ import annotations

import json
import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from roboscope_gym.assessment.episode import AssessmentError, Episode
from roboscope_gym.assessment.metrics import episode_metrics, task_metrics
from roboscope_gym.assessment.scores import raw_score, score_episode
from roboscope_gym.policies.sb3 import wilson
from roboscope_gym.rcm.action import ACTION_NAMES

# torch, safetensors, scipy.stats and matplotlib are imported inside the functions that train, save,
# load, judge and plot: importing this module (its names, the summary features) stays light

LEVELS = ("novice", "intermediate", "expert")
CHANNELS = (tuple(f"{c}.{t}" for c in ("speed_m_s", "accel_m_s2", "axial_speed_m_s", "jaw_rad", "force_tissue_N",
                                          "rcm_error_m") for t in ("left", "right"))
            + tuple(f"action.{n}" for n in ACTION_NAMES))
#: the episode-level inputs: skill metrics (`episode_metrics`) and two of the command's
#: (`command_features`), per tool where the metric is per tool
SUMMARY_METRICS = ("path_length_m", "idle_time_s", "submovements", "ldlj", "sparc", "mean_speed_m_s",
                   "economy_of_motion", "force_tissue_peak_N", "force_tissue_over_s", "rcm_error_max_m")
SUMMARY_EVENTS = ("failed_grasps", "safety_warnings", "safety_clips", "safety_stops")
SUMMARY = ("log_time_s", "success", "raw_score_s",
           *(f"{m}.{t}" for m in SUMMARY_METRICS for t in ("left", "right")), *SUMMARY_EVENTS,
           *(f"{c}.{t}" for c in ("command_tremor", "command_pause_fraction") for t in ("left", "right")))


def summary_names(task: str) -> tuple[str, ...]:
    """The episode-level inputs of a scorer of `task`: the generic ones (`SUMMARY`), then the counts
    of the task's own events (its spec's metrics, `assessment.metrics.task_metrics`)."""
    return SUMMARY + tuple(task_metrics(task))
#: the physiological tremor band the command's power is measured in (Hz; the synthetic trainees'
#: and the literature's 8-12 Hz, widened to 6 Hz for a tense hand)
TREMOR_BAND = (6.0, 12.0)
#: the model sees at most this many frames (longer episodes are subsampled evenly)
MAX_FRAMES = 4096


def episode_channels(ep: Episode) -> np.ndarray:
    """(T, 12) float32: the model's input channels of one episode (`CHANNELS`, SI units)."""
    dt = ep.dt
    vel = np.gradient(ep.tip, dt, axis=0)  # (T, 2, 3)
    speed = np.linalg.norm(vel, axis=2)
    accel = np.linalg.norm(np.gradient(vel, dt, axis=0), axis=2)
    axial = np.einsum("tij,tij->ti", vel, ep.axis)
    force = np.nan_to_num(ep.force_tissue)
    cols = [speed, accel, axial, ep.jaw, force, ep.rcm_error, ep.action]
    x = np.concatenate(cols, axis=1).astype(np.float32)
    if len(x) > MAX_FRAMES:
        x = x[np.linspace(0, len(x) - 1, MAX_FRAMES).round().astype(int)]
    return x


def command_features(ep: Episode) -> dict[str, float]:
    """Of each tool's motion command (the action's in/out, left/right, up/down): the RMS power in
    `TREMOR_BAND` relative to all its power (tremor), and the fraction of steps it is zero while
    the episode goes on (pauses)."""
    out = {}
    freqs = np.fft.rfftfreq(ep.frames, ep.dt)
    band = (freqs >= TREMOR_BAND[0]) & (freqs <= TREMOR_BAND[1])
    for k, tool in enumerate(("left", "right")):
        motion = ep.action[:, 5 * k : 5 * k + 3]
        spec = np.abs(np.fft.rfft(motion - motion.mean(0), axis=0)) ** 2
        total = spec[1:].sum()
        out[f"command_tremor.{tool}"] = float(spec[band].sum() / total) if total > 0 else 0.0
        out[f"command_pause_fraction.{tool}"] = float(np.mean(np.abs(motion).max(1) < 1e-6))
    return out


def episode_summary(ep: Episode, m: dict[str, float] | None = None, names: tuple[str, ...] | None = None) -> np.ndarray:
    """The episode-level inputs `names` (default: `summary_names` of the episode's task), NaN where
    a metric does not apply."""
    m = dict(m if m is not None else episode_metrics(ep))
    m["log_time_s"] = math.log(max(ep.duration_s, 1e-3))
    m["raw_score_s"] = raw_score(ep, m)[0]  # the FLS-style score: the baseline's input is the model's too
    m.update(command_features(ep))
    return np.array([m.get(k, np.nan) for k in (names if names is not None else summary_names(ep.task))], np.float64)


def labels_of(ep: Episode) -> tuple[int, float, str]:
    """(level index, skill 0..1, subject) of a labelled episode; an AssessmentError if it has none."""
    lab = ep.labels or {}
    if lab.get("skill_level") not in LEVELS or "skill" not in lab:
        raise AssessmentError(f"episode {ep.key} carries no skill labels (labels.skill_level, labels.skill); "
                              "a scorer trains on labelled episodes, e.g. `roboscope score generate`'s synthetic "
                              "trainees")
    return LEVELS.index(lab["skill_level"]), float(lab["skill"]), str(lab.get("subject", ep.trainee))


@dataclass
class ScorerConfig:
    channels: tuple[str, ...] = CHANNELS
    hidden: int = 32
    #: read the per-frame sequence with the convolutions (False: the episode-level inputs only)
    sequence: bool = True
    epochs: int = 100
    lr: float = 3e-3
    weight_decay: float = 1e-4
    seed: int = 0
    #: per-channel mean and std of the training data (set by `train`)
    mean: list[float] = field(default_factory=list)
    std: list[float] = field(default_factory=list)
    summary: tuple[str, ...] = SUMMARY
    #: the summary inputs' mean and std over the training data (NaN entries left out)
    summary_mean: list[float] = field(default_factory=list)
    summary_std: list[float] = field(default_factory=list)
    task: str = ""


def _net(cfg: ScorerConfig):
    # deferred: torch (~2 s) only to train or run a scorer; the report imports this module without one
    import torch
    from torch import nn

    class Net(nn.Module):
        def __init__(self):
            super().__init__()
            c, h = len(cfg.channels), cfg.hidden
            layers, cin = [], c
            for d in (1, 2, 4):
                layers += [nn.Conv1d(cin, h, 5, padding=2 * d, dilation=d), nn.GELU(), nn.MaxPool1d(2)]
                cin = h
            self.conv = nn.Sequential(*layers)
            s = len(cfg.summary)
            self.head = nn.Sequential(nn.Linear((2 * h if cfg.sequence else 0) + s, h), nn.GELU(), nn.Dropout(0.1),
                                      nn.Linear(h, len(LEVELS) + 1))

        def forward(self, x, mask, summary):
            # x (B, C, T), mask (B, T) True on real frames, summary (B, S) normalised
            if not cfg.sequence:
                out = self.head(summary)
                return out[:, : len(LEVELS)], torch.sigmoid(out[:, -1])
            z = self.conv(x)
            m = torch.nn.functional.interpolate(mask[:, None].float(), size=z.shape[-1], mode="nearest")
            mean = (z * m).sum(-1) / m.sum(-1).clamp_min(1.0)
            mx = z.masked_fill(m == 0, -1e4).amax(-1)
            out = self.head(torch.cat([mean, mx, summary], dim=1))
            return out[:, : len(LEVELS)], torch.sigmoid(out[:, -1])

    torch.manual_seed(cfg.seed)
    return Net()


def _batch(xs: Sequence[np.ndarray], summaries: Sequence[np.ndarray], cfg: ScorerConfig):
    import torch  # deferred: torch (~2 s), as in _net

    n = max(len(x) for x in xs)
    n = max(8, int(math.ceil(n / 8) * 8))
    mean, std = np.asarray(cfg.mean, np.float32), np.asarray(cfg.std, np.float32)
    x = np.zeros((len(xs), len(cfg.channels), n), np.float32)
    mask = np.zeros((len(xs), n), bool)
    for i, a in enumerate(xs):
        x[i, :, : len(a)] = ((a - mean) / std).T
        mask[i, : len(a)] = True
    s = (np.asarray(summaries, np.float64) - np.asarray(cfg.summary_mean)) / np.asarray(cfg.summary_std)
    s = np.nan_to_num(np.clip(s, -10, 10), nan=0.0).astype(np.float32)  # a metric that does not apply: the mean
    return torch.from_numpy(x), torch.from_numpy(mask), torch.from_numpy(s)


class Scorer:
    """A trained scorer: `predict(episodes)` gives per episode its level, score and level
    probabilities; `card` is its model card."""

    def __init__(self, cfg: ScorerConfig, net, card: dict | None = None):
        self.cfg, self.net, self.card = cfg, net, dict(card or {})

    def predict(self, episodes: Sequence[Episode]) -> list[dict]:
        import torch  # deferred: torch (~2 s), as in _net

        if not episodes:
            return []
        wrong = sorted({e.task for e in episodes} - {self.cfg.task})
        if wrong:
            raise AssessmentError(f"this scorer was trained on {self.cfg.task} episodes; it cannot judge "
                                  f"{', '.join(wrong)}")
        self.net.eval()
        out = []
        with torch.inference_mode():
            for i in range(0, len(episodes), 16):
                chunk = episodes[i : i + 16]
                x, mask, d = _batch([episode_channels(e) for e in chunk],
                                    [episode_summary(e, names=self.cfg.summary) for e in chunk], self.cfg)
                logits, score = self.net(x, mask, d)
                p = torch.softmax(logits, 1).numpy()
                for k in range(len(chunk)):
                    out.append({"level": LEVELS[int(p[k].argmax())], "score": float(score[k]),
                                "probs": {lv: float(p[k, j]) for j, lv in enumerate(LEVELS)}})
        return out

    def save(self, folder: Path) -> Path:
        from safetensors.torch import save_file  # deferred: safetensors.torch imports torch (~2 s)

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / "model.safetensors.tmp"
        save_file({k: v.contiguous() for k, v in self.net.state_dict().items()}, str(tmp))
        tmp.replace(folder / "model.safetensors")
        for name, obj in (("config.json", asdict(self.cfg)), ("card.json", self.card)):
            t = folder / (name + ".tmp")
            t.write_text(json.dumps(obj, indent=1, allow_nan=True) + "\n")
            t.replace(folder / name)
        return folder


def load_scorer(folder: Path) -> Scorer:
    """A scorer saved by `Scorer.save` (weights from safetensors only)."""
    from safetensors.torch import load_file  # deferred: safetensors.torch imports torch (~2 s)

    folder = Path(folder)
    need = [n for n in ("model.safetensors", "config.json") if not (folder / n).is_file()]
    if need:
        raise AssessmentError(f"{folder} is not a skill scorer (no {', '.join(need)}); train one with `roboscope score "
                              "train`")
    d = json.loads((folder / "config.json").read_text())
    d["channels"] = tuple(d["channels"])
    d["summary"] = tuple(d["summary"])
    cfg = ScorerConfig(**d)
    net = _net(cfg)
    net.load_state_dict(load_file(str(folder / "model.safetensors")))
    card = json.loads((folder / "card.json").read_text()) if (folder / "card.json").is_file() else {}
    return Scorer(cfg, net, card)


def train(episodes: Sequence[Episode], cfg: ScorerConfig | None = None,
          progress: Callable[[int, float], None] | None = None) -> Scorer:
    """Train a scorer on labelled `episodes` (one task). `progress(epoch, loss)` after each epoch."""
    import torch  # deferred: torch (~2 s), as in _net

    cfg = ScorerConfig(**asdict(cfg)) if cfg is not None else ScorerConfig()
    if not episodes:
        raise AssessmentError("no episode to train on")
    tasks = {e.task for e in episodes}
    if len(tasks) != 1:
        raise AssessmentError(f"a scorer is trained per task; these episodes are of {sorted(tasks)} (pick one with "
                              "--task)")
    cfg.task = tasks.pop()
    cfg.summary = summary_names(cfg.task)
    labels = [labels_of(e) for e in episodes]
    xs = [episode_channels(e) for e in episodes]
    allx = np.concatenate(xs)
    cfg.mean = allx.mean(0).tolist()
    cfg.std = np.maximum(allx.std(0), 1e-6).tolist()
    summaries = [episode_summary(e, names=cfg.summary) for e in episodes]
    sm = np.array(summaries)
    with warnings.catch_warnings():  # a metric that applies to no episode (NaN throughout): mean 0, std 1
        warnings.simplefilter("ignore", RuntimeWarning)
        mu, sd = np.nanmean(sm, 0), np.nanstd(sm, 0)
    cfg.summary_mean = np.nan_to_num(mu).tolist()
    cfg.summary_std = np.where(np.isfinite(sd) & (sd > 1e-9), sd, 1.0).tolist()
    net = _net(cfg)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    y = torch.tensor([lv for lv, _, _ in labels])
    s = torch.tensor([sk for _, sk, _ in labels], dtype=torch.float32)
    rng = np.random.default_rng(cfg.seed)
    bs = 16
    for epoch in range(cfg.epochs):
        net.train()
        order = rng.permutation(len(xs))
        total = 0.0
        for i in range(0, len(order), bs):
            idx = order[i : i + bs]
            x, mask, d = _batch([xs[j] for j in idx], [summaries[j] for j in idx], cfg)
            logits, score = net(x, mask, d)
            loss = torch.nn.functional.cross_entropy(logits, y[idx]) + 4.0 * torch.mean((score - s[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        if progress is not None:
            progress(epoch, total / len(xs))
    return Scorer(cfg, net, {"task": cfg.task, "episodes": len(episodes),
                             "subjects": len({sub for _, _, sub in labels}),
                             "synthetic": all(bool((e.labels or {}).get("synthetic")) for e in episodes)})


# --- the metric-based baseline -------------------------------------------------------------------


def metric_scores(episodes: Sequence[Episode], reference) -> np.ndarray:
    """The baseline's continuous score per episode: the normalised task score (% of the expert
    reference's; `assessment.scores`)."""
    return np.array([score_episode(e, reference).normalised for e in episodes], float)


def fit_thresholds(values: np.ndarray, levels: np.ndarray) -> tuple[float, float]:
    """The two cut points on `values` that sort the most training episodes into their level
    (novice below the first, expert above the second): the baseline's classifier."""
    cands = np.unique(np.r_[values, values.min() - 1, values.max() + 1])
    mids = (cands[:-1] + cands[1:]) / 2
    best, cut = -1, (float(mids[0]), float(mids[-1]))
    for i, a in enumerate(mids):
        for b in mids[i:]:
            acc = int(np.sum(np.digitize(values, [a, b]) == levels))
            if acc > best:
                best, cut = acc, (float(a), float(b))
    return cut


# --- leave-one-subject-out ------------------------------------------------------------------------


#: bootstrap resamples of the leave-one-subject-out intervals
BOOTSTRAP = 2000


@dataclass
class LosoResult:
    task: str
    subjects: list[str]
    true_level: list[int]
    true_skill: list[float]
    subject_of: list[str]
    pred_level: list[int]
    pred_score: list[float]
    base_level: list[int]
    base_score: list[float]
    wall_s: float
    seed: int
    epochs: int

    def figures(self, n_boot: int = BOOTSTRAP, boot_seed: int = 0) -> dict:
        """Accuracy (with its Wilson interval over episodes), the confusion matrix and the Spearman
        correlation with the true skill, of the scorer and of the baseline; each with its 95 %
        bootstrap interval over subjects (`subject_bootstrap`), and the scorer's lead over the
        baseline (paired: the same resampled subjects) with its interval. The per-episode
        predictions are kept (``per_episode``) so the intervals can be recomputed from the JSON."""
        t, p, b = (np.asarray(v) for v in (self.true_level, self.pred_level, self.base_level))
        def conf(pred):
            m = np.zeros((3, 3), int)
            for a, c in zip(t, pred, strict=True):
                m[a, c] += 1
            return m.tolist()
        boot = subject_bootstrap(self, n_boot, boot_seed)
        out: dict = {"episodes": len(t), "subjects": len(self.subjects)}
        for name, pred, score in (("scorer", p, self.pred_score), ("baseline", b, self.base_score)):
            k = int(np.sum(pred == t))
            out[name] = {"accuracy": k / len(t), "accuracy_wilson95": list(wilson(k, len(t))),
                         "accuracy_boot95": boot[name]["accuracy"], "confusion": conf(pred),
                         "spearman_vs_skill": _spearman(score, self.true_skill),
                         "spearman_boot95": boot[name]["spearman"]}
        out["scorer_minus_baseline"] = {
            "accuracy": out["scorer"]["accuracy"] - out["baseline"]["accuracy"],
            "accuracy_boot95": boot["diff"]["accuracy"],
            "spearman": out["scorer"]["spearman_vs_skill"] - out["baseline"]["spearman_vs_skill"],
            "spearman_boot95": boot["diff"]["spearman"]}
        out.update({"bootstrap": {"resamples": n_boot, "seed": boot_seed, "unit": "subject"},
                    "wall_s": self.wall_s, "seed": self.seed, "epochs": self.epochs, "task": self.task,
                    "per_episode": {k: list(getattr(self, k)) for k in (
                        "subject_of", "true_level", "true_skill", "pred_level", "pred_score", "base_level",
                        "base_score")}})
        return out


def _spearman(a, b) -> float:
    """Spearman's rank correlation; NaN where either side is constant (no ranking to compare)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < 2 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return float("nan")
    return float(spearmanr(a, b).statistic)


def subject_bootstrap(result: LosoResult, n_boot: int = BOOTSTRAP, seed: int = 0) -> dict:
    """95 % percentile intervals of the accuracy and the Spearman correlation (scorer, baseline and
    their difference), resampling whole subjects with replacement: a subject's episodes share its
    style and are not independent, so the subject is the unit (a Wilson interval over episodes
    would be too narrow). Resamples whose correlation is undefined are left out of its interval."""
    subs = np.asarray(result.subject_of)
    groups = [np.flatnonzero(subs == s) for s in result.subjects]
    t = np.asarray(result.true_level)
    sk = np.asarray(result.true_skill, float)
    pred = {"scorer": (np.asarray(result.pred_level), np.asarray(result.pred_score, float)),
            "baseline": (np.asarray(result.base_level), np.asarray(result.base_score, float))}
    rng = np.random.default_rng(seed)
    draws: dict[str, dict[str, list[float]]] = {k: {"accuracy": [], "spearman": []}
                                                for k in ("scorer", "baseline", "diff")}
    for _ in range(n_boot):
        idx = np.concatenate([groups[i] for i in rng.integers(0, len(groups), len(groups))])
        got = {}
        for name, (lv, score) in pred.items():
            got[name] = (float(np.mean(lv[idx] == t[idx])), _spearman(score[idx], sk[idx]))
            draws[name]["accuracy"].append(got[name][0])
            draws[name]["spearman"].append(got[name][1])
        draws["diff"]["accuracy"].append(got["scorer"][0] - got["baseline"][0])
        draws["diff"]["spearman"].append(got["scorer"][1] - got["baseline"][1])

    def ci(v: list[float]) -> list[float]:
        a = np.asarray(v, float)
        a = a[np.isfinite(a)]
        return [float(np.percentile(a, 2.5)), float(np.percentile(a, 97.5))] if len(a) else [math.nan, math.nan]

    return {k: {m: ci(v) for m, v in d.items()} for k, d in draws.items()}


def loso(episodes: Sequence[Episode], reference, cfg: ScorerConfig | None = None,
         progress: Callable[[str], None] | None = None) -> LosoResult:
    """Leave-one-subject-out: for each subject, the scorer trained on every other subject and the
    baseline's thresholds fitted on them judge that subject's episodes."""
    t0 = time.perf_counter()
    cfg = cfg or ScorerConfig()
    labels = [labels_of(e) for e in episodes]
    subjects = sorted({sub for _, _, sub in labels})
    if len(subjects) < 3:
        raise AssessmentError(f"leave-one-subject-out needs at least 3 subjects; the data has {len(subjects)}")
    base_all = metric_scores(episodes, reference)
    n = len(episodes)
    pred_level, pred_score, base_level = [0] * n, [0.0] * n, [0] * n
    for sub in subjects:
        test = [i for i in range(n) if labels[i][2] == sub]
        trainset = [i for i in range(n) if labels[i][2] != sub]
        model = train([episodes[i] for i in trainset], cfg)
        for i, r in zip(test, model.predict([episodes[i] for i in test]), strict=True):
            pred_level[i], pred_score[i] = LEVELS.index(r["level"]), r["score"]
        lv = np.array([labels[i][0] for i in trainset])
        cut = fit_thresholds(base_all[trainset], lv)
        for i in test:
            base_level[i] = int(np.digitize(base_all[i], cut))
        if progress is not None:
            progress(sub)
    return LosoResult(task=episodes[0].task, subjects=subjects, true_level=[lv for lv, _, _ in labels],
                      true_skill=[sk for _, sk, _ in labels], subject_of=[sub for _, _, sub in labels],
                      pred_level=pred_level, pred_score=pred_score, base_level=base_level,
                      base_score=base_all.tolist(), wall_s=time.perf_counter() - t0, seed=cfg.seed, epochs=cfg.epochs)


def plot_loso(result: LosoResult, out: Path) -> Path:
    """Confusion matrices of the scorer and the baseline, and predicted against true skill (PNG)."""
    # deferred: matplotlib (~0.8 s with pyplot) only draws the figure
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred with matplotlib, once its backend is set

    f = result.figures()
    fig, ax = plt.subplots(1, 3, figsize=(13, 4))
    for k, (name, d) in enumerate((("learned scorer", f["scorer"]), ("metric-score baseline", f["baseline"]))):
        m = np.array(d["confusion"])
        ax[k].imshow(m, cmap="Blues")
        for i in range(3):
            for j in range(3):
                ax[k].text(j, i, str(m[i, j]), ha="center", va="center",
                           color="black" if m[i, j] < m.max() / 2 else "white")
        ax[k].set_xticks(range(3), LEVELS)
        ax[k].set_yticks(range(3), LEVELS)
        ax[k].set_xlabel("predicted")
        ax[k].set_ylabel("true")
        lo, hi = d.get("accuracy_boot95", (math.nan, math.nan))
        ax[k].set_title(f"{name}: accuracy {d['accuracy']:.2f} [{lo:.2f}, {hi:.2f}]", fontsize=10)
    sk = np.array(result.true_skill)
    ax[2].scatter(sk, result.pred_score, s=14, label=f"scorer (Spearman {f['scorer']['spearman_vs_skill']:.2f})")
    b = np.array(result.base_score)
    span = np.nanmax(b) - np.nanmin(b) if np.isfinite(b).any() else 1.0
    ax[2].scatter(sk, (b - np.nanmin(b)) / (span or 1.0), s=14, marker="x",
                  label=f"baseline, rescaled (Spearman {f['baseline']['spearman_vs_skill']:.2f})")
    ax[2].set_xlabel("true skill (synthetic)")
    ax[2].set_ylabel("predicted score")
    ax[2].legend(fontsize=8)
    ax[2].set_title("score against true skill")
    fig.suptitle(f"{result.task}: leave-one-subject-out over {f['subjects']} synthetic subjects, {f['episodes']} "
                 "episodes")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_loso_summary(figures: Sequence[dict], out: Path) -> Path:
    """Of several tasks' leave-one-subject-out figures (`LosoResult.figures`, or loso.json):
    accuracy and Spearman correlation of the scorer and the baseline per task, with their 95 %
    intervals over subjects (PNG)."""
    # deferred: matplotlib (~0.8 s with pyplot) only draws the figure
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred with matplotlib, once its backend is set

    fig, axes = plt.subplots(1, 2, figsize=(max(11.0, 2.0 * len(figures) + 1.0), 4.4), dpi=110)
    x = np.arange(len(figures))
    # the task's words on lines of their own: six tasks' long names ran into each other on one line
    names = [f["task"] if len(f["task"]) <= 12 else f["task"].replace("_", "_\n", 1) for f in figures]
    labels = [f"{n}\n{f['subjects']} subj. x {f['episodes'] // max(f['subjects'], 1)}"
              for n, f in zip(names, figures, strict=True)]
    for ax, (metric, ci, title) in zip(axes, (("accuracy", "accuracy_boot95", "level accuracy (chance 0.33)"),
                                              ("spearman_vs_skill", "spearman_boot95",
                                               "Spearman vs true skill")), strict=True):
        for j, (name, colour) in enumerate((("scorer", "tab:blue"), ("baseline", "tab:gray"))):
            v = np.array([f[name][metric] for f in figures], float)
            lo = np.array([f[name].get(ci, [np.nan, np.nan])[0] for f in figures], float)
            hi = np.array([f[name].get(ci, [np.nan, np.nan])[1] for f in figures], float)
            err = np.nan_to_num(np.vstack([v - lo, hi - v]).clip(min=0))
            ax.bar(x + (j - 0.5) * 0.38, v, 0.38, yerr=err, capsize=3, color=colour,
                   label="learned scorer" if name == "scorer" else "metric-score baseline")
        if metric == "accuracy":
            ax.axhline(1 / 3, color="black", lw=0.8, ls=":")
        ax.set_xticks(x, labels, fontsize=8)
        ax.set_ylim(min(0.0, ax.get_ylim()[0]), 1.05)
        ax.set_title(title, fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8, loc="lower left")
    fig.suptitle("Learned scorer against the metric-score baseline, leave-one-subject-out on synthetic trainees "
                 "(95 % intervals: subjects resampled)", fontsize=10)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out
