"""Measures of a finger movement, to compare predictions with measured free flexion.

One job: from a trajectory (joint configurations and the fingertip path over time) compute
the numbers the literature reports for voluntary finger flexion:

* the fingertip path's deviation from a least-squares logarithmic spiral (Kamper, Cruz &
  Siegel 2003, J Neurophysiol 90:3702: fit error 2.3 +- 2.5 mm; :func:`~.ocp.spiral.fit_spiral`);
* the order of the joints' movement onsets and of their peak angular velocities (in free
  flexion the PIP leads and reaches the highest peak velocity, the DIP moves last);
* the DIP/PIP coupling: the ratio of the DIP's to the PIP's flexion at the end, and the
  slope of the DIP angle regressed on the PIP angle over the movement (Nimbarte, Kaz & Li
  2008 measured 29.4 / 41.8 deg, about 0.70, under FDP loading of cadaver fingers);
* the number of peaks of the fingertip speed (a rapid pinch has a single-peaked profile;
  slow flexions break into two to four submovements; Friedman & Flash 2009).

Flexion angles: a revolute joint's coordinate; a spherical joint's rotation about its
local y axis (flexion in the bundled finger), ``atan2(R[0, 2], R[0, 0])``. Angular
velocities are central differences of the angles (numpy.gradient). A joint's onset is the
first time its speed exceeds a fraction (default 5 %) of its own peak speed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np
import pinocchio as pin

from .errors import ParameterError
from .joints import JointKind, joint_kind
from .ocp.spiral import fit_spiral

__all__ = ["flexion_angles", "Coordination", "coordination", "speed_peaks",
           "FINGER_JOINTS", "ONSET_FRACTION"]

#: The finger's flexion joints, proximal to distal.
FINGER_JOINTS = ("mcp", "pip", "dip")
#: A joint's onset: its speed first exceeds this fraction of its peak speed.
ONSET_FRACTION = 0.05


def flexion_angles(model, q: np.ndarray, joints: Sequence[str] = FINGER_JOINTS
                   ) -> dict[str, np.ndarray]:
    """Flexion angle [rad] of each joint at each node, ``q``: (n, nq)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    mdl = model.pin
    out = {}
    for name in joints:
        if not mdl.existJointName(name):
            raise ParameterError("the model has no such joint", field="joints", value=name,
                                 valid=", ".join(mdl.names[1:]))
        j = mdl.joints[mdl.getJointId(name)]
        kind = joint_kind(j)
        if kind is JointKind.SPHERICAL:
            i = j.idx_q
            ang = []
            for row in q:
                R = pin.Quaternion(row[i + 3], row[i], row[i + 1], row[i + 2]).matrix()
                ang.append(np.arctan2(R[0, 2], R[0, 0]))
            out[name] = np.array(ang)
        elif j.nq == 1:
            out[name] = q[:, j.idx_q].copy()
        else:
            raise ParameterError("a flexion angle needs a revolute or spherical joint",
                                 field="joints", value=name, valid="revolute, spherical")
    return out


def speed_peaks(speed: np.ndarray, min_fraction: float = 0.1,
                prominence_fraction: float = 0.05) -> int:
    """The number of peaks of a speed profile: interior local maxima (and a maximum at the
    last node) above ``min_fraction`` of the peak speed that stand out from the valleys on
    both sides by ``prominence_fraction`` of it (scipy.signal.find_peaks)."""
    from scipy.signal import find_peaks

    s = np.asarray(speed, dtype=float)
    top = float(np.max(s)) if s.size else 0.0
    if top <= 0:
        return 0
    # pad with zeros so that a maximum at either end counts as a peak
    padded = np.concatenate([[0.0], s, [0.0]])
    peaks, _ = find_peaks(padded, height=min_fraction * top,
                          prominence=prominence_fraction * top)
    return int(peaks.size)


@dataclass(frozen=True)
class Coordination:
    """Measures of one movement (see the module docstring).

    Attributes
    ----------
    spiral_fit_rms_mm, spiral_fit_max_mm:
        Distance of the fingertip path from its least-squares logarithmic spiral [mm].
    onset_s, peak_velocity_s, peak_velocity_rad_s, excursion_rad:
        Per joint: onset time, time of the peak angular speed [s], the peak speed
        [rad/s], the flexion at the end minus at the start [rad].
    onset_order, peak_order:
        The joints by onset time and by time of peak speed, e.g. ``"pip<mcp<dip"``;
        ``"pip=dip<mcp"``: the PIP and DIP start within half a time step of each other.
    pip_leads, dip_last, pip_fastest:
        The PIP's onset is strictly first (by more than half a step); the DIP's onset is
        strictly last; the PIP has the highest peak angular speed.
    dip_pip_ratio, dip_pip_slope:
        DIP excursion over PIP excursion; slope of the DIP angle on the PIP angle
        (least squares over the nodes).
    speed_peaks:
        Peaks of the fingertip speed (1: single-peaked).
    """

    spiral_fit_rms_mm: float | None
    spiral_fit_max_mm: float | None
    onset_s: dict
    peak_velocity_s: dict
    peak_velocity_rad_s: dict
    excursion_rad: dict
    onset_order: str
    peak_order: str
    pip_leads: bool
    dip_last: bool
    pip_fastest: bool
    dip_pip_ratio: float
    dip_pip_slope: float
    speed_peaks: int

    def summary(self) -> dict:
        """Flat numbers (per-joint entries as ``onset_s.pip``)."""
        out = {}
        for k, v in asdict(self).items():
            if isinstance(v, Mapping):
                out.update({f"{k}.{j}": float(x) for j, x in v.items()})
            else:
                out[k] = v
        return out


def _order(times: Mapping[str, float], tie: float) -> str:
    """Joints by time, ``<`` between successive groups, ``=`` within a group of times
    closer than ``tie`` (joints of a group in proximal-to-distal order)."""
    names = sorted(times, key=lambda j: times[j])
    groups: list[list[str]] = []
    for j in names:
        if groups and times[j] - times[groups[-1][0]] <= tie:
            groups[-1].append(j)
        else:
            groups.append([j])
    rank = list(times)
    return "<".join("=".join(sorted(g, key=rank.index)) for g in groups)


def coordination(model, t_s: np.ndarray, q: np.ndarray, fingertip_m: np.ndarray,
                 joints: Sequence[str] = FINGER_JOINTS,
                 onset_fraction: float = ONSET_FRACTION) -> Coordination:
    """The measures of a movement: times ``t_s`` (n), configurations (n, nq), fingertip
    positions (n, 3) [m]; ``joints`` proximal to distal, containing ``pip`` and ``dip``."""
    t = np.asarray(t_s, dtype=float)
    tip = np.asarray(fingertip_m, dtype=float)
    if t.ndim != 1 or t.size < 4 or tip.shape != (t.size, 3):
        raise ParameterError("a movement needs at least 4 nodes, t (n) and fingertip (n, 3)",
                             field="t_s/fingertip_m", value=(t.shape, tip.shape),
                             valid="matching node counts >= 4")
    for need in ("pip", "dip"):
        if need not in joints:
            raise ParameterError("the coupling measures need the PIP and DIP", field="joints",
                                 value=list(joints), valid="joint names including pip, dip")
    ang = flexion_angles(model, q, joints)
    onset, peak_t, peak_v, exc = {}, {}, {}, {}
    for j, a in ang.items():
        w = np.abs(np.gradient(a, t))
        top = float(np.max(w))
        k = int(np.argmax(w >= onset_fraction * top)) if top > 0 else t.size - 1
        onset[j] = float(t[k])
        peak_t[j] = float(t[int(np.argmax(w))])
        peak_v[j] = top
        exc[j] = float(a[-1] - a[0])
    tie = 0.5 * float(np.min(np.diff(t)))  # times closer than half a step are equal
    order, porder = _order(onset, tie), _order(peak_t, tie)
    others = [j for j in ang if j != "pip"]
    pip_leads = all(onset["pip"] < onset[j] - tie for j in others)
    dip_last = all(onset["dip"] > onset[j] + tie for j in ang if j != "dip")
    pip_fastest = all(peak_v["pip"] > peak_v[j] for j in others)
    dp = ang["pip"] - ang["pip"][0]
    dd = ang["dip"] - ang["dip"][0]
    ratio = float(exc["dip"] / exc["pip"]) if abs(exc["pip"]) > 1e-9 else float("nan")
    slope = float(np.dot(dp, dd) / np.dot(dp, dp)) if np.dot(dp, dp) > 0 else float("nan")
    try:
        sp = fit_spiral(tip)
        rms, mx = sp.rms_mm, sp.max_mm
    except ParameterError:
        rms = mx = None
    speed = np.linalg.norm(np.gradient(tip, t, axis=0), axis=1)
    return Coordination(rms, mx, onset, peak_t, peak_v, exc, order, porder, bool(pip_leads),
                        bool(dip_last), bool(pip_fastest), ratio, slope, speed_peaks(speed))
