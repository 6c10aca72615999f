"""Setuptools hook: the wheel carries configs/ inside the package as apfjax/configs,
so an installed ``apfjax`` finds the presets (see apfjax/config/presets.py). Everything else
is in pyproject.toml."""

import os
import shutil

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = os.path.dirname(os.path.abspath(__file__))


class BuildPyWithConfigs(build_py):
    def run(self):
        super().run()
        src = os.path.join(HERE, "configs")
        dest = os.path.join(self.build_lib, "apfjax", "configs")
        for folder, _, names in os.walk(src):
            for name in names:
                if name.endswith((".yaml", ".yml")):
                    rel = os.path.relpath(os.path.join(folder, name), src)
                    os.makedirs(os.path.dirname(os.path.join(dest, rel)), exist_ok=True)
                    shutil.copy2(os.path.join(folder, name), os.path.join(dest, rel))


setup(cmdclass={"build_py": BuildPyWithConfigs})
