"""The workflow report's declarations and captions (workflow/rules/*.smk, workflow/report/*.rst).

Snakemake renders each caption with Jinja2 when it builds the report, with undefined names
rendered as empty text, so a misspelt config key or wildcard leaves a silent gap. Here:

- every ``report(...)`` of the rules names an existing caption, a category and labels, and
  every caption file is used (by a rule or by the Snakefile's ``report:``);
- the report has every figure category: lobe fits, both validations, the summary, and the
  convergence, lobe-error and extreme-case studies;
- every caption renders with ``StrictUndefined`` (a missing key fails) against the default
  and the CI config, for every branch on the figure name it has, each branch giving its own
  text, and no Jinja syntax is left over.
The built report of a real run is checked in tests/workflow/test_workflow_outputs.py. Deterministic.
"""

from __future__ import annotations

import ast
import re
from types import SimpleNamespace

import jinja2
import pytest

from tests.workflow.test_workflow import CI, DEFAULT, ROOT, layout

RULES = sorted((ROOT / "workflow" / "rules").glob("*.smk"))
CAPTIONS = sorted((ROOT / "workflow" / "report").glob("*.rst"))
CATEGORIES = {"Lobe fits", "Validation (point source)", "Validation (pencil beam)",
              "Summary across the sweep", "Convergence and extreme cases", "Renderer", "Lobe model"}
STUDY_RULES = {"convergence_study", "lobe_error_study", "extremes_study"}


def _call_at(text: str, start: int) -> str:
    """The text of the call whose name starts at ``start`` (balanced parentheses)."""
    depth, i = 0, text.index("(", start)
    for j in range(i, len(text)):
        depth += {"(": 1, ")": -1}.get(text[j], 0)
        if depth == 0:
            return text[start:j + 1]
    raise ValueError("unbalanced")


def report_declarations():
    """[(rule, path of the rule file, keyword arguments of report(...))] of every rule."""
    out = []
    for path in RULES:
        text = path.read_text()
        for m in re.finditer(r"\breport\(", text):
            rule = re.findall(r"^rule (\w+):", text[:m.start()], re.M)[-1]
            call = ast.parse(_call_at(text, m.start()), mode="eval").body
            kw = {k.arg: (ast.literal_eval(k.value) if isinstance(k.value, ast.Constant | ast.Dict
                                                                  | ast.List) else None)
                  for k in call.keywords}
            out.append((rule, path, kw))
    return out


DECLARATIONS = report_declarations()


def test_every_report_declaration_is_complete():
    assert DECLARATIONS
    used = set()
    for rule, path, kw in DECLARATIONS:
        caption = (path.parent / kw["caption"]).resolve()
        assert caption.is_file(), (rule, kw["caption"])
        used.add(caption)
        assert kw.get("category") in CATEGORIES, (rule, kw.get("category"))
        assert kw.get("labels"), rule
        if kw.get("patterns"):  # a folder of figures: each one labelled by its name
            assert "{figure}" in kw["patterns"][0] and kw["labels"].get("figure") == "{figure}"
    snakefile = (ROOT / "Snakefile").read_text()
    used.add((ROOT / re.search(r'^report: "([^"]+)"', snakefile, re.M).group(1)).resolve())
    assert used == {p.resolve() for p in CAPTIONS}, "caption files without a rule"
    assert {kw["category"] for _, _, kw in DECLARATIONS} == CATEGORIES
    assert STUDY_RULES <= {rule for rule, _, _ in DECLARATIONS}


def _branches(template: str) -> list[str]:
    """The figure-name keywords a caption branches on ({% if "x" in ...figure %})."""
    return re.findall(r'\{%-?\s*(?:el)?if\s+"([^"]+)"\s+in\s+snakemake\.wildcards\.figure', template)


class _Items(SimpleNamespace):
    """Snakemake's named lists: attributes and indices."""

    def __getitem__(self, i):
        return list(vars(self).values())[i]


def _snakemake(config, figure, args):
    return SimpleNamespace(
        config=config,
        wildcards=SimpleNamespace(g="0.9", albedo="0.5", figure=figure, render_scene="sphere_milk"),
        params=SimpleNamespace(args=args, light="--light multiple"),  # rule fit's params
        input=_Items(sim="results/pencil/g0.9_a0.5/sim.h5"),
        output=_Items(fits="results/pencil/g0.9_a0.5/fits.h5", figures="figures"))


@pytest.mark.parametrize("configs", [[DEFAULT], [DEFAULT, CI]], ids=["default", "ci"])
@pytest.mark.parametrize("caption", CAPTIONS, ids=lambda p: p.stem)
def test_captions_render_strictly(caption, configs):
    config = layout.read_config(*configs)
    template = caption.read_text()
    env = jinja2.Environment(trim_blocks=True, lstrip_blocks=True,
                             undefined=jinja2.StrictUndefined)
    branches = _branches(template)
    texts = {}
    for figure in branches + ["unknown_figure"]:
        for args in ("--mcmc none", "--mcmc list"):
            text = env.from_string(template).render(snakemake=_snakemake(config, figure, args))
            assert text.strip() and "{{" not in text and "{%" not in text, (figure, text)
            texts[(figure, args)] = text
    # each branch adds its own sentence; the fit caption says whether emcee ran
    plain = texts[("unknown_figure", "--mcmc none")]
    for figure in branches:
        assert texts[(figure, "--mcmc none")] != plain, figure
    assert len({texts[(f, "--mcmc none")] for f in branches}) == len(branches)
    if "mcmc" in template:
        assert texts[("unknown_figure", "--mcmc none")] != texts[("unknown_figure", "--mcmc list")]
    # the config values the caption quotes are the config's
    everything = "".join(texts.values())
    for chain in re.findall(r'snakemake\.config((?:\["\w+"\])+)', template):
        value = config
        for key in re.findall(r'"(\w+)"', chain):
            value = value[key]
        assert str(value) in everything, chain
