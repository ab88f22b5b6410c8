"""Regenerate the README's pictures from a real run of the main job.

Solves the default grasp (or reads an existing result folder with ``--from DIR``), copies
its fingertip and muscle plots to ``docs/figures/`` and renders one frame of its
``animation.html`` with headless Chromium (Debian's ``chromium``):

    python scripts/generate/make_readme_figures.py                 # solve, then draw
    python scripts/generate/make_readme_figures.py --from results/grasp
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
FIGURES = REPO / "docs" / "figures"


def prepare(result_dir: Path | None = None) -> Path:
    """A result folder of the grasp: the given one, or a fresh solve of the default."""
    if result_dir is not None:
        return Path(result_dir)
    from musclefinger.runs import run_grasp

    out = REPO / "results" / "grasp"
    run_grasp(None, out)
    return out


def render_frame(html: Path, png: Path, fragment: str = "#t=2.0", size=(900, 650)) -> Path:
    """Screenshot of an animation page at a playback time (seconds, after the '#t=')."""
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        raise SystemExit("headless Chromium not found: apt-get install chromium")
    with tempfile.TemporaryDirectory() as profile:
        cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu",
               "--enable-unsafe-swiftshader", "--disable-background-networking",
               "--disable-component-update", "--disable-sync", "--no-first-run",
               "--hide-scrollbars", f"--user-data-dir={profile}", f"--screenshot={png}",
               f"--window-size={size[0]},{size[1]}", "--virtual-time-budget=2000",
               html.resolve().as_uri() + fragment]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True)
        try:
            proc.communicate(timeout=90)
        finally:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    return png


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="src", type=Path, default=None,
                    help="an existing result folder of `musclefinger solve grasp`")
    args = ap.parse_args(argv)
    src = prepare(args.src)
    FIGURES.mkdir(parents=True, exist_ok=True)
    for name in ("fingertip.png", "muscles.png"):
        shutil.copyfile(src / name, FIGURES / f"grasp_{name}")
    render_frame(src / "animation.html", FIGURES / "grasp_animation.png")
    print(f"wrote {FIGURES}")


if __name__ == "__main__":
    main()
