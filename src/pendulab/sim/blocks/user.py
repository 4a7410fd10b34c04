"""User blocks: a controller or an observer written by the user, in Python or with Numba.

Controller: ``controller(t, x, y, z, u)`` writes the command ``u`` (NU values, before the
actuator chain) at the sample instant ``t`` (s) from ``x``, the state the loop feeds back
(the observer's estimate, or the plant's state without one; absolute, with the
supervisor's wrapping if there is one), and the measurement ``y``; ``z`` is the
controller's own memory (``memory`` values, zeros at ``t = 0``, kept between calls).

Observer: ``observer(t, y, u, xhat)`` updates the estimate ``xhat`` (absolute, NX values,
kept between calls; ``initial_estimate`` at ``t = 0``) from the measurement ``y`` at ``t``
and the input ``u`` applied over the period before (zeros at ``t = 0``).

A plain Python function runs in the reference loop (:func:`pendulab.sim.simulate` switches
to it and says so); a ``numba.njit`` function with the same signature runs in the compiled
loop, which is then generated for it (and compiled once per process).
"""

from __future__ import annotations

import ctypes
import typing
from dataclasses import dataclass

import numpy as np
from numba.core.registry import CPUDispatcher

from pendulab.errors import ConfigError
from pendulab.sim.blocks.base import Block, check_number, kernel

if typing.TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NU, NX, user_controller, user_observer


@dataclass(frozen=True)
class UserController:
    """A controller function (see the module docstring) and the size of its memory ``z``."""

    step: typing.Callable
    memory: int = 0

    def __post_init__(self):
        if not callable(self.step):
            raise ConfigError(f"controller = {self.step!r}: must be a function (t, x, y, z, u)")
        check_number(self.memory, "memory", "a whole number >= 0", lambda v: v >= 0, whole=True)


@dataclass(frozen=True)
class UserObserver:
    """An observer function (see the module docstring)."""

    step: typing.Callable

    def __post_init__(self):
        if not callable(self.step):
            raise ConfigError(f"observer = {self.step!r}: must be a function (t, y, u, xhat)")


def compiled(fn) -> bool:
    """Whether the compiled loop can call ``fn``: a Numba-compiled function, or a C function
    loaded with ctypes (an exported controller, :mod:`pendulab.sim.blocks.foreign`)."""
    return isinstance(fn, (CPUDispatcher, ctypes._CFuncPtr))


class UserControllerState(typing.NamedTuple):
    z: np.ndarray  # the controller's memory
    xs: np.ndarray  # scratch: the fed-back state, absolute


class UserObserverState(typing.NamedTuple):
    xhat: np.ndarray
    u_prev: np.ndarray


class NoParams(typing.NamedTuple):
    pass


@kernel
def user_controller_command(Z, L, k, ts, d, y, v):
    """``user_controller(k ts, x_ref + d, y, z, v)``."""
    for i in range(NX):
        Z.xs[i] = L.x_ref[i] + d[i]
    user_controller(k * ts, Z.xs, y, Z.z, v)


@kernel
def user_observer_estimate(Z, L, k, ts, y, e, xh):
    """``user_observer(k ts, y, u_prev, x̂)``, then ``e = x̂ − x_ref``."""
    user_observer(k * ts, y, Z.u_prev, Z.xhat)
    for i in range(NX):
        xh[i] = Z.xhat[i]
        e[i] = Z.xhat[i] - L.x_ref[i]


@kernel
def user_observer_input(Z, u):
    """Keep the input applied over the coming period for the next estimate."""
    for j in range(NU):
        Z.u_prev[j] = u[j]


class UserControllerBlock(Block):
    key = "user_controller"
    role = "controller"
    placement = "board"
    title = "user controller function"
    keyword = "controller"
    binds = True
    hooks = {"sample": user_controller_command}

    @classmethod
    def build(cls, controller, ctx):
        if callable(controller):
            controller = UserController(controller)
        if not isinstance(controller, UserController):
            return None
        block = cls(NoParams(), state=UserControllerState(np.zeros(controller.memory), np.zeros(ctx.nx)),
                    meta={"controller": {"type": "user", "function": getattr(controller.step, "__name__", "?"),
                                         "memory": controller.memory}})
        block.functions = {cls.key: controller.step}  # the kernels call it by the block's key
        return block

    def export_refusal(self) -> str | None:
        return _python_function(self.role, self.meta["controller"]["function"])


class UserObserverBlock(Block):
    key = "user_observer"
    role = "observer"
    placement = "board"
    title = "user observer function"
    keyword = "observer"
    binds = True
    hooks = {"sample": user_observer_estimate, "update": user_observer_input}

    @classmethod
    def build(cls, observer, ctx):
        if callable(observer):
            observer = UserObserver(observer)
        if not isinstance(observer, UserObserver):
            return None
        xh0 = ctx.notes.get("xhat0")
        block = cls(NoParams(), state=UserObserverState(ctx.x_ref.copy() if xh0 is None else xh0.copy(), np.zeros(ctx.nu)),
                    meta={"observer": {"type": "user", "function": getattr(observer.step, "__name__", "?")}})
        block.functions = {cls.key: observer.step}
        return block

    def export_refusal(self) -> str | None:
        return _python_function(self.role, self.meta["observer"]["function"])


def _python_function(role: str, name: str) -> str:
    return (f"{role} = user function {name!r}: a Python function cannot be exported as C (write it as an "
            "experiment's controller/observer, or port it by hand)")
