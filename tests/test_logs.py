"""What a user sees while a long step runs without a terminal: a plain line now and then, nothing for short steps."""

import os
import time

from egotrav.logs import Progress, counting_log, output_to


def test_a_long_step_prints_a_plain_line_and_a_short_one_stays_quiet(capfd):
    with Progress("poses", interval_s=0.2) as progress:
        progress.phase("COLMAP matching", 53)
        progress.update(12)
        time.sleep(1.5)
    lines = capfd.readouterr().err.splitlines()
    assert lines and all(line.startswith("egotrav poses: COLMAP matching 12/53 (") for line in lines)
    with Progress("poses", interval_s=5) as progress:
        progress.phase("keyframes", 10)
    assert capfd.readouterr().err == ""


def test_counters_in_a_log_reach_the_progress_while_output_goes_to_the_log(tmp_path, capfd):
    log = tmp_path / "colmap.log"
    with Progress("poses", interval_s=0.3) as progress:
        progress.phase("COLMAP features", 53)
        with output_to(log), counting_log(log, progress, every_s=0.05):
            os.write(2, b"I20261213 feature_extraction.cc:270] Processed file [7/53]\n")
            time.sleep(1.2)
    assert "Processed file" in log.read_text()
    err = capfd.readouterr().err
    assert "Processed file" not in err and "egotrav poses: COLMAP features 7/53" in err
