"""Build ``fmus/build/human_motion.fmu`` from ``fmus/human_motion/``.

Compiles the C sources with gcc against the FMI 2.0 headers that FMPy ships in
``<purelib>/fmpy/c-code/`` and zips ``modelDescription.xml``,
``binaries/<platform>/human_motion.<ext>`` and ``sources/`` (with a
``buildDescription.xml``, so ``fmpy compile`` can rebuild it elsewhere).

Idempotent: a digest of the sources, this script and the compiler version is
kept next to the FMU; when it matches, nothing is rebuilt.  The archive is
written with fixed timestamps and sorted entries, so identical inputs give an
identical file.  Concurrent builds are serialised with a lock file and the FMU
is replaced atomically.

Usage: ``python fmus/build.py [--force] [--quiet] [--out DIR]``.  The same
:func:`build` makes the FMU a wheel carries (``setup.py``'s build hook) and
the per-user copy ``twin fmu build`` writes (``--out``).  Exit status 2 with one
line on stderr when gcc is missing or the sources are inconsistent.
"""

from __future__ import annotations

import argparse
import fcntl
import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SOURCE_DIR = HERE / "human_motion"
BUILD_DIR = HERE / "build"
MODEL_IDENTIFIER = "human_motion"
FMU_PATH = BUILD_DIR / f"{MODEL_IDENTIFIER}.fmu"
C_SOURCES = ("model.c", "fmi2_cs.c")
HEADERS = ("model.h", "prng.h")
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Wextra")
# A fixed timestamp makes the archive byte-for-byte reproducible.
ZIP_DATE = (1980, 1, 1, 0, 0, 0)


class BuildError(Exception):
    """A build problem with a one-line explanation."""


def _fmpy_platform() -> tuple[str, str, Path]:
    try:
        import fmpy
    except ImportError as exc:  # pragma: no cover - fmpy is a dependency
        raise BuildError("fmpy is not installed; run `make setup` first") from exc
    include = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (include / "fmi2Functions.h").is_file():
        raise BuildError(f"FMI 2.0 headers not found in {include}")
    return fmpy.platform, fmpy.sharedLibraryExtension, include


def _compiler() -> tuple[str, str]:
    cc = shutil.which(os.environ.get("CC", "gcc"))
    if cc is None:
        raise BuildError("gcc not found on PATH: install a C compiler (e.g. `apt-get install gcc`) or set CC")
    out = subprocess.run([cc, "--version"], capture_output=True, text=True, check=False)
    return cc, out.stdout.splitlines()[0] if out.stdout else cc


def _check_guid() -> None:
    xml = (SOURCE_DIR / "modelDescription.xml").read_text(encoding="utf-8")
    c_src = (SOURCE_DIR / "fmi2_cs.c").read_text(encoding="utf-8")
    xml_guid = re.search(r'\bguid="([^"]+)"', xml)
    c_guid = re.search(r'#define\s+MODEL_GUID\s+"([^"]+)"', c_src)
    if not xml_guid or not c_guid:
        raise BuildError("GUID missing in modelDescription.xml or fmi2_cs.c (MODEL_GUID)")
    if xml_guid.group(1) != c_guid.group(1):
        raise BuildError(
            f"GUID mismatch: modelDescription.xml has {xml_guid.group(1)}, fmi2_cs.c has {c_guid.group(1)}"
        )
    if f'modelIdentifier="{MODEL_IDENTIFIER}"' not in xml:
        raise BuildError(f'modelDescription.xml: CoSimulation modelIdentifier must be "{MODEL_IDENTIFIER}"')


def _inputs() -> list[Path]:
    names = (*C_SOURCES, *HEADERS, "modelDescription.xml", "buildDescription.xml")
    paths = [SOURCE_DIR / n for n in names]
    missing = [p.name for p in paths if not p.is_file()]
    if missing:
        raise BuildError(f"missing source files in {SOURCE_DIR}: {', '.join(missing)}")
    return paths


def _digest(paths: list[Path], compiler_version: str) -> str:
    h = hashlib.sha256()
    for p in [*paths, Path(__file__).resolve()]:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    h.update(compiler_version.encode())
    h.update(" ".join(CFLAGS).encode())
    return h.hexdigest()


def _add(zf: zipfile.ZipFile, arcname: str, data: bytes, mode: int = 0o644) -> None:
    info = zipfile.ZipInfo(arcname, date_time=ZIP_DATE)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = (0o100000 | mode) << 16
    zf.writestr(info, data)


def build(force: bool = False, quiet: bool = False, out_dir: Path | None = None) -> Path:
    """Build the FMU if its inputs changed and return its path.

    Args:
        force: rebuild even when the stored digest matches.
        quiet: print nothing on success.
        out_dir: where ``human_motion.fmu`` goes (default ``fmus/build/``).

    Raises:
        BuildError: gcc missing, inconsistent sources or a failed compile.
    """
    platform, ext, include = _fmpy_platform()
    cc, cc_version = _compiler()
    _check_guid()
    paths = _inputs()
    digest = _digest(paths, cc_version)
    build_dir = BUILD_DIR if out_dir is None else Path(out_dir)
    fmu = build_dir / FMU_PATH.name
    build_dir.mkdir(parents=True, exist_ok=True)
    stamp = build_dir / f"{MODEL_IDENTIFIER}.sha256"
    with open(build_dir / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not force and fmu.is_file() and stamp.is_file() and stamp.read_text().strip() == digest:
            # Newer mtimes on unchanged sources (a fresh checkout): refresh the
            # FMU's so that make stops asking again.
            os.utime(fmu)
            if not quiet:
                print(f"{_shown(fmu)} is up to date")
            return fmu
        with tempfile.TemporaryDirectory(dir=build_dir) as tmp:
            lib = Path(tmp) / f"{MODEL_IDENTIFIER}{ext}"
            cmd = [cc, *CFLAGS, f"-I{include}", f"-I{SOURCE_DIR}", "-o", str(lib)]
            cmd += [str(SOURCE_DIR / s) for s in C_SOURCES] + ["-lm"]
            res = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if res.returncode != 0 or res.stderr.strip():
                sys.stderr.write(res.stderr)
                if res.returncode != 0:
                    raise BuildError(f"{Path(cc).name} failed to compile {_shown(SOURCE_DIR)}")
            tmp_fmu = Path(tmp) / fmu.name
            with zipfile.ZipFile(tmp_fmu, "w") as zf:
                _add(zf, "modelDescription.xml", (SOURCE_DIR / "modelDescription.xml").read_bytes())
                _add(zf, f"binaries/{platform}/{MODEL_IDENTIFIER}{ext}", lib.read_bytes(), 0o755)
                for p in sorted(paths, key=lambda q: q.name):
                    if p.name != "modelDescription.xml":
                        _add(zf, f"sources/{p.name}", p.read_bytes())
            os.replace(tmp_fmu, fmu)
        stamp.write_text(digest + "\n")
    if not quiet:
        print(f"built {_shown(fmu)} ({platform}, {Path(cc).name})")
    return fmu


def _shown(path: Path) -> str:
    """``path`` relative to the checkout where it lies inside it, else absolute."""
    try:
        return str(path.resolve().relative_to(HERE.parent))
    except ValueError:
        return str(path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Build fmus/build/human_motion.fmu")
    parser.add_argument("--force", action="store_true", help="rebuild even if up to date")
    parser.add_argument("--quiet", action="store_true", help="print nothing on success")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default fmus/build/)")
    args = parser.parse_args(argv)
    try:
        build(force=args.force, quiet=args.quiet, out_dir=args.out)
    except BuildError as exc:
        print(f"fmus/build.py: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
