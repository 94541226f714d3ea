"""The `mcap` library's own checks on every MCAP the workbench writes: the summary (statistics,
channel counts, chunk indexes) agrees with the messages, every chunk's and the data section's CRC
holds, and a file with the ``ros2`` profile carries only ROS 2 channels (CDR, ros2msg schemas)."""

from __future__ import annotations

import itertools
from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import SeekingReader
from mcap.stream_reader import StreamReader

NAMES = ["export", "map-only", "record-map", "record"]


@pytest.mark.parametrize("name", NAMES)
def test_mcap_summary_matches_the_messages(mcaps: dict[str, Path], name: str) -> None:
    with open(mcaps[name], "rb") as fh:
        reader = SeekingReader(fh, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        counts: Counter[int] = Counter()
        for _, channel, message in reader.iter_messages():
            counts[channel.id] += 1
            assert message.log_time >= summary.statistics.message_start_time
            assert message.log_time <= summary.statistics.message_end_time
    assert sum(counts.values()) == summary.statistics.message_count > 0
    assert dict(counts) == dict(summary.statistics.channel_message_counts)
    assert summary.chunk_indexes


@pytest.mark.parametrize("name", NAMES)
def test_mcap_crcs_hold(mcaps: dict[str, Path], name: str) -> None:
    with open(mcaps[name], "rb") as fh:
        records = list(StreamReader(fh, validate_crcs=True, skip_magic=False).records)
    assert type(records[-1]).__name__ == "Footer"


@pytest.mark.parametrize("name", NAMES)
def test_mcap_ros2_profile_holds_only_ros2_channels(mcaps: dict[str, Path], name: str) -> None:
    with open(mcaps[name], "rb") as fh:
        reader = SeekingReader(fh)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert (channel.message_encoding, schema.encoding) == ("cdr", "ros2msg"), channel.topic
        assert "/msg/" in schema.name
        assert "offered_qos_profiles" in channel.metadata


def _log_times_in_file_order(path: Path) -> list[int]:
    with open(path, "rb") as fh:
        return [
            r.log_time
            for r in StreamReader(fh, skip_magic=False).records
            if type(r).__name__ == "Message"
        ]


@pytest.mark.parametrize("name", NAMES)
def test_mcap_log_times_never_go_back(mcaps: dict[str, Path], name: str) -> None:
    times = _log_times_in_file_order(mcaps[name])
    assert times and all(a <= b for a, b in itertools.pairwise(times))


def test_mcap_log_times_of_record_map_through_the_pty_never_go_back(tmp_path: Path) -> None:
    from drivers.lms2xx.virtual import VirtualLMS291
    from workbench.app.cli import main

    out = tmp_path / "pty.mcap"
    with VirtualLMS291(paced=False, seed=5) as dev:
        port = dev.serve_pty()
        argv = ["record", "--port", port, "--baud", "500000", "--count", "80", "--map"]
        assert main([*argv, "--map-every", "0.5", "--out", str(out)]) == 0
    times = _log_times_in_file_order(out)
    back = [(k, a, b) for k, (a, b) in enumerate(itertools.pairwise(times)) if b < a]
    assert not back, back[:3]
