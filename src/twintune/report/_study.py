"""The study's report: figures, summary.md and a self-contained report.html.

Everything is drawn from the two files ``compare`` writes, results.json and traces.npz, so that
``twintune report DIR`` renders the report again without running anything. The figures follow
the paper's: the reference (Fig. 3), the indices on the twin next to the machine (Fig. 4 and
7), the following error with a zoom on a reversal (Fig. 5 and 8), the current (Fig. 6 and 9),
and the optimizers' convergence.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ..twin import Gains
from ..units import parameter_sheet

__all__ = ["render_report", "FIGURES", "ReportError"]

FIGURES = {
    "fig3_reference.png": "Reference position and velocity (paper Fig. 3)",
    "fig4_7_indices.png": "Performance indices on the twin and on the machine (paper Fig. 4 and 7)",
    "fig5_8_error.png": "Following error, with a zoom on a reversal (paper Fig. 5 and 8)",
    "fig6_9_current.png": "Current command, with the same zoom (paper Fig. 6 and 9)",
    "convergence.png": "Convergence: maxE of the best (lowest-cost) point against twin evaluations",
}
LABELS = {
    "max_error": ("maxE", 1e6, "µm"),
    "itae": ("ITAE", 1e6, "µm·s²"),
    "iau": ("IAU", 1.0, "A·s"),
}
PLANTS = ("twin", "machine")


class ReportError(ValueError):
    """A results folder that cannot be rendered."""


def _load(out_dir: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    res, tr = out_dir / "results.json", out_dir / "traces.npz"
    if not res.is_file():
        raise ReportError(
            f"{out_dir} has no results.json; run `twintune compare --out {out_dir}` first"
        )
    try:
        data = json.loads(res.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise ReportError(f"{res}: not a readable results file: {exc}") from None
    if not isinstance(data, dict) or "runs" not in data or "summary" not in data:
        raise ReportError(f"{res} is not the results of `twintune compare` (no runs/summary)")
    if not tr.is_file():
        raise ReportError(f"{out_dir} has no traces.npz beside results.json")
    with np.load(tr) as z:
        traces = {k: z[k] for k in z.files}
    return data, traces


def _save(fig: Figure, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def _fig_reference(traces: dict[str, np.ndarray], path: Path) -> None:
    t = traces["t"]
    fig = Figure(figsize=(10, 5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(t, traces["x_ref"] * 1e3, lw=0.9, color="tab:blue", label="position set-point")
    ax1.set_ylabel("position (mm)")
    ax2.plot(t, traces["v_ref"] * 60.0, lw=0.9, color="tab:green", label="velocity set-point")
    ax2.set_ylabel("velocity (m/min)")
    ax2.set_xlabel("time (s)")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle("Reference trajectory")
    _save(fig, path)


def _fig_indices(data: dict[str, Any], path: Path) -> None:
    summary = data["summary"]
    methods = list(summary)
    measured = data.get("measured", {})
    fig = Figure(figsize=(12, 4.2))
    axes = fig.subplots(1, 3)
    width = 0.38
    x = np.arange(len(methods))
    for ax, key in zip(axes, LABELS, strict=True):
        label, scale, unit = LABELS[key]
        for j, plant in enumerate(PLANTS):
            med = np.array([summary[m][plant][key]["median"] for m in methods]) * scale
            lo = med - np.array([summary[m][plant][key]["q1"] for m in methods]) * scale
            hi = np.array([summary[m][plant][key]["q3"] for m in methods]) * scale - med
            bars = ax.bar(
                x + (j - 0.5) * width,
                med,
                width,
                yerr=[lo, hi],
                capsize=3,
                label=plant if plant == "twin" else "machine (validation)",
            )
            ax.bar_label(bars, fmt="%.3g", fontsize=7, padding=2)
        for m, info in measured.items():
            if m in methods:
                v = info["metrics"][key] * scale
                ax.plot(
                    methods.index(m) + 0.5 * width,
                    v,
                    "k*",
                    ms=9,
                    label="measured on the CNC" if key == "max_error" else None,
                )
        ax.set_xticks(x, methods)
        ax.set_title(f"{label} ({unit})")
        ax.set_ylabel(unit)
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    n = len(data.get("seeds", [])) or 1
    fig.suptitle("Performance indices" + (f" (median and quartiles of {n} seeds)" if n > 1 else ""))
    _save(fig, path)


def _zoom_window(traces: dict[str, np.ndarray], methods: list[str]) -> tuple[float, float, float]:
    """(start, end, reversal time) around the reversal where the first method's error peaks."""
    t, v = traces["t"], traces["v_ref"]
    err = np.nan_to_num(np.abs(traces[f"twin/{methods[0]}/error"]))
    s = np.sign(v)
    nz = np.flatnonzero(s)
    flips = nz[np.flatnonzero(s[nz][1:] != s[nz][:-1]) + 1] if nz.size > 1 else np.array([0])
    if flips.size == 0:
        flips = np.array([int(np.argmax(err))])
    peak = int(np.argmax(err))
    r = int(flips[np.argmin(np.abs(flips - peak))])
    return float(t[r] - 0.03), float(t[r] + 0.12), float(t[r])


def _fig_signal(
    data: dict[str, Any],
    traces: dict[str, np.ndarray],
    path: Path,
    key: str,
    ylabel: str,
    scale: float,
    title: str,
) -> None:
    methods = [m for m in data["summary"] if f"twin/{m}/{key}" in traces]
    t = traces["t"]
    a, b, t_rev = _zoom_window(traces, methods)
    zoom = (t >= a) & (t <= b)
    fig = Figure(figsize=(12, 7))
    axes = fig.subplots(2, 2, gridspec_kw={"width_ratios": [2.2, 1]})
    for row, plant in enumerate(PLANTS):
        for m in methods:
            y = traces[f"{plant}/{m}/{key}"] * scale
            peak = np.nanmax(np.abs(y))
            lab = f"{m}: peak {peak:.3g}"
            axes[row, 0].plot(t, y, lw=0.6, label=lab)
            axes[row, 1].plot((t[zoom] - t_rev) * 1e3, y[zoom], lw=1.0, label=m)
        axes[row, 0].set_title(f"{plant}: whole reference")
        axes[row, 1].set_title(f"{plant}: zoom on the reversal at {t_rev:.3f} s")
        axes[row, 0].set_xlabel("time (s)")
        axes[row, 1].set_xlabel("time from the reversal (ms)")
        for ax in axes[row]:
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(title)
    _save(fig, path)


def _fig_convergence(data: dict[str, Any], path: Path) -> None:
    fig = Figure(figsize=(9, 5))
    ax = fig.subplots()
    colors = {}
    for run in data["runs"]:
        m = run["method"]
        h = run["history"]
        if m == "finetune":
            continue
        y = np.array(h["best_max_error"], dtype=float) * 1e6
        line = ax.plot(
            h["nfev"],
            y,
            lw=1.0,
            alpha=0.85,
            color=colors.get(m),
            label=m if m not in colors else None,
        )
        colors.setdefault(m, line[0].get_color())
    for run in data["runs"]:
        if run["method"] == "finetune":
            ax.axhline(
                run["twin"]["max_error"] * 1e6,
                color="k",
                ls="--",
                lw=1.0,
                label=f"Fine Tune ({run['nfev']} experiments)"
                if run["seed"] == data["runs"][0]["seed"]
                else None,
            )
    ax.set_xlabel("twin evaluations")
    ax.set_ylabel("maxE of the best point so far (µm)")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Convergence on the twin")
    _save(fig, path)


def _fmt_index(v: float, key: str) -> str:
    _, scale, _ = LABELS[key]
    return f"{v * scale:.4g}"


def _tables(data: dict[str, Any]) -> list[tuple[str, list[str], list[list[str]]]]:
    """(title, header, rows) of every table of the report."""
    summary = data["summary"]
    n_seeds = len(data.get("seeds", [])) or 1
    tables = []
    head = ["method"] + [f"{p} {LABELS[k][0]} ({LABELS[k][2]})" for p in PLANTS for k in LABELS]
    rows = []
    for m, e in summary.items():
        row = [m]
        for p in PLANTS:
            for k in LABELS:
                s = e[p][k]
                cell = _fmt_index(s["median"], k)
                if n_seeds > 1:
                    cell += f" [{_fmt_index(s['q1'], k)}–{_fmt_index(s['q3'], k)}]"
                row.append(cell)
        rows.append(row)
    title = "Performance indices" + (" (median [quartiles])" if n_seeds > 1 else "")
    tables.append((title, head, rows))

    imp = data.get("improvement_over_finetune_percent", {})
    paper = data["paper"]
    if imp:
        head = ["method", "plant"] + [f"{LABELS[k][0]} %" for k in LABELS]
        rows = []
        for m, e in imp.items():
            for p in PLANTS:
                rows.append([m, p] + [f"{e[p][k]:+.1f}" for k in LABELS])
        for p in PLANTS:
            rows.append(
                ["paper: GWO", p]
                + [f"{paper[p][k]:+.2f}" if k in paper[p] else "–" for k in LABELS]
            )
        tables.append(
            ("Improvement over Fine Tune (positive = better), next to the paper's", head, rows)
        )

    head = ["method", "seed", "twin evaluations", "wall time (s)", "paper (s)"]
    rows = [
        [
            r["method"],
            str(r["seed"]),
            str(r["nfev"]),
            f"{r['wall_time_s']:.1f}",
            f"{paper['wall_time_s'][r['method']]:.3g}"
            if r["method"] in paper["wall_time_s"]
            else "–",
        ]
        for r in data["runs"]
    ]
    tables.append(("Computing cost", head, rows))

    head = ["method", "seed", "parameter", "SI", "unit", "CNC", "CNC unit"]
    rows = []
    T_s2 = 62.5e-6
    for r in _representatives(data):
        for name, si, si_u, cnc, cnc_u in parameter_sheet(Gains(**r["gains"]), T_s2):
            rows.append([r["method"], str(r["seed"]), name, f"{si:.5g}", si_u, f"{cnc:.5g}", cnc_u])
    tables.append(("Tuned gains", head, rows))

    rt = data.get("rank_tests", {})
    if rt:
        head = ["comparison", "plant", "U", "p-value", "median maxE ratio"]
        rows = [
            [c, p, f"{v['U']:.1f}", f"{v['p_value']:.3g}", f"{v['median_ratio']:.3f}"]
            for c, e in rt.items()
            for p, v in e.items()
        ]
        tables.append(("Mann–Whitney U tests on maxE (two-sided)", head, rows))

    dev = data["machine_deviation"]
    rows = [[k, f"{v:g}"] for k, v in dev.items()]
    tables.append(("How the machine differs from the twin", ["deviation", "value"], rows))
    return tables


def _representatives(data: dict[str, Any]) -> list[dict[str, Any]]:
    """The median-maxE run of each method (the one whose traces are drawn)."""
    out = []
    for m in data["summary"]:
        runs = sorted(
            [r for r in data["runs"] if r["method"] == m], key=lambda r: r["twin"]["max_error"]
        )
        out.append(runs[(len(runs) - 1) // 2])
    return out


def _headline(data: dict[str, Any]) -> list[str]:
    imp = data.get("improvement_over_finetune_percent", {})
    lines = [
        f"Reference: {data['reference']['name']} ({data['reference']['duration_s']:g} s); "
        f"budget {data['budget']} twin evaluations per optimizer run; seeds "
        f"{', '.join(str(s) for s in data['seeds'])}."
    ]
    c = data["constraints"]
    lines.append(
        f"Constraints: ITAE within {c['itae_margin'] * 100:g} % and IAU within "
        f"{c['iau_margin'] * 100:g} % of {c['source']}; phase margin at least "
        f"{c['min_phase_margin_deg']:g} deg and gain margin at least "
        f"{c['min_gain_margin_db']:g} dB in the velocity and the position loop "
        "(on the twin's linearisation)."
    )
    if "gwo" in imp:
        g, p = imp["gwo"], data["paper"]
        lines.append(
            f"GWO against Fine Tune: maxE {g['twin']['max_error']:+.1f} % on the twin "
            f"(paper: {p['twin']['max_error']:+.1f} %); on the machine maxE "
            f"{g['machine']['max_error']:+.1f} %, ITAE {g['machine']['itae']:+.1f} %, IAU "
            f"{g['machine']['iau']:+.1f} % (paper: {p['machine']['max_error']:+.1f} %, "
            f"{p['machine']['itae']:+.1f} %, {p['machine']['iau']:+.2f} %)."
        )
    if data.get("interrupted"):
        lines.append("The study was interrupted: only the runs that finished are reported.")
    return lines


def _markdown(data: dict[str, Any]) -> str:
    out = ["# twintune study: Fine Tune against the optimizers", ""]
    out += [f"{line}" for line in _headline(data)] + [""]
    for title, head, rows in _tables(data):
        out += [f"## {title}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        out += ["| " + " | ".join(r) + " |" for r in rows]
        out.append("")
    out.append("## Figures")
    out.append("")
    for name, caption in FIGURES.items():
        out += [f"![{caption}]({name})", "", f"*{caption}*", ""]
    return "\n".join(out)


def _html(data: dict[str, Any], out_dir: Path) -> str:
    esc = html.escape
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>twintune study</title><style>",
        "body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;"
        "padding:0 1em;color:#222}",
        "table{border-collapse:collapse;margin:0.5em 0 1.5em;font-size:0.9em}",
        "th,td{border:1px solid #ccc;padding:0.25em 0.6em;text-align:right}",
        "th{background:#f0f0f0}td:first-child,th:first-child{text-align:left}",
        "img{max-width:100%;border:1px solid #ddd;margin:0.3em 0}",
        "figcaption{font-style:italic;color:#555;margin-bottom:1.5em}",
        "</style></head><body>",
        "<h1>twintune study: Fine Tune against the optimizers</h1>",
    ]
    parts += [f"<p>{esc(line)}</p>" for line in _headline(data)]
    for title, head, rows in _tables(data):
        parts.append(
            f"<h2>{esc(title)}</h2><table><tr>"
            + "".join(f"<th>{esc(h)}</th>" for h in head)
            + "</tr>"
        )
        parts += ["<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in rows]
        parts.append("</table>")
    parts.append("<h2>Figures</h2>")
    for name, caption in FIGURES.items():
        b64 = base64.b64encode((out_dir / name).read_bytes()).decode("ascii")
        parts.append(
            f"<figure><img alt='{esc(caption)}' src='data:image/png;base64,{b64}'>"
            f"<figcaption>{esc(caption)}</figcaption></figure>"
        )
    parts.append(
        f"<p style='color:#888'>twintune {esc(str(data.get('twintune_version')))}; "
        f"study wall time {data['wall_time_s']:.1f} s.</p></body></html>"
    )
    return "\n".join(parts)


def render_report(out_dir: str | Path) -> dict[str, Path]:
    """Draw the figures and write summary.md and report.html into ``out_dir``."""
    out = Path(out_dir)
    data, traces = _load(out)
    if not data["runs"]:
        raise ReportError(f"{out}/results.json holds no finished run to report")
    _fig_reference(traces, out / "fig3_reference.png")
    _fig_indices(data, out / "fig4_7_indices.png")
    _fig_signal(
        data,
        traces,
        out / "fig5_8_error.png",
        "error",
        "following error (µm)",
        1e6,
        "Following error on the twin and on the machine",
    )
    _fig_signal(
        data,
        traces,
        out / "fig6_9_current.png",
        "i_cmd",
        "current command (A)",
        1.0,
        "Current command on the twin and on the machine",
    )
    _fig_convergence(data, out / "convergence.png")
    (out / "summary.md").write_text(_markdown(data), encoding="utf-8")
    (out / "report.html").write_text(_html(data, out), encoding="utf-8")
    files = {name: out / name for name in FIGURES}
    files["summary.md"] = out / "summary.md"
    files["report.html"] = out / "report.html"
    return files
