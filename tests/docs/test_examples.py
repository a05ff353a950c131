"""Every shell and Python example in README.md and docs/*.md runs as written (issue 17).

The conventions (also stated in README.md, section Documentation):
- A fenced block tagged `bash`, `sh`, `shell`, `python` or `py` is an example and is run.
  Blocks tagged otherwise (`toml`, `text`, untagged: output samples, layouts, equations)
  are not; the TOML blocks are checked to parse.
- The examples of one page run in order, in one fresh temporary folder, like a reader typing
  them in one terminal: a file an earlier block writes (`propdyn show ... > my.toml`) is
  there for the later ones. Shell blocks run with `bash -e -o pipefail` (a failing line
  fails the example); Python blocks are saved to a file and run with this interpreter.
  `propdyn` and `python` are the ones of the environment under test (first on PATH).
- Nothing is shortened behind the reader's back: an example that would take long says so
  itself (`--set simulation.duration=...`, a one-value `--sweep`).
- An example that must not run (an install command, one needing a Dask scheduler) is
  preceded by the HTML comment `<!-- not-run: why -->`, which the rendered page hides and
  the source shows. Kept rare: at most MAX_NOT_RUN in all the pages.
- Links between the pages (`file.md`, `file.md#anchor`) must reach an existing file and a
  heading (GitHub's anchor of it) or an explicit `<a id="...">`.
"""

from __future__ import annotations

import csv
import os
import re
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
RUN_AS = {"bash": "bash", "sh": "bash", "shell": "bash", "python": "python", "py": "python"}
MAX_NOT_RUN = 5
EXAMPLE_TIMEOUT = 900  # [s] one block, on a loaded 2-core machine

_FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,}|~{3,})(?P<info>[^`]*)$")
_NOT_RUN = re.compile(r"^\s*<!--\s*not-run:\s*(?P<reason>.*?)\s*-->\s*$")
_MARKER = re.compile(r"^\s*<!--\s*not-run\b")


@dataclass(frozen=True)
class Block:
    page: Path
    line: int  # 1-based line of the opening fence
    language: str
    text: str
    not_run: str | None  # the reason, when marked

    @property
    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def code_blocks(page: Path) -> list[Block]:
    """The fenced blocks of a Markdown page, in order, with their not-run marks."""
    lines = page.read_text(encoding="utf-8").splitlines()
    blocks, i = [], 0
    while i < len(lines):
        opening = _FENCE.match(lines[i])
        if opening is None:
            i += 1
            continue
        indent, fence = opening["indent"], opening["fence"]
        language = opening["info"].strip().split(" ")[0].lower()
        body, j = [], i + 1
        while j < len(lines) and not (lines[j].strip().startswith(fence)
                                      and set(lines[j].strip()) == {fence[0]}):
            body.append(lines[j][len(indent):] if lines[j].startswith(indent) else lines[j])
            j += 1
        if j == len(lines):
            raise AssertionError(f"{page.relative_to(ROOT)}:{i + 1}: unclosed code fence")
        before = next((lines[k] for k in range(i - 1, -1, -1) if lines[k].strip()), "")
        mark = _NOT_RUN.match(before)
        blocks.append(Block(page, i + 1, language, "\n".join(body) + "\n",
                            mark["reason"] if mark else None))
        i = j + 1
    return blocks


def examples(page: Path) -> list[Block]:
    return [b for b in code_blocks(page) if b.language in RUN_AS and b.not_run is None]


def page_id(page: Path) -> str:
    return str(page.relative_to(ROOT))


# ------------------------------------------------------------------ conventions (fast)

def test_the_pages_have_examples_and_not_run_marks_are_rare_and_explained():
    blocks = [b for page in PAGES for b in code_blocks(page)]
    assert sum(1 for b in blocks if b.language in RUN_AS and b.not_run is None) >= 8
    marked = [b for b in blocks if b.not_run is not None]
    assert len(marked) <= MAX_NOT_RUN, [b.where for b in marked]
    for b in marked:
        assert len(b.not_run) >= 10, f"{b.where}: say why it does not run"
        assert b.language in RUN_AS, f"{b.where}: only runnable examples need a not-run mark"


def test_every_not_run_mark_sits_right_before_a_code_block():
    for page in PAGES:
        marked_lines = {b.line for b in code_blocks(page) if b.not_run is not None}
        lines = page.read_text(encoding="utf-8").splitlines()
        for n, line in enumerate(lines, 1):
            if _MARKER.search(line):
                assert _NOT_RUN.match(line), f"{page_id(page)}:{n}: write <!-- not-run: why -->"
                following = next(k for k in range(n, len(lines)) if lines[k].strip())
                assert following + 1 in marked_lines, \
                    f"{page_id(page)}:{n}: a not-run mark must precede a code block"


@pytest.mark.parametrize("page", PAGES, ids=page_id)
def test_toml_examples_parse(page):
    for block in code_blocks(page):
        if block.language == "toml":
            try:
                tomllib.loads(block.text)
            except tomllib.TOMLDecodeError as exc:
                pytest.fail(f"{block.where}: not valid TOML: {exc}")


def github_anchor(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def anchors(page: Path) -> set[str]:
    text = page.read_text(encoding="utf-8")
    outside_code = re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)
    found = {github_anchor(m[1]) for m in re.finditer(r"^#{1,6}\s+(.+?)\s*#*$", outside_code,
                                                       flags=re.M)}
    return found | set(re.findall(r"<a\s+(?:id|name)=\"([^\"]+)\"", text))


def test_github_anchor_rule():
    assert github_anchor("Field paths and `--set`") == "field-paths-and---set"
    assert github_anchor("`[montecarlo]` — campaigns (`propdyn batch`)") == \
        "montecarlo--campaigns-propdyn-batch"


@pytest.mark.parametrize("page", PAGES, ids=page_id)
def test_links_between_pages_reach_a_file_and_an_anchor(page):
    text = page.read_text(encoding="utf-8")
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target):  # http:, https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        linked = (page.parent / path).resolve() if path else page
        assert linked.exists(), f"{page_id(page)}: link to a missing file: {target}"
        if anchor and linked.suffix == ".md":
            assert anchor in anchors(linked), f"{page_id(page)}: no anchor {target}"


# ------------------------------------------------------------ the examples, as written

def run_block(block: Block, folder: Path, env: dict) -> None:
    if RUN_AS[block.language] == "bash":
        command = ["bash", "-e", "-o", "pipefail", "-c", block.text]
    else:
        script = folder / f"example_{block.page.stem}_{block.line}.py"
        script.write_text(block.text, encoding="utf-8")
        command = [sys.executable, script.name]
    done = subprocess.run(command, cwd=folder, env=env, capture_output=True, text=True,
                          timeout=EXAMPLE_TIMEOUT)
    if done.returncode != 0:
        pytest.fail(f"{block.where}: the example exits {done.returncode}\n"
                    f"--- example ---\n{block.text}--- stdout (end) ---\n{done.stdout[-3000:]}"
                    f"\n--- stderr (end) ---\n{done.stderr[-3000:]}", pytrace=False)


def example_environment() -> dict:
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env["MPLBACKEND"] = "Agg"
    env.pop("PYTHONPATH", None)  # the installed package, as a reader has it
    return env


RUNNABLE_PAGES = [page for page in PAGES if examples(page)]


def check_campaign_page(folder: Path) -> None:
    """What campaigns.md says its first command does: the detumble built-in's Monte Carlo
    table (cut to 4 runs), not one nominal run."""
    with open(folder / "detumble-mc" / "campaign.csv", newline="") as table:
        rows = list(csv.DictReader(table))
    assert [row["mc_run"] for row in rows] == ["0", "1", "2", "3"]
    assert {row["status"] for row in rows} == {"complete"}
    assert len({row["initial.attitude.omega_BN_B[0]"] for row in rows}) == 4  # dispersed
    assert (folder / "detumble-mc" / "report" / "campaign.pdf").exists()


AFTERWARDS = {"docs/campaigns.md": check_campaign_page}


@pytest.mark.slow
@pytest.mark.parametrize("page", RUNNABLE_PAGES, ids=page_id)
def test_examples_run_as_written(page, tmp_path):
    env = example_environment()
    for block in examples(page):
        run_block(block, tmp_path, env)
    AFTERWARDS.get(page_id(page), lambda folder: None)(tmp_path)
