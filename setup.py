"""Ships the top-level glsl/ and scenes/ folders inside the wheel as mgl_gi/_data/.

Everything else about the package is in pyproject.toml. An editable install
does not run this copy; mgl_gi.resources then finds the folders in the checkout.
"""
import pathlib
import shutil

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = pathlib.Path(__file__).resolve().parent


class BuildPyWithData(build_py):
    def run(self):
        super().run()
        for name in ("glsl", "scenes"):
            target = pathlib.Path(self.build_lib) / "mgl_gi" / "_data" / name
            shutil.copytree(ROOT / name, target, dirs_exist_ok=True,
                            ignore=shutil.ignore_patterns("broken"))


setup(cmdclass={"build_py": BuildPyWithData})
