"""flexlab's packages import each other one way: no cycle between them, and the imports inside functions say why.

Read from the source, not from a running interpreter: every ``import`` of every module under ``flexlab/``,
at module level or inside a function (a cycle held open by an import placed inside a function is still a
cycle).  Two levels are checked:

- between flexlab's top-level units (``flexlab.jobs``, ``flexlab.runs``, ``flexlab.report``, ``flexlab.sim``
  ... and each module directly in ``flexlab/``): the import graph has no cycle;
- inside every package, between its direct children (its modules, its sub-packages and its own
  ``__init__``): no cycle, so a job slice's report never imports back the module that writes it.

An import inside a function is allowed only where it keeps start-up fast; its line (or the line above)
says why in a comment.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.support import ROOT

COMMANDS = {"flexlab.__main__", "flexlab.compare", "flexlab.publish", "flexlab.rerender", "flexlab.runs.__main__"}


class Source:
    """The modules of the package ``flexlab`` under ``root`` and the flexlab modules each one imports."""

    def __init__(self, root: Path):
        self.root = root
        self.modules = {self.name(p): p for p in sorted((root / "flexlab").rglob("*.py"))}
        self._imports: dict[str, list[tuple[str, int]]] = {}

    def name(self, path: Path) -> str:
        """``flexlab/jobs/run/__init__.py`` -> ``flexlab.jobs.run``; ``flexlab/api.py`` -> ``flexlab.api``."""
        parts = path.relative_to(self.root).with_suffix("").parts
        return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)

    def packages(self) -> list[str]:
        return [n for n, p in self.modules.items() if p.name == "__init__.py"]

    def imported(self, name: str) -> list[tuple[str, int]]:
        """(module, line) for each flexlab module ``name`` imports, at the top or inside a function;
        ``from P import m`` names the module ``P.m`` when there is one, else ``P``."""
        if name not in self._imports:
            path = self.modules[name]
            base = name if path.name == "__init__.py" else name.rpartition(".")[0]
            found = []
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    targets = [alias.name for alias in node.names]
                elif isinstance(node, ast.ImportFrom):
                    parent = node.module or ""
                    if node.level:
                        anchor = base.split(".")[:len(base.split(".")) - node.level + 1]
                        parent = ".".join([*anchor, *filter(None, [node.module])])
                    targets = [f"{parent}.{a.name}" if f"{parent}.{a.name}" in self.modules else parent
                               for a in node.names]
                else:
                    continue
                for target in targets:
                    while target and target not in self.modules:  # an attribute of a module: that module
                        target = target.rpartition(".")[0]
                    if target and target != name:
                        found.append((target, node.lineno))
            self._imports[name] = found
        return self._imports[name]

    def graph(self, package: str) -> dict[str, set[str]]:
        """Imports between the direct children of ``package`` (its modules, sub-packages and own ``__init__``)."""
        edges: dict[str, set[str]] = {}
        for name in self.modules:
            source = child(name, package)
            for target, _ in self.imported(name) if source else ():
                destination = child(target, package)
                if destination and destination != source:
                    edges.setdefault(source, set()).add(destination)
        return edges

    def explain(self, package: str, members: set[str]) -> str:
        """The import lines that make the edges of a cycle among ``package``'s children."""
        return "\n".join(f"  {self.modules[name].relative_to(self.root)}:{line} imports {target}"
                         for name in self.modules for target, line in self.imported(name)
                         if child(name, package) in members and child(target, package) in members
                         and child(name, package) != child(target, package))

    def unexplained_function_imports(self, name: str) -> list[str]:
        """The imports inside functions of module ``name`` with no comment on their line or the line above."""
        lines = self.modules[name].read_text().splitlines()
        out = []
        for node in ast.walk(ast.parse("\n".join(lines))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for sub in ast.walk(node):
                    if isinstance(sub, (ast.Import, ast.ImportFrom)):
                        here, above = lines[sub.lineno - 1], lines[sub.lineno - 2].strip()
                        if "#" not in here and not above.startswith("#"):
                            out.append(f"{self.modules[name].relative_to(self.root)}:{sub.lineno}: {here.strip()}")
        return out


def child(name: str, package: str) -> str | None:
    """The direct child of ``package`` that holds module ``name``; None if ``name`` is not inside it."""
    if name == package:
        return f"{package} (__init__)"
    if not name.startswith(package + "."):
        return None
    return f"{package}.{name[len(package) + 1:].split('.')[0]}"


def cycles(edges: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components of more than one node (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = {stack.pop()}
            while v not in component:
                component.add(stack.pop())
            if len(component) > 1:
                out.append(component)

    for v in list(edges):
        if v not in index:
            visit(v)
    return out


def top_level_units(found: list[set[str]]) -> list[set[str]]:
    """Cycles among flexlab's children, named as modules (``flexlab.config``, not ``flexlab (__init__)``)."""
    return [{m.replace(" (__init__)", "") for m in c} for c in found]


SOURCE = Source(ROOT)


def test_the_top_level_units_import_each_other_without_a_cycle():
    found = top_level_units(cycles(SOURCE.graph("flexlab")))
    assert not found, "import cycles between flexlab's packages:\n" + "\n".join(
        f"{sorted(c)}:\n{SOURCE.explain('flexlab', c)}" for c in found)


@pytest.mark.parametrize("package", sorted(p for p in SOURCE.packages() if p != "flexlab"))
def test_the_children_of_each_package_import_each_other_without_a_cycle(package):
    found = cycles(SOURCE.graph(package))
    assert not found, f"import cycles inside {package}:\n" + "\n".join(
        f"{sorted(c)}:\n{SOURCE.explain(package, c)}" for c in found)


def test_plumbing_and_shared_rendering_import_no_job_and_nothing_imports_a_command():
    """runs/ lies below every job and report/ is what the jobs draw with: neither imports a job (nor the
    API, which is made of jobs); no module imports a command module (``python -m`` runs them)."""
    for name in SOURCE.modules:
        targets = {t for t, _ in SOURCE.imported(name)}
        if name.startswith(("flexlab.runs", "flexlab.report")):
            assert not [t for t in targets if t.startswith(("flexlab.jobs", "flexlab.api"))], name
        assert not targets & COMMANDS, f"{name} imports a command module: {targets & COMMANDS}"


def test_imports_inside_functions_say_why():
    unexplained = [line for name in SOURCE.modules for line in SOURCE.unexplained_function_imports(name)]
    assert not unexplained, ("an import inside a function must say why it is not at the top (a comment on its "
                             "line or the line above):\n" + "\n".join(unexplained))


def test_the_check_finds_a_cycle_held_open_by_an_import_inside_a_function(tmp_path):
    """On a package made for the purpose: a.py imports b at the top, b imports a inside a function; the
    slice c imports its sibling d's name from the package's own __init__, which imports c."""
    files = {"flexlab/__init__.py": "", "flexlab/a.py": "from flexlab import b\n",
             "flexlab/b.py": "def f():\n    from flexlab.a import x\n",
             "flexlab/s/__init__.py": "from flexlab.s import c\nNAME = 1\n", "flexlab/s/c.py": "from flexlab.s import NAME\n",
             "flexlab/s/d.py": "import flexlab.s.c\n", "flexlab/e.py": "import flexlab.s.d\n"}
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    source = Source(tmp_path)
    assert source.imported("flexlab.a") == [("flexlab.b", 1)]
    assert source.imported("flexlab.b") == [("flexlab.a", 2)]
    assert top_level_units(cycles(source.graph("flexlab"))) == [{"flexlab.a", "flexlab.b"}]
    assert cycles(source.graph("flexlab.s")) == [{"flexlab.s (__init__)", "flexlab.s.c"}]
    assert source.unexplained_function_imports("flexlab.b") == ["flexlab/b.py:2: from flexlab.a import x"]
    assert "flexlab/b.py:2 imports flexlab.a" in source.explain("flexlab", {"flexlab.a", "flexlab.b"})


def documented_layers() -> dict[str, int]:
    """Each top-level unit's row in docs/extending.md's "Where things live" table (0: the top)."""
    text = (ROOT / "docs" / "extending.md").read_text().split("## Where things live", 1)[1]
    rows = [line for line in text.splitlines() if line.startswith("| `flexlab/")]
    layers = {}
    for number, row in enumerate(rows):
        for path in row.split("|")[1].replace("`", "").split(","):
            layers["flexlab." + path.strip().removeprefix("flexlab/").removesuffix("/").removesuffix(".py")] = number
    return layers


def test_each_package_imports_only_the_packages_above_it_in_the_documented_table():
    layers = documented_layers()
    commands = len(set(layers.values()))  # the command modules and the package's own __init__: below every row
    row = {**{c: commands for c in (*COMMANDS, "flexlab (__init__)")}, **layers}
    edges = SOURCE.graph("flexlab")
    assert set(edges) <= set(row), f"add to docs/extending.md's table: {sorted(set(edges) - set(row))}"
    upward = [f"{a} (row {row[a]}) imports {b} (row {row[b]})" for a, targets in edges.items() for b in targets
              if row[b] > row[a]]
    assert not upward, "imports against the documented layering:\n" + "\n".join(upward)
