"""Our C under AddressSanitizer and UndefinedBehaviorSanitizer: the wrapper, the NN kernel
(low-rank form, in-place update), the FNN, the QP allocation, the thrusters and two plants,
exported with ``-fsanitize=address,undefined`` and stepped (outputs, steps, FMU state
get/set, several grid updates in one doStep, a step that must fail on huge inputs).

CasADi cannot be loaded under the sanitizer runtime (it dlopens with RTLD_DEEPBIND), so the
FMUs are built in one process and stepped in another that imports only gibcosim's FMI layer.
Skipped where gcc has no libasan/libubsan.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FLAGS = ["-O1", "-g", "-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-fno-sanitize-recover=undefined"]
UNITS = [("nn_constant_disturbance", "controller"), ("nn_thrust_constant_disturbance", "controller"),
         ("fnn_constant_disturbance_warm", "controller"), ("pid_thrust_saturating", "allocation"),
         ("pid_thrust_saturating", "thrusters")]

BUILD = """
import sys
from pathlib import Path
from gibcosim.export import fmu as fmu_module
fmu_module.CFLAGS = [f for f in fmu_module.CFLAGS if f != "-O2"] + {flags!r}
from gibcosim.export.build import load_model
from gibcosim.scenario.loader import load_scenario
from gibcosim.scenario.step_maps import step_map_model
out = Path(sys.argv[1])
for scenario, name in {units!r}:
    unit = load_scenario(Path({scenarios!r}) / f"{{scenario}}.yaml").units[name]
    fmu_module.export_fmu(step_map_model(unit, 0.1, f"s_{{name}}"), out / f"{{scenario}}_{{name}}.fmu")
for model in ("vessel", "waves"):
    fmu_module.export_fmu(load_model(Path({models!r}) / f"{{model}}.py"), out / f"plant_{{model}}.fmu")
"""

STEP = """
import sys
from pathlib import Path
import numpy as np
from gibcosim.cosim.unit import Causality
from gibcosim.errors import UnitError
from gibcosim.fmi.cosimulation import FmuUnit
if "casadi" in sys.modules:
    raise SystemExit("casadi was imported: it cannot run under the sanitizer runtime")
h, t = 0.1, np.arange(400) * 0.1
decay = np.exp(-t / 60.0)
base = {"x": 10 * decay * np.cos(0.05 * t), "y": 10 * decay, "psi": 0.17 * decay, "u": -0.1 * decay,
        "v": -0.004 * decay, "r": -0.01 * decay, "tau_X": 3e6 * decay * np.cos(0.05 * t),
        "tau_Y": 1e6 * decay * np.sin(0.03 * t), "tau_N": 3e7 * decay}
for path in sorted(Path(sys.argv[1]).glob("*.fmu")):
    u = FmuUnit("s", path)
    u.setup(0.0, None)
    u.enter_initialization()
    u.exit_initialization()
    ins = [v for v in u.variables() if v.causality is Causality.INPUT]
    outs = np.array([v.vr for v in u.variables() if v.causality is Causality.OUTPUT])
    refs = np.array([v.vr for v in ins])
    seq = np.array([base.get(v.name, np.full(400, 1e3)) for v in ins]).T
    for k in range(300):  # the NN folds its low-rank buffer every 16 steps
        u.set(refs, seq[k])
        u.get(outs)
        u.do_step(k * h, h)
        if k == 100:
            state = u.get_state()
    u.set_state(state)
    for k in range(101, 150):
        u.set(refs, seq[k])
        u.get(outs)
        u.do_step(k * h, h)
    u.do_step(150 * h, 3 * h)  # several grid updates in one call
    u.set(refs, np.full(len(refs), 1e300))
    try:
        u.get(outs)
        u.do_step(153 * h, h)
    except UnitError:
        pass  # refusing is fine; what is checked is that nothing is read or written out of bounds
    u.terminate()
    print(path.name, "stepped")
"""


def _runtime(name: str) -> str | None:
    found = subprocess.run(["gcc", f"-print-file-name={name}"], capture_output=True, text=True).stdout.strip()
    return found if os.path.isabs(found) and os.path.exists(found) else None


@pytest.mark.slow
def test_exported_fmus_are_clean_under_asan_and_ubsan(tmp_path: Path) -> None:
    runtimes = [_runtime("libasan.so"), _runtime("libubsan.so")]
    if None in runtimes:
        pytest.skip("gcc has no libasan/libubsan here")
    build = BUILD.format(flags=FLAGS, units=UNITS, scenarios=str(REPO / "scenarios"), models=str(REPO / "models"))
    subprocess.run([sys.executable, "-c", build, str(tmp_path)], check=True, cwd=tmp_path)
    env = dict(os.environ, LD_PRELOAD=":".join(runtimes), ASAN_OPTIONS="detect_leaks=0:abort_on_error=0",
               UBSAN_OPTIONS="print_stacktrace=1")
    run = subprocess.run([sys.executable, "-c", STEP, str(tmp_path)], capture_output=True, text=True, env=env,
                         cwd=tmp_path)
    report = run.stderr[-4000:]
    assert run.returncode == 0, report
    assert "AddressSanitizer" not in run.stderr and "runtime error" not in run.stderr, report
    assert run.stdout.count("stepped") == len(UNITS) + 2, run.stdout + report
