"""MkDocs hooks of the docs site: text that has its source elsewhere in the repository is read from
there at build time, so the site never holds a copy that drifts.

In a page's Markdown:

- `<!-- include: PATH -->` is the repository file PATH without its first `# ` title;
- `<!-- include: PATH#NAME -->` is the part of PATH between `<!-- NAME: begin -->` and `<!-- NAME: end -->`;
- `<!-- cli-help: MODULE -->` is the output of `python -m MODULE --help`, as a code block.

Relative links of an included file name repository files, which are not pages: they become the
path in code. The figures of `benchmarks/figures/` are served as `img/figures/<name>`.
A missing file, section or failing command stops the build with a message.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[2]
"""the repository root: arm_mj/docs/hooks.py is two folders below it"""
FIGURES = ROOT / "benchmarks" / "figures"
FIGURES_URI = "img/figures"
"""where the site serves benchmarks/figures/"""

DIRECTIVE = re.compile(r"<!--\s*(include|cli-help):\s*(\S+?)\s*-->")
LINK = re.compile(r"\[([^\]]+)\]\((?![a-z]+://|#)([^)\s]+)\)")
HELP_COLUMNS = "100"
"""the width argparse wraps --help to, so the page is the same on every terminal"""


def on_files(files, config):
    for figure in sorted(FIGURES.glob("*")):
        if figure.suffix.lower() in {".gif", ".png", ".jpg", ".svg"}:
            files.append(File.generated(config, f"{FIGURES_URI}/{figure.name}", abs_src_path=str(figure)))
    return files


def on_page_markdown(markdown, page, config, files):
    def expand(match: re.Match) -> str:
        kind, argument = match.groups()
        where = f"{page.file.src_uri}: {match.group(0)}"
        return include(argument, where) if kind == "include" else cli_help(argument, where)

    return DIRECTIVE.sub(expand, markdown)


def include(argument: str, where: str) -> str:
    """The text of `PATH` or `PATH#NAME`, its relative links turned into code."""
    path, _, name = argument.partition("#")
    source = ROOT / path
    if not source.is_file():
        raise PluginError(f"{where}: no file {path} in the repository")
    text = source.read_text(encoding="utf-8")
    if name:
        begin, end = f"<!-- {name}: begin -->", f"<!-- {name}: end -->"
        if begin not in text or end not in text.split(begin, 1)[1]:
            raise PluginError(f"{where}: {path} has no section between {begin} and {end}")
        text = text.split(begin, 1)[1].split(end, 1)[0]
    else:
        text = re.sub(r"\A\s*# [^\n]*\n", "", text)
    return LINK.sub(lambda m: f"`{m[2]}`" if m[1].strip("`") == m[2] else f"{m[1]} (`{m[2]}`)", text).strip()


def cli_help(module: str, where: str) -> str:
    """`python -m MODULE --help` of the repository's code, as a fenced text block."""
    env = {**os.environ, "COLUMNS": HELP_COLUMNS,
           "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    done = subprocess.run([sys.executable, "-m", module, "--help"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)
    if done.returncode != 0 or not done.stdout.strip():
        raise PluginError(f"{where}: python -m {module} --help exited {done.returncode}: {done.stderr.strip()[-500:]}")
    return f"```text\n{done.stdout.rstrip()}\n```"
