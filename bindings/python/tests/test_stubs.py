"""The type stubs (_isam.pyi) agree with the compiled module: mypy's stubtest when mypy is
installed (the [test] extra installs it), and always an ast-based check of names and parameters."""

import ast
import importlib.util
import inspect
import os
import subprocess
import sys

import pytest

import isam
import isam._isam as ext

STUB = os.path.join(os.path.dirname(isam.__file__), "_isam.pyi")


def _stub_tree() -> ast.Module:
    with open(STUB) as f:
        return ast.parse(f.read())


def _params(fn: ast.FunctionDef) -> list:
    a = fn.args
    names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
    if a.vararg:
        names.append("*" + a.vararg.arg)
    if a.kwarg:
        names.append("**" + a.kwarg.arg)
    return [n for n in names if n not in ("self", "cls")]


def _runtime_params(obj) -> list:
    sig = inspect.signature(obj)
    out = []
    for p in sig.parameters.values():
        if p.name in ("self", "cls", "$self", "$cls"):
            continue
        prefix = {inspect.Parameter.VAR_POSITIONAL: "*", inspect.Parameter.VAR_KEYWORD: "**"}.get(p.kind, "")
        out.append(prefix + p.name)
    return out


def test_stub_names_match_runtime():
    tree = _stub_tree()
    stub_names = set()
    for node in tree.body:
        if isinstance(node, (ast.ClassDef, ast.FunctionDef)):
            stub_names.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            stub_names.add(node.target.id)
    public = {n for n in dir(ext) if not n.startswith("_")}
    assert public - stub_names == set(), "in the module, missing from the stub"
    assert {n for n in stub_names if not n.startswith("_")} - public == set(), "in the stub, missing at runtime"
    assert set(ext.__all__) <= set(isam.__all__)


def test_stub_signatures_match_runtime():
    tree = _stub_tree()
    checked = 0
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            rt = _runtime_params(getattr(ext, node.name))
            if node.name == "optimize":  # **params at runtime, spelled out in the stub and the text signature
                assert rt == _params(node)
                continue
            assert _params(node) == rt, node.name
            checked += 1
        elif isinstance(node, ast.ClassDef):
            cls = getattr(ext, node.name)
            for item in node.body:
                if not isinstance(item, ast.FunctionDef):
                    continue
                assert hasattr(cls, item.name), f"{node.name}.{item.name}"
                is_property = any(isinstance(d, ast.Name) and d.id == "property" for d in item.decorator_list)
                if is_property:
                    assert isinstance(inspect.getattr_static(cls, item.name), property) or not callable(getattr(cls, item.name))
                    continue
                if item.name in ("__mul__", "__rmul__", "__getnewargs__", "__len__"):
                    continue
                target = cls if item.name == "__new__" else getattr(cls, item.name)
                if item.name == "__new__" and node.name == "Isam":
                    # **params at runtime; the stub and the text signature spell out every IsamParams field
                    assert _runtime_params(cls) == _params(item)
                    defaults = {a.arg: ast.literal_eval(d) for a, d in zip(item.args.kwonlyargs, item.args.kw_defaults)}
                    assert defaults == ext.Isam.default_params()
                    continue
                assert _params(item) == _runtime_params(target), f"{node.name}.{item.name}"
                checked += 1
    assert checked > 80


def test_optimize_stub_defaults_are_the_rust_defaults():
    fn = next(n for n in _stub_tree().body if isinstance(n, ast.FunctionDef) and n.name == "optimize")
    assert fn.args.kwarg is None
    defaults = {a.arg: ast.literal_eval(d) for a, d in zip(fn.args.kwonlyargs, fn.args.kw_defaults)}
    assert defaults == isam.default_batch_params()


@pytest.mark.skipif(importlib.util.find_spec("mypy") is None, reason="mypy not installed")
def test_mypy_stubtest():
    # isam.gtsam imports only with gtsam installed: the whole package then, else the compiled module
    module = "isam" if importlib.util.find_spec("gtsam") is not None else "isam._isam"
    r = subprocess.run([sys.executable, "-m", "mypy.stubtest", module, "--ignore-missing-stub"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
