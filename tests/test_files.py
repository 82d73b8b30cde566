"""Output files: written whole or not at all, with the mode a plain open() gives them."""

import json
import os
import stat

import pytest

from kickopt import _files


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_mode_follows_the_umask_like_open(tmp_path, umask):
    old = os.umask(umask)
    try:
        plain = tmp_path / "plain.bin"
        with open(plain, "wb") as f:
            f.write(b"x")
        ours = tmp_path / "ours.npz"
        _files.atomic_write_bytes(ours, b"data")
    finally:
        os.umask(old)
    # mkstemp alone made every output 0600: a sweep or model file others could not read.
    assert stat.S_IMODE(ours.stat().st_mode) == stat.S_IMODE(plain.stat().st_mode)
    assert stat.S_IMODE(ours.stat().st_mode) == 0o666 & ~umask
    assert ours.read_bytes() == b"data"


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "model.json"
    _files.atomic_write_json(path, {"cd_scale": 1.0})

    def broken(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(KeyboardInterrupt):
        _files.atomic_write_json(path, {"cd_scale": 2.0})
    assert json.loads(path.read_text()) == {"cd_scale": 1.0}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.json"]


def test_a_figure_is_a_whole_png(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    path = tmp_path / "map.png"
    _files.atomic_savefig(fig, path)
    plt.close(fig)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.png"]
