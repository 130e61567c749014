"""Capture VTK error messages instead of letting VTK print them."""

from __future__ import annotations

from vtkmodules.util.misc import calldata_type
from vtkmodules.vtkCommonCore import VTK_STRING, vtkCommand, vtkObject


class VtkErrorCapture:
    """Collect the ErrorEvent messages of VTK objects.

    An observer on ``ErrorEvent`` also stops VTK from printing the message to
    its output window, so failures are reported once, as Python exceptions.

    Parameters
    ----------
    *objects : vtkObject
        Objects to observe (typically an algorithm and its executive).
    """

    def __init__(self, *objects: vtkObject) -> None:
        self.messages: list[str] = []

        @calldata_type(VTK_STRING)
        def on_error(_caller: vtkObject, _event: str, message: str) -> None:
            text = " ".join(str(message).split())
            # "ERROR: In file.cxx, line N vtkClass (0x...): what happened"
            self.messages.append(text.split("): ", 1)[-1])

        self._callback = on_error  # keep the callable alive while observed
        for obj in objects:
            obj.AddObserver(vtkCommand.ErrorEvent, on_error)

    def summary(self) -> str:
        """Return the last captured message on one line (or "" if none)."""
        return self.messages[-1] if self.messages else ""
