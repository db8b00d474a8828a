"""H∞ mixed-sensitivity control of each wheel (python-control ``mixsyn`` over slycot), robust to input gain and delay.

The model.  As for [`controllers.lqi`][], the nominal decoupling a = ṙ − b_n(ω) + u, τ = An⁻¹ a leaves
one integrator per wheel, ė = r_g u, where r_g = A/An is the true-over-nominal input gain (1 for the
nominal plant) and the loop also carries D steps of measurement delay.  The robustness suite sweeps
r_g over [0.5, 3] (``input_gain``; ``mass_scale`` reaches 1/3, the heldout family's differential mode
0.16–3.95) and D over 0–5 steps ([`evaluation.suites.ROBUSTNESS_GRID`][]).

The design (Skogestad & Postlethwaite, *Multivariable Feedback Control*, §2.8 and §7.4), per wheel:

* plant G(s) = r₀ / (s + ε), r₀ = (g_min + g_max)/2 the centre of the gain range, so that every gain
  of the range is r₀ (1 + Δ) with |Δ| ≤ r_k = (g_max − g_min)/(g_max + g_min); the integrator is
  moved to −ε (ε = 10⁻³ rad/s) because the Riccati solution needs no pole on the imaginary axis;
* W₁(s) = ((s/√M_s + ω_b)/(s + ε ω_b))² on the sensitivity S: |S| below 1/W₁, i.e. |S| rising as ω²
  up to about ω_b [rad/s] and a sensitivity peak at most M_s.  Second order because the disturbances
  (steps, the mass change) enter at the plant input: on an integrator plant a first-order W₁ is met by
  proportional action alone, and the design then has no integral action;
* W₃(s) = ((1 + r_k/2) θ s + r_k)/((θ/2) s + 1) on T, the multiplicative uncertainty of a gain in the
  range and a delay up to θ = (D_max + ½) Δ (the ½ step is the zero-order hold's): ‖W₃T‖∞ < 1 is robust
  stability over the whole gain range and every delay up to D_max;
* W₂ = 10⁻³ on KS: the torque limit is handled by saturation and anti-windup, not by the design.

``control.mixsyn`` finds the optimal γ₀ of the closed loop [W₁S; W₂KS; W₃T]; the controller is the
suboptimal one at γ = 1.1 γ₀ (slycot's ``sb10ad``, job 4, on ``control.augw``'s generalized plant):
at γ₀ itself a controller pole runs off to infinity (here to −10⁹ rad/s, the γ-iteration's boundary,
Glover & Doyle 1988), which no sampled loop realizes; 10 % of back-off gives a proper K.  γ < 1 is
required: both weighted criteria are then met.  K's remaining poles beyond the Nyquist frequency
π/Δ (a roll-off at about 5 000 rad/s) are residualized (each factor s − p replaced by its DC value −p,
so K's low-frequency response and DC gain are kept; zeros there only where K would be improper), and
the reduced K(s) is discretized at the control period by Tustin's rule (it keeps stability and the
frequency response below the Nyquist frequency).  The design is cached per (Δ, weights): it runs once
per process and plant, never per step.

The law, with ε_k = r − ω [rad/s], the controller state x_k (one per wheel) and (A, B, C, D) the
sampled K(z):

    u_k = C x_k + D ε_k,   a = ṙ − b_n(ω) + u,   τ = An⁻¹ a,
    x_{k+1} = A x_k + B ε_k + B D⁻¹ (u_sat − u) = (A − B D⁻¹ C) x_k + B D⁻¹ u_sat,   u_sat = u − (a − An τ_sat),

the self-conditioned (Hanus) anti-windup form: while τ is not saturated u_sat = u and this is
x_{k+1} = A x + B ε exactly; while it is, the state is driven by what the plant received, so the
near-integral state does not wind up.  It needs K's zeros inside the unit circle (checked).
"""

from __future__ import annotations

import dataclasses
import functools
import warnings
from typing import Any

import numpy as np

from controllers.base import ControllerBase

EPSILON = 1e-3
"""rad/s: where the integrator of the plant (and W₁'s near-integral pole, × ω_b) is moved for the Riccati solver."""
W2_GAIN = 1e-3
"""Weight on KS [-]: small, so that the design trades sensitivity against robustness alone."""
BACK_OFF = 1.1
"""γ of the controller over the optimal γ₀ (module docstring: at γ₀ the controller is improper)."""


@dataclasses.dataclass(frozen=True)
class HinfDesign:
    """One wheel's H∞ design: what ``mixsyn`` returned and the sampled controller the law runs.

    ``A`` (m, m), ``B`` (m,), ``C`` (m,), ``D`` the discrete controller from ε = r − ω [rad/s] to u
    [rad/s²] at the control period; ``gamma`` the bound on the closed loop's H∞ norm the controller was
    built for (``BACK_OFF`` × ``optimal``, the optimal γ₀ of ``mixsyn``); ``plant``, ``controller``,
    ``closed_loop`` the continuous-time G(s), full-order K(s) and [W₁S; W₂KS; W₃T] (python-control
    ``StateSpace``); ``reduced`` the reduced continuous K(s); ``center`` r₀; ``weights`` (W₁, W₂, W₃).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: float
    gamma: float
    optimal: float
    center: float
    plant: Any
    controller: Any
    reduced: Any
    closed_loop: Any
    weights: tuple[Any, Any, Any]

    def transfer(self) -> tuple[np.ndarray, np.ndarray]:
        """The sampled K(z) = num/den from ε to u, coefficients lowest order first (for the sampled-loop analysis)."""
        from scipy.signal import ss2tf

        num, den = ss2tf(self.A, self.B[:, None], self.C[None], [[self.D]])
        return np.asarray(num, dtype=float).ravel()[::-1], np.asarray(den, dtype=float).ravel()[::-1]


@functools.cache
def hinf_design(dt: float, gain_min: float, gain_max: float, delay: float, bandwidth: float,
                ms: float) -> HinfDesign:
    """The mixed-sensitivity design of one wheel (module docstring) for control period ``dt`` [s].

    ``gain_min``, ``gain_max``: the input-gain range covered; ``delay``: the measurement delay covered
    [control steps]; ``bandwidth``: ω_b [rad/s]; ``ms``: the sensitivity peak allowed.  A ``ValueError``
    (one line) when the weights are inconsistent or no controller meets them (γ ≥ 1).
    """
    import control

    if not 0 < gain_min < gain_max:
        raise ValueError(f"hinf: need 0 < gain_min < gain_max, got {gain_min}, {gain_max}")
    if not (delay >= 0 and bandwidth > 0 and ms > 1):
        raise ValueError(f"hinf: need delay >= 0, bandwidth > 0 and ms > 1, got {delay}, {bandwidth}, {ms}")
    center = 0.5 * (gain_min + gain_max)
    rk = (gain_max - gain_min) / (gain_max + gain_min)
    theta = (delay + 0.5) * dt
    s = control.tf("s")
    G = control.ss(center / (s + EPSILON))
    W1 = control.ss(((s / np.sqrt(ms) + bandwidth) / (s + EPSILON * bandwidth)) ** 2)
    W2 = control.ss(control.tf(W2_GAIN, 1))
    W3 = control.ss(((1 + rk / 2) * theta * s + rk) / (theta / 2 * s + 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # mixsyn's own use of connect()
        try:
            optimal = float(control.mixsyn(G, W1, W2, W3)[2][0])
        except Exception as exc:  # slycot raises when no γ-iteration step admits a controller
            raise ValueError(f"hinf: mixsyn found no controller for these weights ({exc})") from None
        gamma = BACK_OFF * optimal
        if not gamma < 1:
            raise ValueError(f"hinf: the weights cannot be met (γ = {BACK_OFF:g} × {optimal:.3f} >= 1): lower the "
                             f"bandwidth, the gain range or the delay")
        P = control.augw(G, W1, W2, W3)
        K = control.ss(*_suboptimal(P, gamma))
        closed_loop = P.lft(K)
        reduced = _residualize(K, np.pi / dt)
        Kd = control.c2d(reduced, dt, method="tustin")
    A, B, C, D = (np.asarray(m, dtype=float) for m in (Kd.A, Kd.B, Kd.C, Kd.D))
    d = float(D[0, 0])
    if not d > 0 or np.max(np.abs(np.linalg.eigvals(A - np.outer(B[:, 0], C[0]) / d)), initial=0.0) >= 1:
        raise ValueError("hinf: the sampled controller is not minimum phase; the anti-windup form needs it")
    return HinfDesign(A, B[:, 0].copy(), C[0].copy(), d, gamma, optimal, center, G, K, reduced, closed_loop,
                      (W1, W2, W3))


def _suboptimal(P: Any, gamma: float) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of the central H∞ controller of generalized plant ``P`` (one measurement and input) at ``gamma``."""
    from slycot import sb10ad

    out = sb10ad(P.nstates, P.ninputs, P.noutputs, 1, 1, gamma, P.A, P.B, P.C, P.D, job=4)
    return out[1], out[2], out[3], out[4]


def _residualize(K: Any, nyquist: float) -> Any:
    """K(s) with its poles of modulus ≥ ``nyquist`` [rad/s] replaced by their DC value (SISO, zpk form).

    A sampled loop cannot realize modes beyond the Nyquist frequency; zeros there are harmless (Tustin maps
    them inside the unit circle) and are residualized too only where K would otherwise be improper, the
    fastest first.
    """
    import control

    poles, zeros = np.asarray(K.poles()), np.asarray(K.zeros())
    s0 = 1j  # any point where K is finite and nonzero: it fixes the gain of the zpk form
    gain = complex(K(s0)) * np.prod(s0 - poles) / np.prod(s0 - zeros)
    slow_p, fast_p = poles[np.abs(poles) < nyquist], poles[np.abs(poles) >= nyquist]
    zeros = zeros[np.argsort(np.abs(zeros))]
    slow_z, fast_z = zeros[:len(slow_p)], zeros[len(slow_p):]
    gain *= np.prod(-fast_z) / np.prod(-fast_p)
    return control.ss(control.zpk(slow_z, slow_p, float(gain.real)))


class Hinf(ControllerBase):
    """Nominal decoupling plus each wheel's sampled H∞ controller, in self-conditioned anti-windup form.

    Options: ``gain_min``, ``gain_max`` [-] the input-gain range, ``delay`` [control steps] the
    measurement delay the design covers, ``bandwidth`` ω_b [rad/s], ``ms`` the sensitivity peak [-].
    Scalars only: the design is one controller per process (cached), not one per episode.
    """

    name = "hinf"
    defaults: dict[str, Any] = {"gain_min": 0.5, "gain_max": 3.0, "delay": 2.0, "bandwidth": 9.0, "ms": 2.0}

    def __init__(self, context: Any = None, **options: Any) -> None:
        super().__init__(context, **options)
        for key in self.defaults:
            if np.ndim(self.options[key]):
                raise ValueError(f"hinf: option {key} must be one number (the design is one per process)")
        self.design = hinf_design(self.context.control_dt, *(float(self.options[k]) for k in
                                                               ("gain_min", "gain_max", "delay", "bandwidth", "ms")))

    anti_windup = True
    """False runs the plain linear controller (what the anti-windup is measured against in the tests)."""

    def _reset_state(self, shape: tuple[int, ...]) -> None:
        self.state = np.zeros(shape + (2, self.design.A.shape[0]))

    def _control(self, omega: np.ndarray, ref: np.ndarray, ref_dot: np.ndarray, last_tau: np.ndarray,
                 truth: np.ndarray | None) -> np.ndarray:
        d, x, m = self.design, self.state, self.design.A.shape[0]
        limit = self.context.torque_limit
        error = ref - omega
        dynamic = np.zeros_like(error)  # C x, the controller's own dynamics
        for j in range(m):  # elementwise sums: a batch gives its episodes' results bit for bit
            dynamic = dynamic + d.C[j] * x[..., j]
        u = dynamic + d.D * error
        b = self.model.drift(omega)
        accel = ref_dot - b + u
        tau = self.model.torque(accel)
        # u_sat − u = −(a − An τ_sat): x⁺ = A x + B ε + B D⁻¹ (u_sat − u) = (A − B D⁻¹ C) x + B D⁻¹ u_sat
        shortfall = self.model.accel(np.clip(tau, -limit, limit)) - accel if self.anti_windup else 0.0
        drive = error + shortfall / d.D
        new = np.empty_like(x)
        for i in range(m):
            acc = d.B[i] * drive
            for j in range(m):
                acc = acc + d.A[i, j] * x[..., j]
            new[..., i] = acc
        self.state = new
        self.estimate = b - dynamic  # what the law cancels besides ε's direct term: b_n minus K's dynamics
        return tau
