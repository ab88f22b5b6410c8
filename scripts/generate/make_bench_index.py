"""Write ``docs/bench/README.md``: the index of the committed benchmark results.

``docs/bench/`` keeps one current JSON file per benchmark (and per battery of the DMOCC
benchmark): the latest run of the current code, written by the command listed here.
Runs of settings that were measured and not adopted, and runs superseded by a later one,
are not kept in the folder; git keeps them, and the index lists each with the commit that
holds it (``git show COMMIT:docs/bench/FILE``), which is also how the README and the
docstrings cite them.

The commit of a current file is the last commit that wrote it (read from ``git log``), so
rerun this script after committing a new run:

    python scripts/generate/make_bench_index.py            # write docs/bench/README.md
    python scripts/generate/make_bench_index.py --check    # exit 1 if it is out of date

``tests/scripts/test_bench_index.py`` checks that the index names exactly the files of the folder.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from musclefinger.fileio import sync_generated

REPO = Path(__file__).resolve().parents[2]
BENCH = REPO / "docs" / "bench"

#: The current files: (file, what it measures, the command that writes it).
CURRENT = (
    ("main_job.json", "the main job (`musclefinger solve grasp`), cold and warm, with a C "
     "compiler", "python scripts/bench/bench_main_job.py --out docs/bench/main_job.json"),
    ("main_job_nocompiler.json", "the main job without a C compiler (CasADi's virtual "
     "machine)", "python scripts/bench/bench_main_job.py --no-compiler "
     "--out docs/bench/main_job_nocompiler.json"),
    ("ocp.json", "the DMOCC battery (grasp N = 26-501, target grid, objectives, "
     "rest to rest, swing-ups): status, iterations, times",
     "python scripts/bench/bench_ocp.py --out docs/bench/ocp.json"),
    ("ocp_quick.json", "the DMOCC quick battery (grasp N = 26, 51; swing-ups)",
     "python scripts/bench/bench_ocp.py --battery quick --out docs/bench/ocp_quick.json"),
    ("ocp_large.json", "the grasp at N = 1001 (zero start multipliers, and IPOPT's own "
     "start)", "python scripts/bench/bench_ocp.py --battery large --only grasp_N1001 "
     "grasp_N1001_ipopt_default --out docs/bench/ocp_large.json"),
    ("sensitivity.json", "the battery's iteration counts from perturbed starts (4 seeds, "
     "1e-12)", "python scripts/bench/bench_sensitivity.py --out docs/bench/sensitivity.json"),
    ("stages.json", "the stage functions of the grasp at N = 101 in the virtual machine",
     "python scripts/bench/bench_stages.py --out docs/bench/stages.json"),
    ("integrators.json", "forward integrators: cost per step, memory, largest stable step",
     "python scripts/bench/bench_integrators.py > docs/bench/integrators.json"),
    ("contact.json", "contact in the forward integrators: a muscle-driven finger pressing a "
     "ball on a table (cost per step, fallbacks, forces, balances) and a frictional "
     "collision of two spheres (momentum drift, against rk45)",
     "python scripts/bench/bench_contact.py --out docs/bench/contact.json"),
    ("index7.json", "the seven-muscle index finger's problems",
     "python scripts/bench/bench_index7.py --out docs/bench/index7.json"),
    ("fatrop.json", "FATROP against IPOPT on the lifted DEL swing-ups",
     "python scripts/bench/bench_fatrop.py --out docs/bench/fatrop.json"),
    ("mjcf.json", "MJCF tendon lengths and moment arms against MuJoCo; the CasADi form's "
     "size", "python scripts/bench/bench_mjcf.py > docs/bench/mjcf.json"),
    ("mjcf_forward.json", "myoHand's forward experiment in the virtual machine",
     "python scripts/bench/bench_mjcf.py --forward-only --no-compile "
     "> docs/bench/mjcf_forward.json"),
    ("hand.json", "the forward step block by block from the finger to myoHand (set-up, "
     "kinematics, tendon paths, DEL residual and Jacobian, Newton iterations, the run's "
     "split, expression sizes) against MuJoCo's Euler step; the OCP's stage functions",
     "python scripts/bench/bench_hand.py --out docs/bench/hand.json"),
    ("myohand_pinch.json", "the myoHand pinch (`examples/myohand_pinch.toml`)",
     "python scripts/bench/bench_myohand_pinch.py > docs/bench/myohand_pinch.json"),
    ("sweep.json", "`musclefinger sweep` on Dask: 1 and 2 workers",
     "python scripts/bench/bench_sweep.py --out docs/bench/sweep.json"),
    ("elastic.json", "the muscles' elastic elements as nodal forces or as springs in L_d: "
     "forward steps and accuracy, energy drift over 1e5 steps, the bundled muscle problems "
     "at their step and at 2 ms with the step map's stability",
     "python scripts/bench/bench_elastic.py --out docs/bench/elastic.json"),
    ("elastic_degroote2016.json", "the same battery with De Groote et al. (2016)'s muscles "
     "(the sets' [CC] muscles mapped; forward steps and the bundled muscle problems in both "
     "forms, without the energy drift)",
     "python scripts/bench/bench_elastic.py --sections forward ocp --muscle-model "
     "degroote2016 --out docs/bench/elastic_degroote2016.json"),
    ("index7_flexion.json", "index7's free flexion in 150 and 400 ms: the optimum and its "
     "coordination beside measured free flexion",
     "python scripts/bench/bench_index7_flexion.py --out docs/bench/index7_flexion.json"),
)

#: Runs no longer in the folder: (file, commit that holds it, what it was).
REMOVED = (
    ("main_job_paper_guess.json", "34f7ecb", "the main job from the paper's guess, "
     "unscaled (`examples/grasp_paper_guess.toml`)"),
    ("main_job_nocompiler_rerun.json", "81d74a6", "an earlier rerun of the main job "
     "without a compiler"),
    ("main_job_scaled.json", "b137b6f", "the main job of an earlier release"),
    ("ocp_momenta.json", "34f7ecb", "the battery with the discrete momenta as variables"),
    ("ocp_grasp_momenta_scaling.json", "34f7ecb", "the grasp N = 26-1001 with the momenta"),
    ("ocp_grasp_N1001.json", "81d74a6", "the grasp N = 1001, positions only"),
    ("ocp_paper_guess.json", "34f7ecb", "the battery from the paper's guess, unscaled"),
    ("ocp_passive.json", "34f7ecb", "the battery with the finger's passive properties"),
    ("ocp_passive_unfitted.json", "b7b5705", "the same, unfitted guess, objective "
     "scaled to 3"),
    ("ocp_scaled.json", "304eb60", "the battery with the objective scaled to 3, no fit"),
    ("ocp_guess_fit.json", "0376b3e", "the battery with the fitted guess, unscaled"),
    ("ocp_guess_fit_momenta.json", "b735640", "the same with the momenta"),
    ("ocp_target_1.json", "b7b5705", "fitted guess, objective scaled to 1"),
    ("ocp_target_1.5.json", "b7b5705", "fitted guess, objective scaled to 1.5"),
    ("ocp_target_3.json", "b7b5705", "fitted guess, objective scaled to 3"),
    ("ocp_target_10.json", "b7b5705", "fitted guess, objective scaled to 10"),
    ("ocp_bound_mult_mu_based.json", "7e82366", "IPOPT `bound_mult_init_method = "
     "mu-based`"),
    ("ocp_bound_mult_mu_based_cmi0.json", "0376b3e", "the same with "
     "`constr_mult_init_max = 0`"),
    ("ocp_neg_curv_hard.json", "0376b3e", "IPOPT `neg_curv_test_tol = 1e-12`"),
    ("sensitivity_paper_guess.json", "b7b5705", "start sensitivity, the paper's guess"),
    ("sensitivity_guess_fit.json", "0376b3e", "start sensitivity, fitted guess, unscaled"),
    ("sensitivity_target_3.json", "b7b5705", "start sensitivity, objective scaled to 3"),
    ("sensitivity_momenta.json", "ed425c9", "start sensitivity with the momenta"),
    ("sensitivity_passive.json", "34f7ecb", "start sensitivity with passive properties"),
    ("sensitivity_passive_unfitted.json", "b7b5705", "the same, unfitted, scaled to 3"),
    ("sensitivity_mu_init_1e-4.json", "6a38a2e", "start sensitivity, IPOPT `mu_init = "
     "1e-4`"),
    ("sensitivity_mu_init_1e-5.json", "6a38a2e", "start sensitivity, IPOPT `mu_init = "
     "1e-5`"),
    ("sensitivity_alpha_for_y.json", "d80a336", "start sensitivity, IPOPT `alpha_for_y = "
     "min-dual-infeas`"),
    ("sensitivity_nlp_scaling_none.json", "d80a336", "start sensitivity, IPOPT "
     "`nlp_scaling_method = none`"),
    ("index7_guess_fit.json", "b735640", "the index7 problems with fitted guesses"),
    ("mjcf_forward_compiled.json", "f2482d5", "myoHand's forward experiment, compiled"),
    ("sweep_earlier.json", "a019c34", "an earlier sweep run"),
)


def last_commit(path: Path) -> str:
    """The short hash of the last commit that wrote ``path`` ('uncommitted' if none)."""
    try:
        cmd = ["git", "log", "-1", "--follow", "--diff-filter=AM", "--format=%h %cs", "--",
               str(path)]
        out = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return out.strip() or "uncommitted"


def prepare() -> str:
    """The index's Markdown text."""
    lines = [
        "# Benchmark results",
        "",
        "One current file per benchmark: the latest run of the current code, written by the",
        "command beside it (run from the repository's root, on a quiet machine; times vary",
        "1.5-2x between days, so ratios are taken within one run). Written by",
        "`python scripts/generate/make_bench_index.py`; do not edit by hand.",
        "",
        "| file | measures | command | committed in |",
        "|---|---|---|---|",
    ]
    for name, what, command in CURRENT:
        lines.append(f"| [`{name}`]({name}) | {what} | `{command}` | "
                     f"{last_commit(BENCH / name)} |")
    lines += [
        "",
        "## Runs kept in git only",
        "",
        "Settings measured and not adopted, and runs superseded by a later one. The README and",
        "the docstrings cite them as `COMMIT:docs/bench/FILE`; `git show COMMIT:docs/bench/FILE`",
        "prints one.",
        "",
        "| file | commit | what it measured |",
        "|---|---|---|",
    ]
    lines += [f"| `{name}` | {commit} | {what} |" for name, commit, what in REMOVED]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Write the index (atomically), or with ``--check`` compare it with the committed one."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the index is stale")
    args = ap.parse_args(argv)
    differ = sync_generated({"README.md": prepare()}, BENCH, check=args.check)
    if args.check:
        print("docs/bench/README.md is out of date" if differ else "up to date")
        return 1 if differ else 0
    print("wrote docs/bench/README.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
