"""Loading an FMU reads only what it runs: the model description, this platform's
binaries, resources (CRC-checked before any native code loads), never ``sources/``."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from gibcosim.errors import InvalidInputError
from gibcosim.fmi.cosimulation import FmuUnit


def _stored_copy(fmu: Path, out: Path, damaged: str | None = None) -> Path:
    """``fmu`` rewritten uncompressed, one byte of the entry ``damaged`` flipped (its CRC then fails)."""
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as zout:
        for info in zin.infolist():
            zout.writestr(info.filename, zin.read(info.filename))
        payload = zin.read(damaged) if damaged else b""
    if damaged:
        raw = bytearray(out.read_bytes())
        at = raw.find(payload[:4096]) + len(payload) // 2  # the stored data of that entry
        raw[at] ^= 0xFF
        out.write_bytes(bytes(raw))
    return out


def test_damaged_source_file_does_not_matter(built_fmus: dict, tmp_path: Path) -> None:
    fmu = _stored_copy(built_fmus["constant_disturbance"], tmp_path / "d.fmu", "sources/model_cg.c")
    with zipfile.ZipFile(fmu) as zf, pytest.raises(zipfile.BadZipFile):
        zf.read("sources/model_cg.c")  # the archive really is damaged there
    unit = FmuUnit("disturbance", fmu)
    unit.setup(0.0, None)
    try:
        extracted = {str(p.relative_to(unit._tmpdir)) for p in Path(unit._tmpdir).rglob("*") if p.is_file()}
        assert "modelDescription.xml" in extracted
        assert any(name.startswith("binaries/") for name in extracted)
        assert not any(name.startswith("sources/") for name in extracted)
        unit.enter_initialization()
        unit.exit_initialization()
        unit.do_step(0.0, 0.1)
        outputs = np.array([v.vr for v in unit.variables() if v.name.startswith("Delta_")])
        assert np.all(np.isfinite(unit.get(outputs)))
    finally:
        unit.terminate()


def test_damaged_binary_is_refused_before_loading(built_fmus: dict, tmp_path: Path) -> None:
    binary = next(n for n in zipfile.ZipFile(built_fmus["constant_disturbance"]).namelist()
                  if n.startswith("binaries/linux64/") and n.endswith(".so"))
    fmu = _stored_copy(built_fmus["constant_disturbance"], tmp_path / "b.fmu", binary)
    with pytest.raises(InvalidInputError, match=f"bad CRC in '{binary}'"):
        FmuUnit("disturbance", fmu)
