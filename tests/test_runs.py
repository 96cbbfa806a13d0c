"""training.runs.rewind_logs: a resumed run's logs are cut back to its checkpoint, the rest kept aside."""

import tarfile

from torch.utils.tensorboard import SummaryWriter

from training.runs import append_csv, read_csv, rewind_logs


def scalar_steps(tb):
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader

    return sorted(event.step for path in tb.rglob("*tfevents*")
                  for event in EventFileLoader(str(path)).Load() if event.summary.value)


def test_rows_and_events_after_the_checkpoint_move_aside(tmp_path):
    for step in (100, 200, 300, 400):
        append_csv(tmp_path / "episodes.csv", {"timesteps": step, "return": step / 10, "length": 50})
    with open(tmp_path / "episodes.csv", "a") as f:
        f.write("500,4")  # a row the kill cut short
    append_csv(tmp_path / "eval.csv", {"timesteps": 200, "wall_s": 1.0, "mean_return": 2.0})
    writer = SummaryWriter(tmp_path / "tb" / "sac_1")
    for step in (100, 200, 300, 400):
        writer.add_scalar("rollout/ep_rew_mean", step / 10, step)
    writer.close()

    aside = rewind_logs(tmp_path, 200)
    assert aside == tmp_path / "discarded-200"
    assert [int(r["timesteps"]) for r in read_csv(tmp_path / "episodes.csv")] == [100, 200]
    assert (aside / "episodes.csv").read_text().splitlines()[1:] == ["300,30.0,50", "400,40.0,50", "500,4"]
    assert not (aside / "eval.csv").exists()  # nothing of eval.csv was after the checkpoint
    assert scalar_steps(tmp_path / "tb") == [100, 200]
    with tarfile.open(aside / "tb.tar") as tar:  # the original event file, whole
        tar.extractall(tmp_path / "untarred", filter="data")
    assert scalar_steps(tmp_path / "untarred") == [100, 200, 300, 400]
    # the resumed run appends below the kept rows, header intact
    append_csv(tmp_path / "episodes.csv", {"timesteps": 300, "return": 1.0, "length": 50})
    assert [int(r["timesteps"]) for r in read_csv(tmp_path / "episodes.csv")] == [100, 200, 300]


def test_a_second_rewind_to_the_same_checkpoint_keeps_both_discards(tmp_path):
    for _ in range(2):
        append_csv(tmp_path / "episodes.csv", {"timesteps": 300, "return": 1.0, "length": 50})
        rewind_logs(tmp_path, 200)
    assert (tmp_path / "discarded-200" / "episodes.csv").exists()
    assert (tmp_path / "discarded-200-2" / "episodes.csv").exists()
    assert read_csv(tmp_path / "episodes.csv") == []
    assert rewind_logs(tmp_path, 200) is None  # nothing after the checkpoint: nothing moved
