"""The experiment boundary: what a robot and its software exchange, and nothing of a simulator.

Imported by the simulator, identification and control alike; it imports none of them.

* signals: :class:`Reference`, :class:`Measurement`, :class:`EncoderConversion`;
* protocol: :class:`Controller`, :class:`Experiment`, :class:`Rig`, :class:`Event`, reference sources;
* compiled_law: :class:`CompiledLaw`, a controller's law for a rig's compiled loop;
* recording: :class:`Recording` (one file, checksummed), :class:`MarkerStream`, :class:`MarkerSpec`.
"""

from obr_pin.experiment.compiled_law import CompiledLaw
from obr_pin.experiment.protocol import (
    Controller,
    Event,
    Experiment,
    HeldReference,
    ReferenceSource,
    ReferenceTable,
    Rig,
    reference_at,
)
from obr_pin.experiment.recording import MarkerSpec, MarkerStream, Recording
from obr_pin.experiment.signals import AXES, DESIGN_COUNTS_PER_REVOLUTION, EncoderConversion, Measurement, Reference

__all__ = [
    "AXES",
    "DESIGN_COUNTS_PER_REVOLUTION",
    "CompiledLaw",
    "Controller",
    "EncoderConversion",
    "Event",
    "Experiment",
    "HeldReference",
    "MarkerSpec",
    "MarkerStream",
    "Measurement",
    "Recording",
    "Reference",
    "ReferenceSource",
    "ReferenceTable",
    "Rig",
    "reference_at",
]
