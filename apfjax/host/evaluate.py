"""``evaluate``: greedy episodes of a run's policies, their statistics as a table and
a JSON file in the run directory named by what was chosen: ``evaluate.json`` for the
final policies of every run towards the run's own goals, the default episodes, and
e.g. ``evaluate_checkpoint4_apf_ddpg_seed1_box-goals_200-episodes.json`` otherwise
(``run_files.evaluation_path``), so that an evaluation never replaces another.

The policies are the runs' final actors (``actors.npz``) or, with ``checkpoint``,
those of that checkpoint. Each runs ``episodes`` greedy episodes in the run's env
(``rollout.evaluate_actors``); episode k resets with the k-th of the greedy
evaluation's goal keys, so the goals do not depend on the run or its seed. The goals
are the run's own (``env.goal``) unless ``goals`` says otherwise; ``box`` needs a
policy that observes the goal. The env is deterministic: towards a fixed goal every
episode repeats the first, so one is run (more episodes matter for box goals).
Statistics: ``analysis/evaluation.py``.
"""

from __future__ import annotations

import os
from typing import Callable

from apfjax import config, run_files, seeds as seed_ids
from apfjax.errors import UserError
from apfjax.host import rundir


def _say(message: str) -> None:
    print(message, flush=True)


def check(run_dir: str, agent: str | None, seed: int | None, episodes: int | None, goals: str | None,
          checkpoint: int | None) -> tuple[config.Config, config.Config, list[str], list[int]]:
    """The checks that need no JAX: returns (the run's config, the config to evaluate
    in, agents, seed ids). Raises ``UserError`` naming the flag and what is allowed."""
    if episodes is not None and episodes < 1:
        raise UserError(f"--episodes {episodes}: allowed values are integers >= 1")
    if not run_files.has(run_dir, run_files.CONFIG):
        raise UserError(f"evaluate {run_dir}: no {run_files.CONFIG} there; allowed: a run directory")
    own = cfg = run_files.read_config(run_dir)
    if checkpoint is not None:
        rundir.check_checkpoint(run_dir, checkpoint)
    elif not run_files.has(run_dir, run_files.ACTORS):
        steps = run_files.checkpoint_steps(run_dir)
        hint = f", or --checkpoint with one of {steps}" if steps else ""
        raise UserError(f"evaluate {run_dir}: no {run_files.ACTORS} (written at the end of training); allowed: a "
                        f"finished run{hint}")
    if goals is not None and goals != cfg.env.goal:
        try:
            cfg = cfg.replace(**{"env.goal": goals})
        except config.ConfigError:
            raise UserError(f"--goals {goals}: the policies of {run_dir} do not observe the goal "
                            f"(env.observation={cfg.env.observation!r}), so they can't be aimed at other goals; "
                            f"allowed: --goals {cfg.env.goal}") from None
    if agent is not None and agent not in cfg.agents:
        raise UserError(f"--agent {agent!r} is not in {run_dir}; allowed: {list(cfg.agents)}")
    agents = list(cfg.agents) if agent is None else [agent]
    if seed is not None:
        seed_ids.index(seed_ids.of_config(cfg), seed)  # refuses an id the run does not have
    return own, cfg, agents, seed_ids.of_config(cfg) if seed is None else [seed]


def evaluate(run_dir: str, agent: str | None = None, seed: int | None = None, episodes: int | None = None,
             goals: str | None = None, checkpoint: int | None = None,
             say: Callable[[str], None] = _say) -> tuple[dict, str]:
    """Evaluate the picked runs of ``run_dir`` (all, or ``agent`` / ``seed``); print the
    table through ``say``; write the JSON. Returns (its contents, its path)."""
    own, cfg, agents, seeds = check(run_dir, agent, seed, episodes, goals, checkpoint)
    from apfjax.analysis.evaluation import evaluation, table_lines
    from apfjax.host.checkpoint_actors import actor_loader
    from apfjax.policies import rollout

    n = rollout.evaluation_goal_count(cfg) if episodes is None else episodes
    if cfg.env.goal == "fixed" and n > 1:
        say(f"note: --episodes {n}: the goal is fixed and the env deterministic, so every episode would repeat "
            "the first; running 1 per run (more episodes matter for --goals box)")
        n = 1
    with actor_loader(run_dir, checkpoint) as load:
        picked = [[load(run_dir, a, s) for s in seeds] for a in agents]
    flat = [actor for row in picked for actor in row]
    episodes_out = rollout.evaluate_actors(cfg, flat, n)
    shaped = {k: v.reshape(len(agents), len(seeds), n) for k, v in episodes_out.items()}
    done = flat[0].meta["episodes_done"]
    goal_text = ("the fixed goal" if cfg.env.goal == "fixed" else
                 f"goal k drawn from the goal box with key fold_in(PRNGKey({rollout.EVALUATION_GOAL_SEED}), k), "
                 f"k < {n} (the greedy evaluation's goals)")
    context = {
        "run_dir": os.path.abspath(run_dir),
        "policies": "final" if checkpoint is None else f"checkpoint {checkpoint}",
        "episodes_done": done,
        "goals": cfg.env.goal,
        "episodes_per_run": n,
        "requested_episodes": episodes,
        "definition": (f"greedy episodes (no exploration noise) of each run's policy after {done} episodes of "
                       f"training, episode k towards {goal_text}; env return: the sum of rewards over the steps "
                       "taken; success: the episode ended at the goal; final distance: tip-goal distance after "
                       "its last step, m"),
    }
    settings = {"ci": cfg.report.ci, "bootstrap_samples": cfg.report.bootstrap_samples, "seed": cfg.report.seed}
    result = evaluation(agents, seeds, shaped, settings, context)
    chosen = choices(own, cfg, agents, seeds, n, rollout.evaluation_goal_count(cfg))
    path = run_files.evaluation_path(run_dir, checkpoint, **chosen)
    say(f"evaluate {run_dir}: {context['policies']} policies ({done} episodes trained), {n} greedy episode(s) "
        f"per run towards {'the fixed goal' if cfg.env.goal == 'fixed' else 'box goals'}")
    for line in table_lines(result):
        say(line)
    again = os.path.exists(path)
    run_files.write_evaluation(run_dir, checkpoint, result, **chosen)
    say(f"wrote {path}" + (" (in place of an earlier evaluation with the same choices)" if again else ""))
    return result, path


def choices(own: config.Config, cfg: config.Config, agents: list[str], seeds: list[int], episodes: int,
            default_episodes: int) -> dict:
    """What an evaluation chose that differs from the default one (every agent and
    seed of the run ``own``, its own goals, ``default_episodes`` per run), as
    ``run_files.evaluation_path`` names it: ``cfg``, the config it ran in; ``episodes``
    per run."""
    return {
        "agent": agents[0] if list(agents) != list(own.agents) else None,
        "seed": seeds[0] if list(seeds) != seed_ids.of_config(own) else None,
        "goals": cfg.env.goal if cfg.env.goal != own.env.goal else None,
        "episodes": episodes if episodes != default_episodes else None,
    }
