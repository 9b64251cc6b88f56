"""Load scenarios: packaged names or YAML paths, ``layout_file`` references, dotted overrides.

Every failure is a ``ScenarioError`` whose message names the file, the dotted field path and the
offending value, so the command line can print one line instead of a traceback.
"""

from __future__ import annotations

import copy
import math
import reprlib
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from scenarios.schema import LAYOUT_TAGS, Scenario
from sim.layout import LayoutError

SCENARIO_DIR = Path(__file__).resolve().parent  # packaged scenario YAML files live here
SWEEP_DIR = SCENARIO_DIR / "sweeps"


_LAYOUT_SOURCES: dict[str, str] = {}  # scenario file -> its layout_file, for error messages
# A YAML document may hold at most this many nodes with its aliases expanded: anchors stay
# usable, an alias bomb (a billion nodes from a few lines) is refused before anything walks it.
MAX_YAML_NODES = 2_000_000
_SHORT = reprlib.Repr()
_SHORT.maxstring = _SHORT.maxother = 60
_SHORT.maxlist = _SHORT.maxtuple = _SHORT.maxdict = 4
_SHORT.maxlevel = 2


class ScenarioError(ValueError):
    """A scenario that cannot be loaded: the message names the file, the field path and the value."""


def list_scenarios() -> list[str]:
    """Names of the packaged scenarios (``scenarios/<name>.yaml``), sorted."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def scenario_path(name_or_path: str | Path) -> Path:
    """The YAML file for a packaged name or a path; an unknown name lists the available ones."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists() or len(p.parts) > 1:
        if not p.is_file():
            raise ScenarioError(f"{p}: no such scenario file")
        return p
    candidate = SCENARIO_DIR / f"{name_or_path}.yaml"
    if not candidate.is_file():
        raise ScenarioError(
            f"unknown scenario {str(name_or_path)!r}; available: {', '.join(list_scenarios())}"
        )
    return candidate


def read_yaml(path: Path) -> Any:
    """Parse a YAML file; syntax errors name the file, line and column."""
    try:
        text = path.read_text()
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read: {e.strerror or e}") from None
    try:
        loader = yaml.SafeLoader(text)
        try:
            node = loader.get_single_node()
            if node is None:
                return None
            n = expanded_size(node)
            if n > MAX_YAML_NODES:
                raise ScenarioError(f"{path}: {n:.3g} YAML nodes once aliases are expanded (limit {MAX_YAML_NODES:,}): "
                                    "an alias bomb, or anchors reused far too often")
            return loader.construct_document(node)
        finally:
            loader.dispose()
    except yaml.MarkedYAMLError as e:  # a syntax error: where it is
        mark = e.problem_mark or e.context_mark
        where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark is not None else str(path)
        raise ScenarioError(f"{where}: malformed YAML: {e.problem or str(e).splitlines()[0]}") from None
    except yaml.YAMLError as e:
        raise ScenarioError(f"{path}: malformed YAML: {str(e).splitlines()[0]}") from None


def expanded_size(node: yaml.Node) -> int:
    """Nodes in a composed YAML document with every alias expanded (shared nodes counted once per
    use), computed over the distinct nodes only."""
    sizes: dict[int, int] = {}
    order: list[yaml.Node] = []
    stack = [node]
    while stack:  # post-order without recursion: a deep document cannot overflow the stack
        n = stack.pop()
        if id(n) in sizes:
            continue
        sizes[id(n)] = -1
        order.append(n)
        stack.extend(_children(n))
    for n in reversed(order):
        sizes[id(n)] = 1 + sum(sizes[id(c)] for c in _children(n))
    return sizes[id(node)]


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [x for kv in node.value for x in kv]
    return []


def load_raw(name_or_path: str | Path) -> tuple[dict, Path]:
    """The scenario file as a dict with ``layout_file`` inlined under ``layout``, and its path."""
    path = scenario_path(name_or_path)
    raw = read_yaml(path)
    if not isinstance(raw, dict):
        raise ScenarioError(f"{path}: a scenario must be a mapping of sections, got {type(raw).__name__}")
    if "layout_file" in raw:
        ref = raw.pop("layout_file")
        if "layout" in raw:
            raise ScenarioError(f"{path}: layout_file={ref!r} and layout are both given; use one")
        if not isinstance(ref, str):
            raise ScenarioError(f"{path}: layout_file must be a path string, got {ref!r}")
        lpath = (path.parent / ref).resolve()
        if not lpath.is_file():
            raise ScenarioError(f"{path}: layout_file={ref!r}: no such file {lpath}")
        layout = read_yaml(lpath)
        if not isinstance(layout, dict):
            raise ScenarioError(f"{lpath}: a layout must be a mapping, got {type(layout).__name__}")
        raw["layout"] = layout
        _LAYOUT_SOURCES[str(path)] = str(lpath)
    return raw, path


def parse_override(item: str) -> tuple[list[str], Any]:
    """``"seeker.beta=2"`` -> (["seeker", "beta"], 2); the value is parsed as a YAML scalar."""
    if "=" not in item:
        raise ScenarioError(f"override {item!r}: expected KEY=VALUE, e.g. seeker.beta=2")
    key, _, text = item.partition("=")
    key = key.strip()
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ScenarioError(f"override {item!r}: empty key or key segment in {key!r}")
    try:
        value = yaml.safe_load(text) if text.strip() else None
    except yaml.YAMLError:
        value = text  # a plain string that YAML cannot parse as a scalar
    return parts, value


def apply_overrides(raw: dict, overrides: Iterable[str]) -> dict:
    """A copy of ``raw`` with each dotted override set; list elements by index (``walls.0.x``).

    Missing mapping keys are created (the model then rejects unknown ones); indexing past a list
    or into a scalar is an error naming the override.
    """
    out = copy.deepcopy(raw)
    for item in overrides:
        parts, value = parse_override(item)
        node: Any = out
        for depth, seg in enumerate(parts):
            last = depth == len(parts) - 1
            here = ".".join(parts[: depth + 1])
            if isinstance(node, list):
                if not seg.lstrip("-").isdigit() or not -len(node) <= int(seg) < len(node):
                    raise ScenarioError(f"override {item!r}: {here}: index {seg!r} out of range for a list of {len(node)}")
                if last:
                    node[int(seg)] = value
                else:
                    node = node[int(seg)]
            elif isinstance(node, dict):
                if last:
                    node[seg] = value
                else:
                    if node.get(seg) is None:
                        node[seg] = {}
                    node = node[seg]
            else:
                raise ScenarioError(f"override {item!r}: {'.'.join(parts[:depth])} is a value ({node!r}), not a section")
    return out


def format_loc(loc: Sequence[Any]) -> str:
    """A pydantic error location as a dotted path (``walls[2].thickness_m``); union tags dropped."""
    out = ""
    for i, part in enumerate(loc):
        if isinstance(part, int):
            out += f"[{part}]"
        elif i > 0 and loc[i - 1] == "layout" and part in LAYOUT_TAGS:
            continue
        elif isinstance(part, str) and ("[" in part or "(" in part):  # function-validator tags
            continue
        else:
            out += f".{part}" if out else str(part)
    return out or "(scenario)"


def _short(value: Any, limit: int = 80) -> str:
    """A bounded repr: a huge or deeply nested value costs no more than a small one."""
    text = _SHORT.repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def format_validation_error(err: ValidationError, source: str, overrides: Sequence[str] = ()) -> str:
    """One line per error: ``source: field.path = value: message`` (the override is named)."""
    by_path = {".".join(parse_override(o)[0]): o for o in overrides}
    lines = []
    for e in err.errors(include_url=False):
        path = format_loc(e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            msg = "unknown field"
        dotted = path.replace("[", ".").replace("]", "")
        via = f" (from --set {by_path[dotted]})" if dotted in by_path else ""
        value = e.get("input")
        shown = "" if e["type"] == "missing" or isinstance(value, dict) else f" = {_short(value)}"
        src = source
        if e["loc"] and e["loc"][0] == "layout" and source in _LAYOUT_SOURCES:
            src = f"{source} (layout_file {_LAYOUT_SOURCES[source]})"
        if not e["loc"]:  # a cross-section check: its message names the field itself
            via = f" (with {' '.join('--set ' + o for o in overrides)})" if overrides else ""
            lines.append(f"{source}: {msg}{via}")
        else:
            lines.append(f"{src}: {path}{shown}: {msg}{via}")
    return "\n".join(lines)


def load_scenario(name_or_path: str | Path, overrides: Sequence[str] = ()) -> Scenario:
    """A validated ``Scenario`` from a packaged name or a YAML path, with dotted overrides applied
    to the raw mapping before validation. Raises ``ScenarioError``."""
    raw, path = load_raw(name_or_path)
    raw = apply_overrides(raw, overrides)
    raw.setdefault("name", path.stem)
    return validate_scenario(raw, source=str(path), overrides=overrides)


def validate_scenario(raw: dict, source: str = "<scenario>", overrides: Sequence[str] = ()) -> Scenario:
    """Validate a raw scenario mapping; errors become a ``ScenarioError`` naming ``source``."""
    try:
        scenario = Scenario.model_validate(raw)
    except ValidationError as e:
        raise ScenarioError(format_validation_error(e, source, overrides)) from None
    except LayoutError as e:  # raised outside pydantic (e.g. by a generator)
        raise ScenarioError(f"{source}: layout: {e}") from None
    bad = first_non_finite(scenario.model_dump(mode="python"))
    if bad is not None:
        path, value = bad
        by_path = {".".join(parse_override(o)[0]): o for o in overrides}
        via = f" (from --set {by_path[path]})" if path in by_path else ""
        raise ScenarioError(f"{source}: {path} = {value}: must be a finite number{via}")
    return scenario


def first_non_finite(tree: Any, prefix: str = "") -> tuple[str, float] | None:
    """(dotted path, value) of the first NaN or infinite float in a tree of dicts, lists and tuples."""
    stack: list[tuple[str, Any]] = [(prefix, tree)]
    while stack:
        path, node = stack.pop()
        if isinstance(node, float) and not math.isfinite(node):
            return path, node
        if isinstance(node, dict):
            stack.extend((f"{path}.{k}" if path else str(k), v) for k, v in reversed(node.items()))
        elif isinstance(node, list | tuple):
            stack.extend((f"{path}.{i}", v) for i, v in reversed(list(enumerate(node))))
    return None


def scenario_to_yaml(scenario: Scenario) -> str:
    """The resolved scenario as YAML that ``load_scenario`` accepts again."""
    return yaml.safe_dump(scenario.model_dump(mode="json"), sort_keys=False, width=110)
