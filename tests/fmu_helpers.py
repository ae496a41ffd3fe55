"""Helpers for tests that drive our FMUs through fmpy's raw FMI 2.0 classes."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import fmpy
import pytest
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)


class Logged:
    """FMI 2.0 callbacks that record the FMU's log messages."""

    def __init__(self) -> None:
        self.messages: list[tuple[int, str]] = []

        def log(env, instance, status, category, message):  # noqa: ANN001
            self.messages.append((status, message.decode()))

        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(log)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)

    def last(self) -> str:
        """The most recent message ('' if none)."""
        return self.messages[-1][1] if self.messages else ""


def extract_all(fmus: Mapping[str, Path], factory: pytest.TempPathFactory) -> dict:
    """Model name -> (model description, extraction directory)."""
    out = {}
    for name, path in fmus.items():
        target = factory.mktemp(name)
        fmpy.extract(str(path), unzipdir=str(target))
        out[name] = (fmpy.read_model_description(str(path)), str(target))
    return out
