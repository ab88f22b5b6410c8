"""Problem files: an optimal control :class:`~.problem.Problem` in a small TOML file.

One job: reading and writing problem files (the schema below, its checks with file, field,
value and what is valid, and the canonical dump); long because every table is checked.

The schema (units in the key names, SI; every table but ``[model]``, ``[horizon]`` and
``[objective]`` is optional and takes the defaults of :mod:`.problem`)::

    [problem]
    name = "grasp"                       # a label for results (default: the file's stem)

    [model]
    name = "finger"                      # a bundled model name, a URDF path (relative to
    muscles = "finger"                   # this file) or a robot name; the muscle set: a
                                         # bundled name or a muscle-set TOML (optional)
    passive = "finger"                   # passive joint properties: a bundled name
                                         # ("finger", "index7", "kamper2002"), a
                                         # passive or muscle file, or "none" (default:
                                         # the muscle set's own [[passive]] tables)
    locked = { pip = 0.5 }               # joints welded at values [rad or m] (optional;
                                         # see musclefinger.model.locking): q, v and the muscle
                                         # set are then the free joints' and muscles'
    gravity_m_s2 = [0.0, 0.0, 0.0]       # world gravity (default: the model's)
    [horizon]
    nodes = 101                          # time nodes (>= 3)
    dt_s = 5e-4                          # time step h [s]; T = (nodes - 1) h

    [start]
    configuration = [0.0, 0.0]           # q(0) (default: the neutral configuration)
    velocity = [0.0, 0.0]                # v(0) (default: rest)

    [[torque]]                           # a joint-torque actuator, one table per joint
    joint = "slider"
    lower = -20.0                        # [N m or N], a number or one per degree of freedom
    upper = 20.0

    [[target]]                           # a frame's position at the final node, either
    frame = "fingertip"                  # in a box (an axis given by one number is fixed)
    box_m = { x = [0.070, 0.076], z = [-0.046, -0.040] }
    # or at a point within a tolerance per component:
    # point_m = [0.07, -0.04]; tolerance_m = 0.001; components = "xz"

    [final]
    rest = true                          # zero discrete momentum at the final node
    configuration = [0.0, 3.14159]       # q at the final node, within
    tolerance = 0.0                      # this tolerance per tangent component,
    joints = ["slider", "hinge"]         # for these joints (default: all)

    [joint_bounds]
    source = "model"                     # the URDF joint ranges, or "none"
    ranges = { pip = [0.0, 1.9] }        # added or overriding ranges [rad or m]

    [[path]]                             # a frame's position in a box at every node
    frame = "fingertip"
    components = "z"
    lower_m = [-0.05]                    # -inf / inf for one-sided bounds
    upper_m = [inf]
    from_s = 0.02                        # from this time on (default: every node after
                                         # the first)

    [[hold]]                             # a contact pair held from a time on: at every
    pair = "pad/ball"                    # step's midpoint, a normal force of at least
    from_s = 0.02                        # min_normal_force_n [N] and friction inside the
    min_normal_force_n = 0.05            # cone shrunk by friction_margin
    friction_margin = 0.2

    [[object]]                           # free objects and contact pairs: the schema
    [[contact]]                          # of musclefinger.ocp.scene_file

    [objective]                          # weights of registered objective terms
    forces = 1.0
    activations = 0.01

    [muscle]
    smooth = true
    rate_limit = true
    rule = "backward_euler"              # or "trapezoid"
    max_shortening = 1.5                 # v_CC >= 1.5 v_max (no entry: no bound)
    activation_dynamics = true           # excitations as the controls, the activations
                                         # following them (default false: the activations)
    activation_rule = "backward_euler"   # or "trapezoid": one step of those dynamics
    tau_activation_s = 0.015             # their constants, each optional: unset, the
    tau_deactivation_s = 0.060           # muscle file's [activation] table gives it,
    activation_smoothing = 10.0          # else ActivationDynamics's default (these)
    elastic = "potential"                # SEC and PEC as springs in the discrete
                                         # Lagrangian, stable at any step (default
                                         # "forcing": the paper's nodal tendon force)
    model = "degroote2016"               # De Groote et al. 2016's curves, the set's
                                         # [CC] muscles mapped (default "maas2011")

    [transcription]
    momenta = "auto"                     # discrete momenta as variables: true, false, or
                                         # "auto" (true above 501 nodes)

    [guess]
    kind = "forward"                     # "interpolate", "auto" or a solution.npz
    activation = { MFDP = 1.0 }          # a list in the set's order, or muscle -> A
    torque = [0.0]                       # per actuated degree of freedom
    fit = true                           # choose the activations that best meet the
                                         # terms (a forward guess of a muscle set)

    [solver]
    max_iter = 1000
    tol = 1e-9
    print_level = 0
    hessian = "exact"                    # "gauss-newton", "hybrid"
    hybrid_tol = 1e-3
    objective_scaling = "guess"          # or a factor (IPOPT's obj_scaling_factor)
    objective_scaling_target = 1.0       # "guess": the scaled objective at the guess
    compile = "auto"                     # true, false
    solver = "ipopt"                     # the NLP solver (IPOPT with MUMPS)

    [solver.ipopt]                       # further IPOPT options by name
    mu_strategy = "adaptive"

Every unknown table or key, wrong type or value out of range is a
:class:`~musclefinger.errors.ProblemFileError` (an :class:`~musclefinger.errors.OCPError`)
naming the file, the field path (``target[0].box_m.x``), the value and what is valid,
with a suggestion for misspelt names; TOML syntax errors name the line and column. Names
of joints, frames and muscles are checked when the problem meets its model
(:func:`~.problem.check_against_model`, or :func:`~.dmocc.load_checked_problem`), except that
``guess.activation``'s muscle names are checked on loading when the muscle set's file can
be found: a table naming every muscle of the set is then stored as a list in the set's
order (as the same guess written as a list would be).

:func:`dump_problem` writes a problem back (TOML has no writer in the standard library,
so it is written here); loading its text gives an equal problem.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ..errors import MuscleFingerError, ProblemFileError, UnknownNameError, closest
from ..fileio import atomic_write_text, parse_toml, read_toml
from ..model import BUNDLED, bundled_dir, bundled_path
from ..muscles.io import read_muscle_file, toml_value
from .objectives import objective_names
from .problem import (
    AUTO_MOMENTA_NODES,
    ContactHold,
    FinalConfiguration,
    FinalRest,
    FramePathBounds,
    FrameTarget,
    Guess,
    Horizon,
    JointBounds,
    MuscleOptions,
    Problem,
    SolverOptions,
    Start,
    TorqueActuator,
    TranscriptionOptions,
)
from .scene_file import (
    CONTACT_KEYS,
    OBJECT_KEYS,
    read_contact,
    read_law,
    read_object,
    scene_sections,
)

__all__ = ["load_problem", "loads_problem", "dump_problem", "save_problem", "bundled_problems",
           "bundled_problem_path",
           "parse_problem_data", "problem_from_data", "resolve_problem_path", "muscle_set_file"]

_SCHEMA: dict[str, tuple[str, ...]] = {
    "problem": ("name",),
    "model": ("name", "muscles", "passive", "locked", "gravity_m_s2"),
    "horizon": ("nodes", "dt_s"),
    "start": ("configuration", "velocity"),
    "torque": ("joint", "lower", "upper"),
    "target": ("frame", "box_m", "point_m", "tolerance_m", "components"),
    "final": ("rest", "configuration", "tolerance", "joints"),
    "joint_bounds": ("source", "ranges"),
    "path": ("frame", "components", "lower_m", "upper_m", "from_s"),
    "hold": ("pair", "from_s", "min_normal_force_n", "friction_margin"),
    "objective": (),  # names of registered objectives
    "muscle": ("smooth", "rate_limit", "rule", "max_shortening", "activation_dynamics",
               "activation_rule", "tau_activation_s", "tau_deactivation_s",
               "activation_smoothing", "elastic", "model"),
    "transcription": ("momenta",),
    "guess": ("kind", "activation", "torque", "fit"),
    "solver": ("max_iter", "tol", "print_level", "hessian", "hybrid_tol", "objective_scaling",
               "objective_scaling_target", "compile", "solver", "ipopt"),
    "object": OBJECT_KEYS,  # [[object]] and [[contact]]: :mod:`.scene_file`
    "contact": CONTACT_KEYS,
}
#: The activation-dynamics entries of ``[muscle]`` at their defaults (written only when
#: one differs, so that a problem without activation dynamics is written as before).
_MUSCLE_DEFAULTS = {k: getattr(MuscleOptions(), k) for k in _SCHEMA["muscle"][4:]}
_ARRAYS = ("torque", "target", "path", "hold", "object", "contact")  # [[torque]], ...
_REQUIRED = {"model": ("name",), "horizon": ("nodes", "dt_s")}
_AXES = "xyz"


# --------------------------------------------------------------------------------------
# finding files
# --------------------------------------------------------------------------------------
def _problems_dir() -> Path:
    """The bundled problem files: ``problems/`` beside the bundled URDFs' folder."""
    return bundled_dir().parent / "problems"


def bundled_problems() -> tuple[str, ...]:
    """Names of the problem files shipped with musclefinger (``grasp``, ...)."""
    return tuple(sorted(p.stem for p in _problems_dir().glob("*.toml")))


def bundled_problem_path(name: str) -> Path:
    """The path of a bundled problem file by name (``"grasp"`` or ``"grasp.toml"``)."""
    names = bundled_problems()
    stem = str(name).removesuffix(".toml")
    if stem not in names:
        raise UnknownNameError("bundled problem", str(name), names)
    return _problems_dir() / f"{stem}.toml"


def _resolve(path_or_name: str | os.PathLike) -> Path:
    """A bundled name (no folder, no ``.toml``) or a path."""
    if not isinstance(path_or_name, (str, os.PathLike)):
        raise ProblemFileError("a problem file is named by a path or a bundled name",
                               field="path", value=path_or_name,
                               valid="a path or one of " + ", ".join(bundled_problems()))
    text = os.fspath(path_or_name)
    if isinstance(path_or_name, str) and not text.endswith(".toml") and "/" not in text \
            and os.sep not in text:
        try:
            return bundled_problem_path(text)
        except UnknownNameError as exc:
            raise ProblemFileError(
                f"{text!r} is neither a bundled problem nor a .toml path", file=text,
                value=text, valid="a path ending in .toml, or one of "
                + ", ".join(bundled_problems()), hint=exc.hint) from exc
    return Path(text)


# --------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------
def load_problem(path_or_bundled_name: str | os.PathLike) -> Problem:
    """Read a problem file (a path, or the name of a bundled one: ``"grasp"``).

    ``Problem.source`` is set to the file, so that relative model and muscle paths resolve
    against its folder (:func:`~.dmocc.load_problem_models`).
    """
    path = _resolve(path_or_bundled_name)
    if not path.exists():
        stem = path.name.removesuffix(".toml")
        raise ProblemFileError("problem file not found", file=path,
                               valid="an existing .toml file, or a bundled name: "
                               + ", ".join(bundled_problems()),
                               hint=f"the bundled one is loaded by its name, {stem!r}"
                               if stem in bundled_problems() else None)
    if path.is_dir():
        raise ProblemFileError("is a folder, not a problem file", file=path,
                               valid="a .toml file")
    return _Reader(path).problem(read_toml(path, ProblemFileError, "problem file"))


def loads_problem(text: str | bytes, source: str | os.PathLike | None = None) -> Problem:
    """Read a problem from TOML text (``source``: the file it stands for, if any)."""
    if not isinstance(text, (str, bytes)):
        raise ProblemFileError("problem text must be a string", file=source, field="text",
                               value=type(text).__name__, valid="str or UTF-8 bytes")
    return _loads(text, None if source is None else Path(source))


def resolve_problem_path(path_or_bundled_name: str | os.PathLike) -> Path:
    """The file a problem is named by: a bundled name (``"grasp"``) or a path (checked to
    exist and to be a file)."""
    path = _resolve(path_or_bundled_name)
    if not path.is_file():
        raise ProblemFileError("problem file not found" if not path.exists()
                               else "is a folder, not a problem file", file=path,
                               valid="an existing .toml file, or a bundled name: "
                               + ", ".join(bundled_problems()))
    return path


def parse_problem_data(text: str | bytes, source: str | os.PathLike | None = None) -> dict:
    """The parsed TOML document of a problem file (size, encoding and nesting checked), not
    yet validated: edit it and pass it to :func:`problem_from_data`."""
    return _parse(text, None if source is None else Path(source))


def problem_from_data(doc: Mapping, source: str | os.PathLike | None = None) -> Problem:
    """A :class:`Problem` from a parsed problem document (every field validated, errors
    naming ``source``)."""
    if not isinstance(doc, Mapping):
        raise ProblemFileError("a problem document is a table", file=source, field="",
                               value=type(doc).__name__, valid="a mapping of tables")
    return _Reader(None if source is None else Path(source)).problem(dict(doc))


def _loads(data: str | bytes, path: Path | None) -> Problem:
    return _Reader(path).problem(_parse(data, path))


def _parse(data: str | bytes, path: Path | None) -> dict:
    """The TOML document of a problem text (:func:`musclefinger.fileio.parse_toml`: size,
    encoding and nesting checked)."""
    return parse_toml(data, ProblemFileError, what="problem file", file=path)


class _Reader:
    """Turns a parsed document into a :class:`Problem`, naming the file in every error."""

    def __init__(self, path: Path | None) -> None:
        self.path = path

    # -- errors ------------------------------------------------------------------------
    def error(self, message: str, field: str, value: Any = None, valid: Any = None,
              hint: str | None = None) -> ProblemFileError:
        return ProblemFileError(message, file=self.path, field=field, value=value,
                                valid=valid, hint=hint)

    @contextmanager
    def at(self, where: str, *owners: str) -> Iterator[None]:
        """Re-raise a validation error of the dataclasses with the file's field path.

        A field named ``owner...`` by a dataclass becomes ``where...`` (first owner that
        matches); other fields are put under ``where``.
        """
        try:
            yield
        except ProblemFileError:
            raise
        except MuscleFingerError as exc:
            field = exc.field
            for owner in owners:
                if isinstance(field, str) and (field == owner or field.startswith(owner + ".")
                                               or field.startswith(owner + "[")):
                    field = where + field[len(owner):]
                    break
            else:
                field = where if field is None else f"{where}.{field}" if where else field
            raise self.error(exc.message, field, exc.value, exc.valid, exc.hint) from exc

    def keys(self, table: Mapping, allowed: tuple[str, ...], where: str) -> None:
        for key in table:
            if key not in allowed:
                guess = closest(key, allowed)
                raise self.error(f"unknown key {key!r} in {where}" if where
                                 else f"unknown table {key!r}",
                                 f"{where}.{key}" if where else key, key,
                                 ", ".join(allowed), f"did you mean {guess!r}?" if guess
                                 else None)

    def table(self, value: Any, where: str, example: str) -> dict:
        if not isinstance(value, dict):
            raise self.error("must be a table", where, value, example)
        return value

    def require(self, table: Mapping, key: str, where: str) -> Any:
        if key not in table:
            guess = closest(key, table)
            raise self.error(f"missing key {key!r}", f"{where}.{key}",
                             valid=f"{where} needs {key} = ...",
                             hint=f"found {guess!r}: misspelt?" if guess else None)
        return table[key]

    def string(self, value: Any, where: str, valid: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.error("must be a non-empty string", where, value, valid)
        return value

    # -- the document ------------------------------------------------------------------
    def problem(self, doc: dict) -> Problem:
        self.keys(doc, tuple(_SCHEMA), "")
        tables = {}
        for name, value in doc.items():
            if name in _ARRAYS:
                if not isinstance(value, list):
                    raise self.error(f"must be an array of tables: write [[{name}]]", name,
                                     value, f"[[{name}]] tables")
                for i, t in enumerate(value):
                    self.table(t, f"{name}[{i}]", f"a [[{name}]] table")
                    self.keys(t, _SCHEMA[name], f"{name}[{i}]")
            else:
                self.table(value, name, f"a [{name}] table")
                if name != "objective":
                    self.keys(value, _SCHEMA[name], name)
            tables[name] = value
        for name, keys in _REQUIRED.items():
            if name not in tables:
                guess = closest(name, [k for k in doc if k not in _SCHEMA])
                raise self.error(f"missing table [{name}]", name,
                                 valid=f"[{name}] with " + ", ".join(keys),
                                 hint=f"found {guess!r}: misspelt?" if guess else None)
            for key in keys:
                self.require(tables[name], key, name)
        if "objective" not in tables:
            raise self.error("missing table [objective]", "objective",
                             valid="[objective] with weights, e.g. forces = 1.0")

        model = tables["model"]
        locked = self.locked(model.get("locked"))
        name = tables.get("problem", {}).get(
            "name", self.path.stem if self.path is not None else "problem")
        muscles = model.get("muscles")
        with self.at("horizon", "horizon"):
            horizon = Horizon(tables["horizon"]["nodes"], tables["horizon"]["dt_s"])
        with self.at("start", "start"):
            start = Start(**tables.get("start", {}))
        torques = []
        for i, t in enumerate(tables.get("torque", [])):
            joint = self.require(t, "joint", f"torque[{i}]")
            with self.at(f"torque[{i}]", f"torques.{joint}", "torques"):
                torques.append(TorqueActuator(joint, self.require(t, "lower", f"torque[{i}]"),
                                              self.require(t, "upper", f"torque[{i}]")))
        terms: list = [self.target(t, i) for i, t in enumerate(tables.get("target", []))]
        terms += self.final(tables.get("final", {}))
        terms += self.joint_bounds(tables.get("joint_bounds"))
        for i, t in enumerate(tables.get("path", [])):
            where = f"path[{i}]"
            with self.at(where, "path"):
                terms.append(FramePathBounds(
                    self.require(t, "frame", where), self.require(t, "lower_m", where),
                    self.require(t, "upper_m", where), t.get("components", "xyz"),
                    t.get("from_s", 0.0)))
        for i, t in enumerate(tables.get("hold", [])):
            where = f"hold[{i}]"
            with self.at(where, "hold"):
                terms.append(ContactHold(self.require(t, "pair", where),
                                         **{k: v for k, v in t.items() if k != "pair"}))
        objective = tables["objective"]
        for k in objective:
            if k not in objective_names():
                guess = closest(k, objective_names())
                raise self.error("unknown objective term", f"objective.{k}", k,
                                 ", ".join(objective_names()),
                                 f"did you mean {guess!r}?" if guess else None)
        with self.at("muscle", "muscle"):
            muscle = MuscleOptions(**tables.get("muscle", {}))
        with self.at("transcription", "transcription"):
            transcription = TranscriptionOptions(**tables.get("transcription", {}))
        guess = self.guess(tables.get("guess", {}), muscles)
        with self.at("solver", "solver"):
            solver = SolverOptions(**tables.get("solver", {}))
        self.string(model["name"], "model.name", "a bundled model name or a URDF path")
        if muscles is not None:
            self.string(muscles, "model.muscles", "a bundled muscle-set name or a TOML path")
        passive = model.get("passive")
        if passive is not None:
            self.string(passive, "model.passive",
                        "a bundled name, a passive-file or muscle-file path, or 'none'")
        objects = []
        for i, t in enumerate(tables.get("object", [])):
            with self.at(f"object[{i}]", "object"):
                objects.append(read_object(t, f"object[{i}]", self.require))
        contacts = []
        for i, t in enumerate(tables.get("contact", [])):
            where = f"contact[{i}]"
            with self.at(f"{where}.law", "law"):
                law = read_law(self.require(t, "law", where), f"{where}.law", self.error)
            with self.at(where, "sphere", "plane", "pair"):
                contacts.append(read_contact(t, where, self.require, self.error, law))
        rename = {"model": "model.name", "muscles": "model.muscles", "name": "problem.name",
                  "torques": "torque", "passive": "model.passive",
                  "model.gravity_m_s2": "model.gravity_m_s2"}
        try:
            return Problem(
                model=model["name"], muscles=muscles, passive=passive,
                torques=tuple(torques), horizon=horizon,
                start=start, terms=tuple(terms), objective=objective, muscle=muscle,
                transcription=transcription, guess=guess, solver=solver, name=name,
                source=None if self.path is None else str(self.path), locked=locked,
                objects=tuple(objects), contacts=tuple(contacts),
                gravity_m_s2=model.get("gravity_m_s2"))
        except MuscleFingerError as exc:
            raise self.error(exc.message, rename.get(exc.field, exc.field), exc.value,
                             exc.valid, exc.hint) from exc

    def locked(self, t: Any) -> dict:
        """``[model] locked``: joint -> a number, or an array of numbers [rad or m]."""
        if t is None:
            return {}
        valid = "a table joint = value [rad or m], e.g. { pip = 0.5 }"
        if not isinstance(t, dict) or not t:
            raise self.error("must be a non-empty table", "model.locked", t, valid)
        for joint, v in t.items():
            vals = v if isinstance(v, list) else [v]
            if not vals or not all(_number(x) and abs(x) < float("inf") for x in vals):
                raise self.error("must be a finite number, or an array of them",
                                 f"model.locked.{joint}", v,
                                 "the joint's value [rad or m] (nq numbers for a joint "
                                 "with more coordinates)")
        return {k: tuple(v) if isinstance(v, list) else v for k, v in t.items()}

    def target(self, t: dict, i: int) -> FrameTarget:
        where = f"target[{i}]"
        frame = self.require(t, "frame", where)
        has_box, has_point = "box_m" in t, "point_m" in t
        if has_box == has_point:
            raise self.error("a target needs either box_m or point_m" if not has_box
                             else "a target has box_m or point_m, not both",
                             where, sorted(k for k in t if k in ("box_m", "point_m")),
                             "box_m = {x = [lo, hi], ...}, or point_m = [...] with "
                             "tolerance_m and components")
        if has_box:
            for key in ("tolerance_m", "components"):
                if key in t:
                    raise self.error(f"{key} belongs to a point target, not a box",
                                     f"{where}.{key}", t[key],
                                     "box_m's axes name the components")
            box = self.table(t["box_m"], f"{where}.box_m",
                             "e.g. {x = [0.070, 0.076], z = [-0.046, -0.040]}")
            if not box:
                raise self.error("a box needs at least one axis", f"{where}.box_m", box,
                                 "e.g. {x = [0.070, 0.076], z = [-0.046, -0.040]}")
            self.keys(box, tuple(_AXES), f"{where}.box_m")
            pairs = {}
            for axis, v in box.items():
                if _number(v):  # a fixed coordinate
                    v = [v, v]
                elif isinstance(v, list) and len(v) == 2 and all(_number(x) for x in v) \
                        and v[0] >= v[1]:
                    raise self.error("the box is empty along this axis", f"{where}.box_m.{axis}",
                                     v, "[lo, hi] with lo < hi (one number fixes the axis)")
                pairs[axis] = v
            with self.at(where, "target"):
                return FrameTarget.box(frame, pairs)
        with self.at(where, "target"):
            return FrameTarget.point(frame, t["point_m"], t.get("tolerance_m", 0.0),
                                     t.get("components", "xyz"))

    def final(self, t: dict) -> list:
        out: list = []
        if "configuration" in t:
            with self.at("final", "final"):
                out.append(FinalConfiguration(t["configuration"], t.get("tolerance", 0.0),
                                              t.get("joints")))
        else:
            for key in ("tolerance", "joints"):
                if key in t:
                    raise self.error(f"{key} applies to a final configuration",
                                     f"final.{key}", t[key],
                                     "final.configuration = [...] beside it")
        if "rest" in t:
            if not isinstance(t["rest"], bool):
                raise self.error("must be true or false", "final.rest", t["rest"],
                                 "true or false")
            if t["rest"]:
                out.append(FinalRest())
        return out

    def joint_bounds(self, t: dict | None) -> list:
        if t is None:
            return []
        source = t.get("source", "model")
        if source not in ("model", "none"):
            guess = closest(str(source), ("model", "none")) if isinstance(source, str) else None
            raise self.error("is not one of the choices", "joint_bounds.source", source,
                             "'model' or 'none'", f"did you mean {guess!r}?" if guess else None)
        ranges = t.get("ranges", {})
        with self.at("joint_bounds", "joint_bounds"):
            return [JointBounds(None if source == "none" else source, ranges)]

    def guess(self, t: dict, muscles: Any) -> Guess:
        act = t.get("activation")
        names = _muscle_names(muscles, self.path) if isinstance(act, dict) else None
        if names is not None:
            for k in act:
                if k not in names:
                    hint = closest(k, names)
                    raise self.error("the muscle set has no such muscle",
                                     f"guess.activation.{k}", k, ", ".join(names),
                                     f"did you mean {hint!r}?" if hint else None)
        with self.at("guess", "guess"):
            g = Guess(**t)
        if names is not None and set(g.activation) == set(names):
            g = Guess(g.kind, tuple(g.activation[k] for k in names), g.torque, g.fit)
        return g


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def muscle_set_file(muscles: Any, source: Path | None) -> Path | None:
    """The muscle-set file a problem names, if it can be found without the model."""
    if not isinstance(muscles, str) or not muscles:
        return None
    if muscles in BUNDLED:
        return bundled_path(muscles, "_muscles.toml")
    path = Path(muscles)
    if not path.is_absolute() and source is not None:
        path = source.parent / path
    return path if path.is_file() else None


def _muscle_names(muscles: Any, source: Path | None) -> tuple[str, ...] | None:
    """The muscle names of the set, in its order (None when its file is not found)."""
    path = muscle_set_file(muscles, source)
    return None if path is None else tuple(m.name for m in read_muscle_file(path))


# --------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------
_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else toml_value(str(k))


def _value(v: Any) -> str:
    """A TOML value: numbers exactly (shortest round-trip repr), inline tables with keys."""
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return toml_value(v)


def _section(lines: list[str], header: str, comment: str,
             entries: list[tuple[str, Any, str]]) -> None:
    lines += ["", f"# {comment}", header]
    for key, value, note in entries:
        text = f"{_key(key)} = {_value(value)}"
        lines.append(f"{text:<40} # {note}" if note else text)


def _box(t: FrameTarget | FramePathBounds) -> dict[str, Any]:
    return {c: (lo if lo == hi else [lo, hi])
            for c, lo, hi in zip(t.components, t.lower_m, t.upper_m, strict=True)}


def dump_problem(problem: Problem) -> str:
    """The problem as TOML text, with comments; :func:`loads_problem` reads it back equal.

    Relative model and muscle paths are written as they are (relative to the file that
    will hold the text); ``source`` is not written.
    """
    if not isinstance(problem, Problem):
        raise ProblemFileError("dump_problem writes a Problem", field="problem",
                               value=type(problem).__name__, valid="Problem")
    p = problem
    lines = [f"# musclefinger problem file: {p.name}",
             "# SI units (m, s, rad, N, N m); see musclefinger.ocp.problem_file for the schema."]
    _section(lines, "[problem]", "a label for results", [("name", p.name, "")])
    model = [("name", p.model, "bundled model name or URDF path")]
    if p.muscles is not None:
        model.append(("muscles", p.muscles, "bundled muscle set or muscle-set TOML"))
    if p.passive is not None:
        model.append(("passive", p.passive, "passive joint properties (or 'none')"))
    if p.locked:
        model.append(("locked", {k: list(v) if isinstance(v, tuple) else v
                                 for k, v in p.locked.items()}, "joints held [rad or m]"))
    if p.gravity_m_s2 is not None:
        model.append(("gravity_m_s2", list(p.gravity_m_s2), "world frame [m/s^2]"))
    _section(lines, "[model]", "the skeleton and its muscle set", model)
    _section(lines, "[horizon]", f"time grid: T = (nodes - 1) dt_s = {p.horizon.duration_s:g} s",
             [("nodes", p.horizon.nodes, "time nodes"), ("dt_s", p.horizon.dt_s, "step [s]")])
    start = [(k, list(getattr(p.start, k)), u) for k, u in
             (("configuration", "q(0)"), ("velocity", "v(0)")) if getattr(p.start, k) is not None]
    if start:
        _section(lines, "[start]", "the state at t = 0", start)
    for t in p.torques:
        bounds = [(k, list(v) if isinstance(v, tuple) else v, "[N m or N]")
                  for k, v in (("lower", t.lower), ("upper", t.upper))]
        _section(lines, "[[torque]]", f"torque actuator on {t.joint}",
                 [("joint", t.joint, "")] + bounds)
    for t in p.terms_of(FrameTarget):
        if all(lo == hi for lo, hi in zip(t.lower_m, t.upper_m, strict=True)):
            entries = [("point_m", list(t.lower_m), "[m]"), ("tolerance_m", 0.0, "[m]"),
                       ("components", t.components, "")]
        else:
            entries = [("box_m", _box(t), "[lo, hi] per world axis [m]")]
        _section(lines, "[[target]]", f"{t.frame} at the final node",
                 [("frame", t.frame, "")] + entries)
    final = []
    for t in p.terms_of(FinalConfiguration):
        final += [("configuration", list(t.configuration), "q at the final node"),
                  ("tolerance", t.tolerance, "per tangent component [rad or m]")]
        if t.joints is not None:
            final.append(("joints", list(t.joints), ""))
    if final or p.final_rest:
        _section(lines, "[final]", "conditions at the final node",
                 [("rest", p.final_rest, "zero final momentum")] + final)
    for t in p.terms_of(JointBounds):
        jb = [("source", t.source or "none", "URDF ranges, or none")]
        if t.ranges:
            jb.append(("ranges", {k: list(v) for k, v in t.ranges.items()}, "[rad or m]"))
        _section(lines, "[joint_bounds]", "joint ranges at every node after the first", jb)
    for t in p.terms_of(FramePathBounds):
        _section(lines, "[[path]]", f"{t.frame} in a box at every node after the first",
                 [("frame", t.frame, ""), ("components", t.components, ""),
                  ("lower_m", list(t.lower_m), "[m]"), ("upper_m", list(t.upper_m), "[m]")]
                 + ([("from_s", t.from_s, "from this time on [s]")] if t.from_s else []))
    for t in p.terms_of(ContactHold):
        _section(lines, "[[hold]]", f"contact {t.pair} held", [
            ("pair", t.pair, ""), ("from_s", t.from_s, "from this time on [s]"),
            ("min_normal_force_n", t.min_normal_force_n, "at every step's midpoint [N]"),
            ("friction_margin", t.friction_margin, "|F_f| <= (1 - margin) mu_s F_n")])
    for header, comment, entries in scene_sections(p.objects, p.contacts):
        _section(lines, header, comment, entries)
    _section(lines, "[objective]", "weights of the registered objective terms (dimensionless)",
             [(k, w, "") for k, w in p.objective.items()])
    m = p.muscle
    mus = [("smooth", m.smooth, "C2 Hill curves"), ("rate_limit", m.rate_limit,
            "|dA| <= h / tau"), ("rule", m.rule, "CC state between nodes")]
    if m.max_shortening is not None:
        mus.append(("max_shortening", m.max_shortening, "v_CC >= max_shortening v_max"))
    dynamics = [("activation_dynamics", m.activation_dynamics, "excitations as the controls"),
                ("activation_rule", m.activation_rule, "a step of the activation dynamics"),
                ("tau_activation_s", m.tau_activation_s, "tau_a [s]"),
                ("tau_deactivation_s", m.tau_deactivation_s, "tau_d [s]"),
                ("activation_smoothing", m.activation_smoothing, "b of tanh(b (e - a))")]
    if any(v != _MUSCLE_DEFAULTS[k] for k, v, _ in dynamics):  # else the file as before
        mus += [d for d in dynamics if d[1] is not None]  # unset constants: no entry
    if m.elastic != _MUSCLE_DEFAULTS["elastic"]:
        mus.append(("elastic", m.elastic, "SEC and PEC: nodal forces, or springs in L_d"))
    if m.model != _MUSCLE_DEFAULTS["model"]:
        mus.append(("model", m.model, "the muscle model (maas2011: the paper's [CC])"))
    _section(lines, "[muscle]", "muscle discretisation", mus)
    _section(lines, "[transcription]", "the skeleton's constraints",
             [("momenta", p.transcription.momenta,
               "discrete momenta as variables" + (f" above {AUTO_MOMENTA_NODES} nodes"
                                                  if p.transcription.momenta == "auto" else ""))])
    g = p.guess
    guess = [("kind", g.kind, "")]
    if g.activation is not None:
        names = _muscle_names(p.muscles, None) if isinstance(g.activation, tuple) else None
        note = ", ".join(names) if names and len(names) == len(g.activation) else ""
        guess.append(("activation", g.activation if isinstance(g.activation, Mapping)
                      else list(g.activation), note))
    if g.torque is not None:
        guess.append(("torque", list(g.torque), "[N m or N]"))
    if g.fit:
        guess.append(("fit", True, "activations chosen to meet the terms"))
    _section(lines, "[guess]", "initial guess", guess)
    s = p.solver
    _section(lines, "[solver]", "NLP solver", [
        (k, getattr(s, k), "") for k in _SCHEMA["solver"] if k != "ipopt"])
    if s.ipopt:
        _section(lines, "[solver.ipopt]", "further IPOPT options",
                 [(k, v, "") for k, v in s.ipopt.items()])
    return "\n".join(lines) + "\n"


def save_problem(problem: Problem, path: str | os.PathLike) -> Path:
    """Write :func:`dump_problem`'s text to a file (atomically)."""
    return atomic_write_text(Path(path), dump_problem(problem))

