"""The import rule, read from the source: env <- render <- run <- CLI; agents/ imports
nothing of arm_mj; benchmarks/ never import a CLI module. Imports inside functions count."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LAYERS = {"env": 0, "render": 1, "run": 2, "cli": 3}
CLI_MODULES = {"arm_mj.train", "arm_mj.evaluate", "arm_mj.video", "arm_mj.play", "arm_mj.generate"}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imported_modules(source: str, module: str, is_package: bool) -> set[str]:
    """Every module named by an import statement anywhere in `source`, relative ones resolved."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                package = module.split(".") if is_package else module.split(".")[:-1]
                base = ".".join(package[: len(package) - node.level + 1])
                target = f"{base}.{node.module}" if node.module else base
            else:
                target = node.module
            found.add(target)
            # `from arm_mj.env import task` names the module arm_mj.env.task.
            found.update(f"{target}.{alias.name}" for alias in node.names)
    return found


def layer_of(module: str) -> str | None:
    """The arm_mj layer a module belongs to; None outside arm_mj."""
    if module in CLI_MODULES:
        return "cli"
    parts = module.split(".")
    if parts[0] != "arm_mj":
        return None
    if len(parts) == 1:
        return "env"  # the package itself only registers the env ids
    return parts[1] if parts[1] in LAYERS else None


def violations(module: str, imports: set[str]) -> list[str]:
    problems = []
    own = layer_of(module)
    top = module.split(".")[0]
    for name in sorted(imports):
        if name in CLI_MODULES and name != module:
            problems.append(f"{module} imports the CLI module {name}: CLI modules only parse and print")
        if top == "agents" and name.split(".")[0] in ("arm_mj", "benchmarks"):
            problems.append(f"{module} imports {name}: agents/ imports nothing of arm_mj")
        if top == "arm_mj" and name.split(".")[0] == "benchmarks":
            problems.append(f"{module} imports {name}: arm_mj never imports the benchmarks")
        theirs = layer_of(name)
        if own is not None and theirs is not None and LAYERS[theirs] > LAYERS[own]:
            problems.append(f"{module} ({own}) imports {name} ({theirs}): dependencies go env <- render <- run <- cli")
    return problems


def _sources():
    for folder in ("arm_mj", "agents", "benchmarks"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            yield path


def test_every_module_keeps_the_import_rule():
    problems = []
    count = 0
    for path in _sources():
        module = module_name(path)
        imports = imported_modules(path.read_text(), module, path.name == "__init__.py")
        problems += violations(module, imports)
        count += 1
    assert count > 30  # the walk found the tree
    assert problems == []


def test_each_layer_has_its_own_folder():
    for layer in ("env", "render", "run"):
        assert (ROOT / "arm_mj" / layer / "__init__.py").is_file()
    flat = sorted(p.stem for p in (ROOT / "arm_mj").glob("*.py") if p.stem != "__init__")
    assert flat == sorted(m.split(".")[1] for m in CLI_MODULES)  # only the CLIs sit at the top


@pytest.mark.parametrize("module, source, expected", [
    ("arm_mj.env.task", "def f():\n    from arm_mj.run import loop\n", "(env) imports arm_mj.run"),
    ("arm_mj.render.recording", "import arm_mj.run.heldout\n", "(render) imports arm_mj.run.heldout"),
    ("arm_mj.run.training", "from arm_mj import train\n", "CLI module arm_mj.train"),
    ("agents.ddpg", "from arm_mj.env.task import ReachTask\n", "agents/ imports nothing"),
    ("benchmarks.sweep", "def g():\n    from arm_mj.evaluate import main\n", "CLI module arm_mj.evaluate"),
    ("agents.ddpg", "from .buffer import ReplayBuffer\n", None),  # relative, inside agents/: allowed
])
def test_the_checker_finds_a_planted_violation(module, source, expected):
    problems = violations(module, imported_modules(source, module, False))
    if expected is None:
        assert problems == []
    else:
        assert any(expected in p for p in problems), problems
