"""Only what pyproject.toml cannot say: the top-level ``configs/`` goes into the wheel as
``fusionnet/configs`` (found there when fusionnet is installed without its source tree)."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildWithConfigs(build_py):
    def run(self):
        super().run()
        src = Path(__file__).resolve().parent / "configs"
        if src.is_dir() and self.build_lib:
            shutil.copytree(src, Path(self.build_lib) / "fusionnet" / "configs", dirs_exist_ok=True)


setup(cmdclass={"build_py": BuildWithConfigs})
