"""Exported controller FMUs under libcosim (an independent FMI 2.0 master).

libcosimpy runs the vessel and disturbance FMUs with the exported controller FMU; the
reference is gibcosim's own run of the same scenario with ``algorithm: libcosim``
(docs/scenario_format.md, "The three algorithms"), once with the exported FMU and once
with the native controller. Every real input, output and local variable of every unit
(what ``record: ["*.*"]`` records) must agree within 1e-9 relative on every step; the
same comparison with ``jacobi`` or ``gauss_seidel`` fails, so it discriminates the
semantics.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

libcosimpy = pytest.importorskip("libcosimpy")

from libcosimpy.CosimEnums import (CosimExecutionState, CosimVariableCausality,  # noqa: E402
                                   CosimVariableType)
from libcosimpy.CosimExecution import CosimExecution  # noqa: E402
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402
from libcosimpy.CosimSlave import CosimLocalSlave  # noqa: E402

from controller_fmu_helpers import SCENARIOS, max_relative_difference, run_columns, scenario_variant  # noqa: E402
from gibcosim.app.export import export_scenario_unit  # noqa: E402
from gibcosim.scenario.loader import load_scenario  # noqa: E402

STEPS = 600  # 60 s of the 0.1 s scenarios: past the transient, where the laws differ most
#: What libcosimpy observes: the causalities ``record: ["*.*"]`` records in gibcosim.
OBSERVED = (CosimVariableCausality.INPUT.value, CosimVariableCausality.OUTPUT.value,
            CosimVariableCausality.LOCAL.value)
PAPER = [
    pytest.param("constant_disturbance", id="pid"),
    pytest.param("nn_constant_disturbance", id="nn", marks=pytest.mark.slow),
    pytest.param("fnn_constant_disturbance_warm", id="fnn-warm", marks=pytest.mark.slow),
]


def _libcosim_run(scenario: Path, controller_fmu: Path) -> dict[str, np.ndarray]:
    """The scenario with the exported controller, run by libcosimpy for :data:`STEPS` steps.

    Returns every observed real variable as ``unit.variable`` (one value per step, after
    the step: libcosim has no observation of the initial state) and ``time``.
    """
    log_output_level(CosimLogLevel.WARNING)
    scen = load_scenario(scenario)
    try:
        paths = {n: (s.fmu if s.fmu is not None else controller_fmu) for n, s in scen.spec.units.items()}
        starts = {n: dict(scen.start_values.get(n, {})) for n in scen.spec.units}
        conns = [(c.src, c.src_var, c.dst, c.dst_var) for c in scen.connections]
        step = scen.spec.step
    finally:
        scen.close()
    execution = CosimExecution.from_step_size(step_size=round(step * 1e9))
    index, refs, observed = {}, {}, {}
    for name, path in paths.items():
        index[name] = execution.add_local_slave(CosimLocalSlave(fmu_path=str(path), instance_name=name))
        variables = execution.slave_variables(index[name])
        refs[name] = {v.name.decode(): v.reference for v in variables}
        observed[name] = [v.name.decode() for v in variables
                          if v.type == CosimVariableType.REAL.value and v.causality in OBSERVED]
    for name, values in starts.items():
        for key, value in values.items():
            assert execution.real_initial_value(index[name], refs[name][key], float(value))
    for src, sv, dst, dv in conns:
        # returns the C status: 0 is success
        assert execution.connect_real_variables(index[src], refs[src][sv], index[dst], refs[dst][dv]) == 0
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    rows: dict[str, list[float]] = {"time": []}
    rows.update({f"{n}.{v}": [] for n, names in observed.items() for v in names})
    for _ in range(STEPS):
        assert execution.step()
        rows["time"].append(execution.status().current_time * 1e-9)
        for name, names in observed.items():
            values = observer.last_real_values(index[name], [refs[name][v] for v in names])
            for v, value in zip(names, values):
                rows[f"{name}.{v}"].append(value)
    assert execution.status().state != CosimExecutionState.ERROR.value
    return {k: np.array(v) for k, v in rows.items()}


def _gibcosim_run(scenario: Path, work: Path, label: str, algorithm: str,
                  replace: dict[str, dict]) -> dict[str, np.ndarray]:
    """gibcosim's run of the scenario for :data:`STEPS` steps, every variable recorded."""
    variant = scenario_variant(scenario, work / f"{label}.yaml", replace)
    doc = yaml.safe_load(variant.read_text())
    doc["algorithm"] = algorithm
    doc["time"]["stop"] = doc["time"]["start"] + STEPS * doc["time"]["step"]
    doc["record"] = ["*.*"]
    variant.write_text(yaml.safe_dump(doc, sort_keys=False))
    columns = run_columns(variant, work / label)
    assert len(columns["time"]) == STEPS + 1  # row 0 is the initial state
    return columns


def _compare(ours: dict[str, np.ndarray], cosim: dict[str, np.ndarray]) -> dict[str, float]:
    """Max relative difference per signal of the rows after each step (row 0: initial state)."""
    return max_relative_difference({k: v[1:] for k, v in ours.items()}, cosim)


@pytest.mark.parametrize("scenario", PAPER)
def test_libcosimpy_matches_algorithm_libcosim(scenario: str, tmp_path: Path, built_fmus: dict) -> None:
    """vessel + disturbance + the exported controller (PID, NN, FNN with its warm start) under
    libcosimpy agree with gibcosim's ``algorithm: libcosim`` run of the scenario, with the
    exported FMU and with the native controller, within 1e-9 relative on every signal."""
    path = SCENARIOS / f"{scenario}.yaml"
    fmu = export_scenario_unit(path, "controller", tmp_path / "controller.fmu")
    cosim = _libcosim_run(path, fmu)
    runs = {"exported": _gibcosim_run(path, tmp_path, "exported", "libcosim", {"controller": {"fmu": str(fmu)}}),
            "native": _gibcosim_run(path, tmp_path, "native", "libcosim", {})}
    for label, ours in runs.items():
        # every variable gibcosim records is observed under libcosim, and the other way round
        # (the FMU's `sample_period` is a parameter, recorded by neither)
        assert ours.keys() == cosim.keys(), (label, sorted(ours.keys() ^ cosim.keys()))
        errors = _compare(ours, cosim)
        assert max(errors.values()) < 1e-9, (label, {k: e for k, e in errors.items() if e >= 1e-9})
    x = runs["native"]["vessel.x"]
    assert abs(x[-1]) < abs(x[0]) - 1.0  # the loop closed: the vessel moved towards the set-point


def test_other_algorithms_differ_from_libcosimpy(tmp_path: Path, built_fmus: dict) -> None:
    """The comparison discriminates: ``jacobi`` and ``gauss_seidel`` on the same files differ
    from libcosimpy measurably (libcosim observes before the transfers, so the controller's
    inputs and feedthrough outputs lag one step behind what the other two record)."""
    path = SCENARIOS / "constant_disturbance.yaml"
    fmu = export_scenario_unit(path, "controller", tmp_path / "controller.fmu")
    cosim = _libcosim_run(path, fmu)
    for algorithm in ("jacobi", "gauss_seidel"):
        ours = _gibcosim_run(path, tmp_path, algorithm, algorithm, {"controller": {"fmu": str(fmu)}})
        errors = _compare(ours, cosim)
        assert max(errors.values()) > 1e-6, (algorithm, errors)
