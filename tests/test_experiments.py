"""The benchmark harness: the tables' cells, a cell's record (skip, resume), parallel evaluation,
the local pool and submitit's local mode, and the results page (byte for byte from the records)."""
import copy
import json
import re
import shutil
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest
import torch

from gem_lite.training import episodes as episodes_module
from gem_lite.experiments import runner
from gem_lite.clip.backends import DEFAULT_BACKEND
from gem_lite.experiments.cells import Cell, multi_cell, record_of, table_cells, table_entries
from gem_lite.experiments.claims import claims_markdown
from gem_lite.training.episodes import run_episodes
from gem_lite.experiments.pool import run_local, run_submitit, submitit_executor
from gem_lite.experiments.report import (_step_cpu_s, estimate_cpu_s, load_records, report_markdown, sample_efficiency,
                                         score_interval, write_report)
from gem_lite.experiments.runner import finished_record, record_path, run_cell
from gem_lite.models import Ablation
from gem_lite.sim.tasks import TASKS
from gem_lite.training.agent import load_agent
from gem_lite.training.data import relevancy_config
from gem_lite.io import load_torch
from gem_lite.training.run import TrainSpec, pooled_val_scorer, val_scorer

CROP = TrainSpec.place_crop

REPO = Path(__file__).resolve().parents[1]
SEEN, UNSEEN = "put-block-in-bowl-seen-colors", "put-block-in-bowl-unseen-colors"
TINY = dict(demos=2, steps=10, episodes=2, val_demos=1)


def kit_variants() -> set[str]:
    return {f"{name}-{v}" if v else name for name, cls in TASKS.items() for v in (cls.variants or (None,)) if v != "full"}


# ----- the cells of each table ---------------------------------------------------------------------
def test_table_i_has_every_variant_for_every_model_and_demos():
    entries = table_entries(1)
    assert len(entries) == 3 * (3 * len(TASKS) + 1) == len(table_cells(1))  # 3 demos x (3 models x 9 tasks + multi)
    for demos in (10, 20, 100):
        for row in ("gem", "transporter-lan", "cliport", "gem-multi"):
            mine = [e for e in entries if e.demos == demos and e.row == row]
            assert {v for e in mine for v in e.cell.eval_tasks} == kit_variants(), (demos, row)
    multi = next(e.cell for e in entries if e.row == "gem-multi")
    assert len(multi.train_tasks) == len(TASKS) and {"packing-shapes", "align-rope"} < set(multi.train_tasks)
    assert (multi.steps, multi.select_every) == (800, 200)  # kept on val over 9 x 800 (choose_multi_budget.py)
    assert sum(t.endswith("-seen-colors") for t in multi.train_tasks) == len(TASKS) - 2
    # paper numbers: the 14 shared cases have one, the kit's mug task has none
    gem10 = {v: s for e in entries if e.row == "gem" and e.demos == 10 for v, s in e.paper.items()}
    assert sum(s is not None for s in gem10.values()) == 14
    assert gem10["pick-object-part-in-box-unseen-colors"] is None
    assert gem10["stack-block-pyramid-seq-unseen-colors"] == 59.3 and gem10["packing-shapes"] == 54.0
    tl100 = {v: s for e in entries if e.row == "transporter-lan" and e.demos == 100 for v, s in e.paper.items()}
    assert tl100["towers-of-hanoi-seq-seen-colors"] == 95.7


def test_tables_iii_and_v_and_the_priority_order():
    iii = table_entries(3)
    assert len(iii) == 13 and {e.demos for e in iii} == {10, 100}
    assert {e.row for e in iii} == {"none", "no-relevancy", "no-multiview-relevancy", "no-visual-relevancy",
                                    "no-steerable-kernel", "no-language-kernel", "no-steerable-pick-kernel"}
    kit = next(e for e in iii if e.row == "no-steerable-pick-kernel")  # the kit's own row: 10 demos, no paper score
    assert kit.demos == 10 and set(kit.paper.values()) == {None}
    steer = next(e for e in iii if e.row == "no-steerable-kernel")
    assert steer.paper == {"stack-block-pyramid-seq-seen-colors": 7.7, "stack-block-pyramid-seq-unseen-colors": 1.7}
    assert steer.paper_demos == 100
    v = table_entries(5)
    assert sorted((e.cell.model, e.cell.views) for e in v if e.demos == 10) == [("cliport", 3), ("gem", 1), ("gem", 2), ("gem", 3)]
    assert all(e.cell.eval_tasks == (SEEN, UNSEEN) for e in v)
    # tables share cells: Table III's full model at 10 demos is Table I's GEM cell
    full = next(e.cell for e in iii if e.row == "none" and e.demos == 10)
    assert full in [e.cell for e in table_entries(1)]
    # priority: GEM at 10 on every task first, then the baselines, then GEM-multi
    assert [c.model for c in table_cells(1, 1)] == ["gem"] * 9 and {c.demos for c in table_cells(1, 1)} == {10}
    assert {c.model for c in table_cells(1, 2)} == {"gem", "transporter-lan", "cliport"}
    assert len(table_cells(1, 2)) == 27 and len(table_cells(1, 3)) == 28
    assert table_cells(3, 1) == [full] and len(table_cells(3, 4)) == 7  # the full model, five ablations, the kit row
    with pytest.raises(ValueError, match="Tables 1, 3, 5"):
        table_entries(2)


def test_cell_names_are_unique_and_bad_cells_fail_clearly():
    cells = [c for t in (1, 3, 5) for c in table_cells(t)]
    assert len({c.name for c in set(cells)}) == len(set(cells))
    cell = Cell((SEEN,), (SEEN,), **TINY)
    assert replace(cell, episodes=3).name != cell.name  # any setting changes the record file
    v2 = replace(cell, backend="tiny-sim-v2")  # a new default CLIP must not reuse old records
    assert v2.name != cell.name and v2.train_name != cell.train_name and v2.spec().backend == "tiny-sim-v2"
    with pytest.raises(ValueError, match="views"):
        Cell((SEEN,), (SEEN,), "cliport", views=1)
    with pytest.raises(ValueError, match="unknown task"):
        Cell(("no-such-task",), (SEEN,))
    with pytest.raises(ValueError, match="unknown CLIP backend 'tiny-sim-v9'; valid names: tiny-sim, "):
        Cell((SEEN,), (SEEN,), backend="tiny-sim-v9")


def test_a_val_cell_shares_the_checkpoint_and_scores_val_seeds(tiny, monkeypatch):
    cell, record, root = tiny
    val = replace(cell, split="val", episodes=1)
    assert val.train_name == cell.train_name and val.name != cell.name and "_val_" in val.name
    assert replace(cell, lr=1e-3).train_name != cell.train_name  # a training setting: another model
    with pytest.raises(ValueError, match="split"):
        replace(cell, split="train")
    monkeypatch.setattr(runner, "prepare_data", lambda *a, **k: None)
    calls = []
    real = episodes_module._episode
    monkeypatch.setattr(episodes_module, "_episode", lambda job: calls.append(job) or real(job))
    monkeypatch.setattr(runner, "train", lambda spec, data, ckpt, config, progress, workers: _Finished(ckpt))  # no retraining
    scored = run_cell(val, root / "results", root / "data", 1, root / "work")
    assert calls == [(SEEN, 1, "val"), (UNSEEN, 1, "val")]
    assert scored["eval"]["split"] == "val" and scored["eval"]["seeds"] == [1]
    assert scored["train"]["earlier_parts"] == {"wall_s": 50.0, "cpu_s": 40.0}
    assert 40.0 <= scored["train"]["cpu_s"] < 45.0  # the earlier training counts, this part added nothing much
    assert finished_record(root / "results", cell) == record  # the test record is untouched


class _Finished:
    """What ``runner.run_cell`` reads of a trainer whose checkpoint already exists."""

    def __init__(self, ckpt):
        assert Path(ckpt).exists()
        self.step, self.history, self.selection = 10, [{"loss": 0.0}], {"curve": []}
        self.run = {"train_seeds": [0, 2]}
        self.earlier_elapsed = {"wall_s": 50.0, "cpu_s": 40.0}  # the training done before this part


def test_sample_efficiency_cells_at_10_demos_are_table_i_cells():
    from gem_lite.experiments.cells import sample_efficiency_cells

    cells = sample_efficiency_cells()
    table_i = set(e.cell for e in table_entries(1))
    assert {c for c in cells if c.demos == 10} <= table_i and len([c for c in cells if c.demos == 10]) == 3
    assert {c.episodes for c in cells if c.demos != 10} == {20} and not {c for c in cells if c.demos != 10} & table_i


# ----- the views option (Table V) --------------------------------------------------------------------
def test_views_choose_the_first_cameras_front_first(env):
    assert relevancy_config(Ablation(), 1).view_names == ("front",)
    assert relevancy_config(Ablation(), 2).view_names == ("front", "left")
    assert relevancy_config(Ablation(), 3).view_names is None  # all of them, the default config
    with pytest.raises(ValueError, match="views must be 1 to 3"):
        TrainSpec(views=4)
    with pytest.raises(ValueError, match="reads no per-view relevancy"):
        TrainSpec(ablation="no-multiview-relevancy", views=2)
    from gem_lite.cli import build_parser

    args = build_parser().parse_args(["train", "--task", SEEN, "--demos", "2", "--data", "d", "--out", "o", "--views", "1"])
    assert args.views == 1


# ----- one tiny cell, end to end ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A tiny GEM cell (2 demos, 10 steps, 2 test episodes per colour variant, 2 camera views) run once."""
    root = tmp_path_factory.mktemp("bench")
    cell = Cell((SEEN,), (SEEN, UNSEEN), "gem", views=2, **TINY)
    record = run_cell(cell, root / "results", root / "data", 1, root / "work")
    return cell, record, root


def test_a_cell_writes_one_complete_record(tiny, env):
    cell, record, root = tiny
    assert json.loads(record_path(root / "results", cell).read_text()) == record
    assert record["cell"]["train_tasks"] == [SEEN] and record["train"]["steps"] == 10
    assert record["train"]["train_seeds"] == [0, 2] and not record["train"]["resumed"]
    assert [(e["task"], e["seed"]) for e in record["episodes"]] == [(SEEN, 10001), (SEEN, 10003), (UNSEEN, 10001), (UNSEEN, 10003)]
    for task in (SEEN, UNSEEN):
        rewards = [e["reward"] for e in record["episodes"] if e["task"] == task]
        assert record["scores"][task] == pytest.approx(50 * sum(rewards))
    assert len(record["commit"]) >= 40 and record["machine"]["eval_workers"] == 1
    assert record["eval"]["cpu_s"] > 0 and record["train"]["wall_s"] > 0
    m = record["machine"]
    assert min(m["load_average_start"], m["load_average_end"]) >= 0 and m["load_average_max"] >= m["load_average_mean"]
    # this job collected the 2 train + 1 val demos itself: their stored costs sum to no more than it spent
    # (an episode's cost that ran on from the episode before would count that one twice and pass it)
    demos = [json.loads(p.read_text())["collect_cpu_s"] for split in ("train", "val")
             for p in sorted((root / "data" / f"{SEEN}-{split}").glob("0*.json"))]
    assert len(demos) == 3 and min(demos) > 0
    assert record["collect"]["demos_cpu_s"] == pytest.approx(sum(demos))
    assert sum(demos) <= record["collect"]["cpu_s"]
    # a corrupt episode among them is skipped, as training skips it, not read (it raised at the record)
    broken = root / "data-with-corrupt"
    shutil.copytree(root / "data", broken)
    (broken / f"{SEEN}-train" / "000001.json").write_text("{truncated")
    assert runner.demos_cpu_s(cell, broken) == pytest.approx(sum(demos))
    # the views option reached the checkpoint: the agent's relevancy reads the front and left views
    agent = load_agent(root / "work" / cell.train_name / "model.ckpt")
    obs, _ = env.reset(SEEN, 10001, "test")
    assert [v.camera.name for v in agent.extractor.patch_embeddings(obs).view_obs.views] == ["front", "left"]


def test_a_finished_cell_is_skipped_and_other_settings_are_not(tiny, monkeypatch):
    cell, record, root = tiny

    def no_training(*a, **k):
        raise AssertionError("a finished cell was trained again")

    def no_collection(*a, **k):
        raise AssertionError("demos were collected for a finished cell")

    monkeypatch.setattr(runner, "train", no_training)
    assert run_cell(cell, root / "results", root / "data", 1, root / "work") == record
    stale = tiny[2] / "stale"
    path = record_path(stale, cell)
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({**record, "cell": {**record["cell"], "steps": 11}}))
    assert finished_record(stale, cell) is None  # same file name, other settings: not finished
    with pytest.raises(AssertionError, match="trained again"):
        run_cell(cell, stale, root / "data", 1, root / "work")
    monkeypatch.setattr(runner, "collect", no_collection)  # the pool collects only for unfinished cells
    assert run_local([cell], root / "results", root / "no-data", work_dir=root / "work") == [record]
    with pytest.raises(AssertionError, match="demos were collected"):
        run_local([cell], stale, root / "no-data", work_dir=root / "work")


def test_an_interrupted_evaluation_resumes_where_it_stopped(tiny, monkeypatch, tmp_path):
    cell, record, root = tiny
    work = tmp_path / "work" / cell.name
    (tmp_path / "work" / cell.train_name).mkdir(parents=True)
    shutil.copy(root / "work" / cell.train_name / "model.ckpt", tmp_path / "work" / cell.train_name / "model.ckpt")
    # trained; evaluation not begun
    real, calls = episodes_module._episode, []

    def episode(job, stop_after=None):
        calls.append(job)
        if stop_after is not None and len(calls) > stop_after:
            raise KeyboardInterrupt
        return real(job)

    monkeypatch.setattr(episodes_module, "_episode", lambda job: episode(job, stop_after=2))
    with pytest.raises(KeyboardInterrupt):
        run_cell(cell, tmp_path / "results", root / "data", 1, tmp_path / "work")
    assert not record_path(tmp_path / "results", cell).exists()
    assert len(json.loads((work / "episodes.json").read_text())["episodes"]) == 2
    calls.clear()
    monkeypatch.setattr(episodes_module, "_episode", episode)
    resumed = run_cell(cell, tmp_path / "results", root / "data", 1, tmp_path / "work")
    assert calls == [(UNSEEN, 10001, "test"), (UNSEEN, 10003, "test")]  # only the episodes not done
    assert resumed["train"]["resumed"] and resumed["train"]["steps"] == 10
    assert [e["reward"] for e in resumed["episodes"]] == [e["reward"] for e in record["episodes"]]


def test_two_workers_give_the_same_episodes_as_one(tiny):
    cell, _, root = tiny
    ckpt = str(root / "work" / cell.train_name / "model.ckpt")
    jobs = [(SEEN, 10001), (SEEN, 10003), (UNSEEN, 10001), (UNSEEN, 10005)]
    one = sorted(run_episodes(ckpt, jobs, 1), key=lambda e: jobs.index((e["task"], e["seed"])))
    two = sorted(run_episodes(ckpt, jobs, 2), key=lambda e: jobs.index((e["task"], e["seed"])))
    assert [(e["task"], e["seed"]) for e in two] == jobs
    assert [(e["reward"], e["actions"]) for e in one] == [(e["reward"], e["actions"]) for e in two]
    assert one[0]["actions"] != one[1]["actions"]  # control: the actions say which episode it was


def test_a_script_that_starts_workers_unguarded_is_refused_before_any_work(tmp_path):
    # each worker imports the script as it starts: an unguarded call would run the whole job in every worker
    call = "run_local([], 'results', 'data', workers=2)"
    scripts = {"unguarded.py": f"{call}\nprint('ran')\n",
               "guarded.py": f"if __name__ == '__main__':\n    {call}\n    print('ran')\n"}
    runs = {}
    for name, body in scripts.items():
        (tmp_path / name).write_text(f"from gem_lite.experiments.pool import run_local\n{body}")
        runs[name] = subprocess.run([sys.executable, name], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert runs["guarded.py"].returncode == 0 and runs["guarded.py"].stdout == "ran\n"
    refused = runs["unguarded.py"]
    assert refused.returncode != 0 and "ran" not in refused.stdout
    assert "imports" in refused.stderr and "line 2" in refused.stderr and 'if __name__ == "__main__":' in refused.stderr


def noisy(policy, scale: float, seed: int = 0):
    """A copy of ``policy`` with Gaussian noise of ``scale`` x each weight tensor's spread."""
    policy = copy.deepcopy(policy)
    with torch.random.fork_rng(), torch.no_grad():
        torch.manual_seed(seed)
        for w in policy.parameters():
            w.add_(torch.randn_like(w) * scale * (w.std() if w.numel() > 1 else 1))
    return policy


def test_selection_on_two_workers_scores_what_one_process_does(tiny):
    cell, _, root = tiny
    ckpt = root / "work" / cell.train_name / "model.ckpt"
    agent = load_agent(ckpt)
    tasks = (SEEN, UNSEEN)
    serial = val_scorer(agent.extractor, tasks, 3, progress=False)
    pooled = pooled_val_scorer(load_torch(ckpt, "checkpoint", "")["run"], tasks, 3, workers=2)
    scores = []
    for policy in (agent.policy, noisy(agent.policy, 1.25), noisy(agent.policy, 1.5)):
        score, cpu_s = pooled(policy)
        assert score == serial(policy) and cpu_s > 0
        scores.append(score)
    # control: the weights reach the workers (the scores differ), and a partial score shows that both
    # sides played the same episodes (the tiny model scores 100 here, its noisy copies 67 and 28)
    assert len(set(scores)) > 1 and any(0 < s < 100 for s in scores)


def test_a_cell_on_two_workers_counts_their_selection_cpu_as_training(tiny, tmp_path, monkeypatch):
    cell = replace(tiny[0], eval_tasks=(SEEN,), select_every=5, select_episodes=2)
    monkeypatch.setattr(runner.time, "process_time", lambda: 0.0)  # this process's own CPU now reads 0
    record = run_cell(cell, tmp_path / "results", tiny[2] / "data", 2, tmp_path / "work")
    curve = record["train"]["selection"]["curve"]
    assert [c["step"] for c in curve] == [5, 10] and min(c["worker_cpu_s"] for c in curve) > 0
    assert record["train"]["cpu_s"] == pytest.approx(sum(c["worker_cpu_s"] for c in curve))
    assert record["eval"]["cpu_s"] > 0  # the test episodes' CPU, also counted in the workers


def test_cells_through_the_local_pool_and_submitit_local_mode(tiny, tmp_path):
    pytest.importorskip("submitit", reason="submitit is the optional [cluster] extra (pip install -e '.[cluster]')")
    data = tiny[2] / "data"
    cells = [Cell((SEEN,), (SEEN,), "transporter-lan", seed=s, **TINY) for s in (0, 1)]
    pooled = run_local(cells, tmp_path / "local", data, jobs=2, work_dir=tmp_path / "work-local")
    executor = submitit_executor(tmp_path / "submitit", cluster="local", timeout_min=20)
    submitted = run_submitit(cells, tmp_path / "cluster", data, executor, work_dir=tmp_path / "work-cluster")
    for engine, records in (("local", pooled), ("cluster", submitted)):
        assert [r["name"] for r in records] == [c.name for c in cells]
        assert all(record_path(tmp_path / engine, c).exists() for c in cells)
        # the demos were there: the job collected nothing, yet the record knows what they cost
        assert all(r["collect"]["demos_cpu_s"] == tiny[1]["collect"]["demos_cpu_s"] for r in records)
    # the same cells from scratch on both engines: the same training and the same rewards
    assert [[e["reward"] for e in r["episodes"]] for r in pooled] == [[e["reward"] for e in r["episodes"]] for r in submitted]
    assert [r["train"]["final_loss"] for r in pooled] == [r["train"]["final_loss"] for r in submitted]


def test_the_load_is_sampled_while_a_cell_runs(monkeypatch):
    readings = iter(range(100))
    monkeypatch.setattr(runner.os, "getloadavg", lambda: (float(next(readings)), 0.0, 0.0))
    with runner.sampled_load(every_s=0.01) as load:
        time.sleep(0.2)
    # start, at least a few samples in between (a sampler that never woke would leave [0, 1]), end
    assert len(load) >= 5 and load == [float(i) for i in range(len(load))]


# ----- the results page -------------------------------------------------------------------------------
def synthetic_records(results: Path, rewards: list[float], backend: str | None = None,
                      before_crop: bool = False) -> Cell:
    """A record of Table I's GEM put-block-in-bowl cell (the fields the page reads), written by hand;
    backend: made with another CLIP than the default; before_crop: from before the place crop was a
    cell setting (its cell has no place_crop)."""
    cell = table_cells(1, 1)[0]
    cell = replace(cell, backend=backend) if backend else cell
    settings = json.loads(json.dumps(cell.to_dict()))
    if before_crop:
        del settings["place_crop"]
    episodes = [{"task": t, "seed": 10001 + 2 * i, "reward": r, "steps": 2, "cpu_s": 3.0, "wall_s": 3.0}
                for t in cell.eval_tasks for i, r in enumerate(rewards)]
    record = {"name": cell.name, "cell": settings, "commit": "abc123",
              "collect": {"cpu_s": 60.0}, "train": {"cpu_s": 600.0}, "eval": {"cpu_s": 3.0 * len(episodes)},
              "machine": {"torch_threads": 2, "eval_workers": 2, "load_average_start": 0.5, "load_average_end": 1.9,
                          "load_average_mean": 1.24, "load_average_max": 2.0},
              "episodes": episodes, "scores": {t: 100.0 * sum(rewards) / len(rewards) for t in cell.eval_tasks}}
    path = record_path(results, cell).with_stem(cell.name + "_old") if before_crop else record_path(results, cell)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record))
    return cell


def test_the_page_puts_ours_next_to_the_paper_and_is_reproducible(tmp_path):
    synthetic_records(tmp_path, [1.0, 0.0, 1.0, 1.0])
    page = write_report(tmp_path)
    first = page.read_bytes(), (tmp_path / "table1.png").read_bytes()
    write_report(tmp_path)
    assert (page.read_bytes(), (tmp_path / "table1.png").read_bytes()) == first  # byte for byte
    text = page.read_text()
    row = next(line for line in text.splitlines() if line.startswith(f"| {SEEN} | GEM |"))
    cells = [c.strip() for c in row.split("|")[1:-1]]
    assert cells[2] == "75.0" and cells[4] == "4" and cells[5] == f"{DEFAULT_BACKEND}, crop {CROP}"
    assert cells[6] == "94.0" and cells[8] == "-19.0"
    assert cells[9:] == ["11", "2 / 2", "0.5 / 1.9 (mean 1.2, max 2.0)"]  # 660 + 24 CPU-s, the record's machine
    low, high = (float(x) for x in cells[3].split(" - "))
    assert 0 <= low < 75 < high <= 100
    assert "| 1 | 84 | 1 | 83 | 0.2 |" in text  # Table I: one cell run, 660 + 24 CPU seconds
    assert "`gem-lite benchmark --table 1 --only-priority 1 --workers 2`" in text
    assert f"| {SEEN} | GEM, 1 view | not run |" in text and f"| {SEEN} | GEM, 2 views | not run |" in text
    assert "for 800 steps, the budget of one single-task cell: about 89 steps per task." in text  # 800 / 9 tasks
    assert "mean val score" not in text  # GEM-multi not run: no curve
    synthetic_records(tmp_path, [1.0, 0.0, 1.0, 0.0])
    assert report_markdown({p.stem: json.loads(p.read_text()) for p in (tmp_path / "cells").glob("*.json")}) != text


def test_a_cell_measured_with_an_earlier_clip_stays_on_the_page_named_and_left_to_run(tmp_path):
    old = synthetic_records(tmp_path, [1.0, 0.0, 0.0, 0.0], backend="tiny-sim")
    records = load_records(tmp_path)
    cell = replace(old, backend=DEFAULT_BACKEND)
    assert record_of(records, cell)["cell"]["backend"] == "tiny-sim"
    assert record_of(records, cell, earlier=False) is None  # mutation control: exact settings only
    assert record_of(records, replace(cell, demos=20)) is None  # other settings than the CLIP: no record
    text = write_report(tmp_path).read_text()
    assert f"| {SEEN} | GEM | 25.0 |" in text and f"| 4 | tiny-sim, crop {CROP} | 94.0 |" in text
    assert "| 1 | 84 | 0 | 84 |" in text  # Table I: the old cell is still left to run with the default CLIP
    assert sample_efficiency(load_records(tmp_path))["gem-10"]["clip"] == "tiny-sim"  # notebook 06 names it
    synthetic_records(tmp_path, [1.0, 1.0, 1.0, 0.0])  # now with the default CLIP: that one is shown
    text = write_report(tmp_path).read_text()
    assert f"| {SEEN} | GEM | 75.0 |" in text and f"| 4 | {DEFAULT_BACKEND}, crop {CROP} | 94.0 |" in text
    assert "| 1 | 84 | 1 | 83 |" in text
    assert sample_efficiency(load_records(tmp_path))["gem-10"]["clip"] == DEFAULT_BACKEND


def test_a_record_from_before_the_place_crop_setting_is_named_crop_11_and_left_to_run(tmp_path):
    cell = synthetic_records(tmp_path, [1.0, 0.0, 0.0, 0.0], before_crop=True)
    records = load_records(tmp_path)
    assert "place_crop" not in record_of(records, cell)["cell"]
    assert record_of(records, cell, earlier=False) is None  # mutation control: exact settings only
    assert record_of(records, replace(cell, demos=20)) is None
    assert cell.name != replace(cell, place_crop=CROP + 2).name  # the crop is in the digest
    text = write_report(tmp_path).read_text()
    assert f"| {SEEN} | GEM | 25.0 |" in text and f"| 4 | {DEFAULT_BACKEND}, crop 11 | 94.0 |" in text
    assert "| 1 | 84 | 0 | 84 |" in text  # left to run with the current crop


def test_the_budget_prices_a_step_by_its_task():
    def record(model: str, task: str, cpu_per_step: float) -> dict:
        return {"cell": {"model": model}, "episodes": [{"task": task, "steps": 10, "cpu_s": 10 * cpu_per_step}]}
    piles, bowl = "separating-piles-seen-colors", SEEN
    records = [record("gem", bowl, 1.0), record("gem", piles, 3.0), record("cliport", bowl, 2.0)]
    assert _step_cpu_s("gem", piles, records) == 3.0  # measured on that task
    assert _step_cpu_s("cliport", bowl, records) == 2.0
    assert _step_cpu_s("cliport", piles, records) == 3.0  # cliport's 2.0 x GEM's piles / mean step (3 / 2)
    assert _step_cpu_s("cliport", "align-rope", records) == 2.0  # no model measured there: the mean step
    # an unmeasured model: the README's prior x the mean of GEM's (1 / 2) and cliport's (2 / 2) bowl ratios
    assert _step_cpu_s("transporter-lan", bowl, records) == pytest.approx(0.85 * 0.75)


def test_the_budget_prices_training_by_the_cells_crop():
    cell = next(c for c in table_cells(1, 1) if c.train_tasks == (SEEN,))
    def record(crop: int, train_cpu_s: float) -> dict:
        return {"cell": {**json.loads(json.dumps(cell.to_dict())), "place_crop": crop},
                "collect": {"cpu_s": 0.0}, "train": {"cpu_s": train_cpu_s}, "episodes": []}
    mine, other = record(CROP, 700.0), record(CROP - 10, 100.0)
    both = estimate_cpu_s(cell, [other, mine])
    assert both == estimate_cpu_s(cell, [mine])  # the other crop's training cost is left out
    assert both - estimate_cpu_s(cell, [other]) == pytest.approx(600.0)  # alone, it is still used
    # at 20 demos, measured only at 10: that training plus 1 s of relevancy per observation it lacks
    twenty = next(c for c in table_cells(1) if c.train_tasks == (SEEN,) and c.model == "gem" and c.demos == 20)
    assert estimate_cpu_s(twenty, [mine]) - estimate_cpu_s(cell, [mine]) == pytest.approx(10 * 3 * 1.0)  # 3-step task


def write_scores(results: Path, table: int, row: str, family: str, rewards: dict[str, float]) -> None:
    """A hand-written record of ``table``'s 10-demo entry ``row`` on ``family``: every test episode of
    variant v (two per variant) earns ``rewards[v]``; only the fields the claims read."""
    cell = next(e.cell for e in table_entries(table) if e.row == row and e.demos == 10
                and e.cell.train_tasks[0].startswith(family))
    record = {"name": cell.name, "cell": json.loads(json.dumps(cell.to_dict())),
              "scores": {v: 100.0 * rewards[v] for v in cell.eval_tasks}}
    path = record_path(results, cell)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record))


def claim(results: Path, start: str) -> str:
    return next(line for line in claims_markdown(load_records(results)) if line.startswith(start))


def test_the_claims_are_checked_on_the_measured_cells(tmp_path):
    bowl, pyramid = "put-block-in-bowl", "stack-block-pyramid-seq"
    assert claim(tmp_path, "- **GEM at least").endswith("0 of 0 measured; not measured: 14.")
    write_scores(tmp_path, 1, "gem", bowl, {SEEN: 1.0, UNSEEN: 0.8})  # paper's GEM: 94.0 / 87.7
    assert "1 of 2 measured (put-block-in-bowl seen 100.0 vs 94.0); not measured: 12." in claim(tmp_path, "- **GEM at")
    write_scores(tmp_path, 1, "transporter-lan", bowl, {SEEN: 0.5, UNSEEN: 0.3})
    write_scores(tmp_path, 1, "cliport", bowl, {SEEN: 0.5, UNSEEN: 0.9})  # beats GEM on unseen
    line = claim(tmp_path, "- **GEM above both")
    assert "does not hold on the 1 of 7 cases measured: put-block-in-bowl unseen 80.0 vs 30.0 / 90.0 (no)" in line
    assert "on 1 of the 2 variants where all three are measured (16 in all)" in claim(tmp_path, "- GEM above both")
    write_scores(tmp_path, 1, "cliport", bowl, {SEEN: 0.5, UNSEEN: 0.7})  # mutation control: now GEM leads
    assert "holds on the 1 of 7" in claim(tmp_path, "- **GEM above both")

    full, gone = f"{pyramid}-seen-colors", f"{pyramid}-unseen-colors"
    assert ": not measured. The kit's switch: neither module" in claim(tmp_path, "- Table III, no-relevancy")
    write_scores(tmp_path, 3, "none", pyramid, {full: 0.9, gone: 0.8})
    write_scores(tmp_path, 3, "no-relevancy", pyramid, {full: 0.85, gone: 0.3})  # unseen 30 < 40: collapsed
    assert ": holds (seen 90.0 -> 85.0, unseen 80.0 -> 30.0)" in claim(tmp_path, "- Table III, no-relevancy")
    write_scores(tmp_path, 3, "no-relevancy", pyramid, {full: 0.85, gone: 0.5})  # 50 >= 40: not collapsed
    assert ": does not hold" in claim(tmp_path, "- Table III, no-relevancy")
    write_scores(tmp_path, 3, "no-steerable-kernel", pyramid, {full: 0.1, gone: 0.5})  # seen only
    assert ": does not hold" in claim(tmp_path, "- Table III, no-steerable-kernel")
    assert "(`Ablation.no_steerable_kernel`)" in claim(tmp_path, "- Table III, no-steerable-kernel")
    write_scores(tmp_path, 3, "no-steerable-pick-kernel", pyramid, {full: 0.1, gone: 0.1})  # the kit's row...
    steer = claim(tmp_path, "- Table III, no-steerable-kernel")
    assert ": does not hold (seen 90.0 -> 10.0, unseen 80.0 -> 50.0)" in steer  # ...does not enter the claim

    write_scores(tmp_path, 5, "gem 1 views", bowl, {SEEN: 0.9, UNSEEN: 0.5})  # 3 views (Table I's cell): 100 / 80
    assert ": holds (3 -> 1: seen +10.0 lost, unseen +30.0 lost)" in claim(tmp_path, "- Table V, GEM with 1 view")
    write_scores(tmp_path, 5, "gem 1 views", bowl, {SEEN: 0.5, UNSEEN: 0.7})
    assert ": does not hold" in claim(tmp_path, "- Table V, GEM with 1 view")
    assert claim(tmp_path, "- Table V, GEM with 2 views").endswith("not measured.")


def test_score_interval_is_a_bootstrap_inside_the_reward_range():
    assert score_interval([1.0] * 5) == (100.0, 100.0, 100.0)
    score, low, high = score_interval([0.0, 1.0] * 25)
    assert score == 50.0 and 35 < low < 50 < high < 65  # ~ +- 1.96 x 50 / sqrt(50) = 13.9


def test_the_committed_page_is_what_the_committed_records_give(tmp_path):
    committed = REPO / "results"
    if not (committed / "README.md").exists():
        pytest.skip("no results/README.md committed yet")
    for records in ("cells", "studies"):  # the tables' records and the multi-table study's
        if (committed / records).exists():
            shutil.copytree(committed / records, tmp_path / records)
    assert write_report(tmp_path).read_bytes() == (committed / "README.md").read_bytes(), \
        "results/README.md is stale: regenerate it with gem-lite benchmark --report"
    # GEM-multi's val curve on the page, read back as numbers, is its record's
    multi = json.loads((tmp_path / "cells" / f"{multi_cell(10).name}.json").read_text())
    shown = re.search(r"checkpoint selection\): (.*?)\.\n", (committed / "README.md").read_text()).group(1)
    pairs = [tuple(map(float, point.split(" at "))) for point in shown.split(", ")]
    assert pairs == [(pytest.approx(c["score"], abs=0.05), c["step"]) for c in multi["train"]["selection"]["curve"]]
    assert "| -0.0 |" not in (committed / "README.md").read_text()  # no-steerable-kernel unseen: 1.67 vs 1.7


def test_the_command_lists_cells_and_refuses_a_missing_table(capsys):
    from gem_lite.cli import main

    assert main(["benchmark", "--table", "3", "--only-priority", "4", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "7 cells of Table 3" in out and "no-steerable-kernel" in out and "_d100_" not in out
    assert main(["benchmark"]) == 2
    assert "give --table 1, 3 or 5" in capsys.readouterr().err


def test_the_command_runs_a_table_with_another_clip_as_other_cells(capsys):
    from gem_lite.cli import main

    def names(*extra):
        assert main(["benchmark", "--table", "5", "--dry-run", *extra]) == 0
        return {line.split()[1] for line in capsys.readouterr().out.splitlines() if line.startswith("P")}

    default, other = names(), names("--backend", "tiny-sim-v2")
    assert len(default) == len(other) > 0 and not default & other  # the backend is in every cell's name
    assert main(["benchmark", "--study", "multi-table", "--backend", "tiny-sim-v2"]) == 2
    assert "--backend is not supported with --study multi-table" in capsys.readouterr().err
