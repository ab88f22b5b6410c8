"""``docs/bench/``: its index names exactly its files, and every citation of a run resolves.

The index (``docs/bench/README.md``, written by ``scripts/generate/make_bench_index.py``)
lists the current files with the command that writes each and the runs kept in git only
with their commit. Checked against the folder itself and against the text of the README,
the package, the scripts and the example files: a citation ``docs/bench/FILE`` names a
file of the folder, a citation ``COMMIT:docs/bench/FILE`` a run of the index's removed
list with that commit.
"""

from __future__ import annotations

import re
from pathlib import Path

from scripts_loader import load_script

REPO = Path(__file__).resolve().parents[2]
BENCH = REPO / "docs" / "bench"
CITATION = re.compile(r"(?:\b([0-9a-f]{7,40}):)?docs/bench/([A-Za-z0-9_.*-]+\.(?:json|toml))")


def _index():
    return load_script("make_bench_index")


def test_index_names_exactly_the_files_of_the_folder():
    index = _index()
    current = {name for name, _, _ in index.CURRENT}
    on_disk = {p.name for p in BENCH.iterdir() if p.name != "README.md"}
    assert current == on_disk
    assert not current & {name for name, _, _ in index.REMOVED}
    text = (BENCH / "README.md").read_text(encoding="utf-8")
    for name in current | {name for name, _, _ in index.REMOVED}:
        assert f"`{name}`" in text, f"{name} missing from docs/bench/README.md"


def test_each_command_runs_a_script_of_the_repository_and_writes_its_file():
    for name, _, command in _index().CURRENT:
        script = command.split()[1]
        assert (REPO / script).is_file(), command
        assert command.endswith(f"docs/bench/{name}"), command


def _cited_texts():
    folders = ("musclefinger", "scripts", "examples", "models", "docs", "tests")
    files = [REPO / "README.md", REPO / "CHANGELOG.md"]
    for folder in folders:
        files += [p for p in (REPO / folder).rglob("*")
                  if p.suffix in (".py", ".md", ".toml") and p.is_file()]
    return [p for p in files if p != BENCH / "README.md" and p.name != "test_bench_index.py"]


def test_every_citation_of_a_run_resolves():
    removed = {(name, commit) for name, commit, _ in _index().REMOVED}
    removed_patterns = {name for name, _ in removed}
    bad = []
    for path in _cited_texts():
        for commit, name in CITATION.findall(path.read_text(encoding="utf-8")):
            if commit:
                names = [n for n in removed_patterns if Path(n).match(name)]
                ok = bool(names) and all((n, commit) in removed for n in names)
            else:
                ok = (BENCH / name).is_file()
            if not ok:
                bad.append(f"{path.relative_to(REPO)}: {commit + ':' if commit else ''}"
                           f"docs/bench/{name}")
    assert not bad, "citations that name no file or run of docs/bench/README.md:\n" + \
        "\n".join(bad)
