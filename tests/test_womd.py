"""WOMD TFRecords: CRC-32C, framing, the project's proto schema, and the reader's mapping onto Scenario."""

import os
import struct
import tracemalloc

import numpy as np
import pytest

from vgtraj.errors import InputError
from vgtraj.scenario import LightState
from vgtraj.sources import iter_scenarios, read_womd, tfrecord, write_womd_tfrecord
from vgtraj.sources.womd import parse_record, synthetic_scenario

FIELDS = ("x", "y", "heading", "length", "width", "valid", "agent_types", "agent_ids", "lights_pos",
          "lights_state", "lights_raw")


def small(seed, **kw):
    kw = {"num_agents": 6, "num_frames": 12, "num_lanes": 4, "num_lights": 3, "points_per_lane": 5, **kw}
    return synthetic_scenario(seed, **kw)


def test_crc32c_known_values():
    assert tfrecord.crc32c(b"123456789") == 0xE3069283  # the CRC-32C check value
    assert tfrecord.crc32c(b"") == 0 and tfrecord.crc32c(bytes(32)) == 0x8A9136AA  # RFC 3720 B.4


def test_framing_matches_tfrecord_layout(tmp_path):
    path = tmp_path / "two.tfrecord"
    tfrecord.write_records(path, [b"hello", b""])
    raw = path.read_bytes()
    assert len(raw) == (16 + 5) + 16
    length, length_crc = struct.unpack("<QI", raw[:12])
    assert length == 5 and length_crc == tfrecord.masked_crc(raw[:8])
    c = tfrecord.crc32c(b"hello")
    assert struct.unpack("<I", raw[17:21])[0] == (((c >> 15) | (c << 17)) + 0xA282EAD8) & 0xFFFFFFFF
    assert list(tfrecord.iter_records(path)) == [b"hello", b""]


def _key(number, wire):
    return bytes([number << 3 | wire])


def _len(number, payload):
    return _key(number, 2) + bytes([len(payload)]) + payload


def test_schema_field_numbers_follow_the_spec():
    """A Scenario encoded by hand from womd.md's field numbers (not with our schema) reads back right."""

    def state(x, y, heading, length, width, valid):
        return (_key(2, 1) + struct.pack("<d", x) + _key(3, 1) + struct.pack("<d", y) + _key(5, 5)
                + struct.pack("<f", length) + _key(6, 5) + struct.pack("<f", width) + _key(8, 5)
                + struct.pack("<f", heading) + _key(11, 0) + bytes([valid]))

    track0 = _key(1, 0) + bytes([42]) + _key(2, 0) + bytes([1]) + _len(3, state(1.5, -2.0, 0.5, 4.5, 2.0, 1)) \
        + _len(3, state(2.5, -2.0, 0.5, 4.5, 2.0, 1))
    track1 = _key(1, 0) + bytes([7]) + _key(2, 0) + bytes([2]) + _len(3, state(0, 0, 0, 0, 0, 0)) \
        + _len(3, state(9.0, 1.0, -1.0, 0.8, 0.7, 1))
    point = _key(1, 1) + struct.pack("<d", 3.0) + _key(2, 1) + struct.pack("<d", 4.0)
    lane = _key(2, 0) + bytes([2]) + _len(8, point) + _len(8, point)
    feature = _key(1, 0) + bytes([11]) + _len(3, lane)
    road_line = _key(1, 0) + bytes([12]) + _len(4, _key(1, 0) + bytes([1]) + _len(2, point))
    signal = _key(1, 0) + bytes([11]) + _key(2, 0) + bytes([5]) + _len(3, point)
    payload = (b"".join(_key(1, 1) + struct.pack("<d", t) for t in (0.0, 0.1)) + _len(2, track0) + _len(2, track1)
               + _len(5, b"00000000deadbeef") + _key(6, 0) + bytes([1]) + _len(7, b"") + _len(7, _len(1, signal))
               + _len(8, feature) + _len(8, road_line) + _key(10, 0) + bytes([1]))
    s = parse_record(payload, "hand.tfrecord", 0)
    assert s.id == "00000000deadbeef" and s.source == "womd" and s.dt == pytest.approx(0.1)
    assert s.agent_ids.tolist() == ["42", "7"] and s.agent_types.tolist() == [0, 1]  # vehicle, pedestrian
    assert s.ego == 1 and s.ego_id == "7"
    np.testing.assert_allclose(s.x, [[1.5, 2.5], [0, 9.0]])
    np.testing.assert_allclose(s.heading[1], [0, -1.0])
    np.testing.assert_allclose(s.length[1], [0, 0.8], rtol=1e-6)
    assert s.valid.tolist() == [[True, True], [False, True]]
    assert len(s.lanes) == 1 and s.lane_types == ["LANE_SURFACE_STREET"]  # the road line is not a lane
    np.testing.assert_allclose(s.lanes[0], [[3, 4], [3, 4]])
    assert s.meta["light_ids"] == ["11"] and s.lights_pos.tolist() == [[3, 4]]
    assert s.lights_raw.tolist() == [[-1, 5]]  # not reported in frame 0, CAUTION in frame 1
    assert s.lights_state.tolist() == [[LightState.UNKNOWN, LightState.YELLOW]]


def test_written_tfrecord_reads_back_field_by_field(tmp_path):
    scenes = [small(seed) for seed in range(3)]
    path = tmp_path / "scenes.tfrecord"
    assert write_womd_tfrecord(path, scenes) == 3
    back = list(read_womd(path))
    assert [s.meta["record"] for s in back] == [0, 1, 2]
    for a, b in zip(scenes, back):
        assert (a.id, a.dt, a.ego, a.lane_types) == (b.id, b.dt, b.ego, b.lane_types)
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        assert all(np.array_equal(p, q) for p, q in zip(a.lanes, b.lanes))
        assert b.meta["light_ids"] == a.meta["light_ids"] and b.meta["file"] == str(path)


def test_signal_codes_map_onto_light_states(tmp_path):
    s = small(0, num_frames=10, num_lights=1)
    s.lights_raw = np.array([[0, 1, 2, 3, 4, 5, 6, 7, 8, -1]], np.int16)
    write_womd_tfrecord(tmp_path / "s.tfrecord", [s])
    (b,) = read_womd(tmp_path / "s.tfrecord")
    u, r, y, g = LightState.UNKNOWN, LightState.RED, LightState.YELLOW, LightState.GREEN
    assert b.lights_state.tolist() == [[u, r, y, g, r, y, g, r, y, u]]
    assert b.lights_raw.tolist() == s.lights_raw.tolist()


@pytest.fixture
def three(tmp_path):
    path = tmp_path / "three.tfrecord"
    write_womd_tfrecord(path, [small(seed) for seed in range(3)])
    sizes = [12 + 4 + len(p) + 4 for p in tfrecord.iter_records(path)]
    return path, sizes


def test_truncated_file_names_record(three):
    path, sizes = three
    data = path.read_bytes()
    path.write_bytes(data[: sizes[0] + sizes[1] + 30])
    with pytest.raises(InputError, match=r"\[record 2\]: truncated record"):
        list(read_womd(path))
    path.write_bytes(data[: sizes[0] + 5])
    with pytest.raises(InputError, match=r"\[record 1\]: truncated record header"):
        list(read_womd(path))


def test_flipped_payload_byte_is_a_payload_crc_mismatch_and_can_be_skipped(three):
    path, sizes = three
    data = bytearray(path.read_bytes())
    data[sizes[0] + 12 + 40] ^= 0x01  # inside record 1's payload
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"\[record 1\]: payload CRC mismatch"):
        list(read_womd(path))
    counts = {}
    kept = list(iter_scenarios([path], skip_bad=True, counts=counts))
    assert [s.meta["record"] for s in kept] == [0, 2]
    assert counts["skipped"] == 1 and "payload CRC" in counts["errors"][0]


def test_flipped_length_byte_is_a_length_crc_mismatch(three):
    path, sizes = three
    data = bytearray(path.read_bytes())
    data[sizes[0] + 2] ^= 0x10
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"\[record 1\]: length CRC mismatch"):
        list(read_womd(path))
    counts = {}
    assert len(list(iter_scenarios(path, skip_bad=True, counts=counts))) == 1  # framing lost after record 0
    assert counts["skipped"] == 1


def test_payload_that_is_not_a_scenario(tmp_path):
    path = tmp_path / "junk.tfrecord"
    tfrecord.write_records(path, [b"\xff\xff\xff\xff not a proto"])
    with pytest.raises(InputError, match=r"junk.tfrecord \[record 0\]: record is not a WOMD Scenario"):
        list(read_womd(path))


def test_streaming_memory_stays_bounded(tmp_path):
    """Peak traced memory while streaming 20 records stays a few records' worth, far below the file."""
    path = tmp_path / "many.tfrecord"
    write_womd_tfrecord(path, (small(seed, num_agents=20, num_frames=91, num_lanes=30) for seed in range(20)))
    record = max(len(p) for p in tfrecord.iter_records(path))
    next(iter(read_womd(path)))  # warm-up: first-use caches are not per-record memory
    tracemalloc.start()
    count = sum(1 for _ in read_womd(path))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert count == 20
    assert peak < 5 * record + 100_000 < os.path.getsize(path) / 2, (peak, record)


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        out.append((n & 0x7F) | (0x80 if n > 0x7F else 0))
        n >>= 7
        if not n:
            return bytes(out)


def _field(number: int, payload: bytes) -> bytes:
    return _key(number, 2) + _varint(len(payload)) + payload


def _header(length: int) -> bytes:
    head = struct.pack("<Q", length)
    return head + struct.pack("<I", tfrecord.masked_crc(head))


def _timestamps(count: int) -> bytes:
    return _field(1, struct.pack(f"<{count}d", *(0.1 * i for i in range(count))))  # packed doubles


HOSTILE_RECORDS = {
    # a CRC-valid length header that points 2**62 bytes past a 20-byte file
    "length pointing past the end": lambda: _header(2**62) + b"x" * 8,
    # 200k tracks with an id and no state (~5 bytes each) x 20k timestamps: 4e9 cells of dense arrays
    "empty tracks x timestamps (dense arrays of 100 GB)": lambda: tfrecord.encode_record(
        _timestamps(20_000) + _field(5, b"id") + _key(6, 0) + _varint(0)
        + b"".join(_field(2, _key(1, 0) + _varint(i)) for i in range(200_000))),
    # 40k signals, each in one frame only, x 40k timestamps: 1.6e9 int16 signal states
    "signals x timestamps (6 GB of signal states)": lambda: tfrecord.encode_record(
        _timestamps(40_000) + _field(5, b"id") + _field(2, _field(3, b""))
        + _field(7, b"".join(_field(1, _key(1, 0) + _varint(lane)) for lane in range(40_000)))),
}


@pytest.mark.parametrize("name", list(HOSTILE_RECORDS))
def test_hostile_record_is_one_named_error_in_bounded_memory(tmp_path, name):
    from isolated import run_cases

    path = tmp_path / "hostile.tfrecord"
    path.write_bytes(HOSTILE_RECORDS[name]())
    (result,) = run_cases([{"reader": "womd", "path": str(path)}])
    assert result["outcome"] == "error" and result["message"].startswith(f"{path} [record 0]: "), result
    assert result["rss_growth_mb"] < 300, result


def test_record_longer_than_the_cap_is_refused_unread(tmp_path, monkeypatch):
    path = tmp_path / "long.tfrecord"
    tfrecord.write_records(path, [b"a" * 64, b"b" * 200])
    monkeypatch.setattr(tfrecord, "MAX_RECORD_BYTES", 100)
    frames = list(tfrecord.iter_frames(path))
    assert frames[0][1] == b"a" * 64 and frames[1][1] is None
    assert "announces 200 bytes, more than the 100" in str(frames[1][2]) and len(frames) == 2
