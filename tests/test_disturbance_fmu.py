"""Disturbance FMUs: Gauss–Markov statistics, determinism, macro-step independence."""

from __future__ import annotations

from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave

B = ["b_X", "b_Y", "b_N"]
DELTA = ["Delta_X", "Delta_Y", "Delta_N"]

# Short time constant so that a short run holds many independent samples.
T, PSI, Q = 5.0, 2.0, 3.0
VAR = PSI**2 * Q * T / 2  # stationary variance Ψ² q T / 2 = 30


@pytest.fixture(scope="module")
def unzipped(built_fmus: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = {}
    for name in ("gauss_markov", "constant_disturbance"):
        target = tmp_path_factory.mktemp(name)
        fmpy.extract(str(built_fmus[name]), unzipdir=str(target))
        out[name] = (fmpy.read_model_description(str(built_fmus[name])), str(target))
    return out


def open_slave(unzipped: dict, name: str, start: dict[str, float]) -> tuple[FMU2Slave, dict]:
    md, directory = unzipped[name]
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=directory,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([vr[k] for k in start], [float(v) for v in start.values()])
    slave.exitInitializationMode()
    return slave, vr


def gm_start(seed: int, noise_step: float = 0.05) -> dict[str, float]:
    start = {"seed": seed, "noise_step": noise_step}
    for ax in "XYN":
        start |= {f"T_{ax}": T, f"Psi_{ax}": PSI, f"q_{ax}": Q}
    return start


def series(unzipped: dict, seed: int, h: float, duration: float,
           noise_step: float = 0.05) -> np.ndarray:
    """b sampled after every macro step h (rows: steps, columns: X, Y, N)."""
    slave, vr = open_slave(unzipped, "gauss_markov", gm_start(seed, noise_step))
    refs = [vr[b] for b in B]
    n = round(duration / h)
    out = np.empty((n, 3))
    for k in range(n):
        slave.doStep(k * h, h)
        out[k] = slave.getReal(refs)
    slave.terminate()
    slave.freeInstance()
    return out


@pytest.mark.parametrize("h, noise_step", [(0.05, 0.05), (0.2, 0.05), (0.5, 0.5)])
def test_stationary_mean_and_variance(unzipped: dict, h: float, noise_step: float) -> None:
    # 4 seeds x 3 channels x 2000 s, first 10 T dropped (b(0) = 0 transient e^-20).
    # Effective independent samples: duration / (2 T) = 198 per run, 2376 pooled, so
    # std(mean) = σ/√2376 = 0.021 σ and std(variance)/variance = √(2/2376) = 0.029 (the
    # variance of an OU sample variance is 2σ⁴·T/duration). Tolerance: 4 standard errors.
    duration, drop = 2000.0, 10 * T
    runs = [series(unzipped, seed, h, duration + drop, noise_step)[round(drop / h):]
            for seed in (1, 2, 3, 4)]
    pooled = np.concatenate([r.ravel() for r in runs])
    n_eff = len(runs) * 3 * duration / (2 * T)
    assert abs(pooled.mean()) <= 4 * np.sqrt(VAR / n_eff)
    assert pooled.var() / VAR == pytest.approx(1.0, abs=4 * np.sqrt(2 / n_eff))
    # Exact discretisation: lag-one correlation at lag h is e^{-h/T} for any noise_step.
    lag = np.mean([np.corrcoef(r[:-1, j], r[1:, j])[0, 1] for r in runs for j in range(3)])
    assert lag == pytest.approx(np.exp(-h / T), abs=0.01)


def test_same_seed_identical_other_seed_different_and_macro_step_independent(
        unzipped: dict) -> None:
    fine = series(unzipped, 7, 0.05, 60.0)
    assert np.array_equal(fine, series(unzipped, 7, 0.05, 60.0))
    assert not np.allclose(fine, series(unzipped, 8, 0.05, 60.0))
    # The noise grid is aligned to absolute time: 0.2 s macro steps see every 4th point.
    coarse = series(unzipped, 7, 0.2, 60.0)
    assert np.array_equal(coarse, fine[3::4])
    # A step that is not a multiple of noise_step holds b from the last grid point.
    odd = series(unzipped, 7, 0.13, 13.0)
    assert np.array_equal(odd[-1], fine[round(13.0 / 0.05) - 1])


def test_rng_is_part_of_the_fmu_state(unzipped: dict) -> None:
    slave, vr = open_slave(unzipped, "gauss_markov", gm_start(11))
    refs = [vr[b] for b in B]
    for k in range(20):
        slave.doStep(k * 0.05, 0.05)
    blob = slave.serializeFMUstate(slave.getFMUstate())

    def steps() -> list[list[float]]:
        rows = []
        for k in range(20, 40):
            slave.doStep(k * 0.05, 0.05)
            rows.append(slave.getReal(refs))
        return rows

    first = steps()
    slave.setFMUstate(slave.deSerializeFMUstate(blob))
    assert steps() == first
    slave.freeInstance()


def test_delta_is_bias_rotated_into_body_frame(unzipped: dict) -> None:
    slave, vr = open_slave(unzipped, "gauss_markov", gm_start(5))
    for k in range(40):
        slave.doStep(k * 0.05, 0.05)
    bx, by, bn = slave.getReal([vr[b] for b in B])
    assert bx != 0.0 and by != 0.0
    for psi in (0.0, 0.7, -2.5, np.pi):
        slave.setReal([vr["psi"]], [psi])  # direct feedthrough: no step needed
        dx, dy, dn = slave.getReal([vr[d] for d in DELTA])
        c, s = np.cos(psi), np.sin(psi)
        assert (dx, dy, dn) == pytest.approx((c * bx + s * by, -s * bx + c * by, bn),
                                             rel=1e-14, abs=1e-12)
    md, _ = unzipped["gauss_markov"]
    deps = {o.variable.name: [d.name for d in o.dependencies] for o in md.outputs}
    assert deps == {"Delta_X": ["psi"], "Delta_Y": ["psi"], "Delta_N": [], "b_X": [],
                    "b_Y": [], "b_N": []}
    slave.freeInstance()


def test_constant_disturbance_body_and_earth_fixed(unzipped: dict) -> None:
    body, vr = open_slave(unzipped, "constant_disturbance", {})
    body.setReal([vr["psi"]], [0.9])
    body.doStep(0.0, 0.1)
    assert body.getReal([vr[d] for d in DELTA]) == [1000.0, 2000.0, 1500.0]  # paper §5
    earth, _ = open_slave(unzipped, "constant_disturbance", {"earth_fixed": 1.0})
    earth.setReal([vr["psi"]], [0.9])
    c, s = np.cos(0.9), np.sin(0.9)
    assert earth.getReal([vr[d] for d in DELTA]) == pytest.approx(
        [c * 1000 + s * 2000, -s * 1000 + c * 2000, 1500.0], rel=1e-14)
    body.freeInstance()
    earth.freeInstance()
