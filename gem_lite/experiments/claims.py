"""The paper's claims, checked on the measured cells: the first section of the results page.

    scores(records, table, demos)   (row, variant) -> our score, for the cells measured
    claims_markdown(records)        the section: Table I's two claims, Table III's and Table V's directions

The claims:
- Table I: GEM at least the paper's GEM on the cases the kit and the paper share, and GEM above
  both baselines (ours) on every unseen-colours case (the paper: GEM leads on 16 of 18 cases).
- Table III: without relevancy the unseen score collapses; without the steerable kernel both do.
  A score *collapses* when it falls below half the full model's (the paper: 84.3 -> 21.0 unseen,
  94.0 -> 7.7 seen); the no-relevancy claim also asks that the seen score does not (94.0 -> 91.7).
- Table V: with fewer camera views the unseen score drops more than the seen one.

Only records made with the default CLIP and place crop count (``cells.record_of(..., earlier=False)``),
as in the budget plan, and the verdicts use the point scores: the tables beside them give the intervals.
"""
from __future__ import annotations

from .cells import MODEL_NAMES, record_of, table_entries

UNSEEN = "-unseen-colors"
COLLAPSE = 0.5  # below this fraction of the full model's score


def scores(records: dict[str, dict], table: int, demos: int) -> dict[tuple[str, str], float]:
    """(entry row, eval variant) -> 100 x mean test reward, for the entries of ``table`` at
    ``demos`` whose cell was measured with the default CLIP."""
    out = {}
    for e in table_entries(table):
        record = record_of(records, e.cell, earlier=False) if e.demos == demos else None
        if record is not None:
            out.update({(e.row, v): s for v, s in record["scores"].items()})
    return out


def _short(variant: str) -> str:
    return variant.replace("-seen-colors", " seen").replace(UNSEEN, " unseen")


def table_i_lines(records: dict[str, dict], demos: int) -> list[str]:
    ours = scores(records, 1, demos)
    gem = [e for e in table_entries(1) if e.row == "gem" and e.demos == demos]
    paper = {v: e.paper[v] for e in gem for v in e.cell.eval_tasks if e.paper[v] is not None}
    measured = [v for v in paper if ("gem", v) in ours]
    met = [f"{_short(v)} {ours['gem', v]:.1f} vs {paper[v]:.1f}" for v in measured if ours["gem", v] >= paper[v]]
    lines = [f"- **GEM at least the paper's GEM** ({demos} demos, {len(paper)} cases shared with the paper): "
             f"{len(met)} of {len(measured)} measured" + (f" ({'; '.join(met)})" if met else "")
             + (f"; not measured: {len(paper) - len(measured)}." if len(measured) < len(paper) else ".")]
    baselines = ("transporter-lan", "cliport")
    variants = [v for e in gem for v in e.cell.eval_tasks]
    all_three = [v for v in variants if all((m, v) in ours for m in ("gem", *baselines))]
    leads = {v for v in all_three if ours["gem", v] > max(ours[m, v] for m in baselines)}
    lines.append(f"- GEM above both baselines ({demos} demos; the paper: on 16 of its 18 cases): on {len(leads)} of "
                 f"the {len(all_three)} variants where all three are measured ({len(variants)} in all).")
    unseen = [v for v in variants if v.endswith(UNSEEN)]
    done = [v for v in unseen if v in all_three]
    lead = [v for v in done if v in leads]
    detail = [f"{_short(v)} {ours['gem', v]:.1f} vs " + " / ".join(f"{ours[m, v]:.1f}" for m in baselines)
              + ("" if v in lead else " (no)") for v in done]
    missing = [_short(v) for v in unseen if v not in done]
    lines.append(f"- **GEM above both baselines on every unseen-colours case** ({demos} demos; GEM vs "
                 + " / ".join(MODEL_NAMES[m] for m in baselines) + f"): {_verdict(len(lead) == len(done))} on the "
                 f"{len(done)} of {len(unseen)} cases measured" + (f": {'; '.join(detail)}" if done else "")
                 + (f"; not measured: {', '.join(missing)}." if missing else "."))
    return lines


def _verdict(holds: bool) -> str:
    return "holds" if holds else "does not hold"


SWITCHES = {"no-relevancy": "The kit's switch: neither module multiplies its features by R "
                            "(`Ablation.no_relevancy`).",
            "no-steerable-kernel": "The kit's switch: neither the pick kernel psi(l) nor the place kernel is "
                                   "rotated, so every pick has yaw 0 and every place turns the held object by 0 "
                                   "(`Ablation.no_steerable_kernel`); the table's no-steerable-pick-kernel row "
                                   "copies the pick kernel only, and the place kernels still turn."}
"""What each Table III switch turns off here (``models.ablations``), said beside its verdict, since the paper
does not say how far its rows reach."""


def table_iii_lines(records: dict[str, dict], demos: int) -> list[str]:
    ours = scores(records, 3, demos)
    seen, unseen = next(e.cell.eval_tasks for e in table_entries(3))
    lines = []
    for ablation, claim, must_collapse in (("no-relevancy", "unseen collapses, seen does not", (False, True)),
                                           ("no-steerable-kernel", "both collapse", (True, True))):
        keys = [(row, v) for row in ("none", ablation) for v in (seen, unseen)]
        if not all(k in ours for k in keys):
            lines.append(f"- Table III, {ablation} ({demos} demos): {claim}: not measured. {SWITCHES[ablation]}")
            continue
        collapsed = tuple(ours[ablation, v] < COLLAPSE * ours["none", v] for v in (seen, unseen))
        lines.append(f"- Table III, {ablation} ({demos} demos): {claim}: {_verdict(collapsed == must_collapse)} "
                     f"(seen {ours['none', seen]:.1f} -> {ours[ablation, seen]:.1f}, unseen "
                     f"{ours['none', unseen]:.1f} -> {ours[ablation, unseen]:.1f}). {SWITCHES[ablation]}")
    return lines


def table_v_lines(records: dict[str, dict], demos: int) -> list[str]:
    ours = scores(records, 5, demos)
    seen, unseen = next(e.cell.eval_tasks for e in table_entries(5))
    lines = []
    for views in (1, 2):
        fewer, full = f"gem {views} views", "gem 3 views"
        if not all((row, v) in ours for row in (fewer, full) for v in (seen, unseen)):
            lines.append(f"- Table V, GEM with {views} view{'s' * (views > 1)} ({demos} demos): unseen drops more "
                         "than seen: not measured.")
            continue
        drop = {v: ours[full, v] - ours[fewer, v] for v in (seen, unseen)}
        lines.append(f"- Table V, GEM with {views} view{'s' * (views > 1)} ({demos} demos): unseen drops more than "
                     f"seen: {_verdict(drop[unseen] > drop[seen])} (3 -> {views}: seen {drop[seen]:+.1f} lost, "
                     f"unseen {drop[unseen]:+.1f} lost).")
    return lines


def claims_markdown(records: dict[str, dict]) -> list[str]:
    """The page's claims section (markdown lines)."""
    return (["", "## The paper's claims, checked", "",
             "On the records made with the default CLIP and place crop (an earlier record is in the tables, named, "
             "but not here), by the point scores (the tables below give the 95 % "
             f"intervals); a score collapses when it falls below {100 * COLLAPSE:.0f} % of the full model's "
             "(`gem_lite/experiments/claims.py`).", ""]
            + table_i_lines(records, 10) + table_iii_lines(records, 10) + table_v_lines(records, 10))


__all__ = ["claims_markdown", "scores"]
