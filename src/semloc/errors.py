"""The root of semloc's error hierarchy (no semloc imports).

Every error semloc raises for a bad input or a failed operation derives from
:class:`SemlocError`, through one error type per layer:

=======================  ==============================================  =========================
layer                    error type                                      raised for
=======================  ==============================================  =========================
``semloc.core``          :class:`semloc.core.CoreError`                  maps, events, parameters, probabilities
``semloc.perception``    :class:`semloc.perception.PerceptionError`      model files, vocabularies, detector backends
``semloc.drivers``       :class:`semloc.drivers.DriverError`             devices, recordings
``semloc.pipeline``      :class:`semloc.pipeline.PipelineError`          inputs the pipeline refuses
``semloc.bridge``        :class:`semloc.bridge.BridgeError`              Zenoh sessions, wire messages
=======================  ==============================================  =========================

``str(error)`` is one line that names the offending input (file, line, entry,
field or byte offset), so a command can print it as it is and exit non-zero
(``semloc.cli`` does: exit code 2 for a bad input, never a traceback).
The layer errors keep the built-in base classes they always had
(``ValueError`` for bad values, ``RuntimeError`` for devices), so existing
``except ValueError`` code keeps working.
"""
from __future__ import annotations


class SemlocError(Exception):
    """A bad input or a failed operation; the message is one line naming it.

    ``str()`` keeps it one line even when it quotes an input with line breaks
    (a YAML key ``"\n"``, a name with a newline): runs of whitespace become one space."""

    def __str__(self) -> str:
        text = super().__str__()
        return " ".join(text.split()) if ("\n" in text or "\r" in text) else text


__all__ = ["SemlocError"]
