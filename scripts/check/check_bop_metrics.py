"""Check a run's errors against the BOP toolkit's own functions, on the same poses and mesh.

    python scripts/check/check_bop_metrics.py out/default --bop-toolkit PATH [--tolerance 1e-3]

PATH is a checkout of https://github.com/thodan/bop_toolkit (the folder holding
``bop_toolkit_lib``; scanbot does not ship it). For every estimate in OUT/results.json this
recomputes ADD (``pose_error.add``), ADD-S (``adi``), MSSD (``mssd``), MSPD (``mspd``, in the
true camera of the entry's ``mspd_frame``) and the symmetry-aware rotation / translation errors
(``re`` / ``te`` against the nearest of ``misc.get_symmetry_transformations(info, 0.01)``), in
millimetres as BOP works, and prints the largest relative difference per metric. Exit 1 when one
exceeds the tolerance.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from scanbot.models import get_model, load_mesh_file, models_dir


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--bop-toolkit", type=Path, required=True)
    parser.add_argument("--tolerance", type=float, default=1e-3)
    args = parser.parse_args()
    sys.path.insert(0, str(args.bop_toolkit))
    from bop_toolkit_lib import misc, pose_error  # noqa: PLC0415 - the user's checkout

    results = json.loads((args.run_dir / "results.json").read_text())
    scan = json.loads((args.run_dir / "scan" / "scan.json").read_text())
    cameras = {f["index"]: np.asarray(f["T_base_cam_gt"]) for f in scan["frames"]}
    i = scan["intrinsics"]
    K = np.array([[i["fx"], 0, i["cx"]], [0, i["fy"], i["cy"]], [0, 0, 1.0]])
    info = get_model(results["object"])
    raw = json.loads((models_dir() / "models_info.json").read_text())[info.name]
    pts = np.asarray(load_mesh_file(info.mesh_path).vertices, float)  # mm, as BOP loads models
    syms = misc.get_symmetry_transformations(raw, max_sym_disc_step=0.01)

    def mm(T):
        T = np.asarray(T, float).copy()
        T[:3, 3] *= 1000.0
        return T[:3, :3], T[:3, 3:4]

    worst: dict[str, tuple[float, str]] = {}
    count = 0
    for name, modes in results["estimators"].items():
        flat = {k: v for k, v in modes.items() if k != "fusion"}
        flat.update({f"fusion.{k}": v for k, v in modes.get("fusion", {}).items()})
        for mode, e in flat.items():
            if e["T_base_obj"] is None:
                continue
            count += 1
            R_e, t_e = mm(e["T_base_obj"])
            R_g, t_g = mm(e["T_base_obj_gt"])
            T_cam_base = np.linalg.inv(cameras[e["mspd_frame"]])
            Rc_e, tc_e = mm(T_cam_base @ np.asarray(e["T_base_obj"]))
            Rc_g, tc_g = mm(T_cam_base @ np.asarray(e["T_base_obj_gt"]))
            pairs = [
                (pose_error.re(R_e, R_g.dot(s["R"])), pose_error.te(t_e, R_g.dot(s["t"]) + t_g)) for s in syms
            ]
            re, te = min(pairs)
            bop = {
                "add_mm": pose_error.add(R_e, t_e, R_g, t_g, pts),
                "add_s_mm": pose_error.adi(R_e, t_e, R_g, t_g, pts),
                "mssd_mm": pose_error.mssd(R_e, t_e, R_g, t_g, pts, syms),
                "mspd_px": pose_error.mspd(Rc_e, tc_e, Rc_g, tc_g, K, pts, syms),
                "rot_err_deg": re,
                "trans_err_mm": te,
            }
            for key, value in bop.items():
                ours = e[key]
                rel = abs(ours - value) / max(abs(value), 1e-9)
                if rel >= worst.get(key, (-1.0, ""))[0]:
                    worst[key] = (rel, f"{name}/{mode}: scanbot {ours:.6g}, BOP {value:.6g}")
    print(f"{count} estimates of {results['object']} in {args.run_dir}; largest relative difference:")
    failed = False
    for key, (rel, where) in worst.items():
        ok = rel <= args.tolerance
        failed |= not ok
        print(f"  {key:<13}{rel:10.2e}  {'ok' if ok else 'OVER'}  ({where})")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
