"""Compile the native shim (``shim.cpp``) into ``libobr_shim.so`` next to it, or to a given path.

Pinocchio is header-only for this purpose: the headers come with the ``libpinocchio`` wheel (under
``cmeel.prefix/include``, with Boost's from ``cmeel-boost``), Eigen's with ``cmeel-eigen``. The
compile definitions are the ones Pinocchio's CMake export gives its header target (read from
``pinocchioTargets.cmake``; without them boost::variant fails on Pinocchio's joint variants).

Stdlib only: the install hook (``hatch_build.py``) runs this file before the package can be
imported. Run by hand to (re)build an installed package's shim, e.g. after installing a compiler:

    python -m obr_pin.closed_loop._shim.build [--output PATH] [--compiler g++]

The library is optional: without it the closed-loop kernels run their numba form (the same
numbers; see :mod:`obr_pin.closed_loop.native`).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "shim.cpp"
LIBRARY_NAME = "libobr_shim.so"
#: Pinocchio's header target's compile definitions, used when its CMake export cannot be read.
KNOWN_DEFINITIONS = (
    "BOOST_MPL_LIMIT_LIST_SIZE=30",
    "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
    "BOOST_FUSION_INVOKE_MAX_ARITY=12",
)


class BuildError(RuntimeError):
    """The shim could not be built (no compiler, no headers, or a compile error); says which."""


def include_prefix() -> Path:
    """The ``cmeel.prefix/include`` directory that holds Pinocchio's, Boost's and Eigen's headers."""
    for entry in sys.path:
        candidate = Path(entry or ".") / "cmeel.prefix" / "include"
        if (candidate / "pinocchio" / "multibody.hpp").is_file():
            if not (candidate / "eigen3" / "Eigen" / "Core").is_file():
                raise BuildError(f"Eigen's headers are missing under {candidate} (pip install cmeel-eigen)")
            return candidate
    raise BuildError("Pinocchio's headers (the libpinocchio wheel's cmeel.prefix/include) are not on sys.path")


def definitions(prefix: Path) -> tuple[str, ...]:
    """The compile definitions of Pinocchio's header target in its CMake export, else KNOWN_DEFINITIONS."""
    targets = prefix.parent / "lib" / "cmake" / "pinocchio" / "pinocchioTargets.cmake"
    try:
        text = targets.read_text()
    except OSError:
        return KNOWN_DEFINITIONS
    match = re.search(
        r"set_target_properties\(pinocchio::pinocchio_headers PROPERTIES\s+INTERFACE_COMPILE_DEFINITIONS \"([^\"]*)\"",
        text,
    )
    if match is None:
        return KNOWN_DEFINITIONS
    return tuple(d for d in match.group(1).split(";") if d and "$<" not in d)


def command(output: Path, *, compiler: str = "g++") -> list[str]:
    """The compiler's command line for ``output``."""
    prefix = include_prefix()
    return [
        compiler,
        "-O2",
        "-std=c++17",
        "-shared",
        "-fPIC",
        "-fvisibility=hidden",
        "-fvisibility-inlines-hidden",
        "-DNDEBUG",
        *(f"-D{d}" for d in definitions(prefix)),
        f"-I{prefix}",
        f"-I{prefix / 'eigen3'}",
        str(SOURCE),
        "-o",
        str(output),
    ]


def _fingerprint(argv: list[str]) -> str:
    """What the library is built from: the source, this file, Pinocchio's header version and the
    compiler flags (not the include directories: an isolated build puts them somewhere new each time)."""
    digest = hashlib.sha256(SOURCE.read_bytes() + Path(__file__).read_bytes())
    digest.update((include_prefix() / "pinocchio" / "config.hpp").read_bytes())
    digest.update(" ".join(a for a in argv[:-3] if not a.startswith("-I")).encode())
    return digest.hexdigest()


def build(output: Path | None = None, *, compiler: str | None = None, quiet: bool = False, force: bool = False) -> Path:
    """Compile the shim into ``output`` (default: next to the source), written atomically, unless a
    library built from the same source and flags is there already (its fingerprint in
    ``<output>.source``; ``force`` rebuilds).

    Raises:
        BuildError: no C++ compiler, the headers missing, or the compile failed (its output included).
    """
    output = (HERE / LIBRARY_NAME) if output is None else Path(output)
    chosen = compiler or os.environ.get("CXX") or "g++"
    if shutil.which(chosen) is None:
        raise BuildError(f"no C++ compiler {chosen!r} on PATH (set CXX, or install g++)")
    output.parent.mkdir(parents=True, exist_ok=True)
    stamp = output.with_name(output.name + ".source")
    fingerprint = _fingerprint(command(output, compiler=chosen))
    if not force and output.is_file() and stamp.is_file() and stamp.read_text().strip() == fingerprint:
        if not quiet:
            print(f"obr-pin: native shim up to date: {output}", file=sys.stderr, flush=True)
        return output
    with tempfile.TemporaryDirectory(dir=output.parent) as work:
        partial = Path(work) / output.name
        argv = command(partial, compiler=chosen)
        if not quiet:
            print(f"obr-pin: compiling the native shim (about a minute): {output}", file=sys.stderr, flush=True)
        start = time.monotonic()
        done = subprocess.run(argv, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise BuildError(f"compiling {SOURCE.name} failed ({' '.join(argv)}):\n{done.stderr[-4000:]}")
        os.replace(partial, output)
        partial_stamp = Path(work) / stamp.name
        partial_stamp.write_text(fingerprint + "\n")
        os.replace(partial_stamp, stamp)
    if not quiet:
        print(f"obr-pin: native shim built in {time.monotonic() - start:.0f} s", file=sys.stderr, flush=True)
    return output


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--output", type=Path, default=None, help=f"where to write it (default: {HERE / LIBRARY_NAME})")
    parser.add_argument("--compiler", default=None, help="the C++ compiler (default: $CXX or g++)")
    parser.add_argument("--force", action="store_true", help="rebuild even if up to date")
    arguments = parser.parse_args(argv)
    try:
        build(arguments.output, compiler=arguments.compiler, force=arguments.force)
    except BuildError as error:
        print(f"obr-pin: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
