"""Pinocchio called from compiled code: the native shim's library and its compiled calls.

The closed-loop kernels need Pinocchio once or twice a state (``computeJointJacobians``,
``crba``, RNEA, ``constraintDynamics``). Through the Python binding each call comes back to the
interpreter between the compiled steps; the shim (``_shim/shim.cpp``, compiled at install by
``_shim/build.py``) exposes the same Pinocchio algorithms behind a C ABI, on a model it rebuilds
from plain arrays (:class:`~obr_pin.closed_loop.native_model.NativeModel`), so a numba loop calls
them directly (``numba.types.ExternalFunction``: the symbols are bound by name, so the kernels stay
in numba's cache).

This module loads the library once (:func:`library`; also into LLVM's symbol table for the numba
externals) and holds the compiled wrappers of the algorithms. Where the library is missing (no
compiler at install), of another ABI, or disabled (``OBR_PIN_NATIVE=0``, ``false``, ``off``,
``no``), :func:`available` is False and :func:`unavailable_reason` says why: callers run their
numba-and-binding form, which gives the same numbers (``tests/test_native.py``).
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path
from typing import Any

import llvmlite.binding as llvm
import numba
import numpy as np
import numpy.typing as npt
from numba import types

__all__ = ["ABI", "LIBRARY", "SWITCH", "available", "library", "unavailable_reason"]

FloatArray = npt.NDArray[np.float64]

LIBRARY = Path(__file__).resolve().parent / "_shim" / "libobr_shim.so"
#: The shim's ABI version this module speaks (``obr_shim_abi()`` in shim.cpp).
ABI = 6
#: Set to ``0`` (or ``false``, ``off``, ``no``) to run the numba-and-binding form even where the
#: library is built.
SWITCH = "OBR_PIN_NATIVE"
_OFF = ("0", "false", "off", "no")
_BUILD = "python -m obr_pin.closed_loop._shim.build"

_library: ctypes.CDLL | None = None
_reason: str | None = None


def _load() -> ctypes.CDLL | None:
    """The shim, loaded once (also into LLVM's symbol table, for the numba externals), or None."""
    global _library, _reason
    if _switched_off():  # read at every call: a process may switch it
        return None
    if _library is not None or _reason is not None:
        return _library
    if not LIBRARY.is_file():
        _reason = f"{LIBRARY.name} was not built (no C++ compiler at install?); build it: {_BUILD}"
        return None
    try:
        library = ctypes.CDLL(str(LIBRARY))
        version = library.obr_shim_abi()
    except (OSError, AttributeError) as error:
        _reason = f"{LIBRARY} cannot be loaded: {error}"
        return None
    if version != ABI:
        _reason = f"{LIBRARY} speaks ABI {version}, this module {ABI}: rebuild it ({_BUILD})"
        return None
    address, number = ctypes.c_void_p, ctypes.c_int
    library.obr_shim_new.restype = address
    library.obr_shim_new.argtypes = [number] + [address] * 7
    library.obr_shim_free.argtypes = [address]
    library.obr_shim_bind.argtypes = [address] * 5
    library.obr_shim_add_constraint.restype = number
    library.obr_shim_add_constraint.argtypes = [address, number, number, number, address, address]
    library.obr_shim_add_constraint.argtypes += [ctypes.c_double, ctypes.c_double]
    library.obr_shim_init_constraints.restype = number
    library.obr_shim_init_constraints.argtypes = [address, ctypes.c_double, ctypes.c_double, number]
    library.obr_shim_array.restype = address
    library.obr_shim_array.argtypes = [address, number]
    library.obr_shim_constraint_array.restype = address
    library.obr_shim_constraint_array.argtypes = [address, number, number]
    llvm.load_library_permanently(str(LIBRARY))
    _library = library
    return library


def _switched_off() -> bool:
    return os.environ.get(SWITCH, "1").strip().lower() in _OFF


def library() -> ctypes.CDLL | None:
    """The loaded shim (its argument types declared), or None where it is not available."""
    return _load()


def available() -> bool:
    """Whether the native shim is built, loadable and enabled."""
    return _load() is not None


def unavailable_reason() -> str | None:
    """Why the shim is not used (None when it is available)."""
    if _load() is None and _switched_off():
        return f"disabled by {SWITCH}={os.environ.get(SWITCH)}"
    return _reason


# ---------------------------------------------------------------------------- compiled calls
# Pointers pass as machine integers (``array.ctypes.data``): the same registers as a double* on
# the x86-64 and AArch64 C ABIs. These wrappers check nothing (they are for compiled callers, whose
# buffers are built for the model): q, v, a must be C-contiguous float64 arrays of the model's
# sizes and the handle a live NativeModel's. An algorithm that throws in C++ leaves NaN in its
# results (no exception crosses the C ABI).
_intp, _void = types.intp, types.void
_fk: Any = types.ExternalFunction("obr_shim_forward_kinematics", _void(_intp, _intp))
_jacobians: Any = types.ExternalFunction("obr_shim_joint_jacobians", _void(_intp, _intp))
_all_terms: Any = types.ExternalFunction("obr_shim_all_terms", _void(_intp, _intp, _intp))
_rnea: Any = types.ExternalFunction("obr_shim_rnea", _void(_intp, _intp, _intp, _intp))
_crba: Any = types.ExternalFunction("obr_shim_crba", _void(_intp, _intp))
_velocity_terms: Any = types.ExternalFunction("obr_shim_velocity_terms", _void(_intp, _intp, _intp))
_gravity: Any = types.ExternalFunction("obr_shim_gravity", _void(_intp, _intp))
_crba_terms: Any = types.ExternalFunction("obr_shim_crba_terms", types.int32(_intp, _intp, types.int32))
_dynamics: Any = types.ExternalFunction("obr_shim_constraint_dynamics", _void(_intp, _intp, _intp, _intp))
_constraints_jacobian: Any = types.ExternalFunction("obr_shim_constraints_jacobian", _void(_intp))
_jit = numba.njit(cache=True, nogil=True)


@_jit
def forward_kinematics(handle: int, q: FloatArray) -> None:
    """``pinocchio::forwardKinematics(q)`` on the shim's model (placements)."""
    _fk(handle, q.ctypes.data)


@_jit
def joint_jacobians(handle: int, q: FloatArray) -> None:
    """``pinocchio::computeJointJacobians(q)`` (placements and the world joint Jacobian J)."""
    _jacobians(handle, q.ctypes.data)


@_jit
def all_terms(handle: int, q: FloatArray, v: FloatArray) -> None:
    """``pinocchio::computeAllTerms(q, v)``: M (symmetric), nle, g, J, placements, joint velocities and
    accelerations at zero joint acceleration."""
    _all_terms(handle, q.ctypes.data, v.ctypes.data)


@_jit
def rnea(handle: int, q: FloatArray, v: FloatArray, a: FloatArray) -> None:
    """``pinocchio::rnea(q, v, a)`` into the ``tau`` view (the joint velocities into ``velocities``)."""
    _rnea(handle, q.ctypes.data, v.ctypes.data, a.ctypes.data)


@_jit
def velocity_terms(handle: int, q: FloatArray, v: FloatArray) -> None:
    """At q, whose placements the data holds (after :func:`crba`): ``tau`` = nle(q, v) = C v + g (RNEA
    at zero acceleration), ``velocities``, and ``accelerations`` at zero joint acceleration without
    gravity, as ``computeAllTerms`` leaves them."""
    _velocity_terms(handle, q.ctypes.data, v.ctypes.data)


@_jit
def crba(handle: int, q: FloatArray) -> None:
    """``pinocchio::crba(q)``, world convention: placements, J, and M (made symmetric)."""
    _crba(handle, q.ctypes.data)


@_jit
def crba_terms(handle: int, v: FloatArray, with_gravity: bool) -> bool:
    """Right after :func:`crba` at q: what :func:`velocity_terms` (``tau`` = C v + g, ``velocities``,
    ``accelerations``) and, ``with_gravity``, :func:`gravity` leave, from the CRBA's placements,
    world Jacobian and centroidal map in one pass (Newton-Euler in the world frame; shim.cpp).
    False where the model has a joint of more or less than one DOF (nothing done: call those two)."""
    return _crba_terms(handle, v.ctypes.data, 1 if with_gravity else 0) == 0


@_jit
def gravity(handle: int, q: FloatArray) -> None:
    """``pinocchio::computeGeneralizedGravity(q)`` into the ``g`` view."""
    _gravity(handle, q.ctypes.data)


@_jit
def constraint_dynamics(handle: int, q: FloatArray, v: FloatArray, tau: FloatArray) -> None:
    """``pinocchio::constraintDynamics(q, v, tau)`` with the model's constraints and proximal settings
    (accelerations into the ``ddq`` view, the constraint data updated)."""
    _dynamics(handle, q.ctypes.data, v.ctypes.data, tau.ctypes.data)


@_jit
def constraints_jacobian(handle: int) -> None:
    """``pinocchio::getConstraintsJacobian`` at the data's state into the ``constraint_jacobian`` view."""
    _constraints_jacobian(handle)
