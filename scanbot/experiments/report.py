"""Experiment reports: summary.csv, table.md laid out like the paper's Table 2, histograms like
its Fig. 7, and error-versus-parameter plots for sweeps (matplotlib, Agg backend)."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import matplotlib
import numpy as np

from scanbot.experiments.plan import safe_label
from scanbot.io import write_bytes

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

CSV_COLUMNS = (
    "variant", "scenario", "sweep_value", "estimator", "mode", "trials", "estimates", "failed_trials",
    "deviation_position_m", "deviation_rotation", "deviation_position_m_plain",
    "deviation_rotation_plain", "rot_err_deg_median", "rot_err_deg_p95",
    "trans_err_mm_median", "trans_err_mm_p95", "add_s_mm_median", "success_rate", "ar_mssd", "ar_mspd",
    "time_s_median",
    "converged_after_frames_median", "coarse_rot_err_deg_median", "coarse_trans_err_mm_median",
)  # fmt: skip


def _save_figure(fig, path: Path) -> Path:
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    write_bytes(path, buf.getvalue())
    return path


def write_csv(rows: list[dict], path: Path) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow(row)
    write_bytes(path, buf.getvalue().encode())


def _fmt(value, fmt: str = ".2f") -> str:
    return "–" if value is None else format(value, fmt)


def _cell(rows: list[dict], variant: str, estimator: str, key: str, fmt: str) -> str:
    vals = {r["mode"]: r.get(key) for r in rows if r["variant"] == variant and r["estimator"] == estimator}
    m, s = vals.get("multi"), vals.get("single")
    return f"{'–' if m is None else format(m, fmt)} / {'–' if s is None else format(s, fmt)}"


def table_markdown(rows: list[dict]) -> str:
    """Per variant: the paper's Table 2 (deviation from the median, cells multiple / single),
    then the ground-truth statistics the paper could not measure."""
    out = []
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    estimators = list(dict.fromkeys(r["estimator"] for r in rows))
    for v in variants:
        trials = max(r["trials"] for r in rows if r["variant"] == v)
        out.append(f"### {v} ({trials} trials)\n")
        out.append("Average deviation from the result median (paper's Table 2), multiple / single:\n")
        out.append("| DOF type | " + " | ".join(e.upper() for e in estimators) + " |")
        out.append("|---|" + "---|" * len(estimators))
        out.append(
            "| Position (eq. 1, m) | "
            + " | ".join(_cell(rows, v, e, "deviation_position_m", ".4f") for e in estimators)
            + " |"
        )
        out.append(
            "| Rotation (eq. 3) | "
            + " | ".join(_cell(rows, v, e, "deviation_rotation", ".4f") for e in estimators)
            + " |"
        )
        out.append("\nGround truth, multiple / single:\n")
        out.append("| statistic | " + " | ".join(e.upper() for e in estimators) + " |")
        out.append("|---|" + "---|" * len(estimators))
        for key, label, fmt in (
            ("rot_err_deg_median", "rotation error median (deg)", ".2f"),
            ("rot_err_deg_p95", "rotation error p95 (deg)", ".2f"),
            ("trans_err_mm_median", "translation error median (mm)", ".2f"),
            ("trans_err_mm_p95", "translation error p95 (mm)", ".2f"),
            ("add_s_mm_median", "ADD-S median (mm)", ".2f"),
            ("success_rate", "success rate (MSSD < 0.1 d)", ".2f"),
            ("ar_mssd", "AR_MSSD (BOP, 0.05-0.5 d)", ".2f"),
            ("ar_mspd", "AR_MSPD (BOP, 5-50 px x w/640)", ".2f"),
            ("ambiguous_rate", "flagged ambiguous (share of estimates)", ".2f"),
            ("failures_ambiguous", "failures flagged ambiguous (share)", ".2f"),
            ("time_s_median", "run time median (s)", ".3f"),
            ("coarse_rot_err_deg_median", "before ICP: rotation error median (deg)", ".2f"),
            ("coarse_trans_err_mm_median", "before ICP: translation error median (mm)", ".2f"),
        ):
            out.append(f"| {label} | " + " | ".join(_cell(rows, v, e, key, fmt) for e in estimators) + " |")
        fused = [
            r
            for r in rows
            if r["variant"] == v and r["mode"].startswith("fusion:") and "rot_err_deg_median" in r
        ]
        if fused:
            out.append("\nFusion strategies over the per-view estimates (ground truth):\n")
            out.append(
                "| estimator + strategy | rotation median (deg) | translation median (mm) | success rate "
                "| AR_MSSD | AR_MSPD | time median (s) | before ICP: rotation / translation median |"
            )
            out.append("|---|---|---|---|---|---|---|---|")
            for r in fused:
                out.append(
                    f"| {r['estimator'].upper()} + {r['mode'].split(':', 1)[1]} | {r['rot_err_deg_median']:.2f} | "
                    f"{r['trans_err_mm_median']:.2f} | {r['success_rate']:.2f} | {_fmt(r.get('ar_mssd'))} | "
                    f"{_fmt(r.get('ar_mspd'))} | {r['time_s_median']:.3f} | "
                    f"{_fmt(r.get('coarse_rot_err_deg_median'))} deg / {_fmt(r.get('coarse_trans_err_mm_median'))} mm |"
                )
        out.append("")
    return "\n".join(out)


def plot_histograms(rows: list[dict], out_dir: Path) -> list[Path]:
    """Fig. 7: per variant and estimator, deviation from the median, single and multi overlaid."""
    paths = []
    for v in dict.fromkeys(r["variant"] for r in rows):
        for e in dict.fromkeys(r["estimator"] for r in rows):
            sel = {
                r["mode"]: r
                for r in rows
                if r["variant"] == v and r["estimator"] == e and "_position_deviations" in r
            }
            if not sel:
                continue
            fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
            for ax, key, title, unit in (
                (axes[0], "_position_deviations", "position, eq. 1", "deviation from the median (mm)"),
                (axes[1], "_rotation_deviations", "rotation, eq. 3", "deviation from the median (deg)"),
            ):
                scale = 1000.0 if key == "_position_deviations" else np.degrees(1.0)  # m -> mm, rad -> deg
                values = {m: [x * scale for x in sel[m][key]] for m in ("single", "multi") if m in sel}
                everything = [x for vals in values.values() for x in vals]
                lo, hi = min(everything), max(everything)
                edges = np.linspace(lo, hi if hi > lo else lo + 1e-6, 21)  # shared bins: comparable bars
                for mode, color in (("single", "tab:orange"), ("multi", "tab:blue")):
                    if mode in values:
                        ax.hist(values[mode], bins=edges, alpha=0.6, color=color, label=mode)
                ax.set_title(f"{v}, {e.upper()}: {title}", fontsize=9)
                ax.set_xlabel(unit, fontsize=8)
                ax.set_ylabel("trials", fontsize=8)
                ax.yaxis.set_major_locator(MaxNLocator(integer=True))
                ax.legend(fontsize=8)
            paths.append(_save_figure(fig, out_dir / f"hist_{safe_label(v)}_{e}.png"))
    return paths


def plot_sweep(rows: list[dict], key: str, out_dir: Path) -> list[Path]:
    """Per scenario: median rotation and translation error against the swept value."""
    paths = []
    for scenario in dict.fromkeys(r["scenario"] for r in rows):
        sel = [r for r in rows if r["scenario"] == scenario and "rot_err_deg_median" in r]
        if not sel:
            continue
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
        for e in dict.fromkeys(r["estimator"] for r in sel):
            for mode, style in (("single", "--"), ("multi", "-")):
                pts = sorted(
                    (r["sweep_value"], r["rot_err_deg_median"], r["trans_err_mm_median"])
                    for r in sel
                    if r["estimator"] == e and r["mode"] == mode and _is_number(r["sweep_value"])
                )
                if pts:
                    x = [p[0] for p in pts]
                    axes[0].plot(x, [p[1] for p in pts], style, marker="o", label=f"{e}/{mode}")
                    axes[1].plot(x, [p[2] for p in pts], style, marker="o", label=f"{e}/{mode}")
        axes[0].set_ylabel("rotation error median (deg)")
        axes[1].set_ylabel("translation error median (mm)")
        for ax in axes:
            ax.set_xlabel(key)
            ax.set_yscale("log")
            ax.legend(fontsize=7)
        paths.append(_save_figure(fig, out_dir / f"sweep_{scenario}_{key}.png"))
    return paths


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)
