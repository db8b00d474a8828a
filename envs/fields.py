"""Named views of the batched core's arrays, so no layer outside the kernel indexes them by number.

The layouts are [`envs.kernel.OBS_FIELDS`][], [`envs.kernel.TRUTH_FIELDS`][] and
[`envs.kernel.CONFIG_FIELDS`][]; every slice here is derived from those names, so a change of
layout changes these too (and a test checks the kernel writes what the names say).

The formation task's arrays are named the same way from [`envs.formation_sensor.FORMATION_OBS_FIELDS`][]
and [`FORMATION_TRUTH_FIELDS`][envs.formation_sensor.FORMATION_TRUTH_FIELDS] (``FORMATION_OBS``, ``FORMATION_TRUTH``).

``obs[..., OBS.omega]`` is a robot's measured (ωR, ωL) [rad/s]; ``truth[..., TRUTH.lumped]`` the
mean lumped uncertainty of the last step [rad/s²]; ``config[:, CONFIG.torque_limit]`` the torque
limit [N·m]; and so on (units in [`envs.kernel`][]).
"""

from __future__ import annotations

from envs.formation_sensor import FORMATION_OBS_FIELDS, FORMATION_TRUTH_FIELDS
from envs.kernel import CONFIG_FIELDS, OBS_FIELDS, TRUTH_FIELDS


def _span(fields: tuple[str, ...], first: str, last: str) -> slice:
    return slice(fields.index(first), fields.index(last) + 1)


class ObsFields:
    """Slices of one robot's observation ``(..., 8)``."""

    omega = _span(OBS_FIELDS, "omega_R", "omega_L")
    """Measured wheel speeds (noise, delay) [rad/s]."""
    ref = _span(OBS_FIELDS, "ref_R", "ref_L")
    """Reference wheel speeds [rad/s]."""
    ref_dot = _span(OBS_FIELDS, "ref_dot_R", "ref_dot_L")
    """Reference derivative [rad/s²] (a follower's: filtered difference)."""
    last_action = _span(OBS_FIELDS, "last_action_R", "last_action_L")
    """Last normalized action applied, clipped to [-1, 1]."""
    size = len(OBS_FIELDS)


class TruthFields:
    """Slices of one robot's ground truth ``(..., 20)`` (scoring and the oracle only)."""

    omega = _span(TRUTH_FIELDS, "omega_R", "omega_L")
    """True wheel speeds [rad/s]."""
    pose = _span(TRUTH_FIELDS, "x", "theta")
    """(x, y, θ) [m, m, rad]."""
    drift = _span(TRUTH_FIELDS, "b_R", "b_L")
    """True drift b(ω) of docs/model.md §1 [rad/s²]."""
    lumped = _span(TRUTH_FIELDS, "lumped_R", "lumped_L")
    """Mean lumped uncertainty ω̇ − An·τ over the last control step [rad/s²]."""
    disturbance = _span(TRUTH_FIELDS, "dist_R", "dist_L")
    """Active disturbance [rad/s²]."""
    params = _span(TRUTH_FIELDS, "M", "J")
    """True (M, d, R, L, J) in [`envs.params.PARAM_NAMES`][] order."""
    target = _span(TRUTH_FIELDS, "target_R", "target_L")
    """What the robot must track [rad/s]: the curve (leader) or the robot ahead's true speeds."""
    curve = _span(TRUTH_FIELDS, "curve_R", "curve_L")
    """The chain's reference curve in wheel speeds [rad/s] (the leader's target)."""
    size = len(TRUTH_FIELDS)


class ConfigFields:
    """Columns of the per-episode configuration ``(B, 5)``."""

    sensor_noise = CONFIG_FIELDS.index("sensor_noise")
    measurement_delay = CONFIG_FIELDS.index("measurement_delay")
    torque_limit = CONFIG_FIELDS.index("torque_limit")
    omega_max = CONFIG_FIELDS.index("omega_max")
    spacing = CONFIG_FIELDS.index("spacing")
    size = len(CONFIG_FIELDS)


class FormationObsFields:
    """Columns of one robot's formation observation ``(..., 9)`` (zeros for the leader)."""

    separation = FORMATION_OBS_FIELDS.index("separation")
    """Measured separation l [m]."""
    bearing = FORMATION_OBS_FIELDS.index("bearing")
    """Measured bearing ψ [rad]."""
    separation_error = FORMATION_OBS_FIELDS.index("separation_error")
    """l − l_d [m]."""
    bearing_error = FORMATION_OBS_FIELDS.index("bearing_error")
    """ψ − ψ_d wrapped [rad]."""
    relative_heading = FORMATION_OBS_FIELDS.index("relative_heading")
    """β = θ_leader − θ [rad]."""
    leader_speed = FORMATION_OBS_FIELDS.index("leader_speed")
    """v̂ of the formation leader [m/s]."""
    leader_turn_rate = FORMATION_OBS_FIELDS.index("leader_turn_rate")
    """ω̂ of the formation leader [rad/s]."""
    separation_ref = FORMATION_OBS_FIELDS.index("separation_ref")
    """l_d [m]."""
    bearing_ref = FORMATION_OBS_FIELDS.index("bearing_ref")
    """ψ_d [rad]."""
    size = len(FORMATION_OBS_FIELDS)


class FormationTruthFields:
    """Columns of one robot's formation ground truth ``(..., 8)`` (leader −1 and zeros for the leader)."""

    separation = FORMATION_TRUTH_FIELDS.index("separation")
    """True l [m]."""
    bearing = FORMATION_TRUTH_FIELDS.index("bearing")
    """True ψ [rad]."""
    relative_heading = FORMATION_TRUTH_FIELDS.index("relative_heading")
    """True β [rad]."""
    separation_ref = FORMATION_TRUTH_FIELDS.index("separation_ref")
    """l_d [m]."""
    bearing_ref = FORMATION_TRUTH_FIELDS.index("bearing_ref")
    """ψ_d [rad]."""
    slot_error = _span(FORMATION_TRUTH_FIELDS, "slot_error_x", "slot_error_y")
    """q_i − s_i (x, y) [m]."""
    leader = FORMATION_TRUTH_FIELDS.index("leader")
    """Chain index of the formation leader."""
    size = len(FORMATION_TRUTH_FIELDS)


OBS = ObsFields()
TRUTH = TruthFields()
CONFIG = ConfigFields()
FORMATION_OBS = FormationObsFields()
FORMATION_TRUTH = FormationTruthFields()
