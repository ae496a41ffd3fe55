"""The vessel FMU under libcosim (an independent FMI 2.0 master) matches fmpy."""

from __future__ import annotations

from pathlib import Path

import fmpy
import numpy as np
import pytest

libcosimpy = pytest.importorskip("libcosimpy")

from libcosimpy.CosimEnums import CosimExecutionState  # noqa: E402
from libcosimpy.CosimExecution import CosimExecution  # noqa: E402
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402
from libcosimpy.CosimSlave import CosimLocalSlave  # noqa: E402

STATES = ["x", "y", "psi", "u", "v", "r"]
START = {"x0": 10.0, "y0": 10.0, "psi0": np.deg2rad(10.0), "tau_X": -5e4, "tau_Y": 3e4,
         "tau_N": -2e6, "Delta_X": 1000.0, "Delta_Y": 2000.0, "Delta_N": 1500.0}
DT, STEPS = 0.1, 500


def test_vessel_under_libcosim_matches_fmpy(built_fmus: dict[str, Path]) -> None:
    log_output_level(CosimLogLevel.WARNING)  # libcosimpy logs at debug level by default
    path = built_fmus["vessel"]
    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    out_vr = [vr[s] for s in STATES]

    execution = CosimExecution.from_step_size(step_size=round(DT * 1e9))
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(path),
                                                      instance_name="vessel"))
    for name, value in START.items():
        execution.real_initial_value(index, vr[name], float(value))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    cosim = []
    for _ in range(STEPS):
        assert execution.step()
        cosim.append(observer.last_real_values(index, out_vr))
    assert execution.status().state != CosimExecutionState.ERROR.value

    res = fmpy.simulate_fmu(str(path), stop_time=STEPS * DT, output_interval=DT,
                            start_values=START, output=STATES)
    ref = np.array([[row[s] for s in STATES] for row in res[1:]])
    np.testing.assert_allclose(np.array(cosim), ref, rtol=1e-12, atol=1e-12)
