"""Results are written whole or not at all, output places are refused before the work, JSON has no NaN."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mjhop import fileio


def test_an_interrupted_write_leaves_the_previous_file_and_no_temporary(tmp_path):
    """atomic_write and atomic_path rename a complete file over the target or leave it as it was."""
    target = tmp_path / "result.json"
    target.write_text("old")

    def fail(f):
        f.write(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        fileio.atomic_write(target, fail)
    with pytest.raises(RuntimeError), fileio.atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["result.json"]
    fileio.atomic_write_text(target, "new")
    assert target.read_text() == "new"


def test_output_places_are_checked_before_the_work(tmp_path):
    """A folder given as a file, or a file given as a folder, is refused with a message naming it."""
    (tmp_path / "a_file").write_text("x")
    with pytest.raises(fileio.OutputPathError, match="is a folder"):
        fileio.check_output_file(tmp_path)
    with pytest.raises(fileio.OutputPathError, match="not a folder"):
        fileio.check_output_folder(tmp_path / "a_file")
    assert fileio.check_output_folder(tmp_path / "new" / "deep").is_dir()
    assert list((tmp_path / "new" / "deep").iterdir()) == []  # the probe is removed


def test_json_never_carries_nan_and_damaged_records_read_as_missing(tmp_path):
    """NaN and inf become null (JSON has none), numpy scalars plain numbers; a damaged record reads as {}."""
    text = fileio.dumps({"a": math.nan, "b": [np.float64(1.5), np.inf], "c": np.int64(3)})
    assert json.loads(text) == {"a": None, "b": [1.5, None], "c": 3}
    bad = tmp_path / "record.json"
    bad.write_bytes(b"{\xff not json")
    assert fileio.read_json_record(bad) == {} and fileio.read_json_record(tmp_path / "missing.json") == {}
