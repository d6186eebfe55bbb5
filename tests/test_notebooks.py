"""The notebooks: their house rules, checked on the committed files, and each one executed (below).

Every ``notebooks/NN_name.ipynb`` must be committed without outputs or execution counts, use the
``python3`` kernel, read fast mode in exactly one settings cell (its first code cell, calling
``gem_lite.config.fast_mode()``), and end with a self-check code cell that asserts something.
Each rule has a mutation control: a notebook broken in that one way must be reported.
"""
from __future__ import annotations

import ast
import copy
import json
import re
from pathlib import Path

import pytest

NOTEBOOK_DIR = Path(__file__).resolve().parent.parent / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
NAME = re.compile(r"^(\d{2})_[a-z0-9_]+\.ipynb$")
READS_FAST_MODE = re.compile(r"\bfast_mode\(\)")


def _source(cell: dict) -> str:
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else src


def _has_assert(code: str) -> bool:
    try:
        tree = ast.parse(code)
    except SyntaxError:  # IPython magics: fall back to a line test
        return any(line.lstrip().startswith("assert ") for line in code.splitlines())
    return any(isinstance(node, ast.Assert) for node in ast.walk(tree))


def problems(nb: dict) -> list[str]:
    """Every house-rule violation of one parsed notebook (empty when it complies)."""
    out = []
    kernel = nb.get("metadata", {}).get("kernelspec", {}).get("name")
    if kernel != "python3":
        out.append(f"kernel is {kernel!r}, not 'python3' (a clean clone only knows python3)")
    if "widgets" in nb.get("metadata", {}):
        out.append("metadata holds saved widget state (an output): clear it before committing")
    code = [c for c in nb.get("cells", []) if c.get("cell_type") == "code"]
    for i, cell in enumerate(code):
        if cell.get("outputs"):
            out.append(f"code cell {i} has outputs: commit notebooks without outputs")
        if cell.get("execution_count") is not None:
            out.append(f"code cell {i} has execution count {cell['execution_count']}: clear it")
    if not code:
        return out + ["no code cells"]
    readers = [i for i, c in enumerate(code) if READS_FAST_MODE.search(_source(c))]
    if readers != [0]:
        out.append(f"fast mode must be read by exactly one settings cell, the first code cell "
                   f"(gem_lite.config.fast_mode()); cells reading it: {readers}")
    if len(code) < 2 or not _has_assert(_source(code[-1])):
        out.append("the last code cell must be a self-check with at least one assert")
    return out


def load(path: Path) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))


def test_the_sequence_exists_and_is_numbered():
    assert NOTEBOOKS, f"no notebooks in {NOTEBOOK_DIR}"
    numbers = []
    for path in NOTEBOOKS:
        match = NAME.match(path.name)
        assert match, f"{path.name}: name notebooks NN_lower_case.ipynb"
        numbers.append(int(match.group(1)))
    assert numbers == list(range(1, len(numbers) + 1)), f"gaps or repeats in the numbering: {numbers}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_follows_the_house_rules(path):
    assert problems(load(path)) == []


def test_readme_lists_every_notebook():
    readme = (NOTEBOOK_DIR / "README.md").read_text(encoding="utf-8")
    missing = [p.name for p in NOTEBOOKS if p.name not in readme]
    assert not missing, f"notebooks/README.md does not mention {missing}"


# ---- mutation controls: each broken copy must be reported -------------------------------------------
@pytest.fixture
def good() -> dict:
    nb = load(NOTEBOOKS[0])
    assert problems(nb) == []
    return nb


def _code(nb: dict) -> list[dict]:
    return [c for c in nb["cells"] if c["cell_type"] == "code"]


def _break_outputs(nb):
    _code(nb)[1]["outputs"] = [{"output_type": "stream", "name": "stdout", "text": ["hello\n"]}]


def _break_count(nb):
    _code(nb)[0]["execution_count"] = 3


def _break_kernel(nb):
    nb["metadata"]["kernelspec"]["name"] = "gem-lite-venv"


def _break_widgets(nb):
    nb["metadata"]["widgets"] = {"application/vnd.jupyter.widget-state+json": {"state": {}}}


def _break_settings(nb):
    first = _code(nb)[0]
    first["source"] = _source(first).replace("fast_mode()", "True")


def _break_second_settings(nb):
    _code(nb)[2]["source"] = "from gem_lite.config import fast_mode\nFAST = fast_mode()\n"


def _break_self_check(nb):
    last = _code(nb)[-1]
    last["source"] = "\n".join(line for line in _source(last).splitlines() if "assert" not in line)


MUTATIONS = [_break_outputs, _break_count, _break_kernel, _break_widgets, _break_settings, _break_second_settings,
             _break_self_check]


@pytest.mark.parametrize("mutate", MUTATIONS, ids=lambda f: f.__name__)
def test_checker_rejects_a_broken_notebook(good, mutate):
    broken = copy.deepcopy(good)
    mutate(broken)
    assert problems(broken), f"{mutate.__name__} was not detected"


def test_assert_detection_ignores_comments_and_strings():
    assert not _has_assert("# assert x\nprint('assert nothing')\n")
    assert _has_assert("x = 1\nassert x == 1, 'one'\n")


# ---- executed notebooks: every figure is an image ---------------------------------------------------
# The test command runs each notebook here (not through nbmake) so that the executed cells can be
# read: nbmake reports errors only, and a figure drawn without pyplot shows as a bare
# "<Figure size 630x440 with 3 Axes>" repr, which is no error.
DRAWS = re.compile(r"\b(?:plot_\w+|\w+_figure|show_map|plt\.\w+)\(")
"""A code cell whose source calls a figure function (viz.figures names them plot_* / *_figure)."""
BARE_REPR = re.compile(r"^<(?:matplotlib\.figure\.)?Figure size [\d.]+x[\d.]+ with \d+ Axes>$")
CELL_TIMEOUT_S = 180  # per cell: a hung cell fails the run instead of stalling CI


def execute(nb: dict, cwd: Path = NOTEBOOK_DIR) -> dict:
    """Run every cell of a notebook (kernel python3, cwd ``notebooks/``) and return it with outputs."""
    import nbformat
    from nbclient import NotebookClient

    node = nbformat.reads(json.dumps(nb), as_version=4)  # joins list-of-lines sources as nbclient expects
    NotebookClient(node, timeout=CELL_TIMEOUT_S, kernel_name="python3",
                   resources={"metadata": {"path": str(cwd)}}).execute()
    return node


def figure_problems(executed: dict) -> list[str]:
    """Cells of an executed notebook whose figure did not become an ``image/png`` output."""
    out = []
    for i, cell in enumerate(c for c in executed["cells"] if c["cell_type"] == "code"):
        outputs = cell.get("outputs", [])
        bare = [o["data"]["text/plain"] for o in outputs if "image/png" not in o.get("data", {"image/png": 0})
                and BARE_REPR.match(o["data"].get("text/plain", "").strip())]
        if bare:
            out.append(f"code cell {i} shows {bare[0]!r} instead of the figure")
        if DRAWS.search(_source(cell)) and not any("image/png" in o.get("data", {}) for o in outputs):
            out.append(f"code cell {i} draws a figure but has no image/png output")
    return out


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs_and_shows_every_figure(path):
    assert figure_problems(execute(load(path))) == []


def _tiny_notebook(*cells: str) -> dict:
    import nbformat

    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in cells])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    return nb


def test_figure_check_catches_an_undisplayed_figure(tmp_path):
    """Mutation control: a Figure built without pyplot shows as its repr and must be reported, as
    must a figure cell with no image; the same figure once the kit's figure module is imported must not."""
    drawn_bare = ("from matplotlib.figure import Figure\n"
                  "def bare_figure():\n    fig = Figure(); fig.add_subplot().plot([0, 1]); return fig\n"
                  "bare_figure()")
    executed = execute(_tiny_notebook(drawn_bare), cwd=tmp_path)
    assert figure_problems(executed), "a bare Figure repr was not reported"
    silent = execute(_tiny_notebook("from matplotlib.figure import Figure\nfig = Figure()\n"
                                    "def quiet_figure(): return fig\n_ = quiet_figure()"), cwd=tmp_path)
    assert figure_problems(silent), "a figure cell without image output was not reported"
    shown = execute(_tiny_notebook("import gem_lite.viz.figures\n" + drawn_bare), cwd=tmp_path)
    assert figure_problems(shown) == [], "a figure of the kit's figure module did not display"
