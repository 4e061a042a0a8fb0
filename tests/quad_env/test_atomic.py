"""``quad_env.atomic``: the project's one atomic-write helper (temporary file, then rename)."""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest

from quad_env.atomic import atomic_write, copy_file, write_json, write_text


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "result.txt"
    write_text(path, "old\n")

    def broken(tmp: str) -> None:
        with open(tmp, "w") as fh:
            fh.write("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(path, broken)
    assert path.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["result.txt"]


def test_files_get_the_umask_mode_not_mkstemps_0600(tmp_path):
    umask = os.umask(0o022)
    try:
        path = write_text(tmp_path / "sub" / "a.txt", "x")  # the folder is created
    finally:
        os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


def test_json_takes_numpy_and_refuses_unknown_objects(tmp_path):
    path = write_json(tmp_path / "a.json", {"b": np.float32(0.5), "a": np.arange(2), "c": np.bool_(True)})
    assert path.read_text() == json.dumps({"a": [0, 1], "b": 0.5, "c": True}, indent=2,
                                          sort_keys=True) + "\n"
    with pytest.raises(TypeError, match="not JSON serializable"):
        write_json(tmp_path / "b.json", {"f": object()})
    assert not (tmp_path / "b.json").exists()
    write_json(tmp_path / "c.json", {"f": object()}, default=lambda o: "obj")
    assert json.loads((tmp_path / "c.json").read_text()) == {"f": "obj"}


def test_copy_file(tmp_path):
    (tmp_path / "src.bin").write_bytes(b"\x00\x01")
    copy_file(tmp_path / "src.bin", tmp_path / "dst.bin")
    assert (tmp_path / "dst.bin").read_bytes() == b"\x00\x01"
