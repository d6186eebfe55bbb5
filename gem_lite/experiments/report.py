"""The results page: ``RESULTS/README.md`` and one figure per table, from the cell records alone.

    write_report(results_dir)   reads RESULTS/cells/*.json (and studies/*.json), writes README.md,
                                table{1,3,5}.png and the generalisation curves study_{spatial,objects}.png

Nothing but the records goes in (no clock, no machine state), so the page is reproducible byte
for byte from the committed records. Score = 100 x mean episode reward over a variant's test
episodes; its 95 % interval is the percentile bootstrap over the per-episode rewards (2000
resamples from a generator seeded 0; it stays inside [0, 100], unlike a t interval near 0 or 100).
"""
from __future__ import annotations

import json
from pathlib import Path
from statistics import median

import numpy as np

from ..clip.backends import DEFAULT_BACKEND
from ..io import atomic_write_bytes
from ..training.run import TrainSpec
from .paper import TABLE_V
from .cells import (BOWL, MODEL_NAMES, TABLES, Cell, Entry, measured_with, multi_cell, protocol_of, record_of,
                    sample_efficiency_cells, table_cells, table_entries)
from .claims import claims_markdown
from .multi_table import load_multi_table
from .runner import LOAD_EVERY_S, cell_cpu_s, collect_cpu_s
from .studies import STUDY_MODELS, StudyConfig, object_curve, spatial_curve, study_cells

BOOTSTRAP = 2000
TITLES = {1: "Table I: CLIPort benchmark tasks", 3: "Table III: ablations on stack-block-pyramid-seq",
          5: "Table V: camera views of the relevancy, put-block-in-bowl"}
PRIORITIES = {1: "GEM, 10 demos, every variant", 2: "Transporter-Lan and CLIPort-style, 10 demos",
              3: "GEM-multi, 10 demos", 4: "Table III, 10 demos", 5: "Table V, 10 demos", 6: "everything at 20 demos",
              7: "everything at 100 demos"}
# Priors for cells not measured yet: training and evaluation CPU from the README's sample-efficiency
# table (put-block-in-bowl, 10 demos, 800 steps), relevancy per observation from its status table
# (0.8-1.0 s; the dense CLIP grid of CLIPort-style, top-down only, a guess at a third of it), and
# the task table's step budgets (the steps of an episode that fails).
PRIOR_TRAIN_CPU_S = {"gem": 14.4 * 60, "transporter-lan": 7.7 * 60, "cliport": 12.3 * 60}
PRIOR_OBS_CPU_S = {"gem": 1.0, "transporter-lan": 0.0, "cliport": 0.3}  # relevancy / dense CLIP per observation
PRIOR_STEP_CPU_S = {"gem": 1.8, "transporter-lan": 0.85, "cliport": 0.95}
STEP_BUDGET = {"put-block-in-bowl": 3, "stack-block-pyramid-seq": 12, "towers-of-hanoi-seq": 14,
               "packing-boxes-pairs": 20, "assembling-kits-seq": 5, "packing-shapes": 1, "separating-piles": 20,
               "align-rope": 20, "pick-object-part-in-box": 2, "spatial-mug-in-box": 2, "novel-object-in-box": 2}


def load_records(results_dir: str | Path) -> dict[str, dict]:
    """Cell name -> record, for every RESULTS/cells/*.json."""
    folder = Path(results_dir) / "cells"
    return {p.stem: json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))}


def sample_efficiency(records: dict[str, dict]) -> dict[str, dict]:
    """The measured ``cells.sample_efficiency_cells`` in ``viz.figures.sample_efficiency_figure``'s
    layout: {"<model>-<demos>": {"scores": {"seen-colors": score, "unseen-colors": score}, "episodes": n,
    "clip": the record's CLIP backend}} (``cells.record_of``: an earlier CLIP's record where the
    default's is missing)."""
    out = {}
    for cell in sample_efficiency_cells():
        record = record_of(records, cell)
        if record is not None:
            scores = {task.removeprefix(f"{BOWL}-"): score for task, score in record["scores"].items()}
            out[f"{cell.model}-{cell.demos}"] = {"scores": scores, "episodes": cell.episodes,
                                                 "clip": record["cell"]["backend"]}
    return out


def score_interval(rewards: list[float]) -> tuple[float, float, float]:
    """(score, low, high): 100 x mean reward and its 95 % percentile-bootstrap interval."""
    r = np.asarray(rewards, float)
    means = r[np.random.default_rng(0).integers(0, len(r), (BOOTSTRAP, len(r)))].mean(1)
    low, high = np.percentile(means, [2.5, 97.5])
    return 100 * r.mean(), 100 * low, 100 * high


def rows(table: int, records: dict[str, dict]) -> list[dict]:
    """One row per (entry, eval variant): ours (None when not run), interval, episodes, paper."""
    out = []
    for e in table_entries(table):
        record = record_of(records, e.cell)
        for variant in e.cell.eval_tasks:
            rewards = [ep["reward"] for ep in record["episodes"] if ep["task"] == variant] if record else []
            ours = score_interval(rewards) if rewards else None
            out.append({"entry": e, "variant": variant, "ours": ours, "episodes": len(rewards), "record": record,
                        "paper": e.paper.get(variant), "protocol": measured_with(record) if record else "-"})
    return out


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.1f}"


def _row_label(e: Entry) -> str:
    if e.table == 3:
        return "full model" if e.row == "none" else e.row
    if e.table == 5:
        model, views, _ = e.row.split()  # e.row: "gem 1 views", the key Table V's claims share
        return f"{MODEL_NAMES[model]}, {views} view{'s' * (views != '1')}"
    return MODEL_NAMES[e.row]


def _cost(record: dict | None) -> str:
    """A table row's 'CPU min | threads / workers | load' cells: those of the row's cell (its variants share them)."""
    if record is None:
        return "- | - | -"
    m = record["machine"]
    load = f"{m['load_average_start']:.1f} / {m['load_average_end']:.1f}"
    if "load_average_mean" in m:  # sampled while the cell ran (records since the sampling came in)
        load += f" (mean {m['load_average_mean']:.1f}, max {m['load_average_max']:.1f})"
    return f"{cell_cpu_s(record) / 60:.0f} | {m['torch_threads']} / {m['eval_workers']} | {load}"


def table_markdown(table: int, records: dict[str, dict]) -> list[str]:
    lines = []
    for demos in sorted({e.demos for e in table_entries(table)}):
        lines += ["", f"### {demos} demos", "",
                  "| variant | model | ours | 95 % interval | episodes | CLIP, place crop | paper | paper demos | diff | "
                  "CPU min | threads / workers | load |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows(table, records):
            e = r["entry"]
            if e.demos != demos:
                continue
            ours, paper = r["ours"], r["paper"]
            interval = f"{ours[1]:.1f} - {ours[2]:.1f}" if ours else "-"
            diff = f"{round(ours[0] - paper, 1) + 0.0:+.1f}" if ours and paper is not None else "-"  # no "-0.0"
            paper_demos = "-" if paper is None else e.paper_demos
            lines.append(f"| {r['variant']} | {_row_label(e)} | {_fmt(ours[0]) if ours else 'not run'} | {interval} | "
                         f"{r['episodes']} | {r['protocol']} | {_fmt(paper)} | {paper_demos} | {diff} | {_cost(r['record'])} |")
    return lines


def figure(table: int, records: dict[str, dict], path: Path) -> None:
    """Horizontal bars at 10 demos: the paper's score (grey) and ours with its interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = [r for r in rows(table, records) if r["entry"].demos == 10]
    y = np.arange(len(data))
    fig, ax = plt.subplots(figsize=(8, 1.2 + 0.22 * len(data)))
    ax.barh(y + 0.2, [r["paper"] or 0 for r in data], 0.4, color="0.75", label="paper")
    ours = [r["ours"] for r in data]
    ax.barh(y - 0.2, [o[0] if o else 0 for o in ours], 0.4, color="tab:blue", label="ours (95 % interval)",
            xerr=np.array([[o[0] - o[1], o[2] - o[0]] if o else [0, 0] for o in ours]).T)
    ax.set_yticks(y, [f"{_row_label(r['entry'])} | {r['variant']}" for r in data], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlim(0, 105)
    ax.set_xlabel("score (100 x mean reward)")
    ax.set_title(f"{TITLES[table]}, 10 demos (paper: {data[0]['entry'].paper_demos if data else 10})", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    save_figure(fig, path)


def save_figure(fig, path: Path) -> None:
    """Write ``fig`` as a PNG atomically, without a version stamp (the page is byte-reproducible)."""
    import io

    import matplotlib.pyplot as plt

    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=72, metadata={"Software": None})
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())


def _steps(task: str, records: list[dict]) -> float:
    """Mean steps of a test episode of ``task``: measured, else the task's step budget."""
    seen = [ep["steps"] for r in records for ep in r["episodes"] if ep["task"] == task]
    return float(np.mean(seen)) if seen else STEP_BUDGET[next(f for f in STEP_BUDGET if task.startswith(f))]


def _per_step(episodes: list[dict]) -> float | None:
    steps = sum(ep["steps"] for ep in episodes)
    return sum(ep["cpu_s"] for ep in episodes) / steps if steps else None


def _step_cpu_s(model: str, task: str, records: list[dict]) -> float:
    """CPU seconds per test step of ``model`` on ``task``: measured there; else the model's mean
    step (or the README's prior) times how much dearer a step of ``task`` was than the mean for the
    models measured on it (a push or rope step costs several pick-and-place steps)."""
    by_model: dict[str, list[dict]] = {}
    for r in records:
        by_model.setdefault(r["cell"]["model"], []).extend(r["episodes"])
    on_task = {m: [ep for ep in eps if ep["task"] == task] for m, eps in by_model.items()}
    if on_task.get(model):
        return _per_step(on_task[model])
    ratios = [_per_step(on_task[m]) / _per_step(by_model[m]) for m in on_task if on_task[m]]
    mean_step = _per_step(by_model.get(model, [])) or PRIOR_STEP_CPU_S[model]
    return mean_step * (float(np.mean(ratios)) if ratios else 1.0)


def estimate_cpu_s(cell: Cell, records: list[dict]) -> float:
    """CPU seconds a cell not run yet should take. Training: the median of the measured cells of the
    same model, steps and tasks (else number of tasks), with the cell's CLIP and place crop where one
    was measured; of the same demos where measured, else of other demos plus the relevancy of the
    demo observations they lack; else the README's prior per model plus the relevancy of every demo
    observation. Evaluation: episodes x steps per episode x CPU per step of the model on each task
    (``_step_cpu_s``)."""
    like = [r for r in records if (r["cell"]["model"], r["cell"]["steps"], len(r["cell"]["train_tasks"]))
            == (cell.model, cell.steps, len(cell.train_tasks))]
    like = [r for r in like if tuple(r["cell"]["train_tasks"]) == cell.train_tasks] or like
    like = [r for r in like if protocol_of(r["cell"]) == protocol_of(cell.to_dict())] or like
    like = [r for r in like if r["cell"]["demos"] == cell.demos] or like

    def observations(demos: int) -> float:  # of `demos` demos per train task, each one relevancy call
        return sum(demos * _steps(t, records) for t in cell.train_tasks)

    if like:
        train_s = median(collect_cpu_s(r) + r["train"]["cpu_s"]
                         + PRIOR_OBS_CPU_S[cell.model] * observations(cell.demos - r["cell"]["demos"]) for r in like)
    else:
        train_s = (PRIOR_TRAIN_CPU_S[cell.model] * cell.steps / 800 * len(cell.train_tasks)
                   + PRIOR_OBS_CPU_S[cell.model] * observations(cell.demos + cell.val_demos))
    return train_s + sum(_step_cpu_s(cell.model, t, records) * cell.episodes * _steps(t, records)
                         for t in cell.eval_tasks)


def budget_markdown(records: dict[str, dict]) -> list[str]:
    done = list(records.values())
    lines = ["", "## Budget plan", "",
             "CPU hours per table: measured (collect + train + evaluation CPU of the records) for the cells "
             "run, estimated for the rest (`report.estimate_cpu_s`: training as the median measured cell of the "
             "same model, steps and tasks, with the cell's CLIP and place crop where measured, of the same demos "
             "or else of other demos plus 1 s of relevancy per demo observation they lack, else the README's "
             "10-demo figures plus 1 s of relevancy per demo observation; evaluation as episodes x steps "
             "x CPU per step of the model on that task, measured where possible). A record's collect CPU is what "
             "its demos cost (their episodes' `collect_cpu_s`); a record of older demos counts only what its cell "
             "collected itself, none under `gem-lite benchmark`, which collects before the cells start (seconds "
             "per demo, small beside a cell). Hours on 2 cores = CPU hours / 2 (`--workers 2`). Cells shared by "
             f"tables count in each. A cell counts as run only with the default CLIP ({DEFAULT_BACKEND}) and place "
             f"crop ({TrainSpec.place_crop} cells); one measured with an earlier CLIP or crop is still shown in the "
             "tables, with both named, but is left to run.", "",
             "| table | cells | run | left | CPU h run | CPU h left (est.) | hours left on 2 cores |",
             "|---|---|---|---|---|---|---|"]
    for table in TABLES:
        cells = table_cells(table)
        run = [record_of(records, c, earlier=False) for c in cells]
        ran = sum(cell_cpu_s(r) for r in run if r) / 3600
        left = sum(estimate_cpu_s(c, done) for c, r in zip(cells, run) if r is None) / 3600
        n_run = sum(r is not None for r in run)
        lines.append(f"| {table} | {len(cells)} | {n_run} | {len(cells) - n_run} | {ran:.1f} | {left:.1f} | "
                     f"{left / 2:.1f} |")
    lines += ["", "By priority (the order `gem-lite benchmark` runs them; a cell counts once, at its best priority):", "",
              "| priority | what | cells | run | left | CPU h left (est.) | command for the rest |",
              "|---|---|---|---|---|---|---|"]
    seen: set[Cell] = set()
    for k, what in PRIORITIES.items():
        cells = [c for t in TABLES for c in table_cells(t, k) if c not in seen]
        cells = list(dict.fromkeys(cells))
        seen.update(cells)
        left = [c for c in cells if record_of(records, c, earlier=False) is None]
        tables, covered = [], set()
        for t in TABLES:  # the fewest commands: a shared cell is run by the first table that has it
            mine = {c for c in left if c in table_cells(t, k)}
            if mine - covered:
                tables.append(t)
                covered |= mine
        command = "; ".join(f"`gem-lite benchmark --table {t} --only-priority {k} --workers 2`" for t in tables) or "-"
        lines.append(f"| {k} | {what} | {len(cells)} | {len(cells) - len(left)} | {len(left)} | "
                     f"{sum(estimate_cpu_s(c, done) for c in left) / 3600:.1f} | {command} |")
    return lines


STUDY_COLORS = {"gem": "tab:orange", "transporter-lan": "tab:blue", "cliport": "tab:green"}


_NUDGE = 1.06  # x factor between the models' points on the log-x spatial panels


def spatial_figure(records: dict[str, dict], path: Path, config: StudyConfig | None = StudyConfig()) -> None:
    """Fig. 7's spatial panels: score against training poses (12 -> 1), per model, on the unseen
    poses (solid) and the seen ones (dashed), one panel per axis. config: as ``spatial_curve``. The
    models' points are drawn 6 % apart on x (``_NUDGE``): equal scores would hide each other."""
    from matplotlib.figure import Figure  # no pyplot: a notebook's backend is left alone

    curve = spatial_curve(records, config)
    fig = Figure(figsize=(8, 3))
    axes = fig.subplots(1, 2, sharey=True)
    for ax, axis in zip(axes, ("translations", "rotations")):
        for k, model in enumerate(STUDY_MODELS):
            mine = sorted((r for r in curve if r["model"] == model and r["axis"] == axis), key=lambda r: -r["poses"])
            for which, style in (("unseen", "-o"), ("seen", "--s")):
                points = [(r["poses"] * _NUDGE ** (k - 1), r[which]) for r in mine if r[which] is not None]
                if points:
                    ax.plot(*zip(*points), style, color=STUDY_COLORS[model], ms=4,
                            label=f"{MODEL_NAMES[model]}, {which} poses")
        ax.set_xscale("log", base=2)
        ax.set_xticks([12, 6, 3, 1], ["12", "6", "3", "1"])
        ax.set_xlim(14, 0.8)  # fewer training poses to the right, as in the paper
        ax.set_ylim(-3, 103)
        ax.set_xlabel("training poses (of 12)")
        ax.set_title(axis + ("" if curve else " (not run yet)"), fontsize=9)
    axes[0].set_ylabel("score (100 x mean reward)")
    drawn = [ax for ax in axes if ax.get_legend_handles_labels()[0]]
    if drawn:
        drawn[-1].legend(fontsize=6, loc="lower left")
    save_figure(fig, path)


def objects_figure(records: dict[str, dict], path: Path, config: StudyConfig | None = StudyConfig()) -> None:
    """Fig. 7's novel-object panel: score on the objects training never named against n_train.
    config: as ``object_curve``. The models are drawn 0.1 apart on x, so equal scores stay visible."""
    from matplotlib.figure import Figure

    curve = object_curve(records, config)
    fig = Figure(figsize=(4.5, 3))
    ax = fig.subplots()
    for k, model in enumerate(STUDY_MODELS):
        points = sorted(((r["objects"] + 0.1 * (k - 1), r["score"]) for r in curve if r["model"] == model),
                        reverse=True)
        if points:
            ax.plot(*zip(*points), "-o", color=STUDY_COLORS[model], ms=4, label=MODEL_NAMES[model])
    ax.set_xticks([12, 9, 6, 3])
    ax.set_xlim(12.5, 2.5)
    ax.set_ylim(-3, 103)
    ax.set_xlabel("training objects n_train (of 12)")
    ax.set_ylabel("score on the other objects")
    ax.set_title("novel objects" + ("" if curve else " (not run yet)"), fontsize=9)
    if curve:
        ax.legend(fontsize=7, loc="lower left")
    save_figure(fig, path)


def _cost_cells(row: dict) -> str:
    """A curve row's 'CLIP | CPU min | threads | load' cells."""
    return (f"{', '.join(row['clip'])} | {row['cpu_s'] / 60:.1f} | {', '.join(map(str, row['threads']))} | "
            f"{min(row['load']):.1f}-{max(row['load']):.1f}")


def study_markdown(records: dict[str, dict], multi: dict | None) -> list[str]:
    done = list(records.values())
    lines = ["", "## Generalisation studies (paper Sec. IV-C, Fig. 7)", "",
             "Run with `gem-lite benchmark --study spatial|objects|multi-table` (cells in "
             "`gem_lite/experiments/studies.py`). The paper's baseline there is OpenVLA, out of reach offline; "
             "the kit compares GEM with its Table I baselines.", "",
             f"Budget per cell (`StudyConfig`): {StudyConfig.steps} training steps with val selection; CPU min = "
             "collection + training + evaluation of the row's cells; threads = torch threads per cell; load = the "
             "1-min load averages at the cells' starts and ends.", "",
             "![spatial](study_spatial.png)", "", "| model | axis | training poses | seen poses | unseen poses | "
             "episodes (seen / unseen) | CLIP | CPU min | threads | load |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(spatial_curve(records), key=lambda r: (r["model"], r["axis"], -r["poses"])):
        lines.append(f"| {MODEL_NAMES[r['model']]} | {r['axis']} | {r['poses']} | {_fmt(r['seen'])} | "
                     f"{_fmt(r['unseen'])} | {r['episodes'][0]} / {r['episodes'][1]} | {_cost_cells(r)} |")
    lines += ["", "![objects](study_objects.png)", "", "| model | training objects | score on the others | episodes | "
              "CLIP | CPU min | threads | load |", "|---|---|---|---|---|---|---|---|"]
    for r in sorted(object_curve(records), key=lambda r: (r["model"], -r["objects"])):
        lines.append(f"| {MODEL_NAMES[r['model']]} | {r['objects']} | {_fmt(r['score'])} | {r['episodes']} | "
                     f"{_cost_cells(r)} |")
    lines += ["", "With 12 training objects there are no others: that row scores all 12, each seen in training "
              "(in new layouts and orders)."]
    if multi is None:
        lines += ["", "Multi-table: not run yet."]
    else:
        single = records.get(multi["cell"])  # the single-table cell it trained, named by the record
        clip = single["cell"]["backend"] if single else "not recorded"
        lines += ["", f"Multi-table ({multi['tables']} tables, trained on one, {multi['task']}; CLIP {clip}): score "
                  f"{multi['score']:.1f} over {len(multi['episodes'])} episodes (one table: "
                  f"{multi['single_table_score']:.1f}); {multi['right_table_steps']} of {multi['steps']} steps acted "
                  "on the table holding the named object. Two-table episodes: "
                  f"{multi['eval']['cpu_s'] / 60:.1f} CPU min ({multi['eval']['wall_s'] / 60:.1f} min wall), torch "
                  f"threads {multi['machine']['torch_threads']}, load {multi['machine']['load_average_start']:.1f} at "
                  f"the start, {multi['machine']['load_average_end']:.1f} at the end."]
    lines += ["", "| study | cells | run | left | CPU h left (est.) |", "|---|---|---|---|---|"]
    for study in ("spatial", "objects", "multi-table"):
        cells = study_cells(study)
        left = [c for c in cells if record_of(records, c, earlier=False) is None]
        lines.append(f"| {study} | {len(cells)} | {len(cells) - len(left)} | {len(left)} | "
                     f"{sum(estimate_cpu_s(c, done) for c in left) / 3600:.1f} |")
    return lines


def gem_multi_budget(records: dict[str, dict]) -> str:
    """Table I's note on GEM-multi's training budget, with its val curve where it was measured."""
    cell = multi_cell(10)
    n = len(cell.train_tasks)
    text = (f"GEM-multi trains one model on the {cell.demos} demos of each of {n} tasks, pooled, for {cell.steps} "
            f"steps, the budget of one single-task cell: about {round(cell.steps / n)} steps per task. The paper "
            f"does not give its multi-task budget; this one was kept on val seeds over {n} x {cell.steps} steps, "
            "a single-task cell's budget for each task (`benchmarks/choose_multi_budget.py`, records in "
            "`results/recipe/cells/`).")
    record = record_of(records, cell)
    if record is not None:
        curve = ", ".join(f"{c['score']:.1f} at {c['step']}" for c in record["train"]["selection"]["curve"])
        text += (f" Its 10-demo model's mean val score ({cell.select_episodes} val episodes per task, checkpoint "
                 f"selection): {curve}.")
    return text


def report_markdown(records: dict[str, dict], multi: dict | None = None) -> str:
    commits = sorted({r["commit"] for r in records.values()})
    lines = ["# Results: the paper's tables as measured by the kit", "",
             "Generated by `gem-lite benchmark --report` from the records in `cells/` (one JSON per cell, "
             "written by `gem-lite benchmark --table T`); do not edit by hand. Score = 100 x mean episode "
             "reward over the test episodes of each variant (seeds 10001, 10003, ...); 95 % interval: percentile "
             f"bootstrap over the per-episode rewards ({BOOTSTRAP} resamples, seed 0); diff = ours - paper. "
             "Tables III and V of the paper use 100 demos; ours are shown at 10 and at 100. CPU min = collection + "
             "training + evaluation of the row's cell (the variants of a cell share it; `runner.cell_cpu_s`); threads "
             "/ workers = torch threads of the cell's process / evaluation worker processes (one thread each); load = "
             "the 1-min load average at the cell's start / end, and its mean and highest while it ran (sampled every "
             f"{LOAD_EVERY_S:.0f} s) in records that have them. Work beside a cell inflates its CPU minutes.", "",
             f"{len(records)} cell records; kit commits: {', '.join(commits) or 'none'}."]
    lines += claims_markdown(records)
    for table in TABLES:
        lines += ["", f"## {TITLES[table]}", "", f"![{TITLES[table]}](table{table}.png)"]
        if table == 1:
            lines += ["", gem_multi_budget(records)]
        if table == 5:
            other = ", ".join(f"{v} view{'s' * (v > 1)} {s[0]:.1f} / {s[1]:.1f}" for (m, v), s in TABLE_V.items()
                              if m == "cliport" and v != 3)
            lines += ["", "The kit's CLIPort-style model reads dense CLIP features of the fused top-down image, "
                      "not per-camera relevancy, so only its three-view model exists (`gem_lite/experiments/cells.py`); "
                      f"the paper's CLIPort with fewer views (seen / unseen, 100 demos): {other}."]
        lines += table_markdown(table, records)
    lines += budget_markdown(records)
    lines += study_markdown(records, multi)
    return "\n".join(lines) + "\n"


def write_report(results_dir: str | Path) -> Path:
    """Regenerate README.md and the figures of ``results_dir`` from its records; returns the README."""
    results_dir = Path(results_dir)
    records = load_records(results_dir)
    for table in TABLES:
        figure(table, records, results_dir / f"table{table}.png")
    spatial_figure(records, results_dir / "study_spatial.png")
    objects_figure(records, results_dir / "study_objects.png")
    page = report_markdown(records, load_multi_table(results_dir))
    return atomic_write_bytes(results_dir / "README.md", page.encode())


__all__ = ["estimate_cpu_s", "load_records", "report_markdown", "sample_efficiency", "score_interval",
           "write_report"]
