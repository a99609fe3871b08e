import contextlib
import re
import shutil
import sys
from html.parser import HTMLParser

import numpy as np
import pytest

from egotrav import cli, demo
from egotrav.config import DemoConfig, PosesConfig, load_profile
from egotrav.demo import HELD_OUT, DemoResult, run_demo
from egotrav.errors import Failed
from egotrav.evaluate.metrics import Counts
from egotrav.evaluate.report import EvaluateReport, Scores
from egotrav.io.poses_report import PosesReport
from egotrav.train.loop import TrainReport

#: Enough optimiser steps from scratch for a model that finds the sidewalk (fewer predict nothing traversable).
STEPS = 20
#: The demo's config with 128 px training crops instead of 240 px: training was most of this test's time.
SMALLER = DemoConfig(train=DemoConfig().train.model_copy(update={"image_size": 128}))


class References(HTMLParser):
    """Every image source and link target of an HTML page."""

    def __init__(self):
        super().__init__()
        self.images, self.links = [], []

    def handle_starttag(self, tag, attrs):
        attributes = dict(attrs)
        if tag == "img":
            self.images.append(attributes["src"])
        elif tag == "a":
            self.links.append(attributes["href"])


def test_demo_report_opens_with_every_picture_a_rerun_reuses_the_stages_and_a_blind_model_fails(tmp_path,
                                                                                                  monkeypatch,
                                                                                                  gopro_poses,
                                                                                                  walk_dataset):
    # The demo's poses stage is `egotrav poses` of the walk at default flags and its labels stage annotates
    # the walk's keyframes from those poses: the session ran both already (two and a half minutes of the
    # suite), so their folders stand in for the stages here.
    session_poses, _ = gopro_poses
    walk = demo.DEFAULT_DATA / "gopro_max_walk" / "max-heromode.mp4"

    def the_session_poses(recording, out, config):
        assert recording.path == walk and config == PosesConfig()
        shutil.copytree(session_poses, out)
        return PosesReport.read(out)

    def the_session_labels(posed, out, profile, *, overlays):
        assert posed.recording.path == walk and profile == load_profile("urban") and overlays == out / "overlays"
        shutil.copytree(walk_dataset[0], out)
        return walk_dataset[1]

    monkeypatch.setattr(demo, "run_poses", the_session_poses)
    monkeypatch.setattr(demo, "run_annotate", the_session_labels)
    result = run_demo(tmp_path / "demo", steps=STEPS, config=SMALLER)
    page = result.page
    assert page.name == "report.html" and result.notes == ()
    references = References()
    references.feed(page.read_text())
    assert len(references.images) >= 10
    for picture in references.images:
        assert (page.parent / picture).stat().st_size > 10_000, picture
    for link in references.links:
        assert (page.parent / link).is_file(), link
    markdown = (page.parent / "report.md").read_text()
    assert set(re.findall(r"!\[[^\]]*\]\(([^)]+)\)", markdown)) == set(references.images)
    for text in ("telemetry", "footsteps", "CamVid", "grid map", "facebook/sam-vit-huge", "| ran |",
                 f"{STEPS} optimiser steps"):
        assert text in markdown
    assert "Error" not in markdown
    assert (page.parent / "model.onnx").stat().st_size > 1_000_000
    assert (page.parent / "plan" / "path.csv").is_file() and (page.parent / "map" / "map.npz").is_file()

    again = run_demo(tmp_path / "demo", steps=STEPS, config=SMALLER).page  # every stage read back, none run again
    assert "| reused |" in (again.parent / "report.md").read_text()
    assert "| ran |" not in (again.parent / "report.md").read_text()

    # The same run scored as a model that calls nothing traversable: an error, not a row of zeros.
    (tmp_path / "demo" / "stages" / "evaluate.json").unlink()
    blind = EvaluateReport(**Counts().add(np.zeros((4, 4)), np.full((4, 4), 255, np.uint8)).summary())
    monkeypatch.setattr(demo, "run_evaluate", lambda *args, **kwargs: blind)
    with pytest.raises(Failed, match="no traversable pixel"):
        run_demo(tmp_path / "demo", steps=STEPS, config=SMALLER)
    markdown = (page.parent / "report.md").read_text()
    assert "Error: the estimator predicts no traversable pixel" in markdown
    assert f"| {HELD_OUT} | 1 | no pixel predicted traversable |" in markdown  # not a row of 0.000
    assert "| ONNX export |" not in markdown and "Not built" in markdown


def test_a_time_budget_that_cut_training_short_is_a_note_and_a_blind_model_an_error():
    image, label = np.zeros((2, 2)), np.full((2, 2), 255, np.uint8)
    blind = Scores(**Counts().add(image, label).add(image, label).summary())  # 2 images, none seen traversable
    training = TrainReport(epochs_run=1, steps=12, stopped_by="time_budget", best_val_loss=None, train_samples=8,
                           teacher_samples=0, val_samples=2, left_out=0, world_size=1)
    config = DemoConfig(train=DemoConfig().train.model_copy(update={"time_budget_s": 30.0}))
    notes, error = demo._verdict(training, blind, config)
    assert notes == [f"the time budget of 30 s cut training short after 12 of {config.train.steps} steps: this "
                     "model is not the one another machine trains"]
    assert error.startswith("the estimator predicts no traversable pixel on the 2 held-out")
    seeing = blind.model_copy(update={"predicted_traversable": 1})
    assert demo._verdict(training.model_copy(update={"stopped_by": "steps"}), seeing, config) == ([], None)


@pytest.mark.parametrize("outcome", ["note", "failed"])
def test_the_demo_verb_prints_the_notes_and_exits_1_on_a_failed_check(outcome, tmp_path, monkeypatch, capsys):
    given = {}

    def fake(out, data, fresh, config):
        given.update(config=config)
        if outcome == "failed":
            raise Failed("the estimator predicts no traversable pixel")
        return DemoResult(tmp_path / "report.html", ("the time budget cut training short",))

    monkeypatch.setattr(demo, "run_demo", fake)
    monkeypatch.setattr(sys, "argv", ["egotrav", "demo", "--out", str(tmp_path), "--steps", "7", "--time-budget", "9"])
    with pytest.raises(SystemExit) if outcome == "failed" else contextlib.nullcontext() as stopped:
        cli.main()
    captured = capsys.readouterr()
    assert (given["config"].train.steps, given["config"].train.time_budget_s) == (7, 9.0)
    if outcome == "failed":
        assert stopped.value.code == 1
        assert captured.err.strip() == "egotrav: the estimator predicts no traversable pixel"
    else:
        assert "note: the time budget cut training short" in captured.out and "report:" in captured.out
