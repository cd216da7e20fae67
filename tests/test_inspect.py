"""`vgtraj inspect`: table and JSON output, and one clear line (no traceback) per kind of bad input."""

import json
import pickle

import numpy as np
import pytest

from vgtraj.cli import main
from vgtraj.sources import tfrecord, write_womd_tfrecord
from vgtraj.sources.scenarionet import scenario_to_scenarionet_dict
from vgtraj.sources.womd import synthetic_scenario

KEYS = ["id", "source", "num_frames", "dt", "num_agents", "num_lanes", "num_traffic_lights", "ego_id"]


def scene(seed):
    return synthetic_scenario(seed, num_agents=5, num_frames=8, num_lanes=3, num_lights=2, points_per_lane=4)


@pytest.fixture
def files(tmp_path):
    """A folder with a 2-record TFRecord (no extension: detection is by content) and a pickle."""
    folder = tmp_path / "scenes"
    folder.mkdir()
    write_womd_tfrecord(folder / "shard-00000", [scene(0), scene(1)])
    pkl = scenario_to_scenarionet_dict(scene(2))
    (folder / "sd_x.pkl").write_bytes(pickle.dumps(pkl))
    return folder


def run(capsys, *argv):
    rc = main(["inspect", *map(str, argv)])
    out, err = capsys.readouterr()
    return rc, out.splitlines(), err.splitlines()


def test_json_lines_have_exactly_the_summary_keys(files, capsys):
    rc, out, err = run(capsys, files, "--json")
    assert rc == 0 and err == []
    rows = [json.loads(line) for line in out]
    assert [list(r) for r in rows] == [KEYS] * 3
    expected = [scene(2), scene(0), scene(1)]  # sorted by file name: sd_x.pkl < shard-00000
    assert [r["id"] for r in rows] == [s.id for s in expected]
    assert [r["source"] for r in rows] == ["scenarionet:womd", "womd", "womd"]
    assert rows[1] == {"id": expected[1].id, "source": "womd", "num_frames": 8, "dt": 0.1, "num_agents": 5,
                       "num_lanes": 3, "num_traffic_lights": 2, "ego_id": "1000"}


def test_table_has_a_header_and_a_row_per_scene(files, capsys):
    rc, out, _ = run(capsys, files / "shard-00000")
    assert rc == 0 and out[0].split()[:3] == ["id", "source", "frames"] and len(out) == 3
    assert out[1].split()[:3] == [scene(0).id, "womd", "8"]


def _truncated(path):
    write_womd_tfrecord(path, [scene(0), scene(1)])
    path.write_bytes(path.read_bytes()[:-10])


def _flipped(path):
    write_womd_tfrecord(path, [scene(0), scene(1)])
    data = bytearray(path.read_bytes())
    data[30] ^= 0x04
    path.write_bytes(bytes(data))


def _os_system(path):
    path.write_bytes(b"cos\nsystem\n(S'echo hacked'\ntR.")


def _broken_scene(field, value):
    def write(path):
        d = scenario_to_scenarionet_dict(scene(3))
        state = d["tracks"]["1002" if field != "valid" else "1000"]["state"]
        state[field][:] = value
        path.write_bytes(pickle.dumps(d))

    return write


@pytest.mark.parametrize("maker, name, expected", [
    (_truncated, "cut.tfrecord", r"cut.tfrecord \[record 1\]: truncated record"),
    (_flipped, "flip.tfrecord", r"flip.tfrecord \[record 0\]: payload CRC mismatch"),
    (_os_system, "evil.pkl", r"evil.pkl: refused to unpickle global os.system"),
    (_broken_scene("position", np.nan), "nan.pkl", r"nan.pkl: scenario [0-9a-f]{16}, field x: non-finite value"),
    (_broken_scene("length", 0.0), "zero.pkl", r"zero.pkl: scenario [0-9a-f]{16}, field length: non-positive box"),
    (_broken_scene("valid", False), "noego.pkl", r"noego.pkl: scenario [0-9a-f]{16}, field ego: ego 1000 is never valid"),
])
def test_bad_input_gives_one_clear_line(tmp_path, capsys, maker, name, expected):
    import re

    maker(tmp_path / name)
    rc, out, err = run(capsys, tmp_path / name, "--json")
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith("vgtraj inspect: error: ") and re.search(expected, err[0]), err[0]
    assert "Traceback" not in err[0]
    if name.endswith("tfrecord"):  # records before the damage were still shown
        assert len(out) == (1 if name == "cut.tfrecord" else 0)


def test_skip_bad_continues_and_reports_the_count(files, capsys):
    _os_system(files / "evil.pkl")
    _flipped(files / "flip.tfrecord")
    rc, out, err = run(capsys, files, "--json", "--skip-bad")
    assert rc == 0
    assert len(out) == 4  # 3 good scenes + record 1 of flip.tfrecord (record 0 is the damaged one)
    assert err[-1] == "vgtraj inspect: 4 scenarios read, 2 bad files/records skipped"
    assert sum("skipped:" in line for line in err) == 2


def test_missing_empty_and_foreign_paths(tmp_path, capsys):
    rc, _, err = run(capsys, tmp_path / "nope")
    assert rc == 2 and "nope: no such file or folder" in err[0]
    rc, _, err = run(capsys, tmp_path)
    assert rc == 2 and "no WOMD TFRecords or ScenarioNet pickles found" in err[0]
    (tmp_path / "notes.txt").write_text("hello world, not a scene")
    rc, _, err = run(capsys, tmp_path / "notes.txt")
    assert rc == 2 and "notes.txt: neither a WOMD TFRecord" in err[0]
    (tmp_path / "empty.tfrecord").write_bytes(b"")
    rc, _, err = run(capsys, tmp_path / "empty.tfrecord")
    assert rc == 2 and "empty.tfrecord: empty file" in err[0]
    assert tfrecord.looks_like_tfrecord(b"") is False


def test_skip_bad_survives_a_crafted_pickle_among_good_scenes(files):
    """The dtype gadget that made numpy read attacker bytes as a pointer (SIGSEGV, ending the whole run)
    is one skipped file now; run in a child so a crash fails the test instead of killing pytest."""
    import subprocess
    import sys

    from test_hostile_pickles import GADGETS, P2, STOP

    (files / "sd_crafted.pkl").write_bytes(P2 + GADGETS["object dtype with flags 0, read by scalar()"] + STOP)
    code = "import sys; from vgtraj.cli import main; sys.exit(main(sys.argv[1:]))"
    done = subprocess.run([sys.executable, "-c", code, "inspect", str(files), "--json", "--skip-bad"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    assert len(done.stdout.splitlines()) == 3
    err = done.stderr.splitlines()
    assert any("sd_crafted.pkl: dtype 'O8' is not an admitted kind" in line for line in err), err
    assert err[-1] == "vgtraj inspect: 3 scenarios read, 1 bad files/records skipped"
