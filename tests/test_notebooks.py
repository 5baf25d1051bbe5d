"""Conventions every notebook keeps: stripped outputs, kernelspec python3, one tagged parameters cell."""

import json
import re
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("[0-9][0-9]_*.ipynb"))


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 2


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_conventions(path):
    nb = json.loads(path.read_text())
    assert nb["metadata"]["kernelspec"]["name"] == "python3"
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert all(not c.get("outputs") and c.get("execution_count") is None for c in code), "outputs not stripped"
    tagged = [c for c in nb["cells"] if "parameters" in c.get("metadata", {}).get("tags", [])]
    assert len(tagged) == 1, "exactly one cell tagged 'parameters'"
    params = "".join(tagged[0]["source"])
    assert "HEADPOSE_CORPUS" in params, "the parameters cell reads the one path setting"
    assert any(line.strip().startswith("assert") or "assert " in line
               for c in code for line in "".join(c["source"]).splitlines()), "a notebook checks its claims"


def test_no_notebook_imports_the_experiment():
    """The notebooks teach from the library and read the committed results through `core.results`, never the
    paper-scale run itself (headpose_lib/experiment/)."""
    import ast
    bad = []
    for path in NOTEBOOKS:
        for c in json.loads(path.read_text())["cells"]:
            if c["cell_type"] != "code":
                continue
            src = "\n".join(line for line in "".join(c["source"]).splitlines() if not line.lstrip().startswith(("%", "!")))
            for node in ast.walk(ast.parse(src)):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                    [node.module or ""] + [f"{node.module}.{a.name}" for a in node.names] if isinstance(node, ast.ImportFrom) else []
                bad += [f"{path.name}: {n}" for n in names if n.startswith("headpose_lib.experiment")
                        or n == "headpose_lib.experiment"]
    assert not bad, "notebooks importing the experiment: " + ", ".join(bad)


def test_the_parameters_cells_read_the_ci_sizes():
    """The sizes that key the checkpoint cache are read from `core.sizes.CI`, not typed again, so the notebooks
    find each other's models."""
    from headpose_lib.core.sizes import CI
    fields = {f.upper() for f in vars(CI)} - {"N_ALTERNATIVES", "LOOKAHEAD"}  # these two do not key a model
    for path in NOTEBOOKS:
        cells = json.loads(path.read_text())["cells"]
        source = "".join(next(c for c in cells if "parameters" in c["metadata"].get("tags", []))["source"])
        for line in source.splitlines():
            name = line.split(":")[0].strip()
            if name in fields and "=" in line:
                value = line.split("=", 1)[1].split("#")[0].strip()
                assert value == f"CI.{name.lower()}", f"{path.name}: {name} = {value}, not CI.{name.lower()}"


PAPER_SIZES = {"N_STEPS": "n_steps", "SPAN_K": "span_k", "BLSTM_SPAN_K": "span_k", "TRAIN_HOP": "train_hop",
               "CAUSAL_HOP": "train_hop", "SEQUENCE_HOP": "train_hop",
               "N_HIDDEN": "n_hidden", "BLSTM_HIDDEN": "n_hidden", "N_LAYERS": "n_layers",
               "BATCH_SIZE": "batch_size", "MAX_EPOCHS": "max_epochs", "PATIENCE": "patience", "N_PRIOR": "n_prior",
               "N_MOTION_HIDDEN": "n_motion_hidden", "N_LATENT": "n_latent", "N_ENCODER_HIDDEN": "n_encoder_hidden",
               "BETA": "beta", "N_SAMPLES": "n_samples"}  # configs/paper.yaml's name: PaperConfig's field


def test_the_paper_config_declares_notebook_parameters_at_make_paper_s_sizes():
    import yaml

    from headpose_lib.experiment.paper_run import PaperConfig
    config = yaml.safe_load((NOTEBOOKS[0].parent.parent / "configs" / "paper.yaml").read_text())
    declared = set()
    for path in NOTEBOOKS:
        cells = json.loads(path.read_text())["cells"]
        source = "".join(next(c for c in cells if "parameters" in c["metadata"].get("tags", []))["source"])
        declared |= {line.split(":")[0] for line in source.splitlines() if ":" in line and line[:1].isupper()}
    assert set(config) <= declared, f"configs/paper.yaml sets names no notebook declares: {set(config) - declared}"
    sizes = PaperConfig()
    assert set(PAPER_SIZES) <= set(config)
    for name, field in PAPER_SIZES.items():
        assert config[name] == getattr(sizes, field), f"configs/paper.yaml {name}: {config[name]}, make paper's " \
                                                      f"{field} is {getattr(sizes, field)}"


# A decimal in a markdown cell: a measured number typed in, unless the paper prints it or core/ names it.
# Section, figure, table and equation numbers ("sections 4.1 (the BLSTM), 5 and 7.1", "Table 2") and versions
# ("2.13.0") are not quantities: they are blanked before the search (a remark in brackets between them is kept).
REFERENCE = re.compile(r"(?:\b[Ss]ections?|§|\b[Ff]ig(?:ure)?s?\.?|\b[Tt]ables?|\b[Ee]q(?:uation)?s?\.?)\s*")
REF_NUMBER = re.compile(r"\(?\d+(?:\.\d+)*\)?")
REF_NEXT = re.compile(r"(\s*\([^()]*\))?\s*(?:,\s*and|,|and|-|–|to)\s*(?=\(?\d)")
DECIMAL = re.compile(r"(?<![\w./])\d+\.\d+(?![\d]|\.\d)")


def without_references(text: str) -> str:
    """The text with the numbers of its section, figure, table and equation references blanked."""
    out, i = [], 0
    for m in REFERENCE.finditer(text):
        if m.start() < i:
            continue
        out.append(text[i:m.end()])
        i = m.end()
        while (n := REF_NUMBER.match(text, i)):
            out.append(" " * (n.end() - i))
            i = n.end()
            sep = REF_NEXT.match(text, i)
            if not sep:
                break
            out.append(text[i:sep.end()])  # the remark in brackets, if any, stays to be searched
            i = sep.end()
    return "".join(out) + text[i:]


def core_constants() -> set[float]:
    """The numbers core/ names: each module's numeric constants and the fields of its sizes (`sizes.CI`)."""
    import dataclasses
    import importlib
    import pkgutil

    import headpose_lib.core as core
    found: set[float] = set()
    for m in pkgutil.iter_modules(core.__path__):
        for name, value in vars(importlib.import_module(f"headpose_lib.core.{m.name}")).items():
            if name.startswith("_"):
                continue
            if dataclasses.is_dataclass(value) and not isinstance(value, type):
                value = [v for v in dataclasses.asdict(value).values()]
            for v in value if isinstance(value, list) else [value]:
                if isinstance(v, (int, float)) and not isinstance(v, bool):
                    found.add(abs(float(v)))
    return found


def unsourced_decimals(text: str, paper: set[float], constants: set[float]) -> list[str]:
    """The decimals of a markdown text that are neither the paper's nor a constant of core/ at their digits."""
    out = []
    for m in DECIMAL.finditer(without_references(text)):
        d, digits = float(m.group(0)), len(m.group(0).split(".")[1])
        in_paper = any(abs(d - p) < 1e-12 for p in paper)
        named = any(round(c * scale, digits) == d for c in constants for scale in (1, 1000))  # 1000: s quoted in ms
        if not (in_paper or named):
            out.append(m.group(0))
    return out


@pytest.fixture(scope="module")
def sources():
    from headpose_lib.core.published import paper_numbers
    return paper_numbers(), core_constants()


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_no_measured_number_is_typed_into_markdown(path, sources):
    """A measured number is printed by a cell; markdown quotes the paper's numbers and core/'s named constants."""
    bad = []
    for i, c in enumerate(json.loads(path.read_text())["cells"]):
        if c["cell_type"] == "markdown":
            for j, line in enumerate("".join(c["source"]).splitlines(), 1):
                bad += [f"cell {i} line {j}: {d} in {line.strip()[:90]!r}" for d in unsourced_decimals(line, *sources)]
    assert not bad, f"{path.name}: decimals in markdown that are neither the paper's nor core/'s:\n" + "\n".join(bad)


def test_the_decimal_check_catches_a_typed_number(sources):
    cell = ("At CI size the BLSTM reaches 0.66 of the floor (section 7.1, Table 2's 0.14 beside it), frames of "
            "2/59.94 s, 16.7 ms each, lr 0.001, with torch 2.13.0 and sections 4.1, 5 and 7.3; n = 129, 1.79x.")
    assert unsourced_decimals(cell, *sources) == ["0.66", "1.79"]
    remark = "sections 4.1 (the deep BLSTM, Figure 2), 5 (training, 0.44 here), 7 and 7.1; Tables 2-4"
    assert unsourced_decimals(remark, *sources) == ["0.44"]  # a number in a remark between references counts
    assert unsourced_decimals("a ratio of 0.15 here", *sources) == []  # Table 1's 0.15: the paper prints it
    assert unsourced_decimals("a ratio of 0.151 here", *sources) == ["0.151"]  # not at the paper's digits
