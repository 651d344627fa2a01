import numpy as np
import pytest
import torch

from torchlatent.io import load_demonstrations, resample_to_phase, save_demonstrations


@pytest.fixture
def demos():
    g = torch.Generator().manual_seed(0)
    return torch.randn(4, 20, 3, generator=g, dtype=torch.float64).cumsum(1)


@pytest.mark.parametrize("suffix", [".npy", ".npz", ".csv"])
def test_round_trip(tmp_path, demos, suffix):
    path = tmp_path / f"demos{suffix}"
    save_demonstrations(path, demos)
    assert torch.allclose(load_demonstrations(path), demos, atol=0, rtol=0)


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_round_trip_with_uniform_timestamps(tmp_path, demos, suffix):
    times = np.tile(np.linspace(2.0, 5.0, 20), (4, 1))
    path = tmp_path / f"demos{suffix}"
    save_demonstrations(path, demos, times=times)
    assert torch.allclose(load_demonstrations(path), demos, atol=1e-12)


def test_directory_of_csv_files_with_different_lengths(tmp_path):
    for k, n in enumerate([30, 50, 40]):
        t = np.linspace(0, 1, n)
        table = np.stack([t, np.sin(t + k), np.cos(t)], 1)
        np.savetxt(tmp_path / f"demo_{k}.csv", table, delimiter=",", header="time,a,b", comments="")
    demos = load_demonstrations(tmp_path)
    assert demos.shape == (3, 40, 2)
    assert torch.allclose(demos[1, :, 0], torch.sin(torch.linspace(0, 1, 40, dtype=torch.float64) + 1), atol=1e-3)


def test_irregular_timestamps_are_resampled_in_phase():
    times = np.array([0.0, 0.1, 0.5, 1.0, 2.0])
    values = times[:, None] * 3.0  # linear in time
    resampled = resample_to_phase(values, times, 9)
    assert np.allclose(resampled[:, 0], np.linspace(0, 6, 9))


def test_npz_with_per_demo_keys(tmp_path):
    path = tmp_path / "d.npz"
    np.savez(path, demo_0=np.zeros((10, 2)), demo_1=np.ones((12, 2)), time_1=np.linspace(0, 1, 12))
    assert load_demonstrations(path, n_steps=15).shape == (2, 15, 2)


def test_example_file_loads():
    demos = load_demonstrations("experiments/data/reach_demos.csv")
    assert demos.shape == (30, 80, 3)


@pytest.mark.parametrize(
    "write, match",
    [
        (lambda p: np.save(p / "d.npy", np.zeros((3, 4))), "d.npy: must hold an \\(N, T, r\\)"),
        (lambda p: np.save(p / "d.npy", np.full((3, 4, 2), np.nan)), "d.npy demo 0: contains NaN"),
        (lambda p: np.save(p / "d.npy", np.zeros((1, 4, 2))), "at least 2 are needed"),
        (lambda p: np.savez(p / "d.npz", demo_0=np.zeros((5, 2)), demo_1=np.zeros((5, 3))), "d.npz demo 1: has 3 DoF"),
        (lambda p: np.savez(p / "d.npz", x=np.zeros(3)), "field 'demos'"),
        (lambda p: np.savez(p / "d.npz", demos=np.zeros((2, 5, 2)), times=np.zeros((2, 5))),
         "field 'time' must increase"),
        (lambda p: (p / "d.csv").write_text("time,x\n0,1\n1,2\n"), "'demo' column"),
        (lambda p: (p / "d.csv").write_text("demo,x\n0,1\n0,oops\n1,1\n1,2\n"), "column 'x' holds a non-number"),
        (lambda p: (p / "d.csv").write_text("demo,x\n0,1\n0,nan\n1,1\n1,2\n"), "column 'x' contains NaN"),
        (lambda p: (p / "d.csv").write_text("demo,x\n0,1,3\n"), "line 2 has 3 fields"),
        (lambda p: (p / "d.txt").write_text("1"), "unknown demonstration format"),
    ],
)
def test_bad_files_name_the_file_and_field(tmp_path, write, match):
    write(tmp_path)
    path = next(tmp_path.iterdir())
    with pytest.raises(ValueError, match=match):
        load_demonstrations(path)


def test_missing_path(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        load_demonstrations(tmp_path / "nothing.npz")
