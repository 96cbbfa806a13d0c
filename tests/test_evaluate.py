"""evaluation.evaluate on tiny settings: outputs written and non-empty; bad input refused, nothing written."""

import json

import gymnasium as gym
import imageio.v3 as iio
import numpy as np
import pytest

import training  # noqa: F401 - registers the env
from evaluation.evaluate import fig4_direction, main, parse_args
from evaluation.metrics import METRIC_KEYS
from evaluation.protocol import ProtocolError, parse_directions, trial_specs
from models.controller import ControllerError
from models.load import load_controller

OUTPUTS = ("metrics.json", "table.md", "fig4_timeseries.png", "fig4_snapshots.png", "fig5_directions.png")


def test_parse_directions():
    assert parse_directions("15:165:15") == [15.0 * k for k in range(1, 12)]
    assert parse_directions("30,90,150") == [30.0, 90.0, 150.0]
    full = parse_directions("-180:180:15")
    assert len(full) == 24 and full[0] == 180.0 and -165.0 in full and 0.0 in full  # -180 is 180
    for bad in ("15:165", "a,b", "10:0:5", "0:90:0", "200", "", "1:2:3:4"):
        with pytest.raises(ProtocolError, match="--directions"):
            parse_directions(bad)


def test_trial_specs_jitter_and_common_random_numbers():
    a, b = trial_specs(60.0, 5, 3), trial_specs(120.0, 5, 3)
    assert [s.heading for s in a] == [s.heading for s in b]  # same deviation per trial index
    assert all(abs(np.degrees(s.heading)) <= 2.0 for s in a) and len({s.heading for s in a}) == 5
    assert a[0].escape_direction == pytest.approx(np.radians(60.0))
    assert trial_specs(60.0, 5, 4)[0].heading != a[0].heading


def test_negative_direction_ranges_parse_on_the_command_line():
    assert parse_args(["--directions", "-180:180:15", "--trials", "1"]).directions == "-180:180:15"
    assert parse_args(["--directions", "-90,45"]).directions == "-90,45"


def test_fig4_direction_prefers_60():
    assert fig4_direction([15.0, 60.0, 90.0]) == 60.0
    assert fig4_direction([30.0, 90.0]) == 90.0 and fig4_direction([-90.0, 45.0]) == 45.0


def _spaces_env(obs_dim):
    return gym.make("FishFastStart-v0") if obs_dim == 17 else _OtherEnv(obs_dim)


class _OtherEnv(gym.Env):
    def __init__(self, obs_dim):
        self.observation_space = gym.spaces.Box(-1, 1, (obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1, 1, (5,), np.float32)


@pytest.fixture(scope="module")
def sac_zips(tmp_path_factory):
    """An untrained SAC on the env's spaces and one on a 12-value observation."""
    from stable_baselines3 import SAC

    root = tmp_path_factory.mktemp("sac")
    paths = {}
    for name, dim in (("match", 17), ("mismatch", 12)):
        model = SAC("MlpPolicy", _spaces_env(dim), buffer_size=10, learning_starts=0, seed=0, device="cpu",
                    policy_kwargs={"net_arch": [8]})
        (root / name).mkdir()
        model.save(root / name / "model.zip")
        paths[name] = root / name / "model.zip"
    return paths


def test_evaluate_writes_everything_for_two_controllers(tmp_path, sac_zips):
    out = tmp_path / "eval"
    rc = main(["--controller", "baseline", str(sac_zips["match"]), "--directions", "-120,60", "--trials", "2",
               "--seed", "3", "--out", str(out)])
    assert rc == 0
    for name in OUTPUTS:
        assert (out / name).stat().st_size > 0, name
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["protocol"]["directions_deg"] == [-120.0, 60.0] and doc["protocol"]["trials"] == 2
    assert set(doc["controllers"]) == {"baseline", "match/model"}
    for per_dir in doc["controllers"].values():
        assert set(per_dir) == {"60", "-120"}
        for entry in per_dir.values():
            assert len(entry["trials"]) == 2
            assert set(METRIC_KEYS) <= set(entry["trials"][0]) and set(METRIC_KEYS) <= set(entry["aggregate"])
            agg = entry["aggregate"]["displacement_bl"]
            vals = [t["displacement_bl"] for t in entry["trials"]]
            assert agg["mean"] == pytest.approx(np.mean(vals)) and agg["n"] == 2
    table = (out / "table.md").read_text()
    assert "| -120° | 60° |" in table
    rows = len(METRIC_KEYS)  # one per metric and controller
    assert table.count("| baseline |") == rows and table.count("| match/model |") == rows
    for fig in OUTPUTS[2:]:
        img = iio.imread(out / fig)
        assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 400 and img.std() > 10, fig


def test_evaluate_is_deterministic_given_the_seed(tmp_path):
    docs = []
    for k in range(2):
        out = tmp_path / str(k)
        assert main(["--directions", "90", "--trials", "2", "--seed", "5", "--out", str(out)]) == 0
        docs.append(json.loads((out / "metrics.json").read_text())["controllers"])
    assert docs[0] == docs[1]


def test_refuses_non_empty_out_unless_overwrite(tmp_path, capsys):
    out = tmp_path / "busy"
    out.mkdir()
    (out / "mine.txt").write_text("user data")
    assert main(["--directions", "60", "--trials", "1", "--out", str(out)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["mine.txt"]
    assert main(["--directions", "60", "--trials", "1", "--out", str(out), "--overwrite"]) == 0
    assert (out / "mine.txt").read_text() == "user data" and (out / "metrics.json").exists()


@pytest.mark.parametrize("args, message", [
    (["--controller", "no/such/model.zip"], "neither 'baseline' nor an existing SAC model"),
    (["--directions", "15:165"], "--directions"),
    (["--directions", "abc"], "--directions"),
    (["--trials", "0"], "--trials"),
    (["--sim", "water"], "unknown sim"),
])
def test_bad_input_exits_non_zero_and_writes_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "out"
    assert main([*args, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_mismatched_policy_is_refused(tmp_path, capsys, sac_zips):
    out = tmp_path / "out"
    assert main(["--controller", str(sac_zips["mismatch"]), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "observation space" in err and "(12,)" in err and "(17,)" in err
    assert not out.exists()
    with pytest.raises(ControllerError, match="observation space"):
        load_controller(str(sac_zips["mismatch"]), gym.make("FishFastStart-v0"))


def test_a_zip_that_is_not_a_model_is_refused(tmp_path, capsys):
    bogus = tmp_path / "model.zip"
    bogus.write_bytes(b"not a zip")
    assert main(["--controller", str(bogus), "--out", str(tmp_path / "out")]) == 2
    assert "cannot load" in capsys.readouterr().err


def test_evaluate_in_the_lbm_records_the_body_as_built(tmp_path):
    out = tmp_path / "eval"
    tiny = ["--lattice", "D2Q9", "--lbm", "dx=0.04", "--lbm", "window=[0.8,0.8]", "--lbm", "sponge=0.08"]
    assert main(["--sim", "lbm", *tiny, "--directions", "60", "--trials", "1", "--out", str(out)]) == 0
    protocol = json.loads((out / "metrics.json").read_text())["protocol"]
    assert protocol["fidelity"] == {"sim": "lbm", "lattice": "D2Q9", "dx": 0.04, "window": [0.8, 0.8],
                                    "sponge": 0.08, "body": "sharp", "wall": "slip", "coupling_intervals": 0}
