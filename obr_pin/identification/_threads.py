"""One BLAS thread for the estimators (:mod:`obr_pin._threads`, shared with the simulated rig)."""

from obr_pin._threads import single_thread, single_threaded

__all__ = ["single_thread", "single_threaded"]
