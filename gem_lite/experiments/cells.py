"""The paper's tables as lists of independent cells: one cell = one model trained, then evaluated.

    table_entries(t)  every (row, demos, cell, paper scores) of Table t in {1, 3, 5}
    table_cells(t)    the distinct cells behind them, in priority order (the order to run them)

A ``Cell`` is the unit of work (collect, train, evaluate 50 test episodes per variant, one record;
``runner.run_cell``). Tables share cells: Table III's full model and Table V's three-view GEM at 10
demos are Table I's GEM cell on the same task, measured once.

Seen and unseen colours share their training distribution (``sim.colors.split_colors``: both
train on the seen colours), so one model trained on the ``-seen-colors`` demos is evaluated on
both variants, as in ``benchmarks/sample_efficiency.py``.

Priority when the budget is short (lower runs first): 1 GEM at 10 demos on every variant, 2 both
baselines at 10, 3 GEM-multi at 10, 4 Table III at 10, 5 Table V at 10, 6 everything at 20 demos,
7 everything at 100.

Deviation, Table V: the kit's CLIPort-style model reads dense CLIP features of the fused top-down
image, not per-camera relevancy, so the views option cannot reach it; its Table V row is the
three-view model only (the paper's 1 and 2 views are shown without ours).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

from ..config import ConfigBase
from ..errors import InputError
from ..relevancy.extractor import VIEW_ORDER
from ..sim.tasks import TASKS
from ..training.run import TrainSpec
from ..training.trainer import TrainConfig
from .paper import TABLE_I, TABLE_I_DEMOS, TABLE_III, TABLE_III_DEMOS, TABLE_V, TABLE_V_DEMOS

TABLES = (1, 3, 5)
MODEL_NAMES = {"gem": "GEM", "gem-multi": "GEM-multi", "transporter-lan": "Transporter-Lan", "cliport": "CLIPort-style"}
PYRAMID = "stack-block-pyramid-seq"
BOWL = "put-block-in-bowl"


@dataclass(frozen=True)
class Cell(ConfigBase):
    """One job. train_tasks: one task (or every task: GEM-multi); eval_tasks: the variants scored,
    ``episodes`` seeds of ``split`` each (test for the tables; val to choose a setting,
    ``benchmarks/choose_recipe.py``). model: ``training.policies.POLICIES``; ablation, views: see
    ``training.run.TrainSpec``; steps, seed, lr: ``TrainConfig``; val_demos: validation demos per task.
    backend: the CLIP behind the relevancy maps (``clip.backends``); place_crop: every model's place
    kernel size in feature cells (``TrainSpec``). Both are in the name's digest, so a new default
    never reuses a record measured with the old one (``record_of`` still shows it, named).

    Every cell trains with checkpoint selection on val episodes in the simulator (``TrainConfig``'s
    select_every / select_episodes: 10 val episodes every 200 steps, about 90 CPU-s per 800-step run)."""

    train_tasks: tuple[str, ...]
    eval_tasks: tuple[str, ...]
    model: str = "gem"
    demos: int = 10
    ablation: str = "none"
    views: int = len(VIEW_ORDER)
    steps: int = TrainConfig.steps
    seed: int = 0
    episodes: int = 50
    val_demos: int = 4
    lr: float = TrainConfig.lr
    select_every: int = 200
    select_episodes: int = 10
    split: str = "test"
    backend: str = TrainSpec.backend
    place_crop: int = TrainSpec.place_crop

    def __post_init__(self):
        self.spec()  # unknown task, model, ablation or views raise here, naming the fix
        self.train_config()  # so do bad steps, lr or selection settings
        if not self.eval_tasks or self.episodes < 1:
            raise InputError(f"a cell needs eval tasks and episodes >= 1; got {self.eval_tasks}, "
                             f"episodes={self.episodes}")
        if self.split not in EVAL_SPLITS:
            raise InputError(f"a cell evaluates on {' or '.join(EVAL_SPLITS)} seeds, got split={self.split!r}")

    @property
    def row(self) -> str:
        """'gem-multi' for one model on several tasks, else the model name."""
        return "gem-multi" if len(self.train_tasks) > 1 else self.model

    @property
    def name(self) -> str:
        """File-safe id: the main settings, then a digest of all of them (so cells that differ in
        any setting never share a record), e.g. 'gem_put-block-in-bowl-seen-colors_d10_3f2a9c01'."""
        train = f"multi{len(self.train_tasks)}" if len(self.train_tasks) > 1 else self.train_tasks[0]
        parts = [self.model, train, f"d{self.demos}"]
        parts += [self.ablation] if self.ablation != "none" else []
        parts += [f"v{self.views}"] if self.views != len(VIEW_ORDER) else []
        parts += [self.split] if self.split != "test" else []
        return "_".join(parts + [_digest(self.to_dict())])

    @property
    def train_name(self) -> str:
        """The id of the trained model alone: cells that differ only in how they are evaluated
        (eval_tasks, episodes, split) share it, and so share one checkpoint."""
        settings = {k: v for k, v in self.to_dict().items() if k not in EVAL_FIELDS}
        return f"{self.model}_{_digest(settings)}"

    def spec(self) -> TrainSpec:
        return TrainSpec(self.train_tasks, self.demos, self.model, self.ablation, n_val=self.val_demos,
                         views=self.views, backend=self.backend, place_crop=self.place_crop)

    def train_config(self) -> TrainConfig:
        return TrainConfig(steps=self.steps, seed=self.seed, lr=self.lr, select_every=self.select_every,
                           select_episodes=self.select_episodes)


EVAL_SPLITS = ("test", "val")
EVAL_FIELDS = ("eval_tasks", "episodes", "split")


PROTOCOL = {"backend": "tiny-sim", "place_crop": 11}
"""The settings that change with the kit's defaults, each with the value a record from before it
was a cell setting had: the CLIP behind the relevancy maps (every committed record names it), and
the place crop (11 cells until the crop grew and the oracle began to carry round objects
unturned, ``sim.oracle``)."""


def protocol_of(cell: dict) -> dict:
    """The ``PROTOCOL`` settings of a record's cell (``record["cell"]``), older records included."""
    return {k: cell.get(k, v) for k, v in PROTOCOL.items()}


def measured_with(record: dict) -> str:
    """How the page names a record's protocol, e.g. 'tiny-sim-v3, crop 21'."""
    p = protocol_of(record["cell"])
    return f"{p['backend']}, crop {p['place_crop']}"


def record_of(records: dict[str, dict], cell: Cell, earlier: bool = True) -> dict | None:
    """The cell's record (``records``: cell name -> record): the one made with exactly these
    settings; when there is none and ``earlier``, one made with the same settings but another
    ``PROTOCOL`` (a record from before a default changed; ``measured_with`` names it), so the
    results page keeps showing what was measured. None: not run."""
    mine = json.loads(json.dumps(cell.to_dict()))
    record = records.get(cell.name)
    if record is not None and record["cell"] == mine:
        return record
    if earlier:
        same = {k: v for k, v in mine.items() if k not in PROTOCOL}
        for r in records.values():  # sorted by name: the same record every time
            if {k: v for k, v in r["cell"].items() if k not in PROTOCOL} == same:
                return r
    return None


def _digest(settings: dict) -> str:
    return hashlib.sha1(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:8]


@dataclass(frozen=True)
class Entry:
    """One row x demos of a paper table: the cell that measures it and the paper's score per
    eval variant (None where the paper has none). paper_demos: the demos behind the paper's score
    (Tables III and V report 100 demos only)."""

    table: int
    row: str
    demos: int
    cell: Cell
    paper: dict[str, float | None]
    paper_demos: int
    priority: int


def task_variants() -> dict[str, tuple[str, tuple[str, ...]]]:
    """Task family -> (the task to train on, the variants to evaluate): seen and unseen colours
    where the task has colour variants (trained on seen), else the task itself."""
    out = {}
    for family, cls in TASKS.items():
        if cls.variants:
            out[family] = (f"{family}-seen-colors", (f"{family}-seen-colors", f"{family}-unseen-colors"))
        else:
            out[family] = (family, (family,))
    return out


def _priority(table: int, row: str, demos: int) -> int:
    if demos != 10:
        return 6 if demos == 20 else 7
    if table == 1:
        return {"gem": 1, "transporter-lan": 2, "cliport": 2, "gem-multi": 3}[row]
    return 4 if table == 3 else 5


def multi_cell(demos: int, steps: int = TrainConfig.steps, split: str = "test", episodes: int = 50) -> Cell:
    """GEM-multi at ``demos``: one model on every task's demos, scored on every variant, trained for
    ``steps`` in all with the kept checkpoint chosen on val at every quarter of them.

    Table I's budget is one single-task cell's 800 steps, kept on val seeds over a single-task cell's
    steps for each task (9 x 800 = 7200; ``benchmarks/choose_multi_budget.py``, record
    ``results/recipe/cells/gem_multi9_d10_val_1a69e099.json``). The selection score (mean over the 9
    tasks of 10 val episodes each) peaked at the 7200-step run's first check, 43.1 at step 1800 (then
    41.5, 43.0, 39.2), below the 800-step run's 48.8 at step 800, while its val loss rose: with 10
    demos per task, the longer run overfits."""
    variants = task_variants()
    return Cell(tuple(train for train, _ in variants.values()),
                tuple(v for _, evals in variants.values() for v in evals), demos=demos, steps=steps,
                select_every=steps // 4, split=split, episodes=episodes)


def _table_i() -> list[Entry]:
    variants = task_variants()
    entries = []
    for i, demos in enumerate(TABLE_I_DEMOS):
        for model in ("gem", "transporter-lan", "cliport"):
            for train, evals in variants.values():
                cell = Cell((train,), evals, model, demos)
                paper = {v: TABLE_I[(v, model)][i] if (v, model) in TABLE_I else None for v in evals}
                entries.append(Entry(1, model, demos, cell, paper, demos, _priority(1, model, demos)))
        cell = multi_cell(demos)
        paper = {v: TABLE_I[(v, "gem-multi")][i] if (v, "gem-multi") in TABLE_I else None for v in cell.eval_tasks}
        entries.append(Entry(1, "gem-multi", demos, cell, paper, demos, _priority(1, "gem-multi", demos)))
    return entries


KIT_ABLATIONS = ("no-steerable-pick-kernel",)
"""Table III rows of the kit alone (``models.Ablation``), at 10 demos, after the paper's rows."""


def _table_iii() -> list[Entry]:
    train, evals = task_variants()[PYRAMID]
    kit = {ablation: (None, None) for ablation in KIT_ABLATIONS}
    return [Entry(3, ablation, demos, Cell((train,), evals, "gem", demos, ablation), dict(zip(evals, scores)),
                  TABLE_III_DEMOS, _priority(3, ablation, demos))
            for demos in (10, TABLE_III_DEMOS)
            for ablation, scores in (TABLE_III | kit if demos == 10 else TABLE_III).items()]


def _table_v() -> list[Entry]:
    train, evals = task_variants()[BOWL]
    entries = []
    for demos in (10, TABLE_V_DEMOS):
        for (model, views), scores in TABLE_V.items():
            if model != "gem" and views != len(VIEW_ORDER):
                continue  # see the module docstring: the kit's CLIPort-style reads no per-view relevancy
            cell = Cell((train,), evals, model, demos, views=views)
            entries.append(Entry(5, f"{model} {views} views", demos, cell, dict(zip(evals, scores)), TABLE_V_DEMOS,
                                 _priority(5, model, demos)))
    return entries


def sample_efficiency_cells(models: tuple[str, ...] = ("gem", "transporter-lan", "cliport"),
                            demos: tuple[int, ...] = (1, 5, 10)) -> list[Cell]:
    """put-block-in-bowl at each number of demos (``benchmarks/sample_efficiency.py``): 50 test
    episodes per variant at 10 demos (Table I's own cells), 20 at 1 and 5 (ours; not in the paper)."""
    train, evals = task_variants()[BOWL]
    return [Cell((train,), evals, model, n, episodes=50 if n == 10 else 20) for n in demos for model in models]


def table_entries(table: int) -> list[Entry]:
    """Every entry of paper Table ``table`` (1, 3 or 5), in the paper's row order per demos."""
    builders = {1: _table_i, 3: _table_iii, 5: _table_v}
    if table not in builders:
        raise InputError(f"unknown table {table}; the benchmark reproduces Tables {', '.join(map(str, TABLES))}")
    return builders[table]()


def priorities() -> dict[Cell, int]:
    """Every cell of every table -> its best (lowest) priority anywhere (tables share cells)."""
    best: dict[Cell, int] = {}
    for t in TABLES:
        for e in table_entries(t):
            best[e.cell] = min(best.get(e.cell, e.priority), e.priority)
    return best


def table_cells(table: int, max_priority: int | None = None) -> list[Cell]:
    """The distinct cells of ``table`` by priority (then table order); ``max_priority``: only those
    with priority <= it."""
    best = priorities()
    cells = list(dict.fromkeys(e.cell for e in table_entries(table)))
    cells = [c for c in cells if max_priority is None or best[c] <= max_priority]
    return sorted(cells, key=lambda c: best[c])


__all__ = ["Cell", "Entry", "MODEL_NAMES", "TABLES", "multi_cell", "priorities", "record_of", "sample_efficiency_cells",
           "table_cells", "table_entries", "task_variants"]
