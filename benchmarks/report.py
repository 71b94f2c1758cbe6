"""Rendering results files into markdown: a file's block, the summary, the pages and RESULTS.md.

A page (benchmarks/pages/NAME.md, one per key of ``stages.PAGES``) is hand-written prose with
marked blocks, ``<!-- rendered: FILE -->`` ... ``<!-- /rendered -->`` (``FILE:VIEW`` for a
stage's further table of the same file), each rendered from ``benchmarks/results/FILE.json``
with its card, CPU, versions, date and the commands that made it. benchmarks/RESULTS.md holds
two generated blocks: ``summary`` (the best headline figure per measure, each linked to its
page) and ``pages`` (every page, with the files it shows). Re-rendering replaces the blocks
and leaves the prose around them as it is.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from benchmarks import headlines
from benchmarks._tables import markdown_table
from benchmarks.runner import ROOT, UsageError, load_json
from benchmarks.stages import PAGES, STAGES, Stage

BENCH = ROOT / "benchmarks"
RESULTS_DIR = BENCH / "results"
PAGES_DIR = BENCH / "pages"
RESULTS_MD = BENCH / "RESULTS.md"
BLOCK = re.compile(r"(<!-- rendered: ([\w.:-]+) -->\n)(.*?)(<!-- /rendered -->)", re.DOTALL)
GENERATED = ("summary", "pages")  # the blocks of RESULTS.md that no results file renders


def load_results(folder: Path) -> dict[str, dict]:
    """Every results file of ``folder`` (``NAME.json`` with a meta block), by NAME, in the registry's order."""
    found = {}
    for path in sorted(Path(folder).glob("*.json")):
        data = load_json(path)
        if isinstance(data, dict) and isinstance(data.get("meta"), dict):
            found[path.stem] = data
    order = list(STAGES)
    rank = {name: (order.index(d["meta"]["stage"]) if d["meta"].get("stage") in order else len(order), name)
            for name, d in found.items()}
    return dict(sorted(found.items(), key=lambda item: rank[item[0]]))


def stage_of(name: str, data: dict) -> Stage:
    """The stage that renders the results file ``name`` (its meta.stage, else its name)."""
    stage = (data.get("meta") or {}).get("stage") or name
    if stage not in STAGES or STAGES[stage].render is None:
        raise UsageError(f"{name}.json: no stage {stage!r} renders it (meta.stage)")
    return STAGES[stage]


def meta_line(meta: dict) -> str:
    """``card X; CPU Y; versions; date.``"""
    parts = [("card", meta.get("card")), ("CPU", meta.get("cpu")), ("", meta.get("versions")), ("", meta.get("date"))]
    return "; ".join(f"{k} {v}".strip() for k, v in parts if v) + "."


def render_block(name: str, data: dict, view: str | None = None) -> str:
    """One file's block: its card, CPU, versions and date, the run_all command and the commands it ran, then its table.

    A view (a further table of the same file) names the run_all command only.
    """
    stage = stage_of(name, data)
    if view is not None and view not in stage.views:
        raise UsageError(f"block {name}:{view}: the stage has no view {view!r} (views: {', '.join(stage.views) or 'none'})")
    meta = data.get("meta") or {}
    body = (stage.views[view] if view else stage.render)(data)
    commands = "" if view else "".join(f"    {c}\n" for c in meta.get("commands", []))
    run_all = f"Reproduce: `{meta['reproduce']}`" + (", which runs:" if commands else ".") if meta.get("reproduce") else ""
    head = " ".join(p for p in (meta_line(meta), run_all) if p)
    return f"{head}\n\n{commands}\n{body}\n" if commands else f"{head}\n\n{body}\n"


# -- the summary and the list of pages -------------------------------------------------------
def headline_rows(results: dict[str, dict]) -> dict[str, tuple[headlines.Headline, dict]]:
    """Per measure, the best headline over ``results`` and its file's meta."""
    found = []
    for name, data in results.items():
        stage = stage_of(name, data)
        found += [(head, data["meta"]) for head in (stage.headline(data) if stage.headline else [])]
    return headlines.best(found)


def _met(ok: bool | None) -> str:
    return "-" if ok is None else ("yes" if ok else "no")


def render_summary(results: dict[str, dict], link: str | None = "pages/") -> str:
    """The best figure per measure: the measure (linked to its page under ``link``), figure, target, met, card, date."""
    rows = []
    for key, (head, meta) in headline_rows(results).items():
        measure = headlines.MEASURES[key]
        label = measure.label if link is None else f"[{measure.label}]({link}{measure.page}.md)"
        rows.append([label, head.value, measure.target, _met(head.met), meta.get("card", "?"), meta.get("date", "?")])
    return markdown_table(["measure", "best figure", "target", "met", "card", "date"], rows) + "\n"


def page_files(text: str) -> list[str]:
    """The results files whose blocks a page holds, in order."""
    names = [m.group(2).partition(":")[0] for m in BLOCK.finditer(text)]
    return [n for n in dict.fromkeys(names) if n not in GENERATED]


def render_page_list(folder: Path | None = None) -> str:
    """Every page of ``stages.PAGES`` (in ``folder``, default benchmarks/pages/): its title (linked), what it
    measures and the files it shows."""
    lines = []
    for name, page in PAGES.items():
        path = Path(folder or PAGES_DIR) / f"{name}.md"
        files = page_files(path.read_text()) if path.is_file() else []
        shown = f" (`{'`, `'.join(files)}`)" if files else ""
        lines.append(f"- [{page.title}](pages/{name}.md): {page.about}{shown}.")
    return "\n".join(lines) + "\n"


def replace_blocks(text: str, results: dict[str, dict], pages: Path | None = None) -> str:
    """``text`` with every ``<!-- rendered: NAME[:VIEW] -->`` block rendered anew; the rest untouched."""
    def block(m: re.Match) -> str:
        name, _, view = m.group(2).partition(":")
        if name == "summary":
            body = render_summary(results)
        elif name == "pages":
            body = render_page_list(pages)
        elif name not in results:
            raise UsageError(f"block {m.group(2)!r}: no {name}.json with a meta block")
        else:
            body = render_block(name, results[name], view or None)
        return f"{m.group(1)}\n{body}\n{m.group(4)}"  # blank lines: the comments stay out of the table
    return BLOCK.sub(block, text)


def render_results(results: dict[str, dict]) -> str:
    """``results.md`` of an --out folder: the summary, then every file's block and views."""
    parts = ["# Benchmark results", "", "## Summary", "", render_summary(results, link=None)]
    for name, data in results.items():
        parts += [f"## {name}", "", render_block(name, data)]
        parts += [render_block(name, data, view) for view in stage_of(name, data).views]
    return "\n".join(parts)


def update_results(out: Path | None, names: list[str] | None) -> list[str]:
    """Copies ``out``'s files of ``names`` (all when None) into benchmarks/results/, then re-renders every page
    and RESULTS.md from benchmarks/results/; returns the names copied."""
    results_dir, pages, results_md = RESULTS_DIR, PAGES_DIR, RESULTS_MD  # read here, so that a test can move them
    copied = []
    if out is not None:
        for name in load_results(out):
            if names is None or name in names:
                shutil.copyfile(Path(out) / f"{name}.json", Path(results_dir) / f"{name}.json")
                copied.append(name)
    results = load_results(results_dir)
    for name in PAGES:
        path = Path(pages) / f"{name}.md"
        if not path.is_file():
            raise UsageError(f"no page {path} (stages.PAGES names it)")
        path.write_text(replace_blocks(path.read_text(), results, pages))
    results_md.write_text(replace_blocks(results_md.read_text(), results, pages))
    return copied
