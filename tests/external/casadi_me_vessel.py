"""Build an FMI 3.0 Model Exchange vessel FMU with CasADi's ``DaeBuilder.export_fmu``.

Run ``python tests/external/casadi_me_vessel.py OUT_DIR`` (or call :func:`build`): the
model is written here as a DAE, exported by CasADi ("experimental", FMI 3.0 ME only),
compiled with the system C compiler against fmpy's FMI 3 headers (the casadi wheel has
none) and packed into ``OUT_DIR/casadi_vessel.fmu``. Names differ from gibcosim's
interface (``thrust_surge``, ``pos_north``, ...); units are SI. The initial state is
set by start values of the state outputs (see the comment in :func:`build`).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

M = ((5.3122e6, 0.0, 0.0), (0.0, 8.2831e6, 0.0), (0.0, 0.0, 3.7454e9))
D = ((5.0242e4, 0.0, 0.0), (0.0, 2.7229e5, -4.3933e6), (0.0, -4.3933e6, 4.1894e8))
STATES = (("pos_north", "m"), ("pos_east", "m"), ("yaw", "rad"), ("vel_surge", "m/s"), ("vel_sway", "m/s"),
          ("yaw_rate", "rad/s"))
INPUTS = (("thrust_surge", "N"), ("thrust_sway", "N"), ("thrust_yaw", "N.m"), ("env_surge", "N"),
          ("env_sway", "N"), ("env_yaw", "N.m"))


def build(out_dir: Path, name: str = "casadi_vessel") -> Path:
    """Export, compile and pack the FMU; return its path.

    Parameters
    ----------
    out_dir : Path
        Directory for the build files and the .fmu.
    name : str, optional
        Model name (and model identifier).

    Returns
    -------
    Path
        The packed .fmu.
    """
    import casadi as ca
    import fmpy

    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    dae = ca.DaeBuilder(name)
    # The outputs are the states themselves, initial="exact" so that their start values
    # can be set in initialization mode. No *_init parameters: CasADi 3.8 neither
    # evaluates initial equations nor (in our tries) dependent variables such as
    # ``pos_north = d_pos_north + pos_north_init`` (they read NaN).
    out = {}
    for n, unit in STATES:
        out[n] = dae.add(n, "output")
        dae.set_unit(n, unit)
        dae.set_start(n, 0.0)
        dae.set_initial(n, "exact")
    f = []
    for n, unit in INPUTS:
        f.append(dae.add(n, "input"))
        dae.set_unit(n, unit)
    psi = out["yaw"]
    nu = ca.vertcat(out["vel_surge"], out["vel_sway"], out["yaw_rate"])
    tau = ca.vertcat(f[0] + f[3], f[1] + f[4], f[2] + f[5])
    m_inv = ca.inv(ca.DM(M))  # numeric inverse: the model has fixed M
    acc = ca.mtimes(m_inv, tau - ca.mtimes(ca.DM(D), nu))
    rhs = (ca.cos(psi) * nu[0] - ca.sin(psi) * nu[1], ca.sin(psi) * nu[0] + ca.cos(psi) * nu[1], nu[2],
           acc[0], acc[1], acc[2])
    for (n, _unit), expr in zip(STATES, rhs):
        dae.eq(dae.der(out[n]), expr)
    cwd = os.getcwd()
    os.chdir(out_dir)  # export_fmu / compile_fmu / pack_fmu work in the current directory
    try:
        files = dae.export_fmu({"no_warning": True})
        include = str(Path(fmpy.__file__).parent / "c-code")
        files = dae.compile_fmu(files, {"include_dirs": [include]})
        fmu = dae.pack_fmu(files, {})
    finally:
        os.chdir(cwd)
    path = Path(fmu) if fmu else Path(f"{name}.fmu")
    return path if path.is_absolute() else out_dir / path


if __name__ == "__main__":
    print(build(Path(sys.argv[1] if len(sys.argv) > 1 else ".")))
