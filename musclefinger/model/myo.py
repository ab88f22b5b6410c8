"""MyoSuite's hand models by name, from the ``myo-sim`` wheel (the optional ``myo`` extra).

``myofinger`` is the wheel's legacy finger (``models/legacy/finger/myofinger_v0.xml``;
its maintainers call it a dummy, non-physiological model). ``myohand`` has no static
file since myo-sim 0.2.0: it is assembled with ``myo_sim.load_spec("myohand")`` (a MuJoCo
``MjSpec``) and written once, as flat MJCF, to the cache folder
(``$MUSCLEFINGER_CACHE_DIR`` or ``~/.cache/musclefinger``, under
``myo/<version>-<hash of the installation folder>/``: its mesh paths point into that
installation).
Nothing of the wheel is copied into this package; both are Apache-2.0 (derived from
MoBL-ARMS and 2nd-Hand).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
import tempfile
import warnings
from pathlib import Path

from ..codegen import cache_dir
from ..errors import MissingDependencyError, UnknownNameError
from ..fileio import atomic_write_text

__all__ = ["MYO_MODELS", "myo_model_path", "myo_available"]

MYO_MODELS = ("myofinger", "myohand")
MYO_HINT = "install the optional extra: pip install 'musclefinger[myo]'"


def myo_available() -> bool:
    """Whether the ``myo-sim`` wheel is installed."""
    try:
        importlib.metadata.version("myo-sim")
    except importlib.metadata.PackageNotFoundError:
        return False
    return True


def _cache_root() -> Path:
    """The package's cache folder (:func:`musclefinger.codegen.cache_dir`); with the disk
    cache turned off (``MUSCLEFINGER_CACHE_DIR=""``) a per-user temporary folder, since the
    flat file must exist for MuJoCo and Pinocchio to read it."""
    folder = cache_dir()
    return folder if folder is not None else \
        Path(tempfile.gettempdir()) / f"musclefinger-{os.getuid()}"


def myo_model_path(name: str) -> Path:
    """The MJCF file of a MyoSuite model by name (``"myofinger"``, ``"myohand"``)."""
    if name not in MYO_MODELS:
        raise UnknownNameError("MyoSuite model", name, MYO_MODELS)
    if not myo_available():
        raise MissingDependencyError(
            f"{name!r} comes from MyoSuite's myo-sim wheel, which is not installed",
            value=name, valid=", ".join(MYO_MODELS), hint=MYO_HINT)
    import myo_sim

    root = Path(myo_sim.__file__).resolve().parent / "models"
    if name == "myofinger":
        return root / "legacy" / "finger" / "myofinger_v0.xml"
    version = importlib.metadata.version("myo-sim")
    # the flat XML names its meshes by absolute path into this installation: key it on
    # the installation too, so a removed or moved environment is never referenced
    where = hashlib.sha256(str(root).encode()).hexdigest()[:12]
    out = _cache_root() / "myo" / f"{version}-{where}" / f"{name}.xml"
    if not out.is_file():
        import mujoco

        # myo-sim attaches its fragments with an empty prefix, which MuJoCo warns about:
        # as a Python warning (ignored here) and, unless a warning handler is installed,
        # in a MUJOCO_LOG.TXT it writes into the working directory (a handler that drops
        # the message for the call writes none)
        previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(lambda message: None)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                xml = myo_sim.load_spec(name).to_xml()
        finally:
            mujoco.set_mju_user_warning(previous)
        atomic_write_text(out, xml)
    return out
