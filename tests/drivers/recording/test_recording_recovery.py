"""Recordings that survive: only complete message groups, resynchronisation after a damaged
chunk (with the byte range lost), a damaged channel definition, and `kill -9` of `workbench
record` at random moments (≤ 1 s lost)."""

from __future__ import annotations

import logging
import multiprocessing
import os
import re
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from drivers.recording import Recorder, RecordingError, read_recording
from tests.conftest import make_block
from workbench.rangelog import save_range_log
from workbench.scan import ScanBlock

N_SCANS = 120


def _scans_of(blocks: list[ScanBlock]) -> list[int]:
    """The scan numbers (make_block: t = k / 37.5) of replayed one-scan blocks."""
    return [round(float(b.t[0]) * 37.5) for b in blocks]


def _check_subset(back: list[ScanBlock], block: ScanBlock) -> list[int]:
    """Every replayed scan is one of the source's, whole (ranges, pan, tilt and pose), in order."""
    ks = _scans_of(back)
    assert ks == sorted(set(ks))
    for k, b in zip(ks, back, strict=True):
        np.testing.assert_array_equal(b.ranges[0], block.ranges[k].astype(np.float32))
        assert b.pan[0] == block.pan[k] and b.tilt[0] == block.tilt[k]
        assert b.pose is not None
        np.testing.assert_allclose(b.pose[0], block.pose[k], atol=1e-12)
    if back:
        ScanBlock.concat(back)  # no field present in some blocks and missing in others
    return ks


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, ScanBlock, list[int]]:
    """A finished recording of N_SCANS scans with poses in small chunks, and its chunk offsets."""
    from mcap.reader import SeekingReader

    path = tmp_path_factory.mktemp("rec") / "src.mcap"
    block = make_block(N_SCANS, 361, seed=2, full=True)
    with Recorder(path, chunk_size=8 * 1024) as rec:
        for k in range(N_SCANS):
            rec.write(block.scans(slice(k, k + 1)))
    with open(path, "rb") as fh:
        summary = SeekingReader(fh).get_summary()
    assert summary is not None
    starts = sorted(c.chunk_start_offset for c in summary.chunk_indexes)
    assert len(starts) > 10
    return path, block, starts


def _groups_per_chunk(path: Path) -> list[list[int]]:
    """The message sequences of the per-scan topics in each chunk of a finished file (the
    static messages, /tf_static and the URDF, are written once before the scans)."""
    from mcap.records import Channel, Chunk, Message
    from mcap.stream_reader import StreamReader, breakup_chunk

    static = {"/tf_static", "/robot_description"}
    topics: dict[int, str] = {}
    out = []
    with open(path, "rb") as fh:
        for r in StreamReader(fh, emit_chunks=True).records:
            if isinstance(r, Chunk):
                seqs = []
                for m in breakup_chunk(r):
                    if isinstance(m, Channel):
                        topics[m.id] = m.topic
                    elif isinstance(m, Message) and topics.get(m.channel_id) not in static:
                        seqs.append(m.sequence)
                if seqs:
                    out.append(seqs)
    return out


def test_chunks_hold_whole_message_groups(recording: tuple[Path, ScanBlock, list[int]]) -> None:
    path, _, _ = recording
    chunks = _groups_per_chunk(path)
    seen: set[int] = set()
    for seqs in chunks:
        assert not (set(seqs) & seen)  # no group continues in a later chunk
        seen |= set(seqs)
        for s in set(seqs):
            assert seqs.count(s) == 4  # scan, joints, pose, /tf
    assert seen == set(range(N_SCANS))


def test_a_flipped_bit_costs_at_most_its_chunk(
    recording: tuple[Path, ScanBlock, list[int]],
    tmp_path: Path,
    caplog: pytest.LogCaptureFixture,
) -> None:
    path, block, starts = recording
    data = path.read_bytes()
    per_chunk = max(len(set(s)) for s in _groups_per_chunk(path))
    gen = np.random.default_rng(7)
    # anywhere in the data section, and every field of the chunk headers (lengths included)
    flips = [(int(p), int(gen.integers(8))) for p in gen.integers(starts[0], len(data), 24)]
    flips += [(starts[2], bit) for bit in range(8)]  # the opcode: into another record type
    flips += [(starts[3] + off, int(gen.integers(8))) for off in (1, 3, 8, 20, 36, 38, 41, 47)]
    flipped = tmp_path / "flipped.mcap"
    for pos, bit in flips:
        bad = bytearray(data)
        bad[pos] ^= 1 << bit
        flipped.write_bytes(bytes(bad))
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="drivers.recording"):
            back = list(read_recording(flipped))
        ks = _check_subset(back, block)
        lost = N_SCANS - len(ks)
        assert lost <= per_chunk, (pos, lost)
        if lost:  # the warning says which bytes were lost, and they hold the flipped bit
            ranges = [(int(a), int(b)) for a, b in re.findall(r"bytes (\d+)-(\d+)", caplog.text)]
            assert any(a <= pos < b for a, b in ranges), (pos, caplog.text)


def test_a_flip_near_the_start_keeps_the_later_chunks(
    recording: tuple[Path, ScanBlock, list[int]], tmp_path: Path
) -> None:
    """The first chunk holds the channel definitions; the summary (finished file) and the
    channel announcements outside the chunks (cut file) still name the channels."""
    path, block, starts = recording
    data = path.read_bytes()
    bad = bytearray(data)
    bad[starts[1] + 200] ^= 0x10  # chunk 0 holds /tf_static and the URDF; chunk 1 the first scans
    flipped = tmp_path / "flipped.mcap"
    for cut in (len(data), starts[6]):  # finished, and cut by a kill as well
        flipped.write_bytes(bytes(bad[:cut]))
        ks = _check_subset(list(read_recording(flipped)), block)
        first = len(set(_groups_per_chunk(path)[0]))
        assert ks[0] == first  # the first chunk is lost, everything after it is there
        if cut == len(data):
            assert ks == list(range(first, N_SCANS))


def test_a_group_split_across_chunks_is_dropped_when_the_file_is_cut(tmp_path: Path) -> None:
    """A recording by another writer (or by ours before groups were kept whole): the last
    group of a cut file may lack its pose; it is not yielded."""
    from mcap.writer import Writer
    from mcap_ros2._dynamic import serialize_dynamic

    from drivers.recording import MSGDEFS, TOPIC_JOINTS, TOPIC_POSE, TOPIC_SCAN, _pose_to_msg

    block = make_block(40, 361, seed=4, full=True)
    path = tmp_path / "split.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=3000)  # closes a chunk in the middle of a group
        w.start(profile="ros2")
        ids = {}
        enc = {}
        for topic, datatype in (
            (TOPIC_SCAN, "sensor_msgs/msg/LaserScan"),
            (TOPIC_JOINTS, "sensor_msgs/msg/JointState"),
            (TOPIC_POSE, "geometry_msgs/msg/PoseStamped"),
        ):
            sid = w.register_schema(datatype, "ros2msg", MSGDEFS[datatype].encode())
            ids[topic] = w.register_channel(topic, "cdr", sid)
            enc[topic] = serialize_dynamic(datatype, MSGDEFS[datatype])[datatype]
        for k in range(40):
            t = float(block.t[k])
            head = {"stamp": {"sec": 0, "nanosec": round(t * 1e9)}, "frame_id": "laser"}
            msgs = {
                TOPIC_SCAN: {
                    "header": head, "angle_min": float(block.angles[0]),
                    "angle_max": float(block.angles[-1]),
                    "angle_increment": float(block.angles[1] - block.angles[0]),
                    "time_increment": 0.0, "scan_time": 0.0, "range_min": 0.0,
                    "range_max": 81.0, "ranges": block.ranges[k].tolist(), "intensities": [],
                },
                TOPIC_JOINTS: {
                    "header": head, "name": ["pan", "tilt"],
                    "position": [float(block.pan[k]), float(block.tilt[k])],
                    "velocity": [], "effort": [],
                },
                TOPIC_POSE: {"header": head, "pose": _pose_to_msg(block.pose[k])},
            }  # fmt: skip
            for topic, m in msgs.items():
                ns = round(t * 1e9)
                w.add_message(ids[topic], ns, enc[topic](m), ns, sequence=k)
        w.finish()
    data = path.read_bytes()
    groups = _groups_per_chunk(path)
    split = [i for i, seqs in enumerate(groups) if seqs.count(seqs[-1]) < 3]
    assert split  # the writer did split groups
    from mcap.reader import SeekingReader

    with open(path, "rb") as fh:
        summary = SeekingReader(fh).get_summary()
    assert summary is not None
    ends = sorted(c.chunk_start_offset + c.chunk_length for c in summary.chunk_indexes)
    for i in split:
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(data[: ends[i]])
        back = list(read_recording(cut))
        assert all(b.pose is not None for b in back)
        ks = _scans_of(back)
        assert ks == list(range(groups[i][-1]))  # the split group is dropped, the rest kept
        if back:
            ScanBlock.concat(back)
    assert groups[split[-1]][-1] > 10


def test_not_an_mcap_file_is_an_error_and_an_empty_one_is_empty(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not a recording at all" * 10)
    with pytest.raises(RecordingError, match=r"junk.mcap: not an MCAP recording"):
        list(read_recording(junk))
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    assert list(read_recording(empty)) == []  # killed before its first byte
    magic = tmp_path / "magic.mcap"
    magic.write_bytes(b"\x89MCA")
    assert list(read_recording(magic)) == []


# -- kill -9 at random moments ---------------------------------------------------------------


def _record(argv: list[str]) -> None:  # runs in a forked child: `workbench record ...`
    from workbench.app.cli import main

    raise SystemExit(main(argv))


def _last_log_time(path: Path) -> float | None:
    """The latest log time (host time when written or received, s) of a message in `path`."""
    from mcap.stream_reader import StreamReader

    last = 0
    with open(path, "rb") as fh:
        try:
            for r in StreamReader(fh).records:
                last = max(last, getattr(r, "log_time", 0))
        except Exception:  # the cut record at the end
            pass
    return last * 1e-9 if last else None


def _kill_at_random(
    argv: list[str], out: Path, gen: np.random.Generator, *, ready: float, late: float
) -> tuple[list[ScanBlock], float | None, float]:
    """Run `workbench record` (forked: no interpreter start-up), wait until its file exists
    plus `ready` s, kill -9 it at a random moment within `late` s more. Returns the replay, how
    much the recording lacks (the kill time minus the last message's time, or None for an
    empty file) and the seconds from the file's creation to the kill."""
    proc = multiprocessing.get_context("fork").Process(target=_record, args=(argv,))
    proc.start()
    try:
        deadline = time.monotonic() + 60
        while not (out.exists() and out.stat().st_size > 0) and time.monotonic() < deadline:
            time.sleep(0.005)
        born = time.time()
        time.sleep(ready + float(gen.uniform(0.0, late)))
        killed_at = time.time()
        os.kill(proc.pid, signal.SIGKILL)
        proc.join(timeout=10)
    finally:
        if proc.is_alive():
            proc.kill()
    back = list(read_recording(out))
    last = _last_log_time(out)
    return back, (None if last is None else killed_at - last), killed_at - born


@pytest.mark.slow
def test_kill_9_of_record_at_random_moments_loses_at_most_a_second(tmp_path: Path) -> None:
    """`workbench record` from a source with poses, killed 20 times at random moments (from its
    start to 1.5 s in): the replay is exactly the source's first scans, whole groups only, and
    no message written more than 1 s before the kill is missing (DESIGN §3: flushed at least
    every second). The recorder stamps each message with the host time it was written (its
    log time), so the last one in the file says how much was lost."""
    n = 20_000
    block = make_block(n, 91, seed=9, full=True)
    block = block.replace(labels=None, keep=None, codes=None, beam_time=None)
    log_path = tmp_path / "source.npz"
    save_range_log(log_path, block)
    gen = np.random.default_rng(17)
    losses = []
    for k in range(20):
        out = tmp_path / f"killed{k}.mcap"
        argv = ["--quiet", "record", "--port", f"npz://{log_path}", "--out", str(out)]
        back, lost, alive = _kill_at_random(argv, out, gen, ready=0.0, late=1.5)
        assert _scans_of(back) == list(range(len(back)))  # the source's first scans, in order
        for i in range(0, len(back), max(1, len(back) // 50)):
            np.testing.assert_array_equal(back[i].ranges[0], block.ranges[i].astype(np.float32))
            np.testing.assert_allclose(back[i].pose[0], block.pose[i], atol=1e-12)
        if back:
            ScanBlock.concat(back)  # whole groups: every scan has its pose
        assert len(back) < n  # still recording when killed
        if lost is None:  # nothing flushed yet: it had not been recording for a second
            assert alive <= 1.0, (k, alive)
        else:
            losses.append(lost)
            assert lost <= 1.0, (k, lost)
    print("kill -9 of record from a range log: lost (s)", np.round(sorted(losses), 3).tolist())
    assert len(losses) >= 10


@pytest.mark.slow
def test_kill_9_of_record_from_a_paced_lms_loses_at_most_a_second(tmp_path: Path) -> None:
    """The same against the virtual LMS291 streaming in real time (37.5 scans/s at 500 kbaud,
    where the 64 KiB chunks would take 0.8 s to fill): what the file holds is exactly what the
    device sent, and it lacks at most the last second."""
    from drivers.lms2xx.virtual import VirtualLMS291

    gen = np.random.default_rng(5)
    losses = []
    with VirtualLMS291(paced=True) as dev:
        port = dev.serve_pty()
        for k in range(4):
            out = tmp_path / f"lms{k}.mcap"
            argv = ["--quiet", "record", "--port", port, "--baud", "500000", "--out", str(out)]
            overruns = dev.counters.overruns
            back, lost, _ = _kill_at_random(argv, out, gen, ready=0.7, late=2.0)
            assert back and lost is not None
            idx = [b.meta["scan_index"] for b in back]
            assert idx[0] == 0 and np.all(np.diff(idx) >= 1)
            # a gap only where the device found the port full (the recorder did not read in
            # time, on a loaded machine): never a scan that was read and then not written
            missing = idx[-1] + 1 - len(idx)
            assert missing <= dev.counters.overruns - overruns
            # the session's scan 0 is some device scan d0: every scan is the one it sent
            d0 = next(
                i
                for i in range(100_000)
                if (w := dev.sent_words(i)) is not None and np.array_equal(w, back[0].codes[0])
            )
            for b in back:
                want = dev.sent_words(d0 + b.meta["scan_index"])
                assert want is not None
                np.testing.assert_array_equal(b.codes[0], want)
            losses.append(lost)
            assert lost <= 1.0, (k, lost)
    print("kill -9 of record from the paced virtual LMS: lost (s)", np.round(losses, 3).tolist())


def test_recorder_flushes_between_groups_within_half_the_interval(tmp_path: Path) -> None:
    """Without the flusher thread: a group written half a flush interval after the last flush
    closes the chunk itself; a chunk never closes inside a group."""
    path = tmp_path / "r.mcap"
    rec = Recorder(path, flush_interval=3600.0, chunk_size=10**9)
    try:
        rec._stop.set()  # no background flushes
        block = make_block(6, 361, seed=1, full=True)
        rec.write(block.scans(slice(0, 3)))
        assert list(read_recording(path)) == []  # nothing closed yet
        rec.flush_interval = 0.0
        rec.write(block.scans(slice(3, 6)))
        back = list(read_recording(path))
        assert _scans_of(back) == list(range(6))
    finally:
        rec.close()
