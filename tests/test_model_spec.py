"""docs/model.md is the specification: its worked example is recomputed with
semloc.core from the map, events and numbers printed on the page, its
parameter tables match the code's defaults, and every section cited anywhere
in the repository exists."""
import json
import os
import re

import numpy as np
import pytest
import yaml

from semloc.core import Params, SemanticLocalizer, parse_event, parse_map, run_figures, step_record
from semloc.core.model import fuse, guc, wrap_angle
from semloc.core.scene import cooccurrence, object_likelihood, reclassify
from semloc.pipeline.segment import PipelineConfig

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SPEC = os.path.join(ROOT, "docs", "model.md")
CITING_DIRS = ("src", "tests", "docs", "msg", "launch", "nodes", "scripts", "benchmarks", "srv")
TEXT_SUFFIXES = (".py", ".md", ".msg", ".srv", ".launch", ".xml", ".sh", ".txt", ".yaml", ".yml", ".cfg", "")


@pytest.fixture(scope="module")
def spec() -> str:
    with open(SPEC, encoding="utf-8") as fh:
        return fh.read()


def sections(text: str) -> list[int]:
    return [int(n) for n in re.findall(r"^## §(\d+)\.", text, flags=re.M)]


def part(text: str, heading: str) -> str:
    """The text of the ``## heading...`` part up to the next ``## ``."""
    start = text.index("\n## " + heading)
    end = text.find("\n## ", start + 1)
    return text[start:] if end < 0 else text[start:end]


def fenced(text: str, lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", text, flags=re.S)


# --------------------------------------------------------------- the worked example
def printed_numbers(appendix: str) -> dict:
    """{(prefix, label): [tokens]} from the ```text blocks of the appendix."""
    out = {}
    for block in fenced(appendix, "text"):
        for line in block.splitlines():
            if not line.strip():
                continue
            m = re.match(r"^(step \d+|map|run|scene)\s+(.+?)\s*=\s*(\S.*)$", line)
            assert m, f"docs/model.md Appendix A: cannot read the line {line!r}"
            key = (m.group(1), m.group(2))
            assert key not in out, f"docs/model.md Appendix A: {key} printed twice"
            out[key] = m.group(3).split()
    return out


def beta_of(tr, j: int, i: int) -> float:
    """β_ji of the stored move j → i (NaN when the edge has none)."""
    lo, hi = tr.AT.indptr[i], tr.AT.indptr[i + 1]
    k = lo + int(np.flatnonzero(tr.AT.indices[lo:hi] == j)[0])
    return float(tr.beta[k])


def computed_numbers(appendix: str) -> dict:
    ymls = [yaml.safe_load(b) for b in fenced(appendix, "yaml")]
    (scene_in,) = [y for y in ymls if "counts" in y]
    (map_doc,) = [y for y in ymls if "semloc_map" in y]
    (events_block,) = fenced(appendix, "json")
    world = parse_map(map_doc, source="docs/model.md Appendix A")
    prm = world.params
    got: dict = {}

    # §7 on its own inputs
    counts = np.array(scene_in["counts"], dtype=float)
    assert counts.shape == (world.C, world.K)
    Cm = cooccurrence(counts)
    for k, name in enumerate(world.scenes):
        got[("scene", f"Cm[{name}]")] = Cm[:, k]
    P0 = np.array(scene_in["p0"], dtype=float)
    obs = [(world.object_index[d["class"]], float(d["p"])) for d in scene_in["detections"]]
    L = np.prod([object_likelihood(Cm, c, p) for c, p in obs], axis=0)
    got[("scene", "L")] = L
    got[("scene", "P(O)")] = [float((L * P0).sum())]
    got[("scene", "P(ξ | O)")] = reclassify(P0, Cm, obs)

    # §2–§10 on the map and the events
    loc = SemanticLocalizer(world)
    A = loc.tr.dense()
    for j in range(world.N):
        got[("map", f"a_{j}·")] = A[j]
    events = [parse_event(json.loads(line), world) for line in events_block.splitlines() if line.strip()]
    records = []
    for t, ev in enumerate(events, start=1):
        s = f"step {t}"
        delta = None
        if ev.heading is not None and loc.prev_heading is not None:
            delta = float(wrap_angle(ev.heading - loc.prev_heading))
        got[(s, "Δθ")] = ["none"] if delta is None else [delta]
        pred = loc.predict(delta).copy()
        got[(s, "prediction")] = pred
        lik = loc.likelihood(ev.detections)
        if delta is not None:
            got[(s, "GUC stay")] = [float(guc(delta, 0.0, prm.kappa, prm.eps_guc))]
            for j, i in ((0, 1), (1, 0), (1, 2)):
                got[(s, f"GUC {j}→{i}")] = [float(guc(delta, beta_of(loc.tr, j, i), prm.kappa, prm.eps_guc))]
        if lik is not None:
            got[(s, "P(b | s)")] = lik
            got[(s, "unnormalized")] = pred * lik
            got[(s, "Z")] = [float((pred * lik).sum())]
        res = loc.step(ev.detections, ev.heading, ev.scene)
        got[(s, "P(s)")] = res.node
        got[(s, "P(S)")] = res.supernode
        got[(s, "P(s^G)")] = res.node_g
        got[(s, "fusion")] = [res.fusion]
        if ev.scene is not None:
            w = np.array([ev.scene[k] if k is not None else 1.0 / world.K for k in res.labels])
            np.testing.assert_allclose(fuse(res.supernode, w)[0], res.supernode_g, rtol=0, atol=1e-12)
            got[(s, "w")] = w
            got[(s, "P(S^G)")] = res.supernode_g
            assert (res.map_node, res.map_supernode) == (res.map_node_g, res.map_supernode_g)
            got[(s, "MAP")] = [str(world.node_ids[res.map_node_g]), str(world.supernode_ids[res.map_supernode_g])]
        assert not res.lost and not res.levels[0].tie and not res.levels[1].tie
        assert res.assigned is None and loc._buffer == []  # room A is labelled: §8 buffers nothing
        records.append(step_record(world, res, ev.t, ev.truth, header=not records))
    fig = run_figures(records)
    got[("run", "node improvement (pp)")] = [fig["node_improvement_pp"]]
    got[("run", "supernode improvement (pp)")] = [fig["supernode_improvement_pp"]]
    return got


def _matches(token: str, value) -> bool:
    if isinstance(value, str):
        return token == value
    try:
        x = float(token)
    except ValueError:
        return False
    decimals = len(token.split(".")[1]) if "." in token else 0
    return abs(x - float(value)) <= 0.5 * 10.0 ** -decimals + 1e-12


def test_worked_example_numbers_are_what_the_code_computes(spec):
    appendix = part(spec, "Appendix A")
    printed = printed_numbers(appendix)
    got = computed_numbers(appendix)
    assert set(printed) == set(got), (f"printed but not recomputed: {sorted(set(printed) - set(got))}; "
                                      f"recomputed but not printed: {sorted(set(got) - set(printed))}")
    wrong = []
    for key, tokens in printed.items():
        values = list(got[key])
        if len(tokens) != len(values) or not all(_matches(t, v) for t, v in zip(tokens, values)):
            wrong.append(f"{key}: docs/model.md says {' '.join(tokens)}, the code gives "
                         f"{' '.join(v if isinstance(v, str) else f'{float(v):.6f}' for v in values)}")
    assert not wrong, "\n".join(wrong)


def test_worked_example_hand_figures_agree():
    """The printed step-2 numbers follow from the formulas by hand, independently of semloc.core."""
    g_stay = 0.05 + 0.95 * np.exp(2.0 * (np.cos(np.pi / 2) - 1))
    g01 = 0.05 + 0.95 * np.exp(2.0 * (np.cos(np.pi) - 1))
    prior = np.array([0.2, 0.6, 0.2])
    pred = np.array([prior[0] * 0.2 * g_stay + prior[1] * 0.4,
                     prior[1] * 0.2 * g_stay + prior[0] * 0.8 * g01 + prior[2] * 0.8,
                     prior[2] * 0.2 * g_stay + prior[1] * 0.4])
    lik = 0.95 * np.array([0.8, 0.1, 0.1]) + 0.05 / 3
    P = pred * lik / (pred * lik).sum()
    PS = np.array([P[0] + P[1], P[2]])
    PSG = PS * [0.7, 0.5] / (PS * [0.7, 0.5]).sum()
    np.testing.assert_allclose(P, [0.7964, 0.0891, 0.1145], atol=5e-5)
    np.testing.assert_allclose(PSG, [0.9154, 0.0846], atol=5e-5)
    np.testing.assert_allclose(P * (PSG / PS)[[0, 0, 1]], [0.8234, 0.0921, 0.0846], atol=5e-5)


# ------------------------------------------------------------ the parameter tables
def cells(line: str) -> list[str]:
    """The cells of a markdown table row ("\\|" is a pipe inside a cell)."""
    return [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]


def table_rows(text: str) -> list[list[str]]:
    return [cells(line) for line in text.splitlines()
            if line.startswith("|") and not re.match(r"^\|[-| ]+\|$", line)]


def test_every_table_row_has_its_header_s_cells(spec):
    """A bare "|" inside a cell (e.g. in P(ξ | O)) would split the cell and break the table."""
    header = None
    for n, line in enumerate(spec.splitlines(), start=1):
        if not line.startswith("|"):
            header = None
            continue
        if header is None:
            header = len(cells(line))
        assert len(cells(line)) == header, f"docs/model.md line {n}: {len(cells(line))} cells, the header has {header}"


def _value(cell: str):
    """A table cell as a value: `single` → "single", 0.3 s → 0.3, 1e-9 → 1e-09, false → False."""
    cell = cell.replace("`", "").strip()
    cell = re.sub(r"\s+s$", "", cell)
    for kind in (int, float):
        try:
            return kind(cell)
        except ValueError:
            pass
    return yaml.safe_load(cell)


def test_parameter_tables_match_the_code_defaults(spec):
    defaults = Params().as_dict()
    glance = {}
    for row in table_rows(part(spec, "Parameters at a glance")):
        name = row[0].strip("`")
        if name in defaults:
            glance[name] = (row[2], re.findall(r"§(\d+)", row[4]))
    assert set(glance) == set(defaults), f"docs/model.md 'Parameters at a glance' lacks {set(defaults) - set(glance)}"
    for name, (default, _) in glance.items():
        assert _value(default) == defaults[name], f"{name}: docs/model.md says {default}, Params() has {defaults[name]}"

    # every parameter has a row in the section it belongs to, with the same default and its ROS name
    found = set()
    for n in sections(spec):
        for row in table_rows(part(spec, f"§{n}.")):
            name = row[0].strip("`")
            if name not in defaults or row[0] == "name":
                continue
            found.add(name)
            assert str(n) in glance[name][1], f"{name} is specified in §{n} but listed under §{glance[name][1]}"
            assert _value(row[2]) == defaults[name], f"§{n} {name}: docs/model.md says {row[2]}"
            assert f"`~{name}`" in row[-1] and "`--param`" in row[-1] and "map" in row[-1], f"§{n} {name}: where set"
    assert found == set(defaults), f"no section table for {set(defaults) - found}"


def test_pipeline_settings_table_matches_the_code(spec):
    defaults = {f: getattr(PipelineConfig(), f) for f in PipelineConfig.names()}
    rows = {r[0].strip("`"): r for r in table_rows(part(spec, "§11.")) if r[0].strip("`") in defaults}
    assert set(rows) == set(defaults)
    for name, row in rows.items():
        assert _value(row[1]) == defaults[name], f"§11 {name}: docs/model.md says {row[1]}, the code {defaults[name]}"
        assert f"`~pipeline/{name}`" in row[-1]  # localization_node reads ~pipeline/NAME (docs/ros.md)


# ------------------------------------------------------------------ the citations
def _cited(text: str) -> set[int]:
    """Section numbers cited as "docs/model.md §N" (with lists "§6, §10" and ranges "§3–9"),
    or "docs/model.md section N"."""
    out = set()
    pat = r"docs/model\.md\W{0,3}(?:§\s*|section\s+)(\d+(?:\s*(?:[–-]|,|and|or)\s*§?\s*\d+)*)"
    for m in re.finditer(pat, text):
        out |= _numbers(m.group(1))
    return out


def _numbers(s: str) -> set[int]:
    out = set()
    for a, b in re.findall(r"(\d+)(?:\s*[–-]\s*§?\s*(\d+))?", s):
        out |= set(range(int(a), int(b or a) + 1))
    return out


def _bare(text: str) -> set[int]:
    out = set()
    for m in re.finditer(r"§\s*(\d+(?:\s*(?:[–-]|,)\s*§?\s*\d+)*)", text):
        out |= _numbers(m.group(1))
    return out


def _repo_text_files():
    for d in CITING_DIRS:
        for dirpath, dirnames, files in os.walk(os.path.join(ROOT, d)):
            dirnames[:] = [x for x in dirnames if not x.startswith(".") and x != "__pycache__"]
            for f in files:
                if os.path.splitext(f)[1] in TEXT_SUFFIXES:
                    path = os.path.join(dirpath, f)
                    try:
                        with open(path, encoding="utf-8") as fh:
                            yield os.path.relpath(path, ROOT), fh.read()
                    except UnicodeDecodeError:
                        continue
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as fh:
        yield "README.md", fh.read()


def test_every_cited_section_exists(spec):
    have = set(sections(spec))
    assert sorted(have)[:16] == list(range(1, 17)), f"docs/model.md must number its sections §1–§16, has {sorted(have)}"
    missing = []
    n_cites = 0
    for rel, text in _repo_text_files():
        cites = _cited(text)
        if rel.endswith(".py") and "docs/model.md" in text:
            cites |= _bare(text)  # "(§3)" in a module that cites docs/model.md means its §3
        if rel == os.path.join("docs", "model.md"):
            cites |= _bare(text)
        n_cites += len(cites)
        missing += [f"{rel}: §{n}" for n in sorted(cites - have)]
    assert n_cites > 50  # the scan found the citations (the core alone cites dozens)
    assert not missing, "cited sections that docs/model.md does not have:\n" + "\n".join(missing)


def test_citation_parser():
    assert _cited("see docs/model.md §6, §10 and docs/model.md §3–9; docs/model.md section 4") == {3, 4, 5, 6, 7, 8, 9, 10}
    assert _cited("docs/model.md's default") == set()
    assert _bare("paper §III-A, §2/§3") == {2, 3}


def test_spec_refers_to_no_file_outside_the_repository(spec):
    outside = "MODEL" + ".md"
    for bad in ("/work/", outside, "/home/", "/tmp/", "file://", "shared/"):
        assert bad not in spec, f"docs/model.md mentions {bad!r}"
    for rel, text in _repo_text_files():
        assert outside not in text, f"{rel} mentions {outside}, a file outside the repository"
