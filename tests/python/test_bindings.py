"""The binding layer itself: the typed stub (`quadrig/_core.pyi`) against
the module, help() showing typed signatures, defaults shown == defaults used,
one order for parent pairs, Joint objects and the serde views."""

import ast
import inspect
import json
import pathlib
import pydoc
import re
import subprocess
import sys

import numpy as np
import pytest
import quadrig
from quadrig import _core

STUB = pathlib.Path(quadrig.__file__).with_name("_core.pyi")


def _stub():
    """name -> FunctionDef for functions and "Class.method"; class -> set of
    public member names."""
    tree = ast.parse(STUB.read_text())
    funcs, classes = {}, {}
    for node in tree.body:
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            CONSTANTS.add(node.target.id)
        elif isinstance(node, ast.FunctionDef):
            funcs[node.name] = node
        elif isinstance(node, ast.ClassDef):
            members = set()
            for m in node.body:
                if isinstance(m, ast.FunctionDef):
                    members.add(m.name)
                    funcs[f"{node.name}.{m.name}"] = m
            classes[node.name] = members
    return funcs, classes


CONSTANTS: set[str] = set()
FUNCS, CLASSES = _stub()


def _runtime(key):
    obj = _core
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


def _params(fn, method):
    """[(name, annotation source, default source or None)] of a FunctionDef,
    keyword-only parameters (after ``*``) included."""
    a = fn.args
    args = a.args[1:] if method else a.args
    defaults = [None] * (len(args) - len(a.defaults)) + list(a.defaults)
    return [
        (
            arg.arg,
            ast.unparse(arg.annotation) if arg.annotation else None,
            None if d is None else ast.unparse(d),
        )
        for arg, d in zip(args + a.kwonlyargs, defaults + a.kw_defaults, strict=True)
    ]


# Functions and methods that take arguments: their docstring starts with the
# typed signature (help() on a builtin cannot show annotations otherwise).
TYPED = sorted(
    k
    for k, fn in FUNCS.items()
    if not k.split(".")[-1].startswith("__")
    and not any(getattr(d, "id", None) == "property" for d in fn.decorator_list)
    and len(_params(fn, "." in k)) > 0
)


def test_every_public_name_is_typed_and_exported():
    public = {n for n in dir(_core) if not n.startswith("_")}
    stubbed = {n for n in FUNCS if "." not in n} | set(CLASSES) | CONSTANTS
    assert public <= stubbed, public - stubbed
    assert public <= set(quadrig.__all__), public - set(quadrig.__all__)
    for name in quadrig.__all__:
        assert getattr(quadrig, name) is getattr(_core, name)
    for cls, members in CLASSES.items():
        if cls == "Cancelled":
            continue
        have = {n for n in dir(getattr(_core, cls)) if not n.startswith("_")}
        assert have == {m for m in members if not m.startswith("_")}, cls


def test_stubtest_finds_the_stub_true_to_the_module(tmp_path):
    """mypy's stubtest: every name, signature, default and property of the
    built module against `_core.pyi` (aliases only the stub has allowed)."""
    allow = pathlib.Path(__file__).with_name("stubtest-allowlist.txt")
    cmd = [sys.executable, "-m", "mypy.stubtest", "quadrig._core", "--allowlist", str(allow)]
    run = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr


@pytest.mark.parametrize("key", TYPED)
def test_docstring_signature_is_the_stub_signature(key):
    method = "." in key
    doc = inspect.getdoc(_runtime(key))
    first = " ".join(doc.split("\n\n")[0].split())
    name = key.split(".")[-1]
    assert first.startswith(f"{name}("), first
    parsed = ast.parse(f"def {first.replace('( ', '(')}: pass").body[0]
    assert _params(parsed, False) == _params(FUNCS[key], method)
    assert ast.unparse(parsed.returns) == ast.unparse(FUNCS[key].returns)


@pytest.mark.parametrize("key", TYPED)
def test_text_signature_defaults_are_the_stub_defaults(key):
    sig = inspect.signature(_runtime(key))
    params = sig.parameters.values()
    got = [(p.name, None if p.default is p.empty else repr(p.default)) for p in params]
    if "." in key:
        got = got[1:] if got and got[0][0] == "self" else got
    want = [(n, d) for n, _, d in _params(FUNCS[key], "." in key)]
    assert got == want


def test_help_shows_typed_signatures():
    text = pydoc.render_doc(quadrig, renderer=pydoc.plaintext)
    for needle in (
        "fit_segment(positions: Positions, model: Model = 'quadratic'",
        "fit_body(positions: Positions, labels: Sequence[str],",
        "parents: Iterable[tuple[str, str]] | Mapping[str, str] | None = None,",
        "synthetic_chain(kind: ChainKind = 'leg', frames: int = 400,",
        "read(path: StrPath) -> Capture",
        "rig(name: str = 'quadrig', rate: float = 100.0,",
        "class Joint",
    ):
        assert needle in text, needle


def test_defaults_shown_are_the_defaults_used():
    cube = quadrig.synthetic_cube(frames=8, seed=2)["positions"]
    d = quadrig.fit_segment(cube).to_dict()
    sig = inspect.signature(quadrig.fit_segment).parameters
    for name in ("model", "frame", "volume", "bound"):
        assert d[name] == sig[name].default, name
    assert sig["regularization"].default is None and d["regularization"] == "auto"
    c = quadrig.synthetic_chain()
    sig = inspect.signature(quadrig.synthetic_chain).parameters
    assert c["positions"].shape[0] == sig["frames"].default
    assert c["rate"] == sig["rate"].default


@pytest.fixture(scope="module")
def leg():
    return quadrig.synthetic_chain(kind="leg", frames=80, noise=0.2, seed=4)


def test_parent_pairs_are_parent_child_in_every_form(leg):
    pairs = [("pelvis", "thigh"), ("thigh", "shank")]
    fit = lambda parents: quadrig.fit_body(  # noqa: E731
        leg["positions"], leg["labels"], parents=parents, model="rigid"
    )
    bodies = [
        fit(pairs),
        fit([list(p) for p in pairs]),
        fit(tuple(pairs)),
        fit({"thigh": "pelvis", "shank": "thigh"}),  # the documented {child: parent} form
    ]
    for b in bodies:
        assert b.tree == pairs and b.root == "pelvis"
        assert b.to_dict()["tree"] == [list(p) for p in pairs]
    # The order matters: the reversed pairs make the shank the root.
    rev = fit([(c, p) for p, c in pairs])
    assert rev.root == "shank" and rev.tree == [("shank", "thigh"), ("thigh", "pelvis")]


def test_joints_are_objects_and_their_dict_is_the_report_entry(leg):
    b = quadrig.fit_body(leg["positions"], leg["labels"], model="rigid", units="mm")
    report = b.to_dict()
    assert json.loads(json.dumps(report)) == report
    assert len(b.joints) == len(report["joints"]) == 2
    for j, entry in zip(b.joints, report["joints"], strict=True):
        assert isinstance(j, quadrig.Joint)
        assert re.match(r"Joint\(parent=\"\w+\", child=\"\w+\", kind=", repr(j))
        d = j.to_dict()
        centres = d.pop("centre_world")
        assert d == entry
        np.testing.assert_allclose(np.array(centres, dtype=float), j.centre_world)
        assert (j.parent, j.child, j.name) == (entry["parent"], entry["child"], entry["name"])
        assert j.residual_mm == pytest.approx(entry["residual_mm"])
        np.testing.assert_array_equal(j.centre_parent, entry["centre_parent"])
    with pytest.raises(AttributeError):
        b.joints[0].child = "x"


def test_report_keys_the_addon_and_cli_read(leg):
    b = quadrig.fit_body(leg["positions"], leg["labels"], units="mm")
    r = b.to_dict()
    assert set(r) == {
        "segments",
        "segment_names",
        "joints",
        "root",
        "tree",
        "edges",
        "warnings",
        "units",
    }
    assert r["segment_names"] == b.segment_names and set(r["segments"]) == set(b.segment_names)
    for name, seg in r["segments"].items():
        fit = b.segments[name]
        assert seg["error_percent"] == fit.error_percent
        assert seg["converged"] == fit.converged and seg["iterations"] == fit.iterations
        assert seg["markers"] == b.segment(name)["markers"]
        assert seg["frames"] == b.frames
        assert set(seg["coefficients"]) == set(quadrig.COEFFICIENT_NAMES)
    assert r["units"] == "mm"


def test_segment_fit_dict_is_the_numpy_view_as_lists():
    cube = quadrig.synthetic_cube(frames=10, seed=5)["positions"]
    f = quadrig.fit_segment(cube, regularization=0.01, frame="first")
    d = f.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert (d["frame"], d["regularization"], d["model"]) == ("first", 0.01, "quadratic")
    np.testing.assert_array_equal(np.array(d["rotations"]), f.rotations)
    np.testing.assert_array_equal(np.array(d["coefficients"]), f.coefficients)
    np.testing.assert_array_equal(np.array(d["rest_shape"]), f.rest_shape)
    assert d["valid"] == f.valid.tolist() and d["summary"] == f.summary
