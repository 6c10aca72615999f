"""Process settings applied by ``import apfjax`` and the env options' single source.

Each case runs a fresh interpreter (no JAX computation, so no compile): what a
process sees depends on the environment it starts with."""

import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PROBE = (
    "import json, os, sys; import apfjax; started = 'jax' in sys.modules; import jax; "
    "print(json.dumps({'jax_at_import': started, 'flags': os.environ.get('XLA_FLAGS', ''), "
    "'cache': jax.config.jax_compilation_cache_dir, "
    "'min_s': jax.config.jax_persistent_cache_min_compile_time_secs}))"
)


def _probe(**env_over):
    env = {k: v for k, v in os.environ.items()
           if k not in ("XLA_FLAGS", "APFJAX_CACHE_DIR", "APFJAX_GPU_DETERMINISTIC", "APFJAX_GPU_COMMAND_BUFFER",
                        "JAX_COMPILATION_CACHE_DIR")}
    env.update({k: v for k, v in env_over.items() if v is not None})
    proc = subprocess.run([sys.executable, "-c", PROBE], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    return proc


@pytest.mark.parametrize("mode, flag", [("1", "--xla_gpu_deterministic_ops=true"),
                                        ("autotuned", "--xla_gpu_exclude_nondeterministic_ops=true"),
                                        ("0", None)])
def test_import_sets_determinism_flag_without_importing_jax(mode, flag):
    proc = _probe(APFJAX_GPU_DETERMINISTIC=mode, APFJAX_CACHE_DIR="/tmp/apfjax-settings-probe")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["jax_at_import"] is False
    gpu_flags = [f for f in out["flags"].split() if "xla_gpu" in f]
    assert gpu_flags == ([flag] if flag else [])
    assert out["cache"] == "/tmp/apfjax-settings-probe" and out["min_s"] == 2.0


def test_user_determinism_flag_wins():
    proc = _probe(XLA_FLAGS="--xla_gpu_exclude_nondeterministic_ops=true", APFJAX_GPU_DETERMINISTIC="1")
    flags = json.loads(proc.stdout)["flags"].split()
    assert "--xla_gpu_deterministic_ops=true" not in flags
    assert flags.count("--xla_gpu_exclude_nondeterministic_ops=true") == 1


def test_cache_dir_choice():
    home = os.path.join(os.path.expanduser("~"), ".cache", "apfjax", "jax")
    assert json.loads(_probe().stdout)["cache"] == home
    assert json.loads(_probe(JAX_COMPILATION_CACHE_DIR="/tmp/theirs").stdout)["cache"] == "/tmp/theirs"
    # empty disables it, even against an inherited JAX_COMPILATION_CACHE_DIR
    assert json.loads(_probe(APFJAX_CACHE_DIR="", JAX_COMPILATION_CACHE_DIR="/tmp/theirs").stdout)["cache"] is None


def test_bad_determinism_mode_is_one_line_and_status_2():
    proc = _probe(APFJAX_GPU_DETERMINISTIC="yes")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "APFJAX_GPU_DETERMINISTIC='yes' is not allowed; allowed values: ['0', '1', 'autotuned']"]


@pytest.mark.parametrize("mode, flag", [
    ("default", None), ("off", "--xla_gpu_enable_command_buffer="),
    ("loops", "--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,WHILE,CONDITIONAL")])
def test_command_buffer_modes(mode, flag):
    proc = _probe(APFJAX_GPU_COMMAND_BUFFER=mode, APFJAX_GPU_DETERMINISTIC="0")
    assert proc.returncode == 0, proc.stderr
    assert [f for f in json.loads(proc.stdout)["flags"].split() if "xla_gpu" in f] == ([flag] if flag else [])


def test_user_command_buffer_flag_wins_and_bad_mode_is_one_line():
    proc = _probe(XLA_FLAGS="--xla_gpu_enable_command_buffer=FUSION", APFJAX_GPU_COMMAND_BUFFER="off")
    flags = json.loads(proc.stdout)["flags"].split()
    assert [f for f in flags if "command_buffer" in f] == ["--xla_gpu_enable_command_buffer=FUSION"]
    assert "--xla_gpu_deterministic_ops=true" in flags  # the determinism default still applies
    proc = _probe(APFJAX_GPU_COMMAND_BUFFER="on")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "APFJAX_GPU_COMMAND_BUFFER='on' is not allowed; allowed values: ['default', 'loops', 'off']"]


def test_env_options_are_defined_once():
    """The config's choices and the env's checks are the values of envs/options.py,
    which loads neither JAX nor MuJoCo."""
    code = ("import sys; from envs import options; "
            "print(sorted(m for m in ('jax', 'mujoco') if m in sys.modules), options.allowed('goal'))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.stdout.split("\n")[0] == "[] ('fixed', 'box')"

    import dataclasses

    from apfjax import config
    from apfjax.config import reference as config_reference
    from envs import options

    fields = {f.name: f for f in dataclasses.fields(config.EnvConfig)}
    for option, values in options.ENV_OPTIONS.items():
        assert fields[option].metadata["choices"] == tuple(values)
        assert fields[option].default == next(iter(values))  # the first value is the default
        with pytest.raises(config.ConfigError, match=f"env.{option}='nope' is not allowed"):
            config.load(None, {f"env.{option}": "nope"})
    table = config_reference.as_text()
    for option, values in options.ENV_OPTIONS.items():
        row = next(line for line in table.splitlines() if line.startswith(f"| env.{option} |"))
        assert all(v in row and meaning in row for v, meaning in values.items())


def test_run_info_rewrite_keeps_the_notes(tmp_path):
    """A caveat in run_info.json's notes survives every later rewrite of the file."""
    from apfjax.host import provenance

    seg = {"episodes": [0, 10], "wall_s": 1.0, "devices": ["cpu"]}
    provenance.write_run_info(str(tmp_path), [seg], 4, 10)
    assert "notes" not in json.loads((tmp_path / "run_info.json").read_text())
    info = json.loads((tmp_path / "run_info.json").read_text())
    info["notes"] = ["Computed with an earlier collision model."]
    (tmp_path / "run_info.json").write_text(json.dumps(info))
    provenance.write_run_info(str(tmp_path), [seg, dict(seg, episodes=[10, 20])], 4, 20)
    again = json.loads((tmp_path / "run_info.json").read_text())
    assert again["notes"] == info["notes"] and again["episodes_done"] == 20 and again["wall_s"] == 2.0


def test_a_segments_seconds_split_its_wall_time_by_hand(monkeypatch):
    """SegmentClock on a scripted clock: wall 100 -> 120 s, JAX compiling 5 -> 9 s, a
    greedy evaluation from 110 to 113 s of which 1 s compiles: compile 4, greedy 2,
    train the other 14 s."""
    from apfjax.host import provenance

    now, compiled = [100.0], [5.0]
    monkeypatch.setattr(provenance.time, "time", lambda: now[0])
    monkeypatch.setattr(provenance.CompileClock, "seconds", classmethod(lambda cls: compiled[0]))
    clock = provenance.SegmentClock()
    now[0], compiled[0] = 110.0, 8.0
    with clock.greedy_evaluation():
        now[0], compiled[0] = 113.0, 9.0
    now[0] = 120.0
    assert clock.seconds() == {"compile": 4.0, "train": 14.0, "greedy": 2.0}


def test_run_info_sums_the_seconds_of_every_segment_also_of_one_recorded_without_them(tmp_path):
    """A segment written before ``seconds`` existed (its wall_s the training loop with
    its compile, compile_s, greedy_evaluation_s) counts as compile, wall - compile and
    greedy."""
    from apfjax.host import provenance

    old = {"episodes": [0, 10], "wall_s": 9.0, "compile_s": 6.0, "greedy_evaluation_s": 0.5}
    new = {"episodes": [10, 20], "seconds": {"compile": 1.0, "train": 2.0, "greedy": 0.25}, "wall_s": 3.25,
           "compile_s": 1.0}
    provenance.write_run_info(str(tmp_path), [old, new], 4, 20)
    info = json.loads((tmp_path / "run_info.json").read_text())
    assert info["seconds"] == {"compile": 7.0, "train": 5.0, "greedy": 0.75}
    assert info["wall_s"] == 12.25 and info["compile_s"] == 7.0
    assert provenance.total_seconds({"segments": [old]}) == {"compile": 6.0, "train": 3.0, "greedy": 0.5}
    assert provenance.total_seconds({}) is None


def test_the_summary_line_splits_the_run_time(tmp_path, capsys):
    """The command line's one timing: the total, then compile, training and greedy
    evaluation, from run_info.json's seconds."""
    from apfjax import cli
    from apfjax.host import provenance

    seg = {"episodes": [0, 20], "seconds": {"compile": 8.04, "train": 2.33, "greedy": 0.41}}
    provenance.write_run_info(str(tmp_path), [seg], 4, 20)
    cli._summary(str(tmp_path))
    assert capsys.readouterr().out.startswith(
        "done: 20 episodes in 10.8 s over 1 segment(s): compile 8.0 s, training 2.3 s, greedy evaluation 0.4 s; "
        f"results in {tmp_path}/ (run_info.json)")


# ----------------------------------------------------------------------------- the config and the agent registry
LATE_AGENT = """
import dataclasses, sys, types
from apfjax import config
smoke = config.load("configs/smoke.yaml")  # a config built: the registry has been read once
from apfjax import agents
from apfjax.agents import td3
from apfjax.fields import setting

@dataclasses.dataclass(frozen=True)
class SlowTD3Config(td3.TD3Config):
    policy_delay: int = setting(4, vmap=True, low=1, doc="critic updates per actor update")

variant = types.ModuleType("slow_td3")
variant.CONFIG, variant.make = SlowTD3Config, td3.make
agents.REGISTRY["slow_td3"] = variant
cfg = config.load("configs/smoke.yaml", {"agent.algorithm": "slow_td3", "slow_td3.noise_clip": 0.25})
text = config.dump(cfg)
print(type(cfg.own).__name__, cfg.own.policy_delay, cfg.own.noise_clip, cfg.agents)
print([line for line in text.splitlines() if line and not line.startswith(" ")])
print(config.from_dict(config.to_dict(cfg)) == cfg)
from apfjax.config import reference
print([r["key"] for r in reference.fields() if r["key"].startswith("slow_td3.")])
print([r["allowed"] for r in reference.fields() if r["key"] == "agent.algorithm"])
"""


def test_an_agent_registered_after_a_config_was_loaded_is_one_of_the_choices():
    """The registry is read when a config is built, not when apfjax.config is
    imported: a module registered afterwards is an agent.algorithm, its own section
    is written under its name (and no other agent's), and config --list lists it."""
    proc = subprocess.run([sys.executable, "-c", LATE_AGENT], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    own, top, again, fields, allowed = proc.stdout.strip().splitlines()
    assert own == "SlowTD3Config 4 0.25 ('slow_td3', 'apf_slow_td3')"
    assert top == "['preset: smoke', 'env:', 'agent:', 'slow_td3:', 'apf:', 'train:', 'report:']"
    assert again == "True"
    assert fields == "['slow_td3.target_noise', 'slow_td3.noise_clip', 'slow_td3.policy_delay']"
    assert allowed == "['ddpg, td3, sac, slow_td3']"


@pytest.mark.parametrize("module", ["apfjax.config", "apfjax.run_files", "apfjax.host.rundir"])
def test_the_config_the_run_files_and_the_directory_checks_load_no_jax(module):
    """In a fresh interpreter, importing the config, the run directory's files or the
    checks made before a command writes leaves JAX (and flax, optax, orbax) unloaded."""
    code = (f"import sys, {module}; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('jax', 'flax', 'optax', 'orbax')))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "[]", (proc.stdout[-2000:], proc.stderr[-2000:])


def test_config_yaml_holds_the_chosen_agents_section_and_older_files_load():
    """config.yaml names only the agent in use's own section; a file with every
    registered agent's section loads to the same config (so its run resumes and
    reports), and a bad value in an unused section is still refused."""
    import yaml

    from apfjax import config, run_files

    smoke = os.path.join(ROOT, "configs", "smoke.yaml")
    for algorithm, own in (("ddpg", {}), ("td3", {"target_noise": 0.2, "noise_clip": 0.5, "policy_delay": 3})):
        cfg = config.load(smoke, {"agent.algorithm": algorithm, **({"td3.policy_delay": 3} if own else {})})
        raw = yaml.safe_load(config.dump(cfg))
        assert list(raw) == ["preset", "env", "agent", algorithm, "apf", "train", "report"]
        assert raw[algorithm] == own
        every = {**raw, "ddpg": {}, "td3": {"target_noise": 0.2, "noise_clip": 0.5, "policy_delay": 2},
                 "sac": {"init_temperature": 1.0, "temperature_lr": 0.0003, "target_entropy": -1.0,
                         "log_std_min": -20.0, "log_std_max": 2.0}, algorithm: own}
        assert config.from_dict(every) == cfg and config.resume_conflicts(config.from_dict(every), cfg) == []
    for d in sorted(os.listdir(os.path.join(ROOT, "results"))):  # committed runs: no agent section at all
        if os.path.exists(os.path.join(ROOT, "results", d, "config.yaml")):
            assert run_files.read_config(os.path.join(ROOT, "results", d)).own == config.Config().own
    with pytest.raises(config.ConfigError, match=r"sac\.log_std_min=3\.0 must be < sac\.log_std_max=2\.0"):
        config.from_dict({**raw, "sac": {"log_std_min": 3.0}})
