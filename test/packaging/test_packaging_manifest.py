"""package.xml declares what the code imports at run time: a rosdep key as an exec_depend, or the pip
package named in its comment where rosdep has none; and nothing it does not import."""

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

CHECKOUT = Path(__file__).resolve().parents[2]
# Python modules whose rosdep key is not their own name (ROS packages' keys are their names).
ROSDEP_KEYS = {"numpy": "python3-numpy", "yaml": "python3-yaml", "cv2": "python3-opencv", "serial": "python3-serial",
               "tqdm": "python3-tqdm", "matplotlib": "python3-matplotlib"}


def imported_modules() -> set[str]:
    """Top-level modules the package and its launch files import, also lazily (import_backend_package)."""
    modules = set()
    for path in [*(CHECKOUT / "pa_bicoop_ros").rglob("*.py"), *(CHECKOUT / "launch").glob("*.py")]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                modules.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                modules.add(node.module.split(".")[0])
            elif isinstance(node, ast.Call) and getattr(node.func, "id", "") == "import_backend_package":
                modules.add(node.args[0].value)
    return {module for module in modules if module not in sys.stdlib_module_names and module != "pa_bicoop_ros"}


def test_every_runtime_import_is_declared_and_every_declaration_used():
    manifest = ET.parse(CHECKOUT / "package.xml")
    exec_depends = {element.text for element in manifest.getroot().iter("exec_depend")}
    # The comment "pip: module (pip package), ...": modules rosdep has no key for.
    pip_comment = (CHECKOUT / "package.xml").read_text().partition("pip:")[2].partition("-->")[0]
    pip_only = set(re.findall(r"\b([a-z0-9_]+) \(", pip_comment))
    modules = imported_modules()
    keys = {ROSDEP_KEYS.get(module, module) for module in modules}
    undeclared = {module for module in modules if ROSDEP_KEYS.get(module, module) not in exec_depends} - pip_only
    assert not undeclared, f"imported, but neither an exec_depend nor named as pip-only: {sorted(undeclared)}"
    assert exec_depends - keys == set(), "declared but never imported"
    assert pip_only - modules == set(), "named as pip-only but never imported"
