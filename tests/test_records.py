"""Recordings on a full disk (dotpaint/records.py): Linux's /dev/full answers every write with ENOSPC."""
from pathlib import Path

import pytest

from dotpaint.records import RecordFile

FULL = Path("/dev/full")


@pytest.mark.skipif(not FULL.exists(), reason="needs /dev/full (Linux)")
@pytest.mark.parametrize("binary", [False, True], ids=["text", "binary"])
def test_a_recording_on_a_full_disk_stops_once_and_never_raises(capsys, binary):
    record = RecordFile(FULL, binary=binary)
    chunk = b"x" * 10_000 if binary else "x" * 10_000
    for _ in range(100):  # past any buffer: the write itself fails
        record.write(chunk)
    record.close()
    record.close()
    said = capsys.readouterr().err.splitlines()
    assert said == [f"{FULL}: No space left on device: recording stopped"]
