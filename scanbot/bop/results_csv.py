"""BOP19 result CSVs (``scene_id,im_id,obj_id,score,R,t,time``), read as bop_toolkit_lib's
``inout.load_bop_results`` reads them, with an error naming the line and the field for anything it
would choke on or silently misread."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanbot.errors import ScanbotError

HEADER = "scene_id,im_id,obj_id,score,R,t,time"
ROTATION_TOL = 1e-3  # |R^T R - I| and |det R - 1|: six printed digits are plenty, a wrong matrix is not


class BopResultsError(ScanbotError):
    """A BOP result file that cannot be read; the message names the line and the field."""


@dataclass(frozen=True)
class BopEstimate:
    scene_id: int
    im_id: int
    obj_id: int
    score: float
    R: np.ndarray  # (3, 3), model to camera
    t_mm: np.ndarray  # (3,), model origin in the camera, mm
    time_s: float
    line: int  # in the file, from 1

    @property
    def T_cam_obj(self) -> np.ndarray:
        """4x4, metres."""
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.R, self.t_mm / 1000.0
        return T


def format_row(scene_id: int, im_id: int, obj_id: int, score: float, R, t_mm, time_s: float) -> str:
    """One CSV line, every number in full precision (repr)."""
    R_text = " ".join(repr(float(x)) for x in np.asarray(R).ravel())
    t_text = " ".join(repr(float(x)) for x in np.asarray(t_mm).ravel())
    return f"{scene_id},{im_id},{obj_id},{float(score)!r},{R_text},{t_text},{float(time_s)!r}"


def read_bop_results(path: Path) -> list[BopEstimate]:
    path = Path(path)
    if not path.is_file():
        raise BopResultsError(f"{path} does not exist: pass a BOP19 result CSV ({HEADER})")
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError:
        raise BopResultsError(f"{path} is not a text file: pass a BOP19 result CSV ({HEADER})") from None
    # BOP19's format starts with the header line; the toolkit would skip it only on line 1 and
    # read a file without it all the same, so a file cut or written without it is refused here
    if not lines or lines[0].strip().lstrip("\ufeff").replace(" ", "") != HEADER:
        first = lines[0].strip()[:60] if lines else "(empty)"
        raise BopResultsError(
            f"{path.name}:1 is '{first}', not the BOP19 header: the file must start with the line "
            f"'{HEADER}' (then one estimate a line)"
        )
    out = []
    for n, raw in enumerate(lines[1:], start=2):
        line = raw.strip()
        if not line:
            continue
        out.append(_parse(line, f"{path.name}:{n}", n))
    if not out:
        raise BopResultsError(f"{path} holds no estimates (BOP's checker refuses an empty file)")
    return out


def _parse(line: str, where: str, n: int) -> BopEstimate:
    fields = line.split(",")
    if len(fields) != 7:
        raise BopResultsError(f"{where}: {len(fields)} comma-separated fields, BOP19 wants 7 ({HEADER})")
    ints = [_int(fields[i], name, where) for i, name in enumerate(("scene_id", "im_id", "obj_id"))]
    score = _float(fields[3], "score", where)
    R = _numbers(fields[4], "R", 9, where).reshape(3, 3)
    t = _numbers(fields[5], "t", 3, where)
    time_s = _float(fields[6], "time", where)
    ortho = float(np.abs(R.T @ R - np.eye(3)).max())
    det = float(np.linalg.det(R))
    if ortho > ROTATION_TOL or abs(det - 1.0) > ROTATION_TOL:
        raise BopResultsError(
            f"{where}: R is not a rotation (|R^T R - I| = {ortho:.2g}, det = {det:.4g}): "
            "write the 3x3 model-to-camera rotation row by row"
        )
    return BopEstimate(*ints, score, R, t, time_s, n)


def _int(text: str, name: str, where: str) -> int:
    try:
        return int(text.strip())
    except ValueError:
        raise BopResultsError(f"{where}: {name} '{text.strip()}' is not an integer") from None


def _float(text: str, name: str, where: str) -> float:
    try:
        value = float(text.strip())
    except ValueError:
        raise BopResultsError(f"{where}: {name} '{text.strip()}' is not a number") from None
    if not np.isfinite(value):
        raise BopResultsError(f"{where}: {name} is {value}, not a finite number")
    return value


def _numbers(text: str, name: str, count: int, where: str) -> np.ndarray:
    parts = text.split()
    if len(parts) != count:
        raise BopResultsError(f"{where}: {name} holds {len(parts)} numbers, wants {count} (space-separated)")
    return np.array([_float(p, name, where) for p in parts])
