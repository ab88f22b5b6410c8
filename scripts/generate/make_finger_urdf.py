"""Generate the bundled skeletal models: ``models/urdf/finger.urdf`` and ``models/urdf/arm.urdf``.

Every number in the two URDFs comes from the named, documented parameters in this file
(:class:`FingerGeometry`, :class:`ArmGeometry`); masses and inertias are computed from the
solids and a stated density. Run ``python scripts/generate/make_finger_urdf.py`` after changing a
parameter; ``tests/model/test_models.py`` regenerates the files and requires them identical to the
committed ones.

Conventions of both models
--------------------------
* SI units (metres, kilograms, radians).
* The limb points along +x at the neutral configuration; gravity acts along -z.
* Finger flexion is a positive rotation about +y. Right-handed, a positive rotation about
  +y takes +x towards -z, so flexion moves the fingertip down: the palmar side of the
  finger is -z, the dorsal side +z. The arm is lifted by a negative rotation about y, so
  its lifting muscle has a negative y moment arm.
* URDF has no ball joint. A ball joint is written as three revolute joints at one point,
  about mutually orthogonal axes, joined by massless links with no geometry
  (``<name>_link1``, ``<name>_link2``); :func:`musclefinger.load_model` fuses such a chain
  into one ``pinocchio.JointModelSpherical``. The chain's axes are z (ab-/adduction),
  then y (flexion/extension), then x (axial rotation), so the fused joint's tangent space
  is the angular velocity of the proximal body in its own frame: components
  (x: axial rotation, y: flexion, z: abduction).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
OUT_DIR = REPO / "models" / "urdf"

#: Density of finger tissue [kg/m^3]: bone and soft tissue lumped, a common choice
#: (about 1.1e3 kg/m^3, see finger-data.md); the paper does not give one.
TISSUE_DENSITY_KG_M3 = 1.1e3


# --------------------------------------------------------------------------------------
# solids
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Solid:
    """Mass [kg], centre of mass on the x axis [m] and principal inertias about it [kg m^2]."""

    mass_kg: float
    com_x_m: float
    ixx: float
    iyy: float
    izz: float


def cylinder_x(length_m: float, radius_m: float, density: float) -> Solid:
    """A solid cylinder from x = 0 to x = length, axis along x."""
    m = density * math.pi * radius_m**2 * length_m
    axial = 0.5 * m * radius_m**2
    transverse = m * (3.0 * radius_m**2 + length_m**2) / 12.0
    return Solid(m, 0.5 * length_m, axial, transverse, transverse)


def cone_x(length_m: float, base_radius_m: float, density: float) -> Solid:
    """A solid right circular cone with its base at x = 0 and its apex at x = length.

    Centre of mass at length/4 from the base; about it, axial inertia 3/10 m r^2 and
    transverse inertia m (3/20 r^2 + 3/80 L^2).
    """
    m = density * math.pi * base_radius_m**2 * length_m / 3.0
    axial = 0.3 * m * base_radius_m**2
    transverse = m * (3.0 * base_radius_m**2 / 20.0 + 3.0 * length_m**2 / 80.0)
    return Solid(m, 0.25 * length_m, axial, transverse, transverse)


# --------------------------------------------------------------------------------------
# parameters
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FingerGeometry:
    """Index-finger geometry [m] (Buchholz, Armstrong, Goldstein 1992).

    Segment lengths are fractions of hand length (0.245, 0.143, 0.097; Buchholz et al.
    1992, Ergonomics 35(3):261-273, as tabulated second-hand in finger-data.md) at a hand
    length of 0.195 m: 47.8, 27.9 and 18.9 mm, a finger of 94.6 mm from the MCP centre to
    the tip. Radii (9, 8, 7 mm at the base of the cone) are typical values, not measured
    ones; the paper gives neither radii nor density.
    """

    hand_length_m: float = 0.195
    proximal_fraction: float = 0.245
    middle_fraction: float = 0.143
    distal_fraction: float = 0.097
    proximal_radius_m: float = 9e-3
    middle_radius_m: float = 8e-3
    distal_base_radius_m: float = 7e-3
    density_kg_m3: float = TISSUE_DENSITY_KG_M3
    #: The metacarpal (hand link) drawn as a cylinder behind the MCP [m]; it is fixed, so
    #: its inertia does not enter the dynamics.
    metacarpal_length_m: float = 0.065
    metacarpal_radius_m: float = 10e-3
    #: Joint ranges [rad] of the three-revolute (unfused) MCP and of PIP, DIP.
    mcp_flexion_range_rad: tuple[float, float] = (-0.6, 1.6)
    mcp_abduction_range_rad: tuple[float, float] = (-0.5, 0.5)
    mcp_rotation_range_rad: tuple[float, float] = (-0.5, 0.5)
    pip_range_rad: tuple[float, float] = (-0.1, 1.9)
    dip_range_rad: tuple[float, float] = (-0.3, 1.5)
    cone_segments: int = 32

    @property
    def proximal_length_m(self) -> float:
        return self.proximal_fraction * self.hand_length_m

    @property
    def middle_length_m(self) -> float:
        return self.middle_fraction * self.hand_length_m

    @property
    def distal_length_m(self) -> float:
        return self.distal_fraction * self.hand_length_m


@dataclass(frozen=True)
class ArmGeometry:
    """The arm of the paper's first experiment (section 4, Fig. 2-4) [m].

    One rigid arm, a solid cylinder of 0.25 m length and 10 mm radius made of the tissue
    density (mass 86.4 g), on a ball joint at a vertical wall (the plane x = 0): the ball
    centre is the origin, the arm points along +x at the neutral configuration, gravity
    is along -z. Its gravity moment about the joint when horizontal is
    m g L/2 = 0.106 N m. The single Table 1 muscle (F_im = 11.2 N) runs from the wall
    above the joint to the upper side of the arm (see ``arm_muscles.toml``): with a
    moment arm of about 20 mm it develops up to about 0.22 N m, twice the load, so it can
    lift the arm. The wall is drawn as a thin box (visual only).
    """

    length_m: float = 0.25
    radius_m: float = 10e-3
    density_kg_m3: float = TISSUE_DENSITY_KG_M3
    wall_size_m: tuple[float, float, float] = (0.01, 0.20, 0.20)
    flexion_range_rad: tuple[float, float] = (-1.5, 1.5)
    side_range_rad: tuple[float, float] = (-1.5, 1.5)
    rotation_range_rad: tuple[float, float] = (-1.5, 1.5)


# --------------------------------------------------------------------------------------
# URDF writing
# --------------------------------------------------------------------------------------
def _f(x: float) -> str:
    """Format a float reproducibly: 15 significant digits, the shortest text for them."""
    s = repr(float(f"{x:.15g}"))
    s = s[:-2] if s.endswith(".0") else s
    return "0" if s in ("-0", "0") else s


def _v(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


@dataclass
class UrdfWriter:
    name: str
    lines: list[str] = field(default_factory=list)

    def comment(self, text: str) -> None:
        self.lines.append(f"  <!-- {text} -->")

    def material(self, name: str, rgba: tuple[float, float, float, float]) -> None:
        self.lines.append(f'  <material name="{name}"><color rgba="{_v(*rgba)}"/></material>')

    def link(
        self,
        name: str,
        solid: Solid | None = None,
        visuals: list[str] | None = None,
    ) -> None:
        out = [f'  <link name="{name}">']
        if solid is not None:
            out += [
                "    <inertial>",
                f'      <origin xyz="{_v(solid.com_x_m, 0, 0)}" rpy="0 0 0"/>',
                f'      <mass value="{_f(solid.mass_kg)}"/>',
                f'      <inertia ixx="{_f(solid.ixx)}" ixy="0" ixz="0" iyy="{_f(solid.iyy)}"'
                f' iyz="0" izz="{_f(solid.izz)}"/>',
                "    </inertial>",
            ]
        for v in visuals or []:
            out.append(v)
        out.append("  </link>")
        self.lines += out

    def joint(
        self,
        name: str,
        kind: str,
        parent: str,
        child: str,
        xyz: tuple[float, float, float] = (0.0, 0.0, 0.0),
        axis: tuple[float, float, float] | None = None,
        limits: tuple[float, float] | None = None,
        effort: float = 100.0,
    ) -> None:
        out = [
            f'  <joint name="{name}" type="{kind}">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{child}"/>',
            f'    <origin xyz="{_v(*xyz)}" rpy="0 0 0"/>',
        ]
        if axis is not None:
            out.append(f'    <axis xyz="{_v(*axis)}"/>')
        if limits is not None:
            out.append(
                f'    <limit lower="{_f(limits[0])}" upper="{_f(limits[1])}"'
                f' effort="{_f(effort)}" velocity="100"/>'
            )
        out.append("  </joint>")
        self.lines += out

    def ball_joint(
        self,
        name: str,
        parent: str,
        child: str,
        xyz: tuple[float, float, float],
        ranges: tuple[tuple[float, float], tuple[float, float], tuple[float, float]],
    ) -> None:
        """Three revolute joints about z, y, x at one point via two massless links."""
        self.comment(
            f"ball joint '{name}': three revolute joints (z, y, x) at one point through "
            "massless links; musclefinger fuses them into one spherical joint"
        )
        l1, l2 = f"{name}_link1", f"{name}_link2"
        self.joint(f"{name}_z", "revolute", parent, l1, xyz, (0, 0, 1), ranges[0])
        self.link(l1)
        self.joint(f"{name}_y", "revolute", l1, l2, (0, 0, 0), (0, 1, 0), ranges[1])
        self.link(l2)
        self.joint(f"{name}_x", "revolute", l2, child, (0, 0, 0), (1, 0, 0), ranges[2])

    def site(self, name: str, parent: str, xyz: tuple[float, float, float]) -> None:
        """A massless fixed link: Pinocchio turns it into a frame."""
        self.joint(f"{name}_joint", "fixed", parent, name, xyz)
        self.link(name)

    def text(self, header: str) -> str:
        body = "\n".join(self.lines)
        return (
            '<?xml version="1.0"?>\n'
            f"<!-- {header} -->\n"
            f'<robot name="{self.name}">\n{body}\n</robot>\n'
        )


def _cylinder_visual(length: float, radius: float, material: str, x0: float = 0.0) -> str:
    # URDF cylinders are along z: turn by +pi/2 about y to lay them along x.
    return (
        "    <visual>\n"
        f'      <origin xyz="{_v(x0 + 0.5 * length, 0, 0)}" rpy="0 {_f(math.pi / 2)} 0"/>\n'
        f'      <geometry><cylinder radius="{_f(radius)}" length="{_f(length)}"/></geometry>\n'
        f'      <material name="{material}"/>\n'
        "    </visual>"
    )


def _mesh_visual(filename: str, material: str) -> str:
    return (
        "    <visual>\n"
        '      <origin xyz="0 0 0" rpy="0 0 0"/>\n'
        f'      <geometry><mesh filename="{filename}"/></geometry>\n'
        f'      <material name="{material}"/>\n'
        "    </visual>"
    )


def _box_visual(size: tuple[float, float, float], xyz: tuple[float, float, float], mat: str) -> str:
    return (
        "    <visual>\n"
        f'      <origin xyz="{_v(*xyz)}" rpy="0 0 0"/>\n'
        f'      <geometry><box size="{_v(*size)}"/></geometry>\n'
        f'      <material name="{mat}"/>\n'
        "    </visual>"
    )


def cone_obj(length_m: float, base_radius_m: float, segments: int) -> str:
    """A closed triangulated cone (base at x = 0, apex at x = length) as Wavefront OBJ text."""
    lines = [
        "# distal phalanx: cone, base radius "
        f"{_f(base_radius_m)} m at x = 0, apex at x = {_f(length_m)} m",
        f"v {_v(length_m, 0, 0)}",  # 1: apex
        "v 0 0 0",  # 2: base centre
    ]
    for k in range(segments):
        a = 2.0 * math.pi * k / segments
        lines.append(f"v {_v(0.0, base_radius_m * math.cos(a), base_radius_m * math.sin(a))}")
    for k in range(segments):
        i, j = 3 + k, 3 + (k + 1) % segments
        lines.append(f"f 1 {i} {j}")  # mantle
        lines.append(f"f 2 {j} {i}")  # base
    return "\n".join(lines) + "\n"


def finger_urdf(g: FingerGeometry = FingerGeometry(), name: str = "finger") -> str:
    """The finger: fixed hand link, spherical MCP, revolute PIP and DIP about +y.

    ``name="index7"`` writes the same skeleton for the seven-muscle index finger.
    """
    lp, lm, ld = g.proximal_length_m, g.middle_length_m, g.distal_length_m
    rho = g.density_kg_m3
    w = UrdfWriter(name)
    w.material("bone", (0.93, 0.88, 0.78, 1.0))
    w.material("hand", (0.80, 0.70, 0.62, 1.0))
    w.comment(
        "hand/metacarpal: the fixed base link; muscles originate here. The MCP centre is its "
        "origin; the metacarpal is drawn along -x"
    )
    w.link("hand", None, [_cylinder_visual(g.metacarpal_length_m, g.metacarpal_radius_m,
                                           "hand", -g.metacarpal_length_m)])
    w.ball_joint(
        "mcp",
        "hand",
        "proximal",
        (0.0, 0.0, 0.0),
        (g.mcp_abduction_range_rad, g.mcp_flexion_range_rad, g.mcp_rotation_range_rad),
    )
    w.comment(f"proximal phalanx: cylinder, L = {_f(lp)} m, r = {_f(g.proximal_radius_m)} m")
    w.link("proximal", cylinder_x(lp, g.proximal_radius_m, rho),
           [_cylinder_visual(lp, g.proximal_radius_m, "bone")])
    w.joint("pip", "revolute", "proximal", "middle", (lp, 0, 0), (0, 1, 0), g.pip_range_rad)
    w.comment(f"medial phalanx: cylinder, L = {_f(lm)} m, r = {_f(g.middle_radius_m)} m")
    w.link("middle", cylinder_x(lm, g.middle_radius_m, rho),
           [_cylinder_visual(lm, g.middle_radius_m, "bone")])
    w.joint("dip", "revolute", "middle", "distal", (lm, 0, 0), (0, 1, 0), g.dip_range_rad)
    w.comment(
        f"distal phalanx: cone, L = {_f(ld)} m, base radius {_f(g.distal_base_radius_m)} m "
        "(mesh written by the same script)"
    )
    w.link("distal", cone_x(ld, g.distal_base_radius_m, rho),
           [_mesh_visual("meshes/distal_cone.obj", "bone")])
    w.comment("fingertip: the apex of the cone")
    w.site("fingertip", "distal", (ld, 0, 0))
    header = (
        "Generated by scripts/generate/make_finger_urdf.py from its documented parameters; do not "
        f"edit by hand. Index finger, hand length {_f(g.hand_length_m)} m, density "
        f"{_f(rho)} kg/m^3. +x along the finger, gravity -z, flexion about +y."
    )
    return w.text(header)


def arm_urdf(g: ArmGeometry = ArmGeometry()) -> str:
    """The arm: a cylinder on a ball joint at a wall."""
    w = UrdfWriter("arm")
    w.material("wall", (0.60, 0.60, 0.65, 1.0))
    w.material("bone", (0.93, 0.88, 0.78, 1.0))
    w.comment("wall: the fixed base link, the plane x = 0; the ball joint centre is its origin")
    sx = g.wall_size_m[0]
    w.link("wall", None, [_box_visual(g.wall_size_m, (-0.5 * sx, 0, 0), "wall")])
    w.ball_joint("shoulder", "wall", "arm",
                 (0.0, 0.0, 0.0), (g.side_range_rad, g.flexion_range_rad, g.rotation_range_rad))
    w.comment(f"arm: cylinder, L = {_f(g.length_m)} m, r = {_f(g.radius_m)} m")
    w.link("arm", cylinder_x(g.length_m, g.radius_m, g.density_kg_m3),
           [_cylinder_visual(g.length_m, g.radius_m, "bone")])
    w.site("arm_tip", "arm", (g.length_m, 0, 0))
    header = (
        "Generated by scripts/generate/make_finger_urdf.py; do not edit by hand. "
        "The arm of Maas et "
        "al. 2011, section 4: a rigid arm on a ball joint at a wall. +x along the arm, "
        "gravity -z."
    )
    return w.text(header)


def generate() -> dict[str, str]:
    """All generated files, as a mapping from path relative to ``models/urdf`` to text."""
    fg = FingerGeometry()
    return {
        "finger.urdf": finger_urdf(fg),
        "index7.urdf": finger_urdf(fg, "index7"),
        "meshes/distal_cone.obj": cone_obj(fg.distal_length_m, fg.distal_base_radius_m,
                                           fg.cone_segments),
        "arm.urdf": arm_urdf(),
    }


def run_generator(files: Callable[[], dict[str, str]], out_dir: Path, description: str,
                  argv: list[str] | None = None) -> int:
    """Command line of a model generator: write ``files()`` under ``--out``, or ``--check``."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--out", type=Path, default=out_dir, help="output folder")
    ap.add_argument("--check", action="store_true",
                    help="only compare with the files on disk; exit 1 if they differ")
    args = ap.parse_args(argv)
    from musclefinger.fileio import sync_generated

    changed = sync_generated(files(), args.out, check=args.check)
    if args.check and changed:
        print("differs from the generator: " + ", ".join(changed), file=sys.stderr)
        return 1
    for rel in [] if args.check else changed:
        print(f"wrote {args.out / rel}")
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_generator(generate, OUT_DIR, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    raise SystemExit(main())
