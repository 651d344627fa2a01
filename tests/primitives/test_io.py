import numpy as np
import pytest
import torch

from torchlatent.primitives.io import load_demonstrations, resample_to_phase, save_demonstrations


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


def test_csv_with_an_excel_byte_order_mark(tmp_path):
    (tmp_path / "d.csv").write_bytes(b"\xef\xbb\xbfdemo,x\r\n0,1\r\n0,2\r\n1,1\r\n1,3\r\n")
    assert load_demonstrations(tmp_path / "d.csv").tolist() == [[[1.0], [2.0]], [[1.0], [3.0]]]
    (tmp_path / "dir").mkdir()
    for k in range(2):
        (tmp_path / "dir" / f"demo_{k}.csv").write_text("time,x\n0,1\n1,2\n", encoding="utf-8-sig")
    assert load_demonstrations(tmp_path / "dir").shape == (2, 2, 1)


@pytest.mark.parametrize("single_table", [True, False])
def test_csv_with_a_duplicate_column_is_refused(tmp_path, single_table):
    path = tmp_path / "d.csv"
    if single_table:
        path.write_text("demo,x,y,x\n0,1,2,3\n0,2,3,4\n1,1,2,3\n1,3,4,5\n")
    else:
        path = tmp_path / "dir"
        path.mkdir()
        (path / "a.csv").write_text("x, x\n1,2\n3,4\n")
    with pytest.raises(ValueError, match=r"d\.csv: column 'x' appears more than once" if single_table
                       else r"a\.csv: column 'x' appears more than once"):
        load_demonstrations(path)


def test_csv_that_is_not_utf8_names_the_file(tmp_path):
    path = tmp_path / "d.csv"
    path.write_bytes("demo,x\n0,1\n0,2\n1,1\n1,2\n".encode() + "2,größe\n".encode("latin-1"))
    with pytest.raises(ValueError, match=r"d\.csv: not UTF-8 text \(line 6, byte 27: invalid"):
        load_demonstrations(path)


def test_csv_line_numbers_count_blank_lines(tmp_path):
    (tmp_path / "d.csv").write_text("demo,x\n0,1\n\n0,2\n0,2,3\n")
    with pytest.raises(ValueError, match="line 5 has 3 fields"):
        load_demonstrations(tmp_path / "d.csv")


def test_csv_table_of_many_interleaved_demos(tmp_path):
    n_demos, n_rows = 2000, 5
    order = np.random.default_rng(0).permutation(n_demos)  # demo ids in order of first appearance
    lines = ["time,x,demo,y"]
    for t in range(n_rows):  # rows of all demos interleaved; each demo's rows in time order
        lines += [f"{t},{k * 10 + t},id{k},{-k}" for k in order]
    lines.insert(n_demos // 2, "")  # a blank line is skipped
    (tmp_path / "d.csv").write_text("\n".join(lines) + "\n")
    demos = load_demonstrations(tmp_path / "d.csv")
    expected = [[[k * 10.0 + t, -float(k)] for t in range(n_rows)] for k in order]
    assert demos.shape == (n_demos, n_rows, 2) and demos.tolist() == expected
