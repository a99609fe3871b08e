"""The README's commands work as written.

Every `sh` block runs, in the README's order, in one fresh interpreter (tests/scratch.py) whose working
folder holds the bundled `data/` and whose HOME and TMPDIR are scratch folders, with smaller training
settings (a few steps, 64 px) so the suite stays short; nothing may appear outside out/ and egotrav's cache,
and the data must be left as it was. Four commands are not run again here because a session fixture ran the
very same one: the GoPro walk's and KITTI's `egotrav poses` and the walk's `egotrav annotate` (their folders
are copied in; the annotate fixture calls the library as the verb does, and tests/test_cli_bad_input.py runs
the verb itself), and the quick benchmark (its rows are copied in, and the README's benchmark commands then
resume them). `egotrav demo` is run by tests/test_demo.py. `egotrav review` is started, asked for its page
and stopped. `text` blocks (your own files, hub weights) are parsed: the verb exists and every option is one
of its own.
"""

import re
import shlex
import shutil
import urllib.request
from pathlib import Path

import click
import pytest
import typer

from egotrav.cli import app

from .conftest import KITTI_POSES
from .scratch import files, review_server, run_verbs, scratch_env, written_outside

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
#: Training in the README takes minutes; here the same commands train two steps of 8 at 64 px (6 steps of the
#: default 48 took 35 s of this test's 120 alone).
SMALL_TRAINING = {"--steps": "2", "--batch-size": "8", "--image-size": "64"}


def commands(kind: str) -> list[list[str]]:
    """The egotrav invocations of the README's ```KIND blocks, as argument lists, in order."""
    found = []
    for block in re.findall(rf"```{kind}\n(.*?)```", README.read_text(), flags=re.S):
        for line in block.replace("\\\n", " ").splitlines():
            words = shlex.split(line, comments=True)
            if "egotrav.cli" in words:  # torchrun ... -m egotrav.cli VERB ...
                words = ["egotrav", *words[words.index("egotrav.cli") + 1 :]]
            if words and words[0] == "egotrav":
                found.append(words[1:])
    return found


def test_the_readme_shows_every_verb():
    verbs = {words[0] for words in commands("sh") + commands("text") if words}
    wanted = {name for name, command in typer.main.get_command(app).commands.items() if not command.hidden}
    assert wanted <= verbs, f"verbs without an example in the README: {sorted(wanted - verbs)}"


@pytest.mark.parametrize("words", commands("sh") + commands("text"), ids=shlex.join)
def test_a_readme_command_parses(words):
    assert "..." not in words and not any(w.startswith("[") for w in words), "not a command a shell can run"
    group = typer.main.get_command(app)
    parent = group.make_context("egotrav", list(words))
    while isinstance(group, click.Group):
        name, group, args = group.resolve_command(parent, [*parent._protected_args, *parent.args])
        assert group is not None, f"no verb {name!r}"
        parent = group.make_context(name, args, parent=parent)  # raises on an unknown or missing option


def option(words: list[str], name: str) -> str | None:
    return words[words.index(name) + 1] if name in words else None


def smaller(words: list[str]) -> list[str]:
    """`train` with SMALL_TRAINING's values in place of (or beside) the README's."""
    if words[0] != "train":
        return words
    words = list(words)
    for name, value in SMALL_TRAINING.items():
        if name in words:
            words[words.index(name) + 1] = value
        else:
            words += [name, value]
    return words


def serve_once(words: list[str], folder: Path, env: dict) -> None:
    """`egotrav review ...` on another free port: its page answers, then it is stopped."""
    args = [*words[1 : words.index("--port")], *words[words.index("--port") + 2 :]]
    with review_server(args, folder, env, attempts=100) as url, urllib.request.urlopen(f"{url}/", timeout=2) as page:
        assert page.status == 200 and b"<html" in page.read().lower()


def test_every_sh_command_runs_as_written(tmp_path, gopro_poses, kitti_poses, walk_dataset, benchmark_table):
    scratch = tmp_path / "scratch"
    cwd, env = scratch / "cwd", scratch_env(scratch)
    (cwd / "data").symlink_to(ROOT / "data")
    data = files(ROOT / "data")
    verbs, review = [], None
    for words in commands("sh"):
        verb = words[0]
        if verb == "demo":
            continue  # tests/test_demo.py runs it
        if verb == "poses" and words[1:2] == ["data/gopro_max_walk/max-heromode.mp4"] and len(words) == 4:
            shutil.copytree(gopro_poses[0], cwd / option(words, "--out"))  # the fixture ran this command
            continue
        if verb == "poses" and words[1:-2] == KITTI_POSES:
            shutil.copytree(kitti_poses[0], cwd / option(words, "--out"))  # so did this one's
            continue
        if words == ["annotate", "--poses", "out/poses", "--out", "out/dataset", "--overlays"]:
            shutil.copytree(walk_dataset[0], cwd / "out/dataset")  # the fixture's run of the same
            continue
        if verb == "benchmark":
            shutil.copytree(benchmark_table, cwd / option(words, "--out"))  # the rows resume from here
            words = [*words, "--quick"] if "--quick" not in words else words
        if verb == "review":
            review = words  # started once the dataset it shows is written
            continue
        verbs.append(smaller(words))
    ran = run_verbs(verbs, scratch)
    print("\n".join(ran))
    assert len(ran) == len(verbs) >= 14, ran
    serve_once(review, cwd, env)
    elsewhere = written_outside(scratch, "cwd/out", "cwd/data")
    assert not elsewhere, f"written outside out/: {elsewhere}"
    assert files(ROOT / "data") == data, "the bundled data was changed"
