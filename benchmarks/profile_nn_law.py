"""Cost of the NN law's C alone (no FMU wrapper, no Python copies).

Builds the step-map model of the NN backstepping unit of
``scenarios/nn_constant_disturbance.yaml`` as the exporter does, generates its C with
CasADi, compiles it with the kernel ``gibcosim/control/laws/kron_kernel.c`` under three
flag sets and times, per call (best of 5 × 200 calls, through ctypes, ~0.3 µs of which
is the call itself):

- ``out``: the output map the FMU calls (generated code calling the kernel's output
  pass);
- ``prep``: the generated CasADi part of the FMU's update (core, factors P and Q,
  σ-modification, anti-windup flags) alone;
- ``update``: the FMU's discrete update ``gibcosim_lr_update`` on the low-rank state, in
  place, given the step's outputs (prep, then the buffer update; every R-th call folds
  the buffer into the base, so the time is the amortised one);
- ``update via CasADi``: the same step as CasADi generates it from ``step`` (output pass
  again, the whole state copied into a work vector and out: what ``update_symbol`` and
  ``update_in_place`` avoid).

Compare with ``bench_controllers.py`` (the whole compiled FMU step). Run from the
repository root: ``python benchmarks/profile_nn_law.py``.
"""

from __future__ import annotations

import ctypes
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from gibcosim.control.laws.nn import PREP_SYMBOL, nn_model
from gibcosim.scenario.loader import load_scenario

FLAGS = {"-O2": ["-O2"],
         "-O3 reassociate": ["-O3", "-fassociative-math", "-fno-signed-zeros", "-fno-trapping-math"],
         "+ -march=native": ["-O3", "-march=native", "-fassociative-math", "-fno-signed-zeros",
                             "-fno-trapping-math"]}
PTRS = ctypes.c_void_p * 16


def _timer(fn: ctypes._CFuncPtr, args: list[np.ndarray], result: np.ndarray, n_w: int):
    """A zero-argument callable running ``fn(args) -> result`` with fixed buffers."""
    arg = PTRS(*[a.ctypes.data for a in args])
    res = PTRS(result.ctypes.data)
    iw = (ctypes.c_longlong * 64)()
    w = np.zeros(n_w)
    fn.restype = ctypes.c_int

    def call() -> None:
        if fn(arg, res, iw, w.ctypes.data_as(ctypes.c_void_p), 0):
            raise RuntimeError("evaluation failed")
    return call


def _best_us(call, calls: int) -> float:
    call()
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(calls):
            call()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best * 1e6


def main(calls: int = 192) -> None:
    scen = load_scenario("scenarios/nn_constant_disturbance.yaml")
    unit = scen.units["controller"]
    model = nn_model(unit, "nn_profile", 0.1)
    functions = model.functions([ca.MX.sym("sample_period")])
    rng = np.random.default_rng(0)
    nd = len(model.discrete_states)
    p = np.concatenate([[0.1], [v.value for v in model.parameters]])
    d = np.asarray(model.start_fn(p[1:])).ravel()
    u = np.array([5, 5, 0.05, -0.1, 0, 0, 0, 0, 0]) + rng.uniform(-1, 1, 9) * 0.1
    x, xi, delta = np.zeros(1), np.zeros(1), np.array([0.1])
    n_w = max(f.sz_w() for f in functions.values()) + 16
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("model_cg.c", {"with_header": True})
        for f in functions.values():
            cg.add(f)
        cg.generate(tmp + "/")
        for name, text in model.extra_sources.items():
            (Path(tmp) / name).write_text(text)
        for label, flags in FLAGS.items():
            so = Path(tmp) / f"law_{len(flags)}.so"
            subprocess.run(["gcc", *flags, "-std=c99", "-fPIC", "-shared", "-I.", "-o", so.name,
                            "model_cg.c", "kron_kernel.c", "-lm"], check=True, cwd=tmp)
            lib = ctypes.CDLL(str(so))
            y = np.zeros(len(model.outputs))
            _timer(lib.nn_profile_out, [x, d, u, p], y, n_w)()
            d_next = np.zeros(nd)
            d_work = d.copy()  # the in-place update's state
            r = np.zeros(model.extra_maps[PREP_SYMBOL].numel_out())
            rows = {"out": _timer(lib.nn_profile_out, [x, d, u, p], y, n_w),
                    "prep": _timer(getattr(lib, PREP_SYMBOL), [x, d, u, p, xi, delta, y], r, n_w),
                    "update": _timer(getattr(lib, model.update_symbol),
                                     [x, d_work, u, p, xi, delta, y], d_work, n_w),
                    "update via CasADi": _timer(lib.nn_profile_update,
                                                [x, d, u, p, xi, delta], d_next, n_w)}
            for row, call in rows.items():
                print(f"{row:18s} {label:18s} {_best_us(call, calls):8.1f} µs")


if __name__ == "__main__":
    main()
