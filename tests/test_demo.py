import re

from egotrav.demo import run_demo


def test_demo_writes_a_report_whose_pictures_all_exist(tmp_path):
    report = run_demo(tmp_path / "demo", budget_minutes=0.25)
    text = report.read_text()
    pictures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert len(pictures) >= 3
    for picture in pictures:
        assert (report.parent / picture).stat().st_size > 10_000
    assert "3D" in text and "footsteps" in text and "CamVid" in text
    assert (report.parent / "model.onnx").stat().st_size > 1_000_000
    assert (report.parent / "eval_gopro" / "metrics.json").is_file()
