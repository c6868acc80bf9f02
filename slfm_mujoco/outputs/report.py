"""``OUT/report.md`` and ``OUT/report.html`` of ``slfm reproduce``: the summary first.

One Markdown text, written as ``report.md`` and rendered as ``report.html``
(:mod:`slfm_mujoco.outputs.html`: figures inline, the videos in players).

The writer reads the stage summaries that :func:`slfm_mujoco.reproduce.reproduce` returns
(JSON-like dicts keyed by stage name) and the figures the stages saved; it runs nothing.
Stage names it reads: ``table1-printed``, ``table1-tuned-PLANT``, ``table2-printed-PLANT``,
``table2-tuned-PLANT``, ``closed-loop``, ``open-loop``, ``beam``, ``rig-table1``,
``rig-quanser``, ``video``, ``video-NAME``.

Layout:

1. the summary (about 40 lines): each claim of the paper beside what we measured and a
   verdict, and the comparison of the controllers on Table 2's reference with peak
   deflection and peak torque;
2. the details, section by section, with a few figures inline and each run's full set of
   figures in a gallery file (``figures/gallery.md`` beside them) that the report links;
3. every run that did not end ``ok``, once, with its reason and its one figure;
4. wall times and the provenance of the whole report.
"""

from __future__ import annotations

import datetime
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from slfm_mujoco.outputs.comparisons import format_difference_table
from slfm_mujoco.outputs.html import FAIL_MARK, PASS_MARK, write_page
from slfm_mujoco.sim.metrics import Metrics

REPORT_FILE = "report.md"
REPORT_HTML = "report.html"
GALLERY_FILE = "gallery.md"

TRACKING_CLAIM = 0.02
"""Paper: |y − y_d| < 0.02 rad (abstract, Section 5) [rad]."""
DEFLECTION_CLAIM = 0.045
"""Paper: |α| = |x3| < 0.045 rad [rad]."""

INLINE = ("fig04_tracking", "transient", "fig14_compare_error", "plants", "frequencies", "stopped")
"""Figure stems shown inline, for the runs :func:`write_report` picks; the rest are linked."""

Results = Mapping[str, dict]


# -- cells ----------------------------------------------------------------------------------


def _f(value: Any, digits: int = 4) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return f"{value:.{digits}g}"


def _cell(text: Any) -> str:
    """Text for a Markdown table cell (a bare | would end the cell)."""
    return str(text).replace("|", "\\|")


def _check(value: float | None, bound: float) -> str:
    if value is None:
        return ""
    return PASS_MARK if value < bound else FAIL_MARK


def _get(results: Results, name: str) -> dict:
    return results.get(name) or {"ok": False, "error": "not run"}


def _plants(results: Results, prefix: str) -> list[str]:
    """Plants of the stages named ``PREFIX-PLANT``, in stage order."""
    return [name[len(prefix) + 1 :] for name in results if name.startswith(prefix + "-")]


def _after(m: Mapping) -> str:
    return f"after {m.get('settle_time', 2.0):g} s"


# -- figures: inline, galleries -------------------------------------------------------------


def _image(path: str) -> str:
    return f"![{Path(path).stem}]({path})"


def _inline(paths: list[str], *stems: str) -> list[str]:
    """Inline images of the figures among ``paths`` whose stem is in ``stems``, in order."""
    lines = []
    for stem in stems:
        lines += [_image(p) for p in paths if Path(p).stem == stem]
    return [*lines, ""] if lines else []


def write_gallery(out: Path, paths: list[str], title: str) -> str | None:
    """Write ``DIR/gallery.md`` (and ``gallery.html``) showing the PNGs of ``paths``.

    ``paths`` are relative to ``out``; ``DIR`` is the folder that holds them all.

    Returns:
        The gallery's path relative to ``out``, or None without figures.
    """
    pngs = [p for p in paths if p.endswith(".png")]
    if not pngs:
        return None
    folder = Path(os.path.commonpath([Path(p).parent for p in pngs]))
    lines = [
        f"# {title}",
        "",
        f"[back to the report]({'../' * len(folder.parts)}{REPORT_FILE})",
        "",
    ]
    for p in pngs:
        lines += [f"## {Path(p).stem}", "", f"![{Path(p).stem}]({os.path.relpath(p, folder)})", ""]
    write_page(out / folder / GALLERY_FILE, lines)
    return (folder / GALLERY_FILE).as_posix()


def _gallery_link(out: Path, paths: list[str], title: str) -> list[str]:
    link = write_gallery(out, paths, title)
    if link is None:
        return []
    n = sum(p.endswith(".png") for p in paths)
    return [f"All {n} figures: [{title}]({link}).", ""]


# -- the summary ----------------------------------------------------------------------------


def _verdict(passes: dict[str, bool]) -> str:
    """✓ / ✗ for a claim checked on several plants."""
    if not passes:
        return "not measured"
    if all(passes.values()):
        return f"{PASS_MARK} holds"
    if not any(passes.values()):
        return f"{FAIL_MARK} does not hold"
    return "; ".join(f"{PASS_MARK if ok else FAIL_MARK} {p}" for p, ok in passes.items())


def _tuned_metrics(results: Results) -> dict[str, dict]:
    out = {}
    for plant in _plants(results, "table1-tuned"):
        r = _get(results, f"table1-tuned-{plant}")
        if r.get("ok"):
            out[plant] = r["metrics"][plant]
    return out


def _ranking(metrics: Mapping[str, Any]) -> list[str]:
    """Controllers by RMSE, lowest first (a controller without one last)."""
    rows = {c: m for c, m in metrics.items() if isinstance(m, Mapping)}
    return sorted(rows, key=lambda c: (rows[c].get("rmse") is None, rows[c].get("rmse") or 0.0))


def _claim_rows(results: Results) -> list[str]:
    rows = []
    t1p = _get(results, "table1-printed")
    if t1p.get("ok"):
        m = t1p["metrics"]["fractional"]
        works = m["status"] == "ok"
        rows.append(
            f"| the design as printed (Table 1) tracks y_d | {m['status']}: "
            f"{_cell(m['message'])} (fractional plant, §1) | "
            f"{f'{PASS_MARK} holds' if works else f'{FAIL_MARK} does not hold'} |"
        )
    tuned = _tuned_metrics(results)
    if tuned:
        after = _after(next(iter(tuned.values())))
        err = {p: m.get("max_abs_error_after_settle") for p, m in tuned.items()}
        rows.append(
            f"| tracking error < {TRACKING_CLAIM} rad | max \\|S1\\| {after}: "
            + ", ".join(f"{p} {_f(v, 3)}" for p, v in err.items())
            + " (corrected design, tuned gains, §2) | "
            + _verdict({p: v is not None and v < TRACKING_CLAIM for p, v in err.items()})
            + " |"
        )
        dfl = {p: m.get("max_abs_tip_deflection_after_settle") for p, m in tuned.items()}
        rows.append(
            f"| tip deflection < {DEFLECTION_CLAIM} rad | max \\|x3\\| {after}: "
            + ", ".join(f"{p} {_f(v, 3)}" for p, v in dfl.items())
            + " | "
            + _verdict({p: v is not None and v < DEFLECTION_CLAIM for p, v in dfl.items()})
            + " |"
        )
        worst = {p: max(m["constraint_ratio"]) for p, m in tuned.items()}
        rows.append(
            "| every \\|x_i\\| < k_ci(t) | worst max \\|x_i\\|/k_ci: "
            + ", ".join(f"{p} {_f(v, 3)}" for p, v in worst.items())
            + " | "
            + _verdict({p: bool(m["constraints_satisfied"]) for p, m in tuned.items()})
            + " |"
        )
    for folder in ("table2-tuned",):
        plants = [p for p in _plants(results, folder) if _get(results, f"{folder}-{p}").get("ok")]
        if not plants:
            continue
        paper = _get(results, f"{folder}-{plants[0]}").get("paper", {})
        claimed = _ranking(paper)
        ours = {p: _ranking(_get(results, f"{folder}-{p}")["metrics"]) for p in plants}
        rows.append(
            f"| RMSE ranking {' < '.join(claimed)} (Table 2) | "
            + "; ".join(f"{p}: {' < '.join(r)}" for p, r in ours.items())
            + f" (`{folder}`, §3) | "
            + _verdict({p: r[: len(claimed)] == claimed for p, r in ours.items()})
            + " |"
        )
    return rows


def _comparison_rows(results: Results, folder: str) -> list[str]:
    rows = []
    for plant in _plants(results, folder):
        r = _get(results, f"{folder}-{plant}")
        if not r.get("ok"):
            rows.append(f"| {plant} | stage failed: {_cell(r.get('error'))} ||||||||")
            continue
        for ctrl, m in r["metrics"].items():
            ref = r.get("paper", {}).get(ctrl, {})
            rows.append(
                f"| {plant} | {ctrl} | {m['status']} | {_f(m['rmse'])} | "
                f"{_f(ref.get('rmse'))} | {_f(m.get('max_abs_error_after_settle'))} | "
                f"{_f(m.get('max_abs_tip_deflection'), 3)} | "
                f"{_f(m.get('peak_torque'), 3)} | "
                f"{PASS_MARK if m['constraints_satisfied'] else FAIL_MARK} |"
            )
    return rows


def summary_lines(results: Results) -> list[str]:
    """The one-screen summary: claims with verdicts, and the controllers compared."""
    lines = [
        "## Summary",
        "",
        "| the paper claims | we measure | verdict |",
        "|---|---|---|",
        *_claim_rows(results),
        "",
    ]
    rows = _comparison_rows(results, "table2-tuned")
    if rows:
        first = next((r for r in results.values() if r.get("ok") and "metrics" in r), {})
        m: dict[str, Any] = next(iter(first.get("metrics", {}).values()), {})
        lines += [
            "Controllers on Table 2's reference (`table2-tuned`: the same tuned gains for "
            "all three; the paper's RMSE is its Table 2):",
            "",
            f"| plant | controller | status | RMSE of S1 [rad] | paper RMSE | "
            f"max \\|S1\\| {_after(m)} [rad] | peak \\|x3\\| [rad] | peak \\|u\\| [N·m] | "
            "constraints |",
            "|---|---|---|---|---|---|---|---|---|",
            *rows,
            "",
        ]
    return lines


# -- the details ----------------------------------------------------------------------------


def _stopped_runs(results: Results) -> list[tuple[str, dict, list[str]]]:
    """(label, metrics, its figures) of every run with a status other than ok."""
    found = []
    for name, r in results.items():
        if not r.get("ok"):
            continue
        metrics = r.get("metrics", {})
        if "status" in metrics:  # one run's metrics (the beam stage)
            metrics = {"closed loop": metrics}
        for run, m in metrics.items():
            if isinstance(m, dict) and m.get("status", "ok") != "ok":
                figs = [
                    p
                    for p in r.get("figures", [])
                    if f"/{run}/" in p and Path(p).stem in ("stopped", "fig04_tracking")
                ]
                found.append((f"{name}, {run}", m, figs))
    return found


def _printed_section(results: Results, out: Path) -> list[str]:
    lines = ["## 1. The printed design, and every run that did not end ok", ""]
    t1p = _get(results, "table1-printed")
    d1 = t1p.get("diagnosis")
    d2 = next(
        (
            _get(results, f"table2-printed-{p}").get("diagnosis")
            for p in _plants(results, "table2-printed")
        ),
        None,
    )
    if d1:
        lines += [
            "**Why the printed design stops.** Eq. 9 writes the deflection dynamics with a gain "
            f"of +1 on x3, which hides −K_s/J_l = −{d1['k_s_over_j_l']:.1f} s⁻² and flips the "
            "sign of the control u that the backstepping solves for. Independently of that, "
            f"the first virtual control is z1 ≈ −c1·S1: with c1 = {d1['c1']:g} and "
            f"S1(0) = x1(0) − y_d(0) = {d1['S1_0']:g} rad the initial command is "
            f"z1(0) ≈ {d1['z1_0']:g} rad/s, far outside k_c2(0) = {d1['kc2_0']:g} rad/s, so the "
            "barrier k_b2 = k_c2 − |x_d2 + r2| is negative and |v2| ≥ k_b2 at t = 0: the "
            "printed design is stopped before its first torque acts"
            + (f" (Table 2's c1 = {d2['c1']:g} gives z1(0) ≈ {d2['z1_0']:g} rad/s)" if d2 else "")
            + ". The tuned scenarios use the corrected design (DESIGN.md) and c1 = 15.",
            "",
        ]
    stopped = _stopped_runs(results)
    lines += [
        "Every run that did not end `ok`, once, with its reason: the monitor stopped it "
        "(`diverged`, `barrier_breach`; its figure shows the states and the torque up to "
        "the stop), or it completed with a state beyond ten times its constraint "
        "(`tracking_diverged`, a controller without a barrier; its figure is Fig. 4).",
        "",
        "| run | status | where and why | figure |",
        "|---|---|---|---|",
    ]
    for label, m, figs in stopped:
        link = ", ".join(f"[{Path(p).stem}]({p})" for p in figs) or "—"
        lines.append(f"| {label} | {m['status']} | {_cell(m['message'])} | {link} |")
    if not stopped:
        lines.append("| (none) | | | |")
    lines.append("")
    lines += _inline(t1p.get("figures", []), "stopped")
    return lines


def _claims_row(label: str, m: Metrics) -> str:
    ratio = m.get("constraint_ratio") or []
    worst = max(ratio) if ratio else None
    err, dfl = m.get("max_abs_error_after_settle"), m.get("max_abs_tip_deflection_after_settle")
    return (
        f"| {label} | {m['status']} | {_f(err)} {_check(err, TRACKING_CLAIM)} | "
        f"{_f(m.get('max_abs_error'))} | {_f(dfl)} {_check(dfl, DEFLECTION_CLAIM)} | "
        f"{_f(m.get('max_abs_tip_deflection'))} | {_f(m.get('peak_torque'))} | "
        f"{', '.join(_f(r, 3) for r in ratio) or '—'} "
        f"{PASS_MARK if m.get('constraints_satisfied') else FAIL_MARK} | {_f(worst, 3)} |"
    )


def _tuned_section(results: Results, out: Path) -> list[str]:
    tuned = _tuned_metrics(results)
    after = _after(next(iter(tuned.values()))) if tuned else "after 2 s"
    lines = [
        "## 2. Table 1 tuned: the paper's claims beside what we measured",
        "",
        f"Paper: tracking error < {TRACKING_CLAIM} rad, tip deflection < "
        f"{DEFLECTION_CLAIM} rad, all |x_i| < k_ci. We measure {after} (the settling "
        "window; the transient before it is in the zoom below) and over the whole run; "
        "the constraint ratio is max_t |x_i|/k_ci(t).",
        "",
        f"| run | status | max \\|S1\\| {after} [rad] (< {TRACKING_CLAIM}) | "
        f"max \\|S1\\| [rad] | max \\|x3\\| {after} [rad] (< {DEFLECTION_CLAIM}) | "
        "max \\|x3\\| [rad] | peak \\|u\\| [N·m] | max \\|x_i\\|/k_ci, i = 1..4 (< 1) | "
        "worst |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    t1p = _get(results, "table1-printed")
    if t1p.get("ok"):
        lines.append(_claims_row("table1 printed, fractional", t1p["metrics"]["fractional"]))
    for plant in _plants(results, "table1-tuned"):
        r = _get(results, f"table1-tuned-{plant}")
        if r.get("ok"):
            lines.append(_claims_row(f"table1-tuned, {plant}", r["metrics"][plant]))
        else:
            lines.append(
                f"| table1-tuned, {plant} | stage failed: {_cell(r.get('error'))} ||||||||"
            )
    lines.append("")
    for k, plant in enumerate(_plants(results, "table1-tuned")):
        figs = _get(results, f"table1-tuned-{plant}").get("figures", [])
        if k == 0:
            lines += _inline(figs, "fig04_tracking", "transient")
        lines += _gallery_link(out, figs, f"Figs. 4-12 and the transient, table1-tuned on {plant}")
    return lines


def _table2_section(results: Results, out: Path) -> list[str]:
    lines = [
        "## 3. Table 2: our comparison beside the paper's",
        "",
        "RMSE and max of S1 = y − y_d over the whole run; the paper's values are its "
        "Table 2 (the same for both of our scenarios).",
        "",
    ]
    for folder, label in (
        ("table2-printed", "printed gains (`table2`)"),
        ("table2-tuned", "tuned gains, corrected design (`table2-tuned`)"),
    ):
        for plant in _plants(results, folder):
            r = _get(results, f"{folder}-{plant}")
            lines += [f"### {label}, {plant} plant", ""]
            if not r.get("ok"):
                lines += [f"stage failed: {r.get('error')}", ""]
                continue
            lines += [r["table"]]
            figs = [p for p in r["figures"] if "/figures/" in p and "/stopped" not in p]
            lines += _inline(
                [p for p in figs if Path(p).parent.parent.name == plant], "fig14_compare_error"
            )
            lines += _gallery_link(
                out,
                [p for p in r["figures"] if "/stopped" not in p],
                f"figures, {folder} on {plant}",
            )
    return lines


def _model_section(results: Results, out: Path, beam_segments: int) -> list[str]:
    lines = [
        "## 4. Model vs physics",
        "",
        "Differences to the MuJoCo plant (Δ = plant − mujoco) of the tip angle y, the "
        "deflection α and the torque u: max |Δ| and RMS over the common time span.",
        "",
        "In the closed loop each plant's controller sees that plant's states, and "
        "Table 1's disturbance d(t) acts: the reduced models add all of d1..d4, MuJoCo "
        "only d2 and d4 (DESIGN.md §1), which is the whole integer − mujoco difference "
        "(without d(t) the two agree to round-off, as in the open loop).",
        "",
    ]
    for name, label in (
        ("closed-loop", "Closed loop: table1-tuned, proposed controller on each plant"),
        (
            "open-loop",
            "Open loop: the same multisine torque, held per control "
            "period, into each plant from x0, no disturbance; beam with "
            f"N = {beam_segments} segments",
        ),
    ):
        r = _get(results, name)
        lines += [f"### {label}", ""]
        if not r.get("ok"):
            lines += [f"stage failed: {r.get('error')}", ""]
            continue
        table = r["differences"]
        if "error" in table:
            lines += [f"no difference table: {table['error']}", ""]
        else:
            lines += [format_difference_table(table, "mujoco"), ""]
        lines += _inline(r["figures"], "plants")
    lines += ["### The N-segment beam", ""]
    b = _get(results, "beam")
    if not b.get("ok"):
        return [*lines, f"stage failed: {b.get('error')}", ""]
    lines += [
        "Clamped-hub natural frequencies against Euler–Bernoulli (BEAM.md): relative "
        "error and observed order of convergence between successive N.",
        "",
        "| N | error mode 1 | error mode 2 | error mode 3 | order (1, 2, 3) |",
        "|---|---|---|---|---|",
    ]
    for i, n in enumerate(b["segments"]):
        errs = " | ".join("—" if e is None else f"{e:+.2e}" for e in b["errors"][i])
        orders = (
            "—"
            if i == 0
            else ", ".join("—" if o is None else f"{o:.2f}" for o in b["orders"][i - 1])
        )
        lines.append(f"| {n} | {errs} | {orders} |")
    m = b["metrics"]
    lines += [
        "",
        *_inline(b["figures"], "frequencies"),
        f"Closed loop, table1-tuned on the N = {beam_segments} beam: **{m['status']}** "
        f"({m['message']}); constraint ratio "
        f"{', '.join(f'{r:.3g}' for r in m['constraint_ratio'])}, peak torque "
        f"{m['peak_torque']:.1f} N·m. The inner loops designed on the one-mode "
        "model excite the beam's higher modes (spillover, BEAM.md §8).",
        "",
    ]
    return [*lines, *_beam_output_lines(results, beam_segments)]


def _beam_output_lines(results: Results, beam_segments: int) -> list[str]:
    """The designs on the beam's redefined output y = θ + λ x3 (stage ``beam-output``)."""
    r = _get(results, "beam-output")
    lines = [f"### The designs on the beam's output y = θ + λ x3 (N = {beam_segments})", ""]
    if not r.get("ok"):
        return [*lines, f"stage failed: {r.get('error')}", ""]
    lines += [
        "The proposed design on y (BEAM.md §11) beside DSC, SMC and LQR on the same y, "
        "each tuned with the same budget on the beam's linearization (BEAM.md §12). "
        "Ratios are max_t |x_i|/k_ci(t), over 1 a constraint is broken; x3 after "
        "settling is the tip deflection.",
        "",
        "| run | status | constraints | constraint ratios x1..x4 | RMSE [rad] | "
        f"max \\|x3\\| {_after(next(iter(r['metrics'].values())))} [rad] | "
        "peak applied \\|u\\| [N·m] |",
        "|---|---|---|---|---|---|---|",
    ]
    for run, m in r["metrics"].items():
        ratios = ", ".join(f"{v:.3g}" for v in m["constraint_ratio"])
        held = "held" if m["constraints_satisfied"] else "violated"
        lines.append(
            f"| {run} | {m['status']} | {held} | {ratios} | {_f(m['rmse'])} | "
            f"{_f(m.get('max_abs_tip_deflection_after_settle'))} | "
            f"{_f(m['peak_applied_torque'], 3)} |"
        )
    return [*lines, ""]


def _rig_rows(label: str, metrics: Mapping[str, Metrics]) -> list[str]:
    return [
        f"| {label}, {ctrl} | {m['status']} | {_f(m['rmse'])} | "
        f"{_f(m.get('max_abs_error_after_settle'))} | "
        f"{_f(m.get('max_abs_tip_deflection_after_settle'))} | "
        f"{'held' if m['constraints_satisfied'] else 'violated'} | "
        f"{_f(m['saturation_fraction'], 3)} | {_f(m['peak_applied_torque'], 3)} | "
        f"{_f(m['rms_applied_torque'], 3)} | {_f(m['total_variation_u'], 4)} |"
        for ctrl, m in metrics.items()
    ]


def _rig_section(results: Results, out: Path) -> list[str]:
    """The controllers on ``table1-rig`` and ``quanser-rig`` beside the ideal rig."""
    t1, quanser = _get(results, "rig-table1"), _get(results, "rig-quanser")
    ideal = _get(results, "table1-tuned-mujoco")
    after = _after(next(iter(ideal["metrics"].values()))) if ideal.get("ok") else "after 2 s"
    lines = [
        "### The rig: saturation, sensors, delay, link damping",
        "",
        "`table1-rig`: Table 1's plant with a 5 N·m torque limit, the SRV02 encoder "
        "(4096 counts), a noisy 16-bit strain gauge, the state from a Kalman "
        "filter of the controllers' model, 1 kHz with one sample of delay, link "
        "damping ζ = 0.034; the proposed design fractional, its orders and gains "
        "tuned on this rig (the file has them). `quanser-rig`: the Quanser SRV02 + "
        "Rotary Flexible Link, its DC motor at ±10 V (torque C1·V − C2·θ̇ applied by "
        "MuJoCo), 500 Hz, Quanser's high-pass filter for the rates. The controllers "
        "see only "
        "the measurements; errors and constraints are of the true state "
        '(DESIGN.md, "The rig"). TV(u) is the total variation of the commanded '
        "torque per second (chatter).",
        "",
        f"| run | status | RMSE [rad] | max \\|S1\\| {after} (< {TRACKING_CLAIM}) | "
        f"max \\|x3\\| {after} (< {DEFLECTION_CLAIM}) | constraints | saturated | "
        "peak applied u [N·m] | RMS applied u [N·m] | TV(u) [N·m/s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    if ideal.get("ok"):
        lines += _rig_rows("table1-tuned, ideal rig", ideal["metrics"])
    for label, r in (("table1-rig", t1), ("quanser-rig", quanser)):
        if r.get("ok"):
            lines += _rig_rows(label, r["metrics"])
        else:
            lines.append(f"| {label} | stage failed: {_cell(r.get('error'))} |||||||||")
    lines.append("")
    for label, r in (("table1-rig on mujoco", t1), ("quanser-rig", quanser)):
        lines += _gallery_link(
            out, [p for p in r.get("figures", []) if "/stopped" not in p], f"figures, {label}"
        )
    return lines


STUDIES_DIR = Path(__file__).resolve().parent.parent / "docs"
"""Where the offline studies' committed results are (``slfm_mujoco/docs``)."""
STUDIES = (
    (
        "fair_table2",
        "A fair Table 2",
        "slfm study fair-table2 --budget full --out DIR",
    ),
    (
        "order_sweep",
        "What the fractional order buys: the order sweep",
        "slfm study order-sweep --budget full --out DIR",
    ),
)
"""(stem, title, command) of the studies too long for ``slfm reproduce`` (an hour each on
two cores); their tables (``stem.md``) and figures (``stem.png``) are committed."""


def _studies_section(out: Path) -> list[str]:
    """The committed results of the offline studies, with the command that remakes them."""
    lines = [
        "### Studies run offline",
        "",
        "Too long for this command; their results are part of the package "
        "(`slfm_mujoco/docs/`) and DESIGN.md §8 discusses them.",
        "",
    ]
    for stem, title, command in STUDIES:
        table, figure = STUDIES_DIR / f"{stem}.md", STUDIES_DIR / f"{stem}.png"
        lines += [f"#### {title}", "", f"`{command}`", ""]
        if not table.is_file():
            lines += ["(not computed in this installation)", ""]
            continue
        lines += [table.read_text().rstrip(), ""]
        if figure.is_file():
            (out / "studies").mkdir(parents=True, exist_ok=True)
            copy = out / "studies" / figure.name
            copy.write_bytes(figure.read_bytes())
            lines += [_image(str(copy.relative_to(out))), ""]
    return lines


def video_lines(video: str, poster: str, caption: str, details: str) -> list[str]:
    """A video in Markdown: the caption, then its poster frame linking to the file.

    A Markdown viewer shows the frame and opens the video on a click; the HTML page plays
    it inline with that poster (:mod:`slfm_mujoco.outputs.html`).
    """
    return [f"**{video}**: {caption}; {details}.", "", f"[![{caption}]({poster})]({video})", ""]


def _video_section(results: Results) -> list[str]:
    """The arm video and the comparison videos (``video-NAME``), each with its poster frame."""
    lines = ["## 5. Videos", ""]
    v = _get(results, "video")
    if v.get("ok"):
        lines += video_lines(
            v["video"],
            v["frame"],
            "table1-tuned, proposed, on MuJoCo: the arm from above and in perspective",
            f"{v['frames']} frames, {v['width']}×{v['height']} at {v['fps']:g} fps (rendered "
            f"at {v['render_fps']:.1f} frames/s with {v['backend']}); poster: the frame at "
            f"t = {v['frame_time']:.2f} s",
        )
    else:
        lines += [f"video failed: {v.get('error')}", ""]
    for name in [n for n in results if n.startswith("video-")]:
        c = results[name]
        if not c.get("ok"):
            lines += [f"{name} failed: {c.get('error')}", ""]
            continue
        lines += video_lines(
            c["video"],
            c["frame"],
            f"{c['title']} ({', '.join(c['runs'])}), one arm per run "
            "with the strip chart of y, y_d and u",
            f"[{c['start']:g}, {c['end']:g}] s, {c['frames']} frames, {c['width']}×"
            f"{c['height']} at {c['fps']:g} fps (rendered at {c['render_fps']:.1f} frames/s); "
            f"poster: the frame at t = {c['frame_time']:.2f} s",
        )
    return lines


def _times_section(results: Results, total: float, jobs: int) -> list[str]:
    lines = [
        "## 6. Wall time of each stage",
        "",
        "| stage | wall time [s] | result |",
        "|---|---|---|",
    ]
    for name, r in results.items():
        lines.append(
            f"| {name} | {r.get('wall_time_s', 0.0):.1f} | "
            f"{'ok' if r.get('ok') else _cell(r.get('error'))} |"
        )
    return [*lines, f"| **total** ({jobs} worker(s)) | **{total:.1f}** | |", ""]


def _provenance_section(provenance: Mapping[str, Any], overrides: Mapping) -> list[str]:
    lines = ["## 7. Provenance", "", "| item | value |", "|---|---|"]
    for key, value in provenance.items():
        lines.append(f"| {key} | {_cell(value if value not in (None, {}) else '—')} |")
    lines.append(
        f"| overrides on every scenario | "
        f"{_cell(', '.join(f'{k}={v}' for k, v in overrides.items()) or '—')} |"
    )
    return [*lines, "", "Every run's metrics.json carries the same block under `provenance`.", ""]


def _header(
    results: Results, total: float, overrides: Mapping, quick: bool, provenance: Mapping[str, Any]
) -> list[str]:
    note = " (--quick: shortened runs, not comparable with the paper)" if quick else ""
    commit = provenance.get("git_commit") or "not a git checkout"
    lines = [
        "# Reproduction of Liu, Lai, Dian (Sensors 2026) on MuJoCo",
        "",
        f"Written by `slfm reproduce` on {datetime.date.today().isoformat()}{note}: "
        f"slfm-mujoco {provenance.get('slfm_mujoco')} ({commit}), MuJoCo "
        f"{provenance.get('mujoco')}, numpy {provenance.get('numpy')}; total wall time "
        f"**{total:.1f} s** on {os.cpu_count()} CPU(s) (§7).",
        "",
    ]
    if overrides:
        lines += [
            "Overrides on every scenario: " + ", ".join(f"`{k}={v}`" for k, v in overrides.items()),
            "",
        ]
    failed = [n for n, r in results.items() if not r.get("ok")]
    if failed:
        lines += [
            "**Stages that failed:** " + "; ".join(f"`{n}`: {results[n]['error']}" for n in failed),
            "",
        ]
    return lines


def write_report(
    out: Path,
    results: Results,
    total: float,
    overrides: Mapping,
    quick: bool,
    provenance: Mapping[str, Any],
    jobs: int = 2,
    beam_segments: int = 10,
) -> Path:
    """``OUT/report.md``, ``OUT/report.html`` and the galleries they link, from the summaries.

    Returns:
        The path of ``report.md`` (``report.html`` is beside it).
    """
    out = Path(out)
    lines = [
        *_header(results, total, overrides, quick, provenance),
        *summary_lines(results),
        "The details follow: §1 the printed design and every run that did not end ok, "
        "§2 Table 1 tuned, §3 Table 2, §4 model vs physics, the rig and the offline "
        "studies (fair Table 2, order sweep), §5 the videos, "
        "§6 wall times, §7 provenance.",
        "",
        *_printed_section(results, out),
        *_tuned_section(results, out),
        *_table2_section(results, out),
        *_model_section(results, out, beam_segments),
        *_rig_section(results, out),
        *_studies_section(out),
        *_video_section(results),
        *_times_section(results, total, jobs),
        *_provenance_section(provenance, overrides),
    ]
    return write_page(out / REPORT_FILE, lines)[0]


__all__ = [
    "DEFLECTION_CLAIM",
    "GALLERY_FILE",
    "REPORT_FILE",
    "REPORT_HTML",
    "TRACKING_CLAIM",
    "summary_lines",
    "video_lines",
    "write_gallery",
    "write_report",
]
