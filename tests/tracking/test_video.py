"""Streaming frames: every frame once, in order, and clear errors for bad files."""

import threading

import cv2
import numpy as np
import pytest

from tracking.video import VideoError, iter_frames, read_frame, read_video_info


def write_noise_video(path, n_frames=12, size=(640, 480), fourcc="MJPG", seed=0):
    rng = np.random.default_rng(seed)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), 20, size)
    frames = []
    for f in range(n_frames):
        frame = np.full((size[1], size[0], 3), 40, np.uint8)
        frame[:, :] = rng.integers(0, 255, 3, dtype=np.uint8)  # one colour per frame
        cv2.putText(frame, str(f), (50, 200), cv2.FONT_HERSHEY_SIMPLEX, 4, (255, 255, 255), 6)
        writer.write(frame)
        frames.append(frame)
    writer.release()
    return frames


def test_streams_every_frame_in_order(tmp_path):
    written = write_noise_video(tmp_path / "v.avi")
    seen = list(iter_frames(tmp_path / "v.avi"))
    assert [i for i, _ in seen] == list(range(len(written)))
    for (_, frame), original in zip(seen, written):
        assert np.abs(frame.astype(int) - original).mean() < 6


def test_prefetch_gives_the_same_frames(tmp_path):
    write_noise_video(tmp_path / "v.avi")
    plain = [f for _, f in iter_frames(tmp_path / "v.avi")]
    ahead = [f for _, f in iter_frames(tmp_path / "v.avi", prefetch=3)]
    assert len(plain) == len(ahead)
    assert all(np.array_equal(a, b) for a, b in zip(plain, ahead))


@pytest.mark.parametrize("fourcc, suffix", [("MJPG", ".avi"), ("mp4v", ".mp4")])
def test_frames_are_those_opencvs_default_capture_decodes(tmp_path, fourcc, suffix):
    path = tmp_path / f"v{suffix}"
    write_noise_video(path, n_frames=30, fourcc=fourcc)  # one decoding thread, not OpenCV's two
    capture = cv2.VideoCapture(str(path))
    for index, frame in iter_frames(path):
        ok, expected = capture.read()
        assert ok and np.array_equal(frame, expected), index
    assert not capture.read()[0]
    capture.release()


def test_a_start_frame_skips_the_frames_before_it(tmp_path):
    write_noise_video(tmp_path / "v.avi")
    every = list(iter_frames(tmp_path / "v.avi"))
    later = list(iter_frames(tmp_path / "v.avi", start=5, stop=9, prefetch=2))
    assert [i for i, _ in later] == [5, 6, 7, 8]
    assert all(np.array_equal(f, every[i][1]) for i, f in later)
    with pytest.raises(VideoError, match="has 12 frames; it cannot start at frame 30"):
        list(iter_frames(tmp_path / "v.avi", start=30))


def test_stopping_early_ends_the_decoder_thread(tmp_path):
    write_noise_video(tmp_path / "v.avi", n_frames=30)
    frames = iter_frames(tmp_path / "v.avi", prefetch=2)
    next(frames)
    frames.close()
    assert not any(t.name == "monocap-decode" for t in threading.enumerate())


def test_cancel_stops_after_the_current_frame(tmp_path):
    write_noise_video(tmp_path / "v.avi")
    cancel = threading.Event()
    seen = []
    for index, _ in iter_frames(tmp_path / "v.avi", cancel=cancel):
        seen.append(index)
        cancel.set()
    assert seen == [0]


def test_read_frame_and_info(tmp_path):
    written = write_noise_video(tmp_path / "v.avi")
    info = read_video_info(tmp_path / "v.avi")
    assert (info.width, info.height, info.frame_count) == (640, 480, len(written))
    assert info.fps == pytest.approx(20)
    assert np.abs(read_frame(tmp_path / "v.avi", 5).astype(int) - written[5]).mean() < 6
    with pytest.raises(VideoError, match="no frame 99"):
        read_frame(tmp_path / "v.avi", 99)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(VideoError, match="does not exist"):
        list(iter_frames(tmp_path / "none.mp4"))


def test_not_a_video(tmp_path):
    (tmp_path / "text.mp4").write_text("not a video at all")
    with pytest.raises(VideoError, match="could not be opened.*re-encode"):
        list(iter_frames(tmp_path / "text.mp4"))


def test_truncated_avi_names_the_frame(tmp_path):
    write_noise_video(tmp_path / "v.avi", n_frames=20)
    data = (tmp_path / "v.avi").read_bytes()
    (tmp_path / "cut.avi").write_bytes(data[: len(data) // 2])
    with pytest.raises(VideoError, match=r"frame \d+ could not be decoded.*announces 20.*re-encode"):
        list(iter_frames(tmp_path / "cut.avi"))


def test_truncated_mp4_is_refused(tmp_path):
    write_noise_video(tmp_path / "v.mp4", fourcc="mp4v")
    data = (tmp_path / "v.mp4").read_bytes()
    (tmp_path / "cut.mp4").write_bytes(data[: int(len(data) * 0.8)])
    with pytest.raises(VideoError, match="truncated"):
        list(iter_frames(tmp_path / "cut.mp4", prefetch=2))


def test_wrong_size_says_the_size_and_the_fix(tmp_path):
    write_noise_video(tmp_path / "small.avi", size=(320, 240))
    with pytest.raises(VideoError, match="320x240.*640x480.*scale=640:480"):
        list(iter_frames(tmp_path / "small.avi"))
    assert len(list(iter_frames(tmp_path / "small.avi", expected_size=None))) == 12


def test_wrong_shape_is_padded_not_stretched(tmp_path):
    write_noise_video(tmp_path / "wide.avi", size=(640, 360))
    with pytest.raises(VideoError, match="640x360.*not 640:480.*force_original_aspect_ratio"
                                         "=decrease,pad=640:480") as error:
        list(iter_frames(tmp_path / "wide.avi"))
    assert "scale=640:480 " not in str(error.value) and "--focal-px" not in str(error.value)
    write_noise_video(tmp_path / "tall.avi", size=(360, 640), n_frames=2)
    with pytest.raises(VideoError, match="pad=640:480.*then 270 px wide.*--focal-px"):
        list(iter_frames(tmp_path / "tall.avi"))
