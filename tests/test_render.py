"""evaluation.render on tiny settings: the MP4 decodes with the expected frame count and size; the flow figure
(evaluation.flow_figure) of a tiny LBM run."""

import imageio.v3 as iio
import numpy as np
import pytest

from evaluation import flow_figure
from evaluation.render import main


def test_video_decodes_with_expected_frames_and_size(tmp_path):
    out = tmp_path / "clip.mp4"
    args = ["--direction", "90", "--width", "64", "--height", "48", "--steps", "4", "--out", str(out)]
    assert main(args) == 0
    frames = iio.imread(out)
    assert frames.shape == (5, 48, 64, 3)  # the reset frame + one per control step
    assert frames.std() > 5  # not blank
    assert not np.array_equal(frames[0], frames[-1])  # the fish moved
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4"]  # no partial file left


@pytest.mark.parametrize("args, message", [
    (["--width", "63"], "even sizes"),
    (["--controller", "missing.zip"], "neither 'baseline'"),
    (["--steps", "0"], "--steps"),
    (["--direction", "270"], "--direction"),
])
def test_bad_input_exits_non_zero_and_writes_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "v.mp4"
    assert main([*args, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_refuses_existing_video_unless_overwrite(tmp_path, capsys):
    out = tmp_path / "v.mp4"
    out.write_bytes(b"keep me")
    small = ["--width", "32", "--height", "32", "--steps", "1", "--out", str(out)]
    assert main(small) == 2 and "exists" in capsys.readouterr().err
    assert out.read_bytes() == b"keep me"
    assert main([*small, "--overwrite"]) == 0
    assert iio.imread(out).shape == (2, 32, 32, 3)


TINY_LBM = ["--lattice", "D2Q9", "--lbm", "dx=0.04", "--lbm", "window=[0.8,0.8]", "--lbm", "sponge=0.08"]


def test_flow_figure_has_a_row_per_controller(tmp_path, capsys):
    out = tmp_path / "fig6.png"
    args = ["--controller", "baseline", "--width", "64", "--height", "48", *TINY_LBM, "--out", str(out)]
    assert flow_figure.main(args) == 0
    image = iio.imread(out)
    assert image.shape[0] > 2 * 48 and image.shape[1] >= 3 * 64 and image.std() > 5
    assert "baseline / baseline towards 45 deg" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig6.png"]
    assert flow_figure.main(args) == 2 and "exists" in capsys.readouterr().err  # kept without --overwrite


def test_flow_figure_snapshots_follow_the_stages():
    assert flow_figure.snapshot_steps(50, 9) == ([9, 29, 50], True)
    assert flow_figure.snapshot_steps(50, None) == ([16, 33, 50], False)


@pytest.mark.parametrize("args, message", [
    (["--sim", "mujoco"], "--sim lbm"),
    (["--vmax", "0"], "--vmax"),
    (["--out", "fig.jpg"], "PNG"),
])
def test_flow_figure_bad_input_exits_2(tmp_path, capsys, args, message):
    assert flow_figure.main(["--controller", "baseline", "--out", str(tmp_path / "f.png"), *args]) == 2
    assert message in capsys.readouterr().err
    assert not any(tmp_path.iterdir())
