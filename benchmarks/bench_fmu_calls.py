"""Cost of the raw FMI calls of Co-Simulation FMUs, compared in one run.

Times, through ctypes with fixed argtypes (no fmpy wrapper in the loop), for each FMU given:

* ``doStep``: ``fmi2DoStep`` of one communication step,
* ``set+get``: ``fmi2SetReal`` of every input, then ``fmi2GetReal`` of every output
  (the outputs are evaluated),
* ``get again``: ``fmi2GetReal`` of every output once more, nothing changed in between,
* ``master step``: a controller's calls in one step of gibcosim's master (Gauss–Seidel,
  plant read first): set its inputs, get its outputs for the transfers, get them again
  for the recorder, doStep,
* ``unit api``: with ``--unit``, the per-step cost through gibcosim's ``FmuUnit`` as
  ``bench_controllers.py`` measures its "compiled" column (set, get, do_step; best of
  two fresh units per round).

Rounds are interleaved over FMUs and loops, so a burst of load from other processes hits
all of them alike; each row gives the median and the range over the rounds, in µs per
call, and the ratio of medians to the first FMU's (with ``--pairs``: the FMUs are
baseline/candidate pairs, each candidate compared with its baseline). Inputs follow the decaying sequence of
``bench_controllers.py`` (by variable name; others zero), so a controller's state moves.

Run:  python benchmarks/bench_fmu_calls.py A.fmu [B.fmu ...] [--steps 300] [--rounds 7]
      python benchmarks/bench_fmu_calls.py --pairs OLD1.fmu NEW1.fmu OLD2.fmu NEW2.fmu
e.g. the same controllers and plants built with two wrapper versions.
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import fmpy
import numpy as np
from fmpy.fmi2 import FMU2Slave

from bench_controllers import inputs_sequence, per_step_us
from gibcosim.fmi.cosimulation import FmuUnit

LOOPS = ("doStep", "set+get", "get again", "master step")


class RawFmu:
    """One initialized instance of a Co-Simulation FMU and its raw ctypes calls."""

    def __init__(self, fmu: Path, unzip: Path, h: float, steps: int) -> None:
        md = fmpy.read_model_description(str(fmu))
        fmpy.extract(str(fmu), unzipdir=str(unzip))
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=str(unzip),
                               modelIdentifier=md.coSimulation.modelIdentifier,
                               instanceName=fmu.stem)
        self.slave.instantiate()
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()
        dll = self.slave.dll
        self.comp = ctypes.c_void_p(self.slave.component)
        self.do_step = dll.fmi2DoStep
        self.do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
        self.do_step.restype = ctypes.c_int
        self.get_real, self.set_real = dll.fmi2GetReal, dll.fmi2SetReal
        for f in (self.get_real, self.set_real):
            f.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint), ctypes.c_size_t,
                          ctypes.POINTER(ctypes.c_double)]
            f.restype = ctypes.c_int
        ins = [v for v in md.modelVariables if v.causality == "input"]
        outs = [v for v in md.modelVariables if v.causality == "output"]
        self.n_in, self.n_out = len(ins), len(outs)
        self.in_vr = (ctypes.c_uint * max(1, self.n_in))(*[v.valueReference for v in ins])
        self.out_vr = (ctypes.c_uint * max(1, self.n_out))(*[v.valueReference for v in outs])
        self.out_val = (ctypes.c_double * max(1, self.n_out))()
        seq = inputs_sequence([v.name for v in ins], steps)
        self.in_rows = [(ctypes.c_double * max(1, self.n_in))(*row) for row in seq]
        self.h = h
        self.k = 0  # steps taken: time must keep advancing across loops and rounds

    def loops(self) -> dict[str, Callable[[int], None]]:
        """The timed loops, each making ``n`` iterations."""
        comp, h, rows = self.comp, self.h, self.in_rows

        def do_step(n: int) -> None:
            k = self.k
            for j in range(k, k + n):
                self.do_step(comp, j * h, h, 1)
            self.k = k + n

        def set_get(n: int) -> None:
            for j in range(n):
                self.set_real(comp, self.in_vr, self.n_in, rows[j % len(rows)])
                self.get_real(comp, self.out_vr, self.n_out, self.out_val)

        def get_again(n: int) -> None:
            for _ in range(n):
                self.get_real(comp, self.out_vr, self.n_out, self.out_val)

        def master_step(n: int) -> None:
            k = self.k
            for j in range(k, k + n):
                self.set_real(comp, self.in_vr, self.n_in, rows[j % len(rows)])
                self.get_real(comp, self.out_vr, self.n_out, self.out_val)
                self.get_real(comp, self.out_vr, self.n_out, self.out_val)
                self.do_step(comp, j * h, h, 1)
            self.k = k + n

        return dict(zip(LOOPS, (do_step, set_get, get_again, master_step)))

    def close(self) -> None:
        """Check the raw loops left the instance healthy (they ignore statuses), free it."""
        status = self.do_step(self.comp, self.k * self.h, self.h, 1)
        if status != 0 or not np.isfinite(np.array(self.out_val[:self.n_out])).all():
            raise RuntimeError(f"{self.slave.instanceName}: fmi2DoStep returned {status} "
                               "or outputs are not finite after the benchmark")
        self.slave.terminate()
        self.slave.freeInstance()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fmus", nargs="+", type=Path)
    ap.add_argument("--steps", type=int, default=300, help="calls per loop and round")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--h", type=float, default=0.1, help="communication step (s)")
    ap.add_argument("--unit", action="store_true", help="also time the FmuUnit path")
    ap.add_argument("--pairs", action="store_true",
                    help="FMUs are (baseline, candidate) pairs: ratios within each pair")
    args = ap.parse_args()
    if args.pairs and len(args.fmus) % 2:
        ap.error("--pairs needs an even number of FMUs")
    with tempfile.TemporaryDirectory() as tmp:
        fmus = [RawFmu(p, Path(tmp) / str(i), args.h, args.steps) for i, p in enumerate(args.fmus)]
        loops = LOOPS + (("unit api",) if args.unit else ())
        times = {(i, name): [] for i in range(len(fmus)) for name in loops}
        for _ in range(args.rounds):
            for name in LOOPS:
                for i, f in enumerate(fmus):
                    fn = f.loops()[name]
                    t0 = time.perf_counter()
                    fn(args.steps)
                    times[i, name].append((time.perf_counter() - t0) / args.steps * 1e6)
            for i, path in enumerate(args.fmus if args.unit else ()):
                times[i, "unit api"].append(
                    per_step_us(lambda: FmuUnit(path.stem, path), args.steps, 2))
        for f in fmus:
            f.close()
    print(f"{args.steps} calls x {args.rounds} rounds; µs per call: median [min–max]; "
          f"ratio = median / {'its baseline' if args.pairs else 'first FMU'}'s")
    print(f"{'fmu':<40}{'loop':<13}{'median':>9}{'range':>20}{'ratio':>8}")
    for name in loops:
        for i, path in enumerate(args.fmus):
            t = times[i, name]
            med = statistics.median(t)
            base = statistics.median(times[(i - i % 2) if args.pairs else 0, name])
            print(f"{path.name[:39]:<40}{name:<13}{med:>9.2f}"
                  f"{f'[{min(t):.2f}–{max(t):.2f}]':>20}{med / base:>8.2f}")


if __name__ == "__main__":
    main()
