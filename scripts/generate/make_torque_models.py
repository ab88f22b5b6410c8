"""Generate the bundled torque-driven models: ``cartpole.urdf`` and ``double_pendulum.urdf``.

Every number in the two URDFs comes from the documented parameters below
(:class:`CartPoleParameters`, :class:`DoublePendulumParameters`). Run
``python scripts/generate/make_torque_models.py`` after changing one;
``tests/ocp/test_reference_ocp.py`` regenerates the files and requires them identical to the
committed ones.

Conventions of both models
--------------------------
* SI units (metres, kilograms, seconds, radians, newtons).
* Gravity acts along -z (Pinocchio's default, 9.81 m/s^2).
* Every revolute joint turns about +y. At angle 0 its link hangs straight down (-z); a
  positive angle swings the link towards -x (right-handed about +y, -z goes to -x), and
  at pi it points straight up (+z).
* Poles and links are uniform thin rods: mass m, length L, centre of mass at L/2,
  inertia m L^2 / 12 about both transverse axes through the centre of mass and zero
  about the rod's own axis. The drawn cylinders are for display only.
* ``<limit effort=...>`` is the actuator bound; an effort of 0 marks an unactuated joint.
  Velocity limits (100) are placeholders, not part of any problem.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
OUT_DIR = REPO / "models" / "urdf"
sys.path.insert(0, str(Path(__file__).resolve().parent))
from make_finger_urdf import (  # noqa: E402
    Solid,
    UrdfWriter,
    _box_visual,
    _f,
    _v,
    run_generator,
)


@dataclass(frozen=True)
class CartPoleParameters:
    """The cart-pole: a cart on a rail along world x, a pole hinged on it about +y.

    The rail is long enough for a swing-up (+-2 m); the cart force is bounded by 20 N.
    The pole's hinge sits at the cart's origin (no offset), the pole tip frame ``tip`` at
    distance L from it: p_tip = (x - L sin(theta), 0, -L cos(theta)).
    """

    cart_mass_kg: float = 1.0
    cart_size_m: tuple[float, float, float] = (0.3, 0.2, 0.1)
    pole_mass_kg: float = 0.2
    pole_length_m: float = 0.5
    pole_radius_m: float = 0.01  # display only: the pole is a thin rod
    rail_limit_m: float = 2.0
    force_limit_n: float = 20.0
    hinge_limit_rad: float = 2.0 * math.pi
    rail_size_m: tuple[float, float, float] = (4.4, 0.04, 0.02)  # display only


@dataclass(frozen=True)
class DoublePendulumParameters:
    """Two uniform rods on revolute joints ``shoulder`` and ``elbow``, both about +y.

    q = (q1, q2): q1 the shoulder angle of link 1 from the downward vertical, q2 the elbow
    angle of link 2 relative to link 1; q = (0, 0) hangs straight down, q = (pi, 0)
    points straight up. Frame ``tip`` at the free end of link 2.
    """

    link1_mass_kg: float = 1.0
    link1_length_m: float = 0.5
    link2_mass_kg: float = 1.0
    link2_length_m: float = 0.5
    link_radius_m: float = 0.02  # display only
    shoulder_torque_limit_nm: float = 20.0
    elbow_torque_limit_nm: float = 20.0
    joint_limit_rad: float = 2.0 * math.pi
    base_size_m: tuple[float, float, float] = (0.1, 0.1, 0.1)  # display only


# --------------------------------------------------------------------------------------
# URDF pieces
# --------------------------------------------------------------------------------------
def _rod_down(w: UrdfWriter, name: str, mass: float, length: float, radius: float,
              material: str) -> None:
    """A link that is a uniform thin rod from its origin to (0, 0, -length)."""
    transverse = mass * length**2 / 12.0
    w.lines += [
        f'  <link name="{name}">',
        "    <inertial>",
        f'      <origin xyz="{_v(0, 0, -0.5 * length)}" rpy="0 0 0"/>',
        f'      <mass value="{_f(mass)}"/>',
        f'      <inertia ixx="{_f(transverse)}" ixy="0" ixz="0" iyy="{_f(transverse)}"'
        ' iyz="0" izz="0"/>',
        "    </inertial>",
        "    <visual>",  # URDF cylinders lie along z
        f'      <origin xyz="{_v(0, 0, -0.5 * length)}" rpy="0 0 0"/>',
        f'      <geometry><cylinder radius="{_f(radius)}" length="{_f(length)}"/></geometry>',
        f'      <material name="{material}"/>',
        "    </visual>",
        "  </link>",
    ]


# --------------------------------------------------------------------------------------
# the models
# --------------------------------------------------------------------------------------
def cartpole_urdf(p: CartPoleParameters = CartPoleParameters()) -> str:
    """Cart on a prismatic joint ``slider`` along x; pole on revolute ``hinge`` about +y."""
    mc, (sx, sy, sz) = p.cart_mass_kg, p.cart_size_m
    lim, L = p.hinge_limit_rad, p.pole_length_m
    w = UrdfWriter("cartpole")
    w.material("rail", (0.55, 0.55, 0.6, 1.0))
    w.material("cart", (0.2, 0.4, 0.8, 1.0))
    w.material("pole", (0.9, 0.5, 0.1, 1.0))
    w.comment("rail: the fixed base link along world x (drawn only)")
    w.link("rail", None, [_box_visual(p.rail_size_m, (0, 0, 0), "rail")])
    w.joint("slider", "prismatic", "rail", "cart", (0, 0, 0), (1, 0, 0),
            (-p.rail_limit_m, p.rail_limit_m), p.force_limit_n)
    w.comment(f"cart: solid box {_v(sx, sy, sz)} m, {_f(mc)} kg, centred on the hinge")
    box = Solid(mc, 0.0, mc * (sy**2 + sz**2) / 12.0, mc * (sx**2 + sz**2) / 12.0,
                mc * (sx**2 + sy**2) / 12.0)
    w.link("cart", box, [_box_visual(p.cart_size_m, (0, 0, 0), "cart")])
    w.comment("hinge: unactuated (effort 0); theta = 0 hangs down, pi is upright")
    w.joint("hinge", "revolute", "cart", "pole", (0, 0, 0), (0, 1, 0), (-lim, lim), 0.0)
    w.comment(f"pole: uniform thin rod, L = {_f(L)} m, {_f(p.pole_mass_kg)} kg")
    _rod_down(w, "pole", p.pole_mass_kg, L, p.pole_radius_m, "pole")
    w.site("tip", "pole", (0, 0, -L))
    return w.text("Generated by scripts/generate/make_torque_models.py from its documented "
                  "parameters; "
                  "do not edit by hand. Cart-pole: cart along x, pole about +y, theta = 0 "
                  "hangs down, gravity -z. See models/README.md.")


def double_pendulum_urdf(p: DoublePendulumParameters = DoublePendulumParameters()) -> str:
    """Two thin rods on revolute joints ``shoulder`` and ``elbow`` about +y, hanging down."""
    lim = p.joint_limit_rad
    l1, l2 = p.link1_length_m, p.link2_length_m
    w = UrdfWriter("double_pendulum")
    w.material("base", (0.55, 0.55, 0.6, 1.0))
    w.material("link", (0.9, 0.5, 0.1, 1.0))
    w.comment("base: the fixed base link; the shoulder axis passes through its origin")
    w.link("base", None, [_box_visual(p.base_size_m, (0, 0, 0.5 * p.base_size_m[2]), "base")])
    w.joint("shoulder", "revolute", "base", "link1", (0, 0, 0), (0, 1, 0), (-lim, lim),
            p.shoulder_torque_limit_nm)
    w.comment(f"link1: uniform thin rod, L = {_f(l1)} m, {_f(p.link1_mass_kg)} kg")
    _rod_down(w, "link1", p.link1_mass_kg, l1, p.link_radius_m, "link")
    w.joint("elbow", "revolute", "link1", "link2", (0, 0, -l1), (0, 1, 0), (-lim, lim),
            p.elbow_torque_limit_nm)
    w.comment(f"link2: uniform thin rod, L = {_f(l2)} m, {_f(p.link2_mass_kg)} kg")
    _rod_down(w, "link2", p.link2_mass_kg, l2, p.link_radius_m, "link")
    w.site("tip", "link2", (0, 0, -l2))
    return w.text("Generated by scripts/generate/make_torque_models.py from its documented "
                  "parameters; "
                  "do not edit by hand. Double pendulum: shoulder and elbow about +y, q = 0 "
                  "hangs down, gravity -z. See models/README.md.")


def prepare() -> dict[str, str]:
    """All generated files, as a mapping from path relative to ``models/urdf`` to text."""
    return {"cartpole.urdf": cartpole_urdf(), "double_pendulum.urdf": double_pendulum_urdf()}


def main(argv: list[str] | None = None) -> int:
    return run_generator(prepare, OUT_DIR, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    raise SystemExit(main())
