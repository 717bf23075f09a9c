"""The calibration record (issue 9 item 2: every file written atomically): streamed to
NAME.partial, renamed to NAME when closed, so NAME is never seen half-written."""

from __future__ import annotations

from pathlib import Path

from handctl.calibration.session import RECORD_COLUMNS, SampleWriter, read_record


def test_record_appears_whole_only_when_closed(tmp_path: Path) -> None:
    path = tmp_path / "drive_1.csv"
    writer = SampleWriter(path, {"drive": "f1_basic_1"})
    row = tuple([0.0] * (len(RECORD_COLUMNS) - 3) + ["approach", 0.0, 0.0])
    for _ in range(450):  # past two of the writer's periodic flushes
        writer.write(row)
    assert not path.exists(), "a half-written record must not carry the final name"
    assert writer.partial.exists()
    writer.close()
    assert not writer.partial.exists()
    assert len(read_record(path)) == 450
    writer.close()  # closing twice is harmless
    assert path.exists()
