"""Guess which joint of an unseen BVH skeleton is which of our 17 joints.

Limb joints are found by name. A name is split into words (separators, camelCase,
namespaces such as ``mixamorig:``), a left/right marker is taken off (``Left``,
``left_``, ``L_``, ``_l``, ``.L``, a leading ``l``/``r`` glued to a known word as in
``lShldr`` or ``lfemur``), and the rest is compared, case-insensitively, with the
aliases below. The spine comes from the hierarchy: pelvis = the midpoint
of the two hip joints; waist = the pivot of the lowest spine joint on the way from the
hips' common ancestor to the chest; chest = the common ancestor of the two shoulders
(or the midpoint of the collar pivots when the collars rotate the shoulders); neck =
the first joint above the chest on the way to the head that is not at the chest.
"""

from __future__ import annotations

import re

import numpy as np

from .skeleton import JOINTS

LIMB_ALIASES: dict[str, tuple[str, ...]] = {
    "hip": ("upleg", "upperleg", "thigh", "femur", "legupper", "uleg", "hip"),
    "knee": ("leg", "knee", "shin", "calf", "lowerleg", "tibia", "leglower", "crus", "lleg"),
    "ankle": ("foot", "ankle"),
    # 'shoulder' last: in many rigs it is the collar, not the upper arm.
    "shoulder": ("arm", "upperarm", "shldr", "humerus", "armupper", "uparm", "shoulder"),
    "elbow": ("forearm", "elbow", "lowerarm", "radius", "armlower", "larm"),
    "wrist": ("wrist", "hand"),
}
"""Name aliases for each limb joint, in order of preference."""

_NEAREST_WINS = ("wrist", "ankle")
"""Roles where the joint nearest the root wins over alias order (L_Ankle above L_Foot)."""
CENTRE_ALIASES = {"head": ("head", "skull")}
_SIDE_WORDS = {"left": "l", "l": "l", "right": "r", "r": "r"}
_JUNK_WORDS = {"bip", "bip01", "bip001", "mixamorig", "def", "jnt", "j", "b", "bn", "joint",
               "character", "armature", "mcl", "sk"}
_ALL_ALIASES = {a for aliases in LIMB_ALIASES.values() for a in aliases}


def name_words(name: str) -> list[str]:
    """Return the lower-case words of a joint name (namespace and separators removed)."""
    base = name.split(":")[-1].split("|")[-1]
    words = re.findall(r"[A-Z]?[a-z]+|[A-Z]+(?![a-z])|\d+", base)
    return [w.lower() for w in words]


def side_and_base(name: str) -> tuple[str, str]:
    """Return ('l' | 'r' | '', base) for a joint name: ``'LeftUpLeg'`` -> ('l', 'upleg')."""
    words = name_words(name)
    side = ""
    for i, word in enumerate(words):
        if word in _SIDE_WORDS:
            side = _SIDE_WORDS[word]
            words = words[:i] + words[i + 1:]
            break
    while words and (words[0] in _JUNK_WORDS or words[0].isdigit()):
        words = words[1:]
    base = "".join(words)
    if not side:
        for prefix, s in (("left", "l"), ("right", "r"), ("l", "l"), ("r", "r")):
            rest = base[len(prefix):]
            if base.startswith(prefix) and rest in _ALL_ALIASES:
                return s, rest
    return side, base


class Hierarchy:
    """Parent links, rest positions and motion positions of a source skeleton."""

    def __init__(self, names, parents, offsets, positions) -> None:
        self.names = tuple(names)
        self.parents = tuple(parents)
        self.positions = np.asarray(positions, dtype=float)
        rest = np.zeros((len(names), 3))
        for j, p in enumerate(parents):
            rest[j] = offsets[j] + (rest[p] if p >= 0 else 0.0)
        self.rest = rest
        self.size = float(np.ptp(rest, axis=0).max()) or 1.0

    def ancestors(self, j: int) -> list[int]:
        """Return j's ancestors, nearest first."""
        out = []
        while self.parents[j] >= 0:
            j = self.parents[j]
            out.append(j)
        return out

    def is_ancestor(self, a: int, j: int) -> bool:
        return a in self.ancestors(j)

    def common_ancestor(self, a: int, b: int) -> int:
        chain_a = [a] + self.ancestors(a)
        return next(j for j in [b] + self.ancestors(b) if j in chain_a)

    def path_down(self, top: int, j: int) -> list[int]:
        """Return the joints strictly between ``top`` and its descendant ``j``, top first."""
        between = []
        for a in self.ancestors(j):
            if a == top:
                return between[::-1]
            between.append(a)
        return []

    def apart(self, a: int, b: int) -> bool:
        """True if joints a and b are not at the same rest position (2 % of the size)."""
        return float(np.linalg.norm(self.rest[a] - self.rest[b])) > 0.02 * self.size

    def spread(self, a_points: np.ndarray, b: int) -> float:
        """Return the largest relative deviation of |a - b| over frames from its median."""
        d = np.linalg.norm(a_points - self.positions[:, b], axis=-1)
        med = float(np.median(d))
        return float(np.abs(d - med).max() / med) if med > 0 else np.inf


def _parsed(h: Hierarchy, strip_digits: bool) -> list[tuple[str, str]]:
    parsed = [side_and_base(n) for n in h.names]
    return [(s, b.rstrip("0123456789")) for s, b in parsed] if strip_digits else parsed


def _find(h: Hierarchy, side: str, aliases: tuple[str, ...], nearest_wins: bool) -> int | None:
    """Return the joint of ``side`` named by the first alias that matches, or None.

    Exact names first, then names without trailing digits ('Head1'); among several
    joints of one alias (or of any alias, with ``nearest_wins``) the one nearest the root.
    """
    for strip in (False, True):
        parsed = _parsed(h, strip)
        groups = [[j for j, (s, b) in enumerate(parsed) if s == side and b == alias]
                  for alias in aliases]
        if nearest_wins:
            groups = [[j for g in groups for j in g]]
        matches = next((g for g in groups if g), None)
        if matches:
            return min(matches, key=lambda j: len(h.ancestors(j)))
    return None


def _limb_joints(h: Hierarchy) -> dict[str, int]:
    """Return {'l_hip': index, ...} for the limb joints found by name."""
    found: dict[str, int] = {}
    for side in ("l", "r"):
        for role, aliases in LIMB_ALIASES.items():
            j = _find(h, side, aliases, role in _NEAREST_WINS)
            if j is not None:
                found[f"{side}_{role}"] = j
    return found


_AMBIGUOUS = {"shoulder", "hip"}
"""Bases that name the collar or the hip bone in some rigs and the limb joint in others."""


def _repair_chains(h: Hierarchy, found: dict[str, int]) -> None:
    """Drop limb joints that break the chain order; fill gaps from nearest ancestors.

    An upper joint found only by an ambiguous name ('LeftShoulder') must be the nearest
    ancestor of the middle joint that is apart from it, else it is the collar.
    """
    for side in ("l", "r"):
        for upper, middle in (("shoulder", "elbow"), ("hip", "knee")):
            u, m = f"{side}_{upper}", f"{side}_{middle}"
            if u in found and m in found and side_and_base(h.names[found[u]])[1] in _AMBIGUOUS:
                above = [a for a in h.ancestors(found[m]) if h.apart(a, found[m])]
                if above and above[0] != found[u] and h.is_ancestor(found[u], above[0]):
                    found[u] = above[0]
    for side in ("l", "r"):
        for chain in (("shoulder", "elbow", "wrist"), ("hip", "knee", "ankle")):
            keys = [f"{side}_{c}" for c in chain]
            for upper, lower in ((keys[1], keys[2]), (keys[0], keys[1])):
                if (lower in found and upper in found
                        and not h.is_ancestor(found[upper], found[lower])):
                    del found[upper]
                if lower in found and upper not in found:
                    above = [a for a in h.ancestors(found[lower]) if h.apart(a, found[lower])]
                    if above:
                        found[upper] = above[0]


def _centre_joint(h: Hierarchy, role: str) -> int | None:
    return _find(h, "", CENTRE_ALIASES[role], False)


def _chest_spec(h: Hierarchy, l_sh: int, r_sh: int) -> tuple[str, int]:
    """Return the chest spec and the joint the shoulders branch from."""
    branch = h.common_ancestor(l_sh, r_sh)
    collars = [(h.path_down(branch, s) or [s])[0] for s in (l_sh, r_sh)]
    centre = h.positions[:, branch]
    if all(c not in (l_sh, r_sh) for c in collars):
        mid = h.positions[:, collars].mean(axis=1)
        worst_branch = max(h.spread(centre, l_sh), h.spread(centre, r_sh))
        worst_mid = max(h.spread(mid, l_sh), h.spread(mid, r_sh))
        if worst_branch > 0.01 and worst_mid < worst_branch:
            return f"{h.names[collars[0]]}+{h.names[collars[1]]}", branch
    return h.names[branch], branch


def _waist_spec(h: Hierarchy, hips: tuple[int, int], pelvis: int, chest: int) -> str:
    """Return the lowest spine joint (its pivot) that is apart from the hips' midpoint.

    The spine joints are those on the way from the hips' common ancestor to the chest;
    the first one's pivot sits on the source's pelvis, as our waist sits on ours.
    """
    mid = h.rest[list(hips)].mean(axis=0)
    for j in h.path_down(pelvis, chest) + [pelvis]:
        if np.linalg.norm(h.rest[j] - mid) > 0.02 * h.size and h.apart(j, chest):
            return h.names[j]
    return f"{h.names[pelvis]}+{h.names[chest]}"


def guess_joint_specs(names, parents, offsets, positions) -> tuple[dict, list[str]]:
    """Return ({our joint: source spec}, [our joints not found]).

    Parameters
    ----------
    names, parents : the source hierarchy (parents before children)
    offsets : ndarray, shape (J, 3), rest offsets
    positions : ndarray, shape (F, J, 3), world positions in file units
    """
    h = Hierarchy(names, parents, offsets, positions)
    found = _limb_joints(h)
    _repair_chains(h, found)
    specs = {k: h.names[v] for k, v in found.items()}
    head = _centre_joint(h, "head")
    pelvis = None
    if "l_hip" in found and "r_hip" in found:
        pelvis = h.common_ancestor(found["l_hip"], found["r_hip"])
    chest = None
    if "l_shoulder" in found and "r_shoulder" in found:
        specs["chest"], chest = _chest_spec(h, found["l_shoulder"], found["r_shoulder"])
    if head is not None:
        specs["head"] = h.names[head]
        if chest is not None and h.is_ancestor(chest, head):
            above = [j for j in h.path_down(chest, head) if h.apart(j, chest)]
            specs["neck"] = h.names[above[0]] if above else f"{h.names[chest]}+{h.names[head]}"
    if pelvis is not None:
        specs["pelvis"] = f"{specs['l_hip']}+{specs['r_hip']}"
        if chest is not None and h.is_ancestor(pelvis, chest):
            specs["waist"] = _waist_spec(h, (found["l_hip"], found["r_hip"]), pelvis, chest)
    missing = [j for j in JOINTS if j not in specs]
    return specs, missing
