"""Check the package's layout: the one-way pipeline, and the figures a reader cares about.

    python tools/check_layout.py            # exit 1 on an import cycle, an upward import
                                            # or an own-module import inside a function
    python tools/check_layout.py --stats    # also print size figures (files over 400
                                            # lines, functions over 80 lines, Any, ...)

Stages, from the bottom up (``STAGES``): a module may import its own stage and the stages
below it, never one above. Within a stage the imports must not form a cycle. Imports of the
package's own modules sit at the top of each module (a function-level import hides the
graph and saves nothing once ``__init__`` imports the stage anyway); ``TYPE_CHECKING``
blocks are allowed.
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = "massage_opt"

#: Stages from the bottom up; each entry lists module-name prefixes (relative to the
#: package). The first matching prefix (longest first) names a module's stage.
STAGES: list[tuple[str, tuple[str, ...]]] = [
    ("core", ("errors", "_io", "_validate", "_interrupt", "_version", "_csv", "provenance",
              "units")),
    ("model", ("model",)),
    ("signals", ("analysis.features", "analysis.reference", "analysis.compare",
                 "analysis.recording")),
    ("techniques", ("techniques",)),
    ("problem", ("problem",)),
    ("ocp", ("ocp",)),
    ("planner", ("planner",)),
    ("timing", ("timing",)),
    ("safety", ("safety",)),
    ("control", ("control",)),
    ("sim", ("sim",)),
    ("evaluation", ("analysis",)),
    ("pipeline", ("pipeline", "reproduce")),
    ("sweep", ("sweep",)),
    ("cli", ("cli", "__init__", "__main__")),
]


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT / PACKAGE).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__" and len(parts) > 1:
        parts = parts[:-1]
    return ".".join(parts)


def stage_of(module: str) -> int:
    best, best_len = -1, -1
    for i, (_, prefixes) in enumerate(STAGES):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best_len:
                best, best_len = i, len(prefix)
    return best


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> list[str]:
    """Own modules an import names (package-relative), for relative and absolute forms."""
    if node.level:
        base = module.split(".") if is_package else module.split(".")[:-1]
        if module == "__init__":
            base = []
        base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
        target = ".".join(base + ([node.module] if node.module else []))
    elif node.module and (node.module == PACKAGE or node.module.startswith(PACKAGE + ".")):
        target = node.module[len(PACKAGE) + 1 :]
    else:
        return []
    names = []
    for alias in node.names:  # "from .pkg import module" names a module, not a symbol
        candidate = f"{target}.{alias.name}" if target else alias.name
        names.append(candidate if _exists(candidate) else target)
    return [n for n in names if n]


def _exists(module: str) -> bool:
    p = ROOT / PACKAGE / Path(*module.split("."))
    return p.with_suffix(".py").exists() or (p / "__init__.py").exists()


def _in_type_checking(node: ast.AST, parents: dict[ast.AST, ast.AST]) -> bool:
    while node in parents:
        node = parents[node]
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            return True
    return False


def scan() -> tuple[dict[str, set[str]], list[str]]:
    """(import graph, problems found while reading)."""
    graph: dict[str, set[str]] = defaultdict(set)
    problems: list[str] = []
    for path in sorted((ROOT / PACKAGE).rglob("*.py")):
        module = module_name(path)
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
        for node in ast.walk(tree):
            if not isinstance(node, ast.ImportFrom):
                continue
            targets = _resolve(module, path.name == "__init__.py", node)
            if not targets or _in_type_checking(node, parents):
                continue
            scope = parents.get(node)
            while scope is not None and not isinstance(
                scope, (ast.FunctionDef, ast.AsyncFunctionDef)
            ):
                scope = parents.get(scope)
            where = f"{path.relative_to(ROOT)}:{node.lineno}"
            if scope is not None:
                problems.append(f"{where}: import of {', '.join(targets)} inside {scope.name}()")
            for target in targets:
                if target != module:
                    graph[module].add(target)
                    mine, theirs = stage_of(module), stage_of(target)
                    if mine < 0:
                        problems.append(f"{where}: {module} is in no stage (add it to STAGES)")
                    elif theirs > mine:
                        problems.append(
                            f"{where}: {module} ({STAGES[mine][0]}) imports {target} "
                            f"({STAGES[theirs][0]}), a stage above it"
                        )
    return graph, problems


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            # a package's __init__ re-exporting its modules is not a cycle with them
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in list(graph):
        if v not in index:
            visit(v)
    return out


def stats() -> dict[str, int]:
    """Size figures of the package."""
    long_files = long_functions = any_count = 0
    for path in (ROOT / PACKAGE).rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        long_files += len(text.splitlines()) > 400
        tree = ast.parse(text)
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                long_functions += (node.end_lineno or node.lineno) - node.lineno + 1 > 80
            if isinstance(node, ast.arg) and node.annotation is not None:
                any_count += ast.unparse(node.annotation) == "Any"
    sys.path.insert(0, str(ROOT))
    import massage_opt

    return {
        "files over 400 lines": long_files,
        "functions over 80 lines": long_functions,
        "parameters annotated Any": any_count,
        "public names": len(massage_opt.__all__),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stats", action="store_true", help="print size figures too")
    args = parser.parse_args(argv)
    graph, problems = scan()
    # a package importing its own submodules (its __init__) is how Python packages work
    pruned = {m: {t for t in ts if not t.startswith(m + ".")} for m, ts in graph.items()}
    found = cycles(pruned)
    problems += [f"import cycle: {' -> '.join(c)}" for c in found]
    if args.stats:
        for key, value in {**stats(), "import cycles": len(found),
                           "layout problems": len(problems)}.items():  # fmt: skip
            print(f"{key}: {value}")
    for line in problems:
        print(line)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
