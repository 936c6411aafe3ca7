"""Structure figures of the package, for a note on a refactor: modules per folder, the biggest files,
functions and classes (lines), the median function, the functions that take a base pose ``X_WB``
against those that take a placed scene, and the calls of ``scene.at``.

    python studies/structure.py [REPO_ROOT]      # default: this checkout
"""
import ast
import sys
from collections import Counter
from pathlib import Path

root = Path(sys.argv[1]).resolve() if len(sys.argv) > 1 else Path(__file__).resolve().parents[1]
pkg = root / "drake_bpo"
files = sorted(p for p in pkg.rglob("*.py"))
sizes, funcs, classes = [], [], []
x_wb = placed = 0
scene_at = 0
for p in files:
    text = p.read_text()
    rel = p.relative_to(root)
    sizes.append((len(text.splitlines()), str(rel)))
    tree = ast.parse(text)
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            funcs.append((node.end_lineno - node.lineno + 1, f"{rel}:{node.name}"))
            args = [a for a in node.args.args + node.args.kwonlyargs]
            names = [a.arg for a in args]
            anns = [ast.unparse(a.annotation) if a.annotation else "" for a in args]
            if "X_WB" in names:
                x_wb += 1
            if any("PlacedScene" in a for a in anns) or "placed" in names:
                placed += 1
        elif isinstance(node, ast.ClassDef):
            classes.append((node.end_lineno - node.lineno + 1, f"{rel}:{node.name}"))
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "at" \
                and "scene" in ast.unparse(node.func.value):
            scene_at += 1
per_dir = Counter(str(p.parent.relative_to(pkg)) for p in files if p.name != "__init__.py")
print(f"{len(files)} files, {sum(s for s, _ in sizes)} lines; modules per folder: " +
      ", ".join(f"{d}: {n}" for d, n in sorted(per_dir.items())))
print("biggest files: " + ", ".join(f"{n} {s}" for s, n in sorted(sizes, reverse=True)[:8]))
print("biggest functions: " + ", ".join(f"{n} {s}" for s, n in sorted(funcs, reverse=True)[:8]))
print("biggest classes: " + ", ".join(f"{n} {s}" for s, n in sorted(classes, reverse=True)[:6]))
fl = sorted(s for s, _ in funcs)
print(f"functions: {len(fl)}, median {fl[len(fl) // 2]} lines; taking X_WB: {x_wb}, taking a placed scene: {placed}; "
      f"scene.at calls: {scene_at}")
