"""Build hook: ship ``sonarsift-gymnasium.pth`` at the top of site-packages.

Everything else is configured in pyproject.toml. The ``.pth`` file makes
``gymnasium.make("sonarsift/...")`` work in a fresh interpreter without
importing sonarsift first (see ``sonarsift/_gymnasium_hook.py``).
"""

import os

from setuptools import setup
from setuptools.command.build_py import build_py

PTH = "sonarsift-gymnasium.pth"


class BuildPyWithPth(build_py):
    """``build_py`` that also copies the ``.pth`` file to the root of the build."""

    def run(self):  # noqa: D102
        super().run()
        self.copy_file(os.path.join("sonarsift", PTH), os.path.join(self.build_lib, PTH),
                       preserve_mode=0)

    def get_outputs(self, include_bytecode=1):  # noqa: D102
        return [*super().get_outputs(include_bytecode), os.path.join(self.build_lib, PTH)]


setup(cmdclass={"build_py": BuildPyWithPth})
