"""Slim the image's venv (Dockerfile, builder stage): what a run never reads goes before the runtime stage copies it.

* example-robot-data's robots other than ``ur_description`` (the UR5 the twin loads, twin/core/cell/description.py);
* C/C++ headers, Cython sources and the C/C++ generated for modules shipped compiled, static libraries, CMake
  files and the packages' own test suites (nothing compiles or tests in the image); MuJoCo's Studio app and its
  documentation (the twin imports neither);
* packages no command of the twin imports (checked over ``twin run`` with the cnn-v1 predictor and ``twin
  experiment``): ``cmake`` (fmpy's, for compiling FMUs from source), PyOpenGL and the MuJoCo Studio web viewer
  (MuJoCo rendering), sympy, mpmath and networkx (torch.compile and symbolic shapes), and pip (the Ray image
  bootstraps its own); pyarrow's Flight RPC and S3 file system;
* symbols of the largest shared libraries (``strip --strip-unneeded``: their dynamic symbols stay). Only those
  listed in STRIPPED: a library that auditwheel vendored and patchelf rewrote (``numpy.libs/`` and the like)
  no longer loads once stripped ("ELF load command address/offset not page-aligned");
* identical copies of a shared library beside each other (wheels cannot hold symlinks) become symlinks.

``--keep-out DIR``: the Rerun viewer binary (``rerun_cli``) moves to DIR, for the viewer image only.

Usage: ``python slim_venv.py SITE_PACKAGES [--keep-out DIR]``; prints the bytes before and after.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import subprocess
from collections import defaultdict
from pathlib import Path

ROBOTS_KEPT = {"ur_description"}
TEST_DIRS = {"tests", "test"}
KEEP_TEST_DIRS = {"torch/testing"}  # imported by torch itself (not a test suite)
UNUSED_PACKAGES = ("cmake", "PyOpenGL", "mujoco-studio-wasm", "sympy", "mpmath", "networkx")
# Needed only by pyarrow.flight and pyarrow.fs.S3FileSystem (whose import pyarrow.fs guards).
PYARROW_UNUSED = ("_flight.*", "_s3fs.*", "libarrow_flight.so*", "libarrow_python_flight.so*", "libarrow_s3.so*")
# Built by their projects' own toolchains, not rewritten by patchelf: strip cannot corrupt them.
STRIPPED = ("torch/lib/libtorch_cpu.so", "torch/lib/libtorch_python.so", "rerun_bindings/rerun_bindings.abi3.so",
            "foxglove/_foxglove_py.abi3.so",
            "rerun_cli/rerun", "cmeel.prefix/lib/libeigenpy.so", "cmeel.prefix/lib/libcoal.so",
            "cmeel.prefix/lib/libpinocchio_default.so",
            "cmeel.prefix/lib/python3.11/site-packages/pinocchio/pinocchio_pywrap_default.cpython-311-x86_64-linux-gnu.so")


def _size(root: Path) -> int:
    return sum(p.lstat().st_size for p in root.rglob("*") if p.is_file() or p.is_symlink())


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p)
    else:
        p.unlink()


def slim(site: Path, keep_out: Path | None) -> None:
    for rel in STRIPPED:
        if (site / rel).is_file():
            subprocess.run(["strip", "--strip-unneeded", str(site / rel)], check=True)
    if keep_out is not None:
        keep_out.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(site / "rerun_cli"), str(keep_out))
    robots = site / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
    for robot in robots.iterdir():
        if robot.name not in ROBOTS_KEPT:
            _remove(robot)
    pip = [str(site.parents[2] / "bin" / "python"), "-m", "pip"]
    subprocess.run([*pip, "uninstall", "-q", "-y", *UNUSED_PACKAGES], check=True)
    subprocess.run([*pip, "uninstall", "-q", "-y", "pip"], check=True)
    for pattern in PYARROW_UNUSED:
        for p in (site / "pyarrow").glob(pattern):
            p.unlink()
    doomed: list[Path] = []
    for dirpath, dirnames, filenames in os.walk(site):
        d = Path(dirpath)
        rel = d.relative_to(site)
        for name in list(dirnames):
            sub = rel / name
            if (name == "include" or (name in TEST_DIRS and str(sub) not in KEEP_TEST_DIRS)
                    or sub.as_posix() in ("cmeel.prefix/share/cmake", "cmeel.prefix/share/doc",
                                          "cmeel.prefix/lib/cmake", "cmeel.prefix/lib/pkgconfig",
                                          "mujoco/studio", "mujoco/doc")):
                doomed.append(d / name)
                dirnames.remove(name)
        # Static libraries, Cython sources, and the C/C++ a wheel generated for a module it ships compiled
        # (``x.c`` beside ``x.cpython-311-*.so``); other C sources stay (the FMU's are how a run checks that the
        # shipped FMU is current).
        compiled = {f.split(".", 1)[0] for f in filenames if f.endswith(".so") and ".cpython-" in f or ".abi3." in f}
        doomed += [d / f for f in filenames if f.endswith((".a", ".pyx", ".pxd"))
                   or (f.endswith((".c", ".cpp")) and f.rsplit(".", 1)[0] in compiled)]
        if rel.as_posix() == "torch/bin":
            doomed += [d / f for f in filenames if f.startswith(("test_", "TCPStoreTest", "protoc"))]
    for p in doomed:
        _remove(p)
    libs = [p for p in site.rglob("*") if p.is_file() and not p.is_symlink() and ".so" in p.name
            and p.read_bytes()[:4] == b"\x7fELF"]
    by_dir: dict[tuple[Path, int], list[Path]] = defaultdict(list)
    for p in libs:
        by_dir[(p.parent, p.stat().st_size)].append(p)
    for group in by_dir.values():
        seen: dict[str, Path] = {}
        for p in sorted(group, key=lambda q: (len(q.name), q.name), reverse=True):  # the longest name stays a file
            digest = hashlib.sha256(p.read_bytes()).hexdigest()
            if digest in seen:
                p.unlink()
                p.symlink_to(seen[digest].name)
            else:
                seen[digest] = p


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("site", type=Path)
    ap.add_argument("--keep-out", type=Path, default=None)
    args = ap.parse_args()
    before = _size(args.site)
    slim(args.site, args.keep_out)
    print(f"slim_venv: {before / 1e6:.0f} MB -> {_size(args.site) / 1e6:.0f} MB")


if __name__ == "__main__":
    main()
