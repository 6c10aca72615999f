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
