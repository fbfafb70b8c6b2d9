"""Import cycles among bidexhd's modules, from their `import` statements (module level and inside functions).

Usage: python scripts/import_cycles.py [REPO_ROOT]   (default: the current folder)
Prints the number of cyclic groups (strongly connected components) and of two-module cycles, then each.
Imports by name through importlib (the registries' "module:attribute" entries) are not statements: not counted.
"""

from __future__ import annotations

import ast
import pathlib
import sys


def module_files(src: pathlib.Path) -> dict[str, pathlib.Path]:
    modules = {}
    for path in src.rglob("*.py"):
        name = ".".join(path.relative_to(src).with_suffix("").parts)
        modules[name.removesuffix(".__init__")] = path
    return modules


def imported(name: str, path: pathlib.Path, modules: dict[str, pathlib.Path]) -> set[str]:
    """The package modules `name` imports (not its own parent packages)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            targets = [base, *(f"{base}.{alias.name}" for alias in node.names)]
        else:
            continue
        found |= {t for t in targets if t in modules and t != name and not name.startswith(t + ".")}
    return found


def cyclic_groups(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups = []
    for root in edges:
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    group = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        group.append(member)
                        if member == node:
                            break
                    if len(group) > 1:
                        groups.append(sorted(group))
            elif child not in index:
                index[child] = low[child] = len(index)
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(sorted(edges[child]))))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return groups


def main() -> None:
    modules = module_files(pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".") / "src")
    edges = {name: imported(name, path, modules) for name, path in modules.items()}
    groups = cyclic_groups(edges)
    pairs = sorted({tuple(sorted((a, b))) for a in edges for b in edges[a] if a in edges[b]})
    print(f"{len(groups)} cyclic groups; {len(pairs)} two-module cycles")
    for group in groups:
        print("  group:", ", ".join(group))
    for a, b in pairs:
        print("  pair:", a, "<->", b)


if __name__ == "__main__":
    main()
