"""The docs site (arm_mj/docs): `mkdocs build --strict` passes, so a broken link, a missing API object
or a missing included section fails here, and the pages hold what they promise: the arm pages' spaces
are the envs', the results table is the README's, the API page has the docstrings."""

import html
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

import arm_mj  # noqa: F401  (registers the ids)
from arm_mj.benchmark import score
from arm_mj.env.registration import LINKS, env_id

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "arm_mj" / "docs" / "mkdocs.yml"
PAGES = CONFIG.parent / "pages"
ARM_PAGES = ("arms/planar", "arms/generated", "arms/spatial")
SITE_PAGES = ("", *ARM_PAGES, "benchmark", "results", "cli", "api/benchmark", "api/env", "api/config")
"""every page of the nav, by its folder in the built site ('' is the home page)"""


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    if importlib.util.find_spec("mkdocs") is None or importlib.util.find_spec("mkdocstrings_handlers") is None:
        pytest.fail("the docs tools are not installed: pip install -e '.[dev]' installs mkdocs, "
                    "mkdocs-material and mkdocstrings[python]")
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(CONFIG), "-d", str(out)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"mkdocs build --strict failed:\n{done.stderr[-3000:]}"
    return out


def text_of(site: Path, page: str) -> str:
    """A built page's article as plain text, whitespace collapsed."""
    body = re.search(r"<article[^>]*>(.*)</article>", (site / page / "index.html").read_text(encoding="utf-8"), re.S)[1]
    return " ".join(html.unescape(re.sub(r"<[^>]+>", " ", body)).split())


def squeezed(text: str) -> str:
    """`text` without code marks and whitespace: Markdown and its HTML compare equal."""
    return re.sub(r"\s+", "", text.replace("`", ""))


def test_every_page_is_built(site):
    assert all((site / page / "index.html").is_file() for page in SITE_PAGES)
    assert "arm_mj is a MuJoCo reaching benchmark" in text_of(site, "")


def test_arm_pages_show_their_pictures(site):
    for page in ARM_PAGES:
        source = (site / page / "index.html").read_text(encoding="utf-8")
        pictures = re.findall(r'<img[^>]* src="([^"]+)"', source)
        assert pictures, page
        for picture in pictures:
            assert (site / page / picture).stat().st_size > 1000, (page, picture)


SHAPE = r"\((\d+),\)"
SPACE_ROW = re.compile(rf"^\| `(\w+)` \| {SHAPE} \| {SHAPE} \| {SHAPE} \| {SHAPE} / {SHAPE} \| {SHAPE} \| (\d+) \|$",
                       re.MULTILINE)
"""an arm pages' spaces row: arm, action, observation kinematic, dynamic, goal observation kinematic /
dynamic, achieved and desired goal, time limit"""


def test_arm_pages_give_the_spaces_of_the_envs():
    rows = {row[0]: tuple(map(int, row[1:]))
            for page in ARM_PAGES for row in SPACE_ROW.findall((PAGES / f"{page}.md").read_text(encoding="utf-8"))}
    assert set(rows) == set(LINKS), "every bundled arm has one row on an arm page"
    for model, documented in rows.items():
        kinematic, torque = gym.make(env_id(model, "kinematic")), gym.make(env_id(model, "torque"))
        goal_kinematic = gym.make(env_id(model, "kinematic"), observation="goal").observation_space
        goal_torque = gym.make(env_id(model, "torque"), observation="goal").observation_space
        actual = (torque.action_space.shape[0], kinematic.observation_space.shape[0], torque.observation_space.shape[0],
                  goal_kinematic["observation"].shape[0], goal_torque["observation"].shape[0],
                  goal_torque["desired_goal"].shape[0], torque.spec.max_episode_steps)
        assert documented == actual, model
        assert gym.make(env_id(model, "position")).observation_space.shape == torque.observation_space.shape
        assert goal_torque["achieved_goal"].shape == goal_torque["desired_goal"].shape
        for env in (kinematic, torque):
            env.close()


def test_results_page_is_the_readme_table(site):
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = readme.split("<!-- results-table: begin -->")[1].split("<!-- results-table: end -->")[0]
    table = [line for line in block.splitlines() if line.startswith("| ") and not line.startswith("|---")]
    page = (site / "results" / "index.html").read_text(encoding="utf-8")
    assert page.count("<tr>") == len(table) > 2
    text = text_of(site, "results")
    for line in table:
        assert " ".join(cell.strip() for cell in line.strip("|").split("|") if cell.strip()) in text, line


def test_api_page_has_the_docstrings(site):
    text = text_of(site, "api/benchmark")
    first_paragraph = score.__doc__.split("\n\n")[0]
    assert squeezed(first_paragraph) in squeezed(text)
    assert "arm_mj.benchmark.score" in (site / "api" / "benchmark" / "index.html").read_text(encoding="utf-8")
    config = squeezed(text_of(site, "api/config"))
    assert "gamma:float=0.9" in config and "total_steps:int" in config


def test_cli_page_is_each_commands_help(site):
    text = text_of(site, "cli")
    for module in ("arm_mj.train", "arm_mj.evaluate", "arm_mj.video", "arm_mj.generate", "arm_mj.play",
                   "benchmarks.baselines", "benchmarks.compare"):
        assert f"usage: python -m {module} " in text, module
    assert "--sb3 MODEL.zip" in text and "--policy MODULE:FUNCTION" in text
