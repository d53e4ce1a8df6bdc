"""Regulator design: the stabilising gain K and the Francis equations (16)–(17).

Standard form (docs/theory.md §4): **A Π + B Γ = Π S, C Π = Q**; control u = u0 − K x + L w with
**L = Γ + K Π**.  The paper writes (16) with u = Kx + Lw; both are the same equations.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from importlib import resources

import numpy as np
import scipy.linalg as sla

from ..errors import DesignError, InputError
from .exosystem import chain_exosystem
from .plants import Plant

GAIN_NAMES = ("lqr", "place", "paper")

#: Default closed-loop poles for ``gain="place"``: the paper's "simple pole location" kind
#: of design (slowest −1).  On the nonlinear model these diverge from x01 (measured, README "Design choices"); the
#: default design is the LQR below.
DEFAULT_POLES = {
    "rotor": tuple(np.r_[np.linspace(-1.0, -1.65, 8), np.linspace(-8.0, -9.5, 4)]),
    "attitude": tuple(np.r_[np.linspace(-1.0, -1.65, 8), np.linspace(-8.0, -9.5, 4)]),
}

#: Default LQR weights per plant (state weights on x, ẋ, y, ẏ, z, ż, φ, φ̇, θ, θ̇, ψ, ψ̇;
#: input weights), used on A + α I so that every closed-loop eigenvalue has Re ≤ −α.
DEFAULT_LQR = {
    # measured from x01 on the nonlinear model, segment 1 of the paper mission (dt 4 ms):
    # rotor: α = 1.80, arrival 5.26 s, peak tilt 25°, rotors ≤ 345 rad/s;
    # attitude: α = 1.27, arrival 5.70 s, peak tilt 37° (limit 45°), thrust ≤ 15 N.
    "rotor": dict(q=(1, 1, 1, 1, 1, 1, 1, 0.1, 1, 0.1, 1, 0.1), r=(100, 100, 100, 100), alpha=1.0),
    "attitude": dict(q=(1, 1, 1, 1, 1, 1, 1, 0.1, 1, 0.1, 1, 0.1), r=(1, 300, 300, 300), alpha=0.5),
}


@dataclass(frozen=True)
class FrancisSolution:
    """Π (n×r), Γ (m×r) solving A Π + B Γ = Π S, C Π = Q, with the residual norms."""

    Pi: np.ndarray
    Gamma: np.ndarray
    residual_sylvester: float
    residual_output: float


@dataclass(frozen=True)
class Design:
    """A complete regulator: u = u_trim − K x + L w (eq. (11) with the sign of docs/theory.md §4)."""

    plant: Plant = field(repr=False)
    gain: str
    K: np.ndarray = field(repr=False)
    S: np.ndarray = field(repr=False)
    Q: np.ndarray = field(repr=False)
    Pi: np.ndarray = field(repr=False)
    Gamma: np.ndarray = field(repr=False)
    L: np.ndarray = field(repr=False)
    eigenvalues: np.ndarray = field(repr=False)
    residuals: dict = field(repr=False)

    @property
    def alpha(self) -> float:
        """α = −max Re λ(A − B K): the decay rate of the slowest closed-loop mode (1/s)."""
        return float(-np.max(self.eigenvalues.real))

    @property
    def A1(self) -> np.ndarray:
        """The closed-loop matrix A − B K (the paper's A1)."""
        return self.plant.A - self.plant.B @ self.K

    def control(self, x, w) -> np.ndarray:
        """u = u_trim − K x + L w for ``x`` (..., 12), ``w`` (..., 16)."""
        return self.plant.u_trim + np.asarray(w) @ self.L.T - np.asarray(x) @ self.K.T


def _matrix(a, shape: tuple[int, int], name: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape != shape:
        raise DesignError(f"matrix {name} has shape {a.shape}; expected {shape}")
    if not np.all(np.isfinite(a)):
        raise DesignError(f"matrix {name} has non-finite entries")
    return a


def check_non_resonance(A, B, C, S, tol: float = 1e-9) -> None:
    """Raise :class:`DesignError` unless rank [A − λI, B; C, 0] = n + p for every λ ∈ σ(S)."""
    n, m = B.shape
    p = C.shape[0]
    for lam in np.unique(np.round(np.linalg.eigvals(S), 9)):
        top = np.hstack([A - lam * np.eye(n), B])
        bottom = np.hstack([C, np.zeros((p, m))])
        sv = np.linalg.svd(np.vstack([top, bottom]), compute_uv=False)
        rank = int(np.sum(sv > tol * max(1.0, sv[0])))
        if rank < n + p:
            raise DesignError(
                f"Francis equations unsolvable: rank [A - lambda I, B; C, 0] = {rank} < n + p = {n + p} "
                f"at lambda = {complex(lam):.6g} (the plant has a transmission zero at an exosystem eigenvalue)"
            )


def solve_francis(A, B, C, S, Q) -> FrancisSolution:
    """Solve the Francis (regulator) equations A Π + B Γ = Π S, C Π = Q exactly.

    Sylvester-structured: with S = U T Uᴴ (Schur; skipped when S is already upper
    triangular, as the chain exosystem is) column k of Π' = Π U solves
    ``[A − T_kk I, B; C, 0] [π_k; γ_k] = [Σ_{i<k} π_i T_ik; q_k]`` — one inverse (least
    squares when the matrix is not square) per distinct eigenvalue of S, instead of one
    (n+m)·r Kronecker system.
    """
    A = np.asarray(A, float)
    n = A.shape[0]
    A = _matrix(A, (n, n), "A")
    B = _matrix(B, (n, np.shape(B)[1]), "B")
    C = _matrix(C, (np.shape(C)[0], n), "C")
    r = np.shape(S)[0]
    S = _matrix(S, (r, r), "S")
    Q = _matrix(Q, (C.shape[0], r), "Q")
    m, p = B.shape[1], C.shape[0]
    check_non_resonance(A, B, C, S)
    if np.allclose(np.tril(S, -1), 0.0):
        T, U = S, None
        dtype = float
    else:
        T, U = sla.schur(S, output="complex")
        dtype = complex
    Qp = Q if U is None else Q @ U
    Pi_p = np.zeros((n, r), dtype=dtype)
    Gam_p = np.zeros((m, r), dtype=dtype)
    factors: dict = {}
    for k in range(r):
        lam = T[k, k]
        key = complex(np.round(lam, 12))
        if key not in factors:
            M = np.block([[A - lam * np.eye(n), B], [C, np.zeros((p, m))]]).astype(dtype)
            # square (m = p): one inverse per eigenvalue, then a matrix product per column
            # (scipy's lu_solve costs ~25 µs of call overhead per column, the product ~1 µs);
            # the residuals below verify the solution either way
            factors[key] = np.linalg.inv(M) if m == p else M
        rhs = np.concatenate([Pi_p[:, :k] @ T[:k, k], Qp[:, k]])
        fac = factors[key]
        sol = fac @ rhs if m == p else np.linalg.lstsq(fac, rhs, rcond=None)[0]
        Pi_p[:, k] = sol[:n]
        Gam_p[:, k] = sol[n:]
    if U is not None:
        Pi_p = (Pi_p @ U.conj().T).real
        Gam_p = (Gam_p @ U.conj().T).real
    Pi, Gam = np.asarray(Pi_p, float), np.asarray(Gam_p, float)
    res1 = float(np.linalg.norm(A @ Pi + B @ Gam - Pi @ S))
    res2 = float(np.linalg.norm(C @ Pi - Q))
    scale = max(1.0, np.linalg.norm(Pi), np.linalg.norm(Gam))
    if res1 > 1e-8 * scale or res2 > 1e-8 * scale:
        raise DesignError(f"Francis equations have no exact solution (residuals {res1:.3g}, {res2:.3g})")
    return FrancisSolution(Pi, Gam, res1, res2)


def paper_gain() -> np.ndarray:
    """The paper's K (4×12), read from the shipped data file (printed transposed)."""
    with resources.files("gcs_regulator.data").joinpath("paper_gain.toml").open("rb") as fh:
        data = tomllib.load(fh)
    return np.array(data["printed_12x4"], dtype=float).T


def _lqr_gain(plant: Plant, q=None, r=None, alpha: float | None = None) -> np.ndarray:
    defaults = DEFAULT_LQR[plant.name]
    qd = np.diag(np.asarray(q if q is not None else defaults["q"], float))
    rd = np.diag(np.asarray(r if r is not None else defaults["r"], float))
    a = defaults["alpha"] if alpha is None else alpha
    n = plant.A.shape[0]
    if qd.shape != (n, n) or rd.shape != (plant.B.shape[1],) * 2:
        raise InputError(f"lqr weights: need {n} state weights and {plant.B.shape[1]} input weights")
    # LQR with prescribed degree of stability (Anderson & Moore): solving for A + αI puts
    # every eigenvalue of A − BK left of −α.
    # This is the Riccati solve python-control's ``lqr`` performs (tests compare the two);
    # called directly because importing python-control costs ~0.8 s of CLI start-up.
    P = sla.solve_continuous_are(plant.A + a * np.eye(n), plant.B, qd, rd)
    return np.linalg.solve(rd, plant.B.T @ P)


def stabilising_gain(
    plant: Plant, gain: str = "lqr", poles=None, K=None, q=None, r=None, alpha=None
) -> np.ndarray:
    """K for the plant: ``lqr`` (default), ``place`` (python-control ``place``) or ``paper``."""
    if K is not None:
        return _matrix(K, plant.B.T.shape, "K")
    if gain == "paper":
        if plant.name != "rotor":
            raise InputError("gain 'paper' is the paper's K for the rotor plant; use --plant rotor")
        return paper_gain()
    if gain == "place":
        import control

        pl = np.asarray(poles if poles is not None else DEFAULT_POLES[plant.name], dtype=complex)
        if pl.shape != (plant.A.shape[0],):
            raise InputError(f"poles: need {plant.A.shape[0]} poles, got {pl.size}")
        try:
            return np.asarray(control.place(plant.A, plant.B, pl), float)
        except ValueError as exc:
            raise InputError(f"poles: {exc}") from None
    if gain == "lqr":
        return _lqr_gain(plant, q, r, alpha)
    raise InputError(f"gain: unknown gain {gain!r} (choose one of {', '.join(GAIN_NAMES)})")


def design(
    plant: Plant, gain: str = "lqr", *, poles=None, K=None, q=None, r=None, alpha=None, S=None, Q=None
) -> Design:
    """The full regulator for ``plant``: K, then Π, Γ from the Francis equations, L = Γ + K Π.

    Refuses a K whose A − B K is not Hurwitz, naming the offending eigenvalues.
    """
    k = stabilising_gain(plant, gain, poles=poles, K=K, q=q, r=r, alpha=alpha)
    eig = np.linalg.eigvals(plant.A - plant.B @ k)
    bad = eig[eig.real >= 0]
    if bad.size:
        listed = ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" for z in bad)
        raise DesignError(f"K does not stabilise the plant: A - B K has eigenvalues with Re >= 0: {listed}")
    if S is None or Q is None:
        S, Q = chain_exosystem(4, 4)
    sol = solve_francis(plant.A, plant.B, plant.C, S, Q)
    L = sol.Gamma + k @ sol.Pi
    order = np.argsort(-eig.real)
    return Design(
        plant=plant,
        gain="given" if K is not None else gain,
        K=k,
        S=np.asarray(S, float),
        Q=np.asarray(Q, float),
        Pi=sol.Pi,
        Gamma=sol.Gamma,
        L=L,
        eigenvalues=eig[order],
        residuals={"sylvester": sol.residual_sylvester, "output": sol.residual_output},
    )


def flight_design(vehicle, gain: str = "lqr", poles=None) -> Design:
    """The design ``fly`` (and a sweep) flies: the ``attitude`` plant — what SET_ATTITUDE_TARGET
    commands — with the mission's gain choice (the paper's K is for the rotor plant: LQR then)."""
    from .plants import make_plant

    return design(
        make_plant("attitude", vehicle),
        gain if gain != "paper" else "lqr",
        poles=poles if gain == "place" else None,
    )
