"""The BVH reader: hand-made files of every flavour, an independent FK, malformed files."""

from pathlib import Path

import numpy as np
import pybvh
import pytest
from scipy.spatial.transform import Rotation

from recon.bvh import BvhError, parse_bvh, read_bvh

MOCAP = Path(__file__).resolve().parents[3] / "shared" / "mocap"
CLIPS = sorted(MOCAP.rglob("*.bvh"))

TWO_JOINTS = """HIERARCHY
ROOT Hips
{
  OFFSET 1 2 3
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Arm
  {
    OFFSET 10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 5 0 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 0 0 0 0 0 0 0 0
1 2 3 90 0 0 0 0 90
"""


def _random_bvh(rng, n_frames=4):
    """Return (text, expected positions) of a 4-joint chain with random channel orders."""
    orders = ["".join(rng.permutation(list("XYZ"))) for _ in range(4)]
    offsets = rng.normal(size=(4, 3)) * 10
    values = rng.uniform(-170, 170, size=(n_frames, 4, 3))
    root_pos = rng.normal(size=(n_frames, 3)) * 50
    lines = ["HIERARCHY"]
    for j in range(4):
        lines += [("ROOT" if j == 0 else "JOINT") + f" J{j}", "{",
                  "OFFSET " + " ".join(f"{v:.6f}" for v in offsets[j])]
        rot = " ".join(f"{a}rotation" for a in orders[j])
        # The root lists its rotations first, as some exporters do.
        lines.append(f"CHANNELS 6 {rot} Xposition Yposition Zposition" if j == 0
                     else f"CHANNELS 3 {rot}")
    lines += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * 4
    lines += ["MOTION", f"Frames: {n_frames}", "Frame Time: 0.01"]
    for f in range(n_frames):
        row = list(values[f, 0]) + list(root_pos[f]) + list(values[f, 1:].ravel())
        lines.append(" ".join(f"{v:.10e}" for v in row))   # exponents, too
    expected = np.zeros((n_frames, 4, 3))
    for f in range(n_frames):
        world = Rotation.identity()
        for j in range(4):
            origin = root_pos[f] if j == 0 else expected[f, j - 1] + world.apply(offsets[j])
            expected[f, j] = origin
            world = world * Rotation.from_euler(orders[j], values[f, j], degrees=True)
    return "\r\n".join(lines).replace(" ", "\t"), expected


def test_two_joint_file_by_hand():
    data = parse_bvh(TWO_JOINTS)
    assert data.names == ("Hips", "Arm") and data.parents == (-1, 0)
    assert data.n_frames == 2 and data.fps == pytest.approx(30.0, rel=1e-5)
    pos = data.positions()
    # Position channels replace the root OFFSET (1 2 3), they are not added to it.
    assert np.allclose(pos[0], [[0, 0, 0], [10, 0, 0]])
    # Frame 1: root at (1, 2, 3) turned 90 degrees about Z: the arm points along +Y.
    assert np.allclose(pos[1], [[1, 2, 3], [1, 12, 3]])
    assert np.allclose(data.end_sites[1], [5, 0, 0])


def test_any_channel_order_tabs_crlf_exponents_match_scipy():
    rng = np.random.default_rng(7)
    for _ in range(5):
        text, expected = _random_bvh(rng)
        assert np.allclose(parse_bvh(text).positions(), expected, atol=1e-9)


def test_position_channels_on_a_child_replace_its_offset():
    text = TWO_JOINTS.replace("CHANNELS 3 Zrotation Xrotation Yrotation",
                              "CHANNELS 4 Xposition Zrotation Xrotation Yrotation")
    lines = text.splitlines()
    lines[-2], lines[-1] = "0 0 0 0 0 0 7 0 0 0", "0 0 0 0 0 0 -4 0 0 0"
    pos = parse_bvh("\n".join(lines)).positions()
    assert np.allclose(pos[:, 1], [[7, 0, 0], [-4, 0, 0]])


def test_frames_count_that_disagrees_with_the_data_is_tolerated():
    data = parse_bvh(TWO_JOINTS.replace("Frames: 2", "Frames: 5"))
    assert data.n_frames == 2 and data.declared_frames == 5


def test_brace_on_the_joint_line_and_names_with_spaces():
    text = TWO_JOINTS.replace("JOINT Arm\n  {", "JOINT Left Arm {")
    assert parse_bvh(text).names == ("Hips", "Left_Arm")


@pytest.mark.parametrize("edit, line", [
    (lambda t: t.replace("OFFSET 10 0 0", "OFFSET 10 zero 0"), 8),
    (lambda t: t.replace("Yrotation\n    End", "Wrotation\n    End"), 9),
    (lambda t: t.replace("0 0 0 0 0 0 0 0 0", "0 0 0 0 0 0 0 0"), 19),
    (lambda t: t.replace("1 2 3 90 0 0 0 0 90", "1 2 3 90 0 0 0 0 nan"), 20),
    (lambda t: t.replace("Frame Time: 0.0333333", "Frame Time: -1"), 18),
    (lambda t: t.replace("JOINT Arm", "JOINT Hips"), 6),
    (lambda t: t.replace("End Site", "End Sight"), 10),
])
def test_malformed_files_name_their_line(edit, line):
    with pytest.raises(BvhError, match=f"line {line}:"):
        parse_bvh(edit(TWO_JOINTS), where="bad.bvh")


def test_missing_file_and_no_motion():
    with pytest.raises(BvhError, match="does not exist"):
        read_bvh("/nonexistent/clip.bvh")
    with pytest.raises(BvhError, match="no MOTION"):
        parse_bvh(TWO_JOINTS.split("MOTION")[0])


def test_truncations_and_garbage_raise_or_parse_never_hang():
    rng = np.random.default_rng(3)
    text, _ = _random_bvh(rng, n_frames=3)
    for cut in rng.integers(1, len(text), size=60):
        _parse_or_bvh_error(text[:cut])
    alphabet = np.array(list("{}\n \tJOINTEndSiteOFFSETCHANNELS0123456789.-eXYZrotation"))
    for _ in range(60):
        chars = list(text)
        for i in rng.integers(0, len(chars), size=5):
            chars[i] = str(rng.choice(alphabet))
        _parse_or_bvh_error("".join(chars))


def _parse_or_bvh_error(text):
    try:
        data = parse_bvh(text)
    except BvhError as exc:
        assert "line" in str(exc) or "no MOTION" in str(exc) or "no frames" in str(exc)
    else:
        assert np.all(np.isfinite(data.positions()))


@pytest.mark.parametrize("clip", CLIPS, ids=lambda p: p.name)
def test_every_shared_clip_reads_like_pybvh(clip):
    data = read_bvh(clip)
    reference = pybvh.read_bvh_file(clip)
    order = [reference.joint_names.index(n) for n in data.names]
    assert data.n_frames == reference.frame_count
    assert np.allclose(data.positions(), reference.joint_positions()[:, order], atol=1e-9)


def test_shared_clips_exist():
    assert len(CLIPS) >= 9, f"expected the mocap clips in {MOCAP}"
