"""The command line's own words: --version, --help of every command, config alone
(no training, no JAX computation)."""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys

import pytest

from apfjax import __version__, cli
from apfjax.source import source_digest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    top = cli._parser()
    (sub,) = [a for a in top._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


def _help(argv, capsys) -> str:
    with pytest.raises(SystemExit) as stop:
        cli.main(argv)
    assert stop.value.code == 0
    return capsys.readouterr().out


def test_version_prints_the_package_version_and_the_source_digest():
    res = subprocess.run([sys.executable, os.path.join(ROOT, "run.py"), "--version"], cwd="/", capture_output=True,
                         text=True, timeout=120, env=dict(os.environ, PYTHONPATH=ROOT))
    assert res.returncode == 0, res.stderr
    assert res.stdout == f"apfjax {__version__} (source digest {source_digest()})\n", res.stdout
    assert re.fullmatch(r"[0-9a-f]{16}", source_digest()) and __version__ == "0.1.0"


def test_top_level_help_lists_every_flag_of_the_default_command(capsys):
    text = _help(["--help"], capsys)
    train = _subparsers()["train"]
    flags = [s for a in train._actions for s in a.option_strings if s not in ("-h", "--help")]
    assert {"--tensorboard", "--devices", "--no-report", "--quiet", "--config", "--set", "--out",
            "--resume"} <= set(flags)
    for flag in flags:
        assert re.search(rf"^\s+{re.escape(flag)}\b", text, re.M), flag  # with its help line
    train_usage = text.split("python run.py [train]")[1].split("python run.py report")[0]  # the docstring's line
    for flag in flags:
        assert flag in train_usage, flag
    assert "--version" in text and all(name in text for name in cli.COMMANDS)


def test_every_argument_has_help_a_named_value_and_no_markup(capsys):
    """Positional arguments are upper-case names with a help line (RUN_DIR, SWEEP_FILE);
    every option that takes a value names it (no argparse default such as OUT or
    SEED); no help text carries reStructuredText's double backquotes."""
    texts = [_help(["--help"], capsys)]
    for name, parser in _subparsers().items():
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, (name, action.dest)
            if not action.option_strings:
                assert action.metavar in ("RUN_DIR", "SWEEP_FILE"), (name, action.dest, action.metavar)
            elif action.nargs != 0 and action.choices is None:
                assert action.metavar and action.metavar.upper() == action.metavar, (name, action.dest)
        texts.append(_help([name, "--help"], capsys))
    for text in texts:
        assert "``" not in text, text
    render = texts[1 + list(cli.COMMANDS).index("render")]
    assert "RUN_DIR" in render and "run_dir" not in render and "--force" in render


def test_config_alone_prints_the_field_list(capsys):
    assert cli.main(["config"]) == 0
    alone = capsys.readouterr()
    assert cli.main(["config", "--list"]) == 0
    listed = capsys.readouterr()
    assert alone.err == "" and alone.out == listed.out
    assert alone.out.startswith("| key | type | default | allowed | meaning |\n") and "| train.seeds |" in alone.out
