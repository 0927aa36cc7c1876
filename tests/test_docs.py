"""The documents that ship in docs/ against the code they describe.

docs/config.md: its key tables ("## Every key") list exactly the keys mmac/config.py
accepts, grouped by the table they belong to, and every TOML block in it is valid TOML;
the blocks that are complete configurations load with ``load_config``. The accepted
keys are read from config.py's source (its key constants and every ``_Table`` /
``.table`` call), so a key added to the parser without its line in the doc fails here.

docs/conventions.md: every anchor cited as ``docs/conventions.md#<anchor>`` anywhere in
the repository exists, and nothing cites the unshipped SPEC.
"""

from __future__ import annotations

import ast
import contextlib
import math
import re
import sys
from pathlib import Path

import pytest

import mmac.config

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
CONFIG_DOC = ROOT / "docs" / "config.md"
CONVENTIONS = ROOT / "docs" / "conventions.md"
CONFIG_SRC = Path(mmac.config.__file__)
#: the parser's sources: config.py and the value checks it imports (config_values.py)
CONFIG_SOURCES = (CONFIG_SRC, CONFIG_SRC.with_name("config_values.py"), CONFIG_SRC.with_name("config_plant.py"),
                  CONFIG_SRC.with_name("config_estimates.py"))


# ---------------------------------------------------------------- the parser's keys
def _constants(tree: ast.Module) -> dict[str, object]:
    """Module-level assignments of literal tuples/dicts of strings (the key constants)."""
    out = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            try:
                out[node.targets[0].id] = _literal(node.value, out)
            except ValueError:
                pass
    return out


def _literal(node, consts):
    """A tuple of key names (or a dict of them) from a literal, a constant's name, a
    subscript of a dict constant, or a tuple with starred constants."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.Name) and node.id in consts:
        return consts[node.id]
    if isinstance(node, (ast.Tuple, ast.List)):
        items = []
        for elt in node.elts:
            if isinstance(elt, ast.Starred):
                items.extend(_literal(elt.value, consts))
            else:
                value = _literal(elt, consts)
                if not isinstance(value, str):
                    raise ValueError(ast.dump(elt))
                items.append(value)
        return tuple(items)
    if isinstance(node, ast.Dict):
        return {_literal(k, consts): _literal(v, consts) for k, v in zip(node.keys, node.values)}
    if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name) and isinstance(consts.get(node.value.id), dict):
        table = consts[node.value.id]
        key = node.slice
        if isinstance(key, ast.Constant) and key.value in table:
            return table[key.value]
        return tuple(dict.fromkeys(k for keys in table.values() for k in keys))  # any key of the dict
    raise ValueError(ast.dump(node))


def _path(node) -> str | None:
    """A table path from a string or f-string (``f"models[{i}]"`` → ``models[]``); None
    when it depends on a variable in any other way."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr):
        text = "".join(v.value if isinstance(v, ast.Constant) else "\0" for v in node.values).replace("[\0]", "[]")
        return None if "\0" in text else text
    return None


def parser_key_sets() -> list[tuple[str | None, frozenset[str], int]]:
    """(table path or None, allowed keys, line) of every key check in the parser's sources."""
    trees = [ast.parse(src.read_text(encoding="utf-8")) for src in CONFIG_SOURCES]
    consts = {}
    for tree in trees:  # a key constant may be defined in one source and used in another
        consts.update(_constants(tree))
    found = []
    for tree in trees:
        found += _key_sets(tree, consts)
    return found


def _key_sets(tree, consts) -> list[tuple[str | None, frozenset[str], int]]:
    found = []
    generic = set()  # the _Table class's own methods forward `allowed` unchanged
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef) and node.name in ("_Table", "Table"):
            generic |= {id(n) for n in ast.walk(node)}
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call) or id(node) in generic:
            continue
        f, call_args = node.func, list(node.args)
        if call_args and (isinstance(call_args[0], ast.Name) and call_args[0].id in ("_Table", "Table")
                          or isinstance(call_args[0], ast.Attribute) and call_args[0].attr == "table"):
            f, call_args = call_args[0], call_args[1:]  # a call through a wrapper, A(_Table, data, path, keys)
        if isinstance(f, ast.Name) and f.id in ("_Table", "Table"):
            args = call_args + [kw.value for kw in node.keywords if kw.arg in ("data", "path", "allowed")]
            if len(args) < 3:
                raise AssertionError(f"config.py line {node.lineno}: a _Table call without its allowed keys")
            path, allowed = _path(args[1]), args[2]
        elif isinstance(f, ast.Attribute) and f.attr == "table":
            receiver = f.value
            is_top = (isinstance(receiver, ast.Name) and receiver.id == "top") or (
                isinstance(receiver, ast.Attribute) and receiver.attr == "top")
            if len(call_args) < 2:
                continue  # not a _Table.table call
            path = _path(call_args[0]) if is_top else None
            allowed = call_args[1]
        else:
            continue
        try:
            keys = _literal(allowed, consts)
        except ValueError:
            if isinstance(allowed, ast.Name) and isinstance(f, ast.Attribute):
                continue  # a loop over tables that are read with literal keys elsewhere (check_tables)
            if isinstance(allowed, ast.Tuple) and any(isinstance(e, ast.Starred) for e in allowed.elts):
                continue  # [controller]: the keys of the registered kind (test_config_doc_lists_every_kind)
            raise AssertionError(f"config.py line {node.lineno}: cannot read the allowed keys {ast.unparse(allowed)}; "
                                 "make them a literal tuple or a module constant") from None
        found.append((path, frozenset(keys), node.lineno))
    return found


# ---------------------------------------------------------------- the doc's keys
def _section(text: str, heading: str) -> str:
    start = text.index(heading)
    nxt = re.search(r"^## ", text[start + len(heading):], flags=re.MULTILINE)
    return text[start: start + len(heading) + nxt.start()] if nxt else text[start:]


def doc_keys() -> dict[str, set[str]]:
    """{table path: its keys} from the first column of docs/config.md's key tables."""
    section = _section(CONFIG_DOC.read_text(encoding="utf-8"), "## Every key")
    groups: dict[str, set[str]] = {}
    for path in re.findall(r"^\| `([^`]+)` \|", section, flags=re.MULTILINE):
        parent, _, key = path.rpartition(".")
        groups.setdefault(parent, set()).add(key)
    return groups


def test_extraction_sees_the_parser():
    """The source reading finds the top-level keys and a key check per table."""
    sets = parser_key_sets()
    top = [keys for path, keys, _ in sets if path == ""]
    assert top and "t_final" in top[0] and "models" in top[0]
    assert len(sets) >= 12, sets


def test_config_doc_lists_every_key_the_parser_accepts():
    sets = parser_key_sets()
    groups = doc_keys()
    accepted = set().union(*(keys for _, keys, _ in sets))
    documented = set().union(*groups.values())
    assert accepted - documented == set(), f"keys the parser accepts but docs/config.md does not list: {sorted(accepted - documented)}"
    assert documented - accepted == set(), f"keys docs/config.md lists but the parser rejects: {sorted(documented - accepted)}"
    by_path: dict[str, set[str]] = {}
    for path, keys, _ in sets:
        if path is not None:
            by_path.setdefault(path, set()).update(keys)
    for path, keys in by_path.items():
        assert groups.get(path) == keys, f"table '{path or 'top level'}': parser {sorted(keys)}, docs {sorted(groups.get(path, []))}"
    doc_sets = [frozenset(g) for g in groups.values()]
    for path, keys, line in sets:
        if path is None:  # a table whose path is computed: some documented table has exactly its keys
            assert keys in doc_sets, f"config.py line {line}: keys {sorted(keys)} are not one table in docs/config.md"


def toml_blocks() -> list[str]:
    return re.findall(r"^```toml\n(.*?)^```", CONFIG_DOC.read_text(encoding="utf-8"), flags=re.MULTILINE | re.DOTALL)


def _complete(data: dict) -> bool:
    return {"arm", "trajectory", "models", "t_final"} <= set(data)


def test_config_doc_toml_blocks_are_valid_toml():
    blocks = toml_blocks()
    assert len(blocks) >= 4
    for block in blocks:
        tomllib.loads(block)
    assert sum(_complete(tomllib.loads(b)) for b in blocks) >= 3


def _complete_blocks() -> list[str]:
    out = []
    for block in toml_blocks():
        try:
            if _complete(tomllib.loads(block)):
                out.append(block)
        except tomllib.TOMLDecodeError:
            pass  # test_config_doc_toml_blocks_are_valid_toml names it
    return out


@pytest.mark.parametrize("index", range(len(_complete_blocks())))
def test_config_doc_complete_examples_load(index, tmp_path):
    block = _complete_blocks()[index]
    data = tomllib.loads(block)
    path = tmp_path / f"doc_example_{index}.toml"
    path.write_text(block, encoding="utf-8")
    clipped = "clipped" in block  # the example says its initial estimates lie outside their box
    with pytest.warns(UserWarning, match="clipped") if clipped else contextlib.nullcontext():
        run = mmac.config.load_config(path)
    assert run.t_final == data["t_final"]
    tables = data["models"] if isinstance(data["models"], list) else [data["models"]]
    assert len(run.labels) == sum(math.prod(len(v) for v in t.get("grid", {}).values()) for t in tables)  # a grid: its cells
    with pytest.warns(UserWarning, match="clipped") if clipped else contextlib.nullcontext():
        again = mmac.config.parse_config(data, base_dir=tmp_path)
    assert again.t_final == run.t_final and again.labels == run.labels


def test_config_doc_examples_said_to_be_a_shipped_file_are_that_file():
    """A block introduced as "(`examples/NAME.toml`)" is that file's tables (config.md's
    UR5 had drifted from examples/ur5.toml: s_hat lines the file no longer has, no Γ_D, Γ_C)."""
    text = (ROOT / "docs" / "config.md").read_text(encoding="utf-8")
    found = re.findall(r"\(`(examples/[\w/]+\.toml)`\)[^`]*?```toml\n(.*?)```", text, re.S)
    assert found
    for name, block in found:
        assert tomllib.loads(block) == tomllib.loads((ROOT / name).read_text()), name


# ---------------------------------------------------------------- conventions
def _anchors(path: Path) -> set[str]:
    return set(re.findall(r'<a id="([^"]+)"></a>', path.read_text(encoding="utf-8")))


def _shipped_files():
    for folder in ("mmac", "tests", "examples", "benchmarks", "docs"):
        for p in (ROOT / folder).rglob("*"):
            if p.suffix in (".py", ".md", ".toml") and p.is_file():
                yield p
    yield ROOT / "README.md"


def test_conventions_anchors_cited_exist():
    anchors = _anchors(CONVENTIONS)
    listed = set(re.findall(r"^\| \[`#([^`]+)`\]\(#\1\) \|", CONVENTIONS.read_text(encoding="utf-8"), flags=re.MULTILINE))
    assert listed == anchors, f"the anchor list at the top and the anchors differ: {sorted(listed ^ anchors)}"
    for p in _shipped_files():
        for anchor in re.findall(r"conventions\.md#([A-Za-z0-9_-]+)", p.read_text(encoding="utf-8")):
            assert anchor in anchors, f"{p.relative_to(ROOT)} cites docs/conventions.md#{anchor}, which does not exist"


def test_config_doc_links_exist():
    text = CONFIG_DOC.read_text(encoding="utf-8")
    own = _anchors(CONFIG_DOC)
    for anchor in re.findall(r"\]\(#([A-Za-z0-9_-]+)\)", text):
        assert anchor in own, anchor
    for anchor in re.findall(r"conventions\.md#([A-Za-z0-9_-]+)", text):
        assert anchor in _anchors(CONVENTIONS), anchor


def test_library_cites_no_spec():
    """mmac cites docs/ or the thesis, never the SPEC digest (it does not ship)."""
    offenders = []
    for p in sorted((ROOT / "mmac").rglob("*.py")):
        for k, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1):
            if re.search(r"\bSPEC\b", line):
                offenders.append(f"{p.name}:{k}: {line.strip()}")
    assert not offenders, "\n".join(offenders)


def test_config_doc_lists_every_kind():
    """Every registered [controller] kind is a row of docs/config.md's kinds table, with
    its options and whether it needs [[models]]."""
    from mmac.control import registry

    text = CONFIG_DOC.read_text(encoding="utf-8")
    rows = {m.group(1): m.group(0) for m in re.finditer(r'^\| "([a-z0-9-]+)" \| (required|optional) \|.*$', text, re.M)}
    assert set(rows) == set(registry.KINDS), sorted(set(rows) ^ set(registry.KINDS))
    for name, k in registry.KINDS.items():
        assert ("| required |" in rows[name]) == k.needs_models, name
        for option in k.options:
            assert f"`{option}`" in rows[name], (name, option)


def test_every_subpackage_ships():
    """A non-editable install ships exactly the packages pyproject.toml lists: every folder
    of mmac/ with an __init__.py must be one (mmac.control was missing once, and only the
    installed CI run saw it)."""
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "mmac").rglob("__init__.py")
             if "__pycache__" not in p.parts}
    assert found <= listed, sorted(found - listed)
