"""Weights of the deviation functions (DF), stored as TOML.

Every DF term is in pixels: 2D terms directly, 3D terms (the predictors) converted
from metres at the pelvis depth (``metres * focal_px / z_pelvis``), so all weights
are dimensionless and comparable. The defaults live in ``recon/data/weights.toml``;
``monocap tune`` overwrites that file.

TOML schema (``schema_version = 1``)::

    schema_version = 1
    [weights]
    w_orientation = 0.2     # any field of Weights; missing fields keep their defaults
    ...
    [provenance]            # optional, free text: the command and clips behind the numbers
    command = "monocap tune ..."
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..atomic import write_text_atomic

SCHEMA_VERSION = 1
DEFAULT_WEIGHTS_PATH = Path(__file__).resolve().parents[1] / "data" / "weights.toml"


class WeightsError(ValueError):
    """A weights file or value that cannot be used."""


@dataclass(frozen=True)
class Weights:
    """Weights of the DF terms (Eqs. 3-5, 6-9) and the knobs of the modes.

    Attributes
    ----------
    w_orientation : angle between image and projected segment, times the image length
    w_position : |P_c - p_c|, px
    w_length : | |P_i P_c| - |p_i p_c| |, px
    w_3d : 3D predictor |X_c(K) - X_c(K-1)| in the pelvis-centred RCS (Eq. 1)
    w_z : depth predictor |z_c(K) - z_c(K-1)| in the RCS (Eq. 2)
    w_leaf : wrist / ankle label distance with the forearm / shin held (Eqs. 4-5)
    w_depth_trend : pelvis depth against its average trend, once 3 frames are done
    w_lookahead : "mtp+": grandchildren of every joint (not only shoulders and hips),
        with the child held at its predicted configuration
    velocity_gain : "mtp+": the predictors aim at X(K-1) + gain * (X(K-1) - X(K-2))
        instead of X(K-1) (0: the paper's K-1, 1: constant velocity)
    w_refine_prior : after filtering, the re-solve's pull towards the filtered pose
    w_smooth : "mtp+" whole-clip refinement: joint accelerations against 1 px of label
    w_bone : "mtp+" whole-clip refinement: bone lengths and rigid distances
    """

    w_orientation: float = 0.2
    w_position: float = 1.0
    w_length: float = 0.3
    w_3d: float = 0.15
    w_z: float = 0.15
    w_leaf: float = 0.5
    w_depth_trend: float = 0.5
    w_lookahead: float = 0.0
    velocity_gain: float = 0.0
    w_refine_prior: float = 0.1
    w_smooth: float = 1.0
    w_bone: float = 10.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise WeightsError(f"weight {f.name} must be a finite number >= 0, got {value!r}")
            object.__setattr__(self, f.name, float(value))

    def replace(self, **changes: float) -> "Weights":
        """Return a copy with some weights changed."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, float]:
        """Return {field name: value}."""
        return dataclasses.asdict(self)


def weights_from_dict(data: dict, source: str = "weights") -> Weights:
    """Return Weights from a {name: value} mapping; unknown names are an error."""
    known = {f.name for f in dataclasses.fields(Weights)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise WeightsError(f"{source}: unknown weights {unknown}; known ones are {sorted(known)}")
    return Weights(**data)


def load_weights(path: str | os.PathLike) -> Weights:
    """Return the weights stored in a TOML file (see the module docstring for the schema)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise WeightsError(f"weights file {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise WeightsError(f"weights file {path} is not valid TOML: {exc}") from None
    version = data.get("schema_version")
    if version != SCHEMA_VERSION:
        raise WeightsError(f"weights file {path}: schema_version {version!r} is not supported; "
                           f"expected {SCHEMA_VERSION}")
    table = data.get("weights")
    if not isinstance(table, dict):
        raise WeightsError(f"weights file {path} has no [weights] table")
    return weights_from_dict(table, str(path))


def _toml_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def save_weights(path: str | os.PathLike, weights: Weights,
                 provenance: dict[str, str] | None = None) -> None:
    """Write ``weights`` (and optional provenance strings) to a TOML file, atomically."""
    lines = ["# Monocap DF weights; see recon/mtp/weights.py for the meaning of each.",
             f"schema_version = {SCHEMA_VERSION}", "", "[weights]"]
    lines += [f"{name} = {value!r}" for name, value in weights.to_dict().items()]
    if provenance:
        lines += ["", "[provenance]"]
        lines += [f"{key} = {_toml_string(str(value))}" for key, value in provenance.items()]
    write_text_atomic(path, "\n".join(lines) + "\n")


def _load_default() -> Weights:
    if DEFAULT_WEIGHTS_PATH.is_file():
        return load_weights(DEFAULT_WEIGHTS_PATH)
    return Weights()


DEFAULT_WEIGHTS: Weights = _load_default()
"""The shipped weights, read from ``recon/data/weights.toml``."""
