"""Figures for a training run (matplotlib only, no display needed).

Figures are built on matplotlib.figure.Figure directly rather than pyplot, so no
global backend or figure registry is touched; this is safe in headless jobs and
when other code has already configured pyplot.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from apfjax.io_utils import atomic_path

from . import stats

__all__ = [
    "atomic_file",
    "agent_label",
    "agent_colors",
    "fig_returns",
    "fig_last100",
    "fig_success",
    "fig_length",
    "fig_time_to_success",
]

DPI = 120
APF_PREFIX = "apf_"  # run name of an agent with APF shaping: apf_X
# Matches the paper's Fig. 3: DDPG blue, APF-DDPG orange.
_FIXED_COLORS = {"ddpg": "C0", "apf_ddpg": "C1"}


# Every figure is written atomically (shared with the run directory writers).
atomic_file = atomic_path


def agent_label(name: str) -> str:
    """Display name for a run name: 'apf_X' -> 'APF-X' and 'X' -> 'X', upper-cased
    ('apf_td3' -> 'APF-TD3', 'sac' -> 'SAC')."""
    name = str(name)
    if name.startswith(APF_PREFIX) and len(name) > len(APF_PREFIX):
        return "APF-" + name[len(APF_PREFIX):].upper()
    return name.upper()


def agent_colors(agents: Sequence[str]) -> list[str]:
    """One colour per agent: the paper's colours for known ids, unused C-cycle ones otherwise."""
    taken = {_FIXED_COLORS[a] for a in agents if a in _FIXED_COLORS}
    spare = (f"C{i}" for i in range(100) if f"C{i}" not in taken)
    return [_FIXED_COLORS.get(a) or next(spare) for a in agents]


def _save(fig: Figure, out_dir, stem: str) -> list[Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext in ("png", "pdf"):
        target = out_dir / f"{stem}.{ext}"
        with atomic_file(target) as tmp:
            # the format is explicit: it must not depend on the temporary name
            fig.savefig(tmp, format=ext, dpi=DPI, bbox_inches="tight")
        paths.append(target)
    return paths


def _as_runs(name: str, x, agents: Sequence[str]) -> np.ndarray:
    arr = stats.check_finite(name, x)
    if arr.ndim != 3 or arr.shape[0] != len(agents):
        raise ValueError(
            f"{name} must be (agents={len(agents)}, seeds, episodes), got shape {arr.shape}"
        )
    return arr


def _band_figure(x, agents, window, out_dir, stem, ylabel, title, ylim=None):
    """Mean ± std over seeds of each seed's moving average, one curve per agent."""
    x = _as_runs(stem, x, agents)
    episodes = np.arange(1, x.shape[-1] + 1)
    w = min(int(window), x.shape[-1])
    fig = Figure(figsize=(7.0, 4.2))
    ax = fig.subplots()
    for runs, name, color in zip(x, agents, agent_colors(agents)):
        mean, std = stats.seed_curves(runs, w)
        label = f"{agent_label(name)} ({runs.shape[0]} seeds)"
        ax.plot(episodes, mean, color=color, lw=1.5, label=label)
        ax.fill_between(episodes, mean - std, mean + std, color=color, alpha=0.25, lw=0)
    ax.set_xlabel("Episode")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # episodes are whole numbers
    ax.set_ylabel(ylabel)
    ax.set_title(f"{title} ({w}-episode moving average, mean ± std over seeds)")
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.set_xlim(episodes[0], max(episodes[-1], episodes[0] + 1))
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    return _save(fig, out_dir, stem)


def fig_returns(env_return, agents: Sequence[str], window: int, out_dir) -> list[Path]:
    """Paper Fig. 3. env_return: (agents, seeds, episodes) environment returns.

    Writes fig_returns.png / .pdf into out_dir and returns their paths.
    """
    return _band_figure(env_return, agents, window, out_dir, "fig_returns",
                        "Environment return", "Episode return")


def fig_success(success, agents: Sequence[str], window: int, out_dir) -> list[Path]:
    """Success rate. success: (agents, seeds, episodes) bools. Writes fig_success.*."""
    return _band_figure(np.asarray(success, dtype=np.float64), agents, window, out_dir,
                        "fig_success", "Success rate", "Success rate", ylim=(-0.02, 1.02))


def fig_length(length, agents: Sequence[str], window: int, out_dir) -> list[Path]:
    """Episode length in steps. length: (agents, seeds, episodes). Writes fig_length.*."""
    return _band_figure(length, agents, window, out_dir, "fig_length",
                        "Episode length (steps)", "Episode length")


def fig_last100(env_return, agents: Sequence[str], window: int, threshold: float,
                out_dir) -> list[Path]:
    """Paper Fig. 4: each seed's mean return over its last `window` episodes, sorted.

    env_return: (agents, seeds, episodes). x = rank of the seed (1 = worst),
    y = last-window mean return; the failure threshold is a dashed line. The title
    names the window used (at most the run's episodes) out of the run's episodes.
    Writes fig_last100.png / .pdf into out_dir and returns their paths.
    """
    x = _as_runs("env_return", env_return, agents)
    n = x.shape[-1]
    w = min(int(window), n)
    fig = Figure(figsize=(7.0, 4.2))
    ax = fig.subplots()
    for runs, name, color in zip(x, agents, agent_colors(agents)):
        vals = np.sort(stats.last_window_mean(runs, w))
        ax.plot(np.arange(1, vals.size + 1), vals, "o", color=color, ms=6,
                label=agent_label(name))
    ax.axhline(threshold, color="k", ls="--", lw=1, label=f"failure threshold ({threshold:g})")
    ax.set_xlabel("Seed rank (sorted ascending)")
    ax.set_ylabel(f"Mean return over last {w} episodes")
    ax.set_title(f"Final performance per seed: mean return over the last {w} of {n} episodes")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    return _save(fig, out_dir, "fig_last100")


def fig_time_to_success(time_to_success: Mapping, agents: Sequence[str], out_dir) -> list[Path]:
    """Kaplan–Meier curves of the secondary endpoint, one step curve per agent.

    time_to_success: the report's ``time_to_success`` entry (per agent, each seed's
    episodes until its full-window success rate first reached the threshold, and
    whether it did). y = 1 - S(t), the estimated fraction of seeds that have reached
    it by episode t; seeds that never do are censored at the last episode.
    Writes fig_time_to_success.png / .pdf into out_dir and returns their paths.
    """
    tts = time_to_success
    end = tts["censored_at"]
    fig = Figure(figsize=(7.0, 4.2))
    ax = fig.subplots()
    for name, color in zip(agents, agent_colors(agents)):
        entry = tts["agents"][name]
        t, surv = stats.kaplan_meier(entry["episodes"], entry["reached"])
        x = np.concatenate([[0.0], t, [end]])
        y = 1.0 - np.concatenate([[1.0], surv, surv[-1:]])
        ax.step(x, y, where="post", color=color, lw=1.5,
                label=f"{agent_label(name)} ({entry['events']}/{len(entry['reached'])} seeds)")
    ax.set_xlabel("Episode")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("Fraction of seeds that reached it")
    ax.set_title(f"Time to a {tts['threshold']:.0%} success rate over {tts['window']} episodes "
                 "(Kaplan–Meier)")
    ax.set_xlim(0, max(end, 1))
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    return _save(fig, out_dir, "fig_time_to_success")
