"""Every public definition of flexlab says what it is and why, in a docstring.

Read from the source: each module-level function and class and each public method or property of a
class (a name not starting with ``_``), in every module under ``flexlab/``.
"""

from __future__ import annotations

import ast
from pathlib import Path

from tests.support import ROOT


def undocumented(root: Path) -> list[str]:
    """``path:line name`` of every public function, class, method or property under ``root/flexlab`` with
    no docstring."""
    missing = []

    def walk(node: ast.AST, path: Path, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and \
                    not child.name.startswith("_"):
                if ast.get_docstring(child) is None:
                    missing.append(f"{path.relative_to(root).as_posix()}:{child.lineno} {prefix}{child.name}")
                if isinstance(child, ast.ClassDef):
                    walk(child, path, f"{prefix}{child.name}.")

    for path in sorted((root / "flexlab").rglob("*.py")):
        walk(ast.parse(path.read_text(), str(path)), path, "")
    return missing


def test_every_public_definition_has_a_docstring():
    missing = undocumented(ROOT)
    assert not missing, "public definitions without a docstring:\n" + "\n".join(missing)


def test_the_check_finds_what_it_looks_for(tmp_path):
    """On a module made for the purpose: the undocumented public names are found, private ones and
    nested functions are not."""
    (tmp_path / "flexlab").mkdir()
    (tmp_path / "flexlab" / "m.py").write_text(
        'def f():\n    def inner():\n        pass\n\n\ndef _private():\n    pass\n\n\n'
        'class C:\n    """Documented."""\n\n    def method(self):\n        pass\n\n    @property\n'
        '    def p(self):\n        """Documented."""\n')
    assert undocumented(tmp_path) == ["flexlab/m.py:1 f", "flexlab/m.py:13 C.method"]
