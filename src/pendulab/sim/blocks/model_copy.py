"""Observer block: a copy of the nonlinear model corrected by the output error (sliding-mode, nonlinear Luenberger).

``x̂̇ = f(x_m, u; p̂) + L e + S sign(e)``, ``e = y − C x̂`` (design:
:mod:`pendulab.estimation.model_observer`). The copy is integrated with the plant, in the
same Runge–Kutta stages: its continuous state is ``[x̂, a]`` with ``ȧ = c3 sign(e)``, whose
increment over a period gives the period mean of the injection. Between samples a digital
observer extends the last reading by its secant over ``window`` periods, ``y_k + τ ẏ_k``
(a held staircase would bias the estimate by the motion over each period); an analog one
(``continuous``) sees ``C x`` of the plant at every stage. The model is evaluated at ``x̂``
(``model_at`` 0), at the measured positions with the estimated rates (1, B eq. 91), or at
the plant's own state (2, B eq. 44 as printed: a simulation-only oracle).

After each period the mean injection is mapped to joint forces,
``g = −M̂(x̂) · mean(c3 sign e)``, and low-passed by the observer's Butterworth sections
(``P.order`` 0; filtering forces rather than accelerations keeps the estimate right while M̂
changes along the motion): γ̂ at sample k + 1 is the filter's output after the input of
period k (records ``GH``; ``VR`` keeps ``g``). With ``P.order`` 1 (B eq. 50 as printed) the
mean injection is low-passed and γ̂ = −M̂(x̂) times the filter's output.
"""

from __future__ import annotations

import typing
from types import SimpleNamespace

import numpy as np

from pendulab.errors import ConfigError
from pendulab.estimation.model_observer import UNCERTAINTY_ORDERS, ModelObserver
from pendulab.sim.blocks.base import Block, Record, kernel, record

if typing.TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NX, NY, mass, plant_rhs

MODEL_AT_ESTIMATE, MODEL_AT_MEASURED, MODEL_AT_PLANT = 0, 1, 2


class ModelCopyParams(typing.NamedTuple):
    po: np.ndarray  # parameters of the copied model
    Cm: np.ndarray  # measured outputs y = Cm x (NY × NX)
    Lo: np.ndarray  # linear injection gain (NX × NY)
    So: np.ndarray  # sign injection gain (NX × NY)
    c3: np.ndarray  # per channel: the gain of sign(e) integrated into a
    model_at: int
    continuous: bool
    window: int  # secant over this many periods (0: hold)
    sos: np.ndarray  # uncertainty low-pass, second-order sections (sections × 6); none: no estimate
    order: int  # 0: low-pass the force −M̂ c3 sign e; 1: low-pass c3 sign e, then × −M̂


class ModelCopyState(typing.NamedTuple):
    zf: np.ndarray  # filter state (NY × sections × 2)
    gh: np.ndarray  # filter output: γ̂ at the next sample
    a0: np.ndarray  # a at the period's start
    ye: np.ndarray  # [y_k, ẏ_k]: the reading and the slope it is extended with
    hist: np.ndarray  # the last window + 1 readings ((window + 1) × NY)
    oe: np.ndarray  # scratch: [e, sign e]
    xm: np.ndarray  # scratch: where the model is evaluated
    zw: np.ndarray  # scratch: zero disturbance for the copy
    Mb: np.ndarray  # scratch: M̂ (NY × NY)
    fa: np.ndarray  # scratch: the low-passed injection (order 1)


@kernel
def sos_step(sos, zf, c, x):
    """One sample of the second-order sections on channel ``c`` (direct form II transposed, as
    ``scipy.signal.sosfilt``); returns the output."""
    for s in range(sos.shape[0]):
        y = sos[s, 0] * x + zf[c, s, 0]
        zf[c, s, 0] = sos[s, 1] * x - sos[s, 4] * y + zf[c, s, 1]
        zf[c, s, 1] = sos[s, 2] * x - sos[s, 5] * y
        x = y
    return x


@kernel
def model_copy_estimate(P, Z, S, L, k, r, y, e, xh, gh, GH):
    """Store reading k, record γ̂, and give the estimate ``x̂ = S[:NX]``."""
    slot = k % (P.window + 1)
    for i in range(NY):
        Z.hist[slot, i] = y[i]
        GH[r, i] = Z.gh[i]
        gh[i] = Z.gh[i]
    for i in range(NX):
        xh[i] = S[i]
        e[i] = S[i] - L.x_ref[i]


@kernel
def model_copy_track(P, Z, S, k, ts):
    """Before the period: ``a0 = a`` and ``ye = [y_k, (y_k − y_{k−b}) / (b ts)]``, ``b = min(window, k)``."""
    n = P.window + 1
    back = min(P.window, k)
    for i in range(NY):
        Z.a0[i] = S[NX + i]
        yk = Z.hist[k % n, i]
        Z.ye[i] = yk
        Z.ye[NY + i] = (yk - Z.hist[(k - back) % n, i]) / (back * ts) if back > 0 else 0.0


@kernel(inline=False)
def model_copy_rhs(P, Z, S, tau, xt, u, out, wm, wv):
    """``Ṡ = [f(x_m, u; p̂) + Lo e + So sign e, c3 sign e]`` at ``tau`` s into the period."""
    oe = Z.oe
    xm = Z.xm
    for i in range(NY):
        yi = Z.ye[i] + tau * Z.ye[NY + i]
        if P.continuous:
            yi = 0.0
            for j in range(NX):
                yi += P.Cm[i, j] * xt[j]
        xm[i] = yi
    for i in range(NY):
        ei = xm[i]
        for j in range(NX):
            ei -= P.Cm[i, j] * S[j]
        oe[i] = ei
        oe[NY + i] = 1.0 if ei > 0.0 else (-1.0 if ei < 0.0 else 0.0)
    if P.model_at == MODEL_AT_MEASURED:
        for j in range(NY, NX):
            xm[j] = S[j]
    if P.model_at == MODEL_AT_ESTIMATE:
        plant_rhs(S, u, Z.zw, P.po, out, wm, wv)
    elif P.model_at == MODEL_AT_MEASURED:
        plant_rhs(xm, u, Z.zw, P.po, out, wm, wv)
    else:
        plant_rhs(xt, u, Z.zw, P.po, out, wm, wv)
        for j in range(NY):
            out[j] = S[NX // 2 + j]
    for r in range(NX):
        a = 0.0
        for i in range(NY):
            a += P.Lo[r, i] * oe[i] + P.So[r, i] * oe[NY + i]
        out[r] += a
    for i in range(NY):
        out[NX + i] = P.c3[i] * oe[NY + i]


@kernel
def model_copy_uncertainty(P, Z, S, r, ts, VR):
    """``VR[r] = g = −M̂(x̂) (a − a0) / ts``, then ``Z.gh`` = the low-pass of g (order 0) or
    ``−M̂(x̂)`` times the low-pass of ``(a − a0) / ts`` (order 1)."""
    mass(S, P.po, Z.Mb)
    for i in range(NY):
        acc = 0.0
        for j in range(NY):
            acc -= Z.Mb[i, j] * (S[NX + j] - Z.a0[j]) / ts
        VR[r, i] = acc
    if P.order == 0:
        for i in range(NY):
            Z.gh[i] = sos_step(P.sos, Z.zf, i, VR[r, i])
    else:
        for i in range(NY):
            Z.fa[i] = sos_step(P.sos, Z.zf, i, (S[NX + i] - Z.a0[i]) / ts)
        for i in range(NY):
            acc = 0.0
            for j in range(NY):
                acc -= Z.Mb[i, j] * Z.fa[j]
            Z.gh[i] = acc


class ModelCopy(Block):
    key = "model_copy"
    role = "observer"
    independent = True  # its NumPy methods below (SciPy's sosfilt, the readings as a list) check its kernels
    placement = "board"
    title = "model-copy observer"
    keyword = "observer"
    hooks = {"sample": model_copy_estimate, "update": model_copy_track, "derivative": model_copy_rhs,
             "after": model_copy_uncertainty}
    tunable = ("Lo", "So", "c3")
    helpers = (sos_step,)
    records = {"GH": Record("NY", "gamma_hat", "gamma_hat_{output}", "force"),  # the uncertainty estimate
               "VR": Record("NY", "injection")}  # the injection force over each period

    def reported(self) -> dict:
        """The injection always, the uncertainty estimate γ̂ when the observer filters it (wc > 0)."""
        return self.records if self.meta["observer"]["wc"] > 0 else {"VR": self.records["VR"]}

    def export_refusal(self) -> str | None:
        if self.params.continuous:
            return ("observer.continuous = true: an analog observer reads the plant between samples and has no "
                    "sampled form to export")
        if self.params.model_at == 2:
            return ("observer evaluates its model at the plant's true state (a simulation-only oracle): nothing a "
                    "board can run")
        return None

    @property
    def k_period(self) -> int:
        return int(self.params.window) + 1  # the ring of readings; min(window, k) is the window past it

    @classmethod
    def build(cls, observer, ctx):
        if not isinstance(observer, ModelObserver):
            return None
        plant = ctx.plant
        if observer.plant.name != plant.name or observer.plant.nx != ctx.nx:
            raise ConfigError(f"observer copies {observer.plant.name}, the plant is {plant.name}")
        ny = observer.C.shape[0]
        sos = observer.filter_sections(ctx.dt)
        xh0 = ctx.notes.get("xhat0")
        xh0 = ctx.x_ref if xh0 is None else xh0
        if ny > ctx.nq:
            raise ConfigError(f"observer measures {ny} outputs: a model-copy observer of {plant.name} measures at "
                              f"most its {ctx.nq} positions")
        params = record(ModelCopyParams, po=observer.p, Cm=observer.C, Lo=observer.L, So=observer.S, c3=observer.c3,
                        model_at=observer.model_code, continuous=observer.continuous, window=observer.window,
                        sos=sos, order=UNCERTAINTY_ORDERS.index(observer.uncertainty_order))
        state = ModelCopyState(np.zeros((ny, sos.shape[0], 2)), np.zeros(ny), np.zeros(ny), np.zeros(2 * ny),
                               np.zeros((observer.window + 1, ny)), np.zeros(2 * ny), np.zeros(ctx.nx),
                               np.zeros(ctx.nq), np.zeros((ny, ny)), np.zeros(ny))
        if observer.wc > 0:
            ctx.notes["gamma_hat"] = True
        return cls(params, state=state, continuous=np.concatenate([xh0, np.zeros(ny)]),
                   meta={"observer": observer.as_dict()})

    @property
    def reads_plant(self) -> bool:
        return bool(self.params.continuous) or self.params.model_at == MODEL_AT_PLANT

    # --- reference path ---------------------------------------------------------------

    def ref_start(self):
        P = self.params
        ny = P.Cm.shape[0]
        return SimpleNamespace(S=self.continuous.copy(), hist=[], a0=np.zeros(ny), y=np.zeros(ny),
                               slope=np.zeros(ny), zf=np.zeros((P.sos.shape[0], 2, ny)), gh=np.zeros(ny))

    def ref_sample(self, z, s):
        z.hist.append(s.y.copy())
        s.rec["GH"][s.k] = z.gh
        s.gh[: z.gh.size] = z.gh
        nx = s.x_ref.size
        s.xh[:] = z.S[:nx]
        s.e[:] = z.S[:nx] - s.x_ref

    def ref_update(self, z, s):
        nx = s.x_ref.size
        z.a0 = z.S[nx:].copy()
        back = min(self.params.window, s.k)
        z.y = z.hist[-1]
        z.slope = (z.hist[-1] - z.hist[-1 - back]) / (back * s.ts) if back else np.zeros_like(z.y)

    def ref_derivative(self, z, s, S, xt, tau, out):
        P = self.params
        nx = P.Cm.shape[1]
        xh = S[:nx]
        y = P.Cm @ xt[:nx] if P.continuous else z.y + tau * z.slope
        e = y - P.Cm @ xh
        sg = np.sign(e)
        at = [xh, np.concatenate([y, xh[len(y):]]), xt[:nx]][P.model_at]
        dx = s.plant.compiled.rhs(at, s.u, P.po)
        if P.model_at == MODEL_AT_PLANT:
            dx[: nx // 2] = xh[nx // 2:]
        out[:] = np.concatenate([dx + P.Lo @ e + P.So @ sg, P.c3 * sg])

    def ref_after(self, z, s):
        from scipy.signal import sosfilt  # deferred: SciPy submodules load on use

        P = self.params
        nx = P.Cm.shape[1]
        M = s.plant.compiled.mass(z.S[:nx], P.po)
        a = (z.S[nx:] - z.a0) / s.ts
        s.rec["VR"][s.k] = -M @ a
        if P.sos.shape[0]:
            out, z.zf = sosfilt(P.sos, (a if P.order else -M @ a)[None, :], axis=0, zi=z.zf)
            z.gh = -M @ out[0] if P.order else out[0]
