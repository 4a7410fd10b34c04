"""State-feedback design on a linear model: continuous and discrete LQR, pole placement.

Every design returns a :class:`StateFeedback` ``u = u_eq − K (x − x_eq)`` that
``pendulab.sim.simulate`` takes as it is. The Riccati equations are solved by SciPy exactly as
python-control's ``lqr`` and ``dlqr`` solve them without Slycot (equal bit for bit, tested),
which spares a command that needs one gain the seconds python-control takes to import; pole
placement is python-control's ``place``. This module validates the request and records it.

The discrete LQR keeps the continuous cost ``∫ δxᵀQδx + δuᵀRδu dt``: Van Loan's method maps it
to the sampled one exactly under the zero-order hold (state, input and cross weights), so Q and R
mean the same at 100 Hz as at 1 kHz. With a delay of ``d`` samples between the command and the
input it acts through, the design is on the state augmented with the ``d`` commands in flight,
``z = [δx_k, δu_{k−1}, …, δu_{k−d}]``: ``u_k = u_eq − K δx_k − K_h [δu_{k−1} … δu_{k−d}]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from pendulab.analysis.linearize import parameter_behind
from pendulab.analysis.lti import controllability, weakest_mode
from pendulab.errors import DesignError
from pendulab.plants import LinearModel


@dataclass(frozen=True)
class StateFeedback:
    """Gain ``K`` (inputs × states) about ``(x_eq, u_eq)``; ``dt`` set for discrete designs."""

    K: np.ndarray
    x_eq: np.ndarray
    u_eq: np.ndarray
    closed_loop_eigenvalues: np.ndarray
    method: str
    dt: float | None = None
    Q: np.ndarray | None = None
    R: np.ndarray | None = None
    S: np.ndarray | None = None  # Riccati solution
    delay_samples: int = 0  # samples between the command and the input it acts through (discrete designs)
    K_history: np.ndarray | None = None  # gain on the commands in flight, [δu_{k−1} … δu_{k−d}] (NU × d·NU)

    def control(self, x) -> np.ndarray:
        """The command at state ``x`` (a delay-aware design also needs the commands in flight: the loop keeps them)."""
        return self.u_eq - self.K @ (np.asarray(x, float) - self.x_eq)

    def as_dict(self) -> dict:
        return dict(self._summary)

    @cached_property
    def _summary(self) -> dict:
        K = self.K if self.K_history is None else np.hstack([self.K, self.K_history])
        d = {"method": self.method, "K": K.tolist(), "closed_loop_eigenvalues": eig_pairs(self.closed_loop_eigenvalues)}
        if self.dt is not None:
            d["dt"] = self.dt
            d["delay_samples"] = self.delay_samples
        return d


def eig_pairs(ev) -> list[list[float]]:
    """Eigenvalues as ``[re, im]`` pairs (JSON has no complex numbers), sorted by real part."""
    ev = np.asarray(ev, dtype=complex)
    ev = ev[np.lexsort((ev.imag, ev.real))]
    return [[float(e.real), float(e.imag)] for e in ev]


def check_weights(Q, R, n: int, m: int, names: tuple[str, str] = ("Q", "R")) -> tuple[np.ndarray, np.ndarray]:
    """Q must be n×n symmetric positive semidefinite; R m×m symmetric positive definite. An error names
    them as ``names`` spell them (a file's ``controller.Q``, the command line's ``--Q``)."""
    Q, R = np.atleast_2d(np.asarray(Q, float)), np.atleast_2d(np.asarray(R, float))
    for name, W, size, strict in ((names[0], Q, n, False), (names[1], R, m, True)):
        if W.shape != (size, size):
            raise DesignError(f"{name} has shape {W.shape}: must be {size}×{size} for this model")
        if not np.all(np.isfinite(W)):
            raise DesignError(f"{name} = {W.tolist()}: every entry must be a finite number")
        if not np.allclose(W, W.T, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(W).max())):
            raise DesignError(f"{name} = {W.tolist()}: must be symmetric")
        ev = np.linalg.eigvalsh(W)
        tol = 1e-12 * max(1.0, np.abs(ev).max())
        if strict and not ev.min() > tol:
            raise DesignError(f"{name} = {W.tolist()}: must be positive definite (its eigenvalues: {ev.tolist()})")
        if not strict and ev.min() < -tol:
            raise DesignError(f"{name} = {W.tolist()}: must be positive semidefinite (its eigenvalues: {ev.tolist()})")
    return Q, R


def _check_controllable(A, B, what: str, lin=None) -> None:
    """Raise unless ``(A, B)`` is controllable, naming the mode the input does not reach and, for a
    linearized plant, the parameter behind it."""
    test = controllability(A, B)
    if test.full:
        return
    lam, w, _ = weakest_mode(A, B)
    names = getattr(lin, "state_names", None) or [f"x{i}" for i in range(A.shape[0])]
    mode = f"{lam.real:.4g}" if abs(lam.imag) < 1e-12 else f"{lam.real:.4g} ± {abs(lam.imag):.4g}j"
    cause = ""
    if getattr(lin, "plant", None) is not None and getattr(lin.plant, "params", None) is not None:
        cause = parameter_behind(lin.plant, lin.x_eq, lin.u_eq)
    raise DesignError(
        f"(A, B) is not controllable: controllability rank {test.rank} < {A.shape[0]} states; the input does not "
        f"reach the mode at {mode} ({', '.join(n for n, v in zip(names, w) if v > 0.3)})"
        f"{'; ' + cause if cause else ''}; {what} needs a controllable pair")


def _riccati(solve, what: str, A, B, Q, R):
    """``solve(A, B, Q, R)``, its numerical failure as a DesignError."""
    try:
        return solve(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError, ArithmeticError) as e:
        def decades(*arrays):
            v = np.abs(np.concatenate([np.ravel(a) for a in arrays]))
            v = v[np.isfinite(v) & (v > 0)]
            return np.log10(v.max() / v.min()) if v.size else 0.0

        weights, plant = decades(np.diag(Q), np.diag(R)), decades(A, B)
        blame = (f"weights spanning {weights:.0f} decades are numerically extreme" if weights >= plant else
                 f"the model's A and B span {plant:.0f} decades: a parameter far out of scale?")
        raise DesignError(f"{what}: the Riccati equation has no finite solution for Q = diag({np.diag(Q).tolist()}), "
                          f"R = diag({np.diag(R).tolist()}) ({e}); {blame}") from e


def lqr(lin, Q, R) -> StateFeedback:
    """Continuous LQR: minimizes ∫ δxᵀQδx + δuᵀRδu dt on ``lin`` (a LinearModel or a control.StateSpace)."""
    lin = LinearModel.of(lin)
    Q, R = check_weights(Q, R, lin.nx, lin.nu)
    _check_controllable(lin.A, lin.B, "LQR", lin)
    K, S, E = _riccati(_care_gain, "LQR", lin.A, lin.B, Q, R)
    return StateFeedback(K, lin.x_eq, lin.u_eq, E, "lqr", None, Q, R, S)


def _care_gain(A, B, Q, R):
    """SciPy's continuous Riccati solution, the gain ``R⁻¹BᵀS`` and the closed-loop eigenvalues: what
    ``control.lqr`` computes without Slycot, bit for bit (tests), without importing python-control (seconds
    of start-up that a command needing one gain would otherwise pay)."""
    from scipy.linalg import solve_continuous_are  # deferred: SciPy submodules load on use

    S = solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ S)
    return K, S, np.linalg.eig(A - B @ K)[0]


def discretize(A, B, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization ``(Φ, Γ)`` at period ``dt`` (s)."""
    from scipy.linalg import expm  # deferred: SciPy submodules load on use

    n = A.shape[0]
    E = expm(_hold_generator(A, B) * dt)
    return E[:n, :n], E[:n, n:]


def _hold_generator(A, B) -> np.ndarray:
    """``[[A, B], [0, 0]]``: the input held over a period; its exponential is ``[[Φ, Γ], [0, I]]``."""
    n, m = B.shape
    F = np.zeros((n + m, n + m))
    F[:n, :n], F[:n, n:] = A, B
    return F


def sampled_cost(A, B, Q, R, dt: float) -> tuple[np.ndarray, ...]:
    """Van Loan's method: ``(Φ, Γ, Qd, Rd, Nd)``, the ZOH model at period ``dt`` and the weights of
    ``Σ x_kᵀQd x_k + 2 x_kᵀNd u_k + u_kᵀRd u_k``, which equals ``∫ xᵀQx + uᵀRu dt`` exactly."""
    from scipy.linalg import expm  # deferred: SciPy submodules load on use

    n, m = B.shape
    F = _hold_generator(A, B)
    W = np.zeros((n + m, n + m))
    W[:n, :n], W[n:, n:] = Q, R
    E = expm(np.block([[-F.T, W], [np.zeros_like(F), F]]) * dt)
    Ed = E[n + m:, n + m:]
    Wd = Ed.T @ E[: n + m, n + m:]
    Wd = (Wd + Wd.T) / 2
    return Ed[:n, :n], Ed[:n, n:], Wd[:n, :n], Wd[n:, n:], Wd[:n, n:]


def delayed_model(Ad, Bd, d: int) -> tuple[np.ndarray, np.ndarray]:
    """The sampled model with ``d`` samples of input delay, on ``z = [x_k, u_{k−1}, …, u_{k−d}]``."""
    if d == 0:
        return Ad, Bd
    n, m = Bd.shape
    N = n + d * m
    A, B = np.zeros((N, N)), np.zeros((N, m))
    A[:n, :n], A[:n, N - m:] = Ad, Bd
    A[n + m:, n:N - m] = np.eye((d - 1) * m)
    B[n:n + m] = np.eye(m)
    return A, B


DELAY_AWARE_STATES = 2000  # the largest augmented state a delay-aware design solves for (its cost: O(n³) time, O(n²) memory)


def dlqr(lin, Q, R, dt: float, delay_samples: int = 0) -> StateFeedback:
    """Discrete LQR at period ``dt`` minimizing the continuous cost of ``Q``, ``R`` (Van Loan) on the
    ZOH-sampled model, with ``delay_samples`` samples of input delay; eigenvalues are ``z``-plane."""
    lin = LinearModel.of(lin)
    if not (dt > 0 and np.isfinite(dt)):
        raise DesignError(f"dt = {dt!r}: sample period must be a finite number > 0 s")
    d = delay_samples
    if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 0:
        raise DesignError(f"delay_samples = {d!r}: must be a whole number of samples >= 0")
    if lin.nx + lin.nu * d > DELAY_AWARE_STATES:
        raise DesignError(f"delay_samples = {d!r}: the delay-aware design would solve a Riccati equation of "
                          f"{lin.nx} + {lin.nu}·{d} = {lin.nx + lin.nu * d} states, at most {DELAY_AWARE_STATES} (its "
                          "time grows as the cube); a longer delay is better designed for at a slower rate (--dt)")
    Q, R = check_weights(Q, R, lin.nx, lin.nu)
    Ad, Bd, Qd, Rd, Nd = sampled_cost(lin.A, lin.B, Q, R, dt)
    _check_controllable(Ad, Bd, "discrete LQR", lin)
    if d == 0:
        K, S, E = _riccati(lambda A, B, Q, R: _dare_gain(A, B, Q, R, Nd), "discrete LQR", Ad, Bd, Qd, Rd)
        return StateFeedback(K, lin.x_eq, lin.u_eq, E, "dlqr", dt, Q, R, S)
    # the input acting over period k is u_{k−d}, the last slot of z: its weights move onto the state;
    # its own weight Rd goes on the command, d samples early (the same sum, up to the commands in flight at k = 0)
    A, B = delayed_model(Ad, Bd, d)
    n, m = Bd.shape
    Qa = np.zeros_like(A)
    Qa[:n, :n], Qa[:n, -m:], Qa[-m:, :n] = Qd, Nd, Nd.T
    K, S, E = _riccati(_dare_gain, "delay-aware discrete LQR", A, B, Qa, Rd)
    return StateFeedback(K[:, :n], lin.x_eq, lin.u_eq, E, "dlqr", dt, Q, R, S, d, K[:, n:])


def _dare_gain(A, B, Q, R, N=None):
    """SciPy's discrete Riccati solution (its Q need not be semidefinite) with cross weight ``N``, the gain
    ``(R + BᵀSB)⁻¹(BᵀSA + Nᵀ)`` and the closed-loop eigenvalues (``control.dlqr``'s without Slycot, bit for bit)."""
    from scipy.linalg import eigvals, solve, solve_discrete_are  # deferred: SciPy submodules load on use

    S = solve_discrete_are(A, B, Q, R, s=N)
    K = solve(B.T @ S @ B + R, B.T @ S @ A + (0 if N is None else N.T))
    E = eigvals(A - B @ K)
    if not np.all(np.abs(E) < 1):
        raise ValueError(f"the closed loop is not stable (largest |z| = {np.abs(E).max():.6g})")
    return K, S, E


def check_poles(poles, n: int, m: int, field: str) -> np.ndarray:
    """``n`` finite poles, complex ones in conjugate pairs, none repeated more than ``m`` times
    (the inputs, for placement: the multiplicity a pole can have)."""
    try:
        p = np.asarray(poles, dtype=complex).reshape(-1)
    except (TypeError, ValueError) as e:
        raise DesignError(f"{field} = {poles!r}: must be numbers") from e
    if p.size != n:
        raise DesignError(f"{field} = {p.tolist()}: need {n} poles for {n} states")
    if not np.all(np.isfinite(p)):
        raise DesignError(f"{field} = {p.tolist()}: every pole must be finite")
    if not np.allclose(np.sort_complex(p), np.sort_complex(p.conj())):
        raise DesignError(f"{field} = {p.tolist()}: complex poles must come in conjugate pairs")
    values, counts = np.unique(np.round(p, 12), return_counts=True)
    if counts.max() > m:
        raise DesignError(f"{field} = {p.tolist()}: {values[counts.argmax()]} is repeated {counts.max()} times; with "
                          f"{m} input{'s' if m > 1 else ''} a pole can be placed at most {m} time{'s' if m > 1 else ''}")
    return p


def place_gain(A, B, poles, field: str) -> np.ndarray:
    """Pole placement by Tits–Yang, called exactly as python-control's ``place`` calls SciPy's
    ``place_poles`` (the same bits, without python-control's second of import); its refusals
    as DesignError naming ``field``."""
    from scipy.signal import place_poles  # deferred: SciPy's signal package takes about 0.5 s to import

    try:
        return place_poles(np.asarray(A, float), np.asarray(B, float), np.atleast_1d(np.squeeze(np.asarray(poles))),
                           method="YT").gain_matrix
    except (ValueError, np.linalg.LinAlgError) as e:
        raise DesignError(f"{field} = {np.asarray(poles).tolist()}: cannot be placed ({e})") from e


def place(lin, poles) -> StateFeedback:
    """Pole placement: eigenvalues of ``A − B K`` at ``poles`` (rad/s)."""
    lin = LinearModel.of(lin)
    poles = check_poles(poles, lin.nx, lin.B.shape[1], "poles")
    _check_controllable(lin.A, lin.B, "pole placement", lin)
    K = place_gain(lin.A, lin.B, poles, "poles")
    return StateFeedback(K, lin.x_eq, lin.u_eq, np.linalg.eigvals(lin.A - lin.B @ K), "place")
