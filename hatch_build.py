"""Install hook: compile obr-pin's native shim (``obr_pin/closed_loop/_shim``) into the package.

An editable install builds it in the source tree (skipped when up to date); a wheel carries it
(and is tagged for the platform). Without a C++ compiler or the headers the install goes on and
the library runs its numba-and-binding form (the same numbers, slower): the reason is printed, and
``OBR_PIN_REQUIRE_NATIVE=1`` makes it an install error instead (CI sets it).
"""

from __future__ import annotations

import importlib.util
import os
import sys
import sysconfig
import tempfile
from pathlib import Path
from typing import Any

from hatchling.builders.hooks.plugin.interface import BuildHookInterface

_BUILDER = Path(__file__).resolve().parent / "obr_pin" / "closed_loop" / "_shim" / "build.py"
_IN_PACKAGE = "obr_pin/closed_loop/_shim/libobr_shim.so"


class NativeShimHook(BuildHookInterface):  # type: ignore[type-arg]
    PLUGIN_NAME = "custom"

    def initialize(self, version: str, build_data: dict[str, Any]) -> None:
        if self.target_name != "wheel":
            return
        spec = importlib.util.spec_from_file_location("obr_pin_shim_build", _BUILDER)
        assert spec is not None and spec.loader is not None
        builder = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(builder)
        if version == "editable":
            output = None  # next to the source, where the editable package imports it from
        else:
            self._work = tempfile.TemporaryDirectory()
            output = Path(self._work.name) / builder.LIBRARY_NAME
        try:
            built = builder.build(output)
        except builder.BuildError as error:
            if os.environ.get("OBR_PIN_REQUIRE_NATIVE") == "1":
                raise
            print(f"obr-pin: the native shim was not built, the library runs without it: {error}", file=sys.stderr)
            return
        if version != "editable":
            build_data["force_include"][str(built)] = _IN_PACKAGE
        build_data["pure_python"] = False
        # the library uses no CPython ABI: any Python 3 on this platform
        build_data["tag"] = f"py3-none-{sysconfig.get_platform().replace('-', '_').replace('.', '_')}"
