"""Rules of the code base that reading the source can check."""
from __future__ import annotations

import ast
from pathlib import Path

from antislip_ros.core import control

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = (ROOT / "antislip_ros", ROOT / "msg_defs")
REGISTRY = {ROOT / "antislip_ros" / "core" / "control.py",
            ROOT / "antislip_ros" / "core" / "strategies.py"}
"""Where the strategy records live: the one place a strategy may be named in code."""


def _sources():
    for package in PACKAGES:
        for path in sorted(package.rglob("*.py")):
            yield path, ast.parse(path.read_text(encoding="utf-8"))


def _self_attributes_set(function) -> set[str]:
    names = set()
    for node in ast.walk(function):
        targets = {ast.Assign: lambda n: n.targets, ast.AugAssign: lambda n: [n.target],
                   ast.AnnAssign: lambda n: [n.target]}.get(type(node), lambda n: [])(node)
        for target in targets:
            for e in ast.walk(target):
                if isinstance(e, ast.Attribute) and isinstance(e.value, ast.Name) \
                        and e.value.id == "self":
                    names.add(e.attr)
    return names


def _methods_called_on_self(function) -> set[str]:
    return {n.func.attr for n in ast.walk(function)
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)
            and isinstance(n.func.value, ast.Name) and n.func.value.id == "self"}


def test_every_attribute_is_born_in_init():
    """An attribute is set first in ``__init__`` or in a method that ``__init__`` calls."""
    late = []
    for path, tree in _sources():
        for cls in (n for n in ast.walk(tree) if isinstance(n, ast.ClassDef)):
            methods = {f.name: f for f in cls.body if isinstance(f, ast.FunctionDef)}
            if "__init__" not in methods:
                continue
            init = methods["__init__"]
            born = _self_attributes_set(init)
            for name in _methods_called_on_self(init) & set(methods):
                born |= _self_attributes_set(methods[name])
            for name, method in methods.items():
                for attr in sorted(_self_attributes_set(method) - born):
                    late.append(f"{path.relative_to(ROOT)}: {cls.name}.{name} sets self.{attr}")
    assert not late, "\n".join(late)


def test_no_strategy_is_named_in_code_outside_its_record():
    """Code asks the strategy's record; it never compares with a strategy's name."""
    named = []
    for path, tree in _sources():
        if path in REGISTRY:
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Compare):
                for operand in (node.left, *node.comparators):
                    if isinstance(operand, ast.Constant) and operand.value in control.STRATEGIES:
                        named.append(f"{path.relative_to(ROOT)}:{node.lineno} {operand.value!r}")
    assert not named, "\n".join(named)


def test_a_test_module_holds_tests_and_a_helper_is_not_named_test():
    """``test/test_*.py`` are the modules pytest collects: each defines a test; the helpers
    beside them (processes, fixtures' code) are named otherwise."""
    empty = []
    for path in sorted((ROOT / "test").glob("test_*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        if not any(isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))
                   and n.name.lower().startswith("test") for n in tree.body):
            empty.append(path.name)
    assert not empty, f"no test in {empty}: a helper module is not named test_*"
