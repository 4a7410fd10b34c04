"""Plants: what analysis, design and simulation take.

- :class:`Plant` binds a system's compiled model (:class:`pendulab.systems.base.Model`) to
  validated parameter values ``p``.
- :class:`LinearModel` is a continuous-time LTI model about an operating point: a
  linearization, or a printed model; it offers the same plant interface, and ``ss()`` gives
  the python-control ``StateSpace``.

Shared interface: ``state_names``, ``input_names``, ``output_names``, ``C``, ``nx``,
``nu``, ``angular`` (which states are angles or angular rates), ``code`` (the generated
module with ``rhs``), ``p``, ``rhs``, ``jacobians``, ``equilibrium``, ``check_state``,
``describe``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from pendulab.errors import DesignError, EquilibriumError, unknown_key_error
from pendulab.mechanics import codegen


class Plant:
    """A compiled model bound to validated parameter values ``p``.

    Interface shared with :class:`LinearModel` (see the module docstring).
    """

    def __init__(self, model, params):
        self.model = model
        self.params = params
        self.p = model.compiled.interpreted.extend(params.vector(model))
        self.compiled = model.compiled
        self.code = model.compiled.code
        self.state_names = model.state_names
        self.input_names = model.input_names
        self.C = model.output_matrix()
        self.output_names = tuple(self.state_names[i] for i in range(self.C.shape[0]))
        self.name = model.name
        self.reference = model.system.reference  # what resolve() takes back: recorded in result files
        self.state_units, self.input_units = model.state_units, model.input_units

    @property
    def nx(self) -> int:
        return self.compiled.nx

    @cached_property
    def interpreted(self) -> "Plant":
        """This plant with its model run as Python (``CompiledModel.interpreted``): for one-off evaluations
        (a linearization) that should not wait for a compilation."""
        twin = copy.copy(self)
        twin.compiled = self.compiled.interpreted
        twin.code = twin.compiled.code
        twin.__dict__.pop("interpreted", None)
        return twin

    @cached_property
    def angular(self) -> np.ndarray:
        """Which states are angles or angular rates (rad, rad/s): the system's declared angles."""
        return angular_mask(self.model.system.angles, self.compiled.nq, self.nx)

    @property
    def nu(self) -> int:
        return self.compiled.nu

    def describe(self) -> str:
        return f"{self.model.name} ({self.model.variant}) with parameter set {self.params.name!r}"

    def rhs(self, x, u=None) -> np.ndarray:
        return self.compiled.rhs(x, u, self.p)

    def check_state(self, x) -> None:
        """Raise if ``x`` is not an admissible state of this mechanism (e.g. outside a workspace)."""
        x = np.asarray(x, float)
        if x.shape != (self.nx,):
            raise EquilibriumError(f"state = {x.tolist()}: {x.size} values, but {self.name} has {self.nx} states "
                                   f"{list(self.state_names)}")
        if not np.all(np.isfinite(x)):
            raise EquilibriumError(f"state = {x.tolist()}: every entry of {list(self.state_names)} must be finite")
        if self.model.system.check_state is not None:
            self.model.system.check_state(self, x)

    def check_mass(self, x) -> None:
        """Raise unless the mass matrix ``M(q)`` at ``x`` is positive definite: a coordinate that moves
        no mass or inertia (a joint with no body beyond it, a chain of zero masses) has no dynamics."""
        with np.errstate(all="ignore"):
            M = self.compiled.mass(x, self.p)
        nq = M.shape[0]
        ev, vec = np.linalg.eigh(M) if np.all(np.isfinite(M)) else (np.full(nq, np.nan), np.eye(nq))
        if ev[0] > 1e-12 * max(ev[-1], np.finfo(float).tiny):
            return
        weak = [self.state_names[i] for i in np.flatnonzero(np.abs(vec[:, 0]) > 0.3)]
        heavy = [self.state_names[i] for i in np.flatnonzero(np.abs(vec[:, -1]) > 0.3) if self.state_names[i] not in weak]
        beside = f" next to {', '.join(heavy)}" if heavy else ""
        raise EquilibriumError(f"the mass matrix of {self.name} at x = {np.round(x, 6).tolist()} is singular "
                               f"(eigenvalues {[float(f'{e:.3g}') for e in ev]}): {', '.join(weak)} moves no mass "
                               f"or inertia{beside}; give the bodies beyond that joint a positive mass or inertia"
                               + (f", or look for a mass or inertia out of scale behind {', '.join(heavy)}"
                                  if heavy else ""))

    def jacobians(self, x, u=None) -> tuple[np.ndarray, np.ndarray]:
        return self.compiled.jacobians(x, u, self.p)

    def energy(self, x) -> float:
        return self.compiled.energy(x, self.p)

    @cached_property
    def equilibria(self) -> dict[str, np.ndarray]:
        return {name: f(self.nx) for name, f in self.model.system.equilibria.items()}

    def equilibrium(self, at) -> tuple[np.ndarray, np.ndarray]:
        """``(x_eq, u_eq)`` for a named equilibrium or a state vector.

        For a state vector the input is the least-squares solution of ``f(x, u) = 0``;
        raises :class:`EquilibriumError` when no input makes ``x`` an equilibrium.
        """
        if isinstance(at, str):
            if at not in self.equilibria:
                raise unknown_key_error(EquilibriumError, f"equilibrium of {self.name}", at, list(self.equilibria))
            x = self.equilibria[at]
        else:
            x = np.asarray(at, dtype=float).reshape(-1)
            if x.shape != (self.nx,):
                raise EquilibriumError(
                    f"{x.size} values, but {self.name} has {self.nx} states {list(self.state_names)}"
                )
        self.check_state(x)
        self.check_mass(x)
        u = np.zeros(self.nu)
        f0 = self.rhs(x, u)
        if self.nu and np.linalg.norm(f0) > 0:
            _, B = self.jacobians(x, u)
            u = np.linalg.lstsq(B, -f0, rcond=None)[0]
        check_equilibrium(self, x, u)
        return x, u


def angular_mask(angles, nq: int, nx: int) -> np.ndarray:
    """States that are angles: the coordinates ``angles`` and their rates (``x = [q, q̇, ...]``)."""
    mask = np.zeros(nx, bool)
    for i in angles:
        mask[i] = mask[nq + i] = True
    return mask


def check_equilibrium(plant, x, u, tol: float = 1e-9) -> None:
    """Raise :class:`EquilibriumError` unless ``‖f(x, u)‖ ≤ tol (1 + ‖x‖)``."""
    r = plant.rhs(x, u)
    if not np.linalg.norm(r) <= tol * (1.0 + np.linalg.norm(x)):
        raise EquilibriumError(
            f"x = {np.round(x, 6).tolist()}: not an equilibrium of {plant.name} "
            f"(‖f(x, u)‖ = {np.linalg.norm(r):.3g} with the best input u = {np.round(u, 6).tolist()}); "
            "pass affine=True (CLI: --affine) for the affine linearization at a non-equilibrium point"
        )


@dataclass(frozen=True, eq=False)
class LinearModel:
    """Continuous-time LTI model about an operating point; also usable as a simulation plant."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x_eq: np.ndarray
    u_eq: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    name: str = "linear"
    source: str = ""
    system: str = ""
    f0: np.ndarray | None = None  # drift of an affine linearization (None at an equilibrium)
    params: object = field(default=None, repr=False)
    plant: object = field(default=None, repr=False)  # the nonlinear plant linearized (None: given as matrices)
    angles: tuple[int, ...] = ()  # the coordinates that are angles (their rates are angular rates)
    state_units: tuple[str, ...] = ()  # SI unit per state (default: rad, rad/s for the angles, "" otherwise)
    input_units: tuple[str, ...] = ()  # SI unit per input ("" when unknown)

    def __post_init__(self):
        self._check_shapes()
        if not self.state_units:
            n = self.nx // 2 if self.nx % 2 == 0 else 0
            q = ["rad" if i in self.angles else "" for i in range(n)]
            units = q + [u and u + "/s" for u in q] + [""] * (self.nx - 2 * n)
            object.__setattr__(self, "state_units", tuple(units))
        if not self.input_units:
            object.__setattr__(self, "input_units", ("",) * self.nu)

    def _check_shapes(self) -> None:
        """A n×n, B n×m, C p×n, D p×m, x_eq n, u_eq m, one name per state and input; finite entries."""
        for name in ("A", "B", "C", "D", "x_eq", "u_eq"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        A, B, C, D = self.A, self.B, self.C, self.D
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise DesignError(f"{self.name}: A has shape {A.shape}: must be square (n×n)")
        n = A.shape[0]
        if not np.all(np.isfinite(A)):
            raise DesignError(f"{self.name}: A = {A.tolist()}: every entry must be a finite number")
        m = B.shape[1] if B.ndim == 2 else -1
        p = C.shape[0] if C.ndim == 2 else -1
        for what, M, shape in (("B", B, (n, m)), ("C", C, (p, n)), ("D", D, (p, m)), ("x_eq", self.x_eq, (n,)),
                               ("u_eq", self.u_eq, (m,))):
            if M.shape != shape or min(shape) < 0:
                rule = (f"must have {n} rows, as A is {n}×{n}" if what == "B" else
                        f"must be {'×'.join(map(str, shape))} for A {n}×{n}, B {n}×{m}" if min(shape) >= 0 else
                        "must be a matrix")
                raise DesignError(f"{self.name}: {what} has shape {M.shape}: {rule}")
            if not np.all(np.isfinite(M)):
                raise DesignError(f"{self.name}: {what} = {M.tolist()}: every entry must be a finite number")
        for what, names, size in (("state_names", self.state_names, n), ("input_names", self.input_names, m)):
            if len(names) != size:
                raise DesignError(f"{self.name}: {what} = {list(names)}: needs {size} names")

    @classmethod
    def of(cls, model) -> "LinearModel":
        """``model`` as a LinearModel: itself, or a continuous ``control.StateSpace`` (its deviation model
        about zero, with its state and input labels)."""
        if isinstance(model, cls):
            return model
        if all(hasattr(model, k) for k in ("A", "B", "C", "D", "dt")) and not isinstance(model, Plant):
            if model.dt not in (0, None):
                raise DesignError(f"{getattr(model, 'name', 'the system')}: dt = {model.dt}: a discrete StateSpace; "
                                  "give the continuous model (pendulab designs for a sample period with dt=)")
            A, B = np.asarray(model.A, float), np.asarray(model.B, float)
            labels = lambda attr, n, x: tuple(getattr(model, attr, None) or (f"{x}{i}" for i in range(n)))  # noqa: E731
            return cls(A, B, np.asarray(model.C, float), np.asarray(model.D, float), np.zeros(A.shape[0]),
                       np.zeros(B.shape[1]), labels("state_labels", A.shape[0], "x"),
                       labels("input_labels", B.shape[1], "u"), name=getattr(model, "name", "") or "statespace",
                       source="a control.StateSpace")
        hint = "; linearize it first: pl.linearize(plant, 'upright')" if isinstance(model, Plant) else ""
        raise DesignError(f"{type(model).__name__}: a design needs a pendulab LinearModel (pl.linearize) or a "
                          f"continuous control.StateSpace{hint}")

    @property
    def reference(self) -> str:
        return self.name

    @property
    def nx(self) -> int:
        return self.A.shape[0]

    @property
    def nu(self) -> int:
        return self.B.shape[1]

    @cached_property
    def angular(self) -> np.ndarray:
        """Which states are angles or angular rates (``x = [q, q̇]`` with ``angles`` among the q)."""
        return angular_mask(self.angles, self.nx // 2, self.nx)

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(
            self.state_names[int(np.argmax(row))] if np.count_nonzero(row) == 1 else f"y{i + 1}"
            for i, row in enumerate(self.C)
        )

    def describe(self) -> str:
        return f"linear model {self.name!r} ({self.source})"

    # --- plant interface ---------------------------------------------------------------

    @cached_property
    def code(self):
        n, m = self.nx, self.nu
        material = f"linear:{n}:{m}:{self.state_names}:{self.input_names}"
        return codegen.load_or_generate(
            f"linear{n}x{m}", material, ("linalg", "linear", "friction"),
            lambda: codegen.linear_source(f"linear{n}x{m}", n, m, self.state_names, self.input_names),
        )

    @cached_property
    def p(self) -> np.ndarray:
        """The generated module's parameter vector ``[vec A, vec B, x_eq, u_eq, f0]`` (row-major;
        ``f0`` zero at an equilibrium)."""
        f0 = np.zeros(self.nx) if self.f0 is None else self.f0
        return np.concatenate([self.A.ravel(), self.B.ravel(), self.x_eq, self.u_eq, f0]).astype(float)

    def rhs(self, x, u=None) -> np.ndarray:
        u = self.u_eq if u is None else np.asarray(u, float)
        drift = 0.0 if self.f0 is None else self.f0
        return drift + self.A @ (np.asarray(x, float) - self.x_eq) + self.B @ (u - self.u_eq)

    def jacobians(self, x=None, u=None) -> tuple[np.ndarray, np.ndarray]:
        return self.A, self.B

    def check_state(self, x) -> None:
        """Every state is admissible for a linear model."""

    def equilibrium(self, at=None) -> tuple[np.ndarray, np.ndarray]:
        """A linear model has one operating point: its own."""
        return self.x_eq, self.u_eq

    @property
    def equilibria(self) -> dict[str, np.ndarray]:
        return {"operating point": self.x_eq}

    def eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)

    # --- python-control -------------------------------------------------------------------

    def ss(self):
        """The model as a ``control.StateSpace`` in deviations ``δx = x − x_eq``, ``δu = u − u_eq``,
        with named states, inputs and outputs (so ``control.step_response``, ``initial_response``,
        ``bode_plot`` and ``feedback`` work on it). The drift ``f0`` of an affine model is left out."""
        import control  # deferred: python-control takes about 1 s to import

        return control.ss(self.A, self.B, self.C, self.D, states=list(self.state_names),
                          inputs=list(self.input_names), outputs=list(self.output_names), name=self.name)

    def closed_loop(self, controller, observer=None) -> "LinearModel":
        """This model under ``u = u_eq + r − K (x̂ − x_eq)``: a continuous-time state feedback
        (``controller.K``; LQR, pole placement) with the true state, or with the estimate of a
        continuous Luenberger ``observer`` (``x̂̇ = A x̂ + B δu + L (y − C x̂)``).

        Input: the reference ``r`` added to the command (named like the inputs). States:
        ``x`` alone (eigenvalues of ``A − B K``), or ``[x, x̂]`` (the controller's and the
        observer's eigenvalues: the separation principle). Outputs: ``y = C x``.
        """
        if getattr(controller, "dt", None) is not None or getattr(observer, "dt", None) is not None:
            raise DesignError("closed_loop: a discrete design closes a discrete loop; sample the plant first "
                              "(control.c2d(lin.ss(), dt)) and use control.feedback")
        K = np.asarray(controller.K, float)
        if K.shape != (self.nu, self.nx):
            raise DesignError(f"controller K has shape {K.shape}: this model needs {(self.nu, self.nx)}")
        A, B, C = self.A, self.B, self.C
        names = tuple(self.state_names)
        if observer is None:
            Acl, Bcl, Ccl = A - B @ K, B, C
        else:
            L, Co = np.asarray(observer.L, float), np.asarray(observer.C, float)
            Acl = np.block([[A, -B @ K], [L @ Co, A - B @ K - L @ Co]])
            Bcl, Ccl = np.vstack([B, B]), np.hstack([C, np.zeros_like(C)])
            names += tuple(f"{n}_hat" for n in self.state_names)
        x_eq = self.x_eq if observer is None else np.concatenate([self.x_eq, self.x_eq])
        return LinearModel(A=Acl, B=Bcl, C=Ccl, D=np.zeros((Ccl.shape[0], self.nu)), x_eq=x_eq, u_eq=self.u_eq,
                           state_names=names, input_names=tuple(self.input_names), name=f"{self.name} closed loop",
                           source=f"{self.name} under {getattr(controller, 'method', 'state feedback')}"
                                  + ("" if observer is None else " with a Luenberger observer"),
                           system=self.system)
