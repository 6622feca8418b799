"""python -m antenna_testbed.orchestrator.studies.lqg_study: the tables and plots of docs/LQG.md, on short runs."""

import pytest

from antenna_testbed.orchestrator.studies import lqg_study


@pytest.mark.slow
def test_the_study_prints_every_table_and_writes_the_plots(tmp_path, capsys):
    assert lqg_study.main(["--seeds", "1", "--seconds", "12", "--skip", "4", "--plots", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for title in ("The wind at the three speeds", "The design", "Closed-loop poles", "Bandwidths and margins",
                  "Disturbance rejection", "Servo error in gusts", "The same with the ideal encoder",
                  "beyond the proportional loop's authority", "The LQR weight", "The Kalman filter's speed"):
        assert f"## {title}" in out or title in out, title
    rows = [line.split("|")[1:-1] for line in out.splitlines() if line.startswith("| 10 | 1 |")]
    ratio = float(rows[0][6])                                   # RMS ratio LQG/P, 10 m/s, seed 1
    assert 0.0 < ratio < 1.0                                    # (the 0.5 target is tested on 30 s runs)
    for name in ("gust_spectrum.png", "servo_error_10ms.png", "servo_error_20ms.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def test_bad_options_are_refused(capsys):
    with pytest.raises(SystemExit) as err:
        lqg_study.main(["--seconds", "5", "--skip", "8"])
    assert err.value.code == 2
    assert "--seconds longer than --skip" in capsys.readouterr().err
