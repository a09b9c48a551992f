"""Build hook: the wheel carries the top-level ``annotations/`` folder as ``m3d2/_annotations`` (the repository
keeps one copy, at the top; ``m3d2.annotations.annotations_dir`` reads it through importlib.resources).
Everything else about the package is in pyproject.toml."""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ANNOTATIONS = Path(__file__).resolve().parent / "annotations"


class BuildPyWithAnnotations(build_py):
    def run(self):
        super().run()
        if not self.editable_mode:  # an editable install reads annotations/ in place
            self.copy_tree(str(ANNOTATIONS), str(Path(self.build_lib) / "m3d2" / "_annotations"))


setup(cmdclass={"build_py": BuildPyWithAnnotations})
