"""Recording readers: KERAAL, KIMORE, native round-trip, malformed files, derived orientations."""

import dataclasses
import gzip
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from poppy_coach.errors import RecordingError
from poppy_coach.paths import SHARED_DATA_DIR
from poppy_coach.recordings import read_recording
from poppy_coach.recordings.native import RecordingWriter, write_recording
from poppy_coach.skeleton.joints import END_JOINTS, N_JOINTS, Joint
from poppy_coach.skeleton.orientation import bone_axis_error_degrees, derive_orientations
from poppy_coach.skeleton.quaternion import to_matrix
from poppy_coach.skeleton.recording import MIN_FRAMES

DATA = Path(__file__).parent / "data"
KERAAL = DATA / "keraal" / "G3-CTK-C-0.txt.gz"
KIMORE = DATA / "kimore" / "JointPosition021214_110744.csv.gz"
HAS_FRAME = [j for j in range(N_JOINTS) if Joint(j) not in END_JOINTS]


@pytest.fixture(scope="module")
def keraal_rows():
    return gzip.open(KERAAL, "rt").read().splitlines()


def test_keraal_reads_positions_and_wxyz_quaternions():
    rec = read_recording(KERAAL)
    assert rec.positions.shape == (rec.n_frames, 25, 3) and rec.n_frames > 150
    assert rec.frame_rate == pytest.approx(20.0)
    assert not rec.orientations_derived
    assert 2.0 < np.median(rec.positions[:, Joint.SpineMid, 2]) < 4.0  # metres from the sensor
    # Read as (w, x, y, z) each joint's y axis lies along its bone (Kinect v2's convention).
    assert np.nanmean(bone_axis_error_degrees(rec.positions, rec.orientations)) < 1.0


def test_kimore_triple():
    rec = read_recording(KIMORE)
    assert rec.n_frames == 207 and 25 < rec.frame_rate < 35
    assert set(np.unique(rec.tracking)) <= {0, 1, 2}
    assert np.nanmean(bone_axis_error_degrees(rec.positions, rec.orientations)) < 1.0


def test_kimore_rows_with_a_second_body_keep_the_first(tmp_path):
    """KIMORE rows where a second person is in view carry 200 position and orientation
    columns and two timestamps; the first body is the patient."""
    names = [KIMORE.name.replace("JointPosition", kind, 1)
             for kind in ("JointPosition", "JointOrientation", "TimeStamp")]
    for name in names:
        lines = gzip.open(KIMORE.with_name(name), "rt").read().splitlines()
        doubled = [line.rstrip(",") + "," + line if i % 3 == 0 and line.strip() else line
                   for i, line in enumerate(lines)]
        with gzip.open(tmp_path / name, "wt") as f:
            f.write("\n".join(doubled) + "\n")
    one, two = read_recording(KIMORE), read_recording(tmp_path / names[0])
    assert np.array_equal(one.positions, two.positions)
    assert np.array_equal(one.timestamps, two.timestamps)


def test_native_round_trip(tmp_path):
    rec = read_recording(KERAAL)
    write_recording(tmp_path / "a.jsonl", rec)
    back = read_recording(tmp_path / "a.jsonl")
    assert back.n_frames == rec.n_frames
    assert np.allclose(back.positions, rec.positions, atol=1e-6)
    assert np.allclose(back.orientations, rec.orientations, atol=1e-6)
    assert np.allclose(back.timestamps, rec.timestamps, atol=1e-6)
    assert (back.tracking == rec.tracking).all()
    with RecordingWriter(tmp_path / "b.jsonl", source="live") as w:
        for t in range(rec.n_frames):
            w.add(rec.timestamps[t], rec.positions[t], rec.orientations[t], rec.tracking[t])
    assert np.allclose(read_recording(tmp_path / "b.jsonl").positions, rec.positions, atol=1e-6)


def _write(tmp_path, rows):
    path = tmp_path / "bad.txt"
    path.write_text("\n".join(rows) + "\n")
    return path


def _edit(rows, row, column, value):
    fields = rows[row].split()
    fields[column] = value
    out = list(rows)
    out[row] = " ".join(fields)
    return out


@pytest.mark.parametrize("case,expected", [
    ("columns", "row 8"), ("non_numeric", "row 12"), ("nan", "row 5"),
    ("missing_joint", "row 3"), ("too_few", "frames")])
def test_malformed_keraal_gives_one_error_naming_file_and_row(tmp_path, keraal_rows, case,
                                                              expected):
    rows = keraal_rows[:40]
    if case == "columns":
        rows = _edit(rows, 7, 0, "0.1 0.2")  # one value too many
    elif case == "non_numeric":
        rows = _edit(rows, 11, 30, "abc")
    elif case == "nan":
        rows = _edit(rows, 4, 3, "nan")
    elif case == "missing_joint":
        rows[2] = " ".join(rows[2].split()[:-7])  # the last joint's 7 values absent
    else:
        rows = rows[:MIN_FRAMES - 1]
    path = _write(tmp_path, rows)
    with pytest.raises(RecordingError) as e:
        read_recording(path)
    assert str(path) in str(e.value) and expected in str(e.value)
    assert "\n" not in str(e.value)


def test_native_missing_joint_names_file_and_key(tmp_path):
    rec = read_recording(KERAAL)
    write_recording(tmp_path / "a.jsonl", rec)
    lines = (tmp_path / "a.jsonl").read_text().splitlines()
    lines[0] = lines[0].replace('"HandLeft", ', "")
    (tmp_path / "a.jsonl").write_text("\n".join(lines) + "\n")
    with pytest.raises(RecordingError, match="line 1.*HandLeft"):
        read_recording(tmp_path / "a.jsonl")


def test_cli_exits_2_without_traceback(tmp_path, keraal_rows):
    path = _write(tmp_path, _edit(keraal_rows[:40], 11, 30, "abc"))
    done = subprocess.run([sys.executable, "-m", "poppy_coach.cli", "learn", "--exercise", "CTK",
                           "--correct", str(path), "--out", str(tmp_path / "m.npz")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert str(path) in done.stderr and "row 12" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def _real_kinect_recordings():
    root = SHARED_DATA_DIR / "keraal" / "kinect"
    if not root.is_dir():
        pytest.skip(f"real KERAAL recordings not found in {root}")
    return [read_recording(p) for p in sorted(root.glob("*/*.txt"))]


def test_derived_bone_axes_match_real_kinect_quaternions():
    """Derived orientations have the real Kinect joints' y axes (the bone), on every file."""
    errors = []
    for rec in _real_kinect_recordings():
        derived = derive_orientations(rec.positions)
        assert np.nanmax(bone_axis_error_degrees(rec.positions, derived)) < 1.0
        # Angle between the y axes of the derived and of the real quaternions.
        y_real = to_matrix(rec.orientations[:, HAS_FRAME])[..., :, 1]
        y_derived = to_matrix(derived[:, HAS_FRAME])[..., :, 1]
        cos = np.clip(np.sum(y_real * y_derived, axis=-1), -1, 1)
        errors.append(np.degrees(np.arccos(cos)).ravel())
    mean_error = float(np.mean(np.concatenate(errors)))
    print(f"derived vs real Kinect bone axis: mean angular error {mean_error:.3f} degrees")
    assert mean_error < 1.0


def test_text_already_read_is_not_read_again(tmp_path):
    """The format is detected on the text the reader then parses: the file is read once."""
    rec = read_recording(KERAAL)
    write_recording(tmp_path / "a.jsonl", rec)
    absent = tmp_path / "absent"
    keraal = read_recording(absent, gzip.open(KERAAL, "rt").read())
    native = read_recording(absent, (tmp_path / "a.jsonl").read_text())
    for got in (keraal, native):
        assert got.source == str(absent)
        np.testing.assert_allclose(got.positions, rec.positions, atol=1e-6)


def test_native_keeps_derived_orientations_and_derives_missing_ones(tmp_path):
    rec = read_recording(KERAAL)
    derived = dataclasses.replace(rec, orientations=derive_orientations(rec.positions),
                                  orientations_derived=True)
    write_recording(tmp_path / "derived.jsonl", derived)
    assert read_recording(tmp_path / "derived.jsonl").orientations_derived
    assert not read_recording(_native(tmp_path / "kinect.jsonl", rec)).orientations_derived
    holed = rec.orientations.copy()
    holed[:, Joint.ElbowLeft] = 0.0  # a source without this joint's orientation
    back = read_recording(_native(tmp_path / "holed.jsonl",
                                  dataclasses.replace(rec, orientations=holed)))
    assert back.orientations_derived
    assert np.nanmax(bone_axis_error_degrees(back.positions, back.orientations)) < 1.0


def _native(path, recording):
    write_recording(path, recording)
    return path


def test_the_fast_table_parser_reads_what_the_row_by_row_one_reads(monkeypatch):
    """KERAAL-style text goes through numpy's loadtxt; the values and row numbers are those
    of the row-by-row parser (which still reads anything else and names a bad row)."""
    from poppy_coach.recordings import table

    paths = sorted((DATA / "keraal").glob("*.txt.gz"))
    paths += sorted((SHARED_DATA_DIR / "keraal" / "kinect").glob("*/*.txt"))[:12]
    texts = {p: table.read_text(p) for p in paths}
    assert all(table._parse_uniform(t, 175) is not None for t in texts.values())
    fast = {p: table.parse_rows(p, t, (175,)) for p, t in texts.items()}
    monkeypatch.setattr(table, "_parse_uniform", lambda text, width: None)
    for p, t in texts.items():
        values, lines = table.parse_rows(p, t, (175,))
        assert np.array_equal(values, fast[p][0]) and np.array_equal(lines, fast[p][1]), p
    monkeypatch.undo()
    blank_lines = "\n1 2 3\n\n4 5 6\n"
    values, lines = table.parse_rows("t.txt", blank_lines, (3,))
    assert values.tolist() == [[1, 2, 3], [4, 5, 6]] and lines.tolist() == [2, 4]


def test_a_row_of_one_value_says_one_value(tmp_path, keraal_rows):
    rows = keraal_rows[:40]
    rows[5] = "0.5"
    with pytest.raises(RecordingError, match=r"row 6: 1 value, expected"):
        read_recording(_write(tmp_path, rows))
