import re
import time
from html.parser import HTMLParser

from egotrav.demo import run_demo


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


def test_demo_report_opens_with_every_picture_and_a_second_run_reuses_the_stages(tmp_path):
    page = run_demo(tmp_path / "demo", time_budget_s=15)
    assert page.name == "report.html"
    references = References()
    references.feed(page.read_text())
    assert len(references.images) >= 10
    for picture in references.images:
        assert (page.parent / picture).stat().st_size > 10_000, picture
    for link in references.links:
        assert (page.parent / link).is_file(), link
    markdown = (page.parent / "report.md").read_text()
    assert set(re.findall(r"!\[[^\]]*\]\(([^)]+)\)", markdown)) == set(references.images)
    for text in ("telemetry", "footsteps", "CamVid", "grid map", "facebook/sam-vit-huge", "| ran |"):
        assert text in markdown
    assert (page.parent / "model.onnx").stat().st_size > 1_000_000
    assert (page.parent / "plan" / "path.csv").is_file() and (page.parent / "map" / "map.npz").is_file()

    started = time.perf_counter()
    again = run_demo(tmp_path / "demo", time_budget_s=15)
    assert time.perf_counter() - started < 30
    assert "| reused |" in (again.parent / "report.md").read_text()
    assert "| ran |" not in (again.parent / "report.md").read_text()
