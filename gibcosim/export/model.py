"""A small, do-mpc-style API to define a model in CasADi for export as an FMU.

A :class:`Model` has

* continuous states with an ODE ``ẋ = f(x, d, u, p)`` (integrated with RK4 inside the FMU),
* optional *discrete* states ``d`` updated on a fixed time grid aligned to absolute time
  (``t_k = k · noise_step``) by ``d ← g(x, d, u, p, ξ, δ)``, where ``ξ`` are fresh
  standard-normal draws (:meth:`Model.gaussian_noise`) and ``δ`` the grid interval
  (:attr:`Model.interval`). This is how an exactly discretised stochastic process
  (Ornstein–Uhlenbeck / Gauss–Markov) is expressed: the deterministic part stays in
  CasADi, the random numbers come from a seeded generator written in C,
* inputs ``u``, parameters ``p`` and outputs ``y = h(x, d, u, p)``.

Example
-------
>>> m = Model("tank", description="first-order lag")
>>> x = m.state("level", unit="m", start_param="level0")
>>> q = m.input("inflow", unit="m/s")
>>> k = m.parameter("k", 0.1, unit="1/s")
>>> m.ode(x, q - k * x)
>>> m.output("level", x, unit="m")

Names and units are checked when declared; the structure (every state has an equation,
expressions are scalars, no undeclared symbols) by :meth:`Model.validate`, which the
exporter calls before generating any C. Every problem raises
:class:`~gibcosim.errors.ModelDefinitionError` with a one-line message naming the model
and the variable.
"""

from __future__ import annotations

import keyword
import math
import re
from dataclasses import dataclass, field

import casadi as ca

from gibcosim.errors import ModelDefinitionError
from gibcosim.export.units import KNOWN_UNITS, is_known_unit

#: Legal names: a letter, then letters, digits or underscores (a C identifier that does
#: not start with an underscore, so it cannot clash with generated or reserved names).
NAME_PATTERN = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")

_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto "
    "if inline int long register restrict return short signed sizeof static struct switch "
    "typedef union unsigned void volatile while".split()
)

#: Parameters the exporter adds itself (see :mod:`gibcosim.export.fmu`).
RESERVED_NAMES = frozenset({"max_step", "noise_step", "seed", "time"})

Expr = ca.SX | float | int


def check_unit(model: str, unit: str, name: str) -> None:
    """Raise :class:`ModelDefinitionError` unless ``unit`` is a known unit string."""
    if not isinstance(unit, str) or not is_known_unit(unit):
        known = ", ".join(KNOWN_UNITS)
        raise ModelDefinitionError(
            f"model '{model}': unknown unit {unit!r} of variable '{name}' (known: {known})")


@dataclass
class Variable:
    """One declared quantity of a model (state, input, parameter, output, noise).

    Attributes
    ----------
    name : str
        Name (FMI variable name for inputs, parameters and outputs).
    kind : str
        ``"state"``, ``"discrete_state"``, ``"input"``, ``"parameter"``, ``"output"``
        or ``"noise"``.
    unit : str
        Unit from :data:`gibcosim.export.units.KNOWN_UNITS`.
    description : str
        Free text.
    symbol : casadi.SX or None
        The symbol (None for outputs).
    value : float
        Default of a parameter, start of an input or state.
    expr : casadi.SX or None
        Output expression, or ODE/update right-hand side of a state.
    start_param : str or None
        For states: name of the parameter holding the start value.
    minimum, maximum : float or None
        For parameters: the declared range (FMI ``min``/``max``, inclusive), or None.
    """

    name: str
    kind: str
    unit: str = "1"
    description: str = ""
    symbol: ca.SX | None = None
    value: float = 0.0
    expr: ca.SX | None = None
    start_param: str | None = None
    minimum: float | None = None
    maximum: float | None = None


@dataclass
class Sampling:
    """Settings of the discrete-update grid: defaults of ``noise_step`` and ``seed``.

    ``parameter`` is the FMI name of the grid-interval parameter (``sample_period`` for
    the step maps of :mod:`gibcosim.export.stepmap`).
    """

    step: float = 0.05
    seed: int = 0
    parameter: str = "noise_step"


@dataclass
class Model:
    """A model definition: states, inputs, parameters, equations and outputs.

    Parameters
    ----------
    name : str
        Model name; also the FMI ``modelIdentifier`` and the shared-library name.
    description : str, optional
        One-line description written to ``modelDescription.xml``.
    start_time, stop_time, step_size : float, optional
        The FMU's ``DefaultExperiment``.
    """

    name: str
    description: str = ""
    start_time: float = 0.0
    stop_time: float = 300.0
    step_size: float = 0.1
    states: list[Variable] = field(default_factory=list)
    discrete_states: list[Variable] = field(default_factory=list)
    inputs: list[Variable] = field(default_factory=list)
    parameters: list[Variable] = field(default_factory=list)
    outputs: list[Variable] = field(default_factory=list)
    noises: list[Variable] = field(default_factory=list)
    sampling_config: Sampling | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not NAME_PATTERN.match(self.name) \
                or self.name in _C_KEYWORDS:
            raise ModelDefinitionError(
                f"model name {self.name!r} is not a legal identifier "
                "(a letter, then letters, digits or '_')"
            )
        # Symbol of the grid interval δ, usable in discrete updates only.
        self._interval = ca.SX.sym("delta_interval")

    # ------------------------------------------------------------------ declarations
    def state(self, name: str, unit: str = "1", start: float = 0.0,
              start_param: str | None = None, description: str = "") -> ca.SX:
        """Declare a continuous state.

        Parameters
        ----------
        name : str
            State name (internal; expose it with :meth:`output`).
        unit : str
            Unit of the state.
        start : float
            Start value, or default of ``start_param`` when that is given.
        start_param : str, optional
            Name of a parameter holding the start value; declared here (with ``start``
            as default and the state's unit) unless it exists already.
        description : str
            Free text.

        Returns
        -------
        casadi.SX
            The state's symbol.
        """
        return self._add_state(self.states, "state", name, unit, start, start_param,
                               description)

    def discrete_state(self, name: str, unit: str = "1", start: float = 0.0,
                       start_param: str | None = None, description: str = "") -> ca.SX:
        """Declare a discrete state, updated only on the sampling grid (see :meth:`update`).

        Parameters are as for :meth:`state`.

        Returns
        -------
        casadi.SX
            The state's symbol; between grid points it holds its last value.
        """
        if self.sampling_config is None:
            self.sampling_config = Sampling()
        return self._add_state(self.discrete_states, "discrete_state", name, unit, start,
                               start_param, description)

    def input(self, name: str, unit: str = "1", start: float = 0.0,
              description: str = "") -> ca.SX:
        """Declare an input (FMI causality ``input``, held constant during a step).

        Parameters
        ----------
        name : str
            FMI variable name.
        unit : str
            Unit.
        start : float
            Value before the master sets one.
        description : str
            Free text.

        Returns
        -------
        casadi.SX
            The input's symbol.
        """
        self._check_name(name, "input")
        self._check_unit(unit, name)
        self._check_value(start, name)
        sym = ca.SX.sym(name)
        self.inputs.append(Variable(name, "input", unit, description, sym, float(start)))
        return sym

    def parameter(self, name: str, value: float, unit: str = "1",
                  description: str = "", minimum: float | None = None,
                  maximum: float | None = None) -> ca.SX:
        """Declare a parameter (FMI causality ``parameter``, variability ``fixed``).

        Parameters
        ----------
        name : str
            FMI variable name.
        value : float
            Default value.
        unit : str
            Unit.
        description : str
            Free text.
        minimum, maximum : float, optional
            Physically meaningful range (inclusive), written to the model description as
            ``min``/``max``: a scenario setting a value outside it is refused when loaded.

        Returns
        -------
        casadi.SX
            The parameter's symbol.
        """
        self._check_name(name, "parameter")
        self._check_unit(unit, name)
        self._check_value(value, name)
        for bound in (minimum, maximum):
            if bound is not None:
                self._check_value(bound, f"{name} (range)")
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            raise ModelDefinitionError(f"model '{self.name}': default {value!r} of '{name}' lies "
                                       f"outside its range [{minimum}, {maximum}]")
        sym = ca.SX.sym(name)
        self.parameters.append(Variable(name, "parameter", unit, description, sym,
                                        float(value), minimum=minimum, maximum=maximum))
        return sym

    def gaussian_noise(self, name: str, description: str = "") -> ca.SX:
        """Declare a standard-normal random variable ξ ~ N(0, 1).

        A fresh, independent sample is drawn (in C, from the instance's seeded generator)
        at every point of the sampling grid; use it only in :meth:`update` expressions.

        Parameters
        ----------
        name : str
            Internal name (not an FMI variable).
        description : str
            Free text.

        Returns
        -------
        casadi.SX
            The noise symbol.
        """
        self._check_internal_name(name, "noise", self.noises)
        if self.sampling_config is None:
            self.sampling_config = Sampling()
        sym = ca.SX.sym(name)
        self.noises.append(Variable(name, "noise", "1", description, sym))
        return sym

    def sampling(self, step: float = 0.05, seed: int = 0) -> None:
        """Set the defaults of the generated parameters ``noise_step`` and ``seed``.

        Parameters
        ----------
        step : float
            Default grid interval (s) of discrete updates and noise draws.
        seed : int
            Default seed of the random-number generator (0 <= seed < 2**53).
        """
        if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
            raise ModelDefinitionError(
                f"model '{self.name}': sampling step must be a positive number, got {step!r}")
        if not (isinstance(seed, int) and 0 <= seed < 2**53):
            raise ModelDefinitionError(
                f"model '{self.name}': seed must be an integer in [0, 2**53), got {seed!r}")
        self.sampling_config = Sampling(float(step), int(seed))

    @property
    def interval(self) -> ca.SX:
        """Symbol of the current grid interval δ (s), for :meth:`update` expressions."""
        return self._interval

    # ------------------------------------------------------------------ equations
    def ode(self, state: ca.SX, expr: Expr) -> None:
        """Set the time derivative of a continuous state.

        Parameters
        ----------
        state : casadi.SX
            A symbol returned by :meth:`state`.
        expr : casadi.SX or float
            Scalar expression in states, discrete states, inputs and parameters.
        """
        var = self._find_state(self.states, state, "ode")
        var.expr = self._as_sx(expr, f"ODE of state '{var.name}'")

    def update(self, state: ca.SX, expr: Expr) -> None:
        """Set the grid update ``d ← expr`` of a discrete state.

        Parameters
        ----------
        state : casadi.SX
            A symbol returned by :meth:`discrete_state`.
        expr : casadi.SX or float
            Scalar expression in states, discrete states, inputs, parameters, noise
            symbols and :attr:`interval`. All discrete states are updated
            simultaneously from their previous values.
        """
        var = self._find_state(self.discrete_states, state, "update")
        var.expr = self._as_sx(expr, f"update of discrete state '{var.name}'")

    def output(self, name: str, expr: Expr, unit: str = "1", description: str = "") -> None:
        """Declare an output (FMI causality ``output``), computed on demand.

        Parameters
        ----------
        name : str
            FMI variable name.
        expr : casadi.SX or float
            Scalar expression in states, discrete states, inputs and parameters. Its
            dependence on inputs (direct feedthrough) is derived from the expression.
        unit : str
            Unit.
        description : str
            Free text.
        """
        self._check_name(name, "output")
        self._check_unit(unit, name)
        sx = self._as_sx(expr, f"output '{name}'")
        self.outputs.append(Variable(name, "output", unit, description, None, 0.0, sx))

    # ------------------------------------------------------------------ validation
    def fmi_variables(self) -> list[Variable]:
        """Inputs, parameters and outputs: the variables that become FMI variables."""
        return self.parameters + self.inputs + self.outputs

    def validate(self) -> None:
        """Check the complete model; called by the exporter before generating C.

        Raises
        ------
        ModelDefinitionError
            If a state has no equation, an expression is not a scalar, or an expression
            uses a symbol that is not declared (or not allowed in that place).
        """
        if not self.outputs:
            raise ModelDefinitionError(f"model '{self.name}': no outputs declared")
        base = [v.symbol for v in self.states + self.discrete_states + self.inputs
                + self.parameters]
        for v in self.states:
            if v.expr is None:
                raise ModelDefinitionError(
                    f"model '{self.name}': state '{v.name}' has no ODE (call m.ode)")
            self._check_expr(v.expr, f"ODE of state '{v.name}'", base)
        for v in self.discrete_states:
            if v.expr is None:
                raise ModelDefinitionError(
                    f"model '{self.name}': discrete state '{v.name}' has no update "
                    "(call m.update)")
            allowed = base + [n.symbol for n in self.noises] + [self._interval]
            self._check_expr(v.expr, f"update of discrete state '{v.name}'", allowed)
        for v in self.outputs:
            self._check_expr(v.expr, f"output '{v.name}'", base)
        if self.noises and not self.discrete_states:
            raise ModelDefinitionError(
                f"model '{self.name}': noise '{self.noises[0].name}' declared but no "
                "discrete state uses it (noise may only enter m.update)")

    # ------------------------------------------------------------------ helpers
    def _add_state(self, target: list[Variable], kind: str, name: str, unit: str,
                   start: float, start_param: str | None, description: str) -> ca.SX:
        self._check_internal_name(name, kind.replace("_", " "),
                                  self.states + self.discrete_states)
        self._check_unit(unit, name)
        self._check_value(start, name)
        if start_param is not None and not any(p.name == start_param
                                               for p in self.parameters):
            self.parameter(start_param, start, unit=unit,
                           description=f"initial value of {name}")
        sym = ca.SX.sym(name)
        target.append(Variable(name, kind, unit, description, sym, float(start),
                               start_param=start_param))
        return sym

    def _check_name(self, name: str, kind: str) -> None:
        if not isinstance(name, str) or not NAME_PATTERN.match(name) or name in _C_KEYWORDS \
                or keyword.iskeyword(name):
            raise ModelDefinitionError(
                f"model '{self.name}': {kind} name {name!r} is not a legal variable name "
                "(a letter, then letters, digits or '_')")
        if name in RESERVED_NAMES:
            raise ModelDefinitionError(
                f"model '{self.name}': {kind} name '{name}' is reserved for the exporter")
        if any(v.name == name for v in self.fmi_variables()):
            raise ModelDefinitionError(
                f"model '{self.name}': {kind} name '{name}' is already declared")

    def _check_internal_name(self, name: str, kind: str, pool: list[Variable]) -> None:
        if not isinstance(name, str) or not NAME_PATTERN.match(name) or name in _C_KEYWORDS:
            raise ModelDefinitionError(
                f"model '{self.name}': {kind} name {name!r} is not a legal name "
                "(a letter, then letters, digits or '_')")
        if any(v.name == name for v in pool):
            raise ModelDefinitionError(
                f"model '{self.name}': {kind} name '{name}' is already declared")

    def _check_unit(self, unit: str, name: str) -> None:
        check_unit(self.name, unit, name)

    def _check_value(self, value: float, name: str) -> None:
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise ModelDefinitionError(
                f"model '{self.name}': value of '{name}' must be a finite number, "
                f"got {value!r}")

    def _find_state(self, pool: list[Variable], state: ca.SX, what: str) -> Variable:
        if isinstance(state, ca.SX) and state.shape == (1, 1) and state.is_symbolic():
            for v in pool:
                if ca.is_equal(v.symbol, state):
                    return v
        raise ModelDefinitionError(
            f"model '{self.name}': m.{what}() needs a symbol returned by "
            f"m.{'state' if what == 'ode' else 'discrete_state'}(), got {state!r}")

    def _as_sx(self, expr: Expr, what: str) -> ca.SX:
        if isinstance(expr, bool):
            raise ModelDefinitionError(f"model '{self.name}': {what} is a bool, not a number")
        if isinstance(expr, (int, float)):
            return ca.SX(float(expr))
        if isinstance(expr, ca.DM):
            return ca.SX(expr)
        if not isinstance(expr, ca.SX):
            raise ModelDefinitionError(
                f"model '{self.name}': {what} must be a casadi SX expression or a number, "
                f"got {type(expr).__name__}")
        if expr.shape != (1, 1):
            raise ModelDefinitionError(
                f"model '{self.name}': {what} must be a scalar (1x1) expression, "
                f"got {expr.shape[0]}x{expr.shape[1]}")
        return expr

    def _check_expr(self, expr: ca.SX, what: str, allowed: list[ca.SX]) -> None:
        for sym in ca.symvar(expr):
            if not any(ca.is_equal(sym, a) for a in allowed):
                raise ModelDefinitionError(
                    f"model '{self.name}': {what} uses symbol '{sym.name()}' that is not "
                    "declared in this model (or not allowed there)")
