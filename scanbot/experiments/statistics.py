"""Statistics over trials: per (variant, estimator, mode), the paper's deviation from the median
(its Table 2) beside the ground-truth errors the paper could not measure."""

from __future__ import annotations

import numpy as np

from scanbot.evaluation.median import deviation_from_median
from scanbot.evaluation.metrics import ar_mspd, ar_mssd
from scanbot.models import get_model


def summarize(results: list[dict]) -> list[dict]:
    """One row per (variant, estimator, mode)."""
    groups: dict[tuple, list] = {}
    symmetries: dict[str, list] = {}
    diameters_mm: dict[str, float] = {}
    widths: dict[str, int] = {}
    failures: dict[str, int] = {}
    for r in results:
        if r["failed"]:
            failures[r["label"]] = failures.get(r["label"], 0) + 1
            continue
        if r["label"] not in symmetries and r.get(
            "model"
        ):  # equivalent poses of a symmetric object are one result
            info = get_model(r["model"])
            symmetries[r["label"]] = info.symmetries()
            diameters_mm[r["label"]] = info.diameter_m * 1000
        if r.get("image_width"):
            widths[r["label"]] = r["image_width"]
        for name, modes in r["estimators"].items():
            for mode, e in modes.items():
                key = (r["label"], r["scenario_name"], r["sweep_value"], name, mode)
                groups.setdefault(key, []).append(e)
    rows = []
    for (label, scenario, value, name, mode), entries in groups.items():
        ok = [e for e in entries if e["T_base_obj"] is not None]
        row = {
            "variant": label,
            "scenario": scenario,
            "sweep_value": value,
            "estimator": name,
            "mode": mode,
            "trials": len(entries),
            "estimates": len(ok),
            "failed_trials": failures.get(label, 0),
        }
        if ok:
            poses = [np.asarray(e["T_base_obj"]) for e in ok]
            dev = deviation_from_median(poses, symmetries.get(label))
            plain = deviation_from_median(poses)  # the paper's eq. 3 as written: no symmetries
            rot = np.array([e["rot_err_deg"] for e in ok])
            tr = np.array([e["trans_err_mm"] for e in ok])
            row.update(
                deviation_position_m=dev["position_m"],
                deviation_rotation=dev["rotation"],
                deviation_position_m_plain=plain["position_m"],
                deviation_rotation_plain=plain["rotation"],
                rot_err_deg_median=float(np.median(rot)),
                rot_err_deg_p95=float(np.percentile(rot, 95)),
                trans_err_mm_median=float(np.median(tr)),
                trans_err_mm_p95=float(np.percentile(tr, 95)),
                add_s_mm_median=float(np.median([e["add_s_mm"] for e in ok])),
                success_rate=float(np.mean([bool(e["success"]) for e in entries])),
                ar_mssd=ar_mssd([e.get("mssd_mm") for e in entries], diameters_mm[label])
                if label in diameters_mm
                else None,
                ar_mspd=ar_mspd([e.get("mspd_px") for e in entries], widths[label])
                if label in widths
                else None,
                **ambiguity(ok),
                time_s_median=float(np.median([e["time_s"] for e in ok])),
                converged_after_frames_median=_median_or_none([e.get("converged_after_frames") for e in ok]),
                coarse_rot_err_deg_median=_median_or_none(
                    [(e.get("coarse") or {}).get("rot_err_deg") for e in ok]
                ),
                coarse_trans_err_mm_median=_median_or_none(
                    [(e.get("coarse") or {}).get("trans_err_mm") for e in ok]
                ),
                _position_deviations=dev["position_deviations_m"],
                _rotation_deviations=dev["rotation_deviations"],
                _position_deviations_plain=plain["position_deviations_m"],
                _rotation_deviations_plain=plain["rotation_deviations"],
            )
        rows.append(row)
    return rows


def ambiguity(entries: list[dict]) -> dict:
    """The share of the estimates whose ranking was a tie between distinct poses
    (``ambiguous_rate``), and of the failed ones (``failures_ambiguous``): how many failures
    the estimator could have warned of. None where no estimate carries the flag (or none failed)."""
    flagged = [e for e in entries if e.get("ambiguous") is not None]
    failed = [e for e in flagged if e.get("success") is False]
    return {
        "ambiguous_rate": float(np.mean([e["ambiguous"] for e in flagged])) if flagged else None,
        "failures_ambiguous": float(np.mean([e["ambiguous"] for e in failed])) if failed else None,
    }


def _median_or_none(values: list) -> float | None:
    got = [v for v in values if v is not None]
    return float(np.median(got)) if got else None
