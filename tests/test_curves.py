"""evaluation.curves: trailing smoothing by hand, across-run statistics, the plot from episodes.csv."""

import csv

import imageio.v3 as iio
import numpy as np

from evaluation.curves import RunLog, curve, load_run, main, trailing_stats


def write_run(folder, returns, length=50):
    folder.mkdir(parents=True)
    with open(folder / "episodes.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["timesteps", "return", "length"])
        w.writeheader()
        for i, r in enumerate(returns):
            w.writerow({"timesteps": (i + 1) * length, "return": r, "length": length})


def test_trailing_stats_by_hand():
    mean, std = trailing_stats(np.array([1.0, 3.0, 5.0, 7.0]), window=2)
    np.testing.assert_allclose(mean, [1.0, 2.0, 4.0, 6.0])
    np.testing.assert_allclose(std, [0.0, 1.0, 1.0, 1.0])


def test_curve_across_runs_is_mean_and_std_of_smoothed_runs():
    steps = np.arange(1, 101) * 50.0
    runs = [RunLog("a", steps, np.full(100, 1.0)), RunLog("b", steps, np.full(100, 3.0))]
    grid, mean, std = curve(runs, window=10, points=20)
    assert grid[0] == 50.0 and grid[-1] == 5000.0
    np.testing.assert_allclose(mean, 2.0)
    np.testing.assert_allclose(std, 1.0)


def test_cli_writes_the_figure_from_run_folders(tmp_path):
    rng = np.random.default_rng(0)
    for seed in range(2):
        write_run(tmp_path / f"seed{seed}", np.linspace(-5, 20, 300) + rng.normal(0, 2, 300))
    out = tmp_path / "fig3.png"
    assert main([str(tmp_path / "seed0"), str(tmp_path / "seed1"), "--out", str(out)]) == 0
    img = iio.imread(out)
    assert img.shape[0] > 300 and img.std() > 10
    assert load_run(tmp_path / "seed0").steps[-1] == 300 * 50


def test_cli_bad_input(tmp_path, capsys):
    assert main([str(tmp_path / "nope"), "--out", str(tmp_path / "f.png")]) == 2
    assert "not a directory" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main([str(tmp_path / "empty"), "--out", str(tmp_path / "f.png")]) == 2
    assert "no episodes.csv" in capsys.readouterr().err
    assert not (tmp_path / "f.png").exists()


def test_cli_refuses_unknown_image_type(tmp_path, capsys):
    write_run(tmp_path / "r", [1.0, 2.0])
    assert main([str(tmp_path / "r"), "--out", str(tmp_path / "f.txt")]) == 2
    assert ".png" in capsys.readouterr().err
