"""The MJCF document model: what :func:`~musclefinger.model.mjcf.read_mjcf` returns.

One job: the records of an MJCF model that Pinocchio's parser drops (sites, geoms,
spatial tendons, muscle actuators) and the document they belong to, in SI units.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

__all__ = [
    "WRAP_TYPES",
    "GEOM_TYPES",
    "MJCFSite",
    "MJCFGeom",
    "MJCFTendonElement",
    "MJCFTendon",
    "MJCFMuscle",
    "MJCFDocument",
]

#: Geom types that wrap tendons (MuJoCo's mjWRAP_SPHERE and mjWRAP_CYLINDER).
WRAP_TYPES = ("sphere", "cylinder")
GEOM_TYPES = ("plane", "hfield", "sphere", "capsule", "ellipsoid", "cylinder", "box",
              "mesh", "sdf")


@dataclass(frozen=True)
class MJCFSite:
    """A site: a point fixed in a body (``body`` "world" for the world body) [m]."""

    name: str
    body: str
    position_m: tuple[float, float, float]


@dataclass(frozen=True)
class MJCFGeom:
    """A geom fixed in a body: type, MuJoCo size, and its pose in the body frame.

    ``rotation`` is the 3x3 matrix (row-major tuple of rows) from the geom frame to the
    body frame; a cylinder's axis is the geom frame's z axis and its radius ``size[0]``.
    """

    name: str
    body: str
    type: str
    size: tuple[float, ...]
    position_m: tuple[float, float, float]
    rotation: tuple[tuple[float, float, float], ...]


@dataclass(frozen=True)
class MJCFTendonElement:
    """One element of a spatial tendon: ``site``, ``geom`` (with ``sidesite``) or ``pulley``."""

    kind: str
    name: str = ""
    sidesite: str = ""
    divisor: float = 1.0


@dataclass(frozen=True)
class MJCFTendon:
    """A spatial tendon: its elements in order."""

    name: str
    elements: tuple[MJCFTendonElement, ...]


@dataclass(frozen=True)
class MJCFMuscle:
    """A muscle actuator (``<muscle>``, or ``<general>`` with muscle gain and bias).

    Attributes follow MuJoCo's muscle parameters (``gainprm``): ``range`` (operating
    length range of the fibre in units of its optimal length L0), ``force`` [N] (-1: use
    ``scale``), ``scale``, ``lmin``, ``lmax``, ``vmax`` [L0/s], ``fpmax``, ``fvmax``,
    ``timeconst`` (activation, deactivation) [s], ``lengthrange`` [m] (0 0: not given).
    """

    name: str
    tendon: str
    range: tuple[float, float]
    force_n: float
    scale: float
    lmin: float
    lmax: float
    vmax: float
    fpmax: float
    fvmax: float
    timeconst_s: tuple[float, float]
    lengthrange_m: tuple[float, float]


@dataclass(frozen=True, eq=False)
class MJCFDocument:
    """An MJCF model read and prepared for Pinocchio.

    Attributes
    ----------
    path:
        The main file.
    name:
        The ``<mujoco model=...>`` name (the file stem if absent).
    xml:
        The flat document (includes inlined, frames folded, classes explicit).
    bodies:
        Body name -> (parent body name, "world" for the top level).
    sites, geoms:
        By name. Unnamed geoms are left out (tendons can only name named ones).
    tendons:
        Spatial tendons by name, in file order.
    fixed_tendons:
        Names of fixed (joint-coupling) tendons, which are not imported.
    muscles:
        Muscle actuators in file order.
    meshdir:
        Absolute mesh folder.
    """

    path: Path
    name: str
    xml: str
    bodies: dict[str, str]
    sites: dict[str, MJCFSite]
    geoms: dict[str, MJCFGeom]
    tendons: dict[str, MJCFTendon]
    fixed_tendons: tuple[str, ...]
    muscles: tuple[MJCFMuscle, ...]
    meshdir: Path
    root_poses: dict[str, tuple] = field(default_factory=dict)
