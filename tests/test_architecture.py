"""The import rules of docs/architecture.md, and the observation table of docs/env.md, kept true."""

import ast
import pathlib
import re

import pytest

from vs_formation_env.observation import ObsLayout

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "vs_formation_env"


def layers_from_doc() -> dict[str, int]:
    """module -> layer, read from the table in docs/architecture.md (the doc is the rule)."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    out = {}
    for layer, modules in re.findall(r"^\| (\d) \| ([^|]+) \|", text, re.M):
        for name in re.findall(r"`(\w+)`", modules):
            out[name] = int(layer)
    return out


def imports_of(path: pathlib.Path, relative: bool = True) -> list[tuple[str, list[str], int]]:
    """``(package module, names, line)`` of every import of the package outside ``if TYPE_CHECKING:``
    blocks; ``relative=False`` leaves out relative imports (for code outside the package)."""
    tree = ast.parse(path.read_text())
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            skip.update(id(n) for n in ast.walk(node))
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.ImportFrom):
            names = [a.name for a in node.names]
            if node.level and not relative:
                continue
            if node.level:  # relative: within the package
                target = node.module.split(".")[0] if node.module else None
                if target is None:  # "from . import x"
                    out.extend((n, [], node.lineno) for n in names)
                else:
                    out.append((target, names, node.lineno))
            elif node.module and node.module.startswith("vs_formation_env"):
                parts = node.module.split(".")
                out.append((parts[1] if len(parts) > 1 else "__init__", names, node.lineno))
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("vs_formation_env"):
                    parts = a.name.split(".")
                    out.append((parts[1] if len(parts) > 1 else "__init__", [], node.lineno))
    return out


def test_every_module_has_a_layer():
    layers = layers_from_doc()
    modules = {p.stem for p in PACKAGE.glob("*.py")}
    assert modules == set(layers), f"not in the table: {modules - set(layers)}; gone: {set(layers) - modules}"


def test_modules_import_only_from_lower_layers():
    layers = layers_from_doc()
    bad = []
    for path in PACKAGE.glob("*.py"):
        mine = layers[path.stem]
        for target, _, line in imports_of(path):
            if target in layers and target != path.stem and layers[target] >= mine:
                bad.append(f"{path.name}:{line} imports {target} (layer {layers[target]} >= {mine})")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("folder", ["baselines", "train", "benchmarks"])
def test_outside_code_uses_public_names_only(folder):
    bad = []
    for path in (ROOT / folder).glob("*.py"):
        for target, names, line in imports_of(path, relative=False):
            private = [n for n in names if n.startswith("_")]
            if target.startswith("_") and target != "__init__":
                private.append(target)
            if private:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {private} from vs_formation_env.{target}")
    assert not bad, "\n".join(bad)


def test_the_package_never_imports_the_tools_built_on_it():
    for path in PACKAGE.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                assert node.module.split(".")[0] not in ("baselines", "train", "benchmarks"), path.name


def test_the_rule_catches_an_upward_import(tmp_path):
    """The checker is not vacuous: an import of a face from a kernel module is seen."""
    fake = tmp_path / "sim.py"
    fake.write_text("from .env import FormationParallelEnv\nif TYPE_CHECKING:\n    from .task import X\n")
    found = imports_of(fake)
    assert found == [("env", ["FormationParallelEnv"], 1)]
    assert layers_from_doc()["env"] > layers_from_doc()["sim"]


def test_docs_observation_table_is_the_layout():
    """Every row of docs/env.md's observation table is a row of ``ObsLayout.table()`` (defaults plus the options)."""
    text = (ROOT / "docs" / "env.md").read_text()
    section = text.split("## Observation", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| ([\d-]+) \| (\w+) \| (.+?) \| (.+?) \|$", section, re.M)
    readme = {(idx, name) for idx, name, _, _ in rows}
    layout = {(idx, name) for idx, name, _, _ in ObsLayout(include_c1_action=True, dynamics=True).table()}
    assert readme == layout, f"docs/env.md only: {readme - layout}; layout only: {layout - readme}"


def kernels_of(path: pathlib.Path) -> list[ast.FunctionDef]:
    """The functions of a module compiled by ``_jit.jit`` or ``_jit.jit_parallel``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.FunctionDef):
            names = {getattr(d, "id", getattr(d, "attr", None)) for d in node.decorator_list}
            if names & {"jit", "jit_parallel"}:
                out.append(node)
    return out


MAX_KERNEL_PARAMETERS = 16


def test_no_kernel_takes_more_than_16_parameters():
    """Kernels take named bundles (``SimArrays``, ``RecordArrays``, ``C1Arrays``, ...), not long
    positional lists."""
    found = [(p.name, k.name, len(k.args.args)) for p in PACKAGE.glob("*.py") for k in kernels_of(p)]
    assert len(found) > 30  # the scan sees the kernels
    wide = [f"{m}:{k} takes {n}" for m, k, n in found if n > MAX_KERNEL_PARAMETERS]
    assert not wide, "\n".join(wide)


def _writes_through_an_attribute_in_prange(kernel: ast.FunctionDef) -> list[int]:
    """Lines where the body of a ``prange`` loop assigns to an item of an attribute
    (``record.t[b] = ...``): numba's parfor loses such a write (a local alias keeps it)."""
    lines = []
    for loop in ast.walk(kernel):
        is_prange = isinstance(loop, ast.For) and getattr(getattr(loop.iter, "func", None), "id", "") == "prange"
        if not is_prange:
            continue
        for node in ast.walk(loop):
            targets = node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)]
            for target in targets:
                for t in target.elts if isinstance(target, ast.Tuple) else [target]:
                    if isinstance(t, ast.Subscript) and isinstance(t.value, ast.Attribute):
                        lines.append(node.lineno)
    return lines


def test_parallel_kernels_write_through_locals_only():
    bad = [
        f"{p.name}:{line} ({k.name})"
        for p in PACKAGE.glob("*.py")
        for k in kernels_of(p)
        for line in _writes_through_an_attribute_in_prange(k)
    ]
    assert not bad, "unpack the bundle into locals before the prange loop:\n" + "\n".join(bad)


def test_the_prange_rule_catches_an_attribute_write(tmp_path):
    fake = tmp_path / "k.py"
    fake.write_text(
        "@jit_parallel\ndef k(record):\n    for b in prange(3):\n        record.t[b] = 1.0\n"
        "        x = record.t[b]\n@jit\ndef wide(" + ", ".join(f"a{i}" for i in range(17)) + "):\n    pass\n"
    )
    kernels = kernels_of(fake)
    assert [k.name for k in kernels] == ["k", "wide"]
    assert _writes_through_an_attribute_in_prange(kernels[0]) == [4]
    assert len(kernels[1].args.args) > MAX_KERNEL_PARAMETERS


def test_noise_stream_ids_are_distinct_across_the_package():
    """A new disturbance defines its ``STREAM_*`` id beside its use (docs/architecture.md); two
    kinds of draw on one id would be correlated."""
    ids: dict[int, str] = {}
    for path in PACKAGE.glob("*.py"):
        for node in ast.parse(path.read_text()).body:
            if not isinstance(node, ast.Assign):
                continue
            for target in node.targets:
                names = target.elts if isinstance(target, ast.Tuple) else [target]
                values = node.value.elts if isinstance(node.value, ast.Tuple) else [node.value]
                for name, value in zip(names, values, strict=False):
                    n = getattr(name, "id", "")
                    if n.startswith("STREAM_") and n != "STREAM_ITEMS" and isinstance(value, ast.Constant):
                        assert value.value not in ids, f"{path.name}: {n} reuses the id of {ids[value.value]}"
                        ids[value.value] = f"{path.name}:{n}"
    assert len(ids) >= 4, ids  # the scan sees the streams of disturbances.py


#: The faces: each wraps a FormationCore for one API, built by faces.build_face.
FACES = {"env", "gym_env", "sb3_vec_env", "gym_vector_env"}


def test_no_face_imports_another_face():
    layers = layers_from_doc()
    assert FACES <= set(layers)
    bad = [
        f"{name}.py:{line} imports {target}"
        for name in FACES
        for target, _, line in imports_of(PACKAGE / f"{name}.py")
        if target in FACES and target != name
    ]
    assert not bad, "\n".join(bad)
    assert {layers[f] for f in FACES} == {max(layers[f] for f in FACES)}  # one layer: none sits on another
