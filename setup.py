"""Build hook: a wheel carries the human-motion FMU, compiled from ``fmus/human_motion/`` when the wheel is built.

Everything else about the package is in ``pyproject.toml``. ``pip install -e .`` (``make setup``) skips the hook:
the checkout builds ``fmus/build/human_motion.fmu`` with ``make fmu``. ``HRC_TWIN_NO_FMU=1`` builds a wheel
without the FMU, for a machine with no C compiler; ``twin fmu build`` then compiles it where it is installed.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.dist import Distribution


class BuildPyWithFMU(build_py):
    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False) or os.environ.get("HRC_TWIN_NO_FMU") == "1":
            return
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from fmus import build as fmu_build

        out = Path(self.build_lib) / "fmus" / "build"
        try:
            fmu = fmu_build.build(force=True, quiet=True, out_dir=out)
        except fmu_build.BuildError as exc:
            raise SystemExit(f"hrc-twin wheel: cannot build the human-motion FMU: {exc} "
                             "(HRC_TWIN_NO_FMU=1 builds the wheel without it)") from None
        for leftover in (out / ".lock", out / "human_motion.sha256"):
            leftover.unlink(missing_ok=True)
        self.announce(f"built {fmu}", level=2)


class PlatformDistribution(Distribution):
    """The FMU holds a compiled shared library: the wheel is for this platform, not ``py3-none-any``."""

    def has_ext_modules(self) -> bool:
        return True


setup(cmdclass={"build_py": BuildPyWithFMU}, distclass=PlatformDistribution)
