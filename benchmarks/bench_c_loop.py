"""Per-step cost of a compiled controller FMU stepped from C, against the native unit, same run.

``bench_controllers.py`` steps the compiled FMU from Python (the accessors of the Unit API,
or raw ctypes calls); this one compiles a small C driver that ``dlopen``s the FMU's binary
and makes exactly a controller's calls in one step of the compiled master loop
(``fmi2SetReal`` of the inputs, ``fmi2GetReal`` of the outputs for the transfers and again
for the recorder, ``fmi2DoStep``) over the input sequence of ``bench_controllers.py``, best of
``--repeats`` runs of ``--steps`` steps. The native unit is timed in the same process run
through ``bench_controllers.per_step_us``. Needs a C compiler (``cc``).

Run:  python benchmarks/bench_c_loop.py [--steps 2000] [--repeats 3] [KIND ...]
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
from pathlib import Path

import fmpy

from bench_controllers import CONTROLLERS, H, SCENARIOS, inputs_sequence, native_controller, per_step_us
from gibcosim.export.fmu import fmi_headers_dir
from gibcosim.scenario.step_maps import compiled_fmu

DRIVER = r"""
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    va_list ap; (void)e; (void)c;
    va_start(ap, m); fprintf(stderr, "%s [%d]: ", n, s); vfprintf(stderr, m, ap); fputc('\n', stderr); va_end(ap);
}

static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }

#define SYM(T, name) T name = (T)dlsym(lib, #name); if (!name) { fprintf(stderr, "no %s\n", #name); return 2; }

int main(int argc, char **argv) {
    const char *so = argv[1], *guid = argv[2], *res = argv[3];
    int steps = atoi(argv[4]), repeats = atoi(argv[5]), n_in = atoi(argv[6]), n_out = atoi(argv[7]);
    double h = atof(argv[8]), best = 1e300;
    unsigned *in_vr = calloc(n_in + 1, sizeof *in_vr), *out_vr = calloc(n_out + 1, sizeof *out_vr);
    double *seq = calloc((size_t)steps * n_in + 1, sizeof *seq), *y = calloc(n_out + 1, sizeof *y);
    FILE *f = fopen(argv[9], "r");
    for (int i = 0; i < n_in; i++) if (fscanf(f, "%u", &in_vr[i]) != 1) return 2;
    for (int i = 0; i < n_out; i++) if (fscanf(f, "%u", &out_vr[i]) != 1) return 2;
    for (long i = 0; i < (long)steps * n_in; i++) if (fscanf(f, "%lf", &seq[i]) != 1) return 2;
    fclose(f);
    void *lib = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    SYM(fmi2InstantiateTYPE *, fmi2Instantiate) SYM(fmi2SetupExperimentTYPE *, fmi2SetupExperiment)
    SYM(fmi2EnterInitializationModeTYPE *, fmi2EnterInitializationMode)
    SYM(fmi2ExitInitializationModeTYPE *, fmi2ExitInitializationMode) SYM(fmi2SetRealTYPE *, fmi2SetReal)
    SYM(fmi2GetRealTYPE *, fmi2GetReal) SYM(fmi2DoStepTYPE *, fmi2DoStep) SYM(fmi2FreeInstanceTYPE *, fmi2FreeInstance)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    for (int r = 0; r < repeats; r++) {
        fmi2Component c = fmi2Instantiate("bench", fmi2CoSimulation, guid, res, &cb, fmi2False, fmi2False);
        int bad = !c || fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning
                  || fmi2EnterInitializationMode(c) > fmi2Warning || fmi2ExitInitializationMode(c) > fmi2Warning;
        double t0 = now();
        for (int k = 0; k < steps && !bad; k++) {
            bad |= fmi2SetReal(c, in_vr, n_in, seq + (long)k * n_in) > fmi2Warning;
            bad |= fmi2GetReal(c, out_vr, n_out, y) > fmi2Warning;   /* the transfers */
            bad |= fmi2GetReal(c, out_vr, n_out, y) > fmi2Warning;   /* the recorder */
            bad |= fmi2DoStep(c, k * h, h, fmi2True) > fmi2Warning;
        }
        double dt = (now() - t0) / steps;
        if (bad) { fprintf(stderr, "an FMI call failed\n"); return 1; }
        for (int i = 0; i < n_out; i++) if (!(y[i] == y[i])) { fprintf(stderr, "NaN output\n"); return 1; }
        if (dt < best) best = dt;
        fmi2FreeInstance(c);
    }
    printf("%.6f\n", best * 1e6);
    return 0;
}
"""


def c_loop_us(fmu: Path, steps: int, repeats: int, work: Path) -> float:
    """Best µs per master step of ``fmu`` stepped by the compiled C driver."""
    md = fmpy.read_model_description(str(fmu))
    unzip = work / fmu.stem
    fmpy.extract(str(fmu), unzipdir=str(unzip))
    ins = [v for v in md.modelVariables if v.causality == "input"]
    outs = [v for v in md.modelVariables if v.causality == "output"]
    seq = inputs_sequence([v.name for v in ins], steps)
    data = work / f"{fmu.stem}.txt"
    data.write_text(" ".join(str(v.valueReference) for v in ins) + "\n"
                    + " ".join(str(v.valueReference) for v in outs) + "\n"
                    + "\n".join(" ".join(repr(float(x)) for x in row) for row in seq) + "\n")
    driver = work / "driver"
    if not driver.exists():
        (work / "driver.c").write_text(DRIVER)
        subprocess.run(["cc", "-O2", "-std=gnu99", f"-I{fmi_headers_dir()}", str(work / "driver.c"), "-o",
                        str(driver), "-ldl"], check=True)
    so = unzip / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    out = subprocess.run([str(driver), str(so), md.guid, (unzip / "resources").as_uri(), str(steps), str(repeats),
                          str(len(ins)), str(len(outs)), repr(H), str(data)],
                         check=True, capture_output=True, text=True)
    return float(out.stdout)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kinds", nargs="*", default=list(CONTROLLERS), help=f"of {list(CONTROLLERS)}")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(f"{'controller':<18}{'native µs/step':>16}{'C loop µs/step':>16}{'ratio':>8}")
    with tempfile.TemporaryDirectory() as tmp:
        for kind in args.kinds:
            name, scen = CONTROLLERS[kind]
            path = SCENARIOS / f"{scen}.yaml"
            fmu = compiled_fmu(native_controller(path, name), H)
            t_native = per_step_us(lambda: native_controller(path, name), args.steps, args.repeats)
            t_c = c_loop_us(fmu, args.steps, args.repeats, Path(tmp))
            print(f"{kind:<18}{t_native:>16.1f}{t_c:>16.1f}{t_native / t_c:>8.2f}")


if __name__ == "__main__":
    main()
