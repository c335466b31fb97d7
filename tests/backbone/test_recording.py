"""The MCAP recording format: what is written reads back, and broken files are named."""

from __future__ import annotations

import numpy as np
import pytest

from services.capture_replay.readers import read_recording
from shared.errors import RecordingError
from shared.messages import FootContacts, SkeletonFrame
from shared.recording import RecordingWriter, read_messages

from backbone_samples import samples, topic_samples


def _frames(n: int, t0: float = 1000.0):
    rng = np.random.default_rng(0)
    pos = rng.normal(0, 0.3, (n, 75)) + np.tile([0, 0, 2.5], 25)
    for i in range(n):
        stamp = t0 + i / 30
        yield SkeletonFrame.build(origin_stamp_s=stamp, body_id=5, frame_index=i, positions_camera=tuple(pos[i]), tracking=("tracked",) * 25,
                                  hand_left="open" if i % 2 else "closed"), FootContacts.build(origin_stamp_s=stamp, frame_index=i, left=True, right=i % 3 == 0), pos[i]


def test_messages_round_trip_through_an_mcap_file(tmp_path):
    path = tmp_path / "all.mcap"
    originals = topic_samples()
    with RecordingWriter(path) as w:
        for i, (topic, m) in enumerate(originals):
            w.write(topic, m, log_time_s=1000.0 + i)
    back = list(read_messages(path))
    assert [(b.topic, b.message) for b in back] == originals


def test_a_logged_skeleton_replays_as_the_same_sequence(tmp_path):
    path = tmp_path / "run.mcap"
    expected = []
    with RecordingWriter(path) as w:
        for frame, contacts, pos in _frames(12):
            w.write("capture/skeleton", frame)
            w.write("capture/contacts", contacts)
            expected.append(pos)
    seq = read_recording(path)
    assert len(seq) == 12
    np.testing.assert_allclose(seq.positions.reshape(12, 75), np.array(expected))
    np.testing.assert_allclose(seq.times, np.arange(12) / 30, atol=1e-6)
    assert seq.contacts[:, 0].all() and list(seq.contacts[:4, 1]) == [True, False, False, True]
    assert seq.body_id == 5 and list(seq.hand_left[:2]) == [3, 2]


def test_writing_a_message_on_the_wrong_topic_is_refused(tmp_path):
    with RecordingWriter(tmp_path / "x.mcap") as w:
        with pytest.raises(KeyError, match="carries"):
            w.write("nao/state", next(_frames(1))[0])


def test_a_corrupt_file_names_itself(tmp_path):
    path = tmp_path / "broken.mcap"
    path.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)
    with pytest.raises(RecordingError, match="broken.mcap"):
        list(read_messages(path))


def test_a_recording_without_skeleton_frames_says_so(tmp_path):
    path = tmp_path / "empty.mcap"
    with RecordingWriter(path) as w:
        w.write("capture/contacts", FootContacts.build(frame_index=0, left=True, right=True))
    with pytest.raises(RecordingError, match="no capture/skeleton"):
        read_recording(path)
